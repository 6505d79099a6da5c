"""``slahmr synth generate|demo|preview|skeletons``: synthetic sequences from the command line (docs/synth.md)."""

from __future__ import annotations

import json
import logging
from pathlib import Path

from .. import ConfigError
from ..config import JSON_OPTION, parse_params_arg

log = logging.getLogger(__name__)

# command-line options -> SequenceSpec fields
OPTIONS = {
    "frames": int, "people": int, "camera": str, "layout": str, "width": int, "height": int, "fps": float,
    "hfov_deg": float, "seed": int, "scene_seed": int, "texture": str, "noise": float, "image_noise": float,
    "jpeg_quality": int, "shape_std": float, "truth": str,
}  # fmt: skip


def add_arguments(p) -> None:
    sub = p.add_subparsers(dest="action", required=True, metavar="{generate,demo,preview,skeletons}")
    g = sub.add_parser("generate", help="render one sequence into a generic-layout folder (frames, track_preds, gt.npz, ...)")
    g.add_argument("out", help="the sequence folder to write (its name is the sequence name unless --name)")
    g.add_argument("--spec", help=f"the sequence (keys of docs/synth.md) as {JSON_OPTION}; options below override it")
    g.add_argument("--preset", help="start from a preset sequence: <preset>/<name>, e.g. demo/cross2")
    g.add_argument("--name", help="sequence name (default: the folder name)")
    for k, typ in OPTIONS.items():
        g.add_argument(f"--{k.replace('_', '-')}", dest=k, type=typ, help=f"SequenceSpec.{k}")
    g.add_argument("--camera-options", help=f"keyword arguments of the camera trajectory, e.g. '{{\"path\": \"groundtruth.txt\"}}' for tum: {JSON_OPTION}")
    g.add_argument("--clips", help="comma-separated clip per person (see docs/synth.md); default drawn at random")
    g.add_argument("--overwrite", action="store_true", help="replace an existing non-empty folder")
    d = sub.add_parser("demo", help="render every sequence of a preset (default: the built-in demo) under ROOT/<name>/")
    d.add_argument("root", help="dataset folder")
    d.add_argument("--preset", default="demo", help="preset name (default demo)")
    d.add_argument("--overrides", help=f"SequenceSpec fields applied to every sequence (e.g. '{{\"frames\": 30}}'): {JSON_OPTION}")
    d.add_argument("--overwrite", action="store_true", help="replace existing non-empty sequence folders")
    v = sub.add_parser("preview", help="PNG of one frame with the ground-truth keypoints and boxes and the detections drawn over it")
    v.add_argument("seq_dir", help="a generic-layout sequence folder (e.g. work/synth/demo/walk1)")
    v.add_argument("frame", type=int, help="frame index, 0-based (negative counts from the end)")
    v.add_argument("out", help="output picture (.png or .jpg)")
    k = sub.add_parser("skeletons", help="write a skeleton store (the BVH clips of truth: skeleton) from BVH files of one skeleton")
    k.add_argument("bvh", nargs="+", help="BVH files (one skeleton; a known joint map, e.g. Bandai-Namco)")
    k.add_argument("out", help="the store to write (.h5, schema synth_skeletons)")
    k.add_argument("--neutral", required=True, help="CLIP:FRAME where the performer stands still, upright, looking ahead")


def run(args) -> int:
    return {"generate": _run_generate, "demo": _run_demo, "preview": _run_preview, "skeletons": _run_skeletons}[args.action](args)


def _preset_spec(text: str):
    from .spec import PRESETS  # lazy: the spec imports numpy (`slahmr synth --help` stays fast)

    preset, _, name = text.partition("/")
    specs = {s.name: s for s in PRESETS.get(preset, ())}
    if preset not in PRESETS or name not in specs:
        raise ConfigError(f"--preset {text!r}: expected <preset>/<name> with preset in {sorted(PRESETS)} and a name of it")
    return specs[name]


def spec_from_args(args):
    """The SequenceSpec of ``slahmr synth generate``'s arguments."""
    from .spec import SequenceSpec  # lazy: the spec imports numpy

    base = _preset_spec(args.preset).to_dict() if args.preset else {}
    base.update(parse_params_arg(args.spec, "--spec"))
    for k in OPTIONS:
        if getattr(args, k) is not None:
            base[k] = getattr(args, k)
    if args.camera_options:
        base["camera_options"] = parse_params_arg(args.camera_options, "--camera-options")
    if args.clips:
        base["clips"] = [c.strip() for c in args.clips.split(",") if c.strip()]
    base["name"] = args.name or base.get("name") or Path(args.out).name
    return SequenceSpec.from_dict(base, where="slahmr synth generate")


def _run_generate(args) -> int:
    from .demo import generate  # lazy: the generator imports torch (`slahmr synth --help` stays fast)

    summary = generate(spec_from_args(args), args.out, overwrite=args.overwrite)
    print(json.dumps(summary, sort_keys=True))
    return 0


def _run_demo(args) -> int:
    from .demo import generate  # lazy: the generator imports torch
    from .spec import PRESETS, SequenceSpec  # lazy: the spec imports numpy

    if args.preset not in PRESETS:
        raise ConfigError(f"--preset {args.preset!r}: known presets {sorted(PRESETS)}")
    over = parse_params_arg(args.overrides, "--overrides")
    for s in PRESETS[args.preset]:
        spec = SequenceSpec.from_dict({**s.to_dict(), **over}, where=f"preset {args.preset}/{s.name}")
        print(json.dumps(generate(spec, Path(args.root) / spec.name, overwrite=args.overwrite), sort_keys=True), flush=True)
    return 0


def _run_preview(args) -> int:
    from .preview import preview  # lazy: the preview imports cv2

    print(f"wrote {preview(args.seq_dir, args.frame, args.out)}")
    return 0


def _run_skeletons(args) -> int:
    from .skeleton import load_skeletons, write_skeletons  # lazy: the skeletons import torch

    clip, _, frame = args.neutral.rpartition(":")
    if not clip or not frame.isdigit():
        raise ConfigError(f"--neutral {args.neutral!r}: expected CLIP:FRAME, e.g. dataset-2_raise-up-both-hands_normal_006:0")
    path = write_skeletons(args.out, args.bvh, (clip, int(frame)))
    store = load_skeletons(str(path))
    print(f"wrote {path}: {len(store.clips)} clips, {sum(len(c) for c in store.clips.values())} frames, source set {store.source.name}")
    return 0
