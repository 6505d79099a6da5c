"""A small synthetic fitting problem with a known answer (test-only body model)."""

import math

import numpy as np
import torch

from slahmr import artifacts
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


def write_chunk_artifacts(tmp_path, chunk, drop_track=None, frame_dir="frames"):
    """frames/tracks/keypoints/cameras artifacts of a problem (the chunk is frames 5..T+4)."""
    B, T = chunk.B, chunk.T
    N = T + 5  # the sequence is longer than the chunk: the chunk is frames 5..T+4
    fi = np.arange(5, 5 + T)
    artifacts.write(
        tmp_path / "frames.h5", "frames",
        {"file_name": [f"{i:06d}.jpg" for i in range(N)], "source_index": np.arange(N), "source_name": [str(i) for i in range(N)],
         "timestamp": np.arange(N) / 30.0, "image_size": np.tile([640, 480], (N, 1))},
        {"fps": 30.0, "source_fps": 30.0, "source": "x", "source_kind": "images", "source_width": 640, "source_height": 480,
         "rotation_deg": 0, "scale": 1.0, "width": 640, "height": 480, "frame_dir": frame_dir},
    )

    def seq(x, fill=0.0):
        out = np.full((B, N) + tuple(x.shape[2:]), fill, dtype=np.float32)
        out[:, fi] = x.numpy()
        return out

    vis = np.full((B, N), -1, np.int8)
    vis[:, fi] = 1
    if drop_track is not None:
        vis[drop_track, fi[10:]] = -1  # too short inside the chunk
    artifacts.write(
        tmp_path / "tracks.h5", "tracks",
        {"track_ids": chunk.track_ids, "vis": vis, "boxes": np.zeros((B, N, 4), np.float32), "root_orient": seq(chunk.cam_root_orient),
         "pose_body": seq(chunk.cam_pose_body), "betas": np.zeros((B, N, 10), np.float32), "cam_trans": seq(chunk.cam_trans),
         "interpolated": np.zeros((B, N), bool), "shot": np.zeros(N, np.int32)},
        {"source_format": "synth", "source": "x", "focal": 500.0, "width": 640, "height": 480, "selection": {}, "warnings": []},
    )
    artifacts.write(
        tmp_path / "keypoints.h5", "keypoints",
        {"track_ids": chunk.track_ids, "keypoints": seq(chunk.keypoints)},
        {"source_format": "synth", "source": "x", "conf_threshold": 0.4, "warnings": []},
    )
    artifacts.write(
        tmp_path / "cameras.h5", "cameras",
        {"frame_index": fi, "R_w2c": chunk.cam_R.numpy(), "t_w2c": chunk.cam_t.numpy(), "intrins": chunk.intrins.numpy(),
         "status": np.zeros(T, np.int8)},
        {"method": "ground_truth", "units": "sfm", "opt_scale": True, "status_names": artifacts.CAMERA_STATUS,
         "diagnostics": {}, "width": 640, "height": 480},
    )
    return {k: tmp_path / f"{k}.h5" for k in ("frames", "tracks", "keypoints", "cameras")}
