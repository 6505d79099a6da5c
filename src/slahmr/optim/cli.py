"""``slahmr fit``: the command line of :func:`slahmr.optim.fit.run_fit` (one stage of one chunk)."""

from __future__ import annotations

from ..config import parse_params_arg
from . import fit as _fit  # (not `run_fit` itself: the CLI would take it for the command)


def add_arguments(p) -> None:
    p.add_argument("--stage", type=int, required=True, choices=(1, 2, 3), help="stage to run")
    p.add_argument("--frames", required=True, help="frames.h5 of the sequence")
    p.add_argument("--tracks", required=True, help="tracks.h5 of the sequence")
    p.add_argument("--keypoints", required=True, help="keypoints.h5 of the sequence")
    p.add_argument("--cameras", required=True, help="cameras.h5 of the chunk")
    p.add_argument("--init", help="previous stage's artifact (stage 2: stage1.h5, stage 3: stage2.h5)")
    p.add_argument("--out", required=True, help="output stage<N>.h5")
    p.add_argument("--params", help="steps.fit parameters as JSON, or @file")
    p.add_argument("--body", help="the config's body section as JSON, or @file")
    p.add_argument("--priors", help="the config's priors section as JSON, or @file")
    p.add_argument("--seed", type=int, default=0)


def run(args) -> int:
    art = _fit.run_fit(
        args.stage, args.frames, args.tracks, args.keypoints, args.cameras, args.out,
        init=args.init, params=parse_params_arg(args.params), body_cfg=parse_params_arg(args.body),
        priors_cfg=parse_params_arg(args.priors), seed=args.seed,
    )
    a = art.attrs
    extra = ""
    if a["stage"] == 3:
        extra = f", {art.dims['F']} floor(s)" + (f", FELL BACK to stage 2: {a['fallback_reason']}" if a["fallback"] else "")
    print(f"{art.path}: stage {a['stage']}, {art.dims['B']} tracks x {art.dims['T']} frames, "
          f"{a['steps']} steps in {a['wall_time_s']:.1f} s, alpha={float(art['alpha']):.4f}{extra}")
    return 0
