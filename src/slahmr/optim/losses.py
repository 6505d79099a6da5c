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
    x_cam = transform_points(cam_R, cam_t, points_world, scale=alpha)
    uv = project(x_cam, intrins)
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


def shape_prior(energy_per_person: Tensor, n_frames: int) -> Tensor:
    """The official shape prior is ``sum(beta^2)`` scaled by the number of frames T."""
    return energy_per_person.sum() * n_frames


def masked_sum(values: Tensor, mask: Tensor) -> Tensor:
    """``sum(values * mask)`` with ``mask`` (BxT) broadcast over trailing dimensions."""
    m = mask.to(values.dtype)
    while m.dim() < values.dim():
        m = m[..., None]
    return (values * m).sum()
