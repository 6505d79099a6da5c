"""Body-model speed: the joints-only fast path vs full skinning, keypoints, SMPL-H and smplx.

Prints one ``name=value`` line per figure (times in ms, median of repeated forward+backward
passes of ``sum(output)`` w.r.t. pose, translation and shape). Default: 4 people x 100 frames
on 2 threads. The SMPL-H figures use a randomly generated model file with the official key
names and sizes (timing does not depend on the values); ``smplx`` is timed on the same file.

    PYTHONPATH=src python bench/body_models.py [--people 4] [--frames 100] [--threads 2]

On a machine shared with other jobs, set ``OMP_WAIT_POLICY=PASSIVE``: with the default policy
torch's two intra-op threads spin and the small operations of the fast path slow down 10-30x.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import torch

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests"))


def timed(fn, min_time: float = 1.0, min_runs: int = 5) -> float:
    """Median wall time of ``fn()`` in ms after one warm-up call."""
    fn()
    times, start = [], time.perf_counter()
    while len(times) < min_runs or time.perf_counter() - start < min_time:
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return 1e3 * statistics.median(times)


def cpu_time(fn, runs: int = 30) -> float:
    """Process CPU time of ``fn()`` in ms per call (all threads; robust to other jobs' load)."""
    fn()
    t = time.process_time()
    for _ in range(runs):
        fn()
    return 1e3 * (time.process_time() - t) / runs


def make_inputs(B: int, T: int, S: int, seed: int = 0):
    g = torch.Generator().manual_seed(seed)
    root = (0.3 * torch.randn(B, T, 3, generator=g)).requires_grad_()
    pose = (0.3 * torch.randn(B, T, 21, 3, generator=g)).requires_grad_()
    trans = torch.randn(B, T, 3, generator=g).requires_grad_()
    shape = (0.5 * torch.randn(B, 1, S, generator=g)).requires_grad_()
    return root, pose, trans, shape


def fwd_bwd(f, inputs):
    def run():
        out = f(*inputs)
        torch.autograd.grad(out.sum(), inputs, allow_unused=True)

    return run


def bench_backend(prefix: str, model, B: int, T: int, out: dict) -> None:
    x = make_inputs(B, T, model.num_shape)
    out[f"{prefix}fast_ms"] = timed(fwd_bwd(model.joints, x))
    out[f"{prefix}fast_cpu_ms"] = cpu_time(fwd_bwd(model.joints, x))
    out[f"{prefix}keypoints_ms"] = timed(fwd_bwd(lambda *a: model.keypoints(*a), x))
    out[f"{prefix}joints_keypoints_ms"] = timed(
        fwd_bwd(lambda *a: model.joints(*a).sum() + model.keypoints(*a).sum(), x)
    )
    out[f"{prefix}full_ms"] = timed(fwd_bwd(lambda *a: model(*a, keypoints=True, vertices=True).vertices, x), min_runs=3)
    with torch.no_grad():
        out[f"{prefix}full_forward_ms"] = timed(lambda: model(*x, keypoints=False, vertices=True), min_runs=3)
    out[f"{prefix}fast_speedup"] = out[f"{prefix}full_ms"] / out[f"{prefix}fast_ms"]


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--people", type=int, default=4)
    ap.add_argument("--frames", type=int, default=100)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--skip-smplh", action="store_true")
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    B, T = args.people, args.frames
    out: dict[str, float] = {"people": B, "frames": T, "threads": args.threads}
    # other processes on the machine inflate small-op latencies (OpenMP threads spin-wait):
    # report the load and the wait policy with the figures
    out["loadavg_1min"] = round(os.getloadavg()[0], 2)
    out["omp_wait_policy"] = os.environ.get("OMP_WAIT_POLICY", "default")

    from slahmr.body.anny_body import AnnyBody

    t = time.perf_counter()
    anny_model = AnnyBody()
    out["anny_load_s"] = time.perf_counter() - t
    bench_backend("", anny_model, B, T, out)

    if not args.skip_smplh:
        from slahmr.body.smpl_body import SMPLBody
        from smpl_files import random_model_arrays, smplx_model, write_smplh_npz

        with tempfile.TemporaryDirectory() as tmp:
            arrays = random_model_arrays("smplh", seed=0)
            path = write_smplh_npz(Path(tmp) / "model.npz", arrays)
            t = time.perf_counter()
            smplh = SMPLBody.from_files(path, "smplh")
            out["smplh_load_s"] = time.perf_counter() - t
            bench_backend("smplh_", smplh, B, T, out)
            try:
                ref = smplx_model("smplh", path, arrays, 16).float()
            except ImportError:
                ref = None
        if ref is not None:
            root, pose, trans, shape = make_inputs(B, T, 16)
            zeros = torch.zeros(B * T, 45)

            def run_smplx():
                o = ref(
                    betas=shape.expand(B, T, 16).reshape(-1, 16), global_orient=root.reshape(-1, 3),
                    body_pose=pose.reshape(-1, 63), transl=trans.reshape(-1, 3),
                    left_hand_pose=zeros, right_hand_pose=zeros,
                )
                torch.autograd.grad(o.joints[:, :22].sum(), (root, pose, trans, shape))

            out["smplx_ms"] = timed(run_smplx, min_runs=3)
            out["smplh_fast_vs_smplx"] = out["smplx_ms"] / out["smplh_fast_ms"]

    out["loadavg_1min_end"] = round(os.getloadavg()[0], 2)
    for k, v in out.items():
        print(f"{k}={v:.3f}" if isinstance(v, float) else f"{k}={v}")


if __name__ == "__main__":
    main()
