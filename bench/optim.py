"""Benchmark of the optimisation stages on a synthetic problem with a known answer.

    PYTHONPATH=src python bench/optim.py --stages 1,2 --people 4 --frames 100

Builds a seeded problem (slahmr.synth.problem: people walking, a walking camera, noisy keypoints
and tracker initialisation, SfM cameras at an arbitrary scale), runs the stages with the configured
body model (default anny) and pose prior (default the shipped open GMM), and prints one
``name=value`` per line: time per stage, evaluations, and W-MPJPE / WA-MPJPE / PA-MPJPE / accel
(14 evaluation joints, mm; accel in m/s^2) of the initialisation and of each stage, and the scale
error |alpha / alpha_true - 1|.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch

from slahmr.body import load_body_model
from slahmr.body.skeleton import EVAL14_FROM_SMPL22
from slahmr.config import step_params
from slahmr.evaluation.metrics import Flattened, joint_metrics
from slahmr.optim.stages import fit_stage1, fit_stage2, initial_state, world_joints
from slahmr.priors.resolve import load_pose_prior
from slahmr.synth.problem import make_problem


def metrics(pred: torch.Tensor, prob, fps: float) -> dict:
    mask = prob.mask.numpy()
    b, t = np.nonzero(mask)
    sel = list(EVAL14_FROM_SMPL22)
    flat = Flattened(pred.numpy()[b, t][:, sel], prob.joints.numpy()[b, t][:, sel], b, b, t)
    m = joint_metrics(flat, fps)
    return {"w_mpjpe_mm": 1000 * m.w_mpjpe, "wa_mpjpe_mm": 1000 * m.wa_mpjpe, "pa_mpjpe_mm": 1000 * m.pa_mpjpe, "accel": m.accel}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--stages", default="1,2")
    ap.add_argument("--people", type=int, default=4)
    ap.add_argument("--frames", type=int, default=100)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--camera", default="walk", choices=["walk", "pan", "static"])
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--pose-prior", default="gmm", help="priors.pose setting (gmm = the shipped open prior)")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)
    stages = {int(s) for s in args.stages.split(",")}
    p = step_params("fit")
    body = load_body_model({})
    prior = load_pose_prior(args.pose_prior)
    prob = make_problem(body, people=args.people, frames=args.frames, seed=args.seed, camera=args.camera)
    chunk = prob.chunk
    out = {"people": args.people, "frames": args.frames, "threads": args.threads, "body": body.name, "pose_prior": prior.kind}
    t0 = time.perf_counter()
    state, base = initial_state(chunk, body, prior)
    out["init_seconds"] = time.perf_counter() - t0
    for k, v in metrics(base["init_joints"], prob, chunk.fps).items():
        out[f"init_{k}"] = v
    total = out["init_seconds"]
    if 1 in stages:
        state = fit_stage1(chunk, body, state, p["stage1"], p["lbfgs"], p["sigma_px"])
        out["stage1_seconds"] = state.run.wall_time_s
        out["stage1_evaluations"] = state.run.evaluations
        total += state.run.wall_time_s
        for k, v in metrics(world_joints(body, state), prob, chunk.fps).items():
            out[f"stage1_{k}"] = v
    if 2 in stages:
        state = fit_stage2(chunk, body, prior, state, p["stage2"], p["lbfgs"], p["sigma_px"])
        out["stage2_seconds"] = state.run.wall_time_s
        out["stage2_evaluations"] = state.run.evaluations
        total += state.run.wall_time_s
        for k, v in metrics(world_joints(body, state), prob, chunk.fps).items():
            out[f"stage2_{k}"] = v
        out["stage2_w_mpjpe_mm"] = out["stage2_w_mpjpe_mm"]
        out["alpha"] = state.alpha
        out["true_alpha"] = prob.true_alpha
        out["scale_err"] = abs(state.alpha / prob.true_alpha - 1)
    out["seconds"] = total
    for k, v in out.items():
        print(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}")


if __name__ == "__main__":
    main()
