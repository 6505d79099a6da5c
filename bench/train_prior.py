"""Accuracy / speed trade-off of the open motion prior: train several widths and depths on the clip
stores, then time the stage-3 rollout (forward + backward, 4 people x 100 frames) of each.

    PYTHONPATH=$PWD/src python bench/train_prior.py work/mocap/bandai-namco.h5 work/mocap/cmu.h5 \
        --out work/bench_priors --archs 256x4x3,512x4x3,128x4x3,256x2x2 [--params '{"epochs": 150}'] [--jobs 2]

Each architecture ``W x depth x decoder_depth`` is trained by ``slahmr train-prior`` (one process
per architecture, ``--jobs`` at a time, 1 torch thread each) into ``<out>/<arch>/``; an
existing ``training.json`` there is reused (``--retrain`` to train again). Prints ``name=value``
lines: training wall and CPU seconds, the validation metrics of ``training.json``, and the
rollout timing (best of ``--repeats``, all architectures interleaved in one process, 1 thread;
the official width 1024 with random weights as the baseline of the ratios).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import torch


def train(stores, out: Path, arch: str, params: dict, seed: int) -> subprocess.Popen | None:
    if (out / "training.json").exists():
        return None
    w, d, dd = (int(x) for x in arch.split("x"))
    p = {**params, "width": w, "depth": d, "decoder_depth": dd}
    out.mkdir(parents=True, exist_ok=True)
    cmd = [sys.executable, "-m", "slahmr.cli", "train-prior", *stores, str(out), "--params", json.dumps(p), "--seed", str(seed), "--threads", "1"]
    log = open(out / "train.log", "w")
    return subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env={**os.environ, "OMP_NUM_THREADS": "1"})


def rollout_timing(models: dict, people: int, frames: int, repeats: int) -> dict[str, float]:
    """Best fwd+bwd seconds of a rollout of ``frames - 1`` steps for ``people`` (interleaved)."""
    from slahmr.priors.humor import motion_prior_nll
    from slahmr.priors.state import MotionState

    gen = torch.Generator().manual_seed(0)
    x0 = None
    fns = {}
    for name, m in models.items():
        if x0 is None:
            x0 = _first_states(people, gen)
        z = (0.1 * torch.randn(people, frames - 1, m.latent_size, generator=gen)).requires_grad_(True)
        x = MotionState(*(v.clone().requires_grad_(True) for v in x0))

        def step(m=m, z=z, x=x):
            r = m.roll_out(x, z)
            loss = motion_prior_nll(z, r.prior_mean, r.prior_var).sum() + r.states.joints.square().sum() + r.contacts.sum()
            loss.backward()

        fns[name] = step
    for fn in fns.values():
        fn()
    best = {k: float("inf") for k in fns}
    for _ in range(repeats):
        for k, fn in fns.items():
            t = time.perf_counter()
            fn()
            best[k] = min(best[k], time.perf_counter() - t)
    return best


def _first_states(B: int, gen: torch.Generator):
    """Canonical first states of the shipped training data's scale (a standing body with some motion)."""
    from slahmr.geometry import rotvec_to_rotmat
    from slahmr.priors.state import MotionState, canonicalize

    trans = torch.tensor([0.0, 0.0, 0.95]) + 0.02 * torch.randn(B, 3, generator=gen)
    root = rotvec_to_rotmat(torch.tensor([1.5708, 0.0, 0.0]) + 0.1 * torch.randn(B, 3, generator=gen))
    s = MotionState(
        trans=trans, trans_vel=0.3 * torch.randn(B, 3, generator=gen), root_orient=root, root_orient_vel=0.3 * torch.randn(B, 3, generator=gen),
        pose_body=rotvec_to_rotmat(0.2 * torch.randn(B, 21, 3, generator=gen)), joints=trans[:, None] + 0.4 * torch.randn(B, 22, 3, generator=gen),
        joints_vel=0.3 * torch.randn(B, 22, 3, generator=gen),
    )  # fmt: skip
    return canonicalize(s, exact=True)[0]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("stores", nargs="+")
    ap.add_argument("--out", required=True)
    ap.add_argument("--archs", default="256x4x3,512x4x3,128x4x3,256x2x2")
    ap.add_argument("--params", default="{}", help="steps.train_prior overrides (JSON) for every architecture")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--jobs", type=int, default=1, help="trainings at a time (one process each)")
    ap.add_argument("--retrain", action="store_true")
    ap.add_argument("--people", type=int, default=4)
    ap.add_argument("--frames", type=int, default=100)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    torch.set_num_threads(1)
    out = Path(args.out)
    archs = args.archs.split(",")
    params = json.loads(args.params)
    if args.retrain:
        for a in archs:
            (out / a / "training.json").unlink(missing_ok=True)
    pending = list(archs)
    running: dict[str, tuple[subprocess.Popen, float, float]] = {}
    while pending or running:
        while pending and len(running) < args.jobs:
            a = pending.pop(0)
            proc = train(args.stores, out / a, a, params, args.seed)
            if proc is not None:
                running[a] = (proc, time.time(), os.getloadavg()[0])
        for a, (proc, t0, load0) in list(running.items()):
            if proc.poll() is not None:
                if proc.returncode:
                    sys.exit(f"training {a} failed, see {out / a / 'train.log'}")
                print(f"{a}.train_wall_s={time.time() - t0:.0f} {a}.load_at_start={load0:.1f}", flush=True)
                del running[a]
        time.sleep(2)
    from slahmr.priors.humor import HumorModel, load_humor

    models = {}
    for a in archs:
        rec = json.loads((out / a / "training.json").read_text())
        m = rec["validation_metrics"]
        print(f"{a}.params={rec['parameters']} {a}.train_s={rec['seconds']['motion_prior']} {a}.selected_epoch={rec['selected']['epoch'] + 1} "
              f"{a}.load_start={rec['load_average']['start'][0]} {a}.load_end={rec['load_average']['end'][0]}")  # fmt: skip
        print(" ".join(f"{a}.{k}={v:.2f}" for k, v in m.items()))
        models[a] = load_humor(out / a / "motion_prior.pt")[0].requires_grad_(False)
    models["1024x4x3-official-random"] = HumorModel(exact_heading=True).eval().requires_grad_(False)
    load = os.getloadavg()[0]
    t = rollout_timing(models, args.people, args.frames, args.repeats)
    base = t["1024x4x3-official-random"]
    for k, v in t.items():
        print(f"{k}.rollout_fwd_bwd_s={v:.3f} {k}.speedup_vs_1024={base / v:.2f}")
    print(f"timing_load={load:.1f}")


if __name__ == "__main__":
    main()
