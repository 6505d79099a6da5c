"""The ``keypoints`` step: keypoints of every track of tracks.h5, imported or detected -> ``keypoints.h5``."""

from __future__ import annotations

import logging
import os
from pathlib import Path
from typing import Any

import numpy as np

from .. import InputError, artifacts
from ..config import step_params
from ..frames import frame_paths, regular_file
from ..importers.common import ImportLog, clamp_confidences, threshold_keypoints
from ..tracks import read_detections, tracker_scale
from .detector import detect_keypoints, load_model
from .sources import KeypointSink, put_per_track, read_openpose_frames, read_posetrack, resolve_source

log = logging.getLogger(__name__)


def import_keypoints(
    tracks_h5: str | os.PathLike,
    frames_h5: str | os.PathLike,
    out_h5: str | os.PathLike,
    params: dict[str, Any] | None = None,
) -> artifacts.Artifact:
    """Keypoints for every track of ``tracks_h5`` -> ``out_h5`` (``params``: ``steps.keypoints``)."""
    p = step_params("keypoints", params)
    artifacts.check_output_path(out_h5)
    tracks = artifacts.read(tracks_h5, "tracks")
    frames = artifacts.read(frames_h5, "frames")
    if tracks.dims["T"] != frames.dims["N"]:
        raise InputError(f"{tracks_h5} has {tracks.dims['T']} frames but {frames_h5} has {frames.dims['N']}: not the same sequence")
    src, path = resolve_source(p, tracks)
    log_ = ImportLog()
    sink = KeypointSink(tracks, path or Path(str(p["detector"]["model"])), log_)
    if src == "onnx":
        d = p["detector"]
        model = load_model(d["model"], d["kind"], d["input_size"], d["device"], d["channel_order"])
        sink.kp = detect_keypoints(frame_paths(frames), tracks["boxes"], tracks["vis"] == 1, model)
        source_str, inputs = str(d["model"]), {"model": d["model"]}
    else:
        if not path.exists():
            raise InputError(f"{path}: keypoint source not found")
        if not path.is_dir():
            regular_file(path, "keypoint source")
        inputs = {"source": path}
        source_str = str(path)
        if src == "vitpose_pkl":
            det = read_detections(path, frames, "phalp_pkl", p["match"], log_=log_)
            put_per_track(sink, det, tracker_scale(frames, det.image_size, str(path)))
        elif src == "track_preds_json" or (src == "openpose_json" and any(c.is_dir() for c in path.iterdir())):
            det = read_detections(path, frames, "track_preds", p["match"], with_params=False, log_=log_)
            same = Path(tracks.attrs["source"]) == path and "image_scale" in tracks.attrs
            put_per_track(sink, det, tracks.attrs["image_scale"] if same else float(frames.attrs["scale"]))
        elif src == "openpose_json":
            read_openpose_frames(sink, path, frames, tracks, p)
        elif src == "posetrack":
            read_posetrack(sink, path, frames, tracks, p)
        else:  # pragma: no cover - the schema's enum forbids it
            raise InputError(f"unknown keypoint source {src!r}")
    kp = threshold_keypoints(clamp_confidences(sink.kp, sink.ids, log_), p["conf_threshold"])
    n_det = int((tracks["vis"] == 1).sum())
    n_with = int(((kp[..., 2] > 0).any(-1) & (tracks["vis"] == 1)).sum())
    if n_det and n_with < n_det:
        log_.warn("detected track frames without any keypoint above the threshold", f"{n_det - n_with} of {n_det}")
    log_.emit(source_str)
    attrs = {"source_format": src, "source": source_str, "conf_threshold": float(p["conf_threshold"]), "warnings": log_.as_list()}
    artifacts.write(out_h5, "keypoints", {"track_ids": tracks["track_ids"], "keypoints": kp.astype(np.float32)}, attrs,
                    params=p, inputs={"tracks": tracks_h5, "frames": frames_h5, **inputs})
    log.info("%s: keypoints of %d tracks from %s (%s)", out_h5, tracks.dims["B"], source_str, src)
    return artifacts.read(out_h5, "keypoints")
