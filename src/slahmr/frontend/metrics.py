"""Tracking metrics against ground-truth identities: ID switches, MOTA, IDF1 (``motmetrics``).

A predicted track and a ground-truth person can match in a frame when their boxes overlap by IoU
>= ``min_iou`` (0.5, the MOTChallenge rule); ``motmetrics`` then counts, over the sequence, misses,
false positives, identity switches (a person's matched track changes), MOTA and IDF1 (the identity
F1 of the best one-to-one track <-> person assignment).

Ground truth comes as per-frame boxes with ids, or as COCO keypoints (their boxes:
:func:`slahmr.importers.common.keypoint_boxes`), e.g. the synthetic generator's ``gt.npz``.

The tracking table of a dataset (``results/<dataset>/tracking.md``, ``slahmr tracking``, paper
§4.2): the front end's detections of every sequence associated three ways (:data:`CUES`) and scored
against the ground-truth identities (:func:`sequence_tracking`, :func:`tracking_markdown`).
"""

from __future__ import annotations

import numpy as np

from .. import InputError
from ..importers.common import box_iou, keypoint_boxes

METRICS = ("num_switches", "mota", "idf1", "num_misses", "num_false_positives", "num_objects", "num_matches", "motp",
           "idtp", "idfp", "idfn")
# the rows of the tracking table: name -> (world cue, alpha from the fit)
CUES = {"camera-frame cues": (False, False), "+ cameras (alpha = 1)": (True, False), "+ cameras and alpha": (True, True)}


def gt_boxes_from_keypoints(keypoints: np.ndarray, min_conf: float = 0.1, margin: float = 0.1) -> tuple[np.ndarray, np.ndarray]:
    """Boxes (P, T, 4) and validity (P, T) from ground-truth COCO keypoints (P, T, 17, 3)."""
    return keypoint_boxes(keypoints, min_conf, margin)


def tracking_metrics(gt_boxes: np.ndarray, gt_valid: np.ndarray, track_boxes: np.ndarray, track_present: np.ndarray,
                     min_iou: float = 0.5, gt_ids=None, track_ids=None) -> dict[str, float]:
    """CLEAR-MOT and identity metrics of tracks against ground truth on one frame grid.

    Args:
        gt_boxes (P, T, 4) xyxy, gt_valid (P, T) bool: ground-truth people; track_boxes (B, T, 4),
            track_present (B, T) bool: the tracks (e.g. tracks.h5 ``boxes`` and ``vis == 1``);
        min_iou: least box IoU of a match; gt_ids (P,), track_ids (B,): names (default: indices).
    Returns:
        :data:`METRICS` by name (MOTA and IDF1 as fractions; MOTP is 1 - mean IoU of the matches).
    """
    import motmetrics as mm

    gt_boxes, track_boxes = np.asarray(gt_boxes, float), np.asarray(track_boxes, float)
    gt_valid, track_present = np.asarray(gt_valid, bool), np.asarray(track_present, bool)
    if gt_boxes.shape[1] != track_boxes.shape[1]:
        raise InputError(f"ground truth has {gt_boxes.shape[1]} frames, the tracks {track_boxes.shape[1]}")
    gt_ids = list(gt_ids) if gt_ids is not None else list(range(len(gt_boxes)))
    track_ids = list(track_ids) if track_ids is not None else list(range(len(track_boxes)))
    acc = mm.MOTAccumulator(auto_id=True)

    for t in range(gt_boxes.shape[1]):
        g = np.flatnonzero(gt_valid[:, t])
        h = np.flatnonzero(track_present[:, t])
        # motmetrics' own iou_matrix calls np.asfarray (gone in NumPy 2): the same distances here
        iou = box_iou(gt_boxes[g, t], track_boxes[h, t]) if len(g) and len(h) else np.zeros((len(g), len(h)))
        dist = np.where(iou >= min_iou, 1.0 - iou, np.nan)
        acc.update([gt_ids[i] for i in g], [track_ids[j] for j in h], dist)
    summary = mm.metrics.create().compute(acc, metrics=list(METRICS), name="all")
    return {k: float(summary[k].iloc[0]) for k in METRICS}


def track_boxes(frame: np.ndarray, boxes: np.ndarray, assigned: np.ndarray, n_frames: int) -> tuple[np.ndarray, np.ndarray]:
    """Per-track boxes (B, T, 4) and presence (B, T) of an association: rows ``frame`` (D,),
    ``boxes`` (D, 4), ``assigned`` (D,) track index (-1: none)."""
    ids = np.unique(assigned[assigned >= 0])
    out = np.zeros((len(ids), n_frames, 4))
    present = np.zeros((len(ids), n_frames), bool)
    for b, k in enumerate(ids):
        rows = np.flatnonzero(assigned == k)
        out[b, frame[rows]] = boxes[rows]
        present[b, frame[rows]] = True
    return out, present


def sequence_tracking(detections, cameras, fit_alpha: float, gt_boxes: np.ndarray, gt_valid: np.ndarray,
                      params: dict | None = None) -> dict[str, dict[str, float]]:
    """The rows of the tracking table for one sequence: :data:`CUES` name -> :func:`tracking_metrics`.

    Args:
        detections: the detections artifact; cameras: the cameras artifact of the whole sequence
            (chunk ``all``); fit_alpha: the camera scale the fits found (stage 3's ``alpha``);
        gt_boxes (P, N, 4) frame pixels, gt_valid (P, N): the ground-truth people on the frames;
        params: :class:`~slahmr.frontend.associate.AssociateParams` fields (``steps.associate``).
    """
    from .associate import AssociateParams, Observations, associate, cameras_from_artifact

    pa = AssociateParams.from_dict(params)
    n = int(detections["masks"].shape[0])
    obs = Observations.from_artifact(detections)
    frame, boxes = np.asarray(detections["frame"]), np.asarray(detections["boxes"], float)
    out = {}
    for name, (world, with_alpha) in CUES.items():
        cams = cameras_from_artifact(cameras, n, fit_alpha if with_alpha else 1.0) if world else None
        tb, present = track_boxes(frame, boxes, associate(obs, pa, cams, n), n)
        out[name] = tracking_metrics(gt_boxes, gt_valid, tb, present)
    return out


def _overall(rows: list[dict[str, float]]) -> dict[str, float]:
    """Counts summed over sequences; MOTA and IDF1 from the sums."""
    s = {k: sum(r[k] for r in rows) for k in ("num_switches", "num_misses", "num_false_positives", "num_objects", "idtp", "idfp", "idfn")}
    s["mota"] = 1.0 - (s["num_misses"] + s["num_false_positives"] + s["num_switches"]) / max(s["num_objects"], 1)
    s["idf1"] = 2 * s["idtp"] / max(2 * s["idtp"] + s["idfp"] + s["idfn"], 1)
    return s


def tracking_markdown(dataset: str, per_sequence: dict[str, dict[str, dict[str, float]]], alphas: dict[str, float]) -> str:
    """``tracking.md``: one row per :data:`CUES` entry, summed over the sequences, then per sequence."""
    seqs = list(per_sequence)
    lines = [f"# Tracking: {dataset}", "",
             "The open front end's detections (docs/frontend.md) associated into tracks with the image cues and the "
             "3D location in the camera frame, then in the world frame of the SfM cameras (alpha = 1), then with the "
             "camera scale alpha the fits found (paper §4.2); scored against the ground-truth identities by motmetrics "
             "(a match needs box IoU >= 0.5). Generated by `slahmr tracking`.", "",
             "| cues | ID switches | MOTA | IDF1 | misses | false positives | " + " | ".join(f"IDsw {s}" for s in seqs) + " |",
             "|---|---:|---:|---:|---:|---:|" + "---:|" * len(seqs)]
    for name in CUES:
        rows = [per_sequence[s][name] for s in seqs]
        o = _overall(rows)
        lines.append(f"| {name} | {int(o['num_switches'])} | {o['mota']:.3f} | {o['idf1']:.3f} | {int(o['num_misses'])} | "
                     f"{int(o['num_false_positives'])} | " + " | ".join(str(int(r["num_switches"])) for r in rows) + " |")
    gt = sum(int(per_sequence[s][next(iter(CUES))]["num_objects"]) for s in seqs)
    lines += ["", f"Ground-truth person-frames: {gt}. The fits' alpha: "
              + ", ".join(f"{s} {alphas[s]:.3g}" for s in seqs) + "."]
    return "\n".join(lines) + "\n"


def tracking_table(dataset_spec: dict, sequences: list[tuple[str, str, str, str, str]], out_md, params: dict | None = None) -> str:
    """Write ``tracking.md`` of a dataset and return its text.

    Args:
        dataset_spec: the dataset's config entry (its adapter gives the ground truth);
        sequences: per sequence ``(name, frames.h5, detections.h5, cameras.h5 of chunk all, stage
            artifact with the fit's alpha)``; params: ``steps.associate`` cue and track fields.
    """
    from pathlib import Path

    from .. import artifacts
    from ..datasets import get_adapter
    from ..evaluation.tables import _atomic_text
    from .schema import read_detections

    adapter = get_adapter(dataset_spec)
    per, alphas = {}, {}
    for seq, frames_h5, det_h5, cams_h5, stage_h5 in sequences:
        frames = artifacts.read(frames_h5, "frames")
        gt = adapter.ground_truth(adapter.sequence(seq))
        if gt is None or gt.boxes is None:
            raise InputError(f"dataset {dataset_spec['name']!r}, sequence {seq!r}: no ground-truth boxes with identities")
        gt = gt.on_frames(frames["source_index"])
        boxes = np.asarray(gt.boxes, float) * float(frames.attrs["scale"])
        valid = gt.valid & (boxes[..., 2] > boxes[..., 0]) & (boxes[..., 3] > boxes[..., 1])
        stage = artifacts.read(stage_h5, Path(stage_h5).stem)  # stage<n>.h5
        alphas[seq] = float(np.asarray(stage["alpha"]))
        per[seq] = sequence_tracking(read_detections(det_h5), artifacts.read(cams_h5, "cameras"), alphas[seq], boxes, valid, params)
    text = tracking_markdown(dataset_spec["name"], per, alphas)
    out_md = Path(out_md)
    out_md.parent.mkdir(parents=True, exist_ok=True)
    _atomic_text(out_md, text)
    return text
