"""Plots of the evaluation (matplotlib, Agg backend, PNG): top-down trajectories per sequence,
per-phase metric bars, and the histogram of the scale error.

Every function takes plain data (:class:`~slahmr.evaluation.evaluate.ChunkEvaluation` objects or
the :func:`~slahmr.evaluation.tables.aggregate` table) and writes one PNG atomically.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from .evaluate import ChunkEvaluation  # noqa: E402
from .tables import phase_order  # noqa: E402
from .topdown import ground_basis  # noqa: E402

DPI = 100


def _save(fig, path: str | os.PathLike) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.tmp.png")
    fig.savefig(tmp, dpi=DPI)
    plt.close(fig)
    os.replace(tmp, path)
    return path


def _colors(n: int) -> list:
    cmap = plt.get_cmap("tab10")
    return [cmap(i % 10) for i in range(n)]


def _limits(points: list[np.ndarray], margin: float = 0.1) -> tuple[np.ndarray, np.ndarray] | None:
    pts = np.concatenate([p.reshape(-1, 2) for p in points]) if points else np.zeros((0, 2))
    pts = pts[np.isfinite(pts).all(-1)]
    if not len(pts):
        return None
    lo, hi = pts.min(0), pts.max(0)
    pad = margin * max(float((hi - lo).max()), 1.0)
    return lo - pad, hi + pad


def plot_trajectories(chunks: Sequence[ChunkEvaluation], path: str | os.PathLike, size: tuple[int, int] = (1200, 600)) -> Path:
    """Top-down trajectories of one sequence: ground truth and each phase, all people, camera path.

    One panel per phase (chunks of the sequence drawn together, each aligned by its own WA-MPJPE
    similarity into the shared ground-truth world). Ground-truth people are thick grey-black,
    predicted tracks coloured (solid where matched to a person, dotted elsewhere); the
    ground-truth camera path is light grey, the predicted one red dashed. The view is fitted to
    the ground truth, the cameras and the matched predictions (unmatched tracks may leave it).
    """
    if not chunks:
        raise ValueError("plot_trajectories needs at least one chunk")
    phases = phase_order(p for c in chunks for p in c.phases)
    basis = ground_basis(chunks[0].up)
    n = len(phases)
    cols = min(n, 3)
    rows = math.ceil(n / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(size[0] / DPI, size[1] / DPI), squeeze=False)
    n_tracks = max(c.pred_root.shape[1] for c in chunks)
    colors = _colors(n_tracks)
    for k, ph in enumerate(phases):
        ax = axes[k // cols][k % cols]
        seen: list[np.ndarray] = []
        labelled: set[str] = set()

        def label(name: str, labelled: set[str] = labelled) -> str | None:
            if name in labelled:
                return None
            labelled.add(name)
            return name

        failed = False
        for c in chunks:
            for g in range(c.gt_root.shape[0]):
                xy = c.gt_root[g] @ basis.T
                seen.append(xy)
                ax.plot(xy[:, 0], xy[:, 1], color="k", alpha=0.45, lw=3.0, label=label("ground truth"))
            if c.cam_centres_gt is not None:
                xy = c.cam_centres_gt @ basis.T
                seen.append(xy)
                ax.plot(xy[:, 0], xy[:, 1], color="0.7", lw=3.0, label=label("GT camera"))
            if ph not in c.phases:
                continue
            p = c.phases.index(ph)
            failed |= bool(c.rows[p].get("failed")) if p < len(c.rows) else False
            for b in range(c.pred_root.shape[1]):
                xy = c.pred_root[p, b] @ basis.T
                if not np.isfinite(xy).any():
                    continue
                matched = c.match[b] >= 0
                ax.plot(xy[:, 0], xy[:, 1], color=colors[b], lw=0.8, ls=":")
                ax.plot(np.where(matched, xy[:, 0], np.nan), np.where(matched, xy[:, 1], np.nan), color=colors[b], lw=1.3,
                        label=label(f"track {c.track_ids[b]}"))
                seen.append(xy[matched])
            if c.cam_centres_pred is not None and np.isfinite(c.cam_centres_pred[p]).any():
                xy = c.cam_centres_pred[p] @ basis.T
                seen.append(xy)
                ax.plot(xy[:, 0], xy[:, 1], color="C3", ls="--", lw=1.3, label=label("camera"))
        lim = _limits(seen)
        if lim is not None:
            ax.set_xlim(lim[0][0], lim[1][0])
            ax.set_ylim(lim[0][1], lim[1][1])
        ax.set_title(ph + (" (failed)" if failed else ""), fontsize=9)
        ax.set_aspect("equal", adjustable="box")
        ax.grid(True, lw=0.3)
        ax.tick_params(labelsize=7)
    handles: dict[str, object] = {}
    for ax in axes.flat:
        for h, lab in zip(*ax.get_legend_handles_labels()):
            handles.setdefault(lab, h)
    for k in range(n, rows * cols):
        axes[k // cols][k % cols].axis("off")
    fig.legend(list(handles.values()), list(handles), loc="lower right", fontsize=7, ncol=2)
    c0 = chunks[0]
    fig.suptitle(f"{c0.dataset}/{c0.seq}: top-down (m), predictions aligned by each phase's WA-MPJPE similarity", fontsize=10)
    fig.tight_layout()
    return _save(fig, path)


def plot_metric_bars(
    table: pd.DataFrame,
    path: str | os.PathLike,
    metrics: Sequence[tuple[str, str]] = (("w_mpjpe_mm", "W-MPJPE (mm)"), ("wa_mpjpe_mm", "WA-MPJPE (mm)"), ("accel_mm", "Acc (mm/frame²)"), ("pa_mpjpe_mm", "PA-MPJPE (mm)")),
    size: tuple[int, int] = (1200, 400),
) -> Path:
    """One bar chart per metric with a bar per phase, from one dataset's :func:`aggregate` rows."""
    fig, axes = plt.subplots(1, len(metrics), figsize=(size[0] / DPI, size[1] / DPI), squeeze=False)
    phases = list(table["phase"])
    colors = _colors(len(phases))
    for ax, (col, label) in zip(axes[0], metrics):
        vals = pd.to_numeric(table[col], errors="coerce").to_numpy(float)
        ax.bar(range(len(phases)), np.nan_to_num(vals), color=colors)
        for i, v in enumerate(vals):
            ax.text(i, 0 if np.isnan(v) else v, "–" if np.isnan(v) else f"{v:.1f}", ha="center", va="bottom", fontsize=6)
        ax.set_xticks(range(len(phases)), phases, rotation=30, ha="right", fontsize=6)
        ax.set_title(label, fontsize=9)
        ax.tick_params(axis="y", labelsize=7)
    if len(table):
        fig.suptitle(f"{table['dataset'].iloc[0]}: metrics by phase (mean over chunks)", fontsize=10)
    fig.tight_layout()
    return _save(fig, path)


def plot_alpha_histogram(rows: Sequence[dict], path: str | os.PathLike, size: tuple[int, int] = (600, 400)) -> Path:
    """Histogram over chunks of ``|α/α_true − 1|`` (%), one series per phase with cameras."""
    fig, ax = plt.subplots(figsize=(size[0] / DPI, size[1] / DPI))
    df = pd.DataFrame(list(rows))
    vals = {}
    if len(df) and "alpha_err_pct" in df:
        for ph in phase_order(df["phase"]):
            v = pd.to_numeric(df.loc[df["phase"] == ph, "alpha_err_pct"], errors="coerce").dropna().to_numpy()
            if len(v):
                vals[ph] = v
    if vals:
        hi = max(float(v.max()) for v in vals.values())
        bins = np.linspace(0.0, max(hi, 1e-3) * 1.05, 21)
        ax.hist(list(vals.values()), bins=bins, label=list(vals), color=_colors(len(vals)))
        ax.legend(fontsize=7)
    else:
        ax.text(0.5, 0.5, "no chunk with ground-truth cameras", ha="center", va="center", transform=ax.transAxes)
    ax.set_xlabel("|α / α_true − 1| (%)")
    ax.set_ylabel("chunks")
    ax.set_title("scale error over chunks", fontsize=10)
    fig.tight_layout()
    return _save(fig, path)
