"""Stages 1 and 2 of the optimisation (paper §3.1-3.2; reference §2.3).

* Stage 1, *root fit*: root orientation and translation of all people jointly, against the 2D
  keypoints with joint smoothness. Pose and shape are fixed, so the body-frame keypoints and joints
  are computed once and every evaluation is a rigid transform plus a projection.
* Stage 2, *smooth fit*: adds shape, body pose (through the pose prior's variable) and the camera
  scale alpha (log-parameterised, so it stays positive; fixed for static, rotation-only or metric
  cameras).

Shapes: ``B`` people, ``T`` frames, ``S`` shape size, ``D`` pose-variable size.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol

import torch
from torch import Tensor

from ..body.base import BodyModel
from ..geometry import camera_centers, rotvec_to_rotmat
from . import losses
from .ground import Ground, GroundAlpha, foot_heights, ground_alpha, ground_contact, ground_summary, rescale_world
from .lbfgs import RunLog, run_lbfgs
from .scene import Chunk, hold_outside, tracker_params, world_init

log = logging.getLogger(__name__)


class PosePrior(Protocol):
    """What the stages need from a pose prior: a variable, its decoding and its energy."""

    def encode(self, pose_body: Tensor) -> Tensor:  # (...,21,3) -> (...,D)
        ...

    def decode(self, z: Tensor) -> Tensor:  # (...,D) -> (...,21,3)
        ...

    def energy(self, z: Tensor) -> Tensor:  # (...,D) -> (...)
        ...


@dataclass
class FitState:
    """World-frame parameters of all people of a chunk after a stage."""

    root_orient: Tensor  # (B,T,3)
    trans: Tensor  # (B,T,3)
    pose_z: Tensor  # (B,T,D) pose-prior variable
    pose_body: Tensor  # (B,T,21,3) decoded
    shape: Tensor  # (B,S)
    log_alpha: Tensor  # () camera scale, log
    run: RunLog = field(default_factory=RunLog)

    @property
    def alpha(self) -> float:
        return float(self.log_alpha.exp())

    def detached(self) -> FitState:
        d = {k: getattr(self, k).detach().clone() for k in ("root_orient", "trans", "pose_z", "pose_body", "shape", "log_alpha")}
        return FitState(**d, run=self.run)


def _param(x: Tensor) -> Tensor:
    """A fresh, contiguous leaf tensor to optimise (L-BFGS flattens gradients with ``view``)."""
    return x.detach().clone().contiguous().requires_grad_()


def _rigid(points_local: Tensor, J0: Tensor, root_orient: Tensor, trans: Tensor) -> Tensor:
    """``R_root (p - J0) + J0 + trans`` for body-frame points (B,T,K,3) (root rotation about J0)."""
    R = rotvec_to_rotmat(root_orient)  # (B,T,3,3)
    c = J0[:, None, None, :]
    return torch.einsum("btij,btkj->btki", R, points_local - c) + c + trans[..., None, :]


def initial_state(chunk: Chunk, body: BodyModel, prior: PosePrior) -> tuple[FitState, dict[str, Tensor]]:
    """World initialisation at alpha = 1 and the two baseline phases.

    The tracker's SMPL-convention parameters are first put onto the backend
    (:func:`~slahmr.optim.scene.tracker_params`), at the mean shape. Returns the initial state and
    ``{"phalp_joints": (B,T,22,3) camera-frame tracker joints, "init_joints": (B,T,22,3) world
    joints of the initialisation}``.
    """
    dtype = chunk.keypoints.dtype
    B = chunk.B
    shape = body.mean_shape().to(dtype).expand(B, -1).clone()
    J0 = body.rest_joints(shape)[:, 0, :]
    with torch.no_grad():
        croot, pose_cam, cpelvis = tracker_params(chunk, body)
        z = prior.encode(pose_cam)
        pose = prior.decode(z)
        root, trans = world_init(chunk, croot, cpelvis, J0)
        phalp = body.joints(croot, pose_cam, cpelvis - J0[:, None], shape[:, None])
        init = body.joints(root, pose, trans, shape[:, None])
    state = FitState(root, trans, z, pose, shape, torch.zeros((), dtype=dtype))
    return state, {"phalp_joints": phalp, "init_joints": init}


def scale_is_free(chunk: Chunk, cfg: Mapping[str, Any]) -> bool:
    """Whether a stage optimises alpha: its ``opt_scale`` setting and the cameras allow it (never
    for static, rotation-only or metric cameras). The one place this is decided; the stage records
    it in its :class:`~slahmr.optim.lbfgs.RunLog` (``opt_scale``) for the artifact."""
    return bool(cfg["opt_scale"]) and chunk.opt_scale


def _weights(cfg: Mapping[str, Any]) -> dict[str, float]:
    return {k: float(v) for k, v in cfg["weights"].items()}


def fit_stage1(chunk: Chunk, body: BodyModel, state: FitState, cfg: Mapping[str, Any], lbfgs: Mapping[str, Any], sigma: float) -> FitState:
    """Root fit: optimise ``root_orient`` and ``trans`` (B,T,3) with pose, shape and alpha fixed."""
    mask = chunk.mask
    s = state.detached()
    with torch.no_grad():
        zero = torch.zeros_like(s.root_orient)
        shape = s.shape[:, None]
        kp_local = body.keypoints(zero, s.pose_body, zero, shape)  # (B,T,17,3) body frame
        j_local = body.joints(zero, s.pose_body, zero, shape)  # (B,T,22,3)
        J0 = body.rest_joints(s.shape)[:, 0, :]
    root, trans = _param(s.root_orient), _param(s.trans)
    alpha = s.log_alpha.exp()

    def terms():
        kp = _rigid(kp_local, J0, root, trans)
        joints = _rigid(j_local, J0, root, trans)
        return {
            "joints2d": losses.reprojection(kp, chunk.keypoints, chunk.cam_R, chunk.cam_t, chunk.intrins, alpha, sigma, mask),
            "joints3d_smooth": losses.joint_smoothness(joints, mask),
        }

    run = run_lbfgs([root, trans], terms, _weights(cfg), cfg["steps"], desc="stage 1 (root fit)", **lbfgs)
    return FitState(root.detach(), trans.detach(), s.pose_z, s.pose_body, s.shape, s.log_alpha, run)


OBJECTIVES = ("default", "official")


@dataclass
class StageGround:
    """What a stage knows of the scene's ground (:mod:`slahmr.optim.ground`): the plane (None with
    the reason) and the settings ``steps.fit.ground``."""

    ground: Ground | None = None
    reason: str = "no ground given"
    cfg: Mapping[str, Any] = field(default_factory=dict)

    def tensors(self, dtype: torch.dtype) -> tuple[Tensor, Tensor] | None:
        return None if self.ground is None else self.ground.tensors(dtype)

    def closed_form_alpha(self, chunk: Chunk, joints: Tensor, alpha: float) -> GroundAlpha:
        """α from the stance feet of world joints (B,T,22,3) at scale ``alpha`` (:func:`ground_alpha`)."""
        c = self.cfg
        return ground_alpha(
            joints, alpha, chunk.cam_R, chunk.cam_t, chunk.vis == 1, self.ground, chunk.fps,
            max_speed=float(c["stance_speed"]), min_frames=int(c["min_frames"]),
        )


def stage2_terms(
    chunk: Chunk, body: BodyModel, prior: PosePrior, root: Tensor, trans: Tensor, z: Tensor, shape: Tensor, log_alpha: Tensor, sigma: float,
    *, objective: str = "official", ground: tuple[Tensor, Tensor] | None = None, ground_sigma: float = 0.1,
) -> dict[str, Tensor]:
    """The unweighted terms of the stage-2 objective.

    ``official``: the 2D term, joint smoothness on first differences, pose and shape priors (the
    paper's). ``default``: second differences instead of first (``joints3d_accel``: constant speed
    is free, so the smoothness does not pull the scale down), and, with a ground ``(n (3,), d ())``
    (SfM units), the lowest foot of every detected frame on the metric floor ``n · X = α d``
    (``ground``, :func:`~slahmr.optim.ground.ground_contact`).

    Args:
        root, trans (BxTx3), z (BxTxD) pose variable, shape (BxS), log_alpha (); sigma: robust 2D scale (px);
        ground_sigma: robust scale of the ground term (m).
    """
    mask = chunk.mask
    pose = prior.decode(z)
    joints, keypoints = body.joints_keypoints(root, pose, trans, shape[:, None])  # the fast path: no mesh
    alpha = log_alpha.exp()
    out = {"joints2d": losses.reprojection(keypoints, chunk.keypoints, chunk.cam_R, chunk.cam_t, chunk.intrins, alpha, sigma, mask)}
    if objective == "official":
        out["joints3d_smooth"] = losses.joint_smoothness(joints, mask)
    else:
        out["joints3d_accel"] = losses.joint_acceleration(joints, mask)
    out["pose_prior"] = losses.masked_sum(prior.energy(z), mask)
    out["shape_prior"] = losses.shape_prior(body.shape_prior(shape), chunk.T)
    if objective != "official" and ground is not None:
        n, d = ground
        out["ground"] = ground_contact(foot_heights(joints, n, alpha * d), chunk.vis == 1, ground_sigma)
    return out


def fit_stage2(
    chunk: Chunk, body: BodyModel, prior: PosePrior, state: FitState, cfg: Mapping[str, Any], lbfgs: Mapping[str, Any], sigma: float,
    *, objective: str, ground: StageGround | None = None,
) -> FitState:
    """Smooth fit: root, translation, pose variable, shape and (if allowed) log alpha.

    With the default objective and a ground, α starts at its closed-form value from the input
    state's stance feet (the translations moved so that every camera-frame position stays,
    :func:`~slahmr.optim.ground.rescale_world`) and the ground term holds the feet on the metric
    floor; without a ground the default objective runs without both, which the run log's
    ``ground`` records (``used: false`` and the reason).
    """
    if objective not in OBJECTIVES:
        raise ValueError(f"objective {objective!r}: one of {OBJECTIVES}")
    g = ground or StageGround()
    s = state.detached()
    opt_scale = scale_is_free(chunk, cfg)
    use_ground = objective != "official" and g.ground is not None
    estimate = None
    if use_ground and opt_scale:
        estimate = g.closed_form_alpha(chunk, world_joints(body, s), s.alpha)
        if math.isfinite(estimate.alpha):
            c = camera_centers(chunk.cam_R, chunk.cam_t)
            s.trans = hold_outside(rescale_world(s.trans, c, s.alpha, estimate.alpha), chunk.mask)
            s.log_alpha = torch.log(torch.as_tensor(estimate.alpha, dtype=s.log_alpha.dtype))
    root, trans, z, shape = _param(s.root_orient), _param(s.trans), _param(s.pose_z), _param(s.shape)
    log_alpha = s.log_alpha.detach().clone()
    params = [root, trans, z, shape]
    if opt_scale:
        log_alpha = _param(log_alpha)
        params.append(log_alpha)
    gt = g.tensors(chunk.keypoints.dtype) if use_ground else None
    gsig = float(g.cfg.get("sigma_m", 0.1))

    def terms():
        return stage2_terms(chunk, body, prior, root, trans, z, shape, log_alpha, sigma, objective=objective, ground=gt, ground_sigma=gsig)

    run = run_lbfgs(params, terms, _weights(cfg), cfg["steps"], desc="stage 2 (smooth fit)", **lbfgs)
    run.opt_scale = opt_scale
    applies = objective != "official"
    reason = "" if use_ground else (g.reason if applies else "the official objective has no ground")
    if use_ground and estimate is not None and not math.isfinite(estimate.alpha):
        reason = f"too few foot frames for the closed-form alpha ({estimate.frames}); alpha starts at stage 1's"
    run.ground = ground_summary(g.ground, reason, applies, use_ground, estimate, alpha_input=state.alpha, alpha_start=s.alpha)
    with torch.no_grad():
        pose = prior.decode(z)
    return FitState(root.detach(), trans.detach(), z.detach(), pose, shape.detach(), log_alpha.detach(), run)


def world_joints(body: BodyModel, state: FitState) -> Tensor:
    """(B,T,22,3) joints of a state in the world frame (alpha-scaled world units)."""
    with torch.no_grad():
        return body.joints(state.root_orient, state.pose_body, state.trans, state.shape[:, None])
