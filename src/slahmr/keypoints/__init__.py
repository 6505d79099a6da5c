"""The ``keypoints`` step: COCO-17 keypoints per track and frame -> ``keypoints.h5``.

Sources (``steps.keypoints.source``):

* ``vitpose_pkl``: the ViTPose arrays inside a PHALP / 4D-Humans pkl (``extra_data`` / ``vitpose``);
* ``track_preds_json``: SLAHMR's ``<tid>/<frame>_keypoints.json`` (nested 25x3, or flat);
* ``openpose_json``: plain OpenPose output, one ``<frame>_keypoints.json`` per frame with all people
  (flat 75 or 54 values each), or one folder per track like ``track_preds``;
* ``posetrack``: PoseTrack annotations (by track id for PoseTrack tracks, else by box IoU);
* ``onnx`` (alias ``rtmlib``, its former name): a top-down RTMPose/ViTPose ONNX model run by
  onnxruntime on the track boxes (:mod:`.detector`).

OpenPose-25 / COCO-18 layouts are reordered to COCO-17. Coordinates are rescaled to the extracted
frames. Confidences below ``conf_threshold`` (0.4) zero the point (x, y and confidence), as the
official loader does. Keypoints of a track that tracks.h5 never heard of are an error; those of
tracks the selection dropped are ignored and counted.
"""

from __future__ import annotations

import logging
import os
from pathlib import Path
from typing import Any

import numpy as np

from .. import InputError, artifacts
from ..config import step_params
from ..importers.common import (
    FrameMatcher,
    ImportLog,
    box_iou,
    keypoint_boxes,
    layout_for,
    threshold_keypoints,
    to_coco17,
)
from ..tracks import _same_id, tracker_scale

log = logging.getLogger(__name__)

_FROM_TRACKS = {"4dhumans_pkl": "vitpose_pkl", "phalp_pkl": "vitpose_pkl", "track_preds_json": "track_preds_json",
                "posetrack": "posetrack"}
DETECTOR_SOURCES = ("onnx", "rtmlib")  # rtmlib: the detector backend's former name, still accepted


def resolve_source(p: dict, tracks: artifacts.Artifact) -> tuple[str, Path | None]:
    """(source format, path) from the params, falling back on the tracks' own source."""
    src, path = p["source"], p["path"]
    if src in DETECTOR_SOURCES:
        return "onnx", None
    if src == "auto":
        if path is not None:
            pth = Path(path)
            if pth.suffix == ".pkl":
                src = "vitpose_pkl"
            elif pth.suffix == ".json":
                src = "posetrack"
            elif pth.is_dir() and not any(c.is_dir() for c in pth.iterdir()):
                src = "openpose_json"  # per-frame files with every person
            else:
                src = "track_preds_json"
        elif tracks.attrs["source_format"] in _FROM_TRACKS:
            src, path = _FROM_TRACKS[tracks.attrs["source_format"]], tracks.attrs["source"]
        elif p["detector"]["model"]:
            return "onnx", None
        else:
            raise InputError(
                f"{tracks.path}: no keypoint source: the tracks come from {tracks.attrs['source_format']!r}; "
                "set steps.keypoints.path or a detector model (steps.keypoints.detector.model)"
            )
    if path is None:
        if _FROM_TRACKS.get(tracks.attrs["source_format"]) == src:
            path = tracks.attrs["source"]
        else:
            raise InputError(f"steps.keypoints.source {src!r} needs steps.keypoints.path")
    return src, Path(path)


class _Sink:
    """Collects keypoints per tracks.h5 row; checks track ids against the selection."""

    def __init__(self, tracks: artifacts.Artifact, source: Path, log_: ImportLog):
        self.ids = tracks["track_ids"].tolist()
        sel = tracks.attrs["selection"]
        self.dropped = list(sel.get("dropped", {}))
        self.vis = tracks["vis"]
        self.kp = np.zeros(self.vis.shape + (17, 3))
        self.source, self.log = source, log_

    def row(self, tid: str) -> int | None:
        for i, t in enumerate(self.ids):
            if _same_id(t, tid):
                return i
        if any(_same_id(t, tid) for t in self.dropped):
            self.log.warn("keypoints of tracks dropped by the track selection ignored", tid)
            return None
        raise InputError(
            f"{self.source}: track {tid!r} has keypoints but is not a track of tracks.h5 "
            f"(tracks: {self.ids}; dropped: {self.dropped[:10]}): the keypoints belong to another tracker run"
        )

    def put(self, b: int, frames: np.ndarray, kp: np.ndarray, where: list[str] | None = None) -> None:
        off = self.vis[b, frames] != 1
        if off.any():
            self.log.warn("keypoints at frames where the track has no detection kept", where[int(np.argmax(off))] if where else str(self.ids[b]))
        self.kp[b, frames] = kp


def _per_track(sink: _Sink, det, scale: float) -> None:
    for tid, tr in det.tracks.items():
        b = sink.row(tid)
        if b is None or tr.keypoints is None:
            continue
        kp = tr.keypoints.copy()
        kp[..., :2] *= scale
        sink.put(b, tr.frames, kp, tr.sources)


def _associate(sink: _Sink, boxes: np.ndarray, frame: int, people_boxes: np.ndarray, people_kp: np.ndarray,
               min_iou: float, where: str) -> None:
    """Match people of one frame to the tracks detected there by box IoU (Hungarian)."""
    from scipy.optimize import linear_sum_assignment

    cand = np.flatnonzero(sink.vis[:, frame] == 1)
    if len(people_boxes) == 0:
        return
    if len(cand) == 0:
        sink.log.warn("people in frames with no detected track ignored", where)
        return
    iou = box_iou(people_boxes, boxes[cand, frame])
    r, c = linear_sum_assignment(-iou)
    matched = set()
    for i, j in zip(r, c):
        if iou[i, j] >= min_iou:
            sink.kp[cand[j], frame] = people_kp[i]
            matched.add(i)
    if len(matched) < len(people_boxes):
        sink.log.warn(f"people not matched to a track (box IoU < {min_iou}) ignored", where)


def _openpose_frames(sink: _Sink, folder: Path, frames: artifacts.Artifact, tracks: artifacts.Artifact, p: dict) -> None:
    """Plain OpenPose: one ``<stem>_keypoints.json`` per frame with every person, matched by IoU."""
    from ..importers.track_preds import KP_SUFFIX, read_people_json

    files = {f.name[: -len(KP_SUFFIX)]: f for f in folder.iterdir() if f.is_file() and f.name.endswith(KP_SUFFIX)}
    if not files:
        raise InputError(f"{folder}: no <frame>_keypoints.json files")
    mapping = FrameMatcher(frames, p["match"]).match(list(files), str(folder), sink.log)
    scale = float(frames.attrs["scale"])
    for stem, f in files.items():
        t = mapping[stem]
        if t is None:
            continue
        people = read_people_json(f, sink.log)
        if not people:
            continue
        kp = np.stack([to_coco17(a, layout_for(a.shape[0], str(f))) for a in people])
        kp[..., :2] *= scale
        pb, ok = keypoint_boxes(kp, p["conf_threshold"], 0.1)
        _associate(sink, tracks["boxes"], t, pb[ok], kp[ok], p["min_iou"], str(f))


def _posetrack(sink: _Sink, path: Path, frames: artifacts.Artifact, tracks: artifacts.Artifact, p: dict) -> None:
    from ..importers.posetrack import read_posetrack_json

    seq = read_posetrack_json(path)
    mapping = FrameMatcher(frames, p["match"]).match(seq.images, str(path), sink.log)
    scale = float(frames.attrs["scale"])
    by_id = tracks.attrs["source_format"] == "posetrack"
    per_frame: dict[int, list] = {}
    for person in seq.people:
        t = mapping.get(person.image)
        if t is None:
            continue
        kp = person.keypoints.copy()
        kp[:, :2] *= scale
        if by_id:
            b = sink.row(person.track_id)
            if b is not None:
                sink.put(b, np.array([t]), kp[None], [f"{path}: {person.image}"])
        else:
            per_frame.setdefault(t, []).append((person.box * scale, kp))
    for t, items in per_frame.items():
        _associate(sink, tracks["boxes"], t, np.stack([i[0] for i in items]), np.stack([i[1] for i in items]),
                   p["min_iou"], f"{path}: frame {t}")


def import_keypoints(
    tracks_h5: str | os.PathLike,
    frames_h5: str | os.PathLike,
    out_h5: str | os.PathLike,
    params: dict[str, Any] | None = None,
) -> artifacts.Artifact:
    """Keypoints for every track of ``tracks_h5`` -> ``out_h5`` (``params``: ``steps.keypoints``)."""
    from ..frames import frame_paths
    from ..tracks import read_detections

    p = step_params("keypoints", params)
    tracks = artifacts.read(tracks_h5, "tracks")
    frames = artifacts.read(frames_h5, "frames")
    if tracks.dims["T"] != frames.dims["N"]:
        raise InputError(f"{tracks_h5} has {tracks.dims['T']} frames but {frames_h5} has {frames.dims['N']}: not the same sequence")
    src, path = resolve_source(p, tracks)
    log_ = ImportLog()
    sink = _Sink(tracks, path or Path(str(p["detector"]["model"])), log_)
    if src == "onnx":
        from .detector import detect_keypoints, load_model

        d = p["detector"]
        model = load_model(d["model"], d["kind"], d["input_size"], d["device"], d["channel_order"])
        sink.kp = detect_keypoints(frame_paths(frames), tracks["boxes"], tracks["vis"] == 1, model)
        source_str, inputs = str(d["model"]), {"model": d["model"]}
    else:
        if not path.exists():
            raise InputError(f"{path}: keypoint source not found")
        inputs = {"source": path}
        source_str = str(path)
        if src == "vitpose_pkl":
            det = read_detections(path, frames, "phalp_pkl", p["match"], log_=log_)
            _per_track(sink, det, tracker_scale(frames, det.image_size, str(path)))
        elif src == "track_preds_json" or (src == "openpose_json" and any(c.is_dir() for c in path.iterdir())):
            det = read_detections(path, frames, "track_preds", p["match"], with_params=False, log_=log_)
            same = Path(tracks.attrs["source"]) == path and "image_scale" in tracks.attrs
            _per_track(sink, det, tracks.attrs["image_scale"] if same else float(frames.attrs["scale"]))
        elif src == "openpose_json":
            _openpose_frames(sink, path, frames, tracks, p)
        elif src == "posetrack":
            _posetrack(sink, path, frames, tracks, p)
        else:  # pragma: no cover - the schema's enum forbids it
            raise InputError(f"unknown keypoint source {src!r}")
    kp = threshold_keypoints(sink.kp, p["conf_threshold"])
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


# --------------------------------------------------------------------------------------------
# Command line: slahmr keypoints
# --------------------------------------------------------------------------------------------


def add_arguments(p) -> None:
    p.add_argument("tracks", help="tracks.h5 of the sequence")
    p.add_argument("frames", help="frames.h5 of the sequence")
    p.add_argument("out", help="output keypoints.h5")
    p.add_argument("--params", help="steps.keypoints parameters as JSON, or @file.yaml")
    p.add_argument("--source", choices=["auto", "vitpose_pkl", "track_preds_json", "openpose_json", "posetrack", "onnx", "rtmlib"],
                   help="keypoint source (onnx: run the detector model; rtmlib is an alias of onnx)")
    p.add_argument("--path", help="keypoint file or folder (default: the tracks' source)")
    p.add_argument("--model", help="ONNX pose model for --source onnx")
    p.add_argument("--conf-threshold", type=float, help="confidences below this are zeroed (default 0.4)")


def run(args) -> int:
    from ..config import parse_params_arg

    params = parse_params_arg(args.params)
    if args.source is not None:
        params["source"] = args.source
    if args.path is not None:
        params["path"] = args.path
    if args.conf_threshold is not None:
        params["conf_threshold"] = args.conf_threshold
    if args.model is not None:
        params.setdefault("detector", {})["model"] = args.model
    art = import_keypoints(args.tracks, args.frames, args.out, params)
    kp = art["keypoints"]
    frac = float((kp[..., 2] > 0).mean()) if kp.size else 0.0
    print(f"{art.path}: {art.dims['B']} tracks x {art.dims['T']} frames from {art.attrs['source_format']}; "
          f"{100 * frac:.1f}% of points above {art.attrs['conf_threshold']}")
    return 0
