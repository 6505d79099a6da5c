"""Import motion files (BVH, AMASS ``.npz``) into a clip store, one clip per file."""

from __future__ import annotations

import logging
import os
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from .. import InputError
from ..body.base import BodyModel
from ..frames import natural_key
from .amass import read_amass, resample_amass
from .bvh import read_bvh
from .ik import call_model
from .retarget import DIRECT, SourceClip, bvh_targets, mocap_params, retarget
from .sources import SourceSet, detect, labels_for
from .store import ClipRecord, write_store

log = logging.getLogger(__name__)

EXTS = (".bvh", ".npz")
AMASS_LICENCE = "AMASS licence (non-commercial research; see amass.is.tue.mpg.de); check the source dataset's terms"


def find_sources(paths: Sequence[str | os.PathLike]) -> list[Path]:
    """Motion files under ``paths`` (files, or folders searched recursively), natural-sorted per folder."""
    out: list[Path] = []
    for p in map(Path, paths):
        if p.is_dir():
            found = sorted((f for f in p.rglob("*") if f.is_file() and f.suffix.lower() in EXTS), key=lambda f: natural_key(str(f.relative_to(p))))
            if not found:
                raise InputError(f"{p}: no .bvh or .npz files in this folder")
            out += found
        elif p.is_file():
            if p.suffix.lower() not in EXTS:
                raise InputError(f"{p}: not a .bvh or AMASS .npz file")
            out.append(p)
        else:
            raise InputError(f"{p}: not found")
    return out


def clip_names(files: Sequence[Path]) -> list[str]:
    """Group names: the file stems; where stems repeat, the path from the files' common folder (``a__b``)."""
    stems = [f.stem for f in files]
    if len(set(stems)) == len(stems):
        return stems
    common = Path(os.path.commonpath([str(f.resolve().parent) for f in files]))
    return ["__".join(f.resolve().relative_to(common).with_suffix("").parts) if stems.count(s) > 1 else s for f, s in zip(files, stems)]


def import_bvh(path: Path, model: BodyModel, params: dict[str, Any], source: SourceSet | None = None) -> tuple[SourceSet, SourceClip]:
    motion = read_bvh(path)
    src = source or detect(motion.skeleton.names, str(path))
    missing = sorted(src.required - set(motion.skeleton.names))
    if missing:
        raise InputError(f"{path}: skeleton lacks joints of the {src.name!r} joint map: {missing}")
    return src, bvh_targets(motion, src, fps=params["fps"])


def import_amass(path: Path, model: BodyModel, params: dict[str, Any], source_model: BodyModel | None) -> tuple[SourceSet, SourceClip]:
    """AMASS: the source body model's joints (all 22 are direct targets)."""
    if source_model is None:
        raise InputError(f"{path}: an AMASS file needs the source body model (SMPL-H) to compute its joints; pass --source-model")
    motion = read_amass(path)
    ro, pb, tr = resample_amass(motion, params["fps"])
    S = source_model.num_shape
    betas = np.zeros(S)
    betas[: min(S, motion.betas.size)] = motion.betas[:S]
    dt = torch.float64
    with torch.no_grad():
        X = call_model(source_model, "joints", *(torch.from_numpy(np.asarray(a, float)) for a in (ro, pb, tr, betas)))
    X = X.to(dt).cpu().numpy()
    src = SourceSet(
        name="amass", direct={}, spine=(), unit_m=1.0, up="z", licence=AMASS_LICENCE,
        attribution="AMASS (Mahmood et al., ICCV 2019); retargeted by slahmr (changed)",
    )
    clip = SourceClip(
        targets=X, kinds=np.full(22, DIRECT, np.int8), spine=np.zeros((len(X), 0, 3)), fps=params["fps"],
        source_fps=motion.fps, source_frames=motion.num_frames,
    )
    return src, clip


def import_files(
    files: Sequence[Path],
    model: BodyModel,
    params: dict[str, Any] | None = None,
    *,
    source: SourceSet | None = None,
    source_model: BodyModel | None = None,
    on_clip: Callable[[ClipRecord], None] | None = None,
) -> list[ClipRecord]:
    """Retarget every file; ``on_clip`` is called after each (e.g. to print its errors)."""
    p = mocap_params(params)
    records = []
    for f, name in zip(files, clip_names(files)):
        t0 = time.perf_counter()
        if f.suffix.lower() == ".npz":
            src, clip = import_amass(f, model, p, source_model)
        else:
            src, clip = import_bvh(f, model, p, source)
        res = retarget(model, clip, p)
        lab = labels_for(src, f)
        rec = ClipRecord(
            name=name,
            source=str(f),
            source_set=src.name,
            licence=src.licence,
            attribution=src.attribution,
            result=res,
            content=lab.content,
            style=lab.style,
            source_fps=clip.source_fps,
            dropped_first_frame=clip.dropped_first_frame,
            seconds=time.perf_counter() - t0,
        )
        records.append(rec)
        if on_clip:
            on_clip(rec)
    return records


def import_to_store(
    paths: Sequence[str | os.PathLike],
    out: str | os.PathLike,
    model: BodyModel,
    params: dict[str, Any] | None = None,
    *,
    body: dict[str, Any] | None = None,
    **kw: Any,
) -> list[ClipRecord]:
    """Find, retarget and store: ``paths`` (files/folders) -> one clip store ``out``.

    ``body`` is the model's ``body:`` section, kept in the store so it can be rebuilt.
    """
    p = mocap_params(params)
    files = find_sources(paths)
    records = import_files(files, model, p, **kw)
    inputs = {f"source{i}": path for i, path in enumerate(paths)}
    write_store(out, records, body_model=model.name, fps=p["fps"], params=p, inputs=inputs, body=body)
    return records
