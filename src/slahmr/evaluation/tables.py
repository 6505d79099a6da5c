"""Result tables: per-chunk rows (CSV) and the per-dataset phase table (CSV + Markdown).

Rows are plain dicts (see :data:`COLUMNS`), one per (dataset, sequence, chunk, phase), as made
by :func:`slahmr.evaluation.evaluate.evaluate_chunk`. The dataset table averages each metric
**unweighted over chunks**, like the official evaluator (a 101-frame chunk weighs as much as a
200-frame one), skipping chunks where the metric is NaN (a failed phase, or no ground-truth
cameras); it also says how many chunks each mean covers and sums the counts.

The rows of a **stitched** long sequence (chunk :data:`STITCHED`: its windows joined, evaluated
over all its frames; docs/long_videos.md) are not chunks: they are left out of those means and
listed per sequence in ``metrics_stitched.csv`` and a section of ``metrics.md``.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import pandas as pd

from .joints import protocol_caption
from .phases import PAPER_PHASES

# column -> (unit, meaning). The order is the CSV column order.
COLUMNS: dict[str, tuple[str, str]] = {
    "dataset": ("", "dataset name"),
    "seq": ("", "sequence"),
    "chunk": ("", "chunk ('all', 'start-end', 'shot-k'; 'stitched': a long sequence's windows joined)"),
    "phase": ("", "phase (table row)"),
    "protocol": ("", "joint protocol (smpl22-eval14 | h36m14)"),
    "w_mpjpe_mm": ("mm", "W-MPJPE: similarity fitted on the first two evaluated frames, applied to all"),
    "wa_mpjpe_mm": ("mm", "WA-MPJPE: one similarity fitted on all evaluated frames"),
    "accel_mm": ("mm/frame²", "Acc, SLAHMR's definition: per frame, L2 over joints of the difference of acceleration magnitudes"),
    "pa_mpjpe_mm": ("mm", "PA-MPJPE: similarity per frame"),
    "accel_cons_mm": ("mm/frame²", "Acc at the triplets of three consecutive frames of one (track, person) pair only: without those that span a track boundary, a gap or an identity switch of the association"),
    "accel_ms2": ("m/s²", "standard acceleration error: mean per-joint |a_gt - a_pred| over consecutive-frame triplets"),
    "ate_m": ("m", "camera ATE (RMSE) after Sim(3) alignment of camera centres"),
    "ate_pct": ("%", "ATE as a percentage of the ground-truth camera path length"),
    "rre_deg": ("deg", "mean relative rotation error between consecutive frames"),
    "are_deg": ("deg", "mean absolute rotation error after the best world rotation"),
    "alpha": ("", "solved scale α (1 where the phase does not solve it)"),
    "alpha_true": ("", "true scale: Sim(3) scale from SfM camera centres to ground-truth centres"),
    "alpha_err_pct": ("%", "|α / α_true - 1|"),
    "wa_scale": ("", "scale s of the WA-MPJPE similarity gt ≈ s R pred + t (> 1: people too small / near; 1: metrically right)"),
    "height_err_cm": ("cm", "fitted rest-mesh stature minus the true stature, mean over the matched tracks"),
    "height_abs_err_cm": ("cm", "the same, absolute"),
    "n_frames": ("", "evaluated (track, frame) pairs"),
    "n_triplets": ("", "consecutive-frame triplets used by accel_ms2 and accel_cons_mm"),
    "pred_missing": ("", "matched person-frames where the phase has no prediction"),
    "gt_frames": ("", "valid ground-truth person-frames"),
    "gt_no_box": ("", "valid ground-truth person-frames without enough confident keypoints for a box"),
    "gt_unmatched": ("", "valid ground-truth person-frames without a matched track"),
    "matched": ("", "matched (track, person, frame) triples"),
    "pred_frames": ("", "predicted track-frames with a keypoint box"),
    "pred_unmatched": ("", "predicted track-frames matched to no person"),
    "fallbacks": ("", "fallbacks used (';'-separated)"),
    "failed": ("", "why the phase failed ('' if it did not)"),
    "flags": ("", "no_frames | few_frames | cam_degenerate (';'-separated)"),
    "ground": ("", "the phase's use of the scene's ground: found | oracle (benchmarks) | none (its objective uses one, there was none) | '' (does not apply)"),
}
METRICS = ("w_mpjpe_mm", "wa_mpjpe_mm", "accel_mm", "pa_mpjpe_mm", "accel_cons_mm", "accel_ms2", "ate_m", "ate_pct", "rre_deg", "are_deg", "alpha_err_pct",
           "wa_scale", "height_err_cm", "height_abs_err_cm")
COUNTS = ("n_frames", "n_triplets", "pred_missing", "gt_frames", "gt_no_box", "gt_unmatched", "matched", "pred_frames", "pred_unmatched")

STITCHED = "stitched"  # the chunk name of a stitched long sequence's evaluation (slahmr.stitch.evaluate)

# The paper's EgoBody numbers (SLAHMR, CVPR 2023, Table 1), mm; only the rows given to us.
PAPER_EGOBODY_TABLE1: dict[str, dict[str, float]] = {
    "PHALP+": {"w_mpjpe_mm": 387.8, "wa_mpjpe_mm": 204.9, "accel_mm": 307.6},
    "stage 3 (full system)": {"w_mpjpe_mm": 141.1, "wa_mpjpe_mm": 101.2, "accel_mm": 25.78},
}

# Markdown table: column -> header
_MD_COLUMNS = {
    "w_mpjpe_mm": "W-MPJPE",
    "wa_mpjpe_mm": "WA-MPJPE",
    "accel_mm": "Acc",
    "pa_mpjpe_mm": "PA-MPJPE",
    "accel_cons_mm": "Acc (consecutive)",
    "accel_ms2": "Acc (m/s²)",
    "ate_m": "ATE (m)",
    "ate_pct": "ATE (%)",
    "rre_deg": "RRE (°)",
    "are_deg": "ARE (°)",
    "alpha_err_pct": "α err (%)",
    "wa_scale": "WA scale",
    "height_err_cm": "height err (cm)",
    "height_abs_err_cm": "\\|height err\\| (cm)",
}


def rows_frame(rows: Iterable[Mapping[str, Any]]) -> pd.DataFrame:
    """Rows as a DataFrame in :data:`COLUMNS` order (extra keys kept at the end)."""
    df = pd.DataFrame(list(rows))
    if df.empty:
        return pd.DataFrame(columns=list(COLUMNS))
    for c in COLUMNS:
        if c not in df:
            df[c] = "" if c in ("fallbacks", "failed", "flags", "ground") else math.nan
    extra = [c for c in df.columns if c not in COLUMNS]
    return df[list(COLUMNS) + extra]


def phase_order(phases: Iterable[str], preferred: Sequence[str] = PAPER_PHASES) -> list[str]:
    """Phases in the paper's order first, then the others in order of appearance."""
    seen = list(dict.fromkeys(phases))
    return [p for p in preferred if p in seen] + [p for p in seen if p not in preferred]


def aggregate(rows: Iterable[Mapping[str, Any]], phases: Sequence[str] | None = None) -> pd.DataFrame:
    """Per-(dataset, phase) table: unweighted means over chunks, plus counts.

    Columns: dataset, phase, protocol, the :data:`METRICS` means, ``n_chunks`` (chunks with the
    phase), ``n_eval`` (chunks with a W-MPJPE value), ``n_failed``, ``n_fallback`` (chunks whose
    phase used a fallback), ``n_cam_degenerate`` and the :data:`COUNTS` summed over chunks.
    """
    df = rows_frame(rows)
    if df.empty:
        return pd.DataFrame(columns=["dataset", "phase", "protocol", *METRICS, "n_chunks", "n_eval", "n_failed", "n_fallback"])
    out = []
    for ds, d in df.groupby("dataset", sort=False):
        for ph in phase_order(d["phase"], phases or PAPER_PHASES):
            g = d[d["phase"] == ph]
            r: dict[str, Any] = {"dataset": ds, "phase": ph, "protocol": ";".join(sorted(set(g["protocol"])))}
            for m in METRICS:
                r[m] = pd.to_numeric(g[m], errors="coerce").mean()  # NaN-skipping, unweighted
            r["n_chunks"] = len(g)
            r["n_eval"] = int(pd.to_numeric(g["w_mpjpe_mm"], errors="coerce").notna().sum())
            r["n_failed"] = int((g["failed"].fillna("").astype(str) != "").sum())
            r["n_fallback"] = int((g["fallbacks"].fillna("").astype(str) != "").sum())
            r["n_cam_degenerate"] = int(g["flags"].fillna("").astype(str).str.contains("cam_degenerate").sum())
            status = g["ground"].fillna("").astype(str)
            r["n_no_ground"] = int((status == "none").sum())
            r["ground"] = ";".join(sorted(set(status) - {""}))
            for c in COUNTS:
                r[c] = int(pd.to_numeric(g[c], errors="coerce").fillna(0).sum())
            out.append(r)
    return pd.DataFrame(out)


def _fmt(v: Any, digits: int = 1) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "–"
    return f"{v:.{digits}f}"


_DIGITS = {"accel_ms2": 2, "ate_m": 3, "rre_deg": 2, "are_deg": 2, "alpha_err_pct": 1, "ate_pct": 1, "accel_mm": 2, "accel_cons_mm": 2, "wa_scale": 3}


def markdown_table(table: pd.DataFrame, dataset: str, paper: Mapping[str, Mapping[str, float]] | None = None) -> str:
    """The dataset's phase table in the shape of the paper's Table 1, with a caption.

    Args:
        table: :func:`aggregate` output (rows of other datasets are ignored).
        dataset: which dataset.
        paper: reference numbers per phase (e.g. :data:`PAPER_EGOBODY_TABLE1`) for a comparison
            block, with the full-system / first-phase ratio of ours and theirs.
    """
    t = table[table["dataset"] == dataset]
    protos = sorted({p for s in t["protocol"] for p in str(s).split(";") if p})
    n_chunks = int(t["n_chunks"].max()) if len(t) else 0
    lines = [f"# {dataset}: results by phase", ""]
    caption = [f"Means over {n_chunks} chunk(s), unweighted (each chunk counts once, as in the official evaluator)."]
    caption += [protocol_caption(p) for p in protos]
    caption.append(
        "W-MPJPE: one similarity (with scale) fitted on the first two evaluated frames (track-major order), applied to all; "
        "WA-MPJPE: one similarity over the chunk; PA-MPJPE: one per frame; all in mm. "
        "Acc: SLAHMR's acc_norm in mm/frame² (per frame, L2 over joints of the difference of acceleration magnitudes); "
        "Acc (consecutive): the same at the triplets of three consecutive frames of one (track, person) pair only (the official "
        "Acc also differences across track ends, gaps and identity switches of the association); "
        "Acc (m/s²): mean per-joint norm of the acceleration difference over consecutive frames. "
        "Camera columns (where ground-truth cameras exist): ATE after Sim(3) alignment of camera centres, "
        "RRE/ARE mean rotation errors, α err = |α/α_true − 1|. "
        "WA scale: the scale of the WA-MPJPE similarity (> 1: people too small and near). "
        "Height err: fitted rest-mesh stature − true stature, mean over tracks (where the ground truth has statures). "
        "No ground: chunks whose phase would use the scene's ground and had none (ran without it); "
        "'oracle' marks a benchmark's true floor given in place of the cameras step's."
    )
    lines += [" ".join(caption), ""]
    heads = ["Phase", *_MD_COLUMNS.values(), "chunks", "failed", "fallbacks", "no ground", "unmatched GT frames"]
    lines += ["| " + " | ".join(heads) + " |", "|" + "---|" * len(heads)]
    for _, r in t.iterrows():
        cells = [str(r["phase"])] + [_fmt(r[c], _DIGITS.get(c, 1)) for c in _MD_COLUMNS]
        cells += [f"{int(r['n_eval'])}/{int(r['n_chunks'])}", str(int(r["n_failed"])), str(int(r["n_fallback"]))]
        cells.append(str(int(r["n_no_ground"])) + (" (oracle)" if "oracle" in str(r["ground"]) else ""))
        cells.append(f"{int(r['gt_unmatched'])}/{int(r['gt_frames'])}")
        lines.append("| " + " | ".join(cells) + " |")
    if paper:
        lines += ["", *paper_comparison(t, paper)]
    return "\n".join(lines) + "\n"


def paper_comparison(table: pd.DataFrame, paper: Mapping[str, Mapping[str, float]]) -> list[str]:
    """Markdown lines comparing with reference numbers: the paper's values, and for both the
    ratio last-listed phase / first-listed phase (the relative gain the ablation shows)."""
    cols = ["w_mpjpe_mm", "wa_mpjpe_mm", "accel_mm"]
    names = list(paper)
    lines = [
        "Paper (SLAHMR, CVPR 2023, Table 1, EgoBody, H36M-14 joints) for comparison; absolute values are "
        "not comparable across datasets or joint protocols, the ratios show the relative gain.",
        "",
        "| Phase | W-MPJPE | WA-MPJPE | Acc | ours W-MPJPE | ours WA-MPJPE | ours Acc |",
        "|---|---|---|---|---|---|---|",
    ]
    ours = {r["phase"]: r for _, r in table.iterrows()}
    for n in names:
        o = ours.get(n)
        lines.append(
            f"| {n} | " + " | ".join(_fmt(paper[n].get(c), 2 if c == "accel_mm" else 1) for c in cols) + " | "
            + " | ".join(_fmt(o[c] if o is not None else None, 2 if c == "accel_mm" else 1) for c in cols) + " |"
        )
    if len(names) >= 2:
        a, b = names[0], names[-1]
        ratio = lambda x, y: (y / x) if x and y and not (math.isnan(x) or math.isnan(y)) else None  # noqa: E731
        theirs = [ratio(paper[a].get(c), paper[b].get(c)) for c in cols]
        mine = [ratio(ours[a][c], ours[b][c]) if a in ours and b in ours else None for c in cols]
        lines.append(
            f"| ratio {b} / {a} | " + " | ".join(_fmt(v, 3) for v in theirs) + " | " + " | ".join(_fmt(v, 3) for v in mine) + " |"
        )
    return lines


def split_stitched(rows: Iterable[Mapping[str, Any]]) -> tuple[list[Mapping[str, Any]], list[Mapping[str, Any]]]:
    """(chunk rows, stitched-sequence rows) of ``rows``."""
    rows = list(rows)
    return [r for r in rows if r.get("chunk") != STITCHED], [r for r in rows if r.get("chunk") == STITCHED]


def stitched_markdown(rows: Iterable[Mapping[str, Any]], dataset: str) -> str:
    """The section of ``metrics.md`` listing the stitched long sequences of ``dataset``: one row
    per (sequence, phase), the metrics over all the sequence's frames ("" when there are none)."""
    df = rows_frame(r for r in rows if r.get("dataset") == dataset and r.get("chunk") == STITCHED)
    if df.empty:
        return ""
    lines = ["", "## Stitched long sequences", "",
             "Each long sequence's windows joined into one world, scale and floor (docs/long_videos.md) and evaluated over all its "
             "frames with the metrics above (W-MPJPE's similarity on its first two evaluated frames, WA-MPJPE's over the whole "
             "sequence). Not in the means above, whose chunks are the windows.", ""]  # fmt: skip
    heads = ["Sequence", "Phase", *_MD_COLUMNS.values(), "frames", "unmatched GT frames"]
    lines += ["| " + " | ".join(heads) + " |", "|" + "---|" * len(heads)]
    for _, r in df.iterrows():
        cells = [str(r["seq"]), str(r["phase"])] + [_fmt(pd.to_numeric(r[c], errors="coerce"), _DIGITS.get(c, 1)) for c in _MD_COLUMNS]
        cells += [str(int(pd.to_numeric(r["n_frames"], errors="coerce") or 0)), f"{int(r['gt_unmatched'])}/{int(r['gt_frames'])}"]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def write_tables(
    rows: Iterable[Mapping[str, Any]],
    out_dir: str | os.PathLike,
    paper: Mapping[str, Mapping[str, Mapping[str, float]]] | None = None,
    phases: Sequence[str] | None = None,
) -> dict[str, list[Path]]:
    """Write ``{out_dir}/{dataset}/metrics_chunks.csv``, ``metrics.csv`` and ``metrics.md``, and
    ``metrics_stitched.csv`` where ``rows`` hold stitched long sequences (:func:`split_stitched`).

    Args:
        rows: per-chunk rows of any number of datasets.
        out_dir: the results folder.
        paper: dataset name -> reference numbers for :func:`markdown_table` (default: the
            paper's EgoBody numbers for every dataset, shown as a comparison block).
        phases: preferred phase order.
    Returns:
        dataset -> written paths.
    """
    rows, stitched = split_stitched(rows)
    df, sdf = rows_frame(rows), rows_frame(stitched)
    table = aggregate(df.to_dict("records"), phases)
    written: dict[str, list[Path]] = {}
    for ds in dict.fromkeys([*df["dataset"], *sdf["dataset"]]):
        d = Path(out_dir) / str(ds)
        d.mkdir(parents=True, exist_ok=True)
        paths = [d / "metrics_chunks.csv", d / "metrics.csv", d / "metrics.md"]
        ref = PAPER_EGOBODY_TABLE1 if paper is None else paper.get(ds)
        _atomic_text(paths[0], df[df["dataset"] == ds].to_csv(index=False))
        _atomic_text(paths[1], table[table["dataset"] == ds].to_csv(index=False))
        _atomic_text(paths[2], markdown_table(table, ds, ref) + stitched_markdown(stitched, ds))
        if (sdf["dataset"] == ds).any():
            paths.append(d / "metrics_stitched.csv")
            _atomic_text(paths[-1], sdf[sdf["dataset"] == ds].to_csv(index=False))
        written[str(ds)] = paths
    return written


def _atomic_text(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def read_chunk_rows(path: str | os.PathLike) -> list[dict[str, Any]]:
    """Read a ``metrics_chunks.csv`` back into rows (string columns stay strings)."""
    df = pd.read_csv(path, keep_default_na=False, na_values={c: ["", "nan", "NaN"] for c in METRICS + COUNTS + ("alpha", "alpha_true")})
    return df.to_dict("records")
