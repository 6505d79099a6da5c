"""Load: a dataset of many short sequences, some of them broken, through the whole default run.

    python bench/load.py [--sequences 20] [--work /tmp/slahmr-load] [--cores 2] [--frames 30]

Generates ``--sequences`` short synthetic sequences (``slahmr.synth``, one person each, 160x120)
into a ``generic`` dataset, breaks three of them at three different steps:

* ``s05``: one frame JPEG cut to a third (the frames step fails: the image does not decode);
* ``s11``: one track file puts the person behind the camera (the tracks step fails: cam_trans z < 0);
* ``s17``: ``gt.npz`` truncated (the evaluate step fails: the ground truth does not load);

then runs a plain ``snakemake --cores N`` (the default profile keeps going) and checks that

* every other sequence finishes (its last-stage export exists),
* ``results/load/failures.csv`` lists exactly the three (sequence, step, error, log path),
* the report builds from the good ones (``metrics.md``, naming the failed ones).

Prints the checks, the failures table and the wall time; exits 1 if a check fails. Record the
figures in the issue / docs.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import yaml

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "src"))

from slahmr.failures import read_csv  # noqa: E402
from slahmr.synth.demo import generate  # noqa: E402
from slahmr.synth.spec import SequenceSpec  # noqa: E402

BROKEN = {"s05": "frames", "s11": "tracks", "s17": "evaluate"}
CAMERAS = ("walk", "pan", "handheld_pan", "orbit", "near_static", "static")


def build(root: Path, n: int, frames: int) -> None:
    for i in range(n):
        name = f"s{i:02d}"
        if not (root / name / "gt.npz").is_file():
            spec = SequenceSpec(name, frames=frames, people=1, camera=CAMERAS[i % len(CAMERAS)], width=160, height=120,
                                seed=2000 + i, clips=("dataset-2_walk_normal_006",))
            generate(spec, root / name, overwrite=True)
    jpg = sorted((root / "s05" / "frames").glob("*.jpg"))[3]
    jpg.write_bytes(jpg.read_bytes()[: jpg.stat().st_size // 3])
    smpl = sorted((root / "s11" / "track_preds").rglob("*_smpl.json"))[4]
    d = json.loads(smpl.read_text())
    d["cam_trans"] = [0.1, 0.2, -1.5]
    smpl.write_text(json.dumps(d))
    gt = root / "s17" / "gt.npz"
    gt.write_bytes(gt.read_bytes()[:200])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sequences", type=int, default=20)
    ap.add_argument("--frames", type=int, default=30)
    ap.add_argument("--work", type=Path, default=Path("/tmp/slahmr-load"))
    ap.add_argument("--cores", type=int, default=2)
    args = ap.parse_args()
    root = args.work / "data"
    t0 = time.perf_counter()
    build(root, args.sequences, args.frames)
    t_gen = time.perf_counter() - t0
    cfg = args.work / "config.yaml"
    cfg.write_text(yaml.safe_dump({"work_dir": str(args.work / "work"), "results_dir": str(args.work / "results"),
                                   "datasets": [{"name": "load", "type": "generic", "root": str(root),
                                                 # short sequences: fit tracks with more than 10 detections
                                                 "steps": {"tracks": {"min_length": 5}, "fit": {"min_track_frames": 10}}}]}))
    t1 = time.perf_counter()
    run = subprocess.run([sys.executable, "-m", "snakemake", "--cores", str(args.cores), "--configfile", str(cfg)],
                         cwd=REPO, capture_output=True, text=True)
    t_run = time.perf_counter() - t1
    (args.work / "snakemake.log").write_text(run.stdout + run.stderr)
    res = args.work / "results" / "load"
    done = sorted(p.parents[1].name for p in res.glob("*/*/world_results_stage3.npz"))
    failures = read_csv(res / "failures.csv") if (res / "failures.csv").is_file() else []
    md = res / "metrics.md"
    checks = {
        "snakemake exits non-zero (some jobs failed)": run.returncode != 0,
        f"{args.sequences - len(BROKEN)} sequences exported": len(done) == args.sequences - len(BROKEN) and not set(done) & set(BROKEN),
        "failures.csv lists the 3 broken ones at their steps": {f.sequence: f.step for f in failures} == BROKEN,
        "every failure has an error and an existing log": all(f.error and Path(f.log).is_file() for f in failures),
        "the report builds and names the failed ones": md.is_file() and all(s in md.read_text() for s in BROKEN),
        "metrics_chunks.csv has the evaluated sequences": (res / "metrics_chunks.csv").is_file()
        and len({ln.split(",")[1] for ln in (res / "metrics_chunks.csv").read_text().splitlines()[1:]}) == args.sequences - len(BROKEN),
    }
    print(f"{args.sequences} sequences x {args.frames} frames, {len(BROKEN)} broken; generation {t_gen:.0f} s, "
          f"snakemake --cores {args.cores}: {t_run:.0f} s (rc {run.returncode})")
    for f in failures:
        print(f"  failed: {f.sequence} {f.chunk or '-'} {f.step}: {f.error[:160]}  [{f.log}]")
    for what, ok in checks.items():
        print(f"  [{'ok' if ok else 'FAIL'}] {what}")
    return 0 if all(checks.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
