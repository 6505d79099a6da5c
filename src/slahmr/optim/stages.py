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
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol

import torch
from torch import Tensor

from ..body.base import BodyModel
from ..geometry import rotvec_to_rotmat
from . import losses
from .lbfgs import RunLog, run_lbfgs
from .scene import Chunk, tracker_params, world_init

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

    def detached(self) -> "FitState":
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


def stage2_terms(
    chunk: Chunk, body: BodyModel, prior: PosePrior, root: Tensor, trans: Tensor, z: Tensor, shape: Tensor, log_alpha: Tensor, sigma: float
) -> dict[str, Tensor]:
    """The unweighted terms of the stage-2 objective.

    Args:
        root, trans (BxTx3), z (BxTxD) pose variable, shape (BxS), log_alpha (); sigma: robust 2D scale (px).
    """
    mask = chunk.mask
    pose = prior.decode(z)
    joints, keypoints = body.joints_keypoints(root, pose, trans, shape[:, None])  # the fast path: no mesh
    return {
        "joints2d": losses.reprojection(keypoints, chunk.keypoints, chunk.cam_R, chunk.cam_t, chunk.intrins, log_alpha.exp(), sigma, mask),
        "joints3d_smooth": losses.joint_smoothness(joints, mask),
        "pose_prior": losses.masked_sum(prior.energy(z), mask),
        "shape_prior": losses.shape_prior(body.shape_prior(shape), chunk.T),
    }


def fit_stage2(
    chunk: Chunk, body: BodyModel, prior: PosePrior, state: FitState, cfg: Mapping[str, Any], lbfgs: Mapping[str, Any], sigma: float
) -> FitState:
    """Smooth fit: root, translation, pose variable, shape and (if allowed) log alpha."""
    s = state.detached()
    root, trans, z, shape = _param(s.root_orient), _param(s.trans), _param(s.pose_z), _param(s.shape)
    log_alpha = s.log_alpha.detach().clone()
    params = [root, trans, z, shape]
    opt_scale = scale_is_free(chunk, cfg)
    if opt_scale:
        log_alpha = _param(log_alpha)
        params.append(log_alpha)

    def terms():
        return stage2_terms(chunk, body, prior, root, trans, z, shape, log_alpha, sigma)

    run = run_lbfgs(params, terms, _weights(cfg), cfg["steps"], desc="stage 2 (smooth fit)", **lbfgs)
    run.opt_scale = opt_scale
    with torch.no_grad():
        pose = prior.decode(z)
    return FitState(root.detach(), trans.detach(), z.detach(), pose, shape.detach(), log_alpha.detach(), run)


def world_joints(body: BodyModel, state: FitState) -> Tensor:
    """(B,T,22,3) joints of a state in the world frame (alpha-scaled world units)."""
    with torch.no_grad():
        return body.joints(state.root_orient, state.pose_body, state.trans, state.shape[:, None])
