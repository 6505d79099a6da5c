"""Batched inverse kinematics of a body model to 3D joint targets, and the shape fit.

The body model's joints are forward kinematics of its shape-dependent rest joints
(:func:`slahmr.body.kinematics.forward_kinematics`, the protocol of
:class:`~slahmr.body.base.BodyModel`), so the solver works on ``model.rest_joints(shape)`` and
that FK, vectorised over all frames:

1. **shape**: one shape per clip, fitted (L-BFGS) so that the rest skeleton's distances between
   directly mapped joints match the medians of the source's distances, plus the shape prior;
2. **closed-form initialisation**, joint by joint down the tree, every frame at once: the root
   by a weighted rigid alignment (Umeyama) of the pelvis, hips and spine targets; each other
   joint's global rotation by a regularised Kabsch fit of its rest bone vectors to the source's
   bone vectors towards its nearest targets below (its children, or through a free child such as
   a collar, that child's children): ``argmin_R sum w |R v - u|^2 + eps |R - G_parent|^2`` -- the
   ``eps`` term picks the least twist relative to the parent where a single bone leaves it free;
3. **Gauss-Newton** (Levenberg-Marquardt) per frame with the analytic FK Jacobian, batched over
   frames, with a prior towards the start rotations (:func:`gauss_newton`);
4. optionally, **twists from the source** (:func:`align_to_source`) and another Gauss-Newton
   pass; optionally, **shape refits** to all joint errors (poses fixed) and Gauss-Newton again.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from functools import partial

import numpy as np
import torch
from torch import Tensor

from ..body.base import BodyModel
from ..body.kinematics import children, forward_kinematics, tree_levels
from ..body.skeleton import SMPL_JOINTS, SMPL_PARENTS
from ..geometry import project_so3, rotmat_to_rotvec, rotvec_to_rotmat, umeyama

log = logging.getLogger(__name__)

PARENTS = SMPL_PARENTS
_J = {n: i for i, n in enumerate(SMPL_JOINTS)}
# distances between non-adjacent joints that also fix proportions (used when both are mapped)
EXTRA_PAIRS = (
    ("left_hip", "right_hip"),
    ("left_shoulder", "right_shoulder"),
    ("left_hip", "neck"),
    ("right_hip", "neck"),
    ("neck", "left_shoulder"),
    ("neck", "right_shoulder"),
)


@dataclass
class IKResult:
    root_orient: Tensor  # (T, 3) axis-angle, world
    pose_body: Tensor  # (T, 21, 3) axis-angle
    trans: Tensor  # (T, 3)
    shape: Tensor  # (S,)
    joints: Tensor  # (T, 22, 3) FK of the solution (world)
    loss: float  # final mean weighted squared error, m^2
    iterations: int


def model_dtype(model: BodyModel) -> torch.dtype:
    """The floating dtype of a model's buffers (float64 when it has none)."""
    return next((b.dtype for b in model.buffers() if b.is_floating_point()), torch.float64)


def rest_joints(model: BodyModel, shape: Tensor) -> Tensor:
    """``model.rest_joints`` evaluated in the model's dtype, returned in ``shape``'s (differentiable)."""
    return model.rest_joints(shape.to(model_dtype(model))).to(shape.dtype)


def call_model(model: BodyModel, method: str, *args: Tensor, **kw):
    """``model.<method>(*args)`` with the tensors cast to the model's dtype."""
    md = model_dtype(model)
    return getattr(model, method)(*(a.to(md) for a in args), **kw)


def shape_pairs(direct: np.ndarray) -> list[tuple[int, int]]:
    """Joint pairs whose distances fix the shape (``direct`` (22,) bool: mapped joints).

    Each direct joint with its nearest direct ancestor (a rigid bone when they are adjacent),
    then :data:`EXTRA_PAIRS` (hip width, torso, shoulders: distances that vary a little with the
    pose) only where they join joints not yet connected by the pairs before.
    """
    pairs = []
    comp = list(range(len(PARENTS)))

    def find(i):
        while comp[i] != i:
            i = comp[i]
        return i

    for j in range(1, len(PARENTS)):
        if not direct[j]:
            continue
        a = PARENTS[j]
        while a >= 0 and not direct[a]:
            a = PARENTS[a]
        if a >= 0:
            pairs.append((a, j))
            comp[find(j)] = find(a)
    for a, b in EXTRA_PAIRS:
        i, k = _J[a], _J[b]
        if direct[i] and direct[k] and find(i) != find(k):
            pairs.append((i, k))
            comp[find(k)] = find(i)
    return pairs


def fit_shape(
    model: BodyModel,
    targets: Tensor,
    direct: np.ndarray,
    prior_weight: float = 1e-5,
    iters: int = 100,
) -> Tensor:
    """One shape for a clip from its bone lengths.

    Args:
        targets (T, 22, 3): joint targets (metres); only ``direct`` joints are used.
        direct (22,) bool: joints with a true anatomical correspondence.
        prior_weight: weight of ``model.shape_prior`` against the mean squared length error (cm^2).
    Returns:
        (S,) shape, model dtype.
    """
    pairs = shape_pairs(direct)
    dtype = targets.dtype
    s0 = model.mean_shape().to(dtype)
    if not pairs:
        log.warning("no mapped bone to fit the shape to; using the mean shape")
        return s0
    a = torch.tensor([p[0] for p in pairs])
    b = torch.tensor([p[1] for p in pairs])
    L = (targets[:, a] - targets[:, b]).norm(dim=-1).median(dim=0).values  # (P,)
    shape = s0.clone().requires_grad_(True)
    opt = torch.optim.LBFGS([shape], lr=1.0, max_iter=iters, line_search_fn="strong_wolfe", tolerance_grad=1e-12, tolerance_change=1e-15)

    def closure():
        opt.zero_grad()
        J = rest_joints(model, shape)
        l = (J[a] - J[b]).norm(dim=-1)
        loss = (((l - L) / 0.01) ** 2).mean() + prior_weight * call_model(model, "shape_prior", shape).to(dtype)  # cm^2
        loss.backward()
        return loss

    opt.step(closure)
    return shape.detach()


def _targets_below(j: int, ch: list[list[int]], weights: Tensor) -> list[tuple[int, Tensor]]:
    """The nearest joints below ``j`` that have a target: its weighted children, and through a
    free child (weight 0, e.g. a collar) that child's own nearest targets."""
    out = []
    for c in ch[j]:
        out += [(c, weights[c])] if weights[c] > 0 else _targets_below(c, ch, weights)
    return out


def init_pose(rest: Tensor, targets: Tensor, weights: Tensor, eps: float = 1e-4) -> tuple[Tensor, Tensor]:
    """Closed-form initial local rotations and translations, all frames at once.

    Args:
        rest (22, 3): the model's rest joints (model frame).
        targets (T, 22, 3): world targets; weights (22,) >= 0 (0: free joint).
    Returns:
        ``(local_rotmats (T, 22, 3, 3), trans (T, 3))`` with the pelvis at ``rest[0] + trans``.
    """
    T = targets.shape[0]
    ch = children(PARENTS)
    # root: rigid fit of the root and its weighted descendants (two levels)
    idx = [0] + [k for k, _ in _targets_below(0, ch, weights)]
    w = weights[idx]
    s, R0, t0 = umeyama(rest[idx].expand(T, -1, -1), targets[:, idx], with_scale=False, weights=w.expand(T, -1))
    G: list[Tensor | None] = [None] * len(PARENTS)
    P: list[Tensor | None] = [None] * len(PARENTS)
    G[0] = R0
    P[0] = (R0 @ rest[0]) + t0
    for level in tree_levels(PARENTS)[1:]:
        for j in level:
            p = PARENTS[j]
            P[j] = P[p] + (G[p] @ (rest[j] - rest[p]))
            desc = _targets_below(j, ch, weights)
            if not desc:
                G[j] = G[p]
                continue
            M = eps * G[p]
            # bone directions as the source has them: from the joint's own target where it has
            # one (the chain above may miss it by centimetres, which would bend short bones)
            base = targets[:, j] if weights[j] > 0 else P[j]
            for k, wk in desc:
                u = targets[:, k] - base  # (T, 3)
                v = rest[k] - rest[j]  # (3,)
                M = M + wk * u[:, :, None] * v[None, None, :]
            G[j] = project_so3(M)
    Gs = torch.stack(G, dim=1)  # (T, 22, 3, 3)
    par = [max(p, 0) for p in PARENTS]
    local = Gs[:, par].transpose(-1, -2) @ Gs
    local[:, 0] = Gs[:, 0]
    trans = P[0] - rest[0]
    return local, trans


def _ancestor_mask(parents: tuple[int, ...]) -> Tensor:
    """(J, J) bool: ``[k, j]`` when joint ``j`` is ``k`` or one of its ancestors."""
    J = len(parents)
    A = torch.zeros(J, J, dtype=torch.bool)
    for k in range(J):
        j = k
        while j >= 0:
            A[k, j] = True
            j = parents[j]
    return A


def _neighbours_t(Lu: Tensor) -> Tensor:
    """Transposed mean rotation of each frame's neighbours, (T, U, 3, 3) from rotations (T, U, 3, 3);
    the end frames get their constant-velocity prediction from the next two (no pull for steady motion)."""
    T = Lu.shape[0]
    if T < 3:
        return (Lu.flip(0) if T == 2 else Lu).transpose(-1, -2)
    N = project_so3(Lu[:-2] + Lu[2:])
    first = Lu[1] @ Lu[2].transpose(-1, -2) @ Lu[1]
    last = Lu[-2] @ Lu[-3].transpose(-1, -2) @ Lu[-2]
    return torch.cat([first[None], N, last[None]]).transpose(-1, -2)


def _ik_cost(L: Tensor, t: Tensor, Nt: Tensor, rest: Tensor, targets: Tensor, weights: Tensor, start: Tensor, unk: Tensor, prior: float, smooth: float):
    """:func:`gauss_newton`'s cost per frame and what its step needs: ``(G (T,22,3,3), P (T,22,3),
    dev (T,U,3) rotation of the unknowns away from the anchor (``start`` transposed), dsm (T,U,3)
    away from the neighbours (``Nt``), cost (T,))``."""
    G, P = forward_kinematics(L, rest, PARENTS)
    P = P + t[:, None, :]
    dev = rotmat_to_rotvec(start @ L[:, unk])
    dsm = rotmat_to_rotvec(Nt @ L[:, unk])
    data = (weights * ((P - targets) ** 2).sum(-1)).sum(-1)
    return G, P, dev, dsm, data + prior * (dev**2).sum((-1, -2)) + smooth * (dsm**2).sum((-1, -2))


def gauss_newton(
    local: Tensor,
    trans: Tensor,
    rest: Tensor,
    targets: Tensor,
    weights: Tensor,
    iters: int = 10,
    prior: float = 1e-4,
    smooth: float = 1e-3,
    anchor: Tensor | None = None,
    max_step: float = 0.3,
    damping: float = 1e-3,
    rtol: float = 1e-4,
    atol: float = 1e-14,
) -> tuple[Tensor, Tensor, int]:
    """Levenberg-Marquardt refinement of local rotations and root translations, per frame.

    The frames are independent problems (at most 69 unknowns and 66 residuals), so every frame gets
    its own exact Gauss-Newton step from the analytic Jacobian of forward kinematics: a rotation
    increment ``R_j <- R_j exp(delta_j)`` moves a descendant joint ``k`` by
    ``-[P_k - P_j]_x G_j delta_j``. The cost is the weighted squared joint error plus, per joint,
    ``prior * |log(R_anchor^T R)|^2`` and ``smooth * |log(N^T R)|^2`` with ``N`` the mean of the
    neighbouring frames' rotations (from the previous iteration): directions the targets hardly see
    (a twist, the redundancy of spine and collar) stay at the anchor and cannot flip between frames.
    Steps are damped (``damping`` times the mean curvature, adapted per frame: accepted steps lower
    it, rejected ones raise it); rotations that move no target (leaves) are not unknowns. Stops when
    no frame's cost falls by more than the fraction ``rtol`` in one iteration, or every frame's
    cost is below ``atol`` (m^2).

    Args:
        local (T, 22, 3, 3), trans (T, 3): the start; rest (22, 3); targets (T, 22, 3); weights (22,).
        prior: m^2 per rad^2 (1e-4: turning a joint 1 rad away costs as much as 1 cm of error).
        smooth: m^2 per rad^2 of a joint's rotation change against its neighbouring frames.
        anchor (T, 22, 3, 3): what ``prior`` pulls towards (default: the start ``local``).
        max_step: largest rotation of one joint in one iteration (rad).
    Returns:
        ``(local, trans, iterations)``.
    """
    T, J = targets.shape[:2]
    dtype = targets.dtype
    anc = _ancestor_mask(PARENTS) & ~torch.eye(J, dtype=torch.bool)  # [k, j]: j is a proper ancestor of k
    rows = torch.nonzero(weights > 0)[:, 0]  # joints with a target
    unk = torch.nonzero(anc[rows].any(0))[:, 0]  # rotations that move a target (others get no step)
    pk, pj = torch.nonzero(anc[rows][:, unk], as_tuple=True)  # (row, unknown) pairs, local indices
    nR, nU = len(rows), len(unk)
    n = 3 * nU + 3
    sw = weights[rows].sqrt()
    lam = torch.full((T,), damping, dtype=dtype)
    eye = torch.eye(n, dtype=dtype)
    reg = torch.cat([torch.full((3 * nU,), prior + smooth, dtype=dtype), torch.zeros(3, dtype=dtype)])
    start = (local if anchor is None else anchor)[:, unk].transpose(-1, -2)
    Jac = torch.zeros(T, nR, nU + 1, 3, 3, dtype=dtype)  # (frame, target row, unknown block, row, col)
    Jac[:, torch.arange(nR), nU] = torch.eye(3, dtype=dtype)  # d joint / d trans

    evaluate = partial(_ik_cost, rest=rest, targets=targets, weights=weights, start=start, unk=unk, prior=prior, smooth=smooth)
    Nt = _neighbours_t(local[:, unk])
    G, P, dev, dsm, c = evaluate(local, trans, Nt)
    it = 0
    for it in range(1, iters + 1):
        if it > 1 and smooth > 0:  # the neighbours moved: re-evaluate the cost against them
            Nt = _neighbours_t(local[:, unk])
            G, P, dev, dsm, c = evaluate(local, trans, Nt)
        D = P[:, rows[pk]] - P[:, unk[pj]]  # (T, pairs, 3): target joint relative to its ancestor
        Gj = G[:, unk[pj]]  # (T, pairs, 3, 3)
        # d P_k / d delta_j = -[D]_x G_j: column c is -D x G_j[:, c]
        Jac[:, pk, pj] = -torch.linalg.cross(D[..., :, None].expand_as(Gj), Gj, dim=-2)
        Jw = (Jac * sw[None, :, None, None, None]).permute(0, 1, 3, 2, 4).reshape(T, 3 * nR, n)
        r = ((P[:, rows] - targets[:, rows]) * sw[None, :, None]).reshape(T, 3 * nR)
        H = Jw.transpose(1, 2) @ Jw + torch.diag(reg)
        g = (Jw.transpose(1, 2) @ r[..., None])[..., 0]
        g[:, : 3 * nU] += (prior * dev + smooth * dsm).reshape(T, -1)  # d|dev|^2/2 ~ dev (first order)
        scale = H.diagonal(dim1=1, dim2=2).mean(-1).clamp_min(1e-12)
        step = -torch.cholesky_solve(g[..., None], torch.linalg.cholesky(H + (lam * scale)[:, None, None] * eye))[..., 0]
        rot = step[:, : 3 * nU].reshape(T, nU, 3)
        ang = rot.norm(dim=-1, keepdim=True)
        rot = rot * (max_step / ang.clamp_min(max_step)).clamp(max=1.0)  # a trust region: no leap to another basin
        dR = torch.eye(3, dtype=dtype).repeat(T, J, 1, 1)
        dR[:, unk] = rotvec_to_rotmat(rot)
        L_new = local @ dR
        t_new = trans + step[:, 3 * nU :]
        G_new, P_new, dev_new, dsm_new, c_new = evaluate(L_new, t_new, Nt)
        ok = c_new < c
        local = torch.where(ok[:, None, None, None], L_new, local)
        trans = torch.where(ok[:, None], t_new, trans)
        G = torch.where(ok[:, None, None, None], G_new, G)
        P = torch.where(ok[:, None, None], P_new, P)
        dev = torch.where(ok[:, None, None], dev_new, dev)
        dsm = torch.where(ok[:, None, None], dsm_new, dsm)
        lam = torch.where(ok, lam / 3.0, lam * 5.0).clamp(1e-9, 1e6)
        gain = ((c - torch.where(ok, c_new, c)) / c.clamp_min(atol)).max()
        c = torch.where(ok, c_new, c)
        if gain < rtol or c.max() < atol:
            break
    return local, trans, it


def align_to_source(local: Tensor, rest: Tensor, source_rot: Tensor, mask: Tensor) -> Tensor:
    """Take twists (and leaf rotations) from the source's own joint rotations.

    Joint positions fix every rotation but the twist of a segment about its bone (the knee, a ball
    joint in the model, absorbs any twist of the hip) and leave leaves (head, wrists, toes)
    undetermined. A source rig rotates the same physical segments, only from other rest frames:
    ``G_j(t) = G_src(t) C_j`` with one constant ``C_j`` per joint, the rotation that best maps the
    source segment frames onto the solved ones over the clip (``C_j = proj_SO3(sum_t G_src^T G_j)``).

    Args:
        local (T, 22, 3, 3): solved local rotations; rest (22, 3).
        source_rot (T, 22, 3, 3): world rotations of the source joints mapped to each SMPL joint.
        mask (22,) bool: joints to take from the source (not the root: positions fix it).
    Returns:
        (T, 22, 3, 3) local rotations: the source's for masked joints, unchanged global rotations elsewhere.
    """
    G, _ = forward_kinematics(local, rest, PARENTS)
    idx = torch.nonzero(mask)[:, 0]
    C = project_so3(torch.einsum("tjia,tjib->jab", source_rot[:, idx], G[:, idx]))  # (n, 3, 3)
    G = G.clone()
    G[:, idx] = source_rot[:, idx] @ C
    par = [max(p, 0) for p in PARENTS]
    out = G[:, par].transpose(-1, -2) @ G
    out[:, 0] = G[:, 0]
    return out


def solve_ik(
    model: BodyModel,
    targets: Tensor,
    weights: Tensor,
    shape: Tensor,
    *,
    iters: int = 10,
    refine_shape: bool = False,
    shape_rounds: int = 2,
    shape_prior_weight: float = 1e-5,
    source_rotations: Tensor | None = None,
    source_mask: Tensor | None = None,
    pose_prior: float = 1e-4,
    pose_smooth: float = 1e-3,
    chunk: int = 1024,
) -> IKResult:
    """Body-model parameters whose joints match ``targets`` (see the module docstring).

    Args:
        targets (T, 22, 3): world joint targets (metres), SMPL order.
        weights (22,): per-joint weights (0 = free).
        shape (S,): the clip's shape (the start value when ``refine_shape``).
        iters: Gauss-Newton iterations (0: closed form only).
        refine_shape: after the pose solve, refit the shape to the joint errors of all frames
            (L-BFGS, poses fixed) and solve the poses again, ``shape_rounds`` times.
        source_rotations (T, 22, 3, 3), source_mask (22,) bool: the source joints' world
            rotations, to take twists and leaf rotations from (:func:`align_to_source`).
        pose_prior, pose_smooth: pull towards the closed-form (or, with source rotations, the
            source-aligned) pose and towards the neighbouring frames (m^2 per rad^2, :func:`gauss_newton`).
        chunk: frames per batch (bounds memory: ~35 kB per frame).
    """
    dtype = targets.dtype
    weights = weights.to(dtype)
    shape = shape.to(dtype)
    T = targets.shape[0]
    wsum = weights.sum().clamp_min(1e-9)
    n_it = 0
    # stages: solve from the closed form; [take the source's twists, solve]; [refit the shape, solve] x rounds
    stages = ["init"] + (["source"] if source_rotations is not None else []) + (["shape"] * shape_rounds if refine_shape else [])
    local = trans = anchor = None
    for stage in stages:
        if stage == "shape":
            shape, trans = _refit_shape(model, shape, local, trans, targets, weights, shape_prior_weight)
        with torch.no_grad():
            rest = rest_joints(model, shape)
            if stage == "init":
                starts = [init_pose(rest, targets[a : a + chunk], weights) for a in range(0, T, chunk)]
                local, trans = torch.cat([s[0] for s in starts]), torch.cat([s[1] for s in starts])
            if stage in ("init", "source"):
                if stage == "source":
                    local = align_to_source(local, rest, source_rotations.to(dtype), source_mask)
                anchor = local  # the closed-form (or source-aligned) pose the prior keeps to
            Ls, ts = [], []
            for a in range(0, T, chunk):
                X = targets[a : a + chunk]
                L0, t0 = local[a : a + chunk], trans[a : a + chunk]
                if iters > 0:
                    L0, t0, k = gauss_newton(
                        L0, t0, rest, X, weights, iters=iters, prior=pose_prior, smooth=pose_smooth, anchor=anchor[a : a + chunk]
                    )
                    n_it = max(n_it, k)
                Ls.append(L0)
                ts.append(t0)
            local, trans = torch.cat(Ls), torch.cat(ts)
    with torch.no_grad():
        rest = rest_joints(model, shape)
        _, P = forward_kinematics(local, rest, PARENTS)
        joints = P + trans[:, None, :]
        loss = float((weights[None, :, None] * (joints - targets) ** 2).sum() / (wsum * T))
        rotvec = rotmat_to_rotvec(local)
    return IKResult(
        root_orient=rotvec[:, 0],
        pose_body=rotvec[:, 1:],
        trans=trans,
        shape=shape,
        joints=joints,
        loss=loss,
        iterations=int(n_it),
    )


def _refit_shape(model, shape, local, trans, targets, weights, prior_weight, iters: int = 30):
    """Shape minimising the joint errors with the poses fixed; the pelvis stays where it was."""
    dtype = targets.dtype
    with torch.no_grad():
        J0_old = rest_joints(model, shape)[0]
    sh = shape.clone().requires_grad_(True)
    opt = torch.optim.LBFGS([sh], lr=1.0, max_iter=iters, line_search_fn="strong_wolfe")
    wsum = weights.sum().clamp_min(1e-9)

    def closure():
        opt.zero_grad()
        rest = rest_joints(model, sh)
        _, P = forward_kinematics(local, rest, PARENTS)
        joints = P + (trans + (J0_old - rest[0]))[:, None, :]
        loss = (weights[None, :, None] * ((joints - targets) / 0.01) ** 2).sum() / (wsum * len(targets))
        loss = loss + prior_weight * call_model(model, "shape_prior", sh).to(dtype)
        loss.backward()
        return loss

    opt.step(closure)
    with torch.no_grad():
        new = sh.detach()
        trans = trans + (J0_old - rest_joints(model, new)[0])
    return new, trans
