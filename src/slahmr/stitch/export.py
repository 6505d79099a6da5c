"""The exports of a stitched sequence (``results/<dataset>/<seq>/stitched/``): the last stage's
``world_results_<stage>.npz``, ``bvh/<track>.bvh`` with ``bvh/world.json`` and ``camera.glb``, as
:mod:`slahmr.evaluation.export_cli` writes them for a chunk, from ``stitch.h5`` (one world, one
floor: the BVH world is the first window's floor)."""

from __future__ import annotations

import functools
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .. import InputError, artifacts
from ..evaluation.export import make_world_results, write_world_results
from ..evaluation.export_cli import (
    _shape_values,
    bvh_world,
    camera_track,
    stage_floor,
    write_bvh_files,
)
from ..evaluation.gltf import ZUP_TO_GLTF, write_glb
from ..evaluation.phases import PHASES, Phase, read_phase

OUTPUTS = ("npz", "bvh", "camera")


def stitched_phase(stage: str) -> Phase:
    """The exported phase of ``stage`` (``stage3``), read from ``stitch.h5``."""
    p = next(p for p in PHASES if p.stage == stage and p.fitted)
    return Phase(f"{p.name}, stitched", p.export, "stitch", p.joints_key, p.params_prefix, p.cameras, p.fitted)


def export_stitched(stitch: str | Path, frames: str | Path, out_dir: str | Path, *, body_cfg: Mapping[str, Any] | None = None,
                    outputs: Sequence[str] = OUTPUTS, body=None) -> list[Path]:
    """Write the ``outputs`` of a stitched sequence under ``out_dir``; returns the written paths."""
    unknown = set(outputs) - set(OUTPUTS)
    if unknown:
        raise InputError(f"unknown stitched outputs {sorted(unknown)}; known: {list(OUTPUTS)}")
    art = artifacts.read(stitch, "stitch")
    fr = artifacts.read(frames, "frames")
    d = read_phase(art, stitched_phase(str(art.attrs["stage"])))
    backend = str(art.attrs["body_backend"])
    ids = [str(x) for x in art["track_ids"]]
    fps = float(art.attrs["fps"])
    out_dir = Path(out_dir)

    @functools.cache
    def get_body():
        import torch

        from ..body import load_body_model

        m = (body if body is not None else load_body_model(body_cfg or {})).to(torch.float64)
        if getattr(m, "name", None) != backend:
            raise InputError(f"{art.path}: fitted with body model {backend!r}, the export has {getattr(m, 'name', '?')!r}")
        return m

    written = []
    world = bvh_world(art)
    if "npz" in outputs:
        fl = stage_floor(art)
        res = make_world_results(
            trans=d.params["trans"], root_orient=d.params["root_orient"], pose_body=d.params["pose_body"],
            shape=_shape_values(d, backend, get_body), cam_R=d.cam_R, cam_t=d.cam_t, intrins=d.intrins, track_mask=d.track_mask,
            joints=d.joints, track_ids=art["track_ids"], frame_names=np.asarray(fr["file_name"])[art["frame_index"]], fps=fps,
            phase=d.phase.export, body_model=backend, world_scale=d.alpha, floor_plane=None if fl is None else fl[0] * fl[1],
        )  # fmt: skip
        written.append(write_world_results(out_dir / f"world_results_{d.phase.export}.npz", res))
    if "bvh" in outputs:
        written += write_bvh_files(d, world, get_body(), ids, fps, out_dir)
    if "camera" in outputs:
        gltf_world = np.eye(4)
        gltf_world[:3] = ZUP_TO_GLTF @ world.matrix[:3]
        written.append(write_glb(out_dir / "camera.glb", gltf_world, fps, camera=camera_track(d, art)))
    return written
