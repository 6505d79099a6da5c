"""Import every BVH clip of ../shared/mocap with the anny body model: errors and timing, by hand.

    PYTHONPATH=src python bench/mocap_import.py [--out DIR] [--markdown table.md] [--params JSON]

One clip store per source set (as `snakemake mocap_all` writes them). Prints ``name=value`` lines:
per clip ``<set>.<clip>.mean_err_mm / max_err_mm / spine_err_mm / frames / seconds``, per set
the totals, and the frame-to-frame change of the local rotations (flips show as large steps).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np
import torch

SHARED = Path(os.environ.get("SLAHMR_SHARED", Path(__file__).resolve().parents[1].parent / "shared")) / "mocap"
SETS = {"cmu": SHARED / "cmu", "bandai-namco": SHARED / "bandai-namco-research-motiondataset"}


def main() -> int:
    from slahmr.config import parse_params_arg
    from slahmr.geometry import angle_between, rotvec_to_rotmat
    from slahmr.mocap.cli import load_body_model
    from slahmr.mocap.importer import import_to_store

    ap = argparse.ArgumentParser()
    ap.add_argument("--out", type=Path, default=Path("/tmp/slahmr-mocap-bench"))
    ap.add_argument("--markdown", type=Path, help="write the per-clip table (Markdown rows) here")
    ap.add_argument("--params", help="steps.mocap overrides (JSON)")
    a = ap.parse_args()
    torch.set_num_threads(1)
    t0 = time.perf_counter()
    model = load_body_model({"backend": "anny"})
    print(f"model_load_seconds={time.perf_counter() - t0:.2f}")
    rows = []
    for name, src in SETS.items():
        t0 = time.perf_counter()
        recs = import_to_store([src], a.out / f"{name}.h5", model, parse_params_arg(a.params), body={"backend": "anny"})
        dt = time.perf_counter() - t0
        steps = []
        for r in recs:
            s = r.result.stats
            for k in ("mean_err_mm", "max_err_mm", "spine_err_mm"):
                print(f"{name}.{r.name}.{k}={s[k]:.1f}")
            print(f"{name}.{r.name}.frames={len(r.result.trans)}")
            print(f"{name}.{r.name}.seconds={r.seconds:.2f}")
            R = rotvec_to_rotmat(torch.from_numpy(r.result.pose_body))
            steps.append(np.degrees(angle_between(R[1:], R[:-1]).numpy()).ravel())
            rows.append((name, r, float(np.percentile(steps[-1], 99))))
        st = np.concatenate(steps)
        means = np.array([r.result.stats["mean_err_mm"] for r in recs])
        frames = sum(len(r.result.trans) for r in recs)
        print(f"{name}.clips={len(recs)}")
        print(f"{name}.frames={frames}")
        print(f"{name}.seconds={dt:.1f}")
        print(f"{name}.frames_per_second={frames / dt:.0f}")
        print(f"{name}.mean_err_mm.mean={means.mean():.1f}")
        print(f"{name}.mean_err_mm.min={means.min():.1f}")
        print(f"{name}.mean_err_mm.max={means.max():.1f}")
        print(f"{name}.max_err_mm.max={max(r.result.stats['max_err_mm'] for r in recs):.1f}")
        print(f"{name}.rot_step_deg.p99={np.percentile(st, 99):.1f}")
        print(f"{name}.rot_steps_over_60deg={(st > 60).sum()}_of_{st.size}")
    if a.markdown:
        lines = ["| set | clip | frames | mean_err_mm | max_err_mm | spine_err_mm | rot step p99 (deg/frame) |", "|---|---|---|---|---|---|---|"]
        for name, r, p99 in rows:
            s = r.result.stats
            lines.append(f"| {name} | {r.name} | {len(r.result.trans)} | {s['mean_err_mm']:.1f} | {s['max_err_mm']:.1f} | {s['spine_err_mm']:.1f} | {p99:.0f} |")
        a.markdown.write_text("\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
