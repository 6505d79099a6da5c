"""The ``cameras`` step: frames.h5 (+ tracks.h5) -> cameras.h5 for one chunk.

Methods (``steps.cameras.method``): ``sfm`` (pycolmap with people masked, checks and fallbacks,
:mod:`slahmr.cameras.solve`), ``droid`` (import a SLAHMR/DROID-SLAM ``cameras.npz``), ``gt``
(ground truth: ``cameras_gt.npz`` or an EgoBody ``*_pv.txt``) and ``static`` (identity cameras).
Whatever the source, the world is re-expressed in the camera of the chunk's first frame
(``R_0 = I``, ``t_0 = 0``), OpenCV axes, and intrinsics refer to the extracted frames.
"""

from __future__ import annotations

import logging
import re
import shutil
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from .. import ConfigError, InputError, artifacts
from ..config import JSON_OPTION, parse_params_arg, step_params
from ..frames import frame_paths
from ..geometry import default_intrinsics
from .assemble import STATUS, to_first_frame
from .ground import chunk_ground, no_ground
from .imports import read_source, rows_for_chunk
from .masks import PeopleMasks
from .solve import Cameras, solve_sfm

log = logging.getLogger(__name__)


def select_chunk(chunk: str, n_frames: int, shot: np.ndarray | None = None, where: str = "") -> np.ndarray:
    """Frame indices (into frames.h5) of a chunk: ``all``, ``S-E`` (end exclusive) or ``shot-K``."""
    if chunk == "all":
        return np.arange(n_frames)
    m = re.fullmatch(r"([0-9]+)-([0-9]+)", chunk)
    if m:
        s, e = int(m.group(1)), int(m.group(2))
        if not 0 <= s < e <= n_frames:
            raise InputError(f"{where}: chunk {chunk!r} is outside the {n_frames} frames of the sequence")
        return np.arange(s, e)
    m = re.fullmatch(r"shot-([0-9]+)", chunk)
    if m:
        if shot is None:
            raise InputError(f"{where}: chunk {chunk!r} needs tracks.h5 (its 'shot' dataset); pass --tracks")
        idx = np.flatnonzero(np.asarray(shot) == int(m.group(1)))
        if idx.size == 0:
            raise InputError(f"{where}: no frame belongs to {chunk!r} (shots present: {sorted(set(np.asarray(shot).tolist()))})")
        return idx
    raise InputError(f"chunk {chunk!r}: expected 'all', '<start>-<end>' or 'shot-<k>'")


def keyframes(n: int, stride: int) -> np.ndarray:
    """Every ``stride``-th frame of ``n`` plus the last one (K,)."""
    k = np.arange(0, n, max(1, stride))
    return k if k[-1] == n - 1 else np.append(k, n - 1)


def sfm_stride(fps: float, p: dict) -> int:
    """Keyframe stride: ``p['stride']`` or the one giving about ``p['sfm_fps']`` keyframes per second."""
    if p["stride"]:
        return int(p["stride"])
    return max(1, int(round(fps / p["sfm_fps"])))


def known_intrinsics(p: dict, frames: artifacts.Artifact, override: Any = None) -> np.ndarray | None:
    """Configured intrinsics in frame pixels (``intrins_units: source`` are scaled by frames' ``scale``)."""
    v = override if override is not None else p["intrins"]
    if v is None:
        return None
    k = np.asarray(v, float).reshape(4)
    if p["intrins_units"] == "source":
        k = k * float(frames.attrs["scale"])
    return k


def _tracks_boxes(tracks: artifacts.Artifact, frames: artifacts.Artifact, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Boxes (B,K,4) in frame pixels and presence (B,K) at the frames ``idx``."""
    s = frames.attrs["width"] / float(tracks.attrs["width"])
    boxes = np.asarray(tracks["boxes"], float)[:, idx] * s
    present = np.asarray(tracks["vis"])[:, idx] >= 0
    present &= (boxes[..., 2] > boxes[..., 0]) & (boxes[..., 3] > boxes[..., 1])
    return boxes, present


def _imported(p: dict, frames: artifacts.Artifact, chunk_idx: np.ndarray, where: str) -> Cameras:
    kind = p["method"]
    if not p["source"]:
        raise ConfigError(f"{where}: steps.cameras.method={kind!r} needs 'source' (a camera file)")
    path = Path(p["source"])
    cams = read_source(path, kind)
    rows = rows_for_chunk(cams, path, chunk_idx, frames.dims["N"], np.asarray(frames["source_index"]), np.asarray(frames["source_name"]))
    W, H = frames.attrs["width"], frames.attrs["height"]
    if cams.width:
        sx, sy = W / cams.width, H / cams.height
    else:
        sx = sy = float(frames.attrs["scale"])  # intrinsics at the source resolution
    intr = cams.intrins[rows] * np.array([sx, sy, sx, sy])
    R, t = cams.R[rows], cams.t[rows]
    R1, t1 = to_first_frame(R, t)
    T = len(chunk_idx)
    static = bool(np.allclose(R1, np.eye(3), atol=1e-9) and np.allclose(t1, 0, atol=1e-9)) and T > 1
    method = "droid" if kind == "droid" else "ground_truth"
    diag = {
        "source": str(path),
        "rows": [int(rows[0]), int(rows[-1])],
        "intrinsics_scale": [sx, sy],
        "first_camera_w2c": np.r_[np.c_[R[0], t[0]], [[0, 0, 0, 1]]].tolist(),
        "checks_fired": ["static_camera"] if static else [],
        "confidence": "high",
    }
    status = np.full(T, STATUS["static"] if static else STATUS["registered"], np.int8)
    units = "m" if kind == "gt" else "sfm"
    return Cameras(R1, t1, intr, status, method, units, opt_scale=(units == "sfm" and not static), diagnostics=diag)


def _detection_masks(detections_h5: str | Path, n_frames: int, idx: np.ndarray) -> PeopleMasks:
    """The front end's people masks at frames ``idx`` (PeopleMasks)."""
    from ..frontend.schema import read_detections

    det = read_detections(detections_h5)
    if det["masks"].shape[0] != n_frames:
        raise InputError(f"{detections_h5}: {det['masks'].shape[0]} frames, but the frames have {n_frames}")
    return PeopleMasks.from_detections(det, idx)


def _ground(cams: Cameras, tracks: artifacts.Artifact | None, idx: np.ndarray, p: dict) -> dict:
    """The ground attribute of the chunk: its points, the people's up from the tracks (when they
    carry body parameters) or the cameras' up."""
    root_R = detected = None
    if tracks is not None and tracks.attrs.get("has_params", True):
        rv = np.asarray(tracks["root_orient"], float)[:, idx]
        root_R = Rotation.from_rotvec(rv.reshape(-1, 3)).as_matrix().reshape(*rv.shape[:2], 3, 3)
        detected = np.asarray(tracks["vis"])[:, idx] == 1
    pts = cams.points
    return chunk_ground(pts.xyz, pts.track_length, pts.error, pts.tri_angle_deg, cams.R, cams.t, p["ground"], int(p["seed"]), root_R, detected)


def estimate_cameras(
    frames_h5: str | Path,
    out_h5: str | Path,
    tracks_h5: str | Path | None = None,
    chunk: str = "all",
    params: dict | None = None,
    work_dir: str | Path | None = None,
    detections_h5: str | Path | None = None,
) -> artifacts.Artifact:
    """Cameras of one chunk -> ``out_h5`` (the ``cameras`` artifact). Returns the written artifact.

    Args:
        frames_h5: the frames artifact (its image files are read for SfM).
        tracks_h5: optional tracks artifact: person boxes (masks) and shots (``shot-K`` chunks).
        chunk: ``all`` | ``S-E`` | ``shot-K``.
        params: ``steps.cameras`` overrides (defaults from the config schema).
        work_dir: COLMAP work folder to use and keep (default: a temporary folder beside
            ``out_h5``, removed afterwards unless ``keep_work``).
        detections_h5: optional detections artifact of the open front end: its per-person masks
            are masked out of SfM (instead of track boxes).
    """
    t0 = time.perf_counter()
    out_h5 = Path(out_h5)
    p = step_params("cameras", params)
    frames = artifacts.read(frames_h5, "frames")
    N = frames.dims["N"]
    tracks = artifacts.read(tracks_h5, "tracks") if tracks_h5 else None
    if tracks is not None and tracks.dims["T"] != N:
        raise InputError(f"{tracks_h5}: {tracks.dims['T']} frames, but {frames_h5} has {N}")
    idx = select_chunk(chunk, N, tracks["shot"] if tracks is not None else None, where=str(frames_h5))
    T = len(idx)
    W, H = int(frames.attrs["width"]), int(frames.attrs["height"])
    where = f"{frames_h5} chunk {chunk}"
    method = p["method"]
    intrins = known_intrinsics(p, frames)
    inputs = {"frames": frames_h5, **({"tracks": tracks_h5} if tracks_h5 else {}), **({"detections": detections_h5} if detections_h5 else {})}
    if work_dir is not None:  # a workflow output: it must exist whatever the method
        work_dir = Path(work_dir)
        if work_dir.exists():
            shutil.rmtree(work_dir)
        work_dir.mkdir(parents=True)
    if method in ("droid", "gt"):
        cams = _imported(p, frames, idx, where)
        inputs["source"] = p["source"]
    elif method == "static" or T < 2:
        K = intrins if intrins is not None else default_intrinsics(W, H)
        cams = Cameras(np.tile(np.eye(3), (T, 1, 1)), np.zeros((T, 3)), np.tile(K, (T, 1)), np.full(T, STATUS["static"], np.int8), "static", "sfm", False,
                       {"checks_fired": [] if method == "static" else ["single_frame"], "confidence": "high"})
    elif method == "sfm":
        stride = sfm_stride(float(frames.attrs["fps"]), p)
        kf = keyframes(T, stride)
        if len(kf) < 3:
            kf = np.arange(T)
        paths = frame_paths(frames)
        boxes = present = people = None
        if detections_h5 is not None and p["mask"]["enabled"]:
            people = _detection_masks(detections_h5, N, idx[kf])
        elif tracks is not None and p["mask"]["enabled"]:
            boxes, present = _tracks_boxes(tracks, frames, idx[kf])
        tmp = work_dir is None
        if tmp:
            out_h5.parent.mkdir(parents=True, exist_ok=True)
            work = Path(tempfile.mkdtemp(prefix=f".{out_h5.stem}-colmap-", dir=out_h5.parent))
        else:
            work = work_dir
        try:
            cams = solve_sfm([paths[i] for i in idx[kf]], (W, H), kf, T, work, p, intrins, boxes, present, people)
        finally:
            if tmp and not p["keep_work"]:
                shutil.rmtree(work, ignore_errors=True)
            elif tmp:
                log.info("kept the COLMAP work folder %s", work)
        cams.diagnostics.update(stride=stride, keyframes=len(kf))
    else:  # the schema's enum makes this unreachable
        raise ConfigError(f"steps.cameras.method {method!r}")
    d = cams.diagnostics
    ground = _ground(cams, tracks, idx, p) if p["ground"]["enabled"] else no_ground("disabled (steps.cameras.ground.enabled: false)")
    timings = {**cams.timings, "total": round(time.perf_counter() - t0, 3)}
    d.update(chunk=chunk, n_frames=T, seed=int(p["seed"]), method=cams.method)
    try:
        import pycolmap  # lazy: pycolmap only for SfM (methods gt, droid and static do without)

        d.setdefault("pycolmap", pycolmap.__version__)
    except ImportError:  # pragma: no cover - pycolmap is a dependency
        pass
    pts = cams.points
    data = {"frame_index": idx.astype(np.int64), "R_w2c": cams.R, "t_w2c": cams.t, "intrins": cams.intrins, "status": cams.status,
            "points/xyz": pts.xyz, "points/rgb": pts.rgb, "points/track_length": pts.track_length, "points/error": pts.error,
            "points/tri_angle_deg": pts.tri_angle_deg}
    attrs = {
        "method": cams.method,
        "units": cams.units,
        "opt_scale": bool(cams.opt_scale),
        "status_names": {str(k): v for k, v in artifacts.CAMERA_STATUS.items()},
        "diagnostics": d,
        "ground": ground,
        "timings": timings,
        "width": W,
        "height": H,
    }
    artifacts.write(out_h5, "cameras", data, attrs, params=p, inputs=inputs)
    counts = {artifacts.CAMERA_STATUS[int(c)]: int(n) for c, n in zip(*np.unique(cams.status, return_counts=True))}
    log.info("%s: %d frames, method %s, %s, checks %s, %d points, ground %s, %.1f s", out_h5, T, cams.method, counts, d.get("checks_fired"),
             len(pts), ground["status"], timings["total"])
    return artifacts.read(out_h5, "cameras")


# --------------------------------------------------------------------------------------------
# Command line: slahmr cameras
# --------------------------------------------------------------------------------------------


def add_arguments(parser) -> None:
    parser.add_argument("frames", help="frames.h5 of the sequence")
    parser.add_argument("out", help="output cameras.h5")
    parser.add_argument("--tracks", help="tracks.h5 (person boxes are masked out of SfM; needed for shot-K chunks)")
    parser.add_argument("--detections", help="detections.h5 of the open front end (its per-person masks are masked out of SfM)")
    parser.add_argument("--chunk", default="all", help="all | <start>-<end> (frame range, end exclusive) | shot-<k>")
    parser.add_argument("--method", choices=("sfm", "droid", "gt", "static"), help="camera source (default: steps.cameras.method)")
    parser.add_argument("--source", help="camera file for --method droid|gt (cameras.npz, cameras_gt.npz, *_pv.txt)")
    parser.add_argument("--intrins", help="known intrinsics fx,fy,cx,cy in pixels of the extracted frames")
    parser.add_argument("--params", help=f"steps.cameras parameters: {JSON_OPTION}")
    parser.add_argument("--work-dir", help="COLMAP work folder to use and keep (default: temporary)")


def run(args) -> int:
    p = parse_params_arg(args.params)
    if args.method:
        p["method"] = args.method
    if args.source:
        p["source"] = args.source
    if args.intrins:
        try:
            p["intrins"] = [float(v) for v in args.intrins.split(",")]
        except ValueError:
            raise ConfigError(f"--intrins {args.intrins!r}: expected four numbers fx,fy,cx,cy") from None
        p["intrins_units"] = "frames"
    art = estimate_cameras(args.frames, args.out, args.tracks, args.chunk, p, args.work_dir, args.detections)
    d = art.attrs["diagnostics"]
    st = art["status"]
    counts = ", ".join(f"{artifacts.CAMERA_STATUS[int(c)]} {int(n)}" for c, n in zip(*np.unique(st, return_counts=True)))
    g = art.attrs["ground"]
    ground = f"ground: {g['inliers']} inliers, camera height {g['camera_height'][1]:.3g}" if g["status"] == "found" else f"no ground ({g['reason']})"
    print(f"{art.path}: {art.dims['T']} frames, method {art.attrs['method']} ({counts}); checks: {', '.join(d.get('checks_fired', [])) or 'none'}; "
          f"{art.dims['P']} points, {ground}; {art.attrs['timings']['total']:.1f} s")
    return 0
