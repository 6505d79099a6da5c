"""Exact SMPL-H / SMPL backends from user-supplied model files (never downloaded).

* ``smplh``: the AMASS/HuMoR "extended SMPL+H" ``model.npz`` that SLAHMR uses (16 betas, 52
  joints): keys ``v_template (6890,3)``, ``shapedirs (6890,3,16)``, ``posedirs (6890,3,459)``,
  ``J_regressor (52,6890)``, ``kintree_table (2,52)``, ``weights (6890,52)``, ``f (13776,3)``.
* ``smpl``: the gendered SMPL ``.pkl`` models (10 betas, 24 joints; EgoBody / 3DPW ground truth),
  read with latin1 encoding and without chumpy (chumpy arrays are unpickled into stand-ins and
  their ``x`` array is taken; only an exact list of numpy / scipy.sparse globals may appear in the
  file: :mod:`slahmr.safe_pickle`).

The body pose drives joints 1..21; the hand joints (SMPL-H 22..51, SMPL 22..23) stay at the
identity, so their skinning weights are merged into the wrists and their pose features are zero:
the result equals the full model with flat hands (``smplx`` with zero hand pose, ``flat_hand_mean``).

Joints are the SMPL joints of the shaped rest mesh posed by forward kinematics, as in ``smplx``:
the fast path evaluates ``J(beta) = J_regressor (v_template + shapedirs beta)`` as a 22-joint
linear map of the betas and never touches a vertex.

COCO-17 keypoints: nose, eyes and ears are the mesh vertices the official code selects
(``smplx.vertex_ids['smplh']``: nose 332, eyes 2800/6260, ears 583/4071); shoulders .. ankles are
joints; the hips are re-synthesised as in the official 2D loss (:func:`~slahmr.body.lbs.resynthesise_hips`),
because the detector's hips (ViTPose, mapped to OpenPose 9/12) are not SMPL's hip joints.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import torch
from torch import Tensor

from .. import ConfigError, InputError, safe_pickle
from ..safe_pickle import NUMPY_GLOBALS
from .base import BodyModel, BodyOutput, keypoint_layout, local_rotmats
from .kinematics import forward_kinematics
from .lbs import blend_shapes, merge_weights, pose_features, resynthesise_hips, rigid_transforms, skin
from .skeleton import NUM_BODY_JOINTS, NUM_JOINTS, SMPL_JOINTS, SMPL_PARENTS

log = logging.getLogger(__name__)

NUM_VERTICES = 6890
MODEL_JOINTS = {"smplh": 52, "smpl": 24}
DEFAULT_BETAS = {"smplh": 16, "smpl": 10}
REQUIRED_KEYS = ("v_template", "shapedirs", "posedirs", "J_regressor", "kintree_table", "weights", "f")
# smplx.vertex_ids['smplh'], in COCO-17 order: nose, left eye, right eye, left ear, right ear
FACE_VERTEX_IDS = (332, 2800, 6260, 583, 4071)
# rows of J_regressor_h36m.npy (17 H36M joints) giving the 14-joint evaluation protocol (reference §5.1)
H36M_TO_EVAL14 = (6, 5, 4, 1, 2, 3, 16, 15, 14, 11, 12, 13, 8, 10)
_J = {n: i for i, n in enumerate(SMPL_JOINTS)}
# COCO-17 slots 5..16 taken from the SMPL joints (hips 11/12 are re-synthesised)
_COCO_FROM_JOINTS = tuple(
    _J[n]
    for n in ("left_shoulder", "right_shoulder", "left_elbow", "right_elbow", "left_wrist", "right_wrist")
)
_COCO_LEGS = tuple(_J[n] for n in ("left_knee", "right_knee", "left_ankle", "right_ankle"))


# --------------------------------------------------------------------------- file reading


def resolve_model_file(model_path: str | Path | None, backend: str, gender: str = "neutral") -> Path:
    """The model file a config points at: a file, or a folder in the AMASS / smplx layout.

    ``smplh``: ``<folder>/<gender>/model.npz`` or ``<folder>/model.npz``;
    ``smpl``: ``<folder>/SMPL_<GENDER>.pkl`` or ``<folder>/<gender>/model.pkl``.
    """
    if not model_path:
        raise ConfigError(
            f"body.backend={backend} needs body.model_path (the {backend.upper()} model file; "
            "it is never downloaded: get it from the model's licensor)"
        )
    p = Path(model_path).expanduser()
    if p.is_file():
        return p
    if p.is_dir():
        if backend == "smplh":
            cands = [p / gender / "model.npz", p / "model.npz"]
        else:
            cands = [p / f"SMPL_{gender.upper()}.pkl", p / gender / "model.pkl", p / f"SMPL_{gender.upper()}.npz"]
        for c in cands:
            if c.is_file():
                return c
        raise InputError(f"{p}: no {backend} model for gender {gender!r} in this folder (looked for {', '.join(c.name if c.parent == p else str(c.relative_to(p)) for c in cands)})")
    raise InputError(f"{p}: body model file not found")


# exact globals an SMPL pickle may name: numpy arrays (slahmr.safe_pickle) and SMPL's sparse J_regressor
_PICKLE_ALLOWED = NUMPY_GLOBALS | frozenset(
    (f"scipy.sparse{sub}", cls) for sub in (".csc", "._csc", ".csr", "._csr") for cls in ("csc_matrix", "csr_matrix")
)


class _ChumpyStandIn:
    """Stands in for a chumpy object while unpickling; keeps its state (the array is ``x``)."""

    def __init__(self, *args, **kwargs):
        self.__dict__["_args"] = args

    def __setstate__(self, state):
        self.__dict__.update(state if isinstance(state, dict) else {"_state": state})


def _chumpy_stand_in(module: str, name: str) -> type | None:
    """chumpy classes become stand-ins (chumpy is not needed, and none of its code runs)."""
    return type(name, (_ChumpyStandIn,), {}) if module.split(".")[0] == "chumpy" else None


def _as_array(value, path: Path, key: str) -> np.ndarray:
    if isinstance(value, _ChumpyStandIn):
        x = value.__dict__.get("x")
        if not isinstance(x, np.ndarray):
            raise InputError(
                f"{path}: key {key!r} is a derived chumpy expression ({type(value).__name__}); "
                "re-save the model with plain numpy arrays"
            )
        value = x
    if hasattr(value, "toarray"):  # scipy sparse (SMPL's J_regressor)
        value = value.toarray()
    try:
        return np.asarray(value)
    except Exception as e:  # noqa: BLE001 - any unconvertible object is a bad file
        raise InputError(f"{path}: key {key!r} is not an array ({type(value).__name__}): {e}") from None


def read_model_file(path: str | Path) -> dict[str, np.ndarray]:
    """The arrays of an SMPL/SMPL-H model file (``.npz`` or chumpy-free ``.pkl``), by key."""
    path = Path(path)
    try:
        if path.suffix == ".npz":
            with np.load(path, allow_pickle=False) as z:
                raw = {k: z[k] for k in z.files}
        else:
            raw = safe_pickle.load(path, "body model file", _PICKLE_ALLOWED, _chumpy_stand_in)
    except FileNotFoundError:
        raise InputError(f"{path}: body model file not found") from None
    except (OSError, ValueError) as e:
        raise InputError(f"{path}: not a readable body model file ({type(e).__name__}: {e})") from None
    if not isinstance(raw, dict):
        raise InputError(f"{path}: expected a dict of arrays, found {type(raw).__name__}")
    missing = [k for k in REQUIRED_KEYS if k not in raw]
    if missing:
        raise InputError(f"{path}: missing key(s) {', '.join(missing)} (has: {', '.join(sorted(map(str, raw)))})")
    return {k: _as_array(raw[k], path, k) for k in REQUIRED_KEYS}


def validate_model_arrays(a: dict[str, np.ndarray], path: str | Path, backend: str) -> dict[str, np.ndarray]:
    """Check keys' shapes against the official layout; returns float64/int64 arrays."""
    J = MODEL_JOINTS[backend]
    V = NUM_VERTICES

    def check(key, ok, expected):
        if not ok:
            raise InputError(f"{path}: key {key!r} has shape {tuple(a[key].shape)}, expected {expected} for {backend}")

    check("v_template", a["v_template"].shape == (V, 3), f"({V}, 3)")
    sd = a["shapedirs"]
    check("shapedirs", sd.ndim == 3 and sd.shape[:2] == (V, 3) and sd.shape[2] >= 1, f"({V}, 3, S)")
    check("posedirs", a["posedirs"].shape == (V, 3, 9 * (J - 1)), f"({V}, 3, {9 * (J - 1)})")
    check("J_regressor", a["J_regressor"].shape == (J, V), f"({J}, {V})")
    check("kintree_table", a["kintree_table"].shape == (2, J), f"(2, {J})")
    check("weights", a["weights"].shape == (V, J), f"({V}, {J})")
    f = a["f"]
    check("f", f.ndim == 2 and f.shape[1] == 3 and f.size > 0, "(F, 3)")
    out = {k: np.asarray(v, np.float64) for k, v in a.items() if k not in ("kintree_table", "f")}
    out["f"] = np.asarray(f, np.int64)
    if out["f"].min() < 0 or out["f"].max() >= V:
        raise InputError(f"{path}: key 'f' has vertex indices outside [0, {V})")
    parents = np.asarray(a["kintree_table"][0], np.int64).copy()
    parents[0] = -1
    if tuple(int(p) for p in parents[:NUM_JOINTS]) != SMPL_PARENTS:
        raise InputError(f"{path}: key 'kintree_table' does not start with the SMPL body tree {SMPL_PARENTS}")
    if any(not 0 <= p < j for j, p in enumerate(parents) if j > 0):
        raise InputError(f"{path}: key 'kintree_table' has a parent that does not precede its child")
    out["parents"] = parents
    for k in ("v_template", "shapedirs", "posedirs", "J_regressor", "weights"):
        if not np.isfinite(out[k]).all():
            raise InputError(f"{path}: key {k!r} has non-finite values")
    return out


def read_h36m_regressor(path: str | Path) -> np.ndarray:
    """``J_regressor_h36m.npy`` (17, 6890) -> the 14 evaluation rows (14, 6890)."""
    path = Path(path)
    try:
        R = np.load(path, allow_pickle=False)
    except FileNotFoundError:
        raise InputError(f"{path}: H36M joint regressor not found") from None
    except (OSError, ValueError) as e:
        raise InputError(f"{path}: not a readable .npy array ({e})") from None
    if R.shape != (17, NUM_VERTICES):
        raise InputError(f"{path}: H36M regressor has shape {R.shape}, expected (17, {NUM_VERTICES})")
    return np.asarray(R, np.float64)[list(H36M_TO_EVAL14)]


# --------------------------------------------------------------------------- the model


def _body_owner(parents: np.ndarray) -> torch.Tensor:
    """Per model joint, the body joint (0..21) whose transform it shares (hands -> wrists)."""
    owner = []
    for j in range(len(parents)):
        k = j
        while k >= NUM_JOINTS:
            k = int(parents[k])
        owner.append(k)
    return torch.tensor(owner, dtype=torch.long)


class SMPLBody(BodyModel):
    """SMPL-H (``smplh``) or SMPL (``smpl``) from model arrays; see the module docstring."""

    def __init__(
        self,
        arrays: dict[str, np.ndarray],
        backend: str = "smplh",
        num_betas: int | None = None,
        h36m_regressor: np.ndarray | None = None,
        source: str = "",
        dtype: torch.dtype = torch.float32,
    ):
        super().__init__()
        if backend not in MODEL_JOINTS:
            raise ConfigError(f"unknown SMPL backend {backend!r}; expected one of {sorted(MODEL_JOINTS)}")
        self.name = backend
        self.source = source
        a = arrays
        S_file = a["shapedirs"].shape[2]
        S = DEFAULT_BETAS[backend] if num_betas is None else int(num_betas)
        if not 1 <= S <= S_file:
            raise ConfigError(f"{source}: num_betas={S} but the model has {S_file} shape components")
        self.num_shape = S
        f64 = lambda x: torch.as_tensor(np.ascontiguousarray(x), dtype=torch.float64)  # noqa: E731
        v_template = f64(a["v_template"])
        shapedirs = f64(a["shapedirs"][:, :, :S])
        J_reg = f64(a["J_regressor"][:NUM_JOINTS])
        self.register_buffer("v_template", v_template)
        self.register_buffer("shapedirs", shapedirs)
        # only the body joints' pose features can be non-zero (hands stay at the identity)
        self.register_buffer("posedirs", f64(a["posedirs"][:, :, : 9 * NUM_BODY_JOINTS]))
        self.register_buffer("J_regressor", J_reg)
        self.register_buffer("J_template", J_reg @ v_template)
        self.register_buffer("J_dirs", torch.einsum("jv,vkc->jkc", J_reg, shapedirs))
        owner = _body_owner(a["parents"])
        self.register_buffer("weights", merge_weights(f64(a["weights"]), owner, NUM_JOINTS))
        self.register_buffer("face_vertex_ids", torch.tensor(FACE_VERTEX_IDS, dtype=torch.long))
        self.register_buffer("_faces", torch.as_tensor(a["f"], dtype=torch.long))
        if h36m_regressor is not None:
            cols = np.flatnonzero(np.abs(h36m_regressor).sum(0) > 0)
            self.register_buffer("h36m_vertex_ids", torch.as_tensor(cols, dtype=torch.long))
            self.register_buffer("h36m_weights", f64(h36m_regressor[:, cols]))
        else:
            self.h36m_vertex_ids = None
            self.h36m_weights = None
        self.to(dtype)

    @classmethod
    def from_files(
        cls,
        model_path: str | Path,
        backend: str = "smplh",
        gender: str = "neutral",
        num_betas: int | None = None,
        h36m_regressor: str | Path | None = None,
        dtype: torch.dtype = torch.float32,
    ) -> SMPLBody:
        path = resolve_model_file(model_path, backend, gender)
        arrays = validate_model_arrays(read_model_file(path), path, backend)
        h36m = read_h36m_regressor(h36m_regressor) if h36m_regressor else None
        log.info("loaded %s body model %s", backend, path)
        return cls(arrays, backend=backend, num_betas=num_betas, h36m_regressor=h36m, source=str(path), dtype=dtype)

    # ------------------------------------------------------------------ interface

    @property
    def faces(self) -> Tensor:
        return self._faces

    def mean_shape(self) -> Tensor:
        return self.v_template.new_zeros(self.num_shape)

    def shape_prior(self, shape: Tensor) -> Tensor:
        return (self._betas(shape) ** 2).sum(-1)

    def rest_joints(self, shape: Tensor) -> Tensor:
        return blend_shapes(self.J_template, self.J_dirs, self._betas(shape))

    def smpl_pelvis(self, betas: Tensor) -> Tensor:
        """The tracker's rest pelvis from this model at the tracker's ``betas`` (...x10): the
        first ``num_shape`` of them (zeros beyond 10)."""
        n = min(betas.shape[-1], self.num_shape)
        b = betas.new_zeros(*betas.shape[:-1], self.num_shape)
        b[..., :n] = betas[..., :n]
        return self.rest_joints(b.to(self.J_template.dtype))[..., 0, :].to(betas.dtype)

    def _betas(self, shape: Tensor) -> Tensor:
        if shape.shape[-1] != self.num_shape:
            raise ValueError(f"{self.name}: shape must be (..., {self.num_shape}), got {tuple(shape.shape)}")
        return shape

    def _posed(self, R: Tensor, rest: Tensor) -> tuple[Tensor, Tensor]:
        return forward_kinematics(R, rest, SMPL_PARENTS)

    def _skin_subset(self, ids: Tensor, betas: Tensor, R: Tensor, transforms: Tensor) -> Tensor:
        """Posed positions of a few vertices (shape and pose blend shapes, LBS), (...xNx3)."""
        v = blend_shapes(self.v_template[ids], self.shapedirs[ids], betas)
        v = v + torch.einsum("...p,nkp->...nk", pose_features(R[..., 1:, :, :]), self.posedirs[ids])
        return skin(v, self.weights[ids], transforms)

    def _coco(self, face_points: Tensor, joints: Tensor) -> Tensor:
        """COCO-17 from the 5 face vertices and the posed joints (hips re-synthesised)."""
        lh, rh = resynthesise_hips(joints[..., _J["left_hip"], :], joints[..., _J["right_hip"], :], joints[..., 0, :])
        face_points = face_points.expand(*joints.shape[:-2], 5, 3)
        return torch.cat(
            [face_points, joints[..., list(_COCO_FROM_JOINTS), :], lh[..., None, :], rh[..., None, :], joints[..., list(_COCO_LEGS), :]],
            dim=-2,
        )

    def forward(self, root_orient, pose_body, trans, shape, *, keypoints=True, vertices=False) -> BodyOutput:
        """Full evaluation: shaped rest mesh -> regressed joints -> FK -> skinning (as smplx)."""
        betas = self._betas(shape)
        R = local_rotmats(root_orient, pose_body)
        v_shaped = blend_shapes(self.v_template, self.shapedirs, betas)
        rest = torch.einsum("jv,...vk->...jk", self.J_regressor, v_shaped)
        G, X = self._posed(R, rest)
        out = BodyOutput(joints=X + trans[..., None, :])
        if vertices or keypoints:
            T = rigid_transforms(G, X, rest)
        if vertices:
            v_posed = v_shaped + torch.einsum("...p,nkp->...nk", pose_features(R[..., 1:, :, :]), self.posedirs)
            out.vertices = skin(v_posed, self.weights, T) + trans[..., None, :]
        if keypoints:
            if out.vertices is not None:
                face = out.vertices[..., self.face_vertex_ids, :]
            else:
                face = self._skin_subset(self.face_vertex_ids, betas, R, T) + trans[..., None, :]
            out.keypoints = self._coco(face, out.joints)
        return out

    def joints(self, root_orient, pose_body, trans, shape) -> Tensor:
        """Fast path: FK of ``J(beta)`` (a 22-joint linear map of the betas); no vertex is touched."""
        _, X = self._posed(local_rotmats(root_orient, pose_body), self.rest_joints(shape))
        return X + trans[..., None, :]

    def keypoints(self, root_orient, pose_body, trans, shape, layout: str = "coco17") -> Tensor:
        """Fast path: joints plus the 5 face vertices skinned alone."""
        return keypoint_layout(self.joints_keypoints(root_orient, pose_body, trans, shape)[1], layout)

    def joints_keypoints(self, root_orient, pose_body, trans, shape) -> tuple[Tensor, Tensor]:
        """Fast path for both: one FK of ``J(beta)``, the 5 face vertices skinned alone."""
        betas = self._betas(shape)
        R = local_rotmats(root_orient, pose_body)
        rest = self.rest_joints(betas)
        G, X = self._posed(R, rest)
        face = self._skin_subset(self.face_vertex_ids, betas, R, rigid_transforms(G, X, rest))
        t = trans[..., None, :]
        return X + t, self._coco(face, X) + t

    def h36m_joints(self, root_orient, pose_body, trans, shape) -> Tensor:
        """The 14 evaluation joints from the H36M regressor on the posed mesh, (...x14x3).

        Only the vertices the regressor uses are skinned (same result as regressing the full mesh).
        """
        if self.h36m_weights is None:
            raise ConfigError(f"{self.name}: no H36M joint regressor configured (body.h36m_regressor)")
        betas = self._betas(shape)
        R = local_rotmats(root_orient, pose_body)
        rest = self.rest_joints(betas)
        G, X = self._posed(R, rest)
        v = self._skin_subset(self.h36m_vertex_ids, betas, R, rigid_transforms(G, X, rest))
        return torch.einsum("kn,...nd->...kd", self.h36m_weights, v) + trans[..., None, :]
