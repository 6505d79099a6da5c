"""``slahmr frames``: the command line of :func:`slahmr.frames.extract_frames`."""

from __future__ import annotations

from ..config import JSON_OPTION, parse_params_arg
from .step import extract_frames


def add_arguments(p) -> None:
    p.add_argument("source", help="video file or image folder")
    p.add_argument("out", help="output frames.h5")
    p.add_argument("--frames-dir", help="folder for the image files (default: 'frames' beside OUT)")
    p.add_argument("--params", help=f"steps.frames parameters: {JSON_OPTION}")
    p.add_argument("--fps", type=float, help="target frame rate (default: keep the source rate)")
    p.add_argument("--start", help="first frame: 0-based index or '<seconds>s'")
    p.add_argument("--end", help="end (exclusive): 0-based index or '<seconds>s'")
    p.add_argument("--max-side", type=int, help="downscale so the longer side is at most this")
    p.add_argument("--no-rotate", action="store_true", help="ignore the video's rotation metadata")
    p.add_argument("--image-fps", type=float, help="frame rate of an image folder (default 30)")


def run(args) -> int:
    params = parse_params_arg(args.params)
    for key in ("fps", "max_side", "image_fps"):
        if getattr(args, key) is not None:
            params[key] = getattr(args, key)
    for key in ("start", "end"):
        v = getattr(args, key)
        if v is not None:
            params[key] = int(v) if v.isdigit() else v
    if args.no_rotate:
        params["rotate"] = False
    art = extract_frames(args.source, args.out, args.frames_dir, params)
    print(f"{art.path}: {art.dims['N']} frames, {art.attrs['width']}x{art.attrs['height']}, {art.attrs['fps']:.3f} fps")
    return 0
