"""``slahmr fit``: the command line of :func:`slahmr.optim.fit.run_fit` (one stage of one chunk)."""

from __future__ import annotations

from ..config import JSON_OPTION, parse_params_arg
from . import fit as _fit  # (not `run_fit` itself: the CLI would take it for the command)


def add_arguments(p) -> None:
    p.add_argument("frames", help="frames.h5 of the sequence")
    p.add_argument("tracks", help="tracks.h5 of the sequence")
    p.add_argument("keypoints", help="keypoints.h5 of the sequence")
    p.add_argument("cameras", help="cameras.h5 of the chunk")
    p.add_argument("out", help="output stage<N>.h5")
    p.add_argument("--stage", type=int, required=True, choices=(1, 2, 3), help="stage to run")
    p.add_argument("--init", help="previous stage's artifact (stage 2: stage1.h5, stage 3: stage2.h5)")
    p.add_argument("--params", help=f"steps.fit parameters: {JSON_OPTION}")
    p.add_argument("--body", help=f"the configuration's body section: {JSON_OPTION}")
    p.add_argument("--priors", help=f"the configuration's priors section: {JSON_OPTION}")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0; the workflow passes the configuration's seed)")
    p.add_argument("--allow-empty", action="store_true",
                   help="a chunk without a usable track writes an artifact without people (flag no_people) instead of failing; "
                   "the workflow passes it for the windows of a long video (docs/long_videos.md)")
    p.add_argument("--threads", type=int, help="torch threads (default: steps.fit.threads of --params; the workflow passes the rule's threads)")


def run(args) -> int:
    params = parse_params_arg(args.params)
    if args.threads is not None:
        params["threads"] = args.threads
    art = _fit.run_fit(
        args.stage, args.frames, args.tracks, args.keypoints, args.cameras, args.out,
        init=args.init, params=params, body_cfg=parse_params_arg(args.body, "--body"),
        priors_cfg=parse_params_arg(args.priors, "--priors"), seed=args.seed, allow_empty=args.allow_empty,
    )
    a = art.attrs
    extra = ""
    if a["stage"] == 3:
        extra = f", {art.dims['F']} floor(s)" + (f", FELL BACK to stage 2: {a['fallback_reason']}" if a["fallback"] else "")
    print(f"{art.path}: stage {a['stage']}, {art.dims['B']} tracks x {art.dims['T']} frames, "
          f"{a['steps']} steps in {a['wall_time_s']:.1f} s, alpha={float(art['alpha']):.4f}{extra}")
    return 0
