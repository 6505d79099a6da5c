"""Reading and writing the stage artifacts (``stage1.h5``, ``stage2.h5``; schemas in artifacts.py)."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import torch

from .. import InputError, artifacts
from ..evaluation.body_size import stature
from .lbfgs import RunLog
from .scene import Chunk
from .stages import FitState


def _np(x: torch.Tensor, dtype=np.float32) -> np.ndarray:
    return x.detach().cpu().numpy().astype(dtype)


def stage_data(chunk: Chunk, state: FitState, joints: torch.Tensor, stature: np.ndarray) -> dict[str, Any]:
    """The datasets every stage artifact shares (``stature`` (B,): :func:`fitted_stature`)."""
    alpha = float(state.log_alpha.exp())
    data = {
        "track_ids": list(chunk.track_ids),
        "frame_index": chunk.frame_index.astype(np.int64),
        "vis": chunk.vis.numpy().astype(np.int8),
        "root_orient": _np(state.root_orient),
        "trans": _np(state.trans),
        "pose_body": _np(state.pose_body),
        "pose_latent": _np(state.pose_z),
        "shape": _np(state.shape),
        "stature": np.asarray(stature, np.float32),
        "alpha": np.float64(alpha),
        "joints": _np(joints),
        "cam_R": _np(chunk.cam_R),
        "cam_t": _np(chunk.cam_t * alpha),
        "intrins": _np(chunk.intrins),
    }
    for k, v in state.run.history.items():
        data[f"losses/{k}"] = np.asarray(v, dtype=np.float64)
    return data


def stage_attrs(stage: int, chunk: Chunk, run: RunLog, body_backend: str, pose_prior: str, flags: list[str]) -> dict:
    return {
        "stage": stage,
        "steps": run.steps,
        "evaluations": run.evaluations,
        "wall_time_s": run.wall_time_s,
        "diverged": run.diverged,
        "diverged_step": run.diverged_step,
        "converged": run.converged,
        "opt_scale": run.opt_scale,
        "body_backend": body_backend,
        "pose_prior": pose_prior,
        "fps": chunk.fps,
        "width": chunk.width,
        "height": chunk.height,
        "dropped_tracks": dict(chunk.dropped),
        "flags": list(flags),
        "ground": dict(run.ground),
    }


def fitted_stature(body, shape: torch.Tensor) -> np.ndarray:
    """(B,) rest-mesh stature of each shape (m), NaN for a backend without a mesh."""
    try:
        with torch.no_grad():
            return stature(body, shape).double().numpy()
    except InputError:
        return np.full(shape.shape[0], np.nan)


def state_from_artifact(art: artifacts.Artifact, dtype=torch.float32) -> FitState:
    """The fitted state stored in a stage artifact (to start the next stage from it)."""

    def t(name):
        return torch.as_tensor(np.asarray(art[name]), dtype=dtype)

    return FitState(
        root_orient=t("root_orient"),
        trans=t("trans"),
        pose_z=t("pose_latent"),
        pose_body=t("pose_body"),
        shape=t("shape"),
        log_alpha=torch.log(torch.as_tensor(float(art["alpha"]), dtype=dtype)),
    )


def stage3_data(chunk: Chunk, res, stature: np.ndarray) -> dict[str, Any]:
    """The datasets of ``stage3.h5`` (a :class:`~slahmr.optim.stage3.Stage3Result`)."""
    data = stage_data(chunk, res.state, res.joints, stature)
    data.update(
        {
            "contacts": _np(res.contacts),
            "track_mask": res.track_mask.numpy().astype(bool),
            "floor_planes": _np(res.floors),
            "floor_ground": res.floor_ground.numpy().astype(bool),
            "floor_index": res.floor_index.numpy().astype(np.int64),
            "latent_motion": _np(res.latents),
            "horizon": np.asarray(res.horizons, dtype=np.int64),
        }
    )
    return data


def stage3_attrs(chunk: Chunk, res, body_backend: str, pose_prior: str, motion_prior: str, mode: str) -> dict:
    attrs = stage_attrs(3, chunk, res.state.run, body_backend, pose_prior, res.flags)
    attrs.update(
        {
            "mode": mode,
            "motion_prior": motion_prior,
            "fallback": bool(res.fallback),
            "fallback_reason": res.fallback_reason,
            "fallbacks": int(res.fallback),
            "data_error_px2": float(res.data_error_px2),
            "stage2_data_error_px2": float(res.stage2_data_error_px2),
            "max_defect_m": float(res.max_defect_m),
            "loss": float(res.loss),
            "stage2_loss": float(res.stage2_loss),
            "schedule_log": [list(e) for e in res.schedule_log],
        }
    )
    return attrs


def write_stage(
    path: str | Path,
    stage: int,
    data: Mapping[str, Any],
    attrs: Mapping[str, Any],
    params: Mapping[str, Any],
    inputs: Mapping[str, str | Path],
) -> artifacts.Artifact:
    step = f"stage{stage}"
    artifacts.write(path, step, data, attrs, params=params, inputs=inputs)
    return artifacts.read(path, step)
