"""``world_results.npz``: our results in the official SLAHMR file layout, plus world joints.

The official optimiser saves ``<seq>_<iter>_world_results.npz`` per stage; tools written for it
read ``trans``, ``root_orient``, ``pose_body``, ``betas``, ``cam_R``, ``cam_t``, ``intrins``,
``track_mask``, ``floor_plane`` and ``world_scale``. We write those keys with the same shapes,
dtypes and conventions, and add ``joints`` (the 22 SMPL joints in the world, so any tool can
evaluate without a body model), ``track_ids``, ``frame_names``, ``fps``, ``phase`` and
``body_model``. The shape is ``betas`` for SMPL-family body models only; with anny it is
``phenotype`` (anny's phenotype values), which SMPL tools cannot read. Every key is documented in ``docs/outputs.md`` (from :data:`WORLD_RESULTS`).

Conventions (as the official files): the world is the first camera's frame (OpenCV axes, y
down), in SfM units multiplied by the solved scale α (≈ metres); cameras are world-to-camera
``x_c = cam_R x_w + cam_t`` with ``cam_t`` **already multiplied** by ``world_scale``; rotations
are axis-angle; ``floor_plane`` is the plane's point closest to the origin (normal × offset).
"""

from __future__ import annotations

import io
import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .. import ArtifactError, InputError
from .._util import load_npz
from ..artifacts import Field, Schema, validate_data
from ..body.anny_body import PHENOTYPES
from ..body.skeleton import NUM_BODY_JOINTS, NUM_JOINTS

WORLD = "world (first camera, OpenCV axes: y down), SfM units × world_scale"

WORLD_RESULTS = Schema(
    step="world_results",
    version=1,
    doc="Per sequence and phase: `results/<dataset>/<seq>/<phase>_world_results.npz`.",
    dims={"B": "tracks", "T": "frames", "S": "shape coefficients of the body model"},
    fields=(
        Field("trans", "float32", ("B", "T", 3), "root translation (SMPL `transl`: pelvis = J0(shape) + trans)", unit="m", frame=WORLD),
        Field("root_orient", "float32", ("B", "T", 3), "root orientation, axis-angle (body frame -> world)", unit="rad", frame=WORLD),
        Field("pose_body", "float32", ("B", "T", 3 * NUM_BODY_JOINTS), "rotations of SMPL joints 1..21 relative to their parents, axis-angle, flattened 21×3", unit="rad"),
        Field("betas", "float32", ("B", "S"), "per-person shape coefficients of an SMPL-family `body_model` (SMPL-H: 16); absent with anny", optional=True),
        Field("phenotype", "float32", ("B", "S"), f"anny only, instead of `betas`: anny's phenotype values per person ({', '.join(PHENOTYPES)}; 0..1)", optional=True),
        Field("cam_R", "float32", ("B", "T", 3, 3), "world-to-camera rotation per frame, repeated for every track (official layout)", frame="world -> camera"),
        Field("cam_t", "float32", ("B", "T", 3), "world-to-camera translation per frame, already × world_scale, repeated per track", unit="m", frame="world -> camera"),
        Field("intrins", "float32", (4,), "fx, fy, cx, cy of frame 0 in pixels of the extracted frames (official: frame 0 only)", unit="px"),
        Field("track_mask", "bool", ("B", "T"), "the track has a result at this frame; other frames hold unspecified (finite) values"),
        Field("floor_plane", "float32", (1, 3), "floor as normal × offset (the plane's point nearest the origin); NaN in phases without a floor (init, stage 1, stage 2)", unit="m", frame=WORLD, allow_nan=True),
        Field("world_scale", "float32", (1, 1), "the scale α applied to the SfM camera translations (1 where not solved)"),
        Field("joints", "float32", ("B", "T", NUM_JOINTS, 3), "the 22 SMPL body joints in SMPL order, from `body_model`", unit="m", frame=WORLD),
        Field("track_ids", "str", ("B",), "track id of each track (tracks.h5 `track_ids`)"),
        Field("frame_names", "str", ("T",), "image file name of each frame (frames.h5 `file_name`)"),
        Field("fps", "float32", (), "frame rate of the sequence", unit="1/s"),
        Field("phase", "str", (), "which phase: `init`, `stage1`, `stage2`, `stage3` (or another phase name)"),
        Field("body_model", "str", (), "the body model the parameters belong to: `anny`, `smplh` or `smpl`"),
    ),
)


def shape_key(body_model: str) -> str:
    """The key of the per-person shape for ``body_model``: ``phenotype`` for anny, else ``betas``."""
    return "phenotype" if body_model == "anny" else "betas"


OFFICIAL_KEYS = ("trans", "root_orient", "pose_body", "betas", "cam_R", "cam_t", "intrins", "track_mask", "floor_plane", "world_scale")


@dataclass(frozen=True)
class WorldResults:
    """The arrays of a ``world_results.npz`` (shapes as in :data:`WORLD_RESULTS`)."""

    trans: np.ndarray
    root_orient: np.ndarray
    pose_body: np.ndarray
    cam_R: np.ndarray
    cam_t: np.ndarray
    intrins: np.ndarray
    track_mask: np.ndarray
    floor_plane: np.ndarray
    world_scale: np.ndarray
    joints: np.ndarray
    track_ids: np.ndarray
    frame_names: np.ndarray
    fps: np.ndarray
    phase: np.ndarray
    body_model: np.ndarray
    betas: np.ndarray | None = None
    phenotype: np.ndarray | None = None

    def as_dict(self) -> dict[str, np.ndarray]:
        return {f.name: getattr(self, f.name) for f in WORLD_RESULTS.fields if getattr(self, f.name) is not None}

    @property
    def shape(self) -> np.ndarray:
        """The per-person shape (B, S): ``betas`` or, with anny, ``phenotype``."""
        return self.phenotype if self.phenotype is not None else self.betas


def floor_plane_vector(normal: np.ndarray, offset: float) -> np.ndarray:
    """Official floor encoding of the plane ``n·x = d``: the 3-vector ``d n`` (1x3).

    It is the plane's point nearest the origin and does not depend on the sign of ``(n, d)``.
    The official parser recovers ``|d|`` as its norm and ``n`` as its direction, flipped so
    that ``n_y <= 0`` (up in a y-down world).
    """
    n = np.asarray(normal, np.float64)
    n = n / np.linalg.norm(n)
    return (float(offset) * n)[None].astype(np.float32)


def make_world_results(
    *,
    trans: np.ndarray,
    root_orient: np.ndarray,
    pose_body: np.ndarray,
    shape: np.ndarray,
    cam_R: np.ndarray,
    cam_t: np.ndarray,
    intrins: np.ndarray,
    track_mask: np.ndarray,
    joints: np.ndarray,
    track_ids: Any,
    frame_names: Any,
    fps: float,
    phase: str,
    body_model: str,
    world_scale: float = 1.0,
    floor_plane: np.ndarray | None = None,
) -> WorldResults:
    """Build and validate :class:`WorldResults` from the pipeline's natural shapes.

    Accepts ``pose_body`` (B, T, 21, 3) or (B, T, 63); ``shape`` (B, S) or (B, T, S) (the first
    frame is kept), written as ``phenotype`` when ``body_model`` is ``anny`` (pass anny's phenotype
    values, :meth:`slahmr.body.anny_body.AnnyBody.phenotypes`), else as ``betas``; cameras (T, 3, 3)/(T, 3) (repeated per track) or (B, T, ...); ``cam_t``
    **already × world_scale**; ``intrins`` (4,) or (T, 4) (frame 0 kept); ``floor_plane`` (3,),
    (1, 3) or None (NaN). Non-finite values outside ``track_mask`` become 0; inside it they
    raise InputError.
    """
    mask = np.asarray(track_mask, bool)
    if mask.ndim != 2:
        raise InputError(f"track_mask must be (B, T), got shape {mask.shape}")
    B, T = mask.shape
    pose = np.asarray(pose_body)
    if pose.shape[-2:] == (NUM_BODY_JOINTS, 3):
        pose = pose.reshape(*pose.shape[:-2], 3 * NUM_BODY_JOINTS)
    betas = np.asarray(shape)
    if betas.ndim == 3:
        betas = betas[:, 0]
    rep = lambda x, k: np.broadcast_to(np.asarray(x), (B,) + np.asarray(x).shape) if np.asarray(x).ndim == k else np.asarray(x)  # noqa: E731
    intr = np.asarray(intrins)
    intr = intr[0] if intr.ndim == 2 else intr
    floor = np.full((1, 3), np.nan) if floor_plane is None else np.asarray(floor_plane).reshape(1, 3)
    data = {
        "trans": trans,
        "root_orient": root_orient,
        "pose_body": pose,
        "joints": joints,
        "cam_R": rep(cam_R, 3),
        "cam_t": rep(cam_t, 2),
    }
    for k in ("trans", "root_orient", "pose_body", "joints"):
        a = np.array(data[k], np.float64)
        if a.shape[:2] != (B, T):
            raise InputError(f"{k} must start with (B, T) = {(B, T)} like track_mask, got shape {a.shape}")
        bad = ~np.isfinite(a).all(axis=tuple(range(2, a.ndim)))
        if (bad & mask).any():
            b, t = np.argwhere(bad & mask)[0]
            raise InputError(f"{k}: non-finite value inside the track mask (track {b}, frame {t})")
        a[bad] = 0.0
        data[k] = a
    res = WorldResults(
        **{k: np.asarray(v, np.float32) for k, v in data.items()},
        **{shape_key(body_model): betas.astype(np.float32)},
        intrins=intr.astype(np.float32),
        track_mask=mask,
        floor_plane=floor.astype(np.float32),
        world_scale=np.full((1, 1), world_scale, np.float32),
        track_ids=np.asarray([str(x) for x in track_ids], dtype=str),
        frame_names=np.asarray([str(x) for x in frame_names], dtype=str),
        fps=np.asarray(fps, np.float32),
        phase=np.asarray(str(phase)),
        body_model=np.asarray(str(body_model)),
    )
    _validate(res.as_dict(), "world_results (building)")
    return res


def _validate(data: Mapping[str, Any], where: str) -> dict[str, np.ndarray]:
    out, _, dims = validate_data(where, WORLD_RESULTS, data)
    missing = [f.name for f in WORLD_RESULTS.fields if f.name not in out and not f.optional]
    if missing:
        raise ArtifactError(f"{where}: missing keys {missing}")
    key = shape_key(str(out["body_model"]))
    if key not in out or ({"betas", "phenotype"} - {key}) & set(out):
        raise ArtifactError(f"{where}: body_model {str(out['body_model'])!r} has its shape as {key!r} (and not the other of betas/phenotype)")
    R = out["cam_R"].astype(np.float64)
    err = np.abs(R @ np.swapaxes(R, -1, -2) - np.eye(3)).max() if R.size else 0.0
    if err > 1e-3 or (R.size and np.abs(np.linalg.det(R) - 1).max() > 1e-3):
        raise ArtifactError(f"{where}: cam_R is not a rotation everywhere (|R Rᵀ - I| up to {err:.2g})")
    if not float(out["fps"]) > 0:
        raise ArtifactError(f"{where}: fps must be positive, got {out['fps']}")
    if not float(out["world_scale"][0, 0]) > 0:
        raise ArtifactError(f"{where}: world_scale must be positive, got {out['world_scale'][0, 0]}")
    return out


def write_world_results(path: str | os.PathLike, res: WorldResults) -> Path:
    """Write ``res`` as an uncompressed ``.npz`` (like the official files), atomically."""
    path = Path(path)
    _validate(res.as_dict(), f"{path} (writing)")
    path.parent.mkdir(parents=True, exist_ok=True)
    buf = io.BytesIO()
    np.savez(buf, **res.as_dict())
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_bytes(buf.getvalue())
    os.replace(tmp, path)
    return path


def read_world_results(path: str | os.PathLike) -> WorldResults:
    """Read and validate a ``world_results.npz``. Raises ArtifactError naming the file and key."""
    path = Path(path)
    out = _validate(load_npz(path, "world_results", ArtifactError), str(path))
    out = {k: (np.asarray(v, dtype=str) if v.dtype == object else v) for k, v in out.items()}
    return WorldResults(**out)


def world_results_markdown() -> str:
    """The key table of ``docs/outputs.md``."""
    lines = ["| key | dtype | shape | unit | frame | meaning |", "|---|---|---|---|---|---|"]
    for f in WORLD_RESULTS.fields:
        shape = "(" + ", ".join(str(d) for d in f.shape) + ("," if len(f.shape) == 1 else "") + ")"
        tag = " (official)" if f.name in OFFICIAL_KEYS else ""
        lines.append(f"| `{f.name}`{tag} | {f.dtype} | {shape} | {f.unit} | {f.frame} | {f.doc} |")
    return "\n".join(lines) + "\n"
