"""``slahmr evaluate``: evaluate every phase of one chunk from the stage artifacts.

The phases (the paper's ablation, Table 1) and where each is stored are
:mod:`slahmr.evaluation.phases`.

Ground truth comes from the dataset adapter (``docs/datasets.md``), re-indexed to the chunk's
extracted frames; its 2D keypoints (or boxes) are scaled to the extracted frames for the
association with the predicted tracks' keypoints (``keypoints.h5``).
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import torch

from .. import InputError, artifacts
from ..body import load_body_model
from ..body.smpl_body import SMPLBody
from ..config import JSON_OPTION, parse_params_arg, section_params, step_params
from ..datasets import get_adapter
from .evaluate import ChunkEvaluation, EvalParams, GroundTruth, PhasePrediction, evaluate_chunk
from .joints import eval14_from_smpl22, resolve_protocol
from .phases import available_phases, read_phase, read_stages

log = logging.getLogger(__name__)

def phase_predictions(
    stages: Mapping[str, artifacts.Artifact], protocol: str, body=None
) -> tuple[dict[str, PhasePrediction], list[str], np.ndarray]:
    """Phase predictions from the stage artifacts that exist (``stages``: name -> artifact, as
    :func:`slahmr.evaluation.phases.read_stages` returns them).

    Returns ``(phases, track_ids, frame_index)``; joints follow ``protocol`` (``h36m14`` needs a
    body model with an H36M regressor and recomputes the joints from the stored parameters).
    """
    s1 = stages["stage1"]
    out: dict[str, PhasePrediction] = {}
    for phase, art in available_phases(stages):
        d = read_phase(art, phase)
        if protocol != "h36m14":
            joints = eval14_from_smpl22(d.joints)
        elif d.params is not None:
            joints = _h36m_from_params(d.params, body)
        else:  # the camera-frame baseline has no world parameters to regress H36M joints from
            out[phase.name] = PhasePrediction(None, None, failed="h36m14 needs the tracker's camera-frame parameters")
            continue
        out[phase.name] = PhasePrediction(joints, d.track_mask, d.cam_R, d.cam_t, d.alpha, d.fallbacks, stature=d.stature, ground=d.ground)
    return out, [str(x) for x in s1["track_ids"]], np.asarray(s1["frame_index"])


def _h36m_from_params(params: Mapping[str, np.ndarray], body) -> np.ndarray:
    """H36M-14 joints (BxTx14x3) of a phase's body parameters (:class:`~.phases.PhaseData` ``params``)."""
    if body is None or not hasattr(body, "h36m_joints"):
        raise InputError("the h36m14 protocol needs the SMPL/SMPL-H body backend with body.h36m_regressor")
    t = lambda k: torch.as_tensor(params[k], dtype=torch.float64)  # noqa: E731
    with torch.no_grad():
        j = body.to(torch.float64).h36m_joints(t("root_orient"), t("pose_body"), t("trans"), t("shape")[:, None])
    return j.numpy()


def chunk_ground_truth(
    gt_seq, frames: artifacts.Artifact, frame_index: np.ndarray, protocol: str, smpl_joints=None
) -> GroundTruth:
    """The dataset's ground truth on the chunk's frames, in the evaluation's form.

    ``gt_seq`` is a :class:`slahmr.datasets.ground_truth.GroundTruth` (source-frame rows).
    """
    src = np.asarray(frames["source_index"])[frame_index]
    g = gt_seq.on_frames(src)
    joints22 = g.joints(smpl_joints)
    if protocol == "h36m14":
        if smpl_joints is None or not hasattr(smpl_joints, "h36m"):
            raise InputError("the h36m14 protocol needs ground-truth SMPL parameters and the gendered SMPL models")
        joints = smpl_joints.h36m(g.smpl)
    else:
        joints = eval14_from_smpl22(joints22)
    scale = float(frames.attrs["scale"])
    if g.keypoints2d is not None:
        kp = np.asarray(g.keypoints2d, np.float64).copy()
        kp[..., :2] *= scale
    elif g.boxes is not None:  # two corner "keypoints" give the same box
        b = np.asarray(g.boxes, np.float64) * scale
        ok = (b[..., 2] > b[..., 0]) & (b[..., 3] > b[..., 1])
        kp = np.stack([np.stack([b[..., 0], b[..., 1], ok], -1), np.stack([b[..., 2], b[..., 3], ok], -1)], -2)
    else:
        raise InputError("ground truth has neither 2D keypoints nor boxes: predicted tracks cannot be associated")
    cam_R = cam_t = None
    if g.cameras is not None:
        cam_R, cam_t = np.asarray(g.cameras.R_w2c), np.asarray(g.cameras.t_w2c)
    up = (0.0, -1.0, 0.0)
    if g.floor_plane is not None:
        up = tuple(float(x) for x in np.asarray(g.floor_plane)[:3])
    valid = np.asarray(g.valid, bool) & np.isin(src, gt_seq.frame_index)[None]
    return GroundTruth(joints=joints, valid=valid, keypoints=kp, cam_R=cam_R, cam_t=cam_t, person_ids=tuple(g.person_ids), up=up,
                       stature=None if g.statures is None else np.asarray(g.statures, np.float64))


class GenderedSMPL:
    """Ground-truth joints from SMPL parameters with the gendered SMPL models (EgoBody, 3DPW)."""

    def __init__(self, models: Mapping[str, str | None], h36m_regressor: str | None = None):
        self.paths = {k: v for k, v in models.items() if v}
        self.h36m_regressor = h36m_regressor
        self._cache: dict[str, Any] = {}

    def _model(self, gender: str):
        g = gender if gender in self.paths else "neutral"
        if g not in self.paths:
            raise InputError(f"ground truth needs the {gender} SMPL model: set steps.evaluate.gt_smpl_models.{gender}")
        if g not in self._cache:
            self._cache[g] = SMPLBody.from_files(self.paths[g], "smpl", g, 10, self.h36m_regressor, dtype=torch.float64)
        return self._cache[g]

    def _run(self, smpl, fn: str) -> np.ndarray:
        out = []
        for p, gender in enumerate(smpl.genders):
            m = self._model(gender)
            t = lambda a, p=p: torch.as_tensor(np.asarray(a[p]), dtype=torch.float64)  # noqa: E731
            with torch.no_grad():
                out.append(getattr(m, fn)(t(smpl.root_orient), t(smpl.pose_body), t(smpl.trans), t(smpl.betas)).numpy())
        return np.stack(out)

    def __call__(self, smpl) -> np.ndarray:
        return self._run(smpl, "joints")

    def h36m(self, smpl) -> np.ndarray:
        return self._run(smpl, "h36m_joints")


def truth_and_keypoints(
    dataset_spec: Mapping[str, Any], seq: str, frames_art, fi: np.ndarray, protocol: str, p: Mapping[str, Any],
    body_p: Mapping[str, Any], keypoints: str | Path, ids: list[str], what: str,
) -> tuple[GroundTruth, np.ndarray]:
    """The sequence's ground truth on the evaluated frames ``fi`` (indices into ``frames_art``) and
    the predicted tracks' keypoints (len(ids), len(fi), 17, 3) from ``keypoints.h5``.

    Raises InputError when the dataset has no ground truth for ``seq`` or a track ``ids`` (the
    ``what`` tracks: fitted, stitched) has no keypoints.
    """
    adapter = get_adapter(dataset_spec)
    gt_seq = adapter.ground_truth(adapter.sequence(seq))
    if gt_seq is None:
        raise InputError(f"dataset {dataset_spec['name']!r}, sequence {seq!r}: no ground truth to evaluate against")
    smpl = GenderedSMPL(p["gt_smpl_models"], body_p["h36m_regressor"]) if gt_seq.smpl is not None else None
    gt = chunk_ground_truth(gt_seq, frames_art, fi, protocol, smpl)
    kps = artifacts.read(keypoints, "keypoints")
    rows = {str(t): i for i, t in enumerate(kps["track_ids"])}
    missing = [t for t in ids if t not in rows]
    if missing:
        raise InputError(f"{keypoints}: no keypoints for the {what} tracks {missing}")
    return gt, np.asarray(kps["keypoints"])[[rows[t] for t in ids]][:, fi]


def evaluate_files(
    *,
    dataset_spec: Mapping[str, Any],
    seq: str,
    chunk: str,
    frames: str | Path,
    keypoints: str | Path,
    stages: Mapping[str, str | Path],
    out: str | Path,
    params: Mapping[str, Any] | None = None,
    body_cfg: Mapping[str, Any] | None = None,
) -> ChunkEvaluation:
    """Evaluate one chunk and write ``evaluate.h5``. ``stages``: stage name -> artifact path."""
    p = step_params("evaluate", params)
    body_p = section_params("body", body_cfg or {})
    protocol = resolve_protocol(p["joints"], body_p["backend"], body_p["h36m_regressor"])
    body = None
    if protocol == "h36m14":
        body = load_body_model(body_p)
    arts = read_stages(stages)
    fr = artifacts.read(frames, "frames")
    phases, ids, fi = phase_predictions(arts, protocol, body)
    gt, pkp = truth_and_keypoints(dataset_spec, seq, fr, fi, protocol, p, body_p, keypoints, ids, "fitted")
    det = np.asarray(arts["stage1"]["vis"]) == 1
    ev = evaluate_chunk(
        phases, gt, pkp, dataset=dataset_spec["name"], seq=seq, chunk=chunk, fps=float(fr.attrs["fps"]),
        protocol=protocol, params=EvalParams.from_dict(p), track_ids=ids, pred_keypoint_valid=det,
    )
    ev.save(out, params={"evaluate": p, "body": body_p}, inputs={"frames": frames, "keypoints": keypoints, **{k: v for k, v in stages.items() if v}})
    return ev


def add_arguments(ap) -> None:
    ap.add_argument("frames", help="frames.h5 of the sequence")
    ap.add_argument("keypoints", help="keypoints.h5 of the sequence")
    ap.add_argument("stage1", help="stage1.h5 of the chunk")
    ap.add_argument("out", help="output evaluate.h5")
    ap.add_argument("--stage2", help="stage2.h5 (if the chunk ran stage 2)")
    ap.add_argument("--stage3", help="stage3.h5 (if the chunk ran stage 3)")
    ap.add_argument("--chunk", required=True, help="chunk name: all | <start>-<end> | shot-<k>")
    add_ground_truth_arguments(ap)


def add_ground_truth_arguments(ap) -> None:
    """What an evaluation needs beside its artifacts (``slahmr evaluate``, ``slahmr stitch-evaluate``)."""
    ap.add_argument("--dataset-spec", required=True, help=f"the dataset's configuration entry (name, kind, root...): {JSON_OPTION}")
    ap.add_argument("--seq", required=True, help="sequence name (its ground truth is looked up in the dataset)")
    ap.add_argument("--params", help=f"steps.evaluate parameters: {JSON_OPTION}")
    ap.add_argument("--body", help=f"the configuration's body section: {JSON_OPTION}")


def run(args) -> int:
    torch.set_num_threads(1)  # tiny Umeyama fits: threading only adds synchronisation (the process's setting, so here, not in the library)
    ev = evaluate_files(
        dataset_spec=parse_params_arg(args.dataset_spec, "--dataset-spec"), seq=args.seq, chunk=args.chunk, frames=args.frames,
        keypoints=args.keypoints, stages={"stage1": args.stage1, "stage2": args.stage2, "stage3": args.stage3},
        out=args.out, params=parse_params_arg(args.params), body_cfg=parse_params_arg(args.body, "--body"),
    )
    for r in ev.rows:
        print(f"{r['phase']}: W-MPJPE={r.get('w_mpjpe_mm', float('nan')):.1f} WA-MPJPE={r.get('wa_mpjpe_mm', float('nan')):.1f} "
              f"PA-MPJPE={r.get('pa_mpjpe_mm', float('nan')):.1f} mm")
    return 0
