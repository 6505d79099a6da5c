"""The SMPL convention of a tracker's parameters, and its transfer onto another rest skeleton.

A tracker (PHALP, 4D-Humans; the simulated ones of :mod:`slahmr.synth`) reports SMPL's
parameters: ``global_orient`` and ``body_pose`` rotate **SMPL's rest skeleton**, and ``cam_trans``
is SMPL's ``transl``, so its camera-frame pelvis is ``cam_trans + J0_smpl(betas)``. A backend
whose rest bones point elsewhere (anny: pelvis -> hips 45 deg off, collars 44-46 deg, spine3 30
deg, ...) must not take those rotations as they are; :meth:`slahmr.body.base.BodyModel.from_smpl`
converts them (docs/body_models.md, "The tracker's SMPL convention").

* :data:`SMPL_REST_OFFSETS`, :data:`SMPL_J0`, :func:`smpl_rest_joints`: the SMPL neutral rest
  skeleton at the mean shape (the one place these numbers live);
* :func:`rest_alignment`: per joint, the constant rotation ``Q_j`` that turns a rest skeleton's
  bones out of joint ``j`` onto another rest skeleton's (the smallest rotation for one child bone,
  the weighted least-squares rotation (Wahba / Kabsch) for several; the identity for leaves);
* :func:`realign_local`: local rotations of one skeleton -> the other's, ``L'_j = Q_p^T L_j Q_j``,
  so that every posed bone takes the direction the original pose gives it (``G'_j = G_j Q_j``).

Because ``G'_j = G_j Q_j`` for every joint, the direction error of each bone is the same in every
pose as at rest: a per-frame inverse kinematics of the joint directions has the same solution, so
this constant alignment *is* that IK, in closed form and exactly invertible
(:func:`realign_local` with ``Q^T``).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
from torch import Tensor

from ..geometry import rotation_between
from .kinematics import children
from .skeleton import NUM_JOINTS, SMPL_PARENTS

# The SMPL neutral model's rest skeleton (J_regressor x v_template, zero shape; Loper et al. 2015):
# each joint's offset from its parent, joint 0 the rest pelvis J0. Metres, SMPL model frame (x left,
# y up, z forward). Rounded to 0.1 mm as tabulated in public SMPL-based code (e.g. HybrIK-style
# analytic IK tables, PHC's smpl_humanoid.xml).
SMPL_REST_OFFSETS = np.array([
    [-0.0018, -0.2233, 0.0282], [0.0695, -0.0914, -0.0068], [-0.0677, -0.0905, -0.0043], [-0.0025, 0.1090, -0.0267],
    [0.0343, -0.3752, -0.0045], [-0.0383, -0.3826, -0.0089], [0.0055, 0.1352, 0.0011], [-0.0136, -0.3980, -0.0437],
    [0.0158, -0.3984, -0.0423], [0.0015, 0.0529, 0.0254], [0.0264, -0.0558, 0.1193], [-0.0254, -0.0481, 0.1233],
    [-0.0028, 0.2139, -0.0429], [0.0788, 0.1217, -0.0341], [-0.0818, 0.1188, -0.0386], [0.0052, 0.0650, 0.0513],
    [0.0910, 0.0305, -0.0089], [-0.0960, 0.0326, -0.0091], [0.2596, -0.0128, -0.0275], [-0.2537, -0.0133, -0.0214],
    [0.2492, 0.0090, -0.0012], [-0.2553, 0.0078, -0.0056],
])  # fmt: skip
SMPL_REST_OFFSETS.setflags(write=False)
# SMPL's rest pelvis at the mean shape: the offset of the `transl` convention (pelvis = J0 + transl)
# when the tracker's own SMPL model is not at hand
SMPL_J0 = SMPL_REST_OFFSETS[0].copy()
SMPL_J0.setflags(write=False)


def smpl_rest_joints() -> np.ndarray:
    """The SMPL neutral rest joints (22, 3), SMPL model frame, J0 at index 0."""
    out = np.zeros((NUM_JOINTS, 3))
    out[0] = SMPL_REST_OFFSETS[0]
    for j in range(1, NUM_JOINTS):
        out[j] = out[SMPL_PARENTS[j]] + SMPL_REST_OFFSETS[j]
    return out


def rest_alignment(rest: Tensor, target: Tensor, parents: Sequence[int] = SMPL_PARENTS) -> Tensor:
    """Per-joint rotations taking the bones of ``rest`` onto the directions of ``target``'s.

    For joint ``j`` with one child ``c``: the smallest rotation taking ``rest[c] - rest[j]`` onto
    the direction of ``target[c] - target[j]``; with several children: the rotation minimising
    ``sum_c |Q u_c - v_c|^2`` over their unit directions ``u_c`` (rest) and ``v_c`` (target) (Kabsch),
    an average when no one rotation aligns them all (anny's hips and collars); leaves: the identity
    (the segment keeps the target's rest orientation: head, hands and toes face where SMPL's do).

    Args:
        rest, target (Jx3): rest joints of the two skeletons (same joint order and ``parents``).
    Returns:
        Q (Jx3x3) with ``Q_j`` mapping ``rest``'s bone directions of joint ``j`` onto ``target``'s.
    """
    Q = torch.eye(3, dtype=rest.dtype, device=rest.device).repeat(len(parents), 1, 1)
    for j, ch in enumerate(children(parents)):
        if not ch:
            continue
        u = rest[ch] - rest[j]
        v = target[ch] - target[j]
        u = u / u.norm(dim=-1, keepdim=True)
        v = v / v.norm(dim=-1, keepdim=True)
        if len(ch) == 1:
            Q[j] = rotation_between(u[0], v[0])
            continue
        U, _, Vh = torch.linalg.svd(v.T @ u)  # Q = argmax tr(Q^T v^T u) over rotations
        d = torch.sign(torch.linalg.det(U @ Vh))
        D = torch.diag(torch.stack([torch.ones_like(d), torch.ones_like(d), d]))
        Q[j] = U @ D @ Vh
    return Q


def realign_local(local: Tensor, Q: Tensor, parents: Sequence[int] = SMPL_PARENTS) -> Tensor:
    """Local rotations posing ``target`` -> local rotations posing ``rest`` with the same bone
    directions (``Q = rest_alignment(rest, target)``): ``L'_j = Q_parent^T L_j Q_j`` and the root's
    ``L'_0 = L_0 Q_0``, so that the global rotations are ``G'_j = G_j Q_j``.

    The inverse (``rest``'s rotations -> ``target``'s) is ``realign_local(L', Q.transpose(-1, -2))``.

    Args:
        local (...xJx3x3): local rotations (the root's: global); Q (Jx3x3).
    Returns:
        (...xJx3x3).
    """
    Qp = Q[[max(p, 0) for p in parents]].transpose(-1, -2).clone()
    Qp[[j for j, p in enumerate(parents) if p < 0]] = torch.eye(3, dtype=Q.dtype, device=Q.device)
    return Qp @ local @ Q
