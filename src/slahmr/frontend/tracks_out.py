"""Associated detections -> ``tracks.h5`` + ``keypoints.h5`` in the existing schemas.

:func:`track_detections` gathers each track's detections into the importers' structure
(:class:`slahmr.importers.common.Detections`, source format ``detect``) with its initial bodies
(:func:`slahmr.frontend.bodies.track_bodies`); :func:`write_tracks` puts them on the frame grid
with the tracks step's own selection and gap filling (:func:`slahmr.tracks.select_tracks`,
:func:`slahmr.tracks.grid_arrays`) and writes both artifacts.
"""

from __future__ import annotations

import logging
import os
from pathlib import Path
from typing import Any

import numpy as np

from .. import InputError, artifacts
from ..importers.common import (
    Detections,
    ImportLog,
    TrackDetections,
    threshold_keypoints,
)

log = logging.getLogger(__name__)

SOURCE_FORMAT = "detect"


def track_id(k: int) -> str:
    """The id of the k-th track (0-based): '001', '002', ..."""
    return f"{k + 1:03d}"


def track_detections(art, assigned: np.ndarray, model=None, ik: dict | None = None, source: str | Path = "") -> Detections:
    """Tracks of an association as importer detections.

    Args:
        art: the detections artifact (or any mapping with its datasets); assigned (D,) track index
            per row (-1: none, :func:`slahmr.frontend.associate.associate`); model: a body model for
            the initial bodies (None: no body parameters, ``has_params`` false); ik: IK overrides.
    """
    from .bodies import track_bodies

    assigned = np.asarray(assigned, np.int64)
    tracks: dict[str, TrackDetections] = {}
    log_ = ImportLog()
    for k in np.unique(assigned[assigned >= 0]):
        rows = np.flatnonzero(assigned == k)
        frames = np.asarray(art["frame"])[rows].astype(np.int64)
        if (np.diff(frames) <= 0).any():
            raise InputError(f"{source}: track {track_id(int(k))} has two detections in one frame")
        tr = TrackDetections(
            track_id(int(k)), frames,
            boxes=np.asarray(art["boxes"], float)[rows],
            conf=np.asarray(art["presence"], float)[rows],
            keypoints=np.asarray(art["keypoints"], float)[rows],
            sources=[f"{source}: row {r}" for r in rows],
        )
        if model is not None:
            b = track_bodies(model, np.asarray(art["world"], float)[rows], np.asarray(art["cam_root"], float)[rows], ik)
            tr.root_orient, tr.pose_body, tr.cam_trans = b.root_orient, b.pose_body, b.cam_trans
            tr.betas = np.zeros((len(rows), 10))
            log.debug("track %s: IK error %.0f mm over %d frames", tr.tid, b.err_mm, len(rows))
        tracks[tr.tid] = tr
    return Detections(tracks, SOURCE_FORMAT, Path(source), has_params=model is not None, log=log_)


def write_tracks(det: Detections, frames_h5: str | os.PathLike, out_tracks: str | os.PathLike,
                 out_keypoints: str | os.PathLike, focal: float, tracks_params: dict[str, Any] | None = None,
                 keypoint_params: dict[str, Any] | None = None, inputs: dict[str, Any] | None = None,
                 extra_params: dict[str, Any] | None = None) -> tuple[artifacts.Artifact, artifacts.Artifact]:
    """tracks.h5 and keypoints.h5 of associated detections (``tracks_params``: ``steps.tracks`` keys
    for the selection and gap filling; ``keypoint_params``: ``steps.keypoints`` keys, ``conf_threshold``)."""
    from ..config import step_params
    from ..tracks import chunk_interval, grid_arrays, select_tracks

    pt = step_params("tracks", tracks_params)
    pk = step_params("keypoints", keypoint_params)
    frames = artifacts.read(frames_h5, "frames")
    T = int(frames.dims["N"])
    shot = np.zeros(T, np.int64)
    intervals = {c: chunk_interval(c, T, shot) for c in (pt["chunks"] or ["all"])}
    sel = select_tracks({t: tr.frames for t, tr in det.tracks.items()}, intervals, pt["track_ids"], pt["min_length"], pt["max_tracks"])
    if not sel.kept:
        longest = max(sel.lengths, key=sel.lengths.get) if sel.lengths else None
        raise InputError(
            f"{det.source}: no usable track among {len(det.tracks)}"
            + (f" (longest: {longest} with {sel.lengths[longest]} frames" if longest else " (no person was tracked")
            + f"; a track needs more than {pt['min_length']} detected frames); lower steps.tracks.min_length"
        )
    arrays = grid_arrays(det, sel.kept, T, 1.0, pt["interpolate"], pt["box_conf"], pt["box_margin"])
    for tid, why in sel.dropped.items():
        log.info("%s: track %s dropped: %s", det.source, tid, why)
    det.log.emit(str(det.source))
    params = {"tracks": pt, "keypoints": {"conf_threshold": pk["conf_threshold"]}, **(extra_params or {})}
    attrs = {
        "source_format": SOURCE_FORMAT,
        "source": str(det.source),
        "focal": float(focal),
        "width": int(frames.attrs["width"]),
        "height": int(frames.attrs["height"]),
        "selection": {"rule": pt["track_ids"], "min_length": pt["min_length"], "max_tracks": pt["max_tracks"],
                      "kept": sel.kept, "dropped": sel.dropped, "lengths": sel.lengths, "chunks": sel.chunks},
        "warnings": det.log.as_list(),
        "has_params": bool(det.has_params),
        "image_scale": 1.0,
    }
    ins = {"frames": frames_h5, **(inputs or {})}
    artifacts.write(out_tracks, "tracks", {"track_ids": sel.kept, "shot": shot.astype(np.int32), **arrays}, attrs,
                    params=params, inputs=ins)
    kp = np.zeros((len(sel.kept), T, 17, 3))
    for b, tid in enumerate(sel.kept):
        tr = det.tracks[tid]
        kp[b, tr.frames] = tr.keypoints
    kp = threshold_keypoints(kp, pk["conf_threshold"])
    kattrs = {"source_format": SOURCE_FORMAT, "source": str(det.source), "conf_threshold": float(pk["conf_threshold"]),
              "warnings": []}
    artifacts.write(out_keypoints, "keypoints", {"track_ids": sel.kept, "keypoints": kp.astype(np.float32)}, kattrs,
                    params=params, inputs={**ins, "tracks": out_tracks})
    log.info("%s: %d tracks (%d dropped) over %d frames from %s", out_tracks, len(sel.kept), len(sel.dropped), T, det.source)
    return artifacts.read(out_tracks, "tracks"), artifacts.read(out_keypoints, "keypoints")


def associate_step(frames_h5: str | os.PathLike, detections_h5: str | os.PathLike, out_tracks: str | os.PathLike,
                   out_keypoints: str | os.PathLike, params: dict[str, Any] | None = None,
                   cameras_h5: str | os.PathLike | None = None, alpha: float = 1.0, body: dict | None = None,
                   bodies: bool = True) -> tuple[artifacts.Artifact, artifacts.Artifact]:
    """The ``associate`` step: detections.h5 [+ cameras.h5] -> tracks.h5 + keypoints.h5.

    ``params``: ``{"associate": AssociateParams fields, "tracks": steps.tracks keys, "keypoints":
    steps.keypoints keys, "ik": steps.mocap IK keys}``; ``body``: the ``body:`` config section of
    the model the initial bodies are fitted with (default anny); ``bodies=False`` writes no body
    parameters (``has_params`` false).
    """
    from .associate import (
        AssociateParams,
        Observations,
        associate,
        cameras_from_artifact,
    )
    from .schema import read_detections

    params = dict(params or {})
    bad = sorted(set(params) - {"associate", "tracks", "keypoints", "ik"})
    if bad:
        raise InputError(f"unknown association parameter sections {bad}; expected associate, tracks, keypoints, ik")
    pa = AssociateParams.from_dict(params.get("associate"))
    source = (params.get("tracks") or {}).get("source", "detect")
    log.info("tracks from the open front end (steps.tracks.source: %s%s), %s cues", source,
             ": the sequence has no tracker output" if source == "auto" else "",
             f"world (cameras {cameras_h5}, alpha {alpha:g})" if cameras_h5 is not None else "camera-frame")
    art = read_detections(detections_h5)
    N = int(art["masks"].shape[0])
    cams = None
    inputs = {"detections": detections_h5}
    if cameras_h5 is not None:
        cams = cameras_from_artifact(artifacts.read(cameras_h5, "cameras"), N, alpha)
        inputs["cameras"] = cameras_h5
    assigned = associate(Observations.from_artifact(art), pa, cams, N)
    model = None
    if bodies:
        from ..body.factory import load_body_model

        model = load_body_model(body)
    det = track_detections(art, assigned, model, params.get("ik"), source=detections_h5)
    extra = {"associate": pa.as_dict(), "alpha": float(alpha), "cameras": cameras_h5 is not None, "bodies": bool(bodies)}
    return write_tracks(det, frames_h5, out_tracks, out_keypoints, float(art.attrs["focal"]), params.get("tracks"),
                        params.get("keypoints"), inputs, extra)
