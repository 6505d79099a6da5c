"""The ``slahmr`` command: one sub-command per pipeline step, plus a few tools.

Each sub-command lives in its step's module as two functions, ``add_arguments(parser)`` and
``run(args)``; the module is imported only when its command runs, so ``slahmr frames`` does not
pay for importing torch. Errors the package raises on purpose (:class:`slahmr.SlahmrError`) are
printed as one line and exit with status 1; ``SLAHMR_DEBUG=1`` shows the traceback.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import os
import sys

from . import SlahmrError, __version__

# command -> (module, one-line help), in pipeline order (the order of `slahmr --help`), then the tools.
COMMANDS: dict[str, tuple[str, str]] = {
    "synth": ("slahmr.synth.cli", "synthetic sequences (people, moving camera, simulated tracker/detector, ground truth); preview a frame"),
    "frames": ("slahmr.frames.cli", "extract frames from a video or an image folder -> frames.h5"),
    "detect": ("slahmr.frontend.cli", "people in every frame (open CPU front end) -> detections.h5"),
    "tracks": ("slahmr.tracks.cli", "import PHALP / 4D-Humans / track_preds tracks onto the frames -> tracks.h5"),
    "keypoints": ("slahmr.keypoints.cli", "2D keypoints per track and frame (import or ONNX detector) -> keypoints.h5"),
    "cameras": ("slahmr.cameras.step", "relative cameras of a chunk (SfM with people masked, or import) -> cameras.h5"),
    "associate": ("slahmr.frontend.cli", "per-frame people -> tracks.h5 + keypoints.h5 (image, camera or world cues)"),
    "fit": ("slahmr.optim.cli", "optimisation stage 1 (root), 2 (smooth) or 3 (motion prior) of one chunk -> stage<N>.h5"),
    "stitch": ("slahmr.stitch.step", "the windows of a long sequence joined into one world, scale and floor -> stitch.h5"),
    "evaluate": ("slahmr.evaluation.run", "metrics of every phase of one chunk against its ground truth -> evaluate.h5"),
    "export": ("slahmr.evaluation.export_cli", "world_results.npz per phase, BVH and the overlay video of one chunk"),
    "report": ("slahmr.evaluation.report", "tables and plots of a dataset from its evaluate.h5 files -> results/<dataset>/"),
    "stitch-evaluate": ("slahmr.stitch.evaluate", "metrics of a stitched long sequence over all its frames -> stitch_evaluate.h5"),
    "tracking": ("slahmr.frontend.cli", "identity switches, MOTA, IDF1 of the front end's tracks against ground truth -> results/<dataset>/tracking.md"),
    "summary": ("slahmr.summary", "per-sequence summary of a dataset's tracks and keypoints"),
    "mocap": ("slahmr.mocap.cli", "motion capture: import BVH/AMASS -> clip store, plot a frame, export BVH"),
    "train-prior": ("slahmr.priors.train", "train the open motion prior, init-state GMM and pose GMM on clip stores"),
    "schema": ("slahmr.tools_cli", "print the artifact schemas (Markdown with --markdown)"),
    "inspect": ("slahmr.tools_cli", "summarise an artifact: datasets, shapes, attributes, provenance"),
}


def _setup_logging(verbosity: int) -> None:
    level = logging.WARNING if verbosity < 0 else logging.DEBUG if verbosity > 0 else logging.INFO
    logging.basicConfig(level=level, format="%(asctime)s %(levelname)s %(name)s: %(message)s", datefmt="%H:%M:%S")
    for noisy in ("matplotlib", "PIL", "h5py"):
        logging.getLogger(noisy).setLevel(logging.WARNING)


def _top_help() -> str:
    width = max(map(len, COMMANDS))
    lines = [f"usage: slahmr <command> [options]   (slahmr {__version__})", "", "commands:"]
    lines += [f"  {name:<{width}}  {desc}" for name, (_, desc) in COMMANDS.items()]
    lines += ["", "slahmr <command> --help shows a command's options."]
    return "\n".join(lines)


def build_parser(command: str) -> argparse.ArgumentParser:
    module_name, desc = COMMANDS[command]
    module = importlib.import_module(module_name)
    parser = argparse.ArgumentParser(prog=f"slahmr {command}", description=desc)
    parser.add_argument("-v", "--verbose", action="count", default=0, help="more log output")
    parser.add_argument("-q", "--quiet", action="store_true", help="warnings and errors only")
    parser.add_argument("--trust-pickles", action="store_true",
                        help="load pickles that need full unpickling (can run code; only files you trust): slahmr.safe_pickle")
    name = command.replace("-", "_")
    if hasattr(module, f"add_{name}_arguments"):  # a module with several commands (tools_cli)
        add, run = getattr(module, f"add_{name}_arguments"), getattr(module, f"run_{name}")
    else:
        add, run = module.add_arguments, module.run
    add(parser)
    parser.set_defaults(_run=run)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(_top_help())
        return 0
    if argv[0] == "--version":
        print(__version__)
        return 0
    command = argv[0]
    if command not in COMMANDS:
        print(f"slahmr: unknown command {command!r}\n\n{_top_help()}", file=sys.stderr)
        return 2
    parser = build_parser(command)
    args = parser.parse_args(argv[1:])
    _setup_logging(-1 if args.quiet else args.verbose)
    if args.trust_pickles:
        os.environ["SLAHMR_TRUST_PICKLES"] = "1"  # slahmr.safe_pickle.TRUST_ENV (not imported: keeps start-up cheap)
    try:
        result = args._run(args)
    except SlahmrError as e:
        if os.environ.get("SLAHMR_DEBUG"):
            raise
        print(f"slahmr {command}: error: {e}", file=sys.stderr)
        return 1
    return int(result or 0)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
