"""A quick visual check of a retargeted clip: source targets vs the body model's joints."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from .. import InputError
from ..body.skeleton import SMPL_PARENTS
from .store import read_store


def plot_frame(store_path: str | os.PathLike, clip: str, frame: int, out: str | os.PathLike) -> Path:
    """Write a PNG with three views (3D, front, side) of one frame: targets (red) and model (blue)."""
    import matplotlib  # lazy: matplotlib (Agg) only when a plot is drawn

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # lazy: matplotlib (Agg) only when a plot is drawn

    store = read_store(store_path)
    c = store.clip(clip)
    row = store.row(clip)
    T = len(c["joints"])
    if not -T <= frame < T:
        raise InputError(f"{store_path}: clip {clip!r} has {T} frames; frame {frame} is out of range")
    model = c["joints"][frame].astype(float)
    src = c["source_joints"][frame].astype(float)
    err = c["err_mm"][frame]
    con = c["contacts"][frame]
    fig = plt.figure(figsize=(13, 5))
    views = [("3d", None), ("front (x-z)", (0, 2)), ("side (y-z)", (1, 2))]
    centre = model[0]
    pts_all = np.vstack([model, src[np.isfinite(src).all(-1)]])
    half = max(0.4, 0.55 * float(np.ptp(pts_all, axis=0).max()))
    for k, (title, axes) in enumerate(views):
        if axes is None:
            ax = fig.add_subplot(1, 3, k + 1, projection="3d")
        else:
            ax = fig.add_subplot(1, 3, k + 1)
        for pts, col, lab in ((src, "tab:red", "source targets"), (model, "tab:blue", "body model")):
            for j, p in enumerate(SMPL_PARENTS):
                if p < 0 or not (np.isfinite(pts[j]).all() and np.isfinite(pts[p]).all()):
                    continue
                seg = pts[[p, j]]
                if axes is None:
                    ax.plot(seg[:, 0], seg[:, 1], seg[:, 2], color=col, lw=1.5)
                else:
                    ax.plot(seg[:, axes[0]], seg[:, axes[1]], color=col, lw=1.5)
            ok = np.isfinite(pts).all(-1)
            if axes is None:
                ax.scatter(*pts[ok].T, color=col, s=12, label=lab)
            else:
                ax.scatter(pts[ok, axes[0]], pts[ok, axes[1]], color=col, s=12, label=lab)
        if axes is None:
            ax.scatter(*model[con].T, facecolors="none", edgecolors="k", s=60, label="contact")
            ax.set_xlim(centre[0] - half, centre[0] + half)
            ax.set_ylim(centre[1] - half, centre[1] + half)
            ax.set_zlim(0, max(2 * half, float(pts_all[:, 2].max())))
            ax.set_xlabel("x")
            ax.set_ylabel("y")
            ax.set_zlabel("z")
            ax.legend(loc="upper left", fontsize=7)
        else:
            ax.axhline(0.0, color="0.6", lw=1)  # the floor
            ax.set_aspect("equal")
            ax.set_xlabel("xyz"[axes[0]])
            ax.set_ylabel("z")
        ax.set_title(title)
    fig.suptitle(
        f"{clip} frame {frame % T}/{T}  ({row['source_set']}, {row['licence'][:40]})\n"
        f"frame error: mean {np.nanmean(err[c['joint_kind'] == 1]):.1f} mm, max {np.nanmax(err[c['joint_kind'] == 1]):.1f} mm; "
        f"clip: mean {row['mean_err_mm']:.1f} mm, max {row['max_err_mm']:.1f} mm",
        fontsize=9,
    )
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    tmp = out.with_name(f".{out.stem}.tmp{out.suffix}")
    fig.savefig(tmp, dpi=90)
    plt.close(fig)
    os.replace(tmp, out)
    return out
