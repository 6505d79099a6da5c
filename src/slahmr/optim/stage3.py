"""Stage 3 of the optimisation: the motion prior (paper §3.3; reference §2.3-2.6).

:func:`fit_stage3` starts from stage 2's per-frame world trajectory, fits the initial floor(s) to
its feet, builds the stage-3 variables (:meth:`~slahmr.optim.motion.MotionScene.init_vars`) and
runs the official outer loop: L-BFGS steps whose loss rolls every track out over the current
horizon, grown by the chunked schedule (:mod:`~slahmr.optim.horizon`). The final result is the
rollout over each whole track, scattered back into the chunk's frames.

Failure handling: a non-finite loss or parameter during the loop restores the last good step
and stops (as stages 1-2). The result then **falls back to stage 2** (flagged, with the reason)
when the initial loss or the final rollout is not finite, when the optimisation raises a
numerical error, when (``fallback.loss``) the stage-3 objective over the whole intervals ends
above its value at stage 2's trajectory (defined where the variables can represent that
trajectory: one frame per segment, started from it), or, if ``fallback.data_ratio`` is set,
when the final 2D data term is much worse than stage 2's on the same frames:
``e3 > data_ratio * e2 + slack_px^2`` with ``e`` the robust 2D error per observed keypoint
coordinate (px², :func:`data_error`).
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
from ..geometry import rotmat_to_rotvec, rotvec_to_rotmat
from ..priors.humor import HumorModel
from ..priors.state import build_states, trans_to_joint, transform_state, pack_state, world_to_aligned
from . import losses
from .floor import canonical_prior_frames, estimate_floors, floor_to_vector, params_to_frame
from .horizon import HorizonSchedule
from .lbfgs import RunLog, run_lbfgs, weighted_total
from .motion import MotionScene, MotionVars, Prediction, is_finite_prediction, represents_trajectory
from .scene import Chunk, hold_outside
from .stages import FitState, world_joints

log = logging.getLogger(__name__)

OFFICIAL_FLOOR = (0.0, 0.5, 0.0)  # the official initial floor vector: the plane y = 0.5


@dataclass
class Stage3Result:
    """Stage 3's result in chunk time (what ``stage3.h5`` holds)."""

    state: FitState  # world per-frame parameters (B,T)
    joints: Tensor  # (B,T,22,3) world
    contacts: Tensor  # (B,T,22) probabilities
    track_mask: Tensor  # (B,T)
    floors: Tensor  # (F,3) official floor vectors
    floor_index: Tensor  # (B,)
    latents: Tensor  # (B,S-1,L)
    horizons: list[int] = field(default_factory=list)  # horizon of each step (index 0: the initial state)
    fallback: bool = False
    fallback_reason: str = ""
    flags: list[str] = field(default_factory=list)
    data_error_px2: float = float("nan")  # final stage-3 2D error per coordinate
    stage2_data_error_px2: float = float("nan")
    max_defect_m: float = 0.0  # segmented formulation: largest mean joint distance at a segment start
    loss: float = float("nan")  # the weighted stage-3 objective at the result (whole intervals)
    stage2_loss: float = float("nan")  # the same at stage 2's trajectory (where representable)
    schedule_log: list = field(default_factory=list)


def stage3_config(cfg: Mapping[str, Any]) -> dict[str, Any]:
    """The effective settings: ``cfg`` with its ``fast`` section merged over it when ``mode == "fast"``."""
    out = {k: v for k, v in cfg.items() if k != "fast"}
    if cfg.get("mode", "full") == "fast":
        for k, v in cfg.get("fast", {}).items():
            out[k] = {**out[k], **v} if isinstance(v, Mapping) and isinstance(out.get(k), Mapping) else v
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


def body_up(root_orient: Tensor, mask: Tensor) -> Tensor:
    """Mean world up direction of the bodies (SMPL's +y axis of the root) over masked frames. (3,)"""
    up = rotvec_to_rotmat(root_orient)[..., :, 1][mask].mean(0)
    return up / up.norm().clamp_min(1e-9)


def initial_floors(chunk: Chunk, joints: Tensor, root_orient: Tensor, cfg: Mapping[str, Any]) -> tuple[Tensor, Tensor]:
    """The initial floor vector(s) (F,3) and each track's floor index (B,).

    ``init: fit`` (default): fitted to stage 2's feet on detected frames, clustered by height
    (:func:`~slahmr.optim.floor.estimate_floors`); ``official``: one floor ``[0, 0.5, 0]``.
    """
    dtype = joints.dtype
    if cfg["init"] == "official":
        return torch.tensor([OFFICIAL_FLOOR], dtype=dtype), torch.zeros(chunk.B, dtype=torch.long)
    detected = chunk.vis == 1
    n, d, idx = estimate_floors(joints, detected, body_up(root_orient, detected), cfg["cluster_gap"], cfg["min_points"])
    return floor_to_vector(n, d), idx


def teacher_forced_contacts(model: HumorModel, scene: MotionScene, v: MotionVars, trans: Tensor, root_orient: Tensor, pose_body: Tensor) -> Tensor:
    """HuMoR's contact probabilities along a given trajectory (B,T) (chunk time): each transition
    decoded from the observed previous state with the posterior-mean latent. (B,T,22); used for
    the stage-2 fallback, whose trajectory is not a rollout."""
    sync = scene.sync
    with torch.no_grad():
        tr, ro, pb = sync.gather(trans), rotvec_to_rotmat(sync.gather(root_orient)), sync.gather(pose_body)
        n, d = scene.floors_of_tracks(v.floors)
        J0 = scene.body.rest_joints(v.shape)[:, 0]
        R, t = canonical_prior_frames(ro[:, 0], tr[:, 0], J0, n, d)
        root_p, trans_p = params_to_frame(R, t, ro, tr, J0)
        joints = scene.body.joints(rotmat_to_rotvec(root_p), pb, trans_p, v.shape[:, None])
        st = build_states(trans_p, root_p, pb, joints, scene.fps)
        z = model.infer(st).post_mean
        A, a = world_to_aligned(st.root_orient[:, :-1], st.trans[:, :-1], model.exact_heading)
        prev = transform_state(st.index(slice(None), slice(None, -1)), A, a, trans_to_joint(st.index(slice(None), 0))[:, None])
        _, logits = model.decode(pack_state(prev), z)
        c = torch.sigmoid(logits)
        c = torch.cat([c[:, :1], c], 1) @ scene.contact_expand
        out, mask = sync.scatter(c)
    return out * mask[..., None]


# ---------------------------------------------------------------------------------------------
# the loop


def optimise(
    scene: MotionScene,
    v0: MotionVars,
    weights: Mapping[str, float],
    cfg: Mapping[str, Any],
    lbfgs: Mapping[str, Any],
    opt_scale: bool,
    desc: str = "stage 3 (motion prior)",
) -> tuple[MotionVars, RunLog, list[int], list]:
    """The official outer loop over the chunked horizon. Returns (vars, log, horizons, schedule log).

    Raises FloatingPointError when the initial loss is not finite.
    """
    v, params = v0.leaves(opt_scale)
    sched = HorizonSchedule.from_config(scene.S, cfg["schedule"])
    n_steps = sched.num_steps if cfg.get("max_steps") is None else min(sched.num_steps, int(cfg["max_steps"]))
    thr = float(cfg["contact_height_threshold"])
    w_pose = float(weights.get("pose_prior", 0.0))
    horizon = {"H": sched.horizon(0)}
    horizons = [horizon["H"]]
    scene.activate_segments(v, 0, horizon["H"])

    def before(step: int) -> bool:
        H = sched.horizon(step)
        changed = scene.activate_segments(v, horizon["H"], H) if H > horizon["H"] else False
        horizon["H"] = H
        return changed

    def after(step: int, terms: Mapping[str, float]) -> bool:
        horizons.append(horizon["H"])
        # the official bookkeeping loss leaves the pose prior out
        return sched.update(step, terms["total"] - w_pose * terms.get("pose_prior", 0.0))

    run = run_lbfgs(
        params, lambda: scene.terms(v, scene.predict(v, horizon["H"]), thr), weights, n_steps, desc=desc,
        lr=lbfgs["lr"], max_iter=lbfgs["max_iter"], history_size=lbfgs["history_size"], tolerance_change=lbfgs["tolerance_change"],
        before_step=before, after_step=after,
    )
    return v.detached(), run, horizons, list(sched.log)


def segment_defect(p: Prediction) -> float:
    """Segmented formulation: the largest mean joint distance (m) between a segment's start and
    the previous segment's prediction of it (0 without segments)."""
    if p.seg_pred is None or not p.seg_mask.any():
        return 0.0
    d = (p.seg_pred.joints - p.seg_start.joints).norm(dim=-1).mean(-1)
    return float(d[p.seg_mask].max())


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
) -> Stage3Result:
    """Run stage 3 on one chunk from stage 2's state; never raises for numerical failures (falls back).

    Args:
        cfg: ``steps.fit.stage3`` (:func:`stage3_config` is applied here); lbfgs: ``steps.fit.lbfgs``
            (``cfg["max_iter"]``, if set, overrides its ``max_iter``).
    """
    cfg = stage3_config(cfg)
    weights = {k: float(w) for k, w in cfg["weights"].items()}
    lb = dict(lbfgs)
    if cfg.get("max_iter") is not None:
        lb["max_iter"] = int(cfg["max_iter"])
    opt_scale = bool(cfg["opt_scale"]) and chunk.opt_scale
    t0 = time.perf_counter()
    s2 = s2.detached()
    j2 = world_joints(body, s2)
    floors, floor_index = initial_floors(chunk, j2, s2.root_orient, cfg["floor"])
    amortise = bool(cfg["amortise_latents"])
    if amortise and not represents_trajectory(cfg["segment_frames"], cfg["segment_init"]):
        log.info("amortise_latents applies with segment_frames 1 and segment_init trajectory only: not used here")
        amortise = False
    scene = MotionScene(
        chunk, body, pose_prior, motion, init_gmm, floor_index, fps=cfg["fps"], sigma=sigma, segment_frames=cfg["segment_frames"],
        segment_init=cfg["segment_init"], anchor_scale=cfg["anchor_scale"], amortise_latents=amortise,
    )
    if abs(chunk.fps - scene.fps) > 0.01 * scene.fps:
        log.warning("chunk at %.2f fps, the motion prior works at %.2f fps: velocities use the prior's rate", chunk.fps, scene.fps)
    v0 = scene.init_vars(s2.trans, s2.root_orient, s2.pose_z, s2.pose_body, s2.shape, s2.log_alpha, floors)
    e2 = data_error(stage2_data_term(chunk, body, s2, sigma), chunk.keypoints, chunk.mask)
    thr = cfg["contact_height_threshold"]
    L2, z2 = float("nan"), v0.latents  # z2: the latents of the start (amortised: the posterior means, not the 0 offsets)
    if scene.represents_trajectory:  # the initial variables are stage 2's trajectory exactly
        with torch.no_grad():
            p2 = scene.predict(v0, scene.S)
            L2, z2 = float(weighted_total(scene.terms(v0, p2, thr), weights)), p2.latents
    flags: list[str] = []
    reason = ""
    run, horizons, slog = RunLog(), [], []
    v = v0
    try:
        v, run, horizons, slog = optimise(scene, v0, weights, cfg, lb, opt_scale)
        if run.diverged:
            flags.append(f"diverged at step {run.diverged_step}; kept the last good step")
        scene.activate_segments(v, horizons[-1] if horizons else 0, scene.S + 1)  # segments never reached
        with torch.no_grad():
            p = scene.predict(v, scene.S)
            t3 = scene.terms(v, p, thr)
            L3 = float(weighted_total(t3, weights))
        e3 = data_error(float(t3["joints2d"]), scene.keypoints, scene.sync.valid)
        defect = segment_defect(p)
        fb = cfg["fallback"]
        if not is_finite_prediction(p) or not math.isfinite(e3) or not math.isfinite(L3):
            reason = "the final rollout is not finite"
        elif fb["loss"] and L3 > L2:  # (never when L2 is NaN: not representable)
            reason = f"stage-3 loss {L3:.4g} ends above its value at stage 2's trajectory ({L2:.4g})"
        elif fb["data_ratio"] is not None and e3 > fb["data_ratio"] * e2 + fb["slack_px"] ** 2:
            reason = f"2D error {e3:.1f} px^2 per coordinate vs stage 2's {e2:.1f} (limit {fb['data_ratio']} x + {fb['slack_px']}^2)"
    except (FloatingPointError, torch.linalg.LinAlgError) as e:
        reason = f"numerical failure: {e}"
        e3, defect, L3 = float("nan"), float("nan"), float("nan")
    if reason:
        log.warning("stage 3 falls back to stage 2: %s", reason)
        flags.append(f"fallback_to_stage2: {reason}")
        contacts = teacher_forced_contacts(motion, scene, v0, s2.trans, s2.root_orient, s2.pose_body)
        state = s2
        joints, mask, floors_out = j2, chunk.mask.clone(), v0.floors
        latents = z2.detach()
    else:
        state, joints, contacts, mask = result_from_prediction(scene, v, p)
        floors_out = v.floors.detach()
        latents = p.latents.detach()
    run.wall_time_s = time.perf_counter() - t0
    state.run = run
    return Stage3Result(
        state=state, joints=joints, contacts=contacts, track_mask=mask, floors=floors_out, floor_index=floor_index,
        latents=latents, horizons=horizons, fallback=bool(reason), fallback_reason=reason, flags=flags,
        data_error_px2=e3, stage2_data_error_px2=e2, schedule_log=slog, max_defect_m=defect, loss=L3, stage2_loss=L2,
    )
