"""Is the camera scale determined on a sequence? Stage 3's objective with alpha frozen on a grid.

    PYTHONPATH=src python bench/scale_profile.py work/demo/cross2 --alphas 2.2,3.2,3.675 \\
        --steps 150 [--free] [--gt work/synth/demo/cross2/gt.npz] [--priors JSON] [--nll quadratic] [--ground none]

Starts from the sequence's ``shot-0/stage2.h5`` exactly as ``slahmr fit --stage 3`` does (the
default objective and weights of ``steps.fit.stage3``, the configured priors' defaults, the floor
α × the cameras step's ground where it found one; ``--ground none``: without it), sets
alpha to each grid value (positions anchored to the scaled camera centres, so the 2D term is
unchanged by the move), and runs ``--steps`` L-BFGS steps over the whole track with alpha frozen
(``--free``: one more run from stage 2's alpha with alpha optimised). For each run it prints one
line: ``alpha=``, the weighted objective ``total=`` and its terms (the motion-prior NLL also split into
its log-variance part ``nll_logvar=`` and its quadratic part ``nll_quad=``), and, where the synthetic
ground truth exists (``gt.npz`` beside the frames, and the track-to-person match of
``shot-0/evaluate.h5``), ``wa_mpjpe_mm=`` (14 evaluation joints, one similarity over the chunk)
and each person's mean root speed against the truth.

A flat ``total`` over the grid means the objective does not decide the scale there; the lowest
``total`` away from the true alpha means the objective itself prefers another scale (no
optimiser can fix that). Whole-track steps, not the chunked schedule: the schedule stops on its
own rules, which would confound the comparison.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np
import torch

from slahmr import artifacts
from slahmr.body.skeleton import EVAL14_FROM_SMPL22
from slahmr.config import step_params
from slahmr.evaluation.metrics import flatten_matched, wa_mpjpe
from slahmr.optim.fit import load_models, load_motion_models, stage_ground
from slahmr.optim.io import state_from_artifact
from slahmr.optim.lbfgs import run_lbfgs, weighted_total
from slahmr.optim.motion import MotionScene, weighted
from slahmr.optim.scene import load_chunk
from slahmr.optim.stage3 import result_from_prediction, stage3_config, stage3_floors
from slahmr.optim.stages import StageGround, world_joints


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("seq_dir", type=Path, help="a sequence's work directory (frames.h5, tracks.h5, keypoints.h5, shot-0/)")
    ap.add_argument("--alphas", default="", help="comma-separated alpha values to freeze (camera units -> metres)")
    ap.add_argument("--steps", type=int, default=150, help="L-BFGS steps per run (20 iterations each)")
    ap.add_argument("--free", action="store_true", help="also run from stage 2's alpha with alpha optimised")
    ap.add_argument("--gt", type=Path, default=None, help="synthetic ground truth (gt.npz); default: none")
    ap.add_argument("--priors", default="{}", help='the priors section as JSON, e.g. \'{"motion": "my/motion_prior.pt", "init_gmm": "my/init_state_gmm.npz"}\'')
    ap.add_argument("--nll", choices=("full", "quadratic"), default="full",
                    help="quadratic: a diagnostic objective without the NLL's log-variance part (not a pipeline option)")
    ap.add_argument("--ground", choices=("cameras", "none"), default="cameras",
                    help="cameras: the cameras step's ground in shot-0/cameras.h5, as the pipeline (the default objective's "
                         "floor = alpha x the ground); none: without it (the objective before the ground, 2026-12-17)")
    ap.add_argument("--oracle-ground", type=Path, default=None,
                    help="the synthetic sequence's folder (gt.npz, cameras_gt.npz): its true floor in SfM units is the ground "
                         "(ORACLE, bench/oracle_ground.py), the floor alpha x it (default objective)")
    ap.add_argument("--threads", type=int, default=1)
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    torch.manual_seed(0)
    d, shot = a.seq_dir, a.seq_dir / "shot-0"
    p = step_params("fit", {})
    cfg = stage3_config(p["stage3"])
    weights = {k: float(w) for k, w in cfg["weights"].items()}
    if a.nll == "quadratic":  # what the scale would be without the prior's confidence reward
        from slahmr.optim import motion as motion_module

        motion_module.motion_prior_nll = lambda z, mean, var: 0.5 * ((z - mean) ** 2 / var).sum(-1)
    priors = json.loads(a.priors)
    body, prior = load_models({}, priors, torch.float32)
    motion, init_gmm, desc = load_motion_models(priors, torch.float32)
    chunk = load_chunk(d / "frames.h5", d / "tracks.h5", d / "keypoints.h5", shot / "cameras.h5", p["min_track_frames"], p["max_tracks"], dtype=torch.float32)
    s2 = state_from_artifact(artifacts.read(shot / "stage2.h5", "stage2"), torch.float32)
    ground = stage_ground(shot / "cameras.h5", None, p["ground"]) if a.ground == "cameras" else StageGround()
    if a.oracle_ground is not None:
        from oracle_ground import oracle_ground

        ground = StageGround(oracle_ground(shot, a.oracle_ground), "no oracle ground (static camera)", p["ground"])
        print(f"ground=ORACLE {ground.ground}")
    floors, floor_index, on_ground = stage3_floors(chunk, world_joints(body, s2), s2, cfg["floor"], ground)
    gt = np.load(a.gt) if a.gt is not None else None
    match = artifacts.read(shot / "evaluate.h5", "evaluate")["match"] if gt is not None else None
    print(f"sequence={d} tracks={chunk.B} frames={chunk.T} stage2_alpha={float(s2.log_alpha.exp()):.4f} motion_prior={desc!r} nll={a.nll} "
          f"ground={ground.ground.status if ground.ground is not None else 'none'}")

    runs = [(float(x), False) for x in a.alphas.split(",") if x.strip()]
    if a.free:
        runs.append((float(s2.log_alpha.exp()), True))
    scene = MotionScene(
        chunk, body, prior, motion, init_gmm, floor_index, objective=p["objective"], fps=cfg["fps"], sigma=p["sigma_px"],
        contact_threshold=cfg["contact_height_threshold"],
    )
    if ground.ground is not None:
        scene.states.set_ground(*ground.tensors(torch.float32), on_ground)
    for alpha, free in runs:
        # init_vars also resets the anchored scale's reference to stage 2's alpha, so the scene serves every run
        v0 = scene.init_vars(s2.trans, s2.root_orient, s2.pose_z, s2.pose_body, s2.shape, s2.log_alpha, floors)
        v0.log_alpha = torch.tensor(math.log(alpha), dtype=v0.log_alpha.dtype)
        v, params = v0.leaves(free)
        t0 = time.perf_counter()
        run = run_lbfgs(
            params, lambda v=v: scene.evaluate(v, scene.S), weights, a.steps, desc=f"alpha {alpha:.3f}",
            lr=p["lbfgs"]["lr"], max_iter=p["lbfgs"]["max_iter"], history_size=p["lbfgs"]["history_size"],
            tolerance_change=p["lbfgs"]["tolerance_change"], after_step=lambda s, t: False,
        )
        with torch.no_grad():
            pr = scene.predict(v, scene.S)
            raw = scene.terms(v, pr)
            terms, total = weighted(raw, weights), float(weighted_total(raw, weights))
            _, joints, _, mask = result_from_prediction(scene, v, pr)
        line = [f"alpha={float(v.log_alpha.detach().exp()):.4f}", f"free={int(free)}", f"steps={run.steps}", f"seconds={time.perf_counter() - t0:.0f}", f"total={total:.2f}"]
        line += [f"{k}={x:.2f}" for k, x in terms.items() if x]
        # the motion-prior NLL split: 0.5 sum log(var) (the prior's confidence) and 0.5 sum (z - mean)^2 / var
        m = pr.mask[:, 1:, None].to(pr.prior_var.dtype)
        w = weights["motion_prior"]
        line.append(f"nll_logvar={w * float((0.5 * torch.log(pr.prior_var) * m).sum()):.2f}")
        line.append(f"nll_quad={w * float((0.5 * (pr.latents - pr.prior_mean) ** 2 / pr.prior_var * m).sum()):.2f}")
        if gt is not None:
            J, M = joints.numpy(), mask.numpy()
            valid = M & (match >= 0)
            valid &= gt["valid"][np.clip(match, 0, None), np.arange(chunk.T)[None]]
            sel = list(EVAL14_FROM_SMPL22)
            flat = flatten_matched(J[..., sel, :], gt["joints_world"][..., sel, :], match, valid)
            line.append(f"wa_mpjpe_mm={1000 * wa_mpjpe(flat.pred, flat.gt):.1f}")
            for b in range(chunk.B):
                ok = valid[b, 1:] & valid[b, :-1]
                if ok.sum() < 2:
                    continue
                g = int(np.bincount(match[b][valid[b]]).argmax())
                sp = np.linalg.norm(np.diff(J[b, :, 0], axis=0), axis=-1)[ok].mean() * chunk.fps
                sg = np.linalg.norm(np.diff(gt["joints_world"][g, :, 0], axis=0), axis=-1)[ok].mean() * chunk.fps
                line.append(f"track{b}_speed_ms={sp:.2f}/{sg:.2f}")
        print(" ".join(line), flush=True)


if __name__ == "__main__":
    main()
