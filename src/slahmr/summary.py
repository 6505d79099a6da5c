"""``slahmr summary <config> <dataset>``: per-sequence summary of the tracks and keypoints artifacts.

For every sequence: frames, tracks kept and dropped, per-track length (detected frames), span,
visible fraction inside the span, interpolated frames, and the histogram of keypoint confidences
over the detected frames (points below the threshold were zeroed by the keypoints step).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from . import artifacts

CONF_EDGES = (0.0, 1e-9, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0 + 1e-9)
CONF_LABELS = ("0", "<0.4", "0.4-0.5", "0.5-0.6", "0.6-0.7", "0.7-0.8", "0.8-0.9", "0.9-1")


def track_summary(tracks: artifacts.Artifact) -> list[dict[str, Any]]:
    """Per track: id, detected frames, span [first, last], visible fraction of the span, interpolated frames."""
    out = []
    for b, tid in enumerate(tracks["track_ids"].tolist()):
        vis = tracks["vis"][b]
        inside = np.flatnonzero(vis >= 0)
        det = int((vis == 1).sum())
        out.append({
            "track": tid,
            "detected": det,
            "span": (int(inside[0]), int(inside[-1])) if inside.size else (-1, -1),
            "visible": det / inside.size if inside.size else 0.0,
            "interpolated": int(tracks["interpolated"][b].sum()),
        })
    return out


def confidence_histogram(keypoints: artifacts.Artifact, tracks: artifacts.Artifact | None = None) -> dict[str, int]:
    """Counts of keypoint confidences in :data:`CONF_EDGES` bins, over detected frames (all frames without tracks)."""
    kp = keypoints["keypoints"]
    conf = kp[..., 2]
    if tracks is not None:
        conf = conf[tracks["vis"] == 1]
    conf = conf.astype(np.float64).ravel()
    conf = np.where(conf > 0, conf + 1e-6, 0.0)  # float32 0.9 falls in the 0.9-1 bin
    counts, _ = np.histogram(conf, bins=np.array(CONF_EDGES))
    return dict(zip(CONF_LABELS, (int(c) for c in counts)))


def sequence_summary(tracks_h5: Path, keypoints_h5: Path | None = None) -> str:
    """The text block for one sequence."""
    tr = artifacts.read(tracks_h5, "tracks")
    sel = tr.attrs["selection"]
    lines = [
        f"  {tr.dims['T']} frames, {tr.dims['B']} tracks kept, {len(sel['dropped'])} dropped "
        f"(rule {sel['rule']}, > {sel['min_length']} frames, max {sel['max_tracks']}), source {tr.attrs['source_format']}",
        "  track      detected  span          visible  interpolated",
    ]
    for r in track_summary(tr):
        lines.append(f"  {r['track']:<10} {r['detected']:>8}  {r['span'][0]:>5}-{r['span'][1]:<6} {100 * r['visible']:>6.1f}%  {r['interpolated']:>12}")
    for tid, why in list(sel["dropped"].items())[:8]:
        lines.append(f"  dropped {tid}: {why}")
    if len(sel["dropped"]) > 8:
        lines.append(f"  ... and {len(sel['dropped']) - 8} more dropped")
    for c, v in sel.get("chunks", {}).items():
        if c != "all":
            lines.append(f"  chunk {c} [{v['interval'][0]}, {v['interval'][1]}): {', '.join(v['tracks']) or '(no track)'}")
    for w in tr.attrs["warnings"]:
        lines.append(f"  warning (tracks): {w}")
    if keypoints_h5 is not None and Path(keypoints_h5).is_file():
        kp = artifacts.read(keypoints_h5, "keypoints")
        hist = confidence_histogram(kp, tr)
        total = max(1, sum(hist.values()))
        lines.append(f"  keypoints ({kp.attrs['source_format']}, threshold {kp.attrs['conf_threshold']}), confidence over detected frames:")
        lines.append("    " + "  ".join(f"{k}: {v} ({100 * v / total:.0f}%)" for k, v in hist.items()))
        for w in kp.attrs["warnings"]:
            lines.append(f"  warning (keypoints): {w}")
    else:
        lines.append("  keypoints.h5: not built yet")
    return "\n".join(lines)


def add_arguments(p) -> None:
    p.add_argument("config", help="configuration file (config.yaml)")
    p.add_argument("dataset", help="dataset name in the configuration")


def run(args) -> int:
    from .config import load_config  # lazy: with the pipeline (it imports cv2), `slahmr summary --help` stays fast
    from .pipeline import Plan  # lazy: it imports cv2

    plan = Plan(load_config(args.config))
    seqs = plan.sequences(args.dataset)
    print(f"dataset {args.dataset} ({plan.adapter(args.dataset).type}): {len(seqs)} sequences")
    for s in seqs:
        print(f"{s.name}: chunks {', '.join(plan.chunks(args.dataset, s.name)) or '(none)'}")
        t = Path(plan.artifact("tracks", args.dataset, s.name))
        if not t.is_file():
            src = plan.tracks_source(args.dataset, s.name)
            print(f"  tracks.h5: not built yet ({'source ' + str(src.path) if src else 'no tracker output found'})")
            continue
        print(sequence_summary(t, Path(plan.artifact("keypoints", args.dataset, s.name))))
    return 0
