"""Linear blend skinning as small pure functions (shared by the ``anny`` and ``smplh`` backends).

The pipeline of every backend: blend shapes give the shaped rest mesh and rest joints, forward
kinematics (:func:`slahmr.body.kinematics.forward_kinematics`) gives per-joint rigid transforms,
and skinning blends those transforms per vertex. Rotations act on column vectors; all functions
take any number of leading batch dimensions (``...``) and broadcast them.
"""

from __future__ import annotations

import torch
from torch import Tensor


def blend_shapes(template: Tensor, dirs: Tensor, coeffs: Tensor) -> Tensor:
    """``template + dirs . coeffs``.

    Args:
        template (Nx3): rest points.
        dirs (Nx3xC): displacement per coefficient.
        coeffs (...xC): coefficients (SMPL betas, anny blend-shape weights).
    Returns:
        (...xNx3) blended points.
    """
    return template + torch.einsum("...c,nkc->...nk", coeffs, dirs)


def pose_features(rotmats: Tensor) -> Tensor:
    """SMPL pose-corrective features ``(R_j - I)`` of the non-root joints, flattened row-major.

    Args:
        rotmats (...xJx3x3): local rotations of joints 1..J (the root excluded).
    Returns:
        (...x9J) features, the order of ``posedirs``' last axis.
    """
    eye = torch.eye(3, dtype=rotmats.dtype, device=rotmats.device)
    return (rotmats - eye).flatten(-3)


def rigid_transforms(global_rotmats: Tensor, posed_joints: Tensor, rest_joints: Tensor) -> Tensor:
    """Per-joint skinning transforms mapping rest points to posed points.

    A rest point ``x`` bound to joint ``j`` goes to ``G_j (x - r_j) + p_j``.

    Args:
        global_rotmats (...xJx3x3): posed global rotations ``G``.
        posed_joints (...xJx3): posed joint positions ``p``.
        rest_joints (...xJx3): the joints' rest positions ``r`` (broadcast).
    Returns:
        (...xJx3x4) ``[G | p - G r]``.
    """
    t = posed_joints - (global_rotmats @ rest_joints[..., None])[..., 0]
    return torch.cat([global_rotmats, t[..., None]], dim=-1)


def skin(points: Tensor, weights: Tensor, transforms: Tensor) -> Tensor:
    """Linear blend skinning: ``sum_j w_nj T_j [x_n; 1]``.

    Args:
        points (...xNx3): rest points (broadcast against the transforms' batch).
        weights (NxJ): skinning weights, rows summing to 1.
        transforms (...xJx3x4): per-joint rigid transforms (see :func:`rigid_transforms`).
    Returns:
        (...xNx3) posed points.
    """
    blended = torch.einsum("nj,...jk->...nk", weights, transforms.flatten(-2))
    blended = blended.unflatten(-1, (3, 4))
    return (blended[..., :3] * points[..., None, :]).sum(-1) + blended[..., 3]


def merge_weights(weights: Tensor, owner: Tensor, num_groups: int) -> Tensor:
    """Sum skinning-weight columns that share one transform.

    A joint whose local rotation is always the identity moves exactly like its parent (its
    skinning transform equals the parent's), so its weights can be added to the parent's column.

    Args:
        weights (NxJ): per-joint weights.
        owner (J,) long: the group each joint's column is added to.
        num_groups: number of output columns.
    Returns:
        (NxG) merged weights.
    """
    out = weights.new_zeros(weights.shape[0], num_groups)
    return out.index_add_(1, owner.to(weights.device), weights)


def resynthesise_hips(left_hip: Tensor, right_hip: Tensor, pelvis: Tensor) -> tuple[Tensor, Tensor]:
    """Detector-style hips from body-model hip joints (official SLAHMR 2D loss, reference §3.3).

    Each hip ``h`` (other hip ``o``, pelvis ``m``) moves outwards by a quarter of the hip width and
    half-way from the hips' midpoint towards the pelvis:
    ``h' = h + 0.25 (h - o) + 0.5 (m - (h + o) / 2)``, which is where ViTPose reports COCO hips.

    Args:
        left_hip, right_hip, pelvis (...x3): joint positions.
    Returns:
        ``(left_hip', right_hip')`` (...x3).
    """
    up = 0.5 * (pelvis - 0.5 * (left_hip + right_hip))
    return left_hip + 0.25 * (left_hip - right_hip) + up, right_hip + 0.25 * (right_hip - left_hip) + up
