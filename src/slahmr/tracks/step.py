"""The ``tracks`` step: read a source, select the tracks, put them on the frame grid -> ``tracks.h5``;
and a chunk's view of it (:func:`chunk_tracks`)."""

from __future__ import annotations

import logging
import os
from pathlib import Path
from typing import Any

import numpy as np

from .. import ConfigError, InputError, artifacts
from ..config import step_params
from .grid import grid_arrays, ternary_visibility
from .read import read_detections, tracker_scale
from .select import chunk_interval, select_tracks

log = logging.getLogger(__name__)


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
    if p["source"] == "detect":
        raise ConfigError("steps.tracks.source is detect: the tracks come from `slahmr detect` + `slahmr associate` (docs/frontend.md), not an import")
    artifacts.check_output_path(out_h5)
    frames = artifacts.read(frames_h5, "frames")
    source = Path(source)
    log.info("tracks imported from %s (steps.tracks.source: %s%s)", source, p["source"],
             ": the sequence has a tracker output, imports win" if p["source"] == "auto" else "")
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
