"""Floor planes of stage 3 and their initial fit to stage 2's feet (reference §2.0, §2.6).

The world of a chunk is its first camera's frame (OpenCV axes, y down), so "up" is roughly -y.
A floor is the plane ``{x : n . x = d}`` with unit normal ``n`` pointing **up** (out of the floor,
towards the people) and offset ``d``; the signed height of a point is ``n . x - d``.

The official code stores a floor as one 3-vector ``p = n d`` (normal times offset, flipped so the
normal has ``n_y <= 0``, i.e. points up in the y-down world); :func:`floor_from_vector` and
:func:`floor_to_vector` convert. The official initial floor is ``[0, 0.5, 0]``: ``n = (0, -1, 0)``,
``d = -0.5``, the plane ``y = 0.5``. :func:`initial_floors` gives stage 3's start: that plane, or
planes fitted to stage 2's feet (:func:`estimate_floors`). The prior frames built on the floors
are in :mod:`slahmr.optim.prior_frame`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import torch
from torch import Tensor

from ..geometry import rotvec_to_rotmat
from .scene import Chunk

OFFICIAL_FLOOR = (0.0, 0.5, 0.0)  # the official initial floor vector: the plane y = 0.5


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


FEET = (10, 11)  # SMPL left/right foot (toe) joints, as the official floor fit


def lowest_feet(joints: Tensor, mask: Tensor, up: Tensor) -> list[Tensor]:
    """Per track, the lower foot joint (10/11 along ``up``) of every masked frame.

    Args:
        joints (BxTx22x3); mask (BxT) bool; up (3,).
    Returns:
        B tensors (N_b x 3).
    """
    feet = joints[..., list(FEET), :]  # (B,T,2,3)
    low = (feet @ up).argmin(-1)  # (B,T)
    pick = torch.gather(feet, 2, low[..., None, None].expand(*low.shape, 1, 3))[..., 0, :]
    return [pick[b][mask[b]] for b in range(joints.shape[0])]


def floor_normal(groups: list[Tensor], up_hint: Tensor, max_tilt_deg: float = 30.0, min_ratio: float = 3.0) -> Tensor:
    """The floor normal of foot points: the SVD plane normal, or ``up_hint`` when that is unreliable.

    ``groups`` are point sets (N_i x 3) on parallel planes (one per floor level): each is centred
    on its own mean before the fit, so levels at different heights share one normal. The fit is
    trusted only when the points span a plane (second singular value at least ``min_ratio``
    times the third: one person walking a straight line leaves the tilt about the line
    undetermined) and the normal is within ``max_tilt_deg`` of the up hint (the mean body up
    direction). Otherwise the hint, made perpendicular to the points' main direction, is used.
    Returns a unit normal (3,) oriented like the hint.
    """
    up = up_hint / up_hint.norm()
    c = torch.cat([g - g.mean(0) for g in groups if g.shape[0]], 0) if groups else up[None, :0]
    if c.shape[0] >= 3:
        _, s, Vh = torch.linalg.svd(c, full_matrices=False)
        n = Vh[-1] * torch.sign(Vh[-1] @ up + 1e-12)
        if s[1] >= min_ratio * s[2] and float(n @ up) >= math.cos(math.radians(max_tilt_deg)):
            return n
        if s[0] > 1e-6:  # keep the hint horizontal to the main direction of travel
            u = Vh[0]
            up = up - (up @ u) * u
            up = up / up.norm()
    return up


def cluster_heights(heights: Tensor, gap: float) -> Tensor:
    """1-D single-linkage clusters: sorted values split where consecutive ones differ by more than ``gap``.

    Args:
        heights (B,); gap (metres; <= 0: one cluster).
    Returns:
        (B,) long cluster labels 0..C-1, numbered from the lowest cluster up.
    """
    B = heights.shape[0]
    labels = torch.zeros(B, dtype=torch.long)
    if gap <= 0 or B < 2:
        return labels
    order = torch.argsort(heights)
    c = 0
    for i in range(1, B):
        if float(heights[order[i]] - heights[order[i - 1]]) > gap:
            c += 1
        labels[order[i]] = c
    return labels


def estimate_floors(
    joints: Tensor, mask: Tensor, up_hint: Tensor, cluster_gap: float = 0.5, min_points: int = 10
) -> tuple[Tensor, Tensor, Tensor]:
    """Initial floor plane(s) from the feet of a fitted trajectory (stage 2), one per height cluster.

    One normal is fitted to everyone's lowest feet (:func:`floor_normal`, each height cluster centred
    on its own mean, refitted once after clustering); each track's floor
    offset along it is the median height of its feet; tracks whose offsets differ by more than
    ``cluster_gap`` go to separate clusters (people on different levels, paper supplement), and
    each cluster's floor is the shared normal at the median offset of its members' feet.

    Args:
        joints (BxTx22x3) world joints; mask (BxT) frames to use (detected); up_hint (3,).
        cluster_gap: metres; <= 0 gives one shared floor.
        min_points: tracks with fewer foot points join the cluster nearest to them and do not
            split clusters.
    Returns:
        ``(normals (Fx3), offsets (F,), index (B,) long)``: floor ``f`` is ``{x : n_f . x = d_f}``.
    Raises:
        ValueError if no track has any foot point.
    """
    pts = lowest_feet(joints, mask, up_hint)
    allp = torch.cat(pts, 0)
    if allp.shape[0] == 0:
        raise ValueError("no foot points to fit a floor to")
    B = len(pts)
    counts = torch.tensor([p.shape[0] for p in pts])
    good = counts >= min(min_points, int(counts.max()))
    labels = torch.zeros(B, dtype=torch.long)
    for _ in range(2):  # normal from the current clusters, then clusters from the normal's heights
        n = floor_normal([torch.cat([pts[b] for b in range(B) if labels[b] == c]) for c in range(int(labels.max()) + 1)], up_hint)
        off = torch.stack([(p @ n).median() if p.shape[0] else (allp @ n).median() for p in pts])
        labels = torch.full((B,), -1, dtype=torch.long)
        labels[good] = cluster_heights(off[good], cluster_gap)
        C = int(labels.max()) + 1
        centre = torch.stack([off[labels == c].median() for c in range(C)])
        for b in torch.nonzero(~good).flatten().tolist():  # too few points: the nearest cluster
            labels[b] = int((centre - off[b]).abs().argmin())
    offsets = torch.stack([(torch.cat([pts[b] for b in range(B) if labels[b] == c]) @ n).median() for c in range(C)])
    return n.expand(C, 3).clone(), offsets, labels


def body_up(root_orient: Tensor, mask: Tensor) -> Tensor:
    """Mean world up direction of the bodies (SMPL's +y axis of the root) over masked frames. (3,)"""
    up = rotvec_to_rotmat(root_orient)[..., :, 1][mask].mean(0)
    return up / up.norm().clamp_min(1e-9)


def ground_floors(
    joints: Tensor, mask: Tensor, n: Tensor, d: Tensor, cluster_gap: float = 0.5, min_points: int = 10
) -> tuple[Tensor, Tensor, Tensor, Tensor]:
    """Floors on a known ground ``n · x = d`` (metric, world), with the cluster rule for people on
    several levels: each track's offset is the median of its lowest feet along ``n``; tracks are
    clustered by offset (:func:`cluster_heights`, ``cluster_gap``); the cluster nearest to ``d`` is
    the ground itself, every other cluster a floor parallel to it at its members' median offset.

    Args:
        joints (BxTx22x3) world joints; mask (BxT) frames to use (detected); n (3,) unit up; d ().
    Returns:
        ``(normals (Fx3), offsets (F,), index (B,) long, on_ground (F,) bool)`` (exactly one floor on the ground).
    """
    pts = lowest_feet(joints, mask, n)
    B = len(pts)
    off = torch.stack([(p @ n).median() if p.shape[0] else d for p in pts])
    counts = torch.tensor([p.shape[0] for p in pts])
    good = counts >= min(min_points, int(counts.max()))
    labels = torch.zeros(B, dtype=torch.long)
    labels[good] = cluster_heights(off[good], cluster_gap)
    C = int(labels.max()) + 1
    centre = torch.stack([off[(labels == c) & good].median() for c in range(C)])
    for b in torch.nonzero(~good).flatten().tolist():  # too few points: the nearest cluster
        labels[b] = int((centre - off[b]).abs().argmin())
    on = torch.zeros(C, dtype=torch.bool)
    on[int((centre - d).abs().argmin())] = True
    offsets = torch.where(on, d.expand(C), centre)
    return n.expand(C, 3).clone(), offsets, labels, on


def initial_floors(chunk: Chunk, joints: Tensor, root_orient: Tensor, cfg: Mapping[str, Any]) -> tuple[Tensor, Tensor]:
    """The initial floor vector(s) (F,3) and each track's floor index (B,).

    ``init: fit`` (default): fitted to stage 2's feet on detected frames, clustered by height
    (:func:`estimate_floors`); ``official``: one floor ``[0, 0.5, 0]``.

    Args:
        joints (BxTx22x3), root_orient (BxTx3): stage 2's world joints and root orientations;
        cfg: ``steps.fit.stage3.floor``.
    """
    dtype = joints.dtype
    if cfg["init"] == "official":
        return torch.tensor([OFFICIAL_FLOOR], dtype=dtype), torch.zeros(chunk.B, dtype=torch.long)
    detected = chunk.vis == 1
    n, d, idx = estimate_floors(joints, detected, body_up(root_orient, detected), cfg["cluster_gap"], cfg["min_points"])
    return floor_to_vector(n, d), idx
