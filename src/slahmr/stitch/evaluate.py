"""The metrics of a stitched sequence over all its frames (W-MPJPE, WA-MPJPE, ..., as
``slahmr evaluate`` computes them for a chunk: :func:`slahmr.evaluation.evaluate.evaluate_chunk`
with one phase, the stitched last stage), and ``slahmr stitch-evaluate``: ``stitch.h5`` ->
``stitch_evaluate.h5`` (an evaluate artifact of chunk ``stitched``, which ``slahmr report``
lists in a table of its own)."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from .. import InputError, artifacts
from ..config import parse_params_arg, section_params, step_params
from ..evaluation.evaluate import (
    ChunkEvaluation,
    EvalParams,
    PhasePrediction,
    evaluate_chunk,
)
from ..evaluation.joints import eval14_from_smpl22, resolve_protocol
from ..evaluation.phases import read_phase
from ..evaluation.run import add_ground_truth_arguments, truth_and_keypoints
from ..evaluation.tables import STITCHED
from .export import stitched_phase


def evaluate_stitched(stitch: str | Path, frames: str | Path, keypoints: str | Path, *, dataset_spec: Mapping[str, Any], seq: str,
                      params: Mapping[str, Any] | None = None, body_cfg: Mapping[str, Any] | None = None) -> ChunkEvaluation:
    """Evaluate ``stitch.h5`` against the sequence's ground truth (chunk name ``stitched``). The
    ``smpl22-eval14`` joints only (the h36m14 protocol would recompute joints from the blended
    parameters)."""
    p = step_params("evaluate", params)
    body_p = section_params("body", body_cfg or {})
    protocol = resolve_protocol(p["joints"], body_p["backend"], body_p["h36m_regressor"])
    if protocol == "h36m14":
        raise InputError("the stitched evaluation supports the smpl22-eval14 joints only")
    art = artifacts.read(stitch, "stitch")
    fr = artifacts.read(frames, "frames")
    d = read_phase(art, stitched_phase(str(art.attrs["stage"])))
    ids = [str(x) for x in art["track_ids"]]
    gt, pkp = truth_and_keypoints(dataset_spec, seq, fr, np.asarray(art["frame_index"]), protocol, p, body_p, keypoints, ids, "stitched")
    pred = PhasePrediction(eval14_from_smpl22(d.joints), d.track_mask, d.cam_R, d.cam_t, d.alpha, d.fallbacks, stature=d.stature)
    return evaluate_chunk(
        {d.phase.name: pred}, gt, pkp, dataset=dataset_spec["name"], seq=seq, chunk=STITCHED, fps=float(fr.attrs["fps"]),
        protocol=protocol, params=EvalParams.from_dict(p), track_ids=ids, pred_keypoint_valid=np.asarray(art["vis"]) == 1,
    )  # fmt: skip


def evaluate_stitched_file(stitch: str | Path, frames: str | Path, keypoints: str | Path, out: str | Path, *,
                           dataset_spec: Mapping[str, Any], seq: str, params: Mapping[str, Any] | None = None,
                           body_cfg: Mapping[str, Any] | None = None) -> ChunkEvaluation:
    """:func:`evaluate_stitched`, saved to ``out`` (``stitch_evaluate.h5``, the evaluate schema)."""
    ev = evaluate_stitched(stitch, frames, keypoints, dataset_spec=dataset_spec, seq=seq, params=params, body_cfg=body_cfg)
    ev.save(out, params={"evaluate": step_params("evaluate", params), "body": section_params("body", body_cfg or {})},
            inputs={"stitch": stitch, "frames": frames, "keypoints": keypoints})
    return ev


def add_arguments(ap) -> None:
    ap.add_argument("stitch", help="stitch.h5 of the sequence")
    ap.add_argument("frames", help="frames.h5 of the sequence")
    ap.add_argument("keypoints", help="keypoints.h5 of the sequence")
    ap.add_argument("out", help="output stitch_evaluate.h5")
    add_ground_truth_arguments(ap)


def run(args) -> int:
    ev = evaluate_stitched_file(args.stitch, args.frames, args.keypoints, args.out,
                                dataset_spec=parse_params_arg(args.dataset_spec, "--dataset-spec"), seq=args.seq,
                                params=parse_params_arg(args.params), body_cfg=parse_params_arg(args.body, "--body"))  # fmt: skip
    for r in ev.rows:
        print(f"{r['seq']} stitched, {r['phase']}: W-MPJPE={r['w_mpjpe_mm']:.1f} WA-MPJPE={r['wa_mpjpe_mm']:.1f} PA-MPJPE={r['pa_mpjpe_mm']:.1f} mm")
    return 0
