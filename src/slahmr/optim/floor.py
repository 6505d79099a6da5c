"""Floor planes and the world <-> prior-frame transforms of stage 3 (reference §2.0, §2.6).

The world of a chunk is its first camera's frame (OpenCV axes, y down), so "up" is roughly -y.
A floor is the plane ``{x : n . x = d}`` with unit normal ``n`` pointing **up** (out of the floor,
towards the people) and offset ``d``; the signed height of a point is ``n . x - d``.

The official code stores a floor as one 3-vector ``p = n d`` (normal times offset, flipped so the
normal has ``n_y <= 0``, i.e. points up in the y-down world); :func:`floor_from_vector` and
:func:`floor_to_vector` convert. The official initial floor is ``[0, 0.5, 0]``: ``n = (0, -1, 0)``,
``d = -0.5``, the plane ``y = 0.5``.

The *prior frame* of a track is HuMoR's canonical frame at the track's first frame: z up (the
floor normal), x = the body's right direction projected on the floor, origin on the floor below
the first-frame root, so the floor is ``z = 0``.
"""

from __future__ import annotations

import torch
from torch import Tensor


def floor_from_vector(p: Tensor) -> tuple[Tensor, Tensor]:
    """Official 3-vector -> (unit up normal (...x3), offset d (...)). The normal is flipped so n_y <= 0."""
    d = p.norm(dim=-1)
    n = p / d[..., None].clamp_min(1e-9)
    flip = torch.where(n[..., 1] > 0, -1.0, 1.0).to(p.dtype)
    return n * flip[..., None], d * flip


def floor_to_vector(n: Tensor, d: Tensor) -> Tensor:
    """(normal, offset) -> the official 3-vector ``n d`` (sign-normalised: n_y <= 0)."""
    flip = torch.where(n[..., 1] > 0, -1.0, 1.0).to(n.dtype)
    return n * flip[..., None] * (d * flip)[..., None]


def height_above(points: Tensor, n: Tensor, d: Tensor) -> Tensor:
    """Signed height of points (...x3) above the plane (n (3,), d ()); positive = above. (...)."""
    return points @ n - d


def fit_floor(points: Tensor, up_hint: Tensor | None = None) -> tuple[Tensor, Tensor]:
    """Least-squares plane through points (Nx3) (e.g. the feet of standing frames), by SVD.

    The normal is oriented like ``up_hint`` (default -y, up in the camera world).
    Returns (n (3,), d ()).
    """
    if points.shape[0] < 3:
        raise ValueError("fit_floor needs at least 3 points")
    c = points.mean(0)
    _, _, Vh = torch.linalg.svd(points - c, full_matrices=False)
    n = Vh[-1]
    up = up_hint if up_hint is not None else torch.tensor([0.0, -1.0, 0.0], dtype=points.dtype)
    if (n @ up) < 0:
        n = -n
    return n, n @ c


def prior_frames(root_R0: Tensor, trans0: Tensor, root_joint0: Tensor, n: Tensor, d: Tensor) -> tuple[Tensor, Tensor]:
    """World-to-prior rigid transforms, one per track, built at each track's first frame.

    Args:
        root_R0 (Bx3x3): first-frame root orientation (world).
        trans0 (Bx3): first-frame root translation (world).
        root_joint0 (Bx3): first-frame root (pelvis) joint position (world).
        n (Bx3 or 3), d (B or ()): each track's floor (up normal, offset).
    Returns:
        ``(R_w2p (Bx3x3), t_w2p (Bx3))`` with ``x_p = R_w2p x_w + t_w2p``: z = up, x = the body's
        right direction (-x column of the root rotation) projected on the floor, and the origin on
        the floor directly below ``trans0`` (so the floor is z = 0 and the pelvis sits at its height).
    """
    n = n.expand_as(trans0)
    d = d.expand(trans0.shape[:-1])
    right = -root_R0[..., :, 0]
    right = right - (right * n).sum(-1, keepdim=True) * n
    bad = right.norm(dim=-1, keepdim=True) < 1e-6  # body axis along the normal: pick any horizontal axis
    alt = torch.linalg.cross(n, torch.tensor([1.0, 0.0, 0.0], dtype=n.dtype).expand_as(n))
    right = torch.where(bad, alt, right)
    x = right / right.norm(dim=-1, keepdim=True)
    y = torch.linalg.cross(n, x)
    R = torch.stack([x, y, n], dim=-2)  # rows: prior axes in world coordinates
    # origin: trans0 projected onto the floor
    h = (trans0 * n).sum(-1) - d
    origin = trans0 - h[..., None] * n
    t = -(R @ origin[..., None])[..., 0]
    return R, t
