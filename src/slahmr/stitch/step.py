"""``slahmr stitch``: the windows' last-stage artifacts of one sequence -> ``stitch.h5``
(:mod:`slahmr.stitch`; docs/long_videos.md)."""

from __future__ import annotations

import logging
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from .. import InputError, artifacts
from . import ALIGN, Window, stitch_windows

log = logging.getLogger(__name__)

_SUMMARY = ("scale_spread", "alpha_spread", "floor_offset_spread_m", "anchor")


def stitch_files(windows: Sequence[tuple[str, str | Path]], frames: str | Path, out: str | Path, *, stage: str = "stage3",
                 align: str = "cameras") -> artifacts.Artifact:
    """Stitch the ``stage`` artifacts of the windows ``[(chunk, path), ...]`` (in frame order) of
    one sequence, whose frames.h5 is ``frames``, and write ``out`` (``stitch.h5``)."""
    if align not in ALIGN:
        raise InputError(f"stitch: align must be one of {list(ALIGN)}, found {align!r}")
    if len(windows) < 2:
        raise InputError(f"stitch: needs at least two windows, found {len(windows)}")
    fr = artifacts.read(frames, "frames")
    n = len(fr["file_name"])
    arts = [artifacts.read(p, stage) for _, p in windows]
    wins = []
    for (name, _), a in zip(windows, arts):
        fi = np.asarray(a["frame_index"])
        if fi.size == 0 or fi.max() >= n:
            raise InputError(f"{a.path}: frame_index reaches {int(fi.max()) if fi.size else -1}, but {frames} has {n} frames")
        wins.append(Window.from_arrays(name, a.data, [f"{name}: {f}" for f in a.attrs.get("flags", [])]))
    order = np.argsort([int(w.frame_index[0]) for w in wins], kind="stable")
    wins = [wins[i] for i in order]
    covered = np.zeros(n, bool)
    for w in wins:
        covered[w.frame_index] = True
    if not covered.all():
        raise InputError(f"stitch: the windows {[w.name for w in wins]} leave frames of {frames} uncovered (first: {int(np.flatnonzero(~covered)[0])})")
    backends = {str(a.attrs["body_backend"]) for a in arts}
    if len(backends) != 1:
        raise InputError(f"stitch: the windows were fitted with different body models {sorted(backends)}")
    try:
        d = stitch_windows(wins, n, align)
    except ValueError as e:
        raise InputError(f"stitch: {e}") from None
    a0 = arts[int(order[0])]
    attrs = {k: d.pop(k) for k in _SUMMARY}
    stitch_flags = d.pop("stitch_flags")
    attrs.update(stage=stage, windows=[w.name for w in wins], align=align, body_backend=backends.pop(), fps=float(a0.attrs["fps"]),
                 width=int(a0.attrs["width"]), height=int(a0.attrs["height"]), flags=[f for w in wins for f in w.flags] + stitch_flags)
    inputs = {"frames": frames, **{f"window_{name}": p for name, p in windows}}
    artifacts.write(out, "stitch", d, attrs, params={"stage": stage, "align": align}, inputs=inputs)
    log.info("%s: %d windows, %d tracks, %d frames; scale spread %.3f, align RMS %s m, floor offsets %s m", out, len(wins),
             len(d["track_ids"]), n, attrs["scale_spread"], np.round(d["align_rms_m"], 3).tolist(), np.round(d["floor_offset_m"], 3).tolist())
    return artifacts.read(out, "stitch")


def add_arguments(ap) -> None:
    ap.add_argument("--frames", required=True, help="frames.h5 of the sequence")
    ap.add_argument("--window", action="append", required=True, metavar="CHUNK=PATH",
                    help="a window's stage artifact, e.g. 0-300=work/d/s/0-300/stage3.h5 (repeat, one per window)")
    ap.add_argument("--stage", default="stage3", choices=["stage1", "stage2", "stage3"], help="the stage the artifacts are (default stage3)")
    ap.add_argument("--align", default="cameras", choices=list(ALIGN), help="align windows on the shared frames' cameras (default) or joints")
    ap.add_argument("--out", required=True, help="stitch.h5")
    ap.add_argument("--export-dir", help="also write the stitched sequence's exports here (world_results npz, BVH, camera.glb; "
                    "results/<dataset>/<seq>/stitched)")
    ap.add_argument("--body", help="the body section as JSON (or @file), for the exports")


def run(args) -> int:
    wins = []
    for w in args.window:
        name, sep, path = w.partition("=")
        if not sep or not name or not path:
            raise InputError(f"--window {w!r}: expected CHUNK=PATH")
        wins.append((name, path))
    stitch_files(wins, args.frames, args.out, stage=args.stage, align=args.align)
    if args.export_dir:
        from ..config import parse_params_arg
        from .export import export_stitched

        for p in export_stitched(args.out, args.frames, args.export_dir, body_cfg=parse_params_arg(args.body)):
            print(p)
    return 0
