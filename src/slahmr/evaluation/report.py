"""The dataset report: tables and plots from all evaluated chunks (``slahmr report``).

Layout under ``out_dir`` (the results folder)::

    {dataset}/metrics_chunks.csv       one row per (sequence, chunk, phase)
    {dataset}/metrics.csv              per phase, unweighted mean over chunks + counts
    {dataset}/metrics.md               the same as the paper's Table 1, with caption and paper numbers
                                       (and a section of the stitched long sequences, if any)
    {dataset}/metrics_stitched.csv     one row per (stitched long sequence, phase), over all its frames
    {dataset}/plots/metrics.png        per-phase metric bars
    {dataset}/plots/alpha_error.png    histogram of |α/α_true − 1| over chunks
    {dataset}/plots/trajectories/{seq}.png   top-down trajectories per sequence
"""

from __future__ import annotations

import logging
import os
from collections.abc import Mapping, Sequence
from pathlib import Path

from ..failures import markdown_note
from .evaluate import ChunkEvaluation
from .plots import plot_alpha_histogram, plot_metric_bars, plot_trajectories
from .tables import STITCHED, aggregate, write_tables

log = logging.getLogger(__name__)


def write_report(
    evaluations: Sequence[ChunkEvaluation],
    out_dir: str | os.PathLike,
    *,
    paper: Mapping[str, Mapping[str, Mapping[str, float]]] | None = None,
    phases: Sequence[str] | None = None,
    plots: bool = True,
) -> dict[str, list[Path]]:
    """Write the tables (and plots) of every dataset found in ``evaluations`` (chunk evaluations,
    and the evaluations of stitched long sequences: chunk ``stitched``, a table of their own).

    Returns dataset -> written paths.
    """
    written = write_tables([r for ev in evaluations for r in ev.rows], out_dir, paper=paper, phases=phases)
    evaluations = [ev for ev in evaluations if ev.chunk != STITCHED]  # the plots: chunks
    rows = [r for ev in evaluations for r in ev.rows]
    for ds in written:  # the sequences of a failed run that are not in the tables (slahmr.failures)
        if note := markdown_note(Path(out_dir) / ds):
            with open(Path(out_dir) / ds / "metrics.md", "a") as f:
                f.write(note)
    if not plots:
        return written
    table = aggregate(rows, phases)
    for ds, paths in written.items():
        pdir = Path(out_dir) / ds / "plots"
        paths.append(plot_metric_bars(table[table["dataset"] == ds], pdir / "metrics.png"))
        paths.append(plot_alpha_histogram([r for r in rows if r["dataset"] == ds], pdir / "alpha_error.png"))
        by_seq: dict[str, list[ChunkEvaluation]] = {}
        for ev in evaluations:
            if ev.dataset == ds:
                by_seq.setdefault(ev.seq, []).append(ev)
        for seq, chunks in by_seq.items():
            paths.append(plot_trajectories(chunks, pdir / "trajectories" / f"{seq}.png"))
        log.info("%s: report with %d chunk evaluations in %s", ds, sum(map(len, by_seq.values())), pdir.parent)
    return written


# ---- CLI: slahmr report ---------------------------------------------------------------------


def add_arguments(p) -> None:
    p.add_argument("evaluations", nargs="+", help="evaluate artifacts (evaluate.h5), any number of datasets")
    p.add_argument("out", help="output results folder; writes <out>/<dataset>/metrics.md etc.")
    p.add_argument("--no-plots", action="store_true", help="tables only")


def run(args) -> int:
    evaluations = [ChunkEvaluation.load(p) for p in args.evaluations]
    written = write_report(evaluations, args.out, plots=not args.no_plots)
    for ds, paths in written.items():
        print(f"{ds}: {len(paths)} files in {Path(args.out) / ds} ({sum(1 for e in evaluations if e.dataset == ds)} chunk evaluations)")
    return 0
