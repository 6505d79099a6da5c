"""A tracker's SMPL convention on every backend: the rest alignment, the pelvis, the world placement."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from body_helpers import random_model_arrays, write_smpl_pkl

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
from slahmr.body.smpl_body import SMPLBody
from slahmr.geometry import rotvec_to_rotmat
from slahmr.optim.scene import Chunk, tracker_params, world_init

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
    path = write_smpl_pkl(tmp_path_factory.mktemp("smpl") / "SMPL_NEUTRAL.pkl", random_model_arrays("smpl", seed=3))
    return SMPLBody.from_files(path, "smpl", "neutral", None, None, dtype=F64)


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
    r, p, t = anny.from_smpl(root, pose, transl, J0s, mean)
    X = anny.joints(r, p, t, mean)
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
    r2, p2, t2 = anny.to_smpl(r, p, t, J0s, mean)
    assert torch.allclose(rotvec_to_rotmat(r2), rotvec_to_rotmat(root), atol=1e-9)
    assert torch.allclose(rotvec_to_rotmat(p2), rotvec_to_rotmat(pose), atol=1e-9)
    assert torch.allclose(t2, transl, atol=1e-9)


def test_smpl_family_takes_the_rotations_as_they_are_and_the_pelvis_of_the_tracks_betas(smpl):
    root, pose, transl = random_smpl_params(3)
    betas = torch.randn(3, 10, generator=torch.Generator().manual_seed(1), dtype=F64)
    J0s = smpl.smpl_pelvis(betas)
    assert torch.allclose(J0s, smpl.rest_joints(betas)[:, 0])
    r, p, t = smpl.from_smpl(root, pose, transl, J0s, smpl.mean_shape())
    assert torch.equal(r, root) and torch.equal(p, pose)
    assert torch.allclose(smpl.joints(r, p, t, smpl.mean_shape())[:, 0], J0s + transl, atol=1e-12)


def _chunk(root_c, pose_c, transl_c, R_w2c, t_w2c, betas=None):
    B, T = root_c.shape[:2]
    return Chunk(
        track_ids=[f"{b:03d}" for b in range(B)], frame_index=np.arange(T), vis=torch.ones(B, T, dtype=torch.int8),
        keypoints=torch.zeros(B, T, 17, 3, dtype=F64), cam_R=R_w2c, cam_t=t_w2c,
        intrins=torch.tensor([500.0, 500.0, 320.0, 240.0], dtype=F64).expand(T, 4), opt_scale=False,
        cam_root_orient=root_c, cam_pose_body=pose_c, cam_trans=transl_c, fps=30.0, width=640, height=480, cam_betas=betas,
    )


@pytest.mark.parametrize("backend", ["anny", "smpl"])
def test_a_track_lands_where_the_tracker_put_it(backend, anny, smpl):
    """The tracker's pelvis is at a known camera-frame point; the world initialisation puts the body
    there (SMPL family: its pelvis; anny: its hip centre on SMPL's hip centre)."""
    body = {"anny": anny, "smpl": smpl}[backend]
    B, T = 2, 3
    g = torch.Generator().manual_seed(2)
    root_c, pose_c = 0.3 * torch.randn(B, T, 3, generator=g, dtype=F64), 0.3 * torch.randn(B, T, 21, 3, generator=g, dtype=F64)
    betas = torch.randn(B, T, 10, generator=g, dtype=F64)
    J0s = body.smpl_pelvis(betas)
    pelvis_c = torch.tensor([[0.4, -0.2, 4.0], [-1.0, 0.3, 7.5]], dtype=F64)[:, None].expand(B, T, 3)
    R_w2c = rotvec_to_rotmat(0.2 * torch.randn(T, 3, generator=g, dtype=F64))
    t_w2c = torch.randn(T, 3, generator=g, dtype=F64)
    chunk = _chunk(root_c, pose_c, pelvis_c - J0s, R_w2c, t_w2c, betas)
    shape = body.mean_shape().expand(B, -1)
    root, pose, trans = tracker_params(chunk, body, shape)
    root_w, trans_w = world_init(chunk, root, trans, body.rest_joints(shape)[:, 0])
    X = body.joints(root_w, pose, trans_w, shape[:, None])
    X_c = torch.einsum("tij,btkj->btki", R_w2c, X) + t_w2c[None, :, None]  # back to the camera frame
    if backend == "smpl":
        assert torch.allclose(X_c[:, :, 0], pelvis_c, atol=1e-9)
    else:
        hips_smpl = torch.from_numpy(smpl_rest_joints()[HIPS].mean(0) - SMPL_J0)
        want = pelvis_c + (rotvec_to_rotmat(root_c) @ hips_smpl)
        assert torch.allclose(X_c[:, :, HIPS].mean(2), want, atol=1e-9)
        assert (X_c[:, :, 0] - pelvis_c).norm(dim=-1).max() < 0.08
