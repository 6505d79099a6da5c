"""``slahmr mocap import|plot|export``: the clip store from the command line."""

from __future__ import annotations

import importlib
import logging
import re
import time
from typing import Any

from .. import ConfigError
from ..config import JSON_OPTION, parse_params_arg, step_params

log = logging.getLogger(__name__)


_CLASS = re.compile(r"^[A-Za-z_][\w.]*:[A-Za-z_]\w*$")


def body_spec(text: str | None) -> dict[str, Any] | str:
    """``--body``: a backend name, inline JSON / ``@file`` of a ``body:`` section, or ``module:Class``."""
    if not text:
        return {}
    if _CLASS.match(text):
        return text
    if text in ("anny", "smplh", "smpl"):
        return {"backend": text}
    return parse_params_arg(text, "--body")


def load_body_model(spec: dict[str, Any] | str):
    """The body model of a ``body:`` section (in float64: the retargeting runs in double), or a
    user's :class:`~slahmr.body.base.BodyModel` given as ``module:Class``."""
    if isinstance(spec, str):
        mod, _, cls = spec.partition(":")
        try:
            return getattr(importlib.import_module(mod), cls)()
        except (ImportError, AttributeError) as e:
            raise ConfigError(f"body model {spec!r}: cannot import it: {e}") from None
    from ..body import load_body_model as load  # lazy: the body models import torch

    return load({**spec, "dtype": "float64"})


def add_arguments(p) -> None:
    sub = p.add_subparsers(dest="action", required=True, metavar="{import,plot,export}")
    imp = sub.add_parser("import", help="retarget BVH files / folders or AMASS .npz to the body model -> a clip store")
    imp.add_argument("sources", nargs="+", help="BVH files, folders of them (searched recursively), or AMASS .npz files")
    imp.add_argument("out", help="the clip store to write (.h5)")
    imp.add_argument("--params", help=f"steps.mocap parameters: {JSON_OPTION}")
    imp.add_argument("--body", help=f"the body model: a backend name, module:Class, or a `body:` section as {JSON_OPTION} (default: anny)")
    imp.add_argument("--source-body", help="the body model that computes AMASS joints, same forms as --body (SMPL-H: a smplh section)")
    imp.add_argument("--joint-map", help="YAML joint map for a skeleton that is not built in (docs/mocap.md)")
    imp.add_argument("--limit", type=int, help="only the first N files (a quick check)")
    imp.add_argument("--threads", type=int, default=1, help="torch threads (small batched ops run best on 1)")
    pl = sub.add_parser("plot", help="PNG of one frame: source targets vs the body model's joints")
    pl.add_argument("store", help="a clip store (.h5)")
    pl.add_argument("clip", help="clip name (see `slahmr inspect`)")
    pl.add_argument("frame", type=int, help="frame index (negative counts from the end)")
    pl.add_argument("out", help="output .png")
    ex = sub.add_parser("export", help="write one clip of a store as BVH (z-up metres; Blender: Forward Y, Up Z)")
    ex.add_argument("store", help="a clip store (.h5)")
    ex.add_argument("clip", help="clip name")
    ex.add_argument("out", help="output .bvh")
    ex.add_argument("--body", help="the body model the store was fitted with (default: the store's `body` attribute)")
    ex.add_argument("--up", choices=("z", "y"), default="z", help="up axis of the file (default z)")


def run(args) -> int:
    return {"import": _run_import, "plot": _run_plot, "export": _run_export}[args.action](args)


def _run_import(args) -> int:
    import torch  # lazy: torch only for the sub-command that needs it (`slahmr mocap --help` stays fast)

    from .importer import find_sources, import_files  # lazy: the importer imports torch
    from .sources import load_joint_map  # lazy: the sources import torch
    from .store import write_store  # lazy: the store imports torch

    torch.set_num_threads(max(1, args.threads))
    params = step_params("mocap", parse_params_arg(args.params))
    body = body_spec(args.body)
    model = load_body_model(body)
    source_model = load_body_model(body_spec(args.source_body)) if args.source_body else None
    source = load_joint_map(args.joint_map) if args.joint_map else None
    files = find_sources(args.sources)
    if args.limit:
        files = files[: args.limit]
    t0 = time.perf_counter()

    def report(rec) -> None:
        s = rec.result.stats
        print(
            f"{rec.name}: frames={len(rec.result.trans)} fps={rec.result.fps:g} mean_err_mm={s['mean_err_mm']:.1f} "
            f"max_err_mm={s['max_err_mm']:.1f} spine_err_mm={s['spine_err_mm']:.1f} seconds={rec.seconds:.2f}",
            flush=True,
        )

    records = import_files(files, model, params, source=source, source_model=source_model, on_clip=report)
    write_store(
        args.out, records, body_model=model.name, body=body if isinstance(body, dict) else None, fps=params["fps"],
        params=params, inputs={f"source{i}": s for i, s in enumerate(args.sources)},
    )
    n = sum(len(r.result.trans) for r in records)
    means = [r.result.stats["mean_err_mm"] for r in records]
    print(
        f"{len(records)} clips, {n} frames -> {args.out}: mean_err_mm={sum(means) / len(means):.1f} "
        f"max_err_mm={max(r.result.stats['max_err_mm'] for r in records):.1f} seconds={time.perf_counter() - t0:.1f}"
    )
    return 0


def _run_plot(args) -> int:
    from .plot import plot_frame  # lazy: the plot imports torch and matplotlib

    out = plot_frame(args.store, args.clip, args.frame, args.out)
    print(f"wrote {out}")
    return 0


def _run_export(args) -> int:
    import torch  # lazy: torch only for the sub-command that needs it

    from .export import write_body_bvh  # lazy: the exporter imports torch
    from .ik import rest_joints  # lazy: the IK imports torch
    from .store import read_store  # lazy: the store imports torch

    store = read_store(args.store)
    c = store.clip(args.clip)
    if args.body:
        model = load_body_model(body_spec(args.body))
    elif "body" in store.attrs:
        model = load_body_model(store.attrs["body"])
    else:
        raise ConfigError(f"{args.store}: fitted with {store.attrs['body_model']!r}, a custom model: pass --body module:Class")
    with torch.no_grad():
        rest = rest_joints(model, torch.as_tensor(c["shape"], dtype=torch.float64)).cpu().numpy()
    out = write_body_bvh(args.out, c["root_orient"], c["pose_body"], c["trans"], rest, store.row(args.clip)["fps"], up=args.up)
    print(f"wrote {out} ({len(c['trans'])} frames)")
    return 0
