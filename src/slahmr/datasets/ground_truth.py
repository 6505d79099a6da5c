"""Ground truth for evaluation: one interface for every dataset that has any.

A :class:`GroundTruth` holds, for ``P`` people over ``T`` rows (row ``t`` = source frame
``frame_index[t]``, the frames.h5 ``source_index``):

* ``valid`` (P, T): frames that count in the evaluation;
* **either** ``joints_world`` (P, T, 22, 3): the 22 SMPL body joints in metres in the GT world,
  **or** ``smpl`` (:class:`SmplParams`: world-frame SMPL parameters + gender) from which the
  evaluation computes them with the gendered SMPL model the user configures (EgoBody, 3DPW);
* optional ``keypoints2d`` (P, T, 17, 3) COCO-17 and/or ``boxes`` (P, T, 4) xyxy, in source pixels,
  to associate predicted tracks with GT people;
* optional metric ``cameras`` (world-to-camera, OpenCV axes, metres), ``intrinsics`` (source
  pixels), ``floor_plane`` and ``fps``.

The project's own file formats (written by the synthetic demo, read by the ``generic`` adapter) are
``gt.npz`` (:func:`write_gt_npz` / :func:`read_gt_npz`) and ``cameras_gt.npz``
(:func:`write_cameras_npz` / :func:`read_cameras_npz`); see ``docs/datasets.md``.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from .. import InputError
from .._util import load_npz


@dataclass(frozen=True)
class SmplParams:
    """World-frame SMPL parameters of P people over T rows (axis-angle, metres)."""

    root_orient: np.ndarray  # (P, T, 3)
    pose_body: np.ndarray  # (P, T, 21, 3)
    trans: np.ndarray  # (P, T, 3)
    betas: np.ndarray  # (P, T, 10)
    genders: tuple[str, ...]  # 'male' | 'female' | 'neutral', one per person
    model: str = "smpl"  # which body model family the parameters belong to


@dataclass(frozen=True)
class GTCameras:
    """Metric world-to-camera cameras ``x_c = R x_w + t`` (OpenCV axes), one per row."""

    R_w2c: np.ndarray  # (T, 3, 3)
    t_w2c: np.ndarray  # (T, 3) metres


@dataclass(frozen=True)
class GroundTruth:
    """Ground truth of one sequence (see the module docstring for the conventions)."""

    frame_index: np.ndarray  # (T,) source frame index of each row
    valid: np.ndarray  # (P, T) bool
    person_ids: tuple[str, ...] = ()
    joints_world: np.ndarray | None = None  # (P, T, 22, 3) metres
    smpl: SmplParams | None = None
    keypoints2d: np.ndarray | None = None  # (P, T, 17, 3) COCO-17, source pixels, conf 0 = missing
    boxes: np.ndarray | None = None  # (P, T, 4) xyxy source pixels
    cameras: GTCameras | None = None
    intrinsics: np.ndarray | None = None  # (T, 4) or (4,) source pixels
    floor_plane: np.ndarray | None = None  # (4,) a, b, c, d with a x + b y + c z + d = 0, (a, b, c) unit, pointing up
    statures: np.ndarray | None = None  # (P,) each person's stature, metres (the height errors of the evaluation)
    fps: float | None = None
    world: str = ""  # what the GT world frame is (for the docs/report)
    notes: tuple[str, ...] = field(default_factory=tuple)

    def __post_init__(self):
        P, T = self.valid.shape
        checks = {
            "frame_index": (self.frame_index, (T,)),
            "joints_world": (self.joints_world, (P, T, 22, 3)),
            "keypoints2d": (self.keypoints2d, (P, T, 17, 3)),
            "boxes": (self.boxes, (P, T, 4)),
        }
        if self.smpl is not None:
            checks.update({
                "smpl.root_orient": (self.smpl.root_orient, (P, T, 3)),
                "smpl.pose_body": (self.smpl.pose_body, (P, T, 21, 3)),
                "smpl.trans": (self.smpl.trans, (P, T, 3)),
                "smpl.betas": (self.smpl.betas, (P, T, 10)),
            })
            if len(self.smpl.genders) != P:
                raise InputError(f"ground truth: {len(self.smpl.genders)} genders for {P} people")
        if self.cameras is not None:
            checks.update({"cameras.R_w2c": (self.cameras.R_w2c, (T, 3, 3)), "cameras.t_w2c": (self.cameras.t_w2c, (T, 3))})
        if self.floor_plane is not None:
            checks["floor_plane"] = (self.floor_plane, (4,))
        if self.statures is not None:
            checks["statures"] = (self.statures, (P,))
        if self.person_ids and len(self.person_ids) != P:
            raise InputError(f"ground truth: {len(self.person_ids)} person ids for {P} people")
        for name, (arr, shape) in checks.items():
            if arr is not None and tuple(np.shape(arr)) != shape:
                raise InputError(f"ground truth: {name} has shape {tuple(np.shape(arr))}, expected {shape}")

    @property
    def num_people(self) -> int:
        return self.valid.shape[0]

    def joints(self, smpl_joints: Callable[[SmplParams], np.ndarray] | None = None) -> np.ndarray:
        """World joints (P, T, 22, 3): stored ones, or ``smpl_joints(self.smpl)`` (the evaluation
        passes a function running the gendered body model)."""
        if self.joints_world is not None:
            return self.joints_world
        if self.smpl is None:
            raise InputError("ground truth has neither world joints nor SMPL parameters (no 3D ground truth)")
        if smpl_joints is None:
            raise InputError(
                "ground-truth joints must be computed from SMPL parameters: configure the gendered SMPL model files"
            )
        return np.asarray(smpl_joints(self.smpl))

    def on_frames(self, source_index: np.ndarray) -> GroundTruth:
        """The ground truth re-indexed to extracted frames with these source indices (frames.h5
        ``source_index``). Frames without a GT row get ``valid = False`` and zero values."""
        source_index = np.asarray(source_index, dtype=np.int64)
        pos = {int(f): i for i, f in enumerate(self.frame_index)}
        rows = np.array([pos.get(int(s), -1) for s in source_index], dtype=np.int64)
        have = rows >= 0
        r = np.where(have, rows, 0)

        def take(a, axis=1):
            if a is None:
                return None
            out = np.take(a, r, axis=axis)
            mask_shape = [1] * out.ndim
            mask_shape[axis] = len(r)
            return np.where(have.reshape(mask_shape), out, 0)

        smpl = None
        if self.smpl is not None:
            smpl = replace(self.smpl, root_orient=take(self.smpl.root_orient), pose_body=take(self.smpl.pose_body),
                           trans=take(self.smpl.trans), betas=take(self.smpl.betas))
        cams = None
        if self.cameras is not None:
            cams = GTCameras(self.cameras.R_w2c[r], self.cameras.t_w2c[r])
        intr = self.intrinsics
        if intr is not None and np.ndim(intr) == 2:
            intr = np.asarray(intr)[r]
        return replace(
            self,
            frame_index=source_index,
            valid=take(self.valid).astype(bool),
            joints_world=take(self.joints_world),
            smpl=smpl,
            keypoints2d=take(self.keypoints2d),
            boxes=take(self.boxes),
            cameras=cams,
            intrinsics=intr,
        )


def boxes_from_keypoints(kp: np.ndarray, min_conf: float = 0.0) -> np.ndarray:
    """Extent ``x0, y0, x1, y1`` of the keypoints with confidence above ``min_conf``.

    Args:
        kp (..., J, 3): x, y, confidence.
    Returns:
        (..., 4) boxes; all zeros where no keypoint qualifies.
    """
    kp = np.asarray(kp, dtype=np.float64)
    ok = kp[..., 2] > min_conf
    big = np.inf
    x = np.where(ok, kp[..., 0], big)
    y = np.where(ok, kp[..., 1], big)
    x0, y0 = x.min(-1), y.min(-1)
    x = np.where(ok, kp[..., 0], -big)
    y = np.where(ok, kp[..., 1], -big)
    x1, y1 = x.max(-1), y.max(-1)
    out = np.stack([x0, y0, x1, y1], -1)
    return np.where(ok.any(-1)[..., None], out, 0.0)


# --------------------------------------------------------------------------------------------
# The project's own files: gt.npz and cameras_gt.npz (generic layout, written by the demo)
# --------------------------------------------------------------------------------------------

GT_KEYS = {
    "valid": "(P, T) bool, required",
    "joints_world": "(P, T, 22, 3) float, metres (this or the SMPL keys)",
    "root_orient": "(P, T, 3) SMPL world root orientation, axis-angle",
    "pose_body": "(P, T, 21, 3) or (P, T, 63) SMPL body pose, axis-angle",
    "trans": "(P, T, 3) SMPL world translation, metres",
    "betas": "(P, 10) or (P, T, 10) SMPL shape",
    "genders": "(P,) str: male | female | neutral",
    "person_ids": "(P,) str",
    "frame_index": "(T,) int: source frame of each row (default 0..T-1)",
    "keypoints2d": "(P, T, 17, 3) COCO-17, source pixels",
    "boxes": "(P, T, 4) xyxy, source pixels",
    "floor_plane": "(4,) a, b, c, d: a x + b y + c z + d = 0, unit normal pointing up",
    "statures": "(P,) float: each person's stature, metres",
    "fps": "scalar frame rate",
    "world": "str: what the world frame is",
}
CAMERA_KEYS = ("R_w2c", "t_w2c", "intrins")


def _as_str_tuple(a) -> tuple[str, ...]:
    return tuple(str(x) for x in np.asarray(a).reshape(-1).tolist())


def write_gt_npz(path: str | os.PathLike, gt: GroundTruth) -> Path:
    """Write ``gt`` as a generic-layout ``gt.npz`` (cameras and intrinsics go to ``cameras_gt.npz``)."""
    path = Path(path)
    out: dict[str, np.ndarray] = {"valid": gt.valid.astype(bool), "frame_index": gt.frame_index.astype(np.int64)}
    if gt.joints_world is not None:
        out["joints_world"] = gt.joints_world.astype(np.float64)
    if gt.smpl is not None:
        out.update(root_orient=gt.smpl.root_orient, pose_body=gt.smpl.pose_body, trans=gt.smpl.trans,
                   betas=gt.smpl.betas, genders=np.array(gt.smpl.genders))
    for k in ("keypoints2d", "boxes", "floor_plane", "statures"):
        if getattr(gt, k) is not None:
            out[k] = np.asarray(getattr(gt, k), dtype=np.float64)
    if gt.person_ids:
        out["person_ids"] = np.array(gt.person_ids)
    if gt.fps is not None:
        out["fps"] = np.array(float(gt.fps))
    if gt.world:
        out["world"] = np.array(gt.world)
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez(path, **out)
    return path


def read_gt_npz(path: str | os.PathLike, cameras: GTCameras | None = None, intrinsics: np.ndarray | None = None) -> GroundTruth:
    """Read a generic-layout ``gt.npz``; unknown keys, wrong shapes and NaNs are InputErrors naming the file."""
    path = Path(path)
    d = load_npz(path, "ground-truth")
    unknown = sorted(set(d) - set(GT_KEYS))
    if unknown:
        raise InputError(f"{path}: unknown keys {unknown}; known: {sorted(GT_KEYS)}")
    if "valid" not in d:
        raise InputError(f"{path}: missing 'valid' ({GT_KEYS['valid']})")
    valid = d["valid"].astype(bool)
    if valid.ndim != 2:
        raise InputError(f"{path}: 'valid' must be (P, T), found shape {valid.shape}")
    P, T = valid.shape
    for k, v in d.items():
        if v.dtype.kind == "f" and not np.isfinite(v).all():
            bad = tuple(int(i) for i in np.argwhere(~np.isfinite(v))[0])
            raise InputError(f"{path}: '{k}' has a non-finite value at index {bad}")
    smpl_keys = {"root_orient", "pose_body", "trans", "betas", "genders"}
    have_smpl = smpl_keys & set(d)
    if have_smpl and have_smpl != smpl_keys:
        raise InputError(f"{path}: SMPL ground truth needs all of {sorted(smpl_keys)}; missing {sorted(smpl_keys - have_smpl)}")
    smpl = None
    if have_smpl:
        pose = d["pose_body"]
        if pose.ndim == 3 and pose.shape[-1] == 63:
            pose = pose.reshape(P, T, 21, 3)
        betas = d["betas"]
        if betas.ndim == 2:
            betas = np.repeat(betas[:, None, :10], T, axis=1)
        smpl = SmplParams(d["root_orient"], pose, d["trans"], betas[..., :10], _as_str_tuple(d["genders"]))
    frame_index = d.get("frame_index", np.arange(T)).astype(np.int64)
    try:
        return GroundTruth(
            frame_index=frame_index,
            valid=valid,
            person_ids=_as_str_tuple(d["person_ids"]) if "person_ids" in d else tuple(f"{i}" for i in range(P)),
            joints_world=d.get("joints_world"),
            smpl=smpl,
            keypoints2d=d.get("keypoints2d"),
            boxes=d.get("boxes"),
            cameras=cameras,
            intrinsics=intrinsics,
            floor_plane=d.get("floor_plane"),
            statures=d.get("statures"),
            fps=float(d["fps"]) if "fps" in d else None,
            world=str(d["world"]) if "world" in d else "",
        )
    except InputError as e:
        raise InputError(f"{path}: {e}") from None


def write_cameras_npz(path: str | os.PathLike, R_w2c: np.ndarray, t_w2c: np.ndarray, intrins: np.ndarray) -> Path:
    """Write ``cameras_gt.npz``: ``R_w2c`` (T,3,3), ``t_w2c`` (T,3) metres, ``intrins`` (T,4) source pixels."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez(path, R_w2c=np.asarray(R_w2c, np.float64), t_w2c=np.asarray(t_w2c, np.float64), intrins=np.asarray(intrins, np.float64))
    return path


def read_cameras_npz(path: str | os.PathLike) -> tuple[GTCameras, np.ndarray]:
    """Read ``cameras_gt.npz`` -> (metric cameras, (T, 4) intrinsics in source pixels)."""
    path = Path(path)
    d = load_npz(path, "camera")
    unknown = sorted(set(d) - set(CAMERA_KEYS))
    missing = sorted(set(CAMERA_KEYS) - set(d))
    if unknown or missing:
        raise InputError(f"{path}: expected exactly the keys {list(CAMERA_KEYS)}; unknown {unknown}, missing {missing}")
    R, t, K = d["R_w2c"], d["t_w2c"], d["intrins"]
    T = len(R)
    for name, a, shape in (("R_w2c", R, (T, 3, 3)), ("t_w2c", t, (T, 3)), ("intrins", K, (T, 4))):
        if a.shape != shape:
            raise InputError(f"{path}: '{name}' has shape {a.shape}, expected {shape}")
        if not np.isfinite(a).all():
            raise InputError(f"{path}: '{name}' has a non-finite value at index {tuple(int(i) for i in np.argwhere(~np.isfinite(a))[0])}")
    err = np.abs(np.einsum("tij,tkj->tik", R, R) - np.eye(3)).max(axis=(1, 2))
    if (err > 1e-4).any() or (np.linalg.det(R) < 0).any():
        i = int(np.argmax(err)) if (err > 1e-4).any() else int(np.argmax(np.linalg.det(R) < 0))
        raise InputError(f"{path}: R_w2c[{i}] is not a rotation matrix")
    return GTCameras(R, t), K
