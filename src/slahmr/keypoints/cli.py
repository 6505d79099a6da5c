"""``slahmr keypoints``: the command line of :func:`slahmr.keypoints.import_keypoints`."""

from __future__ import annotations

from ..config import JSON_OPTION, parse_params_arg
from .step import import_keypoints


def add_arguments(p) -> None:
    p.add_argument("tracks", help="tracks.h5 of the sequence")
    p.add_argument("frames", help="frames.h5 of the sequence")
    p.add_argument("out", help="output keypoints.h5")
    p.add_argument("--params", help=f"steps.keypoints parameters: {JSON_OPTION}")
    p.add_argument("--source", choices=["auto", "vitpose_pkl", "track_preds_json", "openpose_json", "posetrack", "onnx", "rtmlib"],
                   help="keypoint source (onnx: run the detector model; rtmlib is an alias of onnx)")
    p.add_argument("--path", help="keypoint file or folder (default: the tracks' source)")
    p.add_argument("--model", help="ONNX pose model for --source onnx")
    p.add_argument("--conf-threshold", type=float, help="confidences below this are zeroed (default 0.4)")


def run(args) -> int:
    params = parse_params_arg(args.params)
    if args.source is not None:
        params["source"] = args.source
    if args.path is not None:
        params["path"] = args.path
    if args.conf_threshold is not None:
        params["conf_threshold"] = args.conf_threshold
    if args.model is not None:
        params.setdefault("detector", {})["model"] = args.model
    art = import_keypoints(args.tracks, args.frames, args.out, params)
    kp = art["keypoints"]
    frac = float((kp[..., 2] > 0).mean()) if kp.size else 0.0
    print(f"{art.path}: {art.dims['B']} tracks x {art.dims['T']} frames from {art.attrs['source_format']}; "
          f"{100 * frac:.1f}% of points above {art.attrs['conf_threshold']}")
    return 0
