"""Evaluate every phase of one chunk against its ground truth: rows for the tables plus the raw
per-frame data for plots, stored as the ``evaluate`` artifact.

The inputs are plain arrays in small dataclasses (:class:`PhasePrediction`, :class:`GroundTruth`)
so the wiring to the stage artifacts stays thin::

    ev = evaluate_chunk({"stage 1": PhasePrediction(...), ...}, gt, pred_keypoints,
                        dataset="demo", seq="s0", chunk="all", fps=30.0)
    ev.save(work / "demo/s0/all/evaluate.h5")
    write_report([ChunkEvaluation.load(p) for p in paths], results_dir)

Association (which predicted track is which person, per frame) uses the tracks' 2D keypoints,
so it is done once per chunk and shared by all phases.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import numpy as np

from .. import InputError, artifacts
from ..geometry import apply_similarity
from .association import associate_keypoints
from .body_size import height_errors
from .cameras import camera_centres, camera_metrics
from .joints import PROTOCOLS
from .metrics import EVAL14_HIPS, Flattened, flatten_matched, joint_metrics

log = logging.getLogger(__name__)

@dataclass(frozen=True)
class EvalParams:
    """Evaluation settings (``steps.evaluate`` in the config)."""

    min_iou: float = 0.3  # association: minimum box IoU of a match
    min_conf: float = 0.0  # association: keypoints count if their confidence is above this
    min_points: int = 2  # association: fewer confident keypoints give no box
    n_align: int = 2  # W-MPJPE: frames the similarity is fitted on

    @classmethod
    def from_dict(cls, d: Mapping[str, Any] | None) -> EvalParams:
        d = dict(d or {})
        known = {f.name for f in fields(cls)}
        return cls(**{k: v for k, v in d.items() if k in known})


@dataclass(frozen=True)
class PhasePrediction:
    """One phase's result on one chunk, in the prediction's world (first camera, OpenCV axes,
    SfM units × α ≈ metres).

    Attributes:
        joints (BxTxJx3): evaluation joints (the chunk's protocol, e.g. 14) per track and frame.
        track_mask (BxT): bool, the track has a prediction at that frame.
        cam_R (Tx3x3), cam_t (Tx3): world-to-camera cameras, ``cam_t`` already × α; None for
            phases without estimated cameras (e.g. "PHALP+", identity cameras).
        alpha: the scale included in ``cam_t`` (1 where the phase does not solve it).
        fallbacks: names of fallbacks the phase or its inputs used (counted in the tables).
        failed: why the phase has no result ("" if it has one); its metrics are NaN.
        stature (B,): each track's fitted stature (m), for the height errors; None: not known.
        ground: the phase's use of the scene's ground (``found``, ``oracle``, ``none``; "" where it
            does not apply), a column of the tables.
    """

    joints: np.ndarray | None
    track_mask: np.ndarray | None
    cam_R: np.ndarray | None = None
    cam_t: np.ndarray | None = None
    alpha: float = 1.0
    fallbacks: tuple[str, ...] = ()
    failed: str = ""
    stature: np.ndarray | None = None
    ground: str = ""


@dataclass(frozen=True)
class GroundTruth:
    """Ground truth of one chunk, in its own world frame (metres).

    Attributes:
        joints (GxTxJx3): evaluation joints of each person (same protocol as the predictions).
        valid (GxT): bool, the person's ground truth is valid that frame.
        keypoints (GxTxKx3): 2D keypoints x, y, confidence in pixels of the extracted frames, for
            the association (any layout; missing points (0, 0, 0)).
        cam_R (Tx3x3), cam_t (Tx3): ground-truth world-to-camera cameras (metres) or None.
        cam_valid (T,): frames with a valid ground-truth camera (default all, when cameras exist).
        person_ids: a name per person (default "0", "1", ...).
        up (3,): the ground-truth world's up direction (for top-down plots).
        stature (G,): each person's stature (m), for the height errors; None: not known.
    """

    joints: np.ndarray
    valid: np.ndarray
    keypoints: np.ndarray
    cam_R: np.ndarray | None = None
    cam_t: np.ndarray | None = None
    cam_valid: np.ndarray | None = None
    person_ids: tuple[str, ...] = ()
    up: tuple[float, float, float] = (0.0, -1.0, 0.0)
    stature: np.ndarray | None = None


def _check(name: str, arr: Any, shape: tuple[int | None, ...], where: str) -> np.ndarray:
    a = np.asarray(arr)
    if a.ndim != len(shape) or any(s is not None and s != d for s, d in zip(shape, a.shape)):
        want = "(" + ", ".join("*" if s is None else str(s) for s in shape) + ")"
        raise InputError(f"{where}: {name} must have shape {want}, got {a.shape}")
    return a


def _root(joints: np.ndarray) -> np.ndarray:
    """Plot root per skeleton: the mid-hip of 14-joint sets, else the joint centroid. (...xJx3) -> (...x3)."""
    if joints.shape[-2] == 14:
        return joints[..., list(EVAL14_HIPS), :].mean(-2)
    return joints.mean(-2)


@dataclass
class ChunkEvaluation:
    """Everything ``slahmr evaluate`` keeps about one chunk (the ``evaluate`` artifact).

    Per-phase arrays are stacked in ``phases`` order; "ground-truth world" means after each
    phase's WA-MPJPE similarity (the one fitted on all evaluated joints of the chunk).

    Attributes:
        rows: one table row per phase (see :data:`slahmr.evaluation.tables.COLUMNS`).
        match (BxT), match_iou (BxT): the association (-1: unmatched).
        gt_root (GxTx3), gt_valid (GxT): ground-truth plot roots (mid-hip), metres.
        pred_root (PxBxTx3): predicted plot roots in the ground-truth world (NaN where missing).
        pred_mask (PxBxT): the phase's track mask.
        error_w, error_wa, error_pa (PxBxT): per-frame mean joint errors (mm), NaN where not evaluated.
        cam_centres_gt (Tx3) | None: ground-truth camera centres.
        cam_centres_pred (PxTx3) | None: predicted camera centres in the ground-truth world (NaN for
            phases without cameras).
    """

    dataset: str
    seq: str
    chunk: str
    fps: float
    protocol: str
    phases: list[str]
    rows: list[dict[str, Any]]
    match: np.ndarray
    match_iou: np.ndarray
    gt_root: np.ndarray
    gt_valid: np.ndarray
    pred_root: np.ndarray
    pred_mask: np.ndarray
    error_w: np.ndarray
    error_wa: np.ndarray
    error_pa: np.ndarray
    cam_centres_gt: np.ndarray | None = None
    cam_centres_pred: np.ndarray | None = None
    track_ids: list[str] = field(default_factory=list)
    person_ids: list[str] = field(default_factory=list)
    up: tuple[float, float, float] = (0.0, -1.0, 0.0)

    def save(self, path: str | os.PathLike, params: Mapping[str, Any] | None = None, inputs: Mapping[str, Any] | None = None) -> Path:
        """Write the ``evaluate`` artifact (atomic, validated)."""
        data = {
            "phases": self.phases,
            "track_ids": self.track_ids,
            "person_ids": self.person_ids,
            "match": self.match.astype(np.int32),
            "match_iou": self.match_iou,
            "gt_root": self.gt_root,
            "gt_valid": self.gt_valid,
            "pred_root": self.pred_root,
            "pred_mask": self.pred_mask,
            "error_w": self.error_w,
            "error_wa": self.error_wa,
            "error_pa": self.error_pa,
        }
        if self.cam_centres_gt is not None:
            data["cam_centres_gt"] = self.cam_centres_gt
        if self.cam_centres_pred is not None:
            data["cam_centres_pred"] = self.cam_centres_pred
        attrs = {
            "dataset": self.dataset,
            "seq": self.seq,
            "chunk": self.chunk,
            "fps": self.fps,
            "protocol": self.protocol,
            "up": list(map(float, self.up)),
            "rows": self.rows,
        }
        return artifacts.write(path, "evaluate", data, attrs, params=params, inputs=inputs)

    @classmethod
    def load(cls, path: str | os.PathLike) -> ChunkEvaluation:
        """Read an ``evaluate`` artifact (validated; raises ArtifactError naming the file)."""
        a = artifacts.read(path, "evaluate")
        return cls(
            dataset=a.attrs["dataset"],
            seq=a.attrs["seq"],
            chunk=a.attrs["chunk"],
            fps=a.attrs["fps"],
            protocol=a.attrs["protocol"],
            phases=list(a["phases"]),
            rows=list(a.attrs["rows"]),
            match=a["match"].astype(np.int64),
            match_iou=a["match_iou"],
            gt_root=a["gt_root"],
            gt_valid=a["gt_valid"],
            pred_root=a["pred_root"],
            pred_mask=a["pred_mask"],
            error_w=a["error_w"],
            error_wa=a["error_wa"],
            error_pa=a["error_pa"],
            cam_centres_gt=a.data.get("cam_centres_gt"),
            cam_centres_pred=a.data.get("cam_centres_pred"),
            track_ids=list(a["track_ids"]),
            person_ids=list(a["person_ids"]),
            up=tuple(a.attrs["up"]),
        )


def _checked_truth(gt: GroundTruth, where: str) -> tuple[GroundTruth, np.ndarray | None]:
    """``gt`` checked, in float64, ``valid`` also requiring finite joints and ``cam_valid`` (filled
    in) finite cameras; and the ground-truth camera centres (Tx3, NaN at invalid frames) or None."""
    gj = _check("ground-truth joints", gt.joints, (None, None, None, 3), where).astype(np.float64)
    G, T = gj.shape[:2]
    gv = _check("ground-truth valid", gt.valid, (G, T), where).astype(bool) & np.isfinite(gj).all((-1, -2))
    gkp = _check("ground-truth keypoints", gt.keypoints, (G, T, None, 3), where)
    if gt.cam_R is None or gt.cam_t is None:
        return replace(gt, joints=gj, valid=gv, keypoints=gkp, cam_R=None, cam_t=None, cam_valid=None), None
    gR = _check("ground-truth cam_R", gt.cam_R, (T, 3, 3), where).astype(np.float64)
    gt_t = _check("ground-truth cam_t", gt.cam_t, (T, 3), where).astype(np.float64)
    gcv = np.ones(T, bool) if gt.cam_valid is None else _check("ground-truth cam_valid", gt.cam_valid, (T,), where).astype(bool)
    gcv &= np.isfinite(gR).all((-1, -2)) & np.isfinite(gt_t).all(-1)
    checked = replace(gt, joints=gj, valid=gv, keypoints=gkp, cam_R=gR, cam_t=gt_t, cam_valid=gcv)
    return checked, np.where(gcv[:, None], camera_centres(gR, gt_t), np.nan)


@dataclass
class _PhaseResult:
    """One phase's metrics (a row's metric columns) and per-frame data (see :class:`ChunkEvaluation`).

    Attributes:
        columns: the row's metric columns, ``w_mpjpe_mm`` ... ``pred_missing`` in table order.
        mask (BxT), errors (``w``, ``wa``, ``pa`` -> BxT mm), root (BxTx3), cam_centres (Tx3) or None.
        flags: ``no_frames``, ``few_frames``, ``cam_degenerate``.
    """

    columns: dict[str, Any]
    mask: np.ndarray
    errors: dict[str, np.ndarray]
    root: np.ndarray
    cam_centres: np.ndarray | None
    flags: list[str]


def _stack(arrays: list[np.ndarray], shape: tuple[int, ...], fill) -> np.ndarray:
    """Per-phase arrays stacked (Px...); (0, *shape) filled with ``fill`` when there are none."""
    return np.stack(arrays) if arrays else np.full((0, *shape), fill)


def _height_columns(ph: PhasePrediction, truth: GroundTruth, match: np.ndarray) -> dict[str, float]:
    """Mean (signed) and mean absolute stature error (cm) over the phase's matched tracks
    (:func:`~slahmr.evaluation.body_size.height_errors`); NaN without statures on both sides."""
    nan = float("nan")
    if ph.stature is None or truth.stature is None or ph.failed:
        return {"height_err_cm": nan, "height_abs_err_cm": nan}
    err = height_errors(ph.stature, truth.stature, match)
    ok = np.isfinite(err)
    if not ok.any():
        return {"height_err_cm": nan, "height_abs_err_cm": nan}
    return {"height_err_cm": 100.0 * float(err[ok].mean()), "height_abs_err_cm": 100.0 * float(np.abs(err[ok]).mean())}


def _metric_columns(ph: PhasePrediction, jm, cm, missing: int, heights: Mapping[str, float]) -> dict[str, Any]:
    """The metric columns of a row (NaN / 0 where the joint or camera metrics are missing; the α
    error NaN for a prediction without people, whose α = 1 solved nothing: a window of a long video
    with nobody in view); ``heights``: :func:`_height_columns`."""
    nan = float("nan")
    return {
        "w_mpjpe_mm": 1000.0 * jm.w_mpjpe if jm else nan,
        "wa_mpjpe_mm": 1000.0 * jm.wa_mpjpe if jm else nan,
        "accel_mm": 1000.0 * jm.accel_official if jm else nan,
        "pa_mpjpe_mm": 1000.0 * jm.pa_mpjpe if jm else nan,
        "accel_cons_mm": 1000.0 * jm.accel_official_consecutive if jm else nan,
        "accel_ms2": jm.accel if jm else nan,
        "ate_m": cm.ate if cm else nan,
        "ate_pct": cm.ate_pct if cm else nan,
        "rre_deg": cm.rre_deg if cm else nan,
        "are_deg": cm.are_deg if cm else nan,
        "alpha": float(ph.alpha) if ph.cam_R is not None else nan,
        "alpha_true": cm.alpha_true if cm else nan,
        "alpha_err_pct": 100.0 * cm.alpha_rel_err if cm and ph.joints is not None and len(ph.joints) else nan,  # no people: no α
        "wa_scale": float(jm.wa_transform[0]) if jm and jm.wa_transform is not None else nan,
        **heights,
        "n_frames": jm.n_frames if jm else 0,
        "n_triplets": jm.n_triplets if jm else 0,
        "pred_missing": missing,
    }


def evaluated_pairs(joints: np.ndarray, track_mask: np.ndarray, truth: GroundTruth, match: np.ndarray) -> tuple[Flattened, np.ndarray, np.ndarray]:
    """The (track, frame) pairs a phase is evaluated on: predicted (``track_mask`` and finite
    joints), matched to a person (``match`` BxT, -1 none) whose ground truth is valid there.

    Returns ``(flat, predicted (BxT), truth_valid (BxT))``: the pairs flattened
    (:func:`~slahmr.evaluation.metrics.flatten_matched`, float64), the predicted mask and the
    matched person's validity per (track, frame).
    """
    pj = np.asarray(joints, np.float64)
    pm = np.asarray(track_mask, bool) & np.isfinite(pj).all((-1, -2))
    gvm = np.zeros(pm.shape, bool)
    b, t = np.nonzero(match >= 0)
    gvm[b, t] = truth.valid[match[b, t], t]
    return flatten_matched(pj, truth.joints, match, gvm & pm), pm, gvm


def _evaluate_phase(ph: PhasePrediction, truth: GroundTruth, match: np.ndarray, fps: float, params: EvalParams, where: str) -> _PhaseResult:
    """Joint and camera metrics of one phase against the associated ground truth (``match`` BxT)."""
    B, T = match.shape
    J = truth.joints.shape[2]
    res = _PhaseResult({}, np.zeros((B, T), bool), {k: np.full((B, T), np.nan) for k in ("w", "wa", "pa")},
                       np.full((B, T, 3), np.nan), np.full((T, 3), np.nan) if truth.cam_R is not None else None, [])
    if ph.failed:
        res.columns = _metric_columns(ph, None, None, 0, _height_columns(ph, truth, match))
        return res
    pj = _check("joints", ph.joints, (B, T, J, 3), where).astype(np.float64)
    flat, pm, gvm = evaluated_pairs(pj, _check("track_mask", ph.track_mask, (B, T), where), truth, match)
    res.mask = pm
    jm = joint_metrics(flat, fps, params.n_align)
    if jm.n_frames == 0:
        res.flags.append("no_frames")
    elif jm.n_frames < params.n_align:
        res.flags.append("few_frames")
    for k, arr in (("w", jm.frame_w), ("wa", jm.frame_wa), ("pa", jm.frame_pa)):
        res.errors[k][flat.track, flat.frame] = 1000.0 * arr
    if jm.wa_transform is not None:
        res.root[pm] = apply_similarity(*jm.wa_transform, _root(pj)[pm])
    cm = _camera_part(ph, truth, jm, res, where)
    res.columns = _metric_columns(ph, jm, cm, int((gvm & ~pm).sum()), _height_columns(ph, truth, match))
    return res


def _camera_part(ph: PhasePrediction, truth: GroundTruth, jm, res: _PhaseResult, where: str):
    """Camera metrics (or None) of a phase with cameras, where the ground truth has cameras; fills
    ``res.cam_centres`` (the centres in the ground-truth world) and the ``cam_degenerate`` flag."""
    if ph.cam_R is None or ph.cam_t is None:
        return None
    T = truth.valid.shape[1]
    pR = _check("cam_R", ph.cam_R, (T, 3, 3), where).astype(np.float64)
    pt = _check("cam_t", ph.cam_t, (T, 3), where).astype(np.float64)
    if truth.cam_R is None:
        return None
    ok = truth.cam_valid & np.isfinite(pR).all((-1, -2)) & np.isfinite(pt).all(-1)
    cm = camera_metrics(pR, pt, truth.cam_R, truth.cam_t, ok, alpha=float(ph.alpha))
    if cm.degenerate:
        res.flags.append("cam_degenerate")
    if jm.wa_transform is not None:
        res.cam_centres = apply_similarity(*jm.wa_transform, camera_centres(pR, pt))
    return cm


def evaluate_chunk(
    pred_phases: Mapping[str, PhasePrediction],
    gt: GroundTruth,
    pred_keypoints: np.ndarray,
    *,
    dataset: str,
    seq: str,
    chunk: str,
    fps: float,
    protocol: str = "smpl22-eval14",
    params: EvalParams | None = None,
    track_ids: Sequence[str] | None = None,
    pred_keypoint_valid: np.ndarray | None = None,
) -> ChunkEvaluation:
    """Associate once, then compute joint and camera metrics for every phase.

    Args:
        pred_phases: phase name -> prediction, in table order.
        gt: the chunk's ground truth.
        pred_keypoints (BxTxKx3): the predicted tracks' 2D keypoints (for the association).
        dataset, seq, chunk: identify the rows.
        fps: frame rate of the chunk (for the m/s² acceleration).
        protocol: the joint protocol of the arrays (a key of ``joints.PROTOCOLS``).
        params: :class:`EvalParams`.
        track_ids (B,): names of the predicted tracks (default "0", "1", ...).
        pred_keypoint_valid (BxT): frames where the tracks were detected (default: any box).
    Returns:
        :class:`ChunkEvaluation`.
    """
    params = params or EvalParams()
    where = f"{dataset}/{seq}/{chunk}"
    if protocol not in PROTOCOLS:
        raise InputError(f"{where}: unknown joint protocol {protocol!r}; known: {sorted(PROTOCOLS)}")
    if not fps > 0:
        raise InputError(f"{where}: fps must be positive, got {fps}")
    truth, cam_gt = _checked_truth(gt, where)
    G, T = truth.valid.shape
    pkp = _check("predicted keypoints", pred_keypoints, (None, T, None, 3), where)
    B = pkp.shape[0]
    assoc = associate_keypoints(
        pkp, truth.keypoints, truth.valid, pred_keypoint_valid, min_iou=params.min_iou, min_conf=params.min_conf, min_points=params.min_points
    )
    counts = assoc.counts()
    log.info("%s: association %s", where, counts)

    phases = list(pred_phases)
    results = [_evaluate_phase(pred_phases[n], truth, assoc.match, fps, params, f"{where} phase {n!r}") for n in phases]
    rows = [
        {"dataset": dataset, "seq": seq, "chunk": chunk, "phase": n, "protocol": protocol, **r.columns, **counts,
         "fallbacks": ";".join(pred_phases[n].fallbacks), "failed": pred_phases[n].failed, "flags": ";".join(r.flags),
         "ground": pred_phases[n].ground}
        for n, r in zip(phases, results)
    ]  # fmt: skip
    return ChunkEvaluation(
        dataset=dataset,
        seq=seq,
        chunk=chunk,
        fps=float(fps),
        protocol=protocol,
        phases=phases,
        rows=rows,
        match=assoc.match,
        match_iou=assoc.iou,
        gt_root=np.where(truth.valid[..., None], _root(truth.joints), np.nan),
        gt_valid=truth.valid,
        pred_root=_stack([r.root for r in results], (B, T, 3), np.nan),
        pred_mask=_stack([r.mask for r in results], (B, T), False),
        error_w=_stack([r.errors["w"] for r in results], (B, T), np.nan),
        error_wa=_stack([r.errors["wa"] for r in results], (B, T), np.nan),
        error_pa=_stack([r.errors["pa"] for r in results], (B, T), np.nan),
        cam_centres_gt=cam_gt,
        cam_centres_pred=_stack([r.cam_centres for r in results], (T, 3), np.nan) if truth.cam_R is not None else None,
        track_ids=[str(x) for x in (track_ids if track_ids is not None else range(B))],
        person_ids=[str(x) for x in (gt.person_ids or range(G))],
        up=tuple(float(x) for x in gt.up),
    )
