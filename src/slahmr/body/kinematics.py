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


@functools.cache
def _chain(parents: tuple[int, ...]):
    """Depth order of the joints, each level's slice in it, and each joint's parent's position
    within the previous level; plus the inverse permutation."""
    levels = tree_levels(parents)
    order = [j for level in levels for j in level]
    slices, local, first = [], [], 0
    for d, level in enumerate(levels):
        slices.append((first, first + len(level)))
        if d > 0:
            prev = list(levels[d - 1])
            local.append(tuple(prev.index(parents[j]) for j in level))
        first += len(level)
    inverse = [order.index(j) for j in range(len(parents))]
    return tuple(order), tuple(slices), tuple(local), tuple(inverse)


def forward_kinematics(local_rotmats: Tensor, rest_joints: Tensor, parents: tuple[int, ...]) -> tuple[Tensor, Tensor]:
    """Posed joint positions and global rotations.

    Args:
        local_rotmats (...xJx3x3): rotation of each joint relative to its parent (root: global).
        rest_joints (...xJx3): joint positions in the rest pose, broadcast against ``local_rotmats``.
        parents: parent index per joint (-1 for the root), parents before children.
    Returns:
        ``(global_rotmats (...xJx3x3), joints (...xJx3))``. The root stays at its rest position:
        ``joints[..., 0, :] == rest_joints[..., 0, :]``; rotations act about each parent joint.

    The joints are processed in depth order, one level at a time: per level one gather of the
    parents' transforms and two batched products (few, large operations: this is the hot path of
    every optimisation stage, forward and backward).
    """
    parents = tuple(int(p) for p in parents)
    order, slices, local, inverse = _chain(parents)
    dev = rest_joints.device
    idx = lambda seq: torch.tensor(seq, device=dev)  # noqa: E731
    par = idx([max(parents[j], 0) for j in order])
    rest = rest_joints.index_select(-2, idx(order))
    offsets = (rest - rest_joints.index_select(-2, par))[..., None]  # rest bone vectors, depth order
    R = local_rotmats.index_select(-3, idx(order))
    s0, e0 = slices[0]
    G_levels = [R[..., s0:e0, :, :]]
    P_levels = [rest[..., s0:e0, :].expand(*torch.broadcast_shapes(R.shape[:-3], rest.shape[:-2]), e0 - s0, 3)]
    for (s, e), loc in zip(slices[1:], local):
        li = idx(loc)
        Gp = G_levels[-1].index_select(-3, li)
        P_levels.append(P_levels[-1].index_select(-2, li) + (Gp @ offsets[..., s:e, :, :])[..., 0])
        G_levels.append(Gp @ R[..., s:e, :, :])
    inv = idx(inverse)
    G = torch.cat(G_levels, dim=-3).index_select(-3, inv)
    P = torch.cat(P_levels, dim=-2).index_select(-2, inv)
    batch = torch.broadcast_shapes(G.shape[:-3], P.shape[:-2])
    return G.expand(*batch, *G.shape[-3:]), P
