"""``slahmr fit``: run one optimisation stage on one chunk and write ``stage<N>.h5``.

Stage 1 starts from the tracker (world initialisation), stage 2 from ``stage1.h5``. Both are
deterministic for a fixed seed and thread count.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import torch

from .. import InputError, artifacts
from ..config import parse_params_arg, step_params
from .io import stage_attrs, stage_data, state_from_artifact, write_stage
from .scene import load_chunk
from .stages import fit_stage1, fit_stage2, initial_state, world_joints

log = logging.getLogger(__name__)


def _setup(params: Mapping[str, Any], seed: int) -> torch.dtype:
    torch.manual_seed(seed)
    torch.set_num_threads(int(params["threads"]))
    return getattr(torch, params["dtype"])


def load_models(body_cfg: Mapping[str, Any] | None, priors_cfg: Mapping[str, Any] | None, dtype: torch.dtype):
    """The configured body model and pose prior (defaults: anny and the open pose GMM)."""
    from ..body import load_body_model
    from ..config import section_params
    from ..priors.resolve import check_priors, load_pose_prior

    body = load_body_model(body_cfg or {}).to(dtype)
    priors = section_params("priors", priors_cfg or {})
    check_priors(priors, body.name)
    prior = load_pose_prior(priors["pose"]).to(dtype)
    return body, prior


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
) -> artifacts.Artifact:
    """Run stage 1 or 2 and write its artifact. ``models`` = (body, pose prior) to reuse loaded ones."""
    p = step_params("fit", params)
    dtype = _setup(p, seed)
    body, prior = models if models is not None else load_models(body_cfg, priors_cfg, dtype)
    chunk = load_chunk(frames, tracks, keypoints, cameras, p["min_track_frames"], p["max_tracks"], dtype=dtype)
    log.info("%s: %d tracks x %d frames (%s cameras)", out, chunk.B, chunk.T, chunk.camera_method)
    inputs = {"frames": frames, "tracks": tracks, "keypoints": keypoints, "cameras": cameras}
    flags: list[str] = []
    record = {"fit": p, "body": dict(body_cfg or {}), "priors": dict(priors_cfg or {}), "seed": seed}
    if stage == 1:
        state, base = initial_state(chunk, body, prior)
        result = fit_stage1(chunk, body, state, p["stage1"], p["lbfgs"], p["sigma_px"])
        extra = {
            "baseline/phalp_joints": base["phalp_joints"],
            "baseline/init_joints": base["init_joints"],
            "baseline/init_root_orient": state.root_orient,
            "baseline/init_trans": state.trans,
            "baseline/init_pose_body": state.pose_body,
        }
        opt_scale = False
    elif stage == 2:
        if init is None:
            raise InputError("stage 2 needs --init stage1.h5")
        prev = artifacts.read(init, "stage1")
        if list(prev["track_ids"]) != chunk.track_ids:
            raise InputError(f"{init}: tracks {list(prev['track_ids'])} differ from this chunk's {chunk.track_ids}")
        inputs["init"] = init
        state = state_from_artifact(prev, dtype)
        result = fit_stage2(chunk, body, prior, state, p["stage2"], p["lbfgs"], p["sigma_px"])
        opt_scale = bool(p["stage2"]["opt_scale"]) and chunk.opt_scale
        extra = {}
    else:
        raise InputError(f"stage {stage}: slahmr fit runs stages 1 and 2 (stage 3: slahmr fit --stage 3)")
    if result.run.diverged:
        flags.append(f"diverged at step {result.run.diverged_step}; kept the last good state")
    joints = world_joints(body, result)
    data = stage_data(chunk, result, joints)
    data.update({k: v.detach().numpy() for k, v in extra.items()})
    attrs = stage_attrs(stage, chunk, result.run, opt_scale, getattr(body, "name", "?"), getattr(prior, "kind", "?"), flags)
    art = write_stage(out, stage, data, attrs, record, inputs)
    log.info(
        "%s: stage %d, %d steps, %d evaluations, %.1f s, alpha=%.4f%s",
        out, stage, result.run.steps, result.run.evaluations, result.run.wall_time_s, result.alpha,
        " (diverged)" if result.run.diverged else "",
    )
    return art


def add_arguments(p) -> None:
    p.add_argument("--stage", type=int, required=True, choices=(1, 2), help="stage to run")
    p.add_argument("--frames", required=True, help="frames.h5 of the sequence")
    p.add_argument("--tracks", required=True, help="tracks.h5 of the sequence")
    p.add_argument("--keypoints", required=True, help="keypoints.h5 of the sequence")
    p.add_argument("--cameras", required=True, help="cameras.h5 of the chunk")
    p.add_argument("--init", help="previous stage's artifact (stage 2: stage1.h5)")
    p.add_argument("--out", required=True, help="output stage<N>.h5")
    p.add_argument("--params", help="steps.fit parameters as JSON, or @file")
    p.add_argument("--body", help="the config's body section as JSON, or @file")
    p.add_argument("--priors", help="the config's priors section as JSON, or @file")
    p.add_argument("--seed", type=int, default=0)


def run(args) -> int:
    art = run_fit(
        args.stage, args.frames, args.tracks, args.keypoints, args.cameras, args.out,
        init=args.init, params=parse_params_arg(args.params), body_cfg=parse_params_arg(args.body),
        priors_cfg=parse_params_arg(args.priors), seed=args.seed,
    )
    a = art.attrs
    print(f"{art.path}: stage {a['stage']}, {art.dims['B']} tracks x {art.dims['T']} frames, "
          f"{a['steps']} steps in {a['wall_time_s']:.1f} s, alpha={float(art['alpha']):.4f}")
    return 0
