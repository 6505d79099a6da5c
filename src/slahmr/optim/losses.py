"""Loss terms of the optimisation stages (paper §3; reference §2.4), as pure functions.

Every term is a **sum** (not a mean), like the official code, so the official weights keep their
meaning: they implicitly scale with the number of people, frames and joints. Masks select the
frames a term sees.
"""

from __future__ import annotations

import torch
from torch import Tensor

from ..geometry import project, transform_points


def gmof(r: Tensor, sigma: float) -> Tensor:
    """Geman-McClure robust penalty ``sigma^2 r^2 / (sigma^2 + r^2)`` elementwise."""
    r2 = r * r
    s2 = sigma * sigma
    return s2 * r2 / (s2 + r2)


def gmof_weight(r: Tensor, sigma: float) -> Tensor:
    """``d gmof / d(r^2) = sigma^4 / (sigma^2 + r^2)^2``: the IRLS weight of :func:`gmof` at ``r``
    (``gmof(r) ~ const + weight * r^2`` near ``r``, with the same gradient). Elementwise."""
    s2 = sigma * sigma
    d = s2 + r * r
    return s2 * s2 / (d * d)


def project_world(points_world: Tensor, cam_R: Tensor, cam_t: Tensor, intrins: Tensor, alpha: Tensor | float = 1.0) -> Tensor:
    """Pixel projections (BxTxKx2) of world points (BxTxKx3), the cameras as in :func:`reprojection`."""
    return project(transform_points(cam_R, cam_t, points_world, scale=alpha), intrins)


def reprojection(
    points_world: Tensor,
    keypoints: Tensor,
    cam_R: Tensor,
    cam_t: Tensor,
    intrins: Tensor,
    alpha: Tensor | float = 1.0,
    sigma: float = 100.0,
    mask: Tensor | None = None,
) -> Tensor:
    """Robust 2D reprojection error, summed: ``sum conf^2 * gmof(proj - obs, sigma)`` per coordinate.

    Args:
        points_world (BxTxKx3): model keypoints in the world frame.
        keypoints (BxTxKx3): observed x, y (px) and confidence (0 = ignore).
        cam_R (Tx3x3), cam_t (Tx3): world-to-camera per frame; ``x_c = R x_w + alpha t``.
        intrins (Tx4): fx, fy, cx, cy per frame.
        alpha: the camera scale (scalar tensor or float).
        sigma: Geman-McClure scale in pixels (official: 100).
        mask (BxT): frames to include (default all).
    Returns:
        scalar tensor.
    """
    uv = project_world(points_world, cam_R, cam_t, intrins, alpha)
    conf = keypoints[..., 2]
    if mask is not None:
        conf = conf * mask[..., None].to(conf.dtype)
    err = gmof(uv - keypoints[..., :2], sigma).sum(-1)
    return (conf * conf * err).sum()


def joint_smoothness(joints: Tensor, mask: Tensor) -> Tensor:
    """``0.5 sum ||J_{t+1} - J_t||^2`` over consecutive frames that are both masked.

    Args:
        joints (BxTxJx3), mask (BxT) bool.
    """
    pair = (mask[:, 1:] & mask[:, :-1]).to(joints.dtype)
    d = joints[:, 1:] - joints[:, :-1]
    return 0.5 * (pair[..., None, None] * d * d).sum()


def joint_acceleration(joints: Tensor, mask: Tensor) -> Tensor:
    """``0.5 sum ||J_{t+1} - 2 J_t + J_{t-1}||^2`` over triplets of consecutive masked frames:
    smoothness that leaves constant velocity free (stage 2's default objective).

    Args:
        joints (BxTxJx3), mask (BxT) bool.
    """
    trip = (mask[:, 2:] & mask[:, 1:-1] & mask[:, :-2]).to(joints.dtype)
    a = joints[:, 2:] - 2.0 * joints[:, 1:-1] + joints[:, :-2]
    return 0.5 * (trip[..., None, None] * a * a).sum()


def shape_prior(energy_per_person: Tensor, n_frames: int) -> Tensor:
    """The official shape prior is ``sum(beta^2)`` scaled by the number of frames T."""
    return energy_per_person.sum() * n_frames


def masked_sum(values: Tensor, mask: Tensor) -> Tensor:
    """``sum(values * mask)`` with ``mask`` (BxT) broadcast over trailing dimensions."""
    m = mask.to(values.dtype)
    while m.dim() < values.dim():
        m = m[..., None]
    return (values * m).sum()


# ---- stage 3 (motion prior) terms; reference §2.4 -------------------------------------------


def joint_consistency(joints_model: Tensor, joints_prior: Tensor, mask: Tensor) -> Tensor:
    """``0.5 sum ||J_body - J_prior||^2``: body-model joints vs the motion prior's regressed joints.

    Args:
        joints_model, joints_prior (BxTxJx3); mask (BxT).
    """
    d = joints_model - joints_prior
    return 0.5 * masked_sum((d * d).sum((-1, -2)), mask)


def bone_length(joints: Tensor, parents: tuple[int, ...], mask: Tensor) -> Tensor:
    """``0.5 sum_t (l_{t+1} - l_t)^2`` over the bones (child, parent) of consecutive masked frames.

    Args:
        joints (BxTxJx3); parents (J,) with -1 for the root; mask (BxT).
    """
    pair = mask[:, 1:] & mask[:, :-1]
    d = bone_length_change(joints, parents)
    return 0.5 * masked_sum((d * d).sum(-1), pair)


def bone_length_change(joints: Tensor, parents: tuple[int, ...]) -> Tensor:
    """``l_{t+1} - l_t`` of every bone (child, parent): (BxTxJx3) -> (Bx(T-1)x(J-1)), the residual of :func:`bone_length`."""
    child = [j for j, p in enumerate(parents) if p >= 0]
    par = [parents[j] for j in child]
    lengths = (joints[..., child, :] - joints[..., par, :]).norm(dim=-1)  # (B,T,J-1)
    return lengths[:, 1:] - lengths[:, :-1]


def contact_velocity(joints: Tensor, contacts: Tensor, mask: Tensor) -> Tensor:
    """``0.5 sum c_{t,j} ||J_{t,j} - J_{t-1,j}||^2``: joints in contact do not slide.

    Args:
        joints (BxTxJx3); contacts (BxTxJ) in [0, 1] (probability of contact at frame t);
        mask (BxT): frames t (and t-1) that count.
    """
    pair = (mask[:, 1:] & mask[:, :-1]).to(joints.dtype)
    d = joints[:, 1:] - joints[:, :-1]
    return 0.5 * (pair[..., None] * contacts[:, 1:] * (d * d).sum(-1)).sum()


def contact_height(heights: Tensor, contacts: Tensor, mask: Tensor, threshold: float = 0.08) -> Tensor:
    """``sum c_{t,j} relu(|h_{t,j}| - threshold)``: joints in contact lie on the floor.

    Args:
        heights (BxTxJ): signed joint heights above the floor (metres); contacts (BxTxJ); mask (BxT).
    """
    return masked_sum(contact_height_penalty(heights, contacts, threshold).sum(-1), mask)


def contact_height_penalty(heights: Tensor, contacts: Tensor, threshold: float = 0.08) -> Tensor:
    """``c_{t,j} relu(|h_{t,j}| - threshold)`` per joint and frame (BxTxJ), :func:`contact_height`'s summands."""
    return contacts * torch.relu(heights.abs() - threshold)


def state_defect(pred, target, mask: Tensor, fps: float) -> Tensor:
    """Continuity of rollout segments: ``0.5 sum ||pred - target||^2`` over every state component.

    Positions (trans, joints) in metres, rotations (root and body, as matrices) by their
    Frobenius difference, velocities multiplied by ``1 / fps`` (per-frame displacements), each
    component with weight 1 (HuMoR's training loss weights its components equally).

    Args:
        pred, target: :class:`~slahmr.priors.state.MotionState` with batch shape (B, K);
        mask (BxK): defects that count.
    """
    total = pred.trans.new_zeros(())
    for scale, d in state_differences(pred, target, fps):
        total = total + scale * masked_sum((d * d).reshape(*d.shape[:2], -1).sum(-1), mask)
    return 0.5 * total


def state_differences(pred, target, fps: float) -> list[tuple[float, Tensor]]:
    """``(scale, pred - target)`` of every state component (:func:`state_defect`'s residuals,
    weighted by ``scale``: 1, or ``1 / fps^2`` for velocities), each (B, K, ...)."""
    h2 = 1.0 / (fps * fps)
    comps = (("trans", 1.0), ("trans_vel", h2), ("root_orient", 1.0), ("root_orient_vel", h2), ("pose_body", 1.0), ("joints", 1.0), ("joints_vel", h2))
    return [(scale, getattr(pred, name) - getattr(target, name)) for name, scale in comps]
