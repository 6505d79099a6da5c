"""Forward kinematics of a joint tree (the joints-only fast path of every backend).

Joints do not depend on skinning: they are forward kinematics of shape-dependent rest joints. The
tree is processed level by level (all joints of one depth at once), so the Python loop runs once
per tree depth (8 for SMPL-22), not once per joint.
"""

from __future__ import annotations

import functools

import torch
from torch import Tensor


def children(parents) -> list[list[int]]:
    """The child joints of every joint of a tree (``parents``: parent index per joint, -1 for a root)."""
    out: list[list[int]] = [[] for _ in parents]
    for j, p in enumerate(parents):
        if p >= 0:
            out[p].append(j)
    return out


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


class _Permute(torch.autograd.Function):
    """``x.index_select(dim, perm)`` for a permutation ``perm``, whose backward is the inverse
    permutation (autograd's generic one zero-fills a full-size gradient and scatters into it)."""

    @staticmethod
    def forward(ctx, x: Tensor, dim: int, perm: Tensor, inv: Tensor) -> Tensor:
        ctx.dim, ctx.inv = dim, inv
        return x.index_select(dim, perm)

    @staticmethod
    def backward(ctx, grad: Tensor):
        return grad.index_select(ctx.dim, ctx.inv), None, None, None


def permute(x: Tensor, dim: int, perm: Tensor, inv: Tensor) -> Tensor:
    """``x`` with its axis ``dim`` reordered by the permutation ``perm`` (``inv`` its inverse)."""
    return _Permute.apply(x, dim, perm, inv)


@functools.cache
def _chain_indices(parents: tuple[int, ...], device: torch.device) -> tuple[list[int], Tensor | None, Tensor, tuple[Tensor, ...], Tensor | None]:
    """:func:`_chain` as index tensors on ``device`` (made once: this is called at every evaluation):
    the number of joints per level, depth order, each joint's parent (root: itself), the
    per-level parent positions, the inverse permutation; the two permutations are None when the
    joints are already in depth order."""
    order, slices, local, inverse = _chain(parents)
    sizes = [e - s for s, e in slices]
    idx = lambda seq: torch.tensor(seq, device=device)  # noqa: E731
    par = idx([max(parents[j], 0) for j in order])
    local_t = tuple(idx(loc) for loc in local)
    if order == tuple(range(len(parents))):
        return sizes, None, par, local_t, None
    return sizes, idx(order), par, local_t, idx(inverse)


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
    sizes, order, par, local, inv = _chain_indices(parents, rest_joints.device)
    identity = order is None  # SMPL's own order is already depth order: nothing to permute
    rest = rest_joints if identity else permute(rest_joints, -2, order, inv)
    offsets = (rest - rest_joints.index_select(-2, par))[..., None]  # rest bone vectors, depth order
    # split, not sliced: the backward of a split is one concatenation, where each slice's backward
    # would allocate and zero a full-size gradient
    R_lv = torch.split(local_rotmats if identity else permute(local_rotmats, -3, order, inv), sizes, dim=-3)
    off_lv = torch.split(offsets, sizes, dim=-3)
    G_levels = [R_lv[0]]
    P_levels = [rest[..., : sizes[0], :].expand(*torch.broadcast_shapes(local_rotmats.shape[:-3], rest.shape[:-2]), sizes[0], 3)]
    for Rl, off, li in zip(R_lv[1:], off_lv[1:], local):
        Gp = G_levels[-1].index_select(-3, li)
        P_levels.append(P_levels[-1].index_select(-2, li) + (Gp @ off)[..., 0])
        G_levels.append(Gp @ Rl)
    G, P = torch.cat(G_levels, dim=-3), torch.cat(P_levels, dim=-2)
    if not identity:
        G, P = permute(G, -3, inv, order), permute(P, -2, inv, order)
    batch = torch.broadcast_shapes(G.shape[:-3], P.shape[:-2])
    return G.expand(*batch, *G.shape[-3:]), P
