"""``slahmr fit``: run one optimisation stage on one chunk and write ``stage<N>.h5``.

Stage 1 starts from the tracker (world initialisation), stage 2 from ``stage1.h5``, stage 3
(the motion prior) from ``stage2.h5``. All are deterministic for a fixed seed and thread count.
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
from ..config import section_params, step_params
from ..priors.resolve import check_priors, load_init_prior, load_motion_prior, load_pose_prior
from .ground import Ground, ground_from_cameras, ground_summary
from .io import (
    fitted_stature,
    stage3_attrs,
    stage3_data,
    stage_attrs,
    stage_data,
    state_from_artifact,
    write_stage,
)
from .scene import load_chunk
from .stage3 import fit_stage3
from .stages import FitState, StageGround, fit_stage1, fit_stage2, initial_state, world_joints

log = logging.getLogger(__name__)


def _setup(params: Mapping[str, Any], seed: int) -> torch.dtype:
    torch.manual_seed(seed)
    torch.set_num_threads(int(params["threads"]))
    return getattr(torch, params["dtype"])


def load_models(body_cfg: Mapping[str, Any] | None, priors_cfg: Mapping[str, Any] | None, dtype: torch.dtype):
    """The configured body model and pose prior (defaults: anny and the open pose GMM)."""
    body = load_body_model(body_cfg or {}).to(dtype)
    priors = section_params("priors", priors_cfg or {})
    check_priors(priors, body.name)
    prior = load_pose_prior(priors["pose"]).to(dtype)
    return body, prior


def load_motion_models(priors_cfg: Mapping[str, Any] | None, dtype: torch.dtype):
    """The configured HuMoR model, its description and the initial-state GMM (stage 3)."""
    priors = section_params("priors", priors_cfg or {})
    motion, info = load_motion_prior(priors["motion"])
    init_gmm, _ = load_init_prior(priors["init_gmm"])
    arch = motion.arch
    desc = f"{priors['motion']} ({'official' if info['official'] else 'slahmr'}, width {arch['width']}, depth {arch['depth']})"
    return motion.to(dtype), init_gmm, desc


def _check_tracks(init, prev, chunk) -> None:
    if list(prev["track_ids"]) != chunk.track_ids:
        raise InputError(f"{init}: tracks {list(prev['track_ids'])} differ from this chunk's {chunk.track_ids}")


def run_fit(
    stage: int,
    frames: str | Path,
    tracks: str | Path,
    keypoints: str | Path,
    cameras: str | Path,
    out: str | Path,
    *,
    init: str | Path | None = None,
    params: Mapping[str, Any] | None = None,
    body_cfg: Mapping[str, Any] | None = None,
    priors_cfg: Mapping[str, Any] | None = None,
    seed: int = 0,
    models=None,
    ground: Ground | None = None,
    allow_empty: bool = False,
) -> artifacts.Artifact:
    """Run stage 1, 2 or 3 and write its artifact.

    ``models`` reuses loaded models: (body, pose prior) for stages 1-2, (body, pose prior,
    motion prior, initial-state GMM) for stage 3. ``ground`` replaces the cameras artifact's
    ground plane (benchmarks: a known plane; the pipeline never passes one). A chunk without a
    usable track is an error, or with ``allow_empty`` (the windows of a long video) an artifact
    without people (:func:`write_empty_stage`).
    """
    if stage not in (1, 2, 3):
        raise InputError(f"stage {stage}: slahmr fit runs stages 1, 2 and 3")
    p = step_params("fit", params)
    dtype = _setup(p, seed)
    motion_desc = "given"
    if models is None:
        models = load_models(body_cfg, priors_cfg, dtype)
        if stage == 3:
            motion, init_gmm, motion_desc = load_motion_models(priors_cfg, dtype)
            models = (*models, motion, init_gmm)
    body, prior = models[:2]
    chunk = load_chunk(frames, tracks, keypoints, cameras, p["min_track_frames"], p["max_tracks"], dtype=dtype, allow_empty=allow_empty)
    log.info("%s: %d tracks x %d frames (%s cameras)", out, chunk.B, chunk.T, chunk.camera_method)
    inputs = {"frames": frames, "tracks": tracks, "keypoints": keypoints, "cameras": cameras}
    scene_ground = stage_ground(cameras, ground, p["ground"])
    flags: list[str] = []
    record = {"fit": p, "body": dict(body_cfg or {}), "priors": dict(priors_cfg or {}), "seed": seed}
    if chunk.B == 0:
        if init is not None:
            _check_tracks(init, artifacts.read(init, f"stage{stage - 1}"), chunk)
            inputs["init"] = init
        return write_empty_stage(stage, chunk, out, getattr(body, "name", "?"), getattr(prior, "kind", "?"), motion_desc, scene_ground,
                                 record, inputs, p["min_track_frames"])
    if stage == 1:
        state, base = initial_state(chunk, body, prior)
        result = fit_stage1(chunk, body, state, p["stage1"], p["lbfgs"], p["sigma_px"])
        result.run.ground = ground_summary(scene_ground.ground, scene_ground.reason, False, False)
        extra = {
            "baseline/phalp_joints": base["phalp_joints"],
            "baseline/init_joints": base["init_joints"],
            "baseline/init_root_orient": state.root_orient,
            "baseline/init_trans": state.trans,
            "baseline/init_pose_body": state.pose_body,
        }
    elif stage == 2:
        if init is None:
            raise InputError("stage 2 needs --init stage1.h5")
        prev = artifacts.read(init, "stage1")
        _check_tracks(init, prev, chunk)
        inputs["init"] = init
        state = state_from_artifact(prev, dtype)
        result = fit_stage2(chunk, body, prior, state, p["stage2"], p["lbfgs"], p["sigma_px"], objective=p["objective"], ground=scene_ground)
        extra = {}
    else:
        return _run_stage3(chunk, models, init, p, record, inputs, out, motion_desc, scene_ground)
    if result.run.diverged:
        flags.append(f"diverged at step {result.run.diverged_step}; kept the last good state")
    joints = world_joints(body, result)
    data = stage_data(chunk, result, joints, fitted_stature(body, result.shape))
    data.update({k: v.detach().numpy() for k, v in extra.items()})
    attrs = stage_attrs(stage, chunk, result.run, getattr(body, "name", "?"), getattr(prior, "kind", "?"), flags)
    art = write_stage(out, stage, data, attrs, record, inputs)
    log.info(
        "%s: stage %d, %d steps, %d evaluations, %.1f s, alpha=%.4f%s",
        out, stage, result.run.steps, result.run.evaluations, result.run.wall_time_s, result.alpha,
        " (diverged)" if result.run.diverged else "",
    )
    return art


NO_PEOPLE = "no_people"  # the flag of a stage artifact without people (B = 0)


def write_empty_stage(stage: int, chunk, out, body_backend: str, pose_prior: str, motion_desc: str, scene_ground: StageGround,
                      record, inputs, min_track_frames: int) -> artifacts.Artifact:
    """The stage artifact of a chunk without people (B = 0; a window of a long video whose tracks
    are too short, or absent): nothing is fitted, the cameras are the chunk's at alpha = 1 (SfM
    units: no person gives a scale; the stitch scales the window from its neighbours, docs/long_videos.md),
    flagged ``no_people: ...``."""
    T = chunk.T
    z = lambda *shape: torch.zeros((0, T) + shape, dtype=chunk.cam_R.dtype)
    state = FitState(z(3), z(3), z(0), z(21, 3), torch.zeros((0, 0), dtype=chunk.cam_R.dtype), torch.zeros((), dtype=chunk.cam_R.dtype))
    state.run.ground = ground_summary(scene_ground.ground, scene_ground.reason, False, False)
    why = (f"{NO_PEOPLE}: no track has more than {min_track_frames} detected frames "
           f"({len(chunk.dropped)} dropped); cameras only, alpha 1 (SfM units)")
    data = stage_data(chunk, state, z(22, 3), np.zeros(0))
    attrs = stage_attrs(stage, chunk, state.run, body_backend, pose_prior, [why])
    if stage == 1:
        data.update({k: z(*shape) for k, shape in (("baseline/phalp_joints", (22, 3)), ("baseline/init_joints", (22, 3)),
                     ("baseline/init_root_orient", (3,)), ("baseline/init_trans", (3,)), ("baseline/init_pose_body", (21, 3)))})  # fmt: skip
    if stage == 3:
        data.update({"contacts": np.zeros((0, T, 22), np.float32), "track_mask": np.zeros((0, T), bool),
                     "floor_planes": np.zeros((0, 3), np.float32), "floor_ground": np.zeros(0, bool),
                     "floor_index": np.zeros(0, np.int64), "latent_motion": np.zeros((0, 0, 0), np.float32),
                     "horizon": np.zeros(0, np.int64)})  # fmt: skip
        attrs.update({"mode": record["fit"]["stage3"]["mode"], "motion_prior": motion_desc, "fallback": False, "fallback_reason": "",
                      "fallbacks": 0, "data_error_px2": float("nan"), "stage2_data_error_px2": float("nan"), "max_defect_m": 0.0,
                      "loss": float("nan"), "stage2_loss": float("nan"), "schedule_log": []})  # fmt: skip
    log.warning("%s: %s", out, why)
    return write_stage(out, stage, {k: (v.detach().numpy() if torch.is_tensor(v) else v) for k, v in data.items()}, attrs, record, inputs)


def stage_ground(cameras: str | Path, given: Ground | None, cfg: Mapping[str, Any]) -> StageGround:
    """The ground a stage uses: ``given``, else the cameras artifact's (None with the reason)."""
    if given is not None:
        return StageGround(given, "", cfg)
    g, reason = ground_from_cameras(artifacts.read(cameras, "cameras"))
    return StageGround(g, reason, cfg)


def _run_stage3(chunk, models, init, p, record, inputs, out, motion_desc, scene_ground) -> artifacts.Artifact:
    if init is None:
        raise InputError("stage 3 needs --init stage2.h5")
    if len(models) != 4:
        raise InputError("stage 3 needs (body, pose prior, motion prior, initial-state GMM) models")
    body, prior, motion, init_gmm = models
    prev = artifacts.read(init, "stage2")
    _check_tracks(init, prev, chunk)
    inputs["init"] = init
    state = state_from_artifact(prev, chunk.keypoints.dtype)
    cfg = p["stage3"]
    res = fit_stage3(chunk, body, prior, motion, init_gmm, state, cfg, p["lbfgs"], p["sigma_px"], objective=p["objective"], ground=scene_ground)
    attrs = stage3_attrs(chunk, res, getattr(body, "name", "?"), getattr(prior, "kind", "?"), motion_desc, cfg["mode"])
    art = write_stage(out, 3, stage3_data(chunk, res, fitted_stature(body, res.state.shape)), attrs, record, inputs)
    log.info(
        "%s: stage 3 (%s, %s objective), %d steps, %d evaluations, %.1f s, alpha=%.4f, %d floor(s)%s",
        out, cfg["mode"], p["objective"], res.state.run.steps, res.state.run.evaluations, res.state.run.wall_time_s, res.state.alpha,
        res.floors.shape[0], f" (fallback: {res.fallback_reason})" if res.fallback else "",
    )
    return art
