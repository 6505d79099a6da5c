"""Forward kinematics of a joint tree (the joints-only fast path of every backend).

Joints do not depend on skinning: they are forward kinematics of shape-dependent rest joints. The
tree is processed level by level (all joints of one depth at once), so the Python loop runs once
per tree depth (8 for SMPL-22), not once per joint.
"""

from __future__ import annotations

import functools

import torch
from torch import Tensor


@functools.cache
def tree_levels(parents: tuple[int, ...]) -> tuple[tuple[int, ...], ...]:
    """Joint indices grouped by depth: level 0 is the root(s)."""
    depth = []
    for j, p in enumerate(parents):
        if p >= j:
            raise ValueError(f"parents must precede children (joint {j} has parent {p})")
        depth.append(0 if p < 0 else depth[p] + 1)
    return tuple(tuple(j for j in range(len(parents)) if depth[j] == d) for d in range(max(depth) + 1))


def forward_kinematics(local_rotmats: Tensor, rest_joints: Tensor, parents: tuple[int, ...]) -> tuple[Tensor, Tensor]:
    """Posed joint positions and global rotations.

    Args:
        local_rotmats (...xJx3x3): rotation of each joint relative to its parent (root: global).
        rest_joints (...xJx3): joint positions in the rest pose, broadcast against ``local_rotmats``.
        parents: parent index per joint (-1 for the root), parents before children.
    Returns:
        ``(global_rotmats (...xJx3x3), joints (...xJx3))``. The root stays at its rest position:
        ``joints[..., 0, :] == rest_joints[..., 0, :]``; rotations act about each parent joint.
    """
    batch = torch.broadcast_shapes(local_rotmats.shape[:-3], rest_joints.shape[:-2])
    J = len(parents)
    R = local_rotmats.expand(*batch, J, 3, 3)
    rest = rest_joints.expand(*batch, J, 3)
    par = torch.tensor([max(p, 0) for p in parents], device=rest.device)
    offsets = rest - rest[..., par, :]  # bone vectors in the rest pose (root: 0)
    G = [None] * J
    P = [None] * J
    for level in tree_levels(tuple(parents)):
        idx = list(level)
        if parents[idx[0]] < 0:
            for j in idx:
                G[j] = R[..., j, :, :]
                P[j] = rest[..., j, :]
            continue
        pidx = [parents[j] for j in idx]
        Gp = torch.stack([G[p] for p in pidx], dim=-3)
        Pp = torch.stack([P[p] for p in pidx], dim=-2)
        Gl = Gp @ R[..., idx, :, :]
        Pl = Pp + (Gp @ offsets[..., idx, :, None])[..., 0]
        for k, j in enumerate(idx):
            G[j] = Gl[..., k, :, :]
            P[j] = Pl[..., k, :]
    return torch.stack(G, dim=-3), torch.stack(P, dim=-2)
