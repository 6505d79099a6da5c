"""Command line: ``slahmr detect`` (frames.h5 -> detections.h5), ``slahmr associate``
(detections.h5 [+ cameras.h5] -> tracks.h5 + keypoints.h5) and ``slahmr tracking`` (the tracking
table of a dataset against ground-truth identities -> tracking.md)."""

from __future__ import annotations


def add_detect_arguments(p) -> None:
    p.add_argument("frames", help="frames.h5 of the sequence")
    p.add_argument("out", help="output detections.h5")
    p.add_argument("--params", help="detect parameters as JSON, or @file.yaml (docs/frontend.md)")
    p.add_argument("--tile-frac", type=float, help="tile side / shorter frame side (0: whole frame only; default 0.6)")
    p.add_argument("--detect-every", type=int, help="run the detector every N frames (default 10)")
    p.add_argument("--threads", type=int, help="TFLite threads (default 1)")
    p.add_argument("--segmentation", action="store_true", help="also store the selfie segmentation of every frame")


def run_detect(args) -> int:
    from ..config import parse_params_arg
    from .detect import detect

    params = parse_params_arg(args.params)
    for key in ("tile_frac", "detect_every", "threads"):
        if getattr(args, key) is not None:
            params[key] = getattr(args, key)
    if args.segmentation:
        params["segmentation"] = True
    art = detect(args.frames, args.out, params)
    n = art["masks"].shape[0]
    print(f"{art.path}: {art.dims['D']} detections in {n} frames "
          f"({len(set(art['frame'].tolist()))} with people; detector on {art.attrs['detector_frames']})")
    return 0


def add_associate_arguments(p) -> None:
    p.add_argument("frames", help="frames.h5 of the sequence")
    p.add_argument("detections", help="detections.h5 of the sequence")
    p.add_argument("tracks", help="output tracks.h5")
    p.add_argument("keypoints", help="output keypoints.h5")
    p.add_argument("--cameras", help="cameras.h5: associate on world-frame locations (paper §4.2)")
    p.add_argument("--alpha", type=float, default=1.0, help="camera scale: x_c = R x_w + alpha t (default 1)")
    p.add_argument("--params", help='{"associate": {...}, "tracks": {...}, "keypoints": {...}, "ik": {...}} as JSON or @file.yaml')
    p.add_argument("--body", help="the config's body section as JSON, or @file (the body model of the initial bodies; default anny)")
    p.add_argument("--no-bodies", action="store_true", help="no initial bodies (tracks.h5 has_params false)")


def run_associate(args) -> int:
    from ..config import parse_params_arg
    from .tracks_out import associate_step

    body = parse_params_arg(args.body) or None
    tr, _ = associate_step(args.frames, args.detections, args.tracks, args.keypoints, parse_params_arg(args.params),
                           args.cameras, args.alpha, body, bodies=not args.no_bodies)
    lengths = tr.attrs["selection"]["lengths"]
    kept = ", ".join(f"{t} ({lengths[t]})" for t in tr["track_ids"].tolist())
    print(f"{tr.path}: {tr.dims['B']} tracks over {tr.dims['T']} frames: {kept}; {len(tr.attrs['selection']['dropped'])} dropped")
    return 0


def add_tracking_arguments(p) -> None:
    p.add_argument("--dataset-spec", required=True, help="the dataset's config entry as JSON (its ground truth)")
    p.add_argument("--sequence", nargs=5, action="append", required=True,
                   metavar=("NAME", "FRAMES", "DETECTIONS", "CAMERAS", "STAGE"),
                   help="a sequence: its name, frames.h5, detections.h5, cameras.h5 of chunk all and the stage "
                   "artifact whose alpha is the fits' camera scale (repeat per sequence)")
    p.add_argument("--params", help="steps.associate cue and track parameters as JSON, or @file.yaml")
    p.add_argument("--out", required=True, help="output tracking.md")


def run_tracking(args) -> int:
    from ..config import parse_params_arg
    from .metrics import tracking_table

    text = tracking_table(parse_params_arg(args.dataset_spec), [tuple(s) for s in args.sequence], args.out,
                          parse_params_arg(args.params))
    print(text)
    return 0
