"""Accuracy beyond the demo: fresh synthetic sequences through the whole pipeline.

    python bench/accuracy.py --sequences 10 --seed 1 [--frames 100] [--truth skeleton|body] [--work /tmp/acc1]
        [--fit '{"objective": "official"}'] [--priors '{"motion": "prior/motion_prior.pt"}']
        [--ground cameras|oracle [--from-stage 2]] [--dry-run]

Draws ``--sequences`` new synthetic sequences (``slahmr.synth``) from ``--seed``: camera types
cycled through every built-in trajectory in a seeded order (walk, follow, pan, handheld_pan, orbit,
near_static, static), 1-4 people, clips, layout and sequence seeds drawn. The sequence seeds are
``100000 + 1000 * seed + i``, disjoint from the demo's (1, 2, 3). Nothing here is tuned: the
generator runs with its defaults (noise 1, the shipped clips). ``--truth`` picks the ground truth
(docs/synth.md): ``skeleton`` (default: the independent one, motion-capture skeletons, drawn statures,
landmarks and tracker from the skeleton) or ``body`` (people of the fits' body model, as before issue 19).

It then writes a configuration with one ``synth`` dataset ``accuracy<seed>`` (work and results
under ``--work``), runs ``snakemake --cores N --keep-going`` on it with the default steps (the
same settings as ``config.yaml``) and prints

* the drawn sequences,
* the phase table (``results/accuracy<seed>/metrics.md``: W-MPJPE, WA-MPJPE, Acc, PA-MPJPE per
  phase, camera and scale columns, fallbacks and failures),
* per-sequence W-MPJPE / WA-MPJPE of every phase and the camera / scale errors,
* the paper's relative gains (EgoBody, Table 1) next to ours,
* per phase, the scale of the WA-MPJPE similarity (``wa_scale``: > 1 = people too small / near) and
  the per-person stature error of the fitted bodies (table columns, ``slahmr.evaluation.body_size``),
* for the last phase the lines ``w_mpjpe_mm=``, ``wa_mpjpe_mm=``, ``acc=`` (the table's Acc),
  ``alpha_err_pct=`` (mean over the chunks with a solved scale), ``alpha_err_pct_worst=``,
  ``ate_pct=``, ``wa_scale=``,
* the wall time.

``--fit`` merges settings over ``steps.fit`` (e.g. ``{"objective": "official"}`` for the paper's
objective); ``--priors`` sets the ``priors`` section (``motion``, ``init_gmm``, ``pose``: paths of
files written by ``slahmr train-prior``, to compare a retrained prior with the shipped one on the
same sequences). Snakemake reruns only the steps whose settings changed. ``--ground oracle`` is a
**benchmark-only ORACLE**: the true floor mapped into each chunk's SfM world
(``bench/oracle_ground.py``) is given to the fits in place of the cameras step's ground; snakemake
runs the steps before stage ``--from-stage``, the stages from it on, the evaluation and the report
run in this process (``--cores`` chunks at a time), and every table says ``oracle``.

Record the figures in docs/benchmarks.md.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
import yaml

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "src"))

from slahmr.synth.spec import SequenceSpec  # noqa: E402

CAMERAS = ("walk", "follow", "pan", "handheld_pan", "orbit", "near_static", "static")
# EgoBody, Table 1 of the paper: W-MPJPE / WA-MPJPE / Acc (mm)
PAPER = {"PHALP+": (387.8, 204.9, 307.6), "full system": (141.1, 101.2, 25.78)}


def draw_specs(n: int, seed: int, frames: int, truth: str = "body") -> list[SequenceSpec]:
    """``n`` sequence specs drawn from ``seed`` (every camera type before any repeats); ``truth``
    does not change the draws."""
    rng = np.random.default_rng(seed)
    order = list(rng.permutation(CAMERAS))
    specs = []
    for i in range(n):
        cam = str(order[i % len(order)])
        people = int(rng.integers(1, 5))
        layout = str(rng.choice(["cross", "random"]))
        specs.append(SequenceSpec(name=f"s{i:02d}_{cam}_{people}p", frames=frames, people=people, camera=cam,
                                  layout=layout, seed=100000 + 1000 * seed + i, truth=truth))
    return specs


def write_config(specs: list[SequenceSpec], work: Path, dataset: str, fit: dict | None = None, priors: dict | None = None) -> Path:
    cfg = {
        "work_dir": str(work / "work"),
        "results_dir": str(work / "results"),
        "datasets": [{"name": dataset, "type": "synth", "root": str(work / "synth"),
                      "options": {"preset": "none", "specs": [s.to_dict() for s in specs]}}],
    }
    if fit:
        cfg["steps"] = {"fit": fit}
    if priors:
        cfg["priors"] = priors
    path = work / "config.yaml"
    path.write_text(yaml.safe_dump(cfg, sort_keys=False))
    return path


def per_sequence(chunks_csv: Path) -> pd.DataFrame:
    df = pd.read_csv(chunks_csv)
    cols = [c for c in ("w_mpjpe_mm", "wa_mpjpe_mm", "accel_mm") if c in df]
    wide = df.pivot_table(index="seq", columns="phase", values=cols, aggfunc="mean")
    wide.columns = [f"{p}:{m.replace('_mm', '')}" for m, p in wide.columns]
    last = df[df["phase"] == df["phase"].iloc[-1]].set_index("seq")  # the last phase's camera / scale errors
    cam = last[[c for c in ("ate_pct", "rre_deg", "alpha", "alpha_true", "alpha_err_pct") if c in last]]
    return wide.join(cam).round(2)


def add_statures(synth_root: Path) -> list[str]:
    """Work folders generated before ``gt.npz`` carried ``statures``: add them from each
    sequence's ``meta.json`` (the drawn statures; body truth: the rest mesh of each person's
    shape), so the evaluation reports height errors. Returns the sequences changed."""
    from slahmr.datasets.ground_truth import read_gt_npz, write_gt_npz
    from slahmr.evaluation.body_size import rest_stature

    changed, body = [], None
    for gt_path in sorted(synth_root.glob("*/gt.npz")):
        gt = read_gt_npz(gt_path)
        if gt.statures is not None:
            continue
        people = {p["name"]: p for p in json.loads(json.loads((gt_path.parent / "meta.json").read_text())["description"])["people"]}
        if any("stature_m" not in p for p in people.values()) and body is None:
            from slahmr.body import load_body_model
            from slahmr.config import section_params

            body = load_body_model(section_params("body", {}))
        h = [float(p["stature_m"]) if "stature_m" in p else float(rest_stature(body, p["shape"])) for p in (people[i] for i in gt.person_ids)]
        write_gt_npz(gt_path, replace(gt, statures=np.array(h)))
        changed.append(gt_path.parent.name)
    return changed


def _fit_chunk(job: tuple) -> str:
    """Worker of :func:`oracle_fits`: the stages ``stages`` of one chunk with its oracle ground."""
    from oracle_ground import oracle_ground

    from slahmr.optim.fit import load_models, load_motion_models, run_fit

    seq_dir, chunk_dir, synth_dir, stages, fit, priors, seed = job
    global _MODELS
    if "_MODELS" not in globals():
        import torch

        from slahmr.config import step_params

        dtype = getattr(torch, step_params("fit", fit)["dtype"])
        _MODELS = (*load_models(None, priors, dtype), *load_motion_models(priors, dtype)[:2])
    ground = oracle_ground(chunk_dir, synth_dir)
    f = {k: seq_dir / f"{k}.h5" for k in ("frames", "tracks", "keypoints")}
    for st in stages:
        run_fit(st, f["frames"], f["tracks"], f["keypoints"], chunk_dir / "cameras.h5", chunk_dir / f"stage{st}.h5",
                init=chunk_dir / f"stage{st - 1}.h5" if st > 1 else None, params=fit, seed=seed,
                models=_MODELS[:2] if st < 3 else _MODELS, ground=ground)
    return f"{chunk_dir}: ORACLE ground {'none' if ground is None else f'n={tuple(round(x, 4) for x in ground.normal)} d={ground.offset:.4f}'}"


def oracle_fits(work: Path, cfg_path: Path, from_stage: int, cores: int, last_stage: int = 3) -> None:
    """Stages ``from_stage``..``last_stage`` of every chunk with the ORACLE ground (in this process,
    ``cores`` chunks at a time; later stages' artifacts are removed), then the evaluation and the
    report (``results/<dataset>/metrics.md``)."""
    from multiprocessing import get_context

    from slahmr.evaluation.evaluate import ChunkEvaluation
    from slahmr.evaluation.report import write_report
    from slahmr.evaluation.run import evaluate_files

    cfg = yaml.safe_load(cfg_path.read_text())
    ds = cfg["datasets"][0]
    fit = cfg.get("steps", {}).get("fit", {})
    base = work / "work" / ds["name"]
    chunks = sorted(p.parent for p in base.glob("*/*/cameras.h5"))
    for c in chunks:
        for k in range(from_stage, 4):
            (c / f"stage{k}.h5").unlink(missing_ok=True)
    jobs = [(c.parent, c, Path(ds["root"]) / c.parent.name, list(range(from_stage, last_stage + 1)), fit, cfg.get("priors"), int(cfg.get("seed", 0))) for c in chunks]
    with get_context("spawn").Pool(max(1, cores)) as pool:
        for msg in pool.imap_unordered(_fit_chunk, jobs):
            print(msg, flush=True)
    evs = []
    for c in chunks:
        stages = {f"stage{k}": c / f"stage{k}.h5" for k in (1, 2, 3) if (c / f"stage{k}.h5").is_file()}
        evaluate_files(dataset_spec=ds, seq=c.parent.name, chunk=c.name, frames=c.parent / "frames.h5",
                       keypoints=c.parent / "keypoints.h5", stages=stages, out=c / "evaluate.h5")
        evs.append(ChunkEvaluation.load(c / "evaluate.h5"))
    write_report(evs, work / "results", plots=False)


def last_phase_lines(table: pd.DataFrame, chunks: pd.DataFrame) -> list[str]:
    """The summary lines of the last phase (module docstring)."""
    last = table.index[-1]
    r = table.loc[last]
    err = pd.to_numeric(chunks[chunks["phase"] == last]["alpha_err_pct"], errors="coerce").dropna()
    worst = float(err.max()) if len(err) else float("nan")
    return [f"w_mpjpe_mm={r['w_mpjpe_mm']:.1f}", f"wa_mpjpe_mm={r['wa_mpjpe_mm']:.1f}", f"acc={r['accel_mm']:.2f}",
            f"alpha_err_pct={r['alpha_err_pct']:.1f}", f"alpha_err_pct_worst={worst:.1f}", f"ate_pct={r['ate_pct']:.2f}",
            f"wa_scale={r.get('wa_scale', float('nan')):.3f}"]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sequences", type=int, default=10)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--frames", type=int, default=100)
    ap.add_argument("--work", default=None, help="folder for everything (default /tmp/slahmr-accuracy-<seed>)")
    ap.add_argument("--cores", type=int, default=2)
    ap.add_argument("--truth", choices=("body", "skeleton"), default="skeleton",
                    help="ground truth of the sequences (docs/synth.md): skeleton (default: independent of the fits' body model) or body (the fits' own model, the figures before issue 19)")
    ap.add_argument("--fit", default=None, help="JSON merged over steps.fit (e.g. '{\"objective\": \"official\"}')")
    ap.add_argument("--priors", default=None, help="JSON for the priors section (e.g. '{\"motion\": \"/tmp/p/motion_prior.pt\"}', docs/priors.md)")
    ap.add_argument("--ground", choices=("cameras", "oracle"), default="cameras",
                    help="cameras: the cameras step's ground (the pipeline); oracle: the true floor (benchmark only)")
    ap.add_argument("--from-stage", type=int, choices=(1, 2, 3), default=2, help="--ground oracle: the first stage run with it")
    ap.add_argument("--last-stage", type=int, choices=(1, 2, 3), default=3, help="--ground oracle: the last stage run (tuning stage 2)")
    ap.add_argument("--dry-run", action="store_true", help="print the sequences and the plan only")
    args = ap.parse_args()

    work = Path(args.work or f"/tmp/slahmr-accuracy-{args.seed}").resolve()
    work.mkdir(parents=True, exist_ok=True)
    dataset = f"accuracy{args.seed}"
    specs = draw_specs(args.sequences, args.seed, args.frames, args.truth)
    for s in specs:
        print(f"seq={s.name} camera={s.camera} people={s.people} layout={s.layout} frames={s.frames} seed={s.seed} truth={s.truth}")
    cfg = write_config(specs, work, dataset, json.loads(args.fit) if args.fit else None, json.loads(args.priors) if args.priors else None)
    cmd = [sys.executable, "-m", "snakemake", "--cores", str(args.cores), "--keep-going", "--rerun-incomplete",
           "--configfile", str(cfg)] + (["-n"] if args.dry_run else [])
    if args.ground == "oracle":
        cmd += ["--until", f"stage{args.from_stage - 1}"] if args.from_stage > 1 else ["--until", "cameras", "keypoints"]
        print("ground=ORACLE (the true floor in SfM units, benchmark only; not the cameras step's ground)")
    t0 = time.perf_counter()
    if (work / "synth").is_dir() and not args.dry_run:
        fixed = add_statures(work / "synth")
        if fixed:
            print(f"gt.npz statures added from meta.json: {' '.join(fixed)}")
    rc = subprocess.run(cmd, cwd=REPO).returncode
    if args.ground == "oracle" and not args.dry_run:
        oracle_fits(work, cfg, args.from_stage, args.cores, args.last_stage)
    wall = time.perf_counter() - t0
    if args.dry_run:
        return rc
    res = work / "results" / dataset
    md, chunks = res / "metrics.md", res / "metrics_chunks.csv"
    if not md.is_file():
        print(f"no report ({md}); snakemake exit {rc}; logs in {work / 'work' / 'logs' / dataset}", file=sys.stderr)
        return 1
    print("\n" + md.read_text())
    if chunks.is_file():
        print(per_sequence(chunks).to_string())
        table = pd.read_csv(res / "metrics.csv").set_index("phase")
        first, last = table.index[0], table.index[-1]
        ours = [table.loc[last, c] / table.loc[first, c] for c in ("w_mpjpe_mm", "wa_mpjpe_mm", "accel_mm")]
        paper = [b / a for a, b in zip(*PAPER.values())]
        print(f"\nratio {last} / {first} (W-MPJPE, WA-MPJPE, Acc): ours "
              + " / ".join(f"{r:.2f}" for r in ours) + "; paper (EgoBody) " + " / ".join(f"{r:.2f}" for r in paper))
        print("\nbody size per phase (means over chunks; wa_scale > 1: people too small / near; "
              "height error = fitted rest-mesh stature - true stature):")
        print(table[[c for c in ("wa_scale", "height_err_cm", "height_abs_err_cm") if c in table]].round(3).to_string())
        print(pd.read_csv(chunks).pivot_table(index="seq", columns="phase", values="wa_scale", sort=False).round(3).to_string())
        print("\n".join(last_phase_lines(table, pd.read_csv(chunks))) + ("\nground=ORACLE" if args.ground == "oracle" else ""))
    print(f"wall_s={wall:.0f} snakemake_exit={rc} sequences={len(specs)} work={work}")
    return rc


if __name__ == "__main__":
    sys.exit(main())
