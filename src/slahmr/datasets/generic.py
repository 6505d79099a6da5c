"""``generic`` datasets: the project's own documented layout (the synthetic demo writes it).

One folder per sequence under ``root`` (every sub-folder with a frame source is a sequence)::

    <root>/<seq>/
      frames/                     the frames: an image folder (jpg/png, natural order) ...
      video.<ext>                 ... or one video (mp4/mov/avi/mkv/m4v/webm); not both
      meta.json                   optional {"fps": 30.0}: the rate of an image folder
      intrinsics.txt              optional fx fy cx cy [w h], source pixels: one row (constant) or one per frame
      track_preds/<tid>/<stem>_smpl.json, <stem>_keypoints.json
                                  the tracks, in the official SLAHMR export format (stem = frame file stem)
      tracks.pkl                  ... or a PHALP / 4D-Humans joblib pkl instead of track_preds/
      shot_idcs.json              optional {frame file name: shot index}; with it the sequence is chunked by shot
      keypoints/                  optional OpenPose JSON (one <stem>_keypoints.json per frame, or per-track folders);
                                  default: the keypoints of track_preds/ (or of tracks.pkl)
      gt.npz                      optional ground truth (see slahmr.datasets.ground_truth: joints_world, valid, ...)
      cameras_gt.npz              optional true cameras: R_w2c (T,3,3), t_w2c (T,3) metres, intrins (T,4) source px

Frames of a video are named ``frame_<index:06d>`` (0-based), so track files of a video sequence are
``frame_000000_smpl.json`` etc. Options: ``fps`` (default rate of image folders without meta.json).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from .. import InputError
from ..frames import IMAGE_EXTS, VIDEO_EXTS, natural_key
from . import register
from .base import Adapter, DataSource, Intrinsics, Sequence, sanitize_name, shot_chunk_names
from .ground_truth import GroundTruth, GTCameras, read_cameras_npz, read_gt_npz

META_KEYS = {"fps": "frame rate of the image folder (1/s)", "description": "free text"}


@dataclass(frozen=True)
class GenericPaths:
    """The file names of one generic-layout sequence folder (writers and readers use these)."""

    dir: Path

    @property
    def frames(self) -> Path:
        return self.dir / "frames"

    @property
    def meta(self) -> Path:
        return self.dir / "meta.json"

    @property
    def intrinsics(self) -> Path:
        return self.dir / "intrinsics.txt"

    @property
    def track_preds(self) -> Path:
        return self.dir / "track_preds"

    @property
    def tracks_pkl(self) -> Path:
        return self.dir / "tracks.pkl"

    @property
    def shots(self) -> Path:
        return self.dir / "shot_idcs.json"

    @property
    def keypoints(self) -> Path:
        return self.dir / "keypoints"

    @property
    def gt(self) -> Path:
        return self.dir / "gt.npz"

    @property
    def cameras_gt(self) -> Path:
        return self.dir / "cameras_gt.npz"

    def video(self) -> Path | None:
        vids = [p for p in self.dir.glob("video.*") if p.suffix.lower() in VIDEO_EXTS]
        if len(vids) > 1:
            raise InputError(f"{self.dir}: several videos {sorted(p.name for p in vids)}; keep one")
        return vids[0] if vids else None


def write_meta(path: Path, fps: float, description: str = "") -> Path:
    """Write a generic-layout ``meta.json``."""
    d = {"fps": float(fps)}
    if description:
        d["description"] = description
    path.write_text(json.dumps(d, indent=1))
    return path


def read_meta(path: Path) -> dict:
    try:
        d = json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise InputError(f"{path}: not valid JSON: {e}") from None
    if not isinstance(d, dict):
        raise InputError(f"{path}: expected a JSON object with keys {sorted(META_KEYS)}")
    unknown = sorted(set(d) - set(META_KEYS))
    if unknown:
        raise InputError(f"{path}: unknown keys {unknown}; known: {sorted(META_KEYS)}")
    if "fps" in d and (isinstance(d["fps"], bool) or not isinstance(d["fps"], (int, float)) or d["fps"] <= 0):
        raise InputError(f"{path}: fps must be a positive number, found {d['fps']!r}")
    return d


def read_intrinsics_txt(path: Path) -> np.ndarray:
    """Official ``intrinsics.txt``: one row (constant) or one per frame of ``fx fy cx cy [w h]``.
    Returns (4,) or (N, 4)."""
    try:
        a = np.loadtxt(path, ndmin=2)
    except (ValueError, OSError) as e:
        raise InputError(f"{path}: not a numeric table: {e}") from None
    if a.shape[0] == 1 and a.shape[1] not in (4, 6) and a.size in (4, 6):
        a = a.reshape(1, -1)
    if a.shape[1] == 1 and a.shape[0] in (4, 6):  # the 3DPW export writes one number per line
        a = a.T
    if a.shape[1] not in (4, 6):
        raise InputError(f"{path}: rows must be fx fy cx cy [w h] (4 or 6 columns), found {a.shape[1]}")
    if not np.isfinite(a).all() or (a[:, :2] <= 0).any():
        raise InputError(f"{path}: focal lengths must be positive finite numbers")
    a = a[:, :4]
    return a[0] if len(a) == 1 else a


@register
class GenericAdapter(Adapter):
    type = "generic"
    OPTIONS = {"fps": None}

    def discover(self) -> list[Sequence]:
        self._require_root()
        seqs = []
        for d in sorted((p for p in self.root.iterdir() if p.is_dir()), key=lambda p: natural_key(p.name)):
            paths = GenericPaths(d)
            video = paths.video()
            has_frames = paths.frames.is_dir()
            if video and has_frames:
                raise InputError(f"{d}: both frames/ and {video.name}; a generic sequence has one frame source")
            if not video and not has_frames:
                continue  # not a sequence folder
            meta = read_meta(paths.meta) if paths.meta.is_file() else {}
            fps = meta.get("fps", self.options["fps"])
            n = None
            if has_frames:
                n = sum(1 for c in paths.frames.iterdir() if c.is_file() and c.suffix.lower() in IMAGE_EXTS)
                if n == 0:
                    raise InputError(f"{paths.frames}: no jpg/jpeg/png images")
            if paths.track_preds.is_dir() and paths.tracks_pkl.is_file():
                raise InputError(f"{d}: both track_preds/ and tracks.pkl; keep one track source")
            shots = paths.shots if paths.shots.is_file() else None
            extra: dict = {"paths": paths}
            if paths.track_preds.is_dir():
                extra["tracks"] = DataSource("track_preds", paths.track_preds, shots)
            elif paths.tracks_pkl.is_file():
                extra["tracks"] = DataSource("phalp_pkl", paths.tracks_pkl, shots)
            if paths.keypoints.is_dir():
                extra["keypoints"] = DataSource("openpose_json", paths.keypoints)
            seqs.append(Sequence(sanitize_name(d.name), video or paths.frames, fps=fps if has_frames else None, n_frames=n, extra=extra))
        return seqs

    def chunks(self, seq: Sequence) -> list[str]:
        shots = seq.extra["paths"].shots
        return shot_chunk_names(shots) if shots.is_file() else ["all"]

    def intrinsics(self, seq: Sequence) -> Intrinsics | None:
        paths: GenericPaths = seq.extra["paths"]
        if paths.cameras_gt.is_file():
            return Intrinsics(read_cameras_npz(paths.cameras_gt)[1], str(paths.cameras_gt))
        if paths.intrinsics.is_file():
            return Intrinsics(read_intrinsics_txt(paths.intrinsics), str(paths.intrinsics))
        return None

    def ground_truth_files(self, seq: Sequence) -> list[Path]:
        paths: GenericPaths = seq.extra["paths"]
        return [p for p in (paths.gt, paths.cameras_gt, paths.meta) if p.is_file()] if paths.gt.is_file() else []

    def ground_truth(self, seq: Sequence) -> GroundTruth | None:
        """gt.npz, with the cameras and intrinsics of cameras_gt.npz (row i = source frame i) taken at
        the GT rows' ``frame_index``; fps from gt.npz, else meta.json."""
        paths: GenericPaths = seq.extra["paths"]
        if not paths.gt.is_file():
            return None
        gt = read_gt_npz(paths.gt)
        fi = gt.frame_index
        upd: dict = {}
        if paths.cameras_gt.is_file():
            cams, intr = read_cameras_npz(paths.cameras_gt)
            if fi.size and fi.max() >= len(intr):
                raise InputError(f"{paths.cameras_gt}: {len(intr)} cameras, but {paths.gt} has rows for source frame {int(fi.max())}")
            upd = {"cameras": GTCameras(cams.R_w2c[fi], cams.t_w2c[fi]), "intrinsics": intr[fi]}
        else:
            k = self.intrinsics(seq)
            if k is not None:
                upd["intrinsics"] = k.values if np.ndim(k.values) == 1 else k.for_frames(fi)
        if gt.fps is None and seq.fps is not None:
            upd["fps"] = float(seq.fps)
        try:
            return replace(gt, **upd) if upd else gt
        except InputError as e:
            raise InputError(f"{paths.dir}: {e}") from None
