"""The world initialisation of a chunk from the tracker: placement in the camera and the world."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from slahmr.body.anny_body import AnnyBody
from slahmr.body.convention import SMPL_J0, smpl_rest_joints
from slahmr.body.skeleton import SMPL_JOINTS
from slahmr.geometry import rotvec_to_rotmat
from slahmr.optim.scene import Chunk, from_tracker_camera, tracker_params, world_init
from smpl_files import random_smpl_body

F64 = torch.float64
HIPS = [SMPL_JOINTS.index("left_hip"), SMPL_JOINTS.index("right_hip")]


@pytest.fixture(scope="module")
def bodies(tmp_path_factory):
    return {"anny": AnnyBody(dtype=F64), "smpl": random_smpl_body(tmp_path_factory.mktemp("smpl"))}


def _chunk(root_c, pose_c, transl_c, R_w2c, t_w2c, betas=None, tracker_focal=None, intrins=(500.0, 500.0, 320.0, 240.0)):
    B, T = root_c.shape[:2]
    return Chunk(
        track_ids=[f"{b:03d}" for b in range(B)], frame_index=np.arange(T), vis=torch.ones(B, T, dtype=torch.int8),
        keypoints=torch.zeros(B, T, 17, 3, dtype=F64), cam_R=R_w2c, cam_t=t_w2c,
        intrins=torch.tensor(intrins, dtype=F64).expand(T, 4), opt_scale=False, cam_root_orient=root_c, cam_pose_body=pose_c,
        cam_trans=transl_c, fps=30.0, width=640, height=480, cam_betas=betas, tracker_focal=tracker_focal,
    )


@pytest.mark.parametrize("backend", ["anny", "smpl"])
def test_a_track_lands_where_the_tracker_put_it(backend, bodies):
    """The tracker's pelvis is at a known camera-frame point; the world initialisation puts the body
    there (SMPL family: its pelvis; anny: its hip centre on SMPL's hip centre)."""
    body = bodies[backend]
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
    root, pose, pelvis = tracker_params(chunk, body)
    root_w, trans_w = world_init(chunk, root, pelvis, body.rest_joints(shape)[:, 0])
    X = body.joints(root_w, pose, trans_w, shape[:, None])
    X_c = torch.einsum("tij,btkj->btki", R_w2c, X) + t_w2c[None, :, None]  # back to the camera frame
    if backend == "smpl":
        assert torch.allclose(X_c[:, :, 0], pelvis_c, atol=1e-9)
    else:
        hips_smpl = torch.from_numpy(smpl_rest_joints()[HIPS].mean(0) - SMPL_J0)
        want = pelvis_c + (rotvec_to_rotmat(root_c) @ hips_smpl)
        assert torch.allclose(X_c[:, :, HIPS].mean(2), want, atol=1e-9)
        assert (X_c[:, :, 0] - pelvis_c).norm(dim=-1).max() < 0.08


def test_the_trackers_camera_becomes_the_chunks():
    """PHALP's crop camera (focal 0.5 (W + H), centred) -> the chunk's intrinsics: same pixel, the
    depth scaled by the focal ratio; the world initialisation uses it."""
    B, T = 1, 2
    p_d = torch.tensor([[[0.5, -0.3, 6.0], [-0.2, 0.4, 9.0]]], dtype=F64)  # the tracker's pelvis, its camera
    intr = (502.0, 498.0, 330.0, 235.0)
    z = torch.zeros(B, T, 3, dtype=F64)
    chunk = _chunk(z, torch.zeros(B, T, 21, 3, dtype=F64), p_d - torch.tensor(SMPL_J0), torch.eye(3, dtype=F64).expand(T, 3, 3),
                   torch.zeros(T, 3, dtype=F64), tracker_focal=560.0, intrins=intr)
    p = from_tracker_camera(chunk, p_d)
    fd, (fx, fy, cx, cy) = 560.0, intr
    assert torch.allclose(fx * p[..., 0] / p[..., 2] + cx, fd * p_d[..., 0] / p_d[..., 2] + 320.0, atol=1e-9)
    assert torch.allclose(fy * p[..., 1] / p[..., 2] + cy, fd * p_d[..., 1] / p_d[..., 2] + 240.0, atol=1e-9)
    assert torch.allclose(p[..., 2], p_d[..., 2] * 500.0 / 560.0, atol=1e-12)
    assert torch.equal(from_tracker_camera(_chunk(z, z, z, chunk.cam_R, chunk.cam_t), p_d), p_d)  # no focal: as it is


def test_the_world_initialisation_starts_from_the_chunks_camera(bodies):
    smpl = bodies["smpl"]
    B, T = 1, 2
    p_d = torch.tensor([[[0.5, -0.3, 6.0], [-0.2, 0.4, 9.0]]], dtype=F64)
    z = torch.zeros(B, T, 3, dtype=F64)
    chunk = _chunk(z, torch.zeros(B, T, 21, 3, dtype=F64), p_d - smpl.smpl_pelvis(torch.zeros(B, T, 10, dtype=F64)),
                   torch.eye(3, dtype=F64).expand(T, 3, 3), torch.zeros(T, 3, dtype=F64), tracker_focal=560.0)
    _, _, pelvis = tracker_params(chunk, smpl)
    assert torch.allclose(pelvis, from_tracker_camera(chunk, p_d), atol=1e-12)
