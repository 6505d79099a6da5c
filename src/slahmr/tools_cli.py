"""Tool commands: ``slahmr schema`` and ``slahmr inspect``."""

from __future__ import annotations

import json

import h5py
import numpy as np

from . import ArtifactError, artifacts


def add_schema_arguments(p) -> None:
    p.add_argument("--markdown", action="store_true", help="the full reference as Markdown (docs/artifacts.md)")
    p.add_argument("--step", help="only this step's schema")


def run_schema(args) -> int:
    if args.markdown:
        print(artifacts.markdown(), end="")
        return 0
    chosen = {args.step: artifacts.get_schema(args.step)} if args.step else artifacts.schemas()  # unknown: ArtifactError
    for name, s in chosen.items():
        print(f"{name}.h5  v{s.version}: {s.doc}")
        for f in s.fields:
            print(f"  {f.name:<28} {f.dtype:<8} {artifacts._fmt_shape(f.shape):<16} {f.unit:<6} {f.doc}")
    return 0


def add_inspect_arguments(p) -> None:
    p.add_argument("path", help="an artifact (.h5)")
    p.add_argument("--step", help="schema to validate against (default: the file's slahmr_step attribute)")


def run_inspect(args) -> int:
    step = args.step
    if step is None:
        try:
            with h5py.File(args.path, "r") as h:
                step = h.attrs.get("slahmr_step")
        except OSError as e:
            raise ArtifactError(f"{args.path}: cannot open as HDF5: {e}") from None
        if not step:
            raise ArtifactError(f"{args.path}: no slahmr_step attribute; not a slahmr artifact")
    art = artifacts.read(args.path, step)
    print(f"{art.path}  [{step} v{art.schema.version}, valid]")
    print("dims: " + ", ".join(f"{k}={v}" for k, v in art.dims.items()))
    for name, arr in art.data.items():
        extra = ""
        if arr.dtype.kind in "fiu" and arr.size:
            extra = f" min={np.min(arr):.4g} max={np.max(arr):.4g}"
        print(f"  {name:<28} {str(arr.dtype):<8} {str(arr.shape):<16}{extra}")
    for k, v in art.attrs.items():
        print(f"  @{k} = {v}")
    prov = dict(art.provenance)
    print("provenance: " + json.dumps({k: prov[k] for k in sorted(prov) if k != "params"}))
    print("params: " + json.dumps(prov.get("params", {}), sort_keys=True))
    return 0
