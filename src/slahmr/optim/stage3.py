"""Stage 3 of the optimisation: the motion prior (paper §3.3; reference §2.3-2.6).

:func:`fit_stage3` starts from stage 2's per-frame world trajectory, fits the initial floor(s) to
its feet (:func:`~slahmr.optim.floor.initial_floors`), builds the problem
(:class:`~slahmr.optim.motion.MotionScene` and its variables at stage 2's trajectory), runs the
solver (:func:`~slahmr.optim.motion_solver.optimise`, ``steps.fit.stage3.solver``: L-BFGS over
the chunked horizon, or Levenberg-Marquardt, :mod:`~slahmr.optim.motion_lm`) and
evaluates the result over each whole track, scattered back into the chunk's frames.

Failure handling: a non-finite loss or parameter during the loop restores the last good step
and stops (as stages 1-2). The result then **falls back to stage 2** (flagged, with the reason)
when the initial loss or the final prediction is not finite, when the optimisation raises a
numerical error, when (``fallback.loss``) the stage-3 objective over the whole intervals ends
above its value at stage 2's trajectory (defined where the variables represent that trajectory:
the default objective), or, if ``fallback.data_ratio`` is set, when the final 2D data term is
much worse than stage 2's on the same frames: ``e3 > data_ratio * e2 + slack_px^2`` with ``e``
the robust 2D error per observed keypoint coordinate (px², :func:`data_error`).
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import torch
from torch import Tensor

from ..body.base import BodyModel
from ..geometry import rotmat_to_rotvec
from ..priors.humor import HumorModel
from . import losses
from .floor import floor_to_vector, ground_floors, initial_floors
from .ground import ground_summary
from .lbfgs import RunLog, weighted_total
from .motion import MotionScene, Prediction, is_finite_prediction
from .motion_solver import optimise
from .motion_states import MotionVars
from .scene import Chunk, hold_outside
from .stages import FitState, StageGround, scale_is_free, world_joints

log = logging.getLogger(__name__)


@dataclass
class Stage3Result:
    """Stage 3's result in chunk time (what ``stage3.h5`` holds)."""

    state: FitState  # world per-frame parameters (B,T)
    joints: Tensor  # (B,T,22,3) world
    contacts: Tensor  # (B,T,22) probabilities
    track_mask: Tensor  # (B,T)
    floors: Tensor  # (F,3) official floor vectors
    floor_index: Tensor  # (B,)
    floor_ground: Tensor  # (F,) bool: the floor is alpha x the scene's ground
    latents: Tensor  # (B,S-1,L)
    horizons: list[int] = field(default_factory=list)  # horizon of each step (index 0: the initial state)
    fallback: bool = False
    fallback_reason: str = ""
    flags: list[str] = field(default_factory=list)
    data_error_px2: float = float("nan")  # final stage-3 2D error per coordinate
    stage2_data_error_px2: float = float("nan")
    max_defect_m: float = 0.0  # default objective: largest mean joint distance between a state and its decoded prediction
    loss: float = float("nan")  # the weighted stage-3 objective at the result (whole intervals)
    stage2_loss: float = float("nan")  # the same at stage 2's trajectory (where representable)
    schedule_log: list = field(default_factory=list)


def _merged(base: Mapping[str, Any], over: Mapping[str, Any], defaults: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """``over`` merged over ``base`` one level deep (a mapping such as ``weights`` key by key);
    with ``defaults``, only over the settings ``base`` leaves at their default (a changed one wins)."""
    def free(value: Any, default: Any) -> bool:
        return defaults is None or value == default

    out = dict(base)
    for k, v in over.items():
        if isinstance(v, Mapping) and isinstance(out.get(k), Mapping):
            d = (defaults or {}).get(k) or {}
            out[k] = {**out[k], **{kk: vv for kk, vv in v.items() if free(out[k].get(kk), d.get(kk))}}
        elif free(out.get(k), (defaults or {}).get(k)):
            out[k] = v
    return out


def stage3_config(cfg: Mapping[str, Any], objective: str | None = None) -> dict[str, Any]:
    """The effective settings: with ``objective == "default"`` the ``default_objective`` block
    merged over those of ``cfg`` still at their schema default (its solver: docs/optimisation.md,
    "Stage-3 solver"; a setting the user changed wins), then the ``fast`` overrides when
    ``mode == "fast"``; each merge one level deep (a mapping such as ``weights`` or ``schedule``
    key by key). The official objective (or None) takes ``cfg`` as it is."""
    out = {k: v for k, v in cfg.items() if k not in ("fast", "default_objective")}
    if objective == "default":
        from ..config import step_params

        out = _merged(out, cfg.get("default_objective", {}), step_params("fit", {})["stage3"])
    if cfg.get("mode", "full") == "fast":
        out = _merged(out, cfg.get("fast", {}))
    return out


# ---------------------------------------------------------------------------------------------
# helpers


def data_error(joints2d: float | Tensor, keypoints: Tensor, mask: Tensor) -> float:
    """The robust 2D term divided by its weight mass ``sum(conf^2) * 2``: px² per observed coordinate."""
    conf = keypoints[..., 2] * mask[..., None].to(keypoints.dtype)
    mass = 2.0 * float((conf * conf).sum())
    return float(joints2d) / mass if mass > 0 else 0.0


def stage2_data_term(chunk: Chunk, body: BodyModel, s2: FitState, sigma: float) -> float:
    """Stage 2's robust 2D term over the track intervals (the reference of the fallback test)."""
    with torch.no_grad():
        kp = body.keypoints(s2.root_orient, s2.pose_body, s2.trans, s2.shape[:, None])
        return float(losses.reprojection(kp, chunk.keypoints, chunk.cam_R, chunk.cam_t, chunk.intrins, s2.log_alpha.exp(), sigma, chunk.mask))


def teacher_forced_contacts(model: HumorModel, scene: MotionScene, v: MotionVars, trans: Tensor, root_orient: Tensor, pose_body: Tensor) -> Tensor:
    """HuMoR's contact probabilities along a given trajectory (B,T) (chunk time): each transition
    decoded from the observed previous state with the posterior-mean latent. (B,T,22); used for
    the stage-2 fallback, whose trajectory is not a rollout."""
    states, _, _ = scene.states.trajectory_states(trans, root_orient, pose_body, v.shape, v.floors)
    with torch.no_grad():
        c = torch.sigmoid(model.teacher_forced_logits(states))
        c = torch.cat([c[:, :1], c], 1) @ scene.contact_expand
        out, mask = scene.sync.scatter(c)
    return out * mask[..., None]


def decoded_defect(p: Prediction) -> float:
    """Default objective: the largest mean joint distance (m) between a frame's state and its
    prediction decoded from the previous frame's state (0 with the official objective)."""
    if p.decoded is None or not p.decoded_mask.any():
        return 0.0
    d = (p.decoded.joints - p.decoded_target.joints).norm(dim=-1).mean(-1)
    return float(d[p.decoded_mask].max())


def result_from_prediction(scene: MotionScene, v: MotionVars, p: Prediction) -> tuple[FitState, Tensor, Tensor, Tensor]:
    """Chunk-time world parameters, joints, contacts and track mask of a full-horizon prediction."""
    sync = scene.sync
    with torch.no_grad():
        root, mask = sync.scatter(rotmat_to_rotvec(p.root_R_w))
        trans, _ = sync.scatter(p.trans_w)
        pose, _ = sync.scatter(p.pose_body)
        joints, _ = sync.scatter(p.joints_w)
        contacts, _ = sync.scatter(p.contacts @ scene.contact_expand)
        root, trans, pose, joints = (hold_outside(x, mask) for x in (root, trans, pose, joints))
        pose_z = scene.pose_prior.encode(pose)
    state = FitState(root, trans, pose_z, pose, v.shape.detach().clone(), v.log_alpha.detach().clone())
    return state, joints, contacts * mask[..., None], mask


@dataclass
class _Final:
    """The solver's result evaluated over every track's whole interval."""

    p: Prediction | None = None
    loss: float = float("nan")  # the weighted objective
    data_error_px2: float = float("nan")
    max_defect_m: float = float("nan")


def _fallback_reason(final: _Final, stage2_loss: float, stage2_data_error: float, fb: Mapping[str, Any]) -> str:
    """Why the result is rejected for stage 2's ("" if it is kept; module docstring)."""
    e3, L3 = final.data_error_px2, final.loss
    if not is_finite_prediction(final.p) or not math.isfinite(e3) or not math.isfinite(L3):
        return "the final rollout is not finite"
    if fb["loss"] and L3 > stage2_loss:  # (never when stage2_loss is NaN: not representable)
        return f"stage-3 loss {L3:.4g} ends above its value at stage 2's trajectory ({stage2_loss:.4g})"
    if fb["data_ratio"] is not None and e3 > fb["data_ratio"] * stage2_data_error + fb["slack_px"] ** 2:
        return f"2D error {e3:.1f} px^2 per coordinate vs stage 2's {stage2_data_error:.1f} (limit {fb['data_ratio']} x + {fb['slack_px']}^2)"
    return ""


def stage3_floors(chunk: Chunk, joints: Tensor, s2: FitState, cfg: Mapping[str, Any], ground: StageGround) -> tuple[Tensor, Tensor, Tensor]:
    """The initial floors (F,3) official vectors, each track's floor (B,) and which floors are the
    scene's ground (F,) bool: with a ground, the floors on it (:func:`~slahmr.optim.floor.ground_floors`
    at stage 2's alpha; the problem then ties them to alpha, ``MotionStates.set_ground``), else the
    floors fitted to stage 2's feet (:func:`~slahmr.optim.floor.initial_floors`, none on the ground).

    Args:
        joints (B,T,22,3): stage 2's world joints; s2: stage 2's state; cfg: ``steps.fit.stage3.floor``.
    """
    if ground.ground is None:
        floors, index = initial_floors(chunk, joints, s2.root_orient, cfg)
        return floors, index, torch.zeros(floors.shape[0], dtype=torch.bool)
    n_g, d_g = ground.tensors(joints.dtype)
    n, offs, index, on = ground_floors(joints, chunk.vis == 1, n_g, s2.alpha * d_g, cfg["cluster_gap"], cfg["min_points"])
    return floor_to_vector(n, offs), index, on


# ---------------------------------------------------------------------------------------------
# the stage


def fit_stage3(
    chunk: Chunk,
    body: BodyModel,
    pose_prior: Any,
    motion: HumorModel,
    init_gmm: Any,
    s2: FitState,
    cfg: Mapping[str, Any],
    lbfgs: Mapping[str, Any],
    sigma: float,
    *,
    objective: str,
    ground: StageGround | None = None,
) -> Stage3Result:
    """Run stage 3 on one chunk from stage 2's state; never raises for numerical failures (falls back).

    Args:
        cfg: ``steps.fit.stage3`` (:func:`stage3_config` with ``objective`` is applied here); lbfgs: ``steps.fit.lbfgs``
            (``cfg["max_iter"]``, if set, overrides its ``max_iter``); sigma: ``steps.fit.sigma_px``;
            objective: ``steps.fit.objective`` (``default`` or ``official``); ground: the scene's
            ground (default objective: the floor of the people on it is alpha x the ground,
            :func:`~slahmr.optim.floor.ground_floors`; elsewhere the floors fitted to stage 2's feet).
    """
    cfg = stage3_config(cfg, objective)
    weights = {k: float(w) for k, w in cfg["weights"].items()}
    lb = dict(lbfgs)
    if cfg.get("max_iter") is not None:
        lb["max_iter"] = int(cfg["max_iter"])
    opt_scale = scale_is_free(chunk, cfg)
    t0 = time.perf_counter()
    s2 = s2.detached()
    j2 = world_joints(body, s2)
    g = ground or StageGround()
    use_ground = objective != "official" and g.ground is not None
    floors, floor_index, on_ground = stage3_floors(chunk, j2, s2, cfg["floor"], g if use_ground else StageGround())
    scene = MotionScene(
        chunk, body, pose_prior, motion, init_gmm, floor_index, objective=objective, fps=cfg["fps"], sigma=sigma,
        contact_threshold=cfg["contact_height_threshold"],
    )
    if use_ground:
        scene.states.set_ground(*g.tensors(j2.dtype), on_ground)
    if abs(chunk.fps - scene.fps) > 0.01 * scene.fps:
        log.warning("chunk at %.2f fps, the motion prior works at %.2f fps: velocities use the prior's rate", chunk.fps, scene.fps)
    v0 = scene.init_vars(s2.trans, s2.root_orient, s2.pose_z, s2.pose_body, s2.shape, s2.log_alpha, floors)
    e2 = data_error(stage2_data_term(chunk, body, s2, sigma), chunk.keypoints, chunk.mask)
    L2, z2 = float("nan"), v0.latents  # z2: the latents of the start (default: the posterior means, not the 0 offsets)
    if scene.represents_trajectory:  # the initial variables are stage 2's trajectory exactly
        with torch.no_grad():
            p2 = scene.predict(v0, scene.S)
            L2, z2 = float(weighted_total(scene.terms(v0, p2), weights)), p2.latents
    flags: list[str] = []
    run, horizons, slog, v, final = RunLog(), [], [], v0, _Final()
    try:
        v, run, horizons, slog = optimise(
            scene, v0, weights, cfg["schedule"], cfg.get("max_steps"), lb, opt_scale, variable_scale=cfg.get("variable_scale"),
            fixed=tuple(cfg.get("fixed", ())),
            solver=cfg.get("solver", "lbfgs"), lm=cfg.get("lm"),
        )
        if run.diverged:
            flags.append(f"diverged at step {run.diverged_step}; kept the last good step")
        with torch.no_grad():
            p = scene.predict(v, scene.S)
            t3 = scene.terms(v, p)
            final = _Final(p, float(weighted_total(t3, weights)), data_error(float(t3["joints2d"]), scene.keypoints, scene.sync.valid), decoded_defect(p))
        reason = _fallback_reason(final, L2, e2, cfg["fallback"])
    except (FloatingPointError, torch.linalg.LinAlgError) as e:
        reason = f"numerical failure: {e}"
    if reason:
        log.warning("stage 3 falls back to stage 2: %s", reason)
        flags.append(f"fallback_to_stage2: {reason}")
        contacts = teacher_forced_contacts(motion, scene, v0, s2.trans, s2.root_orient, s2.pose_body)
        state, joints, mask, floors_out, latents = s2, j2, chunk.mask.clone(), v0.floors, z2.detach()
    else:
        state, joints, contacts, mask = result_from_prediction(scene, v, final.p)
        floors_out, latents = scene.states.floor_vectors(v).detach(), final.p.latents.detach()
    run.wall_time_s = time.perf_counter() - t0
    run.opt_scale = opt_scale
    why = "" if use_ground else (g.reason if objective != "official" else "the official objective has no ground")
    run.ground = ground_summary(g.ground, why, objective != "official", use_ground, alpha_start=s2.alpha)
    state.run = run
    return Stage3Result(
        state=state, joints=joints, contacts=contacts, track_mask=mask, floors=floors_out, floor_index=floor_index, floor_ground=on_ground,
        latents=latents, horizons=horizons, fallback=bool(reason), fallback_reason=reason, flags=flags,
        data_error_px2=final.data_error_px2, stage2_data_error_px2=e2, schedule_log=slog, max_defect_m=final.max_defect_m,
        loss=final.loss, stage2_loss=L2,
    )
