"""Rigid transforms and the pinhole camera (world-to-camera, OpenCV axes)."""

from __future__ import annotations

import torch
from torch import Tensor


def transform_points(R: Tensor, t: Tensor, x: Tensor, scale: Tensor | float = 1.0) -> Tensor:
    """Apply ``x' = R x + scale * t``.

    Args:
        R (...x3x3), t (...x3): the transform (e.g. world-to-camera), broadcast against ``x``.
        x (...xNx3): points.
        scale: multiplies the translation (SLAHMR's camera scale α), a float or a broadcastable tensor.
    Returns:
        (...xNx3) transformed points.
    """
    if isinstance(scale, Tensor):
        scale = scale[..., None, None] if scale.dim() else scale
    return torch.einsum("...ij,...nj->...ni", R, x) + scale * t[..., None, :]


def invert_rigid(R: Tensor, t: Tensor) -> tuple[Tensor, Tensor]:
    """Inverse of ``x' = R x + t``: returns ``(R^T, -R^T t)``. (...x3x3, ...x3)."""
    Rt = R.transpose(-1, -2)
    return Rt, -(Rt @ t[..., None])[..., 0]


def compose_rigid(R1: Tensor, t1: Tensor, R2: Tensor, t2: Tensor) -> tuple[Tensor, Tensor]:
    """``(R1, t1) o (R2, t2)``: first apply 2, then 1. Returns ``(R1 R2, R1 t2 + t1)``."""
    return R1 @ R2, (R1 @ t2[..., None])[..., 0] + t1


def camera_centers(R: Tensor, t: Tensor) -> Tensor:
    """Camera centres in the world, ``-R^T t``, from world-to-camera ``(R, t)``. (...x3)."""
    return invert_rigid(R, t)[1]


def project(x_cam: Tensor, intrins: Tensor, min_depth: float = 1e-4) -> Tensor:
    """Pinhole projection without distortion: ``u = fx X/Z + cx, v = fy Y/Z + cy``.

    Args:
        x_cam (...xNx3): points in camera coordinates (OpenCV axes).
        intrins (...x4): ``[fx, fy, cx, cy]`` per frame, broadcast against ``x_cam``.
        min_depth: depths are clamped to at least this (metres/SfM units) so gradients stay finite
            for points at or behind the camera.
    Returns:
        (...xNx2) pixel coordinates.
    """
    z = x_cam[..., 2:3].clamp_min(min_depth)
    xy = x_cam[..., :2] / z
    f = intrins[..., None, 0:2]
    c = intrins[..., None, 2:4]
    return xy * f + c


def default_intrinsics(width: int, height: int, dtype=torch.float32) -> Tensor:
    """The official default camera: focal ``0.5 (W + H)``, principal point at the centre. (4,)."""
    f = 0.5 * (width + height)
    return torch.tensor([f, f, width / 2.0, height / 2.0], dtype=dtype)
