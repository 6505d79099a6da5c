"""The open default backend: NAVER LABS' ``anny`` model (Apache-2.0 code, CC0 MakeHuman assets).

``anny`` ships its model data with the package and loads on CPU; this backend reads its rest mesh,
phenotype blend shapes, bone heads, skinning weights and COCO keypoint regressor once, converts
them to the SMPL model frame and evaluates them with the project's own forward kinematics and
linear blend skinning (pure torch; anny's warp kernels are never used).

Shape: 6 **standardised phenotype coordinates** ``z`` (gender, age, muscle, weight, height,
proportions), ``phenotype = mean + std * z`` with the adult prior of :data:`PRIOR_MEAN` /
:data:`PRIOR_STD`, so that ``z = 0`` is the mean adult, ``shape_prior(z) = sum(z**2)`` plays the
role of SMPL's ``sum(beta**2)``, and optimisers see unit-scale variables. Phenotypes are anny's
[0, 1] sliders (gender 0 male .. 1 female; age 0.77 = 18 years, 0.83 = 64 years); values outside
[0, 1] are clamped by anny (no extrapolation by default).

Skeleton: each of the 22 SMPL joints is the head of one anny bone (the feet: the mean of the five
toe bases) and each SMPL rotation drives that bone; the bones in between stay at rest (see
:data:`SMPL_TO_ANNY` and ``docs/body_models.md``). anny's rest pose is an A-pose with bent elbows;
the SMPL-convention rest (zero pose) is a T-pose obtained by rotating each upper arm and forearm
about the shoulder / elbow, by the smallest rotation, onto the body's +x (left) or -x (right) axis.

Frames: anny is z-up, faces -y, left = +x. The SMPL model frame (y-up, faces +z, left = +x) is
``(x, y, z)_smpl = (x, z, -y)_anny``.
"""

from __future__ import annotations

import contextlib
import logging
import time
from pathlib import Path

import torch
from torch import Tensor

from .._util import file_lock
from ..geometry import rotation_between
from .base import BodyModel, BodyOutput, keypoint_layout, local_rotmats
from .convention import rest_alignment, smpl_rest_joints
from .kinematics import forward_kinematics
from .lbs import blend_shapes, merge_weights, rigid_transforms, skin
from .skeleton import COCO17, NUM_JOINTS, SMPL_JOINTS, SMPL_PARENTS

log = logging.getLogger(__name__)

PHENOTYPES: tuple[str, ...] = ("gender", "age", "muscle", "weight", "height", "proportions")
# Moments of anny's WHO-calibrated SimpleShapeDistribution for adults (morphological age uniform
# in 18..64 years, gender uniform), 200k samples, seed 0; rounded.
PRIOR_MEAN: tuple[float, ...] = (0.5, 0.8, 0.35, 0.55, 0.37, 0.5)
PRIOR_STD: tuple[float, ...] = (0.29, 0.017, 0.28, 0.33, 0.078, 0.29)

_TOES = ("toe1-1", "toe2-1", "toe3-1", "toe4-1", "toe5-1")
# SMPL joint -> the anny bone(s) whose head it is and whose rotation it drives
SMPL_TO_ANNY: dict[str, tuple[str, ...]] = {
    "pelvis": ("root",),
    "left_hip": ("upperleg01.L",),
    "right_hip": ("upperleg01.R",),
    "spine1": ("spine03",),
    "left_knee": ("lowerleg01.L",),
    "right_knee": ("lowerleg01.R",),
    "spine2": ("spine02",),
    "left_ankle": ("foot.L",),
    "right_ankle": ("foot.R",),
    "spine3": ("spine01",),
    "left_foot": tuple(t + ".L" for t in _TOES),
    "right_foot": tuple(t + ".R" for t in _TOES),
    "neck": ("neck01",),
    "left_collar": ("clavicle.L",),
    "right_collar": ("clavicle.R",),
    "head": ("head",),
    "left_shoulder": ("upperarm01.L",),
    "right_shoulder": ("upperarm01.R",),
    "left_elbow": ("lowerarm01.L",),
    "right_elbow": ("lowerarm01.R",),
    "left_wrist": ("wrist.L",),
    "right_wrist": ("wrist.R",),
}
# anny (x, y, z) -> SMPL (x, z, -y): z-up/-y-forward to y-up/+z-forward, left stays +x
ANNY_TO_SMPL = ((1.0, 0.0, 0.0), (0.0, 0.0, 1.0), (0.0, -1.0, 0.0))
_J = {n: i for i, n in enumerate(SMPL_JOINTS)}
_TABLE_KEYS = ("gather", "const", "a0", "a1", "step", "last_segment", "base", "num_exposed")
assert [_J[f"{s}_{j}"] for j in ("shoulder", "elbow", "wrist") for s in ("left", "right")] == list(range(16, 22))


# joints whose A-pose -> T-pose correction is not the identity (L/R shoulders, elbows, wrists:
# the last six SMPL body joints), and their parents (L/R collars, shoulders, elbows)
ARM_JOINTS = slice(16, 22)
_ARM_PARENTS = list(SMPL_PARENTS[ARM_JOINTS])


def bone_segments(bone_labels: list[str], bone_parents: list[int]) -> list[int]:
    """The SMPL joint whose transform each anny bone follows: its own if driven, else its parent's."""
    driven = {b: _J[j] for j, bones in SMPL_TO_ANNY.items() for b in bones}
    seg: list[int] = []
    for label, parent in zip(bone_labels, bone_parents):
        if label in driven:
            seg.append(driven[label])
        elif parent < 0:
            raise ValueError(f"anny's root bone is {label!r}, expected 'root'")
        else:
            seg.append(seg[parent])
    return seg


def check_tree(bone_labels: list[str], bone_parents: list[int]) -> None:
    """Each driven bone's nearest driven ancestor must be its SMPL parent (else FK would differ)."""
    seg = bone_segments(bone_labels, bone_parents)
    index = {label: i for i, label in enumerate(bone_labels)}
    for j, bones in SMPL_TO_ANNY.items():
        for b in bones:
            parent = bone_parents[index[b]]
            want = SMPL_PARENTS[_J[j]]
            got = seg[parent] if parent >= 0 else -1
            if got != want:
                raise ValueError(f"anny bone {b!r} (SMPL {j}) follows SMPL joint {got}, expected parent {want}")


def tpose_from_apose(h: Tensor) -> tuple[Tensor, Tensor]:
    """The SMPL-convention T-pose rest joints and per-joint corrections from anny's A-pose joints.

    For each arm, the upper arm turns about the shoulder by ``R1 = rotation_between(elbow -
    shoulder, e)`` and the forearm about the elbow by ``R2 = rotation_between(R1 (wrist - elbow), e)``
    with ``e = +x`` (left) or ``-x`` (right); the hand follows the forearm. Everything else keeps
    anny's rest. Bone lengths are unchanged.

    Args:
        h (...x22x3): A-pose joints in the SMPL frame.
    Returns:
        ``(H (...x22x3), A (...x22x3x3))``: T-pose joints and each joint's global rotation from the
        A-pose to the T-pose (identity except upper arms, forearms and hands, the joints
        ``ARM_JOINTS``: products with ``A`` need only those six).
    """
    # joints 16..21 are (L, R) shoulders, elbows, wrists: the last six, so two slices do both arms
    sh, el, wr = h[..., 16:18, :], h[..., 18:20, :], h[..., 20:22, :]
    e = h.new_tensor([[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]])
    d1, d2 = el - sh, wr - el
    el_t = sh + d1.norm(dim=-1, keepdim=True) * e
    wr_t = el_t + d2.norm(dim=-1, keepdim=True) * e
    H = torch.cat([h[..., :18, :], el_t, wr_t], dim=-2)
    R1 = rotation_between(d1, e)
    R21 = rotation_between((R1 @ d2[..., None])[..., 0], e) @ R1
    eye = torch.eye(3, dtype=h.dtype, device=h.device).expand(*h.shape[:-2], 16, 3, 3)
    return H, torch.cat([eye, R1, R21, R21], dim=-3)


def tpose_joints(h: Tensor) -> Tensor:
    """Only the T-pose joints of :func:`tpose_from_apose` (the fast path needs no rotation)."""
    sh, el, wr = h[..., 16:18, :], h[..., 18:20, :], h[..., 20:22, :]
    e = h.new_tensor([[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]])
    el_t = sh + (el - sh).norm(dim=-1, keepdim=True) * e
    wr_t = el_t + (wr - el).norm(dim=-1, keepdim=True) * e
    return torch.cat([h[..., :18, :], el_t, wr_t], dim=-2)


def apose_local_rotmats(R: Tensor, A: Tensor) -> Tensor:
    """SMPL-convention local rotations (about the T-pose) -> local rotations about the A-pose.

    With ``G_j`` the T-pose FK rotations, the A-pose FK must give ``G_j A_j``; hence
    ``L_j = A_parent^T R_j A_j``. ``A`` is the identity outside the arms, whose parents
    (collars, shoulders, elbows) are in the arms or have ``A = I``: only the six arm joints change.

    Args:
        R (...x22x3x3): SMPL local rotations.
        A (...x22x3x3): corrections from :func:`tpose_from_apose`.
    Returns:
        (...x22x3x3) local rotations to pose anny's A-pose rest with.
    """
    Ap = A[..., _ARM_PARENTS, :, :]
    return _on_arms(R, lambda R_arm: Ap.transpose(-1, -2) @ R_arm @ A[..., ARM_JOINTS, :, :])


def apply_arm_corrections(G: Tensor, A: Tensor) -> Tensor:
    """``G_j A_j`` for every joint (...x22x3x3), multiplying only the arm joints (``A = I`` elsewhere)."""
    return _on_arms(G, lambda G_arm: G_arm @ A[..., ARM_JOINTS, :, :])


def _on_arms(M: Tensor, fn) -> Tensor:
    """Per-joint matrices (...x22x3x3) with ``fn`` applied to the arm joints only (split, not
    sliced, so the backward concatenates instead of zero-filling); the rest broadcast along."""
    rest, arm = torch.split(M, [ARM_JOINTS.start, NUM_JOINTS - ARM_JOINTS.start], dim=-3)
    arm = fn(arm)
    return torch.cat([rest.expand(*arm.shape[:-3], -1, 3, 3), arm], dim=-3)


def phenotype_tables(mask: Tensor, extrapolate: bool = False) -> dict[str, Tensor]:
    """Tables for :func:`phenotype_coefficients` from anny's blend-shape mask (Kx26).

    Each of anny's phenotype blend shapes ``k`` is weighted by a product of piecewise-linear
    interpolation weights, one per phenotype feature in its mask row. The fixed features (cup size
    and firmness at 0.5, the three races at 1/3) fold into a constant per blend shape; the six
    exposed phenotypes contribute gathered factors.
    """
    from anny.models.model_data import PHENOTYPE_VARIATIONS  # lazy: anny only when the anny backend is built
    from anny.models.phenotype import make_phenotype_anchors  # lazy: anny only when the anny backend is built
    from anny.utils.interpolation import linear_interpolation_coefficients  # lazy: anny only when the anny backend is built

    anchors = make_phenotype_anchors(torch.float64)
    slots, offset = {}, 0
    for feature, variations in PHENOTYPE_VARIATIONS.items():
        slots[feature] = list(range(offset, offset + len(variations)))
        offset += len(variations)
    const = torch.ones(offset, dtype=torch.float64)
    const[slots["race"]] = 1.0 / 3.0
    for feature in ("cupsize", "firmness"):
        const[slots[feature]] = linear_interpolation_coefficients(torch.tensor([0.5], dtype=torch.float64), anchors[feature])[0]
    exposed = [i for f in PHENOTYPES for i in slots[f]]  # position in the exposed vector -> 26-slot
    where = {slot: k for k, slot in enumerate(exposed)}
    ones = len(exposed)  # index of a constant 1
    rows, consts = [], []
    for row in mask:
        on = [int(i) for i in torch.nonzero(row).flatten()]
        consts.append(float(torch.prod(const[[i for i in on if i not in where]])) if on else 1.0)
        rows.append([where[i] for i in on if i in where])
    width = max(len(r) for r in rows)
    gather = torch.tensor([r + [ones] * (width - len(r)) for r in rows], dtype=torch.long)
    a0 = torch.stack([anchors[f][0] for f in PHENOTYPES])
    a1 = torch.stack([anchors[f][-1] for f in PHENOTYPES])
    n = torch.tensor([len(anchors[f]) for f in PHENOTYPES])
    step = (a1 - a0) / (n - 1)
    for f in PHENOTYPES:
        if not torch.allclose(torch.diff(anchors[f]), step[PHENOTYPES.index(f)].expand(len(anchors[f]) - 1)):
            raise RuntimeError(f"anny's {f} anchors are not evenly spaced")
    base = torch.tensor([exposed.index(slots[f][0]) for f in PHENOTYPES])
    return dict(gather=gather, const=torch.tensor(consts, dtype=torch.float64), a0=a0, a1=a1, step=step,
                last_segment=n - 2, base=base, num_exposed=torch.tensor(ones))


def phenotype_coefficients(p: Tensor, tables: dict[str, Tensor], extrapolate: bool = False) -> Tensor:
    """anny's phenotype blend-shape weights (NxK) from phenotype values (Nx6), vectorised.

    Same values as ``anny.models.phenotype.phenotype_blendshape_weights`` with the other
    phenotypes at their defaults (tested); values are clamped to the anchors' range unless
    ``extrapolate``. At an interior anchor the gradient is the right-sided one (anny: left-sided).
    A NaN value makes its row's weights NaN (so a line-search trial point with a NaN shape gives a
    NaN loss, which the optimiser rejects, instead of an out-of-range index).
    """
    a0, a1, step = tables["a0"], tables["a1"], tables["step"]
    if not extrapolate:
        p = torch.where(p < a0, a0, p)
        p = torch.where(p > a1, a1, p)
    t = (p - a0) / step
    seg = torch.minimum(t.detach().floor().clamp_min(0), tables["last_segment"].to(t.dtype))
    seg = torch.nan_to_num(seg, nan=0.0)  # a NaN value gives NaN weights (alpha), not a wild index
    alpha = t - seg
    lo = tables["base"] + seg.long()
    n = int(tables["num_exposed"])
    v = p.new_zeros(p.shape[0], n + 1)
    v[:, n] = 1.0
    v = v.scatter_add(1, lo, 1.0 - alpha).scatter_add(1, lo + 1, alpha)
    gather = tables["gather"]
    g = v.index_select(1, gather.flatten()).unflatten(1, gather.shape)  # (N, K, width)
    w = g[..., 0]
    for i in range(1, g.shape[-1]):
        w = w * g[..., i]
    return w * tables["const"]


def smpl_transfer(rest: Tensor, smpl_rest: Tensor) -> tuple[Tensor, Tensor]:
    """The constant transfer of SMPL-convention rotations onto anny's rest skeleton.

    Args:
        rest (22x3): anny's SMPL-convention (T-pose) rest joints; smpl_rest (22x3): SMPL's.
    Returns:
        ``(Q (22x3x3), delta (3,))``: ``Q = rest_alignment(rest, smpl_rest)`` (each anny bone onto
        SMPL's bone direction) except at the root, which keeps SMPL's rest orientation (``Q_0 = I``:
        both rests stand in the model frame; the pelvis' bones cannot all be aligned -- the hips are
        45 deg off in elevation -- and their least-squares rotation only tilts the pelvis by 9 deg,
        0.5 mm worse in PA-MPJPE on the skeleton truth, docs/benchmarks.md); and the root-frame offset
        ``delta`` that puts anny's hip centre where SMPL's is (anny's pelvis joint sits 1.5 cm above
        its hips, SMPL's 9 cm).
    """
    Q = rest_alignment(rest, smpl_rest)
    Q[0] = torch.eye(3, dtype=Q.dtype)
    hips = [_J["left_hip"], _J["right_hip"]]
    hip_smpl = smpl_rest[hips].mean(0) - smpl_rest[0]
    hip_anny = rest[hips].mean(0) - rest[0]
    return Q, hip_smpl - Q[0] @ hip_anny


class AnnyBody(BodyModel):
    """anny behind the SMPL-convention interface; see the module docstring."""

    name = "anny"
    num_shape = len(PHENOTYPES)

    def __init__(
        self,
        prior_mean=PRIOR_MEAN,
        prior_std=PRIOR_STD,
        extrapolate_phenotypes: bool = False,
        dtype: torch.dtype = torch.float32,
    ):
        super().__init__()
        t0 = time.perf_counter()
        import anny  # lazy: anny only when the anny backend is built
        from anny.paths import get_anny_cache_path  # lazy: anny only when the anny backend is built

        cache = get_anny_cache_path()
        # the first load on a machine builds anny's cache (~1 min) and writes it non-atomically: one
        # process at a time, so parallel jobs (e.g. the demo's first Snakemake jobs) wait and then read it
        with file_lock(Path(cache) / "slahmr-build.lock") if cache is not None else contextlib.nullcontext():
            model = anny.Anny(
                rig="anny", topology="anny", phenotypes="default", local_changes="none", facial_actions="none",
                skinning_method="lbs", extrapolate_phenotypes=extrapolate_phenotypes,
            ).to(torch.float64)
        if tuple(model.phenotype_labels) != PHENOTYPES:
            raise RuntimeError(f"anny's phenotypes are {model.phenotype_labels}, expected {PHENOTYPES}")
        labels, parents = list(model.bone_labels), [int(p) for p in model.bone_parents]
        check_tree(labels, parents)
        self.load_seconds = time.perf_counter() - t0
        f64 = dict(dtype=torch.float64)
        C = torch.tensor(ANNY_TO_SMPL, **f64)
        to_smpl = lambda x: x @ C.T  # noqa: E731

        index = {label: i for i, label in enumerate(labels)}
        Jsel = torch.zeros(NUM_JOINTS, len(labels), **f64)
        for j, bones in SMPL_TO_ANNY.items():
            for b in bones:
                Jsel[_J[j], index[b]] = 1.0 / len(bones)
        seg = torch.tensor(bone_segments(labels, parents))
        template = to_smpl(model.template_vertices)
        dirs = to_smpl(model.blendshapes).permute(1, 2, 0).contiguous()  # (V, 3, C)
        weights = merge_weights(model.dense_vertex_bone_weights.to(torch.float64), seg, NUM_JOINTS)
        kp_w = anny.KeypointsRegressor.coco(model, labels=list(COCO17)).regression_weights.to(torch.float64)
        kp_w = kp_w / kp_w.sum(1, keepdim=True)  # rows sum to 1 within 1e-3 as shipped; exactly here

        self.register_buffer("template", template)
        self.register_buffer("dirs", dirs)
        self.register_buffer("weights", weights)
        self.register_buffer("bone_heads", to_smpl(model.template_bone_heads))
        self.register_buffer("bone_head_dirs", to_smpl(model.bone_heads_blendshapes).permute(1, 2, 0).contiguous())
        self.register_buffer("joint_select", Jsel)
        # the 22 A-pose joints as a direct linear map of the blend-shape coefficients (fast path)
        self.register_buffer("joint_template", Jsel @ self.bone_heads)
        self.register_buffer("joint_dirs", torch.einsum("jb,bkc->jkc", Jsel, self.bone_head_dirs))
        # COCO keypoints of the skinned mesh = sum_j [G'_j (m_kj - s_kj h_j) + s_kj X_j] with the
        # keypoint-weighted moments s_kj = sum_v W_kv w_vj and m_kj = sum_v W_kv w_vj v_v (exact)
        kw = kp_w[:, :, None] * weights[None]  # (K, V, 22)
        self.register_buffer("kp_weights", kp_w)
        self.register_buffer("kp_s", kw.sum(1))
        self.register_buffer("kp_m", torch.einsum("kvj,vd->kjd", kw, template))
        self.register_buffer("kp_m_dirs", torch.einsum("kvj,vdc->kjdc", kw, dirs))
        self.register_buffer("phenotype_mask", model.stacked_phenotype_blend_shapes_mask.to(torch.float64))
        for k, v in phenotype_tables(self.phenotype_mask).items():
            self.register_buffer(f"pheno_{k}", v)
        proj = model.phenotype_blendshape_projection
        self.register_buffer("phenotype_projection", None if proj is None else proj.to(torch.float64))
        self.register_buffer("prior_mean", torch.tensor(prior_mean, **f64))
        self.register_buffer("prior_std", torch.tensor(prior_std, **f64))
        self.register_buffer("_faces", model.faces.to(torch.long).clone())
        self.extrapolate_phenotypes = bool(extrapolate_phenotypes)
        self.bone_labels = labels
        self.bone_parents = parents
        if (self.prior_std <= 0).any() or self.prior_mean.shape != (6,) or self.prior_std.shape != (6,):
            raise ValueError("anny prior_mean/prior_std must be 6 numbers, std > 0")
        Q, delta = smpl_transfer(self.rest_joints(self.mean_shape()), torch.from_numpy(smpl_rest_joints()))
        self.register_buffer("smpl_Q", Q)
        self.register_buffer("smpl_delta", delta)
        del model
        self.to(dtype)
        self.init_seconds = time.perf_counter() - t0
        log.info("anny body model ready in %.1f s (anny load %.1f s)", self.init_seconds, self.load_seconds)

    # ------------------------------------------------------------------ shape

    @property
    def faces(self) -> Tensor:
        return self._faces

    def mean_shape(self) -> Tensor:
        return self.prior_mean.new_zeros(self.num_shape)

    def shape_prior(self, shape: Tensor) -> Tensor:
        return (self._z(shape) ** 2).sum(-1)

    def phenotypes(self, shape: Tensor) -> Tensor:
        """Standardised shape (...x6) -> anny phenotype values (...x6), in :data:`PHENOTYPES` order."""
        return self.prior_mean + self.prior_std * self._z(shape)

    def shape_from_phenotypes(self, phenotypes: Tensor) -> Tensor:
        """anny phenotype values (...x6) -> standardised shape (...x6)."""
        return (phenotypes - self.prior_mean) / self.prior_std

    def _z(self, shape: Tensor) -> Tensor:
        if shape.shape[-1] != self.num_shape:
            raise ValueError(f"anny: shape must be (..., {self.num_shape}) (standardised {PHENOTYPES}), got {tuple(shape.shape)}")
        return shape

    def blend_coefficients(self, shape: Tensor) -> Tensor:
        """Standardised shape (...x6) -> anny's blend-shape coefficients (...xC) (piecewise linear)."""
        p = self.phenotypes(shape)
        tables = {k: getattr(self, f"pheno_{k}") for k in _TABLE_KEYS}
        w = phenotype_coefficients(p.reshape(-1, self.num_shape), tables, self.extrapolate_phenotypes)
        if self.phenotype_projection is not None:
            w = w @ self.phenotype_projection
        return w.reshape(*shape.shape[:-1], w.shape[-1])

    def apose_joints(self, shape: Tensor) -> Tensor:
        """anny's own rest (A-pose) joints in the SMPL frame, (...x22x3)."""
        return blend_shapes(self.joint_template, self.joint_dirs, self.blend_coefficients(shape))

    def rest_joints(self, shape: Tensor) -> Tensor:
        """The SMPL-convention (T-pose) rest joints, (...x22x3); ``[..., 0, :]`` is J0."""
        return tpose_joints(self.apose_joints(shape))

    def smpl_alignment(self) -> tuple[Tensor, Tensor]:
        """The transfer of a tracker's SMPL-convention pose (:func:`smpl_transfer` at the mean shape)."""
        return self.smpl_Q, self.smpl_delta

    # ------------------------------------------------------------------ evaluation

    def forward(self, root_orient, pose_body, trans, shape, *, keypoints=True, vertices=False) -> BodyOutput:
        """Full path: all bone heads and the rest mesh from the blend shapes, FK of anny's A-pose
        rest with the corrected rotations (:func:`apose_local_rotmats`), skinning of every vertex
        when ``vertices`` (keypoints are then regressed from the skinned mesh)."""
        coeffs = self.blend_coefficients(shape)
        G, X, h = self.apose_transforms(root_orient, pose_body, coeffs)
        t = trans[..., None, :]
        out = BodyOutput(joints=X + t)
        if vertices:
            rest = blend_shapes(self.template, self.dirs, coeffs)
            out.vertices = skin(rest, self.weights, rigid_transforms(G, X, h)) + t
        if keypoints:
            if out.vertices is not None:
                out.keypoints = torch.einsum("kv,...vd->...kd", self.kp_weights, out.vertices)
            else:
                out.keypoints = self._keypoints_from_transforms(coeffs, h, G, X) + t
        return out

    def apose_transforms(self, root_orient: Tensor, pose_body: Tensor, coeffs: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """Per-joint rigid motion of anny's A-pose rest, from all bone heads (the full path).

        Returns ``(G (...x22x3x3), X (...x22x3), h (...x22x3))``: a rest point ``x`` of joint
        ``j``'s segment goes to ``G_j (x - h_j) + X_j`` (before ``trans``); ``h`` are the A-pose
        joints. ``coeffs`` are :meth:`blend_coefficients`.
        """
        heads = blend_shapes(self.bone_heads, self.bone_head_dirs, coeffs)
        h = torch.einsum("jb,...bk->...jk", self.joint_select, heads)
        _, A = tpose_from_apose(h)
        R = local_rotmats(root_orient, pose_body)
        G, X = forward_kinematics(apose_local_rotmats(R, A), h, SMPL_PARENTS)
        return G, X, h

    def _keypoints_from_transforms(self, coeffs: Tensor, h: Tensor, G: Tensor, X: Tensor) -> Tensor:
        """COCO-17 of the skinned mesh from the per-joint A-pose transforms, without skinning it."""
        m = self.kp_m + torch.einsum("...c,kjdc->...kjd", coeffs, self.kp_m_dirs)  # (..., K, 22, 3)
        n = m - self.kp_s[..., None] * h[..., None, :, :]
        return torch.einsum("...jab,...kjb->...ka", G, n) + torch.einsum("kj,...jd->...kd", self.kp_s, X)

    def joints(self, root_orient, pose_body, trans, shape) -> Tensor:
        """Fast path: FK of the T-pose rest joints (22 bone heads, a linear map of the coefficients)."""
        _, X = forward_kinematics(local_rotmats(root_orient, pose_body), self.rest_joints(shape), SMPL_PARENTS)
        return X + trans[..., None, :]

    def keypoints(self, root_orient, pose_body, trans, shape, layout: str = "coco17") -> Tensor:
        """Fast path: the skinned mesh's COCO keypoints from 22 transforms and per-shape moments."""
        return keypoint_layout(self.joints_keypoints(root_orient, pose_body, trans, shape)[1], layout)

    def joints_keypoints(self, root_orient, pose_body, trans, shape) -> tuple[Tensor, Tensor]:
        """Fast path for both: one FK of the T-pose rest joints gives the joints and the keypoints."""
        coeffs = self.blend_coefficients(shape)
        h = blend_shapes(self.joint_template, self.joint_dirs, coeffs)
        H, A = tpose_from_apose(h)
        G, X = forward_kinematics(local_rotmats(root_orient, pose_body), H, SMPL_PARENTS)
        t = trans[..., None, :]
        return X + t, self._keypoints_from_transforms(coeffs, h, apply_arm_corrections(G, A), X) + t
