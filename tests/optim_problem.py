"""A small synthetic fitting problem with a known answer (test-only body model)."""

import math

import numpy as np
import torch

from slahmr.geometry import project, rotmat_to_rotvec, rotvec_to_rotmat, transform_points
from slahmr.optim.scene import Chunk
from toy_body import ToyBody


def cameras(T, scale=1.0):
    """A camera walking along +x while panning; world = first camera (R_0 = I, t_0 = 0)."""
    yaw = torch.linspace(0, 0.3, T)
    R = rotvec_to_rotmat(torch.stack([torch.zeros(T), yaw, torch.zeros(T)], -1))
    C = torch.stack([torch.linspace(0, 1.5, T), 0.02 * torch.sin(torch.arange(T) * 0.5), torch.zeros(T)], -1)
    t = -(R @ C[..., None])[..., 0]
    return R, t / scale


def make_problem(B=2, T=30, sfm_scale=1.0, seed=0, speed=0.03):
    """People walking in front of a moving camera; returns (chunk, truth dict, body), float64."""
    old = torch.get_default_dtype()
    torch.set_default_dtype(torch.float64)
    try:
        return _make_problem(B, T, sfm_scale, seed, speed)
    finally:
        torch.set_default_dtype(old)


def _make_problem(B, T, sfm_scale, seed, speed):
    g = torch.Generator().manual_seed(seed)
    body = ToyBody(torch.float64)
    R, t_metric = cameras(T)
    _, t_sfm = cameras(T, scale=sfm_scale)
    pose = 0.2 * torch.randn(B, 1, 21, 3, generator=g).expand(B, T, 21, 3).clone()
    pose[..., 0, 0] = 0.3 * torch.sin(torch.arange(T) * 0.3)  # left hip swings
    # upright people (SMPL y-up -> camera y-down: rotate 180 deg about x), facing the camera
    root = torch.zeros(B, T, 3)
    root[..., 0] = math.pi
    root[..., 1] = 0.1 * torch.arange(B)[:, None]
    start = torch.stack([torch.tensor([-0.8 + 0.8 * b, 0.5, 4.0 + b]) for b in range(B)])
    vel = torch.tensor([speed, 0.0, -speed / 3])
    trans = start[:, None] + vel * torch.arange(T)[None, :, None]
    shape = torch.zeros(B, 2)
    kp_w = body(root, pose, trans, shape[:, None]).keypoints
    uv = project(transform_points(R, t_metric, kp_w), torch.tensor([500.0, 500.0, 320.0, 240.0]).expand(T, 4))
    kp = torch.cat([uv, torch.ones_like(uv[..., :1])], -1)
    # tracker init in the camera frame (exact here)
    R_root_w = rotvec_to_rotmat(root)
    J0 = body.rest_joints(shape)[:, 0]
    cam_root = rotmat_to_rotvec(R[None] @ R_root_w)
    pelvis_c = transform_points(R, t_metric, (trans + J0[:, None])[..., None, :].transpose(0, 1).reshape(T, B, 3)).reshape(T, B, 3).transpose(0, 1)
    chunk = Chunk(
        track_ids=[f"{b:03d}" for b in range(B)], frame_index=np.arange(T), vis=torch.ones(B, T, dtype=torch.int8),
        keypoints=kp, cam_R=R, cam_t=t_sfm, intrins=torch.tensor([500.0, 500.0, 320.0, 240.0]).expand(T, 4).clone(),
        opt_scale=True, cam_root_orient=cam_root, cam_pose_body=pose, cam_trans=pelvis_c - J0[:, None],
        fps=30.0, width=640, height=480,
    )
    truth = {"root": root, "trans": trans, "pose": pose, "shape": shape, "joints": body.joints(root, pose, trans, shape[:, None])}
    return chunk, truth, body
