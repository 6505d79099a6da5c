"""Benchmark of the optimisation stages on a synthetic problem with a known answer.

    PYTHONPATH=src python bench/optim.py --stages 1,2 --people 4 --frames 100
    PYTHONPATH=src python bench/optim.py --stages 1,2,3 [--fast] --motion mocap \\
        --mocap /tmp/mocap/bandai.h5,/tmp/mocap/cmu.h5

Builds a seeded problem (slahmr.synth.problem: people walking — a procedural gait, or retargeted
mocap clips, by default the motion prior's validation clips — a walking camera, noisy keypoints
and tracker initialisation, SfM cameras at an arbitrary scale), runs the stages with the configured
body model (default anny), pose prior (default the shipped open GMM) and, for stage 3, motion
prior and initial-state GMM (default the shipped open ones), and prints one ``name=value`` per
line: time per stage, evaluations, and W-MPJPE / WA-MPJPE / PA-MPJPE / accel (14 evaluation
joints, mm; accel in m/s^2) of the initialisation and of each stage, and the scale error
|alpha / alpha_true - 1|. ``seconds`` is the total of the stages run; ``stage3_cpu_seconds``
the process CPU time of stage 3 (less sensitive to other load on the machine); ``maxrss_mb``
the process's peak resident memory.

``--stages 3`` alone still runs stages 1 and 2 first (stage 3 starts from stage 2); the
unprefixed ``w_mpjpe_mm=`` ... lines are those of the last stage run. ``--stage2-cache FILE.pt``
(stage-3 experiments) writes stage 2's state and lines to FILE.pt, or, when it exists, reads them
from it instead of running stages 1-2 (``stage2_cached=1``; their times, counted in ``seconds``,
are those of the run that wrote it); a file of another problem or other stage-1/2 settings is refused.
"""

from __future__ import annotations

import argparse
import json
import resource
import time
from pathlib import Path

import numpy as np
import torch

from slahmr.body import load_body_model
from slahmr.body.skeleton import EVAL14_FROM_SMPL22
from slahmr.config import step_params
from slahmr.evaluation.metrics import Flattened, joint_metrics
from slahmr.optim.lbfgs import weighted_total
from slahmr.optim.stages import FitState, fit_stage1, fit_stage2, initial_state, stage2_terms, world_joints
from slahmr.priors.resolve import load_init_prior, load_motion_prior, load_pose_prior
from slahmr.synth.problem import load_clips, make_problem

VALIDATION_CLIPS = "dataset-1_walk*_happy_*,dataset-2_walk*_006,131_01"


METRICS = ("w_mpjpe_mm", "wa_mpjpe_mm", "pa_mpjpe_mm", "accel")
_STATE = ("root_orient", "trans", "pose_z", "pose_body", "shape", "log_alpha")


def metrics(pred: torch.Tensor, prob, fps: float) -> dict:
    mask = prob.mask.numpy()
    b, t = np.nonzero(mask)
    sel = list(EVAL14_FROM_SMPL22)
    flat = Flattened(pred.numpy()[b, t][:, sel], prob.joints.numpy()[b, t][:, sel], b, b, t)
    m = joint_metrics(flat, fps)
    return {"w_mpjpe_mm": 1000 * m.w_mpjpe, "wa_mpjpe_mm": 1000 * m.wa_mpjpe, "pa_mpjpe_mm": 1000 * m.pa_mpjpe, "accel": m.accel}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--stages", default="1,2", help="stages to run, e.g. 1,2 or 3 (3 implies 1,2)")
    ap.add_argument("--fast", action="store_true", help="stage 3 in fast mode")
    ap.add_argument("--people", type=int, default=4)
    ap.add_argument("--frames", type=int, default=100)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--camera", default="walk", choices=["walk", "pan", "static"])
    ap.add_argument("--motion", default="gait", choices=["gait", "mocap"])
    ap.add_argument("--mocap", default="/tmp/mocap/bandai.h5,/tmp/mocap/cmu.h5", help="clip stores for --motion mocap (comma-separated)")
    ap.add_argument("--clips", default=VALIDATION_CLIPS, help="clip-name patterns (default: the prior's held-out walking clips)")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--pose-prior", default="gmm", help="priors.pose setting (gmm = the shipped open prior)")
    ap.add_argument("--motion-prior", default="open", help="priors.motion setting")
    ap.add_argument("--init-gmm", default="open", help="priors.init_gmm setting")
    ap.add_argument("--objective", default="default", choices=["default", "official"], help="steps.fit.objective")
    ap.add_argument("--stage3", default="{}", help="steps.fit.stage3 overrides as JSON")
    ap.add_argument("--breakdown", action="store_true", help="after stage 2: time each term of the stage-2 objective (best of 5)")
    ap.add_argument("--stage2-cache", default=None, help="a .pt file: stage 2's result is read from it if it exists, else written to it (stage-3 experiments)")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)
    stages = {int(s) for s in args.stages.split(",")}
    if 3 in stages:
        stages |= {1, 2}
    over = json.loads(args.stage3)
    if args.fast:
        over["mode"] = "fast"
    p = step_params("fit", {"objective": args.objective, "stage3": over})
    body = load_body_model({})
    prior = load_pose_prior(args.pose_prior)
    clips = load_clips(args.mocap.split(","), args.clips.split(","), args.frames) if args.motion == "mocap" else []
    prob = make_problem(body, people=args.people, frames=args.frames, seed=args.seed, camera=args.camera, motion=args.motion, clips=clips)
    chunk = prob.chunk
    out = {"people": args.people, "frames": args.frames, "threads": args.threads, "body": body.name, "pose_prior": prior.kind, "motion": args.motion}
    if prob.clips:
        out["clips"] = ",".join(prob.clips)
    t0 = time.perf_counter()
    state, base = initial_state(chunk, body, prior)
    out["init_seconds"] = time.perf_counter() - t0
    last = metrics(base["init_joints"], prob, chunk.fps)
    for k, v in last.items():
        out[f"init_{k}"] = v
    total = out["init_seconds"]
    key = cache_key(args, p)
    cached = load_stage2(args.stage2_cache, key) if args.stage2_cache and 3 in stages else None
    if cached is not None:  # stages 1-2 from the cache: their lines and times are those of the run that wrote it
        stages -= {1, 2}
        state, saved = cached
        out.update(saved)
        out["stage2_cached"] = 1
        total += out.get("stage1_seconds", 0.0) + out.get("stage2_seconds", 0.0)
        last, alpha = {k: out[f"stage2_{k}"] for k in METRICS}, state.alpha
    if 1 in stages:
        state = fit_stage1(chunk, body, state, p["stage1"], p["lbfgs"], p["sigma_px"])
        out["stage1_seconds"] = state.run.wall_time_s
        out["stage1_evaluations"] = state.run.evaluations
        total += state.run.wall_time_s
        last = metrics(world_joints(body, state), prob, chunk.fps)
        for k, v in last.items():
            out[f"stage1_{k}"] = v
    if 2 in stages:
        state = fit_stage2(chunk, body, prior, state, p["stage2"], p["lbfgs"], p["sigma_px"], objective=p["objective"])
        out["stage2_seconds"] = state.run.wall_time_s
        out["stage2_evaluations"] = state.run.evaluations
        total += state.run.wall_time_s
        last = metrics(world_joints(body, state), prob, chunk.fps)
        for k, v in last.items():
            out[f"stage2_{k}"] = v
        out["stage2_alpha"] = state.alpha
        out["stage2_scale_err"] = abs(state.alpha / prob.true_alpha - 1)
        alpha = state.alpha
        if args.breakdown:
            out.update(breakdown(chunk, body, prior, state, p, out["stage2_evaluations"]))
        if args.stage2_cache and 3 in stages:
            save_stage2(args.stage2_cache, key, state, {k: v for k, v in out.items() if k.startswith(("stage1_", "stage2_"))})
    if 3 in stages:
        from slahmr.optim.stage3 import fit_stage3

        motion, info = load_motion_prior(args.motion_prior)
        init_gmm, _ = load_init_prior(args.init_gmm)
        out["motion_prior"] = f"{args.motion_prior} (width {motion.width})"
        c0 = time.process_time()
        res = fit_stage3(chunk, body, prior, motion, init_gmm, state, p["stage3"], p["lbfgs"], p["sigma_px"], objective=p["objective"])
        out["stage3_mode"] = p["stage3"]["mode"]
        out["stage3_objective"] = p["objective"]
        out["stage3_seconds"] = res.state.run.wall_time_s
        out["stage3_cpu_seconds"] = time.process_time() - c0
        out["stage3_steps"] = res.state.run.steps
        out["stage3_evaluations"] = res.state.run.evaluations
        out["stage3_final_horizon"] = res.horizons[-1] if res.horizons else 0
        for k, v in res.state.run.solver.items():  # the LM solver's figures (jacobians, jacobian_s, solve_s, eval_s, rejected, ...)
            out[f"stage3_lm_{k}"] = v
        out["stage3_fallback"] = int(res.fallback)
        if res.fallback:
            out["stage3_fallback_reason"] = res.fallback_reason
        out["stage3_floors"] = int(res.floors.shape[0])
        out["stage3_loss"], out["stage3_stage2_loss"] = res.loss, res.stage2_loss
        total += res.state.run.wall_time_s
        last = metrics(res.joints, prob, chunk.fps)
        for k, v in last.items():
            out[f"stage3_{k}"] = v
        alpha = res.state.alpha
    if 2 in stages or cached is not None:
        out["alpha"] = alpha
        out["true_alpha"] = prob.true_alpha
        out["scale_err"] = abs(alpha / prob.true_alpha - 1)
    out["seconds"] = total
    out["maxrss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # peak resident memory of this process (Linux: KiB)
    out.update(last)
    for k, v in out.items():
        print(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}")


def cache_key(args, p) -> dict:
    """What stage 2's result depends on: the problem and the settings of stages 1-2."""
    problem = {k: getattr(args, k) for k in ("people", "frames", "seed", "camera", "motion", "mocap", "clips", "pose_prior", "objective")}
    return {**problem, "settings": json.dumps({k: p[k] for k in ("stage1", "stage2", "lbfgs", "sigma_px", "dtype", "ground")}, sort_keys=True, default=str)}


def save_stage2(path: str, key: dict, state: FitState, lines: dict) -> None:
    """``--stage2-cache``: stage 2's state (tensors), its lines and the key it holds for, written atomically."""
    d = state.detached()
    tmp = Path(f"{path}.tmp")
    torch.save({"key": key, "state": {k: getattr(d, k) for k in _STATE}, "lines": lines}, tmp)
    tmp.replace(path)


def load_stage2(path: str, key: dict) -> tuple[FitState, dict] | None:
    """The cached stage-2 state and lines, None when ``path`` does not exist yet; exits when it
    holds another problem or other settings."""
    if not Path(path).exists():
        return None
    c = torch.load(path, weights_only=True)
    if c.get("key") != key:
        diff = sorted(k for k in set(key) | set(c.get("key", {})) if c.get("key", {}).get(k) != key.get(k))
        raise SystemExit(f"{path}: stage-2 cache of another problem or other settings (differs in {', '.join(diff)}); delete it or name another file")
    return FitState(**c["state"]), c["lines"]


def _best(fn, repeats: int = 5) -> float:
    fn()
    best = float("inf")
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return best


def breakdown(chunk, body, prior, state, p, evaluations: int) -> dict[str, float]:
    """Per-term cost of one evaluation of the stage-2 objective at the stage-2 solution.

    Each entry is the best of 5 of the term's forward pass, given its inputs (``body_joints_kp``:
    the joints-only body model with keypoints, ``body_vertices``: the same with the skinned mesh,
    what the official code evaluates at every step); ``total_fwd_bwd`` is the whole objective with
    its backward pass, and ``*_share`` the fraction of the stage's wall time it accounts for
    (per-evaluation cost times the number of evaluations).
    """
    from slahmr.optim import losses

    sigma, mask, T = p["sigma_px"], chunk.mask, chunk.T
    root, trans, z = (x.detach().clone().requires_grad_(True) for x in (state.root_orient, state.trans, state.pose_z))
    shape, log_alpha = state.shape.detach().clone().requires_grad_(True), state.log_alpha.detach().clone().requires_grad_(True)
    w = {k: float(v) for k, v in p["stage2"]["weights"].items()}
    with torch.no_grad():
        pose = prior.decode(z)
        joints, keypoints = body.joints_keypoints(root, pose, trans, shape[:, None])

    def total():  # the stage's own objective, as run_lbfgs weights it
        return weighted_total(stage2_terms(chunk, body, prior, root, trans, z, shape, log_alpha, sigma, objective=p["objective"]), w)

    def fwd_bwd():
        for x in (root, trans, z, shape, log_alpha):
            x.grad = None
        total().backward()

    with torch.no_grad():
        t = {
            "pose_decode": _best(lambda: prior.decode(z)),
            "body_joints_kp": _best(lambda: body.joints_keypoints(root, pose, trans, shape[:, None])),
            "body_vertices": _best(lambda: body(root, pose, trans, shape[:, None], keypoints=True, vertices=True)),
            "joints2d": _best(lambda: losses.reprojection(keypoints, chunk.keypoints, chunk.cam_R, chunk.cam_t, chunk.intrins, log_alpha.exp(), sigma, mask)),
            "joints3d_smooth": _best(lambda: losses.joint_smoothness(joints, mask)),
            "joints3d_accel": _best(lambda: losses.joint_acceleration(joints, mask)),
            "pose_prior": _best(lambda: losses.masked_sum(prior.energy(z), mask)),
            "shape_prior": _best(lambda: losses.shape_prior(body.shape_prior(shape), T)),
            "total_fwd": _best(total),
        }
    t["total_fwd_bwd"] = _best(fwd_bwd)
    res = {f"stage2_term_{k}_ms": 1000 * v for k, v in t.items()}
    stage_s = state.run.wall_time_s
    for k in ("body_joints_kp", "total_fwd_bwd"):
        res[f"stage2_term_{k}_share"] = t[k] * evaluations / stage_s
    res["stage2_vertices_vs_joints"] = t["body_vertices"] / t["body_joints_kp"]
    return res


if __name__ == "__main__":
    main()
