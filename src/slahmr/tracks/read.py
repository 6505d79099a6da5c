"""Reading a tracker's output (PHALP / 4D-Humans pkl, track_preds JSON, PoseTrack) onto the frames.h5 grid."""

from __future__ import annotations

import os
from pathlib import Path

from .. import InputError, artifacts
from ..datasets.base import read_shot_idcs
from ..frames import regular_file
from ..importers import phalp, posetrack, track_preds
from ..importers.common import Detections, FrameMatcher, ImportLog, check_translations, shots_from_names


def guess_format(path: Path) -> str:
    """``phalp_pkl`` for a .pkl, ``track_preds`` for a folder, ``posetrack`` for a .json."""
    if path.is_dir():
        return "track_preds"
    if path.suffix.lower() == ".pkl":
        return "phalp_pkl"
    if path.suffix.lower() == ".json":
        return "posetrack"
    raise InputError(f"{path}: cannot tell the track format (a .pkl, a track_preds folder or a PoseTrack .json); set steps.tracks.format")


def read_detections(path: str | os.PathLike, frames: artifacts.Artifact, fmt: str = "auto", match: str = "name",
                    shots: str | os.PathLike | None = None, with_params: bool = True,
                    log_: ImportLog | None = None) -> Detections:
    """Read any supported track source onto the frames.h5 grid (tracker pixels)."""
    path = Path(path)
    if not path.exists():
        raise InputError(f"{path}: track source not found")
    if not path.is_dir():
        regular_file(path, "track source")
    fmt = guess_format(path) if fmt == "auto" else fmt
    matcher = FrameMatcher(frames, match)
    log_ = log_ if log_ is not None else ImportLog()
    if fmt == "phalp_pkl":
        det = phalp.read_phalp_pkl(path, matcher, log_)
    elif fmt == "track_preds":
        det = track_preds.read_track_preds(path, matcher, log_, with_params=with_params)
    elif fmt == "posetrack":
        det = posetrack.read_posetrack_tracks(path, matcher, log_)
    else:
        raise InputError(f"unknown track format {fmt!r}; expected phalp_pkl, track_preds or posetrack")
    if shots is not None:
        det.shot = shots_from_names(read_shot_idcs(regular_file(shots, "shot file")), matcher, str(shots), log_)
    check_translations(det)
    return det


def tracker_scale(frames: artifacts.Artifact, image_size: tuple[float, float] | None, where: str) -> float:
    """Frame pixels per tracker pixel. Without a recorded tracker image size, the tracker is taken
    to have run on the source frames (frames.h5 ``scale``)."""
    a = frames.attrs
    if image_size is None:
        return float(a["scale"])
    tw, th = image_size
    rx, ry = a["width"] / tw, a["height"] / th
    if abs(rx - ry) > 0.01 * max(rx, ry):
        raise InputError(
            f"{where}: the tracker's images are {tw:g}x{th:g} but the frames are {a['width']}x{a['height']} "
            "(another aspect ratio): the tracks belong to other frames"
        )
    return float(0.5 * (rx + ry))
