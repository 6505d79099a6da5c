"""``slahmr tracks``: the command line of :func:`slahmr.tracks.import_tracks`."""

from __future__ import annotations

from ..config import JSON_OPTION, parse_params_arg
from .step import import_tracks


def add_arguments(p) -> None:
    p.add_argument("frames", help="frames.h5 of the sequence")
    p.add_argument("source", help="PHALP/4D-Humans .pkl, a track_preds/<seq> folder, or a PoseTrack annotation .json")
    p.add_argument("out", help="output tracks.h5")
    p.add_argument("--params", help=f"steps.tracks parameters: {JSON_OPTION}")
    p.add_argument("--format", choices=["auto", "phalp_pkl", "track_preds", "posetrack"], help="source format (default: by the path)")
    p.add_argument("--shots", help="shot_idcs JSON {frame file name: shot index}")
    p.add_argument("--track-ids", help="all | longest-N | 001-007 (official syntax)")
    p.add_argument("--chunks", help="comma-separated chunk names to select for (all, <s>-<e>, shot-<k>)")
    p.add_argument("--match", choices=["name", "order"], help="how tracker frames map to frames.h5 (default: name)")


def run(args) -> int:
    params = parse_params_arg(args.params)
    for key in ("format", "shots", "match"):
        if getattr(args, key) is not None:
            params[key] = getattr(args, key)
    if args.track_ids is not None:
        params["track_ids"] = args.track_ids
    if args.chunks is not None:
        params["chunks"] = [c.strip() for c in args.chunks.split(",") if c.strip()]
    art = import_tracks(args.frames, args.source, args.out, params)
    lengths = art.attrs["selection"]["lengths"]
    kept = ", ".join(f"{t} ({lengths[t]})" for t in art["track_ids"].tolist())
    print(f"{art.path}: {art.dims['B']} tracks over {art.dims['T']} frames: {kept}; "
          f"{len(art.attrs['selection']['dropped'])} dropped, {len(art.attrs['warnings'])} kinds of warnings")
    return 0
