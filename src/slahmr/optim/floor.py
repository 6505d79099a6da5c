"""Floor planes and the world <-> prior-frame transforms of stage 3 (reference §2.0, §2.6).

The world of a chunk is its first camera's frame (OpenCV axes, y down), so "up" is roughly -y.
A floor is the plane ``{x : n . x = d}`` with unit normal ``n`` pointing **up** (out of the floor,
towards the people) and offset ``d``; the signed height of a point is ``n . x - d``.

The official code stores a floor as one 3-vector ``p = n d`` (normal times offset, flipped so the
normal has ``n_y <= 0``, i.e. points up in the y-down world); :func:`floor_from_vector` and
:func:`floor_to_vector` convert. The official initial floor is ``[0, 0.5, 0]``: ``n = (0, -1, 0)``,
``d = -0.5``, the plane ``y = 0.5``.

The *prior frame* of a track is HuMoR's canonical frame at the track's first frame: z up (the
floor normal), x = the body's right direction projected on the floor, origin on the floor below
the first-frame root, so the floor is ``z = 0``.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor


def floor_from_vector(p: Tensor) -> tuple[Tensor, Tensor]:
    """Official 3-vector -> (unit up normal (...x3), offset d (...)). The normal is flipped so n_y <= 0."""
    d = p.norm(dim=-1)
    n = p / d[..., None].clamp_min(1e-9)
    flip = torch.where(n[..., 1] > 0, -1.0, 1.0).to(p.dtype)
    return n * flip[..., None], d * flip


def floor_to_vector(n: Tensor, d: Tensor) -> Tensor:
    """(normal, offset) -> the official 3-vector ``n d`` (sign-normalised: n_y <= 0)."""
    flip = torch.where(n[..., 1] > 0, -1.0, 1.0).to(n.dtype)
    return n * flip[..., None] * (d * flip)[..., None]


def height_above(points: Tensor, n: Tensor, d: Tensor) -> Tensor:
    """Signed height of points (...x3) above the plane (n (3,), d ()); positive = above. (...)."""
    return points @ n - d


def fit_floor(points: Tensor, up_hint: Tensor | None = None) -> tuple[Tensor, Tensor]:
    """Least-squares plane through points (Nx3) (e.g. the feet of standing frames), by SVD.

    The normal is oriented like ``up_hint`` (default -y, up in the camera world).
    Returns (n (3,), d ()).
    """
    if points.shape[0] < 3:
        raise ValueError("fit_floor needs at least 3 points")
    c = points.mean(0)
    _, _, Vh = torch.linalg.svd(points - c, full_matrices=False)
    n = Vh[-1]
    up = up_hint if up_hint is not None else torch.tensor([0.0, -1.0, 0.0], dtype=points.dtype)
    if (n @ up) < 0:
        n = -n
    return n, n @ c


def prior_frames(root_R0: Tensor, trans0: Tensor, root_joint0: Tensor, n: Tensor, d: Tensor) -> tuple[Tensor, Tensor]:
    """World-to-prior rigid transforms, one per track, built at each track's first frame.

    Args:
        root_R0 (Bx3x3): first-frame root orientation (world).
        trans0 (Bx3): first-frame root translation (world).
        root_joint0 (Bx3): first-frame root (pelvis) joint position (world).
        n (Bx3 or 3), d (B or ()): each track's floor (up normal, offset).
    Returns:
        ``(R_w2p (Bx3x3), t_w2p (Bx3))`` with ``x_p = R_w2p x_w + t_w2p``: z = up, x = the body's
        right direction (-x column of the root rotation) projected on the floor, and the origin on
        the floor directly below ``trans0`` (so the floor is z = 0 and the pelvis sits at its height).
    """
    n = n.expand_as(trans0)
    d = d.expand(trans0.shape[:-1])
    right = -root_R0[..., :, 0]
    right = right - (right * n).sum(-1, keepdim=True) * n
    bad = right.norm(dim=-1, keepdim=True) < 1e-6  # body axis along the normal: pick any horizontal axis
    alt = torch.linalg.cross(n, torch.tensor([1.0, 0.0, 0.0], dtype=n.dtype).expand_as(n))
    right = torch.where(bad, alt, right)
    x = right / right.norm(dim=-1, keepdim=True)
    y = torch.linalg.cross(n, x)
    R = torch.stack([x, y, n], dim=-2)  # rows: prior axes in world coordinates
    # origin: trans0 projected onto the floor
    h = (trans0 * n).sum(-1) - d
    origin = trans0 - h[..., None] * n
    t = -(R @ origin[..., None])[..., 0]
    return R, t


# ---- the prior frame of stage 3 and the one place SMPL parameters change frame ------------------


def canonical_prior_frames(root_R0: Tensor, trans0: Tensor, J0: Tensor, n: Tensor, d: Tensor) -> tuple[Tensor, Tensor]:
    """World-to-prior transforms in which each track's first state is HuMoR-canonical.

    :func:`prior_frames` gives the axes (z = the floor normal, x = the body's right) and puts the
    floor at z = 0; the origin is then shifted along the floor so that the first frame's SMPL
    ``trans`` (not the pelvis: ``pelvis = J0 + trans``) has x = y = 0, as the rollout requires
    (HuMoR's ``world_to_aligned`` subtracts ``trans_xy``). Differentiable in every input.

    Args:
        root_R0 (Bx3x3), trans0 (Bx3): first-frame root rotation and translation (world).
        J0 (Bx3): rest pelvis of each person's shape.
        n (Bx3 or 3), d (B or ()): each track's floor.
    Returns:
        ``(R_w2p (Bx3x3), t_w2p (Bx3))``.
    """
    R, t = prior_frames(root_R0, trans0, trans0, n, d)
    _, trans_p0 = params_to_frame(R, t, root_R0, trans0, J0)
    shift = torch.cat([trans_p0[..., :2], torch.zeros_like(trans_p0[..., 2:])], -1)
    return R, t - shift


def params_to_frame(R: Tensor, t: Tensor, root_R: Tensor, trans: Tensor, J0: Tensor) -> tuple[Tensor, Tensor]:
    """SMPL root parameters under the rigid change of frame ``x' = R x + t``.

    The body rotates about its rest pelvis ``J0`` and ``trans`` is added after, so the pelvis is
    ``J0 + trans`` in every frame: ``R_root' = R R_root`` and ``trans' = R (trans + J0) + t - J0``
    (a rigid change of frame moves the pelvis, not ``trans``).

    Args:
        R (Bx3x3), t (Bx3): one transform per track; root_R (BxTx3x3 or Bx3x3) and trans
            (BxTx3 or Bx3) of the same leading shape; J0 (Bx3).
    Returns:
        ``(root_R', trans')`` of the input shapes.
    """
    if trans.dim() == 3:  # (B,T,3): broadcast the per-track transform over time
        R_, t_, J = R[:, None], t[:, None], J0[:, None]
    else:
        R_, t_, J = R, t, J0
    return R_ @ root_R, (R_ @ (trans + J)[..., None])[..., 0] + t_ - J


def params_from_frame(R: Tensor, t: Tensor, root_R: Tensor, trans: Tensor, J0: Tensor) -> tuple[Tensor, Tensor]:
    """The inverse of :func:`params_to_frame`: ``R_root = R^T R_root'``, ``trans = R^T (trans' + J0 - t) - J0``."""
    Rt = R.transpose(-1, -2)
    return params_to_frame(Rt, -(Rt @ t[..., None])[..., 0], root_R, trans, J0)


def points_to_frame(R: Tensor, t: Tensor, x: Tensor) -> Tensor:
    """``R x + t`` for per-track transforms (Bx3x3, Bx3) and points (Bx...x3)."""
    shape = x.shape
    y = x.reshape(shape[0], -1, 3) @ R.transpose(-1, -2) + t[:, None]
    return y.reshape(shape)


def points_from_frame(R: Tensor, t: Tensor, x: Tensor) -> Tensor:
    """``R^T (x - t)``: the inverse of :func:`points_to_frame`."""
    shape = x.shape
    return ((x.reshape(shape[0], -1, 3) - t[:, None]) @ R).reshape(shape)


# ---- the initial floor(s) of stage 3 ---------------------------------------------------------------

FEET = (10, 11)  # SMPL left/right foot (toe) joints, as the official floor fit


def lowest_feet(joints: Tensor, mask: Tensor, up: Tensor) -> list[Tensor]:
    """Per track, the lower foot joint (10/11 along ``up``) of every masked frame.

    Args:
        joints (BxTx22x3); mask (BxT) bool; up (3,).
    Returns:
        B tensors (N_b x 3).
    """
    feet = joints[..., list(FEET), :]  # (B,T,2,3)
    low = (feet @ up).argmin(-1)  # (B,T)
    pick = torch.gather(feet, 2, low[..., None, None].expand(*low.shape, 1, 3))[..., 0, :]
    return [pick[b][mask[b]] for b in range(joints.shape[0])]


def floor_normal(groups: list[Tensor], up_hint: Tensor, max_tilt_deg: float = 30.0, min_ratio: float = 3.0) -> Tensor:
    """The floor normal of foot points: the SVD plane normal, or ``up_hint`` when that is unreliable.

    ``groups`` are point sets (N_i x 3) on parallel planes (one per floor level): each is centred
    on its own mean before the fit, so levels at different heights share one normal. The fit is
    trusted only when the points span a plane (second singular value at least ``min_ratio``
    times the third: one person walking a straight line leaves the tilt about the line
    undetermined) and the normal is within ``max_tilt_deg`` of the up hint (the mean body up
    direction). Otherwise the hint, made perpendicular to the points' main direction, is used.
    Returns a unit normal (3,) oriented like the hint.
    """
    up = up_hint / up_hint.norm()
    c = torch.cat([g - g.mean(0) for g in groups if g.shape[0]], 0) if groups else up[None, :0]
    if c.shape[0] >= 3:
        _, s, Vh = torch.linalg.svd(c, full_matrices=False)
        n = Vh[-1] * torch.sign(Vh[-1] @ up + 1e-12)
        if s[1] >= min_ratio * s[2] and float(n @ up) >= math.cos(math.radians(max_tilt_deg)):
            return n
        if s[0] > 1e-6:  # keep the hint horizontal to the main direction of travel
            u = Vh[0]
            up = up - (up @ u) * u
            up = up / up.norm()
    return up


def cluster_heights(heights: Tensor, gap: float) -> Tensor:
    """1-D single-linkage clusters: sorted values split where consecutive ones differ by more than ``gap``.

    Args:
        heights (B,); gap (metres; <= 0: one cluster).
    Returns:
        (B,) long cluster labels 0..C-1, numbered from the lowest cluster up.
    """
    B = heights.shape[0]
    labels = torch.zeros(B, dtype=torch.long)
    if gap <= 0 or B < 2:
        return labels
    order = torch.argsort(heights)
    c = 0
    for i in range(1, B):
        if float(heights[order[i]] - heights[order[i - 1]]) > gap:
            c += 1
        labels[order[i]] = c
    return labels


def estimate_floors(
    joints: Tensor, mask: Tensor, up_hint: Tensor, cluster_gap: float = 0.5, min_points: int = 10
) -> tuple[Tensor, Tensor, Tensor]:
    """Initial floor plane(s) from the feet of a fitted trajectory (stage 2), one per height cluster.

    One normal is fitted to everyone's lowest feet (:func:`floor_normal`, each height cluster centred
    on its own mean, refitted once after clustering); each track's floor
    offset along it is the median height of its feet; tracks whose offsets differ by more than
    ``cluster_gap`` go to separate clusters (people on different levels, paper supplement), and
    each cluster's floor is the shared normal at the median offset of its members' feet.

    Args:
        joints (BxTx22x3) world joints; mask (BxT) frames to use (detected); up_hint (3,).
        cluster_gap: metres; <= 0 gives one shared floor.
        min_points: tracks with fewer foot points join the cluster nearest to them and do not
            split clusters.
    Returns:
        ``(normals (Fx3), offsets (F,), index (B,) long)``: floor ``f`` is ``{x : n_f . x = d_f}``.
    Raises:
        ValueError if no track has any foot point.
    """
    pts = lowest_feet(joints, mask, up_hint)
    allp = torch.cat(pts, 0)
    if allp.shape[0] == 0:
        raise ValueError("no foot points to fit a floor to")
    B = len(pts)
    counts = torch.tensor([p.shape[0] for p in pts])
    good = counts >= min(min_points, int(counts.max()))
    labels = torch.zeros(B, dtype=torch.long)
    for _ in range(2):  # normal from the current clusters, then clusters from the normal's heights
        n = floor_normal([torch.cat([pts[b] for b in range(B) if labels[b] == c]) for c in range(int(labels.max()) + 1)], up_hint)
        off = torch.stack([(p @ n).median() if p.shape[0] else (allp @ n).median() for p in pts])
        labels = torch.full((B,), -1, dtype=torch.long)
        labels[good] = cluster_heights(off[good], cluster_gap)
        C = int(labels.max()) + 1
        centre = torch.stack([off[labels == c].median() for c in range(C)])
        for b in torch.nonzero(~good).flatten().tolist():  # too few points: the nearest cluster
            labels[b] = int((centre - off[b]).abs().argmin())
    offsets = torch.stack([(torch.cat([pts[b] for b in range(B) if labels[b] == c]) @ n).median() for c in range(C)])
    return n.expand(C, 3).clone(), offsets, labels
