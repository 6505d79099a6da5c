"""A tracker's SMPL convention on every backend: the rest alignment, the rotations, the pelvis."""

from __future__ import annotations

import pytest
import torch

from slahmr.body.anny_body import AnnyBody
from slahmr.body.base import local_rotmats
from slahmr.body.convention import (
    SMPL_J0,
    realign_local,
    rest_alignment,
    smpl_rest_joints,
)
from slahmr.body.kinematics import children, forward_kinematics
from slahmr.body.skeleton import SMPL_JOINTS, SMPL_PARENTS
from slahmr.geometry import rotvec_to_rotmat
from smpl_files import random_smpl_body

F64 = torch.float64
J = {n: i for i, n in enumerate(SMPL_JOINTS)}
HIPS = [J["left_hip"], J["right_hip"]]
LEAVES = [j for j, c in enumerate(children(SMPL_PARENTS)) if not c]
SINGLE = [j for j, c in enumerate(children(SMPL_PARENTS)) if len(c) == 1]  # joints driving one bone


@pytest.fixture(scope="module")
def anny():
    return AnnyBody(dtype=F64)


@pytest.fixture(scope="module")
def smpl(tmp_path_factory):
    return random_smpl_body(tmp_path_factory.mktemp("smpl"))


def random_smpl_params(n, seed=0):
    g = torch.Generator().manual_seed(seed)
    return 0.8 * torch.randn(n, 3, generator=g, dtype=F64), 0.5 * torch.randn(n, 21, 3, generator=g, dtype=F64), torch.randn(n, 3, generator=g, dtype=F64)


def unit(v):
    return v / v.norm(dim=-1, keepdim=True)


def test_rest_alignment_onto_a_rotated_skeleton():
    rest = torch.from_numpy(smpl_rest_joints())
    R = rotvec_to_rotmat(torch.tensor([0.3, -1.1, 0.7], dtype=F64))
    target = rest @ R.T
    Q = rest_alignment(rest, target)
    ch = children(SMPL_PARENTS)
    for j in range(22):
        if j in LEAVES:
            assert torch.equal(Q[j], torch.eye(3, dtype=F64))
        elif j in SINGLE:  # the smallest rotation onto the bone's direction
            c = ch[j][0]
            assert torch.allclose(unit(Q[j] @ (rest[c] - rest[j])), unit(target[c] - target[j]), atol=1e-12)
        else:  # several bones fix the rotation
            assert torch.allclose(Q[j], R, atol=1e-12), SMPL_JOINTS[j]
    # realign_local: global rotations G_j Q_j, and Q^T inverts it
    root, pose, _ = random_smpl_params(4)
    L = local_rotmats(root, pose)
    L2 = realign_local(L, Q)
    G, _ = forward_kinematics(L, rest, SMPL_PARENTS)
    G2, _ = forward_kinematics(L2, rest, SMPL_PARENTS)
    assert torch.allclose(G2, G @ Q, atol=1e-9)
    assert torch.allclose(realign_local(L2, Q.transpose(-1, -2)), L, atol=1e-9)


def test_anny_bones_take_the_directions_the_smpl_pose_gives_smpls_bones(anny):
    root, pose, transl = random_smpl_params(6)
    mean = anny.mean_shape()
    J0s = anny.smpl_pelvis(torch.zeros(6, 10, dtype=F64))
    assert torch.allclose(J0s, torch.tensor(SMPL_J0, dtype=F64).expand(6, 3))  # anny is not SMPL: SMPL's mean pelvis
    r, p, pel = anny.from_smpl(root, pose, J0s + transl)
    X = anny.joints(r, p, pel - anny.rest_joints(mean)[0], mean)
    _, S = forward_kinematics(local_rotmats(root, pose), torch.from_numpy(smpl_rest_joints()), SMPL_PARENTS)
    S = S + transl[:, None]  # SMPL's joints: its pelvis at SMPL_J0 + transl
    assert torch.allclose(S[:, 0], J0s + transl)
    ch = children(SMPL_PARENTS)
    for j in SINGLE:
        c = ch[j][0]
        cos = (unit(X[:, c] - X[:, j]) * unit(S[:, c] - S[:, j])).sum(-1)
        assert (cos > 1 - 1e-9).all(), (SMPL_JOINTS[j], cos)
    # the bones out of the pelvis and spine3 (no one rotation aligns them all) are off by their
    # rest angles in every pose, not more
    Q, delta = anny.smpl_alignment()
    A, R0 = anny.rest_joints(mean), torch.from_numpy(smpl_rest_joints())
    for j in (J["pelvis"], J["spine3"]):
        for c in ch[j]:
            rest_cos = float((unit(Q[j] @ (A[c] - A[j])) * unit(R0[c] - R0[j])).sum())
            cos = (unit(X[:, c] - X[:, j]) * unit(S[:, c] - S[:, j])).sum(-1)
            assert torch.allclose(cos, torch.full_like(cos, rest_cos), atol=1e-9)
    # the hip centre lands on SMPL's hip centre (anny's pelvis joint sits 7.5 cm lower on the body)
    assert torch.allclose(X[:, HIPS].mean(1), S[:, HIPS].mean(1), atol=1e-9)
    assert 0.07 < float(delta.norm()) < 0.08
    # and back: what a tracker would report for anny's pose
    r2, p2, pel2 = anny.to_smpl(r, p, pel)
    assert torch.allclose(rotvec_to_rotmat(r2), rotvec_to_rotmat(root), atol=1e-9)
    assert torch.allclose(rotvec_to_rotmat(p2), rotvec_to_rotmat(pose), atol=1e-9)
    assert torch.allclose(pel2, J0s + transl, atol=1e-9)


def test_smpl_family_takes_the_rotations_as_they_are_and_the_pelvis_of_the_tracks_betas(smpl):
    root, pose, transl = random_smpl_params(3)
    betas = torch.randn(3, 10, generator=torch.Generator().manual_seed(1), dtype=F64)
    J0s = smpl.smpl_pelvis(betas)
    assert torch.allclose(J0s, smpl.rest_joints(betas)[:, 0])
    r, p, pel = smpl.from_smpl(root, pose, J0s + transl)
    assert torch.equal(r, root) and torch.equal(p, pose) and torch.equal(pel, J0s + transl)
