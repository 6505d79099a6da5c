"""BVH reading: slahmr's reader against bvhio and pybvh (correctness and speed), by hand.

    PYTHONPATH=src python bench/mocap_bvh.py [--extra-path DIR] [files...]

``--extra-path`` is a folder where bvhio / pybvh are installed (they are not project
dependencies: ``pip install --target DIR bvhio pybvh pyglm==2.8.2 spatial-transform==1.3.3``).
Prints ``name=value`` lines: read + forward-kinematics seconds for every frame of each file, the
ratio to slahmr's time, and the largest joint-position difference to slahmr's result (file units).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

SHARED = Path(os.environ.get("SLAHMR_SHARED", Path(__file__).resolve().parents[1].parent / "shared")) / "mocap"
DEFAULT = [
    SHARED / "cmu" / "01_01.bvh",
    SHARED / "cmu" / "131_01.bvh",
    SHARED / "bandai-namco-research-motiondataset/dataset/Bandai-Namco-Research-Motiondataset-1/data/dataset-1_dance-short_normal_001.bvh",
]


def ours(path):
    from slahmr.mocap.bvh import read_bvh

    return read_bvh(path).world()[1]


def with_bvhio(path):
    import bvhio

    root = bvhio.readAsHierarchy(str(path))
    n = len(root.Keyframes) if hasattr(root, "Keyframes") else None
    out = []
    frame = 0
    while n is None or frame < n:
        try:
            root.loadPose(frame)
        except (IndexError, ValueError):
            break
        out.append([list(j.PositionWorld) for j, _, _ in root.layout()])
        frame += 1
    return np.array(out)


def with_pybvh(path):
    import pybvh

    return pybvh.read_bvh_file(str(path)).joint_positions()


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("files", nargs="*", type=Path)
    ap.add_argument("--extra-path", help="site folder holding bvhio / pybvh")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--threads", type=int, default=1, help="torch threads for slahmr's forward kinematics")
    a = ap.parse_args()
    import torch

    torch.set_num_threads(a.threads)
    if a.extra_path:
        sys.path.insert(0, a.extra_path)
    files = a.files or DEFAULT
    for f in files:
        name = f.stem
        ref = None
        t_ref = None
        for label, fn in (("slahmr", ours), ("bvhio", with_bvhio), ("pybvh", with_pybvh)):
            try:
                fn(f)  # warm-up (imports)
                t0 = time.perf_counter()
                for _ in range(a.repeat):
                    P = fn(f)
                dt = (time.perf_counter() - t0) / a.repeat
            except ImportError:
                print(f"{name}.{label}=not_installed")
                continue
            except Exception as e:  # a reader that rejects the file is a result, not a crash
                print(f"{name}.{label}=error:{type(e).__name__}:{str(e)[:80].replace(' ', '_')}")
                continue
            if ref is None:
                ref, t_ref = P, dt
            print(f"{name}.{label}.frames={len(P)}")
            print(f"{name}.{label}.seconds={dt:.4f}")
            print(f"{name}.{label}.ratio_to_slahmr={dt / t_ref:.2f}")
            print(f"{name}.{label}.max_diff={np.abs(np.asarray(P)[: len(ref)] - ref[: len(P)]).max():.2e}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
