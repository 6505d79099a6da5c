"""Long videos: one synthetic sequence at 100, 300 and 1,000 frames through the pipeline, windows on.

    nice -n 10 python bench/long_video.py [--frames 100 300 1000] [--work /tmp/slahmr-long] [--cores 2] [--fast]

Writes a config with one ``synth`` dataset holding the same spec (1 person, ``walk`` camera,
seed 1) at each length, ``windows: {size: 300, overlap: 50}`` (the defaults), and runs
``snakemake --cores N`` per length, in order, to the last stage of every chunk, its evaluation
and, for a windowed sequence, ``stitch.h5`` (exports and the report are left out: their cost
does not depend on the windows). ``--fast`` sets ``steps.fit.stage3.mode: fast``.

Prints one row per length: chunks, wall time of the run, the summed job seconds and per 100
frames (Snakemake's benchmark files: ``s``; ``cpu_time`` likewise), the largest ``max_rss`` of any
pipeline job (and of which step; the generator is left out), and for windowed runs the stitch's
figures (per-window α, scale spread, alignment RMS, floor offsets, which windows had people and
where their scale came from: ``window_people``, ``window_scale_from``, ``anchor``) and the
W-MPJPE of the stitched sequence against the ground truth beside the per-window evaluations
(:func:`slahmr.stitch.evaluate.evaluate_stitched`). Writes ``results.json`` under ``--work``.
"""

from __future__ import annotations

import argparse
import csv
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import yaml

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "src"))

from slahmr.pipeline import Plan

SPEC = {"people": 1, "camera": "walk", "seed": 1}


def config(work: Path, frames: list[int], fast: bool, size: int = 300, overlap: int = 50) -> dict:
    specs = [{"name": f"walk{n}", "frames": n, **SPEC} for n in frames]
    cfg = {
        "work_dir": str(work / "work"),
        "results_dir": str(work / "results"),
        "datasets": [{"name": "long", "type": "synth", "root": str(work / "work" / "synth" / "long"),
                      "options": {"preset": "none", "specs": specs}}],
        "windows": {"size": size, "overlap": overlap},
    }
    if fast:
        cfg["steps"] = {"fit": {"stage3": {"mode": "fast"}}}
    return cfg


def benchmarks(bench_dir: Path) -> list[dict]:
    """Every Snakemake benchmark file under ``bench_dir``: step, chunk, s, max_rss (MB)."""
    rows = []
    for p in sorted(bench_dir.rglob("*.tsv")):
        with p.open() as f:
            r = next(csv.DictReader(f, delimiter="\t"))
        rel = p.relative_to(bench_dir).parts
        num = lambda k, r=r: float(r[k]) if r.get(k) not in (None, "", "NA", "-") else float("nan")
        rows.append({"step": p.stem, "chunk": rel[0] if len(rel) == 2 else "", "s": num("s"), "max_rss_mb": num("max_rss"),
                     "cpu_time_s": num("cpu_time"), "mean_load": num("mean_load")})  # fmt: skip
    return rows


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--frames", type=int, nargs="+", default=[100, 300, 1000])
    ap.add_argument("--work", type=Path, default=Path("/tmp/slahmr-long"))
    ap.add_argument("--cores", type=int, default=2)
    ap.add_argument("--fast", action="store_true", help="stage 3 in fast mode")
    ap.add_argument("--size", type=int, default=300, help="windows.size (default 300)")
    ap.add_argument("--overlap", type=int, default=50, help="windows.overlap (default 50)")
    ap.add_argument("--collect", action="store_true", help="run nothing: re-read the benchmark files and the stitch of earlier runs "
                    "(the wall time of the earlier row is kept)")
    args = ap.parse_args()
    args.work.mkdir(parents=True, exist_ok=True)
    cfg = config(args.work.resolve(), args.frames, args.fast, args.size, args.overlap)
    cfg_path = args.work / "config.yaml"
    if not args.collect:
        cfg_path.write_text(yaml.safe_dump(cfg, sort_keys=False))
    plan = Plan(cfg)
    out_json = args.work / "results.json"  # rows of earlier runs into the same --work are kept (other lengths)
    results_before = json.loads(out_json.read_text()) if out_json.is_file() else []
    results = [r for r in results_before if r["frames"] not in args.frames]
    for n in args.frames:
        seq = f"walk{n}"
        chunks = plan.chunks("long", seq)
        targets = [plan.artifact("evaluate", "long", seq, c) for c in chunks]
        if plan.is_windowed("long", seq):
            targets.append(plan.stitch_target("long", seq))
        before = {x["frames"]: x for x in results_before}
        t0 = time.time()
        if args.collect:
            r = subprocess.CompletedProcess([], before.get(n, {}).get("rc", 0), "", "")
        else:
            r = subprocess.run([sys.executable, "-m", "snakemake", *targets, "--cores", str(args.cores), "--configfile", str(cfg_path)],
                               cwd=REPO, capture_output=True, text=True, check=False)  # fmt: skip
            (args.work / f"snakemake_{seq}.log").write_text(r.stdout + r.stderr)
        wall = before.get(n, {}).get("wall_s", float("nan")) if args.collect else time.time() - t0
        rows = benchmarks(Path(cfg["work_dir"]) / "benchmarks" / "long" / seq)
        total = sum(x["s"] for x in rows if x["step"] != "synth")  # job seconds of the pipeline's steps
        jobs = [x for x in rows if x["step"] != "synth"]  # the generator is not part of the pipeline
        peak = max(jobs, key=lambda x: x["max_rss_mb"]) if jobs else {"max_rss_mb": float("nan"), "step": "", "chunk": ""}
        per_step: dict[str, float] = {}
        for x in rows:
            per_step[x["step"]] = per_step.get(x["step"], 0.0) + x["s"]
        res = {"frames": n, "chunks": chunks, "rc": r.returncode, "wall_s": round(wall, 1), "job_s": round(total, 1),
               "job_s_per_100": round(100 * total / n, 1), "cpu_s": round(sum(x["cpu_time_s"] for x in jobs), 1),
               "cpu_s_per_100": round(100 * sum(x["cpu_time_s"] for x in jobs) / n, 1), "peak_rss_mb": peak["max_rss_mb"],
               "peak_job": f"{peak['step']} {peak['chunk']}".strip(), "step_s": {k: round(v, 1) for k, v in per_step.items()},
               "chunk_s": {c: round(sum(x["s"] for x in rows if x["chunk"] == c), 1) for c in chunks},
               "mean_load": round(float(np.nanmean([x["mean_load"] for x in jobs])), 1) if jobs else float("nan"),
               "jobs": rows}  # fmt: skip
        if r.returncode == 0 and plan.is_windowed("long", seq):
            res["stitch"] = stitch_summary(plan, seq)
        results.append(res)
        out_json.write_text(json.dumps(results, indent=1))
        print(json.dumps({k: v for k, v in res.items() if k != "jobs"}), flush=True)
        if r.returncode != 0:
            print(r.stderr[-3000:], file=sys.stderr)
    return 0 if all(x["rc"] == 0 for x in results) else 1


def stitch_summary(plan: Plan, seq: str) -> dict:
    """The stitch of the run (stitch.h5: the workflow's align setting), then both cues side by
    side: each written to ``stitch_<align>.h5`` beside it and evaluated over the whole sequence."""
    from slahmr import artifacts
    from slahmr.stitch import ALIGN
    from slahmr.stitch.evaluate import evaluate_stitched
    from slahmr.stitch.step import stitch_files

    scalars = lambda row: {k: v for k, v in row.items() if isinstance(v, (int, float, str))}
    frames, kps = plan.artifact("frames", "long", seq), plan.artifact("keypoints", "long", seq)
    out = {"window_metrics": {c: scalars(artifacts.read(plan.artifact("evaluate", "long", seq, c), "evaluate").attrs["rows"][-1])
                              for c in plan.chunks("long", seq)}}  # the last stage's row of each window's evaluate.h5
    for align in ALIGN:
        path = Path(plan.stitch_target("long", seq)).with_name(f"stitch_{align}.h5")
        t0 = time.time()
        a = stitch_files(list(plan.stitch_windows("long", seq).items()), frames, path, align=align)
        r = {"stitch_s": round(time.time() - t0, 1)}
        r.update({k: [round(float(v), 4) for v in a[k]] for k in (
            "window_alpha", "window_scale", "window_scale_joints", "window_scale_cameras", "align_rms_m", "camera_rms_m",
            "floor_offset_m", "floor_angle_deg")})  # fmt: skip
        r.update({k: a.attrs[k] for k in ("scale_spread", "alpha_spread", "floor_offset_spread_m", "anchor")})
        r.update(window_people=[int(v) for v in a["window_people"]], window_scale_from=[str(v) for v in a["window_scale_from"]])
        ev = evaluate_stitched(path, frames, kps, dataset_spec=plan.adapter("long").spec, seq=seq)
        r["metrics"] = scalars(ev.rows[-1])
        out[align] = r
    return out


if __name__ == "__main__":
    sys.exit(main())
