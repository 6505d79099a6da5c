"""The ``tracks`` step: a tracker's output -> ``tracks.h5`` on the frame grid of ``frames.h5``.

Sources (``steps.tracks.format``, or by the path: ``.pkl`` / folder / ``.json``):

* ``phalp_pkl``: a PHALP or 4D-Humans joblib pkl (:mod:`slahmr.importers.phalp`);
* ``track_preds``: SLAHMR's exported ``track_preds/<seq>/`` JSON folder, with its
  ``shot_idcs/<seq>.json`` (:mod:`slahmr.importers.track_preds`);
* ``posetrack``: PoseTrack annotation JSON: ground-truth tracks (boxes only, no body parameters).

Per track: boxes, ternary visibility, camera-frame SMPL parameters (21 body joints), betas,
translation, shot index. Gaps inside a track are interpolated (slerp for rotations, linear for the
rest) and flagged. Boxes are rescaled to the extracted frames (frames.h5 may be downscaled);
camera-frame translations need no rescaling (image scaling changes the focal in pixels, not the 3D
position), and ``focal`` records the focal they assume, in extracted pixels.

Selection follows the official loader, per chunk: keep tracks with more than ``min_length``
detected frames in the chunk, longest first, at most ``max_tracks`` (or N for ``longest-N``), or
the explicit ids; tracks.h5 holds the union over the sequence's chunks and ``selection.chunks``
lists each chunk's tracks (:func:`chunk_tracks` gives a chunk's view).
"""

from __future__ import annotations

import logging
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from . import InputError, artifacts
from .config import step_params
from .frames import natural_key
from .geometry import fill_gaps_linear, fill_gaps_rotations
from .importers.common import Detections, FrameMatcher, ImportLog, keypoint_boxes

log = logging.getLogger(__name__)


# --------------------------------------------------------------------------------------------
# Reading a source
# --------------------------------------------------------------------------------------------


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
    from .importers import phalp, posetrack, track_preds
    from .importers.common import shots_from_names

    path = Path(path)
    if not path.exists():
        raise InputError(f"{path}: track source not found")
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
        from .datasets.base import read_shot_idcs

        det.shot = shots_from_names(read_shot_idcs(Path(shots)), matcher, str(shots), log_)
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


# --------------------------------------------------------------------------------------------
# Chunks and selection
# --------------------------------------------------------------------------------------------


def chunk_interval(chunk: str, n_frames: int, shot: np.ndarray | None) -> tuple[int, int]:
    """``[start, end)`` of a chunk name on the frames.h5 grid: ``all``, ``<s>-<e>`` or ``shot-<k>``."""
    if chunk == "all":
        return 0, n_frames
    if chunk.startswith("shot-"):
        k = int(chunk[5:])
        idx = np.flatnonzero((shot if shot is not None else np.zeros(n_frames, int)) == k)
        if idx.size == 0:
            raise InputError(f"chunk {chunk!r}: no frame of frames.h5 is in shot {k}")
        return int(idx[0]), int(idx[-1]) + 1
    try:
        s, e = (int(x) for x in chunk.split("-"))
    except ValueError:
        raise InputError(f"chunk {chunk!r}: expected 'all', '<start>-<end>' or 'shot-<k>'") from None
    if not 0 <= s < e <= n_frames:
        raise InputError(f"chunk {chunk!r} is out of range for a sequence of {n_frames} frames (frames.h5)")
    return s, e


def parse_track_ids(spec: Any) -> tuple[str, int | None, list[str] | None]:
    """``"all"`` | ``"longest-N"`` | ``"001-007"`` | list of ids -> (rule, N, ids)."""
    if isinstance(spec, list):
        return "ids", None, [str(x) for x in spec]
    spec = str(spec)
    if spec == "all":
        return "all", None, None
    if spec.startswith("longest-"):
        try:
            n = int(spec.split("-", 1)[1])
        except ValueError:
            raise InputError(f"track_ids {spec!r}: expected longest-<N>") from None
        if n < 1:
            raise InputError(f"track_ids {spec!r}: N must be at least 1")
        return "longest", n, None
    ids = spec.split("-")
    return "ids", None, ids


def _same_id(a: str, b: str) -> bool:
    return a == b or (a.isdigit() and b.isdigit() and int(a) == int(b))


@dataclass
class Selection:
    kept: list[str]  # ordered: longest first
    dropped: dict[str, str]  # tid -> reason
    chunks: dict[str, dict]  # chunk -> {"interval": [s, e], "tracks": [...]}
    lengths: dict[str, int]


def select_tracks(frames_of: dict[str, np.ndarray], intervals: dict[str, tuple[int, int]], track_ids: Any = "all",
                  min_length: int = 20, max_tracks: int = 12) -> Selection:
    """The official track selection, applied per chunk; the result keeps the union.

    Args:
        frames_of: tid -> detected frame indices (frames.h5 grid).
        intervals: chunk name -> [start, end).
        track_ids: ``all`` (the ``max_tracks`` longest), ``longest-N``, or explicit ids.
        min_length: a track needs **more** than this many detected frames in the chunk.
    """
    rule, n_long, ids = parse_track_ids(track_ids)
    lengths = {t: int(len(f)) for t, f in frames_of.items()}
    dropped: dict[str, str] = {}
    for t, n in lengths.items():
        if n == 0:
            dropped[t] = "empty track: no detection on the frames of frames.h5"
        elif n == 1:
            dropped[t] = "a single detected frame"
    usable = [t for t in frames_of if t not in dropped]
    if ids is not None:
        resolved = []
        for want in ids:
            match = [t for t in frames_of if _same_id(t, want)]
            if not match:
                raise InputError(f"track_ids: track {want!r} is not in the source (tracks: {sorted(frames_of, key=natural_key)[:20]})")
            resolved.append(match[0])
    per_chunk: dict[str, dict] = {}
    for c, (s, e) in intervals.items():
        in_chunk = {t: int(((frames_of[t] >= s) & (frames_of[t] < e)).sum()) for t in usable}
        if ids is not None:
            chosen = [t for t in resolved if t in in_chunk]
        else:
            cand = sorted((t for t, n in in_chunk.items() if n > min_length), key=lambda t: (-in_chunk[t], natural_key(t)))
            chosen = cand[: (n_long if rule == "longest" else max_tracks)]
        per_chunk[c] = {"interval": [int(s), int(e)], "tracks": chosen, "lengths": {t: in_chunk[t] for t in chosen}}
    kept_set = {t for v in per_chunk.values() for t in v["tracks"]}
    for t in usable:
        if t in kept_set:
            continue
        if ids is not None:
            dropped[t] = "not among the requested track_ids"
            continue
        best = max(
            (int(((frames_of[t] >= s) & (frames_of[t] < e)).sum()) for s, e in intervals.values()), default=0
        )
        if best <= min_length:
            dropped[t] = f"at most {best} detected frames in every chunk (a track needs more than {min_length})"
        else:
            dropped[t] = f"not among the {n_long if rule == 'longest' else max_tracks} longest tracks of any chunk"
    kept = sorted(kept_set, key=lambda t: (-lengths[t], natural_key(t)))
    return Selection(kept, dropped, per_chunk, lengths)


# --------------------------------------------------------------------------------------------
# Arrays on the frame grid
# --------------------------------------------------------------------------------------------


def ternary_visibility(detected: np.ndarray) -> np.ndarray:
    """(..., T) bool -> int8: -1 outside [first, last] detection, 0 inside but missing, 1 detected."""
    detected = np.asarray(detected, bool)
    T = detected.shape[-1]
    t = np.arange(T)
    any_ = detected.any(-1, keepdims=True)
    first = np.where(any_, np.argmax(detected, -1)[..., None], T)
    last = np.where(any_, T - 1 - np.argmax(detected[..., ::-1], -1)[..., None], -1)
    inside = (t >= first) & (t <= last)
    return np.where(detected, 1, np.where(inside, 0, -1)).astype(np.int8)


def _fill_rot(x: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Slerp-fill gaps of (T, 3) or (T, J, 3) axis-angle between valid frames (outside: unchanged)."""
    if x.ndim == 2:
        return fill_gaps_rotations(x, valid, hold_ends=False)[0]
    return np.stack([fill_gaps_rotations(x[:, j], valid, hold_ends=False)[0] for j in range(x.shape[1])], axis=1)


def grid_arrays(det: Detections, kept: list[str], T: int, scale: float, interpolate: bool,
                box_conf: float, box_margin: float) -> dict[str, np.ndarray]:
    """Per kept track, the tracks.h5 arrays (B, T, ...) on the frame grid (boxes in frame pixels)."""
    B = len(kept)
    out = {
        "vis": np.full((B, T), -1, np.int8),
        "boxes": np.zeros((B, T, 4)),
        "root_orient": np.zeros((B, T, 3)),
        "pose_body": np.zeros((B, T, 21, 3)),
        "betas": np.zeros((B, T, 10)),
        "cam_trans": np.zeros((B, T, 3)),
        "interpolated": np.zeros((B, T), bool),
        "conf": np.zeros((B, T)),
    }
    for b, tid in enumerate(kept):
        tr = det.tracks[tid]
        f = tr.frames
        detected = np.zeros(T, bool)
        detected[f] = True
        vis = ternary_visibility(detected)
        out["vis"][b] = vis
        inside = vis >= 0
        if tr.boxes is not None:
            box, box_ok = tr.boxes, np.ones(len(f), bool)
        else:
            box, box_ok = keypoint_boxes(tr.keypoints, box_conf, box_margin) if tr.keypoints is not None else (np.zeros((len(f), 4)), np.zeros(len(f), bool))
            if not box_ok.all():
                det.log.warn(f"detections with fewer than 2 keypoints of confidence >= {box_conf}: box interpolated", tr.sources[int(np.argmin(box_ok))])
        bgrid, bvalid = np.zeros((T, 4)), np.zeros(T, bool)
        bgrid[f[box_ok]] = box[box_ok] * scale
        bvalid[f[box_ok]] = True
        if bvalid.any():
            filled = fill_gaps_linear(bgrid, bvalid, hold_ends=True)[0]
            out["boxes"][b][inside] = filled[inside]
        else:
            det.log.warn("tracks with no box at all (no keypoints): boxes zero", tid)
        if tr.conf is not None:
            out["conf"][b, f] = tr.conf
        if not det.has_params:
            continue
        for k in ("root_orient", "pose_body", "betas", "cam_trans"):
            out[k][b, f] = getattr(tr, k)
        if interpolate and (inside & ~detected).any():
            out["root_orient"][b] = _fill_rot(out["root_orient"][b], detected)
            out["pose_body"][b] = _fill_rot(out["pose_body"][b], detected)
            for k in ("betas", "cam_trans"):
                out[k][b] = fill_gaps_linear(out[k][b], detected, hold_ends=False)[0]
            out["interpolated"][b] = inside & ~detected
    return out


# --------------------------------------------------------------------------------------------
# The step
# --------------------------------------------------------------------------------------------


def import_tracks(
    frames_h5: str | os.PathLike,
    source: str | os.PathLike,
    out_h5: str | os.PathLike,
    params: dict[str, Any] | None = None,
) -> artifacts.Artifact:
    """Import a tracker output for the sequence of ``frames_h5`` and write ``out_h5``.

    ``params`` is the ``steps.tracks`` section (defaults from the schema). Raises InputError when
    no track survives the selection, naming the longest track and the rule.
    """
    p = step_params("tracks", params)
    frames = artifacts.read(frames_h5, "frames")
    source = Path(source)
    det = read_detections(source, frames, p["format"], p["match"], p["shots"])
    T = frames.dims["N"]
    image_size = det.image_size or (tuple(p["tracker_image_size"]) if p["tracker_image_size"] else None)
    scale = tracker_scale(frames, image_size, str(source))
    shot = det.shot if det.shot is not None else np.zeros(T, np.int64)
    chunks = p["chunks"] or ["all"]
    intervals = {c: chunk_interval(c, T, shot) for c in chunks}
    sel = select_tracks({t: tr.frames for t, tr in det.tracks.items()}, intervals, p["track_ids"], p["min_length"], p["max_tracks"])
    if not sel.kept:
        if not det.tracks:
            raise InputError(f"{source}: no track has a detection on the {T} frames of {frames.path}")
        longest = max(sel.lengths, key=lambda t: sel.lengths[t])
        raise InputError(
            f"{source}: no usable track among {len(det.tracks)} (longest: {longest} with {sel.lengths[longest]} detected "
            f"frames; the rule keeps tracks with more than {p['min_length']} detected frames in a chunk, "
            f"track_ids={p['track_ids']!r}); lower steps.tracks.min_length or check the tracker output"
        )
    arrays = grid_arrays(det, sel.kept, T, scale, p["interpolate"], p["box_conf"], p["box_margin"])
    if image_size is None:
        a = frames.attrs
        rw, rh = (a["source_height"], a["source_width"]) if a["rotation_deg"] in (90, 270) else (a["source_width"], a["source_height"])
        image_size = (float(rw), float(rh))
    focal = 0.5 * (image_size[0] + image_size[1]) * scale
    for tid, why in sel.dropped.items():
        log.info("%s: track %s dropped: %s", source, tid, why)
    det.log.emit(str(source))
    data = {"track_ids": sel.kept, "shot": shot.astype(np.int32), **arrays}
    if det.source_format in ("track_preds_json",):
        del data["conf"]  # the JSON files carry no detection confidence
    attrs = {
        "source_format": det.source_format,
        "source": str(source),
        "focal": float(focal),
        "width": int(frames.attrs["width"]),
        "height": int(frames.attrs["height"]),
        "selection": {
            "rule": p["track_ids"],
            "min_length": p["min_length"],
            "max_tracks": p["max_tracks"],
            "kept": sel.kept,
            "dropped": sel.dropped,
            "lengths": sel.lengths,
            "chunks": sel.chunks,
            "match": p["match"],
        },
        "warnings": det.log.as_list(),
        "has_params": bool(det.has_params),
        "image_scale": float(scale),
    }
    inputs = {"frames": frames_h5, "source": source}
    if p["shots"]:
        inputs["shots"] = p["shots"]
    artifacts.write(out_h5, "tracks", data, attrs, params=p, inputs=inputs)
    log.info("%s: %d tracks (%d dropped) over %d frames from %s", out_h5, len(sel.kept), len(sel.dropped), T, source)
    return artifacts.read(out_h5, "tracks")


def chunk_tracks(tracks: artifacts.Artifact, chunk: str) -> dict[str, Any]:
    """A chunk's view of tracks.h5: the chunk's selected tracks and their visibility recomputed on
    the chunk (-1 outside the track's first..last detection *inside the chunk*), as the official
    loader sees a data interval.

    Returns ``{"interval": (s, e), "index": (B_c,) rows of tracks.h5, "track_ids": [...],
    "vis": (B_c, e - s) int8}``.
    """
    sel = tracks.attrs["selection"]
    if chunk not in sel["chunks"]:
        raise InputError(f"{tracks.path}: chunk {chunk!r} was not part of the selection (chunks: {sorted(sel['chunks'])})")
    c = sel["chunks"][chunk]
    s, e = c["interval"]
    ids = tracks["track_ids"].tolist()
    index = np.array([ids.index(t) for t in c["tracks"]], dtype=np.int64)
    vis = ternary_visibility(tracks["vis"][index, s:e] == 1)
    return {"interval": (s, e), "index": index, "track_ids": list(c["tracks"]), "vis": vis}


# --------------------------------------------------------------------------------------------
# Command line: slahmr tracks
# --------------------------------------------------------------------------------------------


def add_arguments(p) -> None:
    p.add_argument("frames", help="frames.h5 of the sequence")
    p.add_argument("source", help="PHALP/4D-Humans .pkl, a track_preds/<seq> folder, or a PoseTrack annotation .json")
    p.add_argument("out", help="output tracks.h5")
    p.add_argument("--params", help="steps.tracks parameters as JSON, or @file.yaml")
    p.add_argument("--format", choices=["auto", "phalp_pkl", "track_preds", "posetrack"], help="source format (default: by the path)")
    p.add_argument("--shots", help="shot_idcs JSON {frame file name: shot index}")
    p.add_argument("--track-ids", help="all | longest-N | 001-007 (official syntax)")
    p.add_argument("--chunks", help="comma-separated chunk names to select for (all, <s>-<e>, shot-<k>)")
    p.add_argument("--match", choices=["name", "order"], help="how tracker frames map to frames.h5 (default: name)")


def run(args) -> int:
    from .config import parse_params_arg

    params = parse_params_arg(args.params)
    for key in ("format", "shots", "match"):
        if getattr(args, key) is not None:
            params[key] = getattr(args, key)
    if args.track_ids is not None:
        params["track_ids"] = args.track_ids
    if args.chunks is not None:
        params["chunks"] = [c.strip() for c in args.chunks.split(",") if c.strip()]
    art = import_tracks(args.frames, args.source, args.out, params)
    lengths = art.attrs["selection"]["lengths"]
    kept = ", ".join(f"{t} ({lengths[t]})" for t in art["track_ids"].tolist())
    print(f"{art.path}: {art.dims['B']} tracks over {art.dims['T']} frames: {kept}; "
          f"{len(art.attrs['selection']['dropped'])} dropped, {len(art.attrs['warnings'])} kinds of warnings")
    return 0
