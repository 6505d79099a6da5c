"""Array-level synthetic fitting problems with a known answer (no rendering).

For benchmarks and tests of the optimisation stages: ``B`` people on a floor, a moving camera, and
what a tracker and a 2D detector would report, with realistic noise. People move either with a
procedural gait (``motion="gait"``: needs no data, but its poses are far from real motion — the
open pose prior gives them an energy of ~390 against ~60 for mocap) or with retargeted mocap
clips (``motion="mocap"``: clips of a clip store, :func:`load_clips`), placed at a random heading
and position:

* 2D keypoints: the body model's COCO-17 keypoints projected, plus pixel noise, confidences,
  random dropouts and truncation at the image border; people enter and leave the view;
* tracker initialisation: camera-frame root orientation and pose with rotation noise, and a
  camera-frame translation whose depth error is correlated over a track (scale/depth ambiguity),
  reported in SMPL's convention as a real tracker's (``BodyModel.to_smpl``);
* SfM cameras: the true cameras re-expressed in the first camera's frame and divided by an
  arbitrary scale (``true_alpha`` metres per SfM unit), with a small rotation noise.

The ground truth is returned in the same (first-camera, metric) world, so W-MPJPE-style metrics
can be computed directly, and ``true_alpha`` is the scale the fits should find.
"""

from __future__ import annotations

import copy
import fnmatch
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from torch import Tensor

from ..body.base import BodyModel
from ..geometry import invert_rigid, look_at, project, rotmat_to_rotvec, rotvec_to_rotmat, transform_points
from ..mocap.store import read_store
from ..optim.scene import Chunk

SMPL_TO_ZUP = torch.tensor([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])  # SMPL y-up -> world z-up


@dataclass
class Problem:
    chunk: Chunk  # what the fits see
    joints: Tensor  # (B,T,22,3) true joints, first-camera world, metres
    mask: Tensor  # (B,T) bool, frames with ground truth (the person's visible span)
    true_alpha: float  # metres per SfM unit
    root_orient: Tensor  # (B,T,3) true, first-camera world
    trans: Tensor  # (B,T,3)
    pose_body: Tensor  # (B,T,21,3)
    shape: Tensor | None = None  # (B,S) true shapes
    clips: list[str] = field(default_factory=list)  # the mocap clip (and first frame) of each person


@dataclass
class Clip:
    """One retargeted mocap clip in its z-up world (floor z = 0, metres), at the problem's fps."""

    name: str
    root_orient: Tensor  # (N,3)
    pose_body: Tensor  # (N,21,3)
    trans: Tensor  # (N,3)
    shape: Tensor  # (S,)


def load_clips(stores: Sequence[str | Path], patterns: Sequence[str] = ("*",), min_frames: int = 0) -> list[Clip]:
    """Clips of clip stores (``slahmr mocap import``) whose names match any fnmatch pattern.

    Args:
        stores: clip-store files. patterns: clip-name patterns (e.g. the prior's validation clips).
        min_frames: skip shorter clips.
    Returns:
        the clips, sorted by name (float64).
    """
    out = []
    for path in stores:
        store = read_store(path)
        for name in store.names:
            if not any(fnmatch.fnmatchcase(name, p) for p in patterns):
                continue
            c = store.clip(name)
            if len(c["trans"]) < min_frames:
                continue
            t = lambda k, c=c: torch.as_tensor(np.asarray(c[k]), dtype=torch.float64)  # noqa: E731
            out.append(Clip(name, t("root_orient"), t("pose_body"), t("trans"), t("shape")))
    return sorted(out, key=lambda c: c.name)


def _rot_z(yaw: Tensor) -> Tensor:
    return rotvec_to_rotmat(torch.stack([torch.zeros_like(yaw), torch.zeros_like(yaw), yaw], -1))


def _mocap_people(body64: BodyModel, clips: Sequence[Clip], B: int, T: int, start: Tensor, heading: Tensor, g: torch.Generator):
    """People animated by clips: person b plays clip ``order[b mod len(clips)]`` (a seeded
    permutation) from a random first frame, turned by ``heading[b]`` about z, its mean floor
    position moved to ``start[b]``.

    Returns ``(root (B,T,3), pose (B,T,21,3), trans (B,T,3), shape (B,S), names)``, z-up world.
    """
    if not clips:
        raise ValueError("motion='mocap' needs clips (see load_clips)")
    roots, poses, transs, shapes, names = [], [], [], [], []
    order = torch.randperm(len(clips), generator=g).tolist()
    for b in range(B):
        c = clips[order[b % len(clips)]]
        n = len(c.trans)
        if n < T:
            raise ValueError(f"clip {c.name} has {n} frames, the problem needs {T}")
        a = int(torch.randint(0, n - T + 1, (1,), generator=g))
        Rz = _rot_z(heading[b])
        R = Rz @ rotvec_to_rotmat(c.root_orient[a : a + T])
        J0 = body64.rest_joints(c.shape)[0]
        pelvis = (c.trans[a : a + T] + J0) @ Rz.T  # the pelvis moves with the rotation, not trans
        shift = torch.cat([start[b] - pelvis[:, :2].mean(0), torch.zeros(1, dtype=pelvis.dtype)])
        roots.append(rotmat_to_rotvec(R))
        poses.append(c.pose_body[a : a + T])
        transs.append(pelvis + shift - J0)
        shapes.append(c.shape)
        names.append(f"{c.name}@{a}")
    return torch.stack(roots), torch.stack(poses), torch.stack(transs), torch.stack(shapes), names


def _gait(T: int, fps: float, speed: float, phase: float, g: torch.Generator) -> Tensor:
    """A procedural walking pose (T,21,3): hips, knees, ankles and arms swing with the stride."""
    t = torch.arange(T, dtype=torch.float64) / fps
    freq = 0.9 + 0.6 * speed  # strides per second
    w = 2 * math.pi * freq * t + phase
    amp = 0.15 + 0.25 * min(speed, 1.5) if speed > 0 else 0.0  # standing people do not swing
    pose = torch.zeros(T, 21, 3, dtype=torch.float64)
    # joints 1..21 -> rows 0..20: hips 0/1, knees 3/4, ankles 6/7, shoulders 15/16, elbows 17/18
    pose[:, 0, 0] = -amp * torch.sin(w)  # left hip flexion (negative x = forward in SMPL)
    pose[:, 1, 0] = amp * torch.sin(w)
    pose[:, 3, 0] = amp * (1 + torch.cos(w)).clamp(min=0) * 0.8  # knees bend backwards (+x)
    pose[:, 4, 0] = amp * (1 - torch.cos(w)).clamp(min=0) * 0.8
    pose[:, 6, 0] = -0.1 * torch.sin(w)
    pose[:, 7, 0] = 0.1 * torch.sin(w)
    pose[:, 15, 2] = -1.2  # arms down from the T-pose
    pose[:, 16, 2] = 1.2
    pose[:, 15, 0] = 0.5 * amp * torch.sin(w)
    pose[:, 16, 0] = -0.5 * amp * torch.sin(w)
    pose[:, 17, 1] = -0.3
    pose[:, 18, 1] = 0.3
    pose += 0.03 * torch.randn(1, 21, 3, generator=g, dtype=torch.float64)  # personal style
    return pose


def _people(body64: BodyModel, people: int, frames: int, fps: float, motion: str, clips: Sequence[Clip], g: torch.Generator):
    """The people (float64, z-up world, feet on the floor z = 0): shapes, and motion on a 4 m x 4 m
    patch 4-8 m ahead of the camera's start with various headings (and speeds for the gait).

    Returns ``(root (B,T,3), R_root (B,T,3,3), pose (B,T,21,3), trans (B,T,3), shape (B,S),
    joints (B,T,22,3), keypoints (B,T,17,3), clip names)``.
    """
    B, T, D = people, frames, torch.float64
    shape = 0.5 * torch.randn(B, body64.num_shape, generator=g, dtype=D)
    speeds = torch.tensor([0.0, 0.8, 1.2, 1.0, 0.6, 1.4][:B] if B <= 6 else [1.0] * B, dtype=D)
    heading = 2 * math.pi * torch.rand(B, generator=g, dtype=D)
    start = torch.stack([torch.rand(B, generator=g, dtype=D) * 4 - 2, 4 + torch.rand(B, generator=g, dtype=D) * 4], -1)
    t = torch.arange(T, dtype=D) / fps
    names: list[str] = []
    if motion == "mocap":
        root, pose, trans, shape, names = _mocap_people(body64, clips, B, T, start, heading, g)
        R_root = rotvec_to_rotmat(root)
    elif motion == "gait":
        pose = torch.stack([_gait(T, fps, float(speeds[b]), float(2 * math.pi * torch.rand(1, generator=g)), g) for b in range(B)])
        turn = 0.3 * torch.randn(B, 1, generator=g, dtype=D) * t  # slow turns
        yaw = heading[:, None] + turn
        dirs = torch.stack([-torch.sin(yaw), torch.cos(yaw)], -1)  # walking direction on the floor
        step = speeds[:, None, None] * dirs / fps
        xy = start[:, None] + torch.cumsum(step, dim=1) - step[:, :1]
        # root orientation: SMPL faces +z; in the z-up world it should face the walking direction
        R_root = _rot_z(yaw) @ rotvec_to_rotmat(torch.tensor([math.pi / 2, 0.0, 0.0], dtype=D))  # SMPL y-up -> z-up, facing +y
        root = rotmat_to_rotvec(R_root)
        trans = torch.cat([xy, torch.zeros(B, T, 1, dtype=D)], -1)
    else:
        raise ValueError(f"motion {motion!r}: gait | mocap")
    with torch.no_grad():
        if motion == "gait":
            J = body64.joints(root, pose, trans, shape[:, None])
            lowest = J[..., [7, 8, 10, 11], 2].amin(dim=(-1, -2))  # feet on the floor at z = 0
            trans[..., 2] -= lowest[:, None]
        J = body64.joints(root, pose, trans, shape[:, None])
        kp_w = body64.keypoints(root, pose, trans, shape[:, None])
    return root, R_root, pose, trans, shape, J, kp_w, names


def _camera(camera: str, J: Tensor, fps: float) -> tuple[Tensor, Tensor]:
    """The true world-to-camera ``(R (T,3,3), t (T,3))``: 1.6 m high, walking toward the group
    (walk), panning in place to follow it (pan), or standing (static)."""
    T, D = J.shape[1], J.dtype
    t = torch.arange(T, dtype=D) / fps
    centre = J[:, :, 0].mean(0)  # (T,3) group centre
    if camera == "walk":
        C = torch.stack([0.5 * torch.sin(0.8 * t), 0.9 * t, 1.6 + 0.02 * torch.sin(2 * math.pi * 1.8 * t)], -1)
    elif camera in ("pan", "static"):
        C = torch.tensor([0.0, 0.0, 1.6], dtype=D).expand(T, 3)
    else:
        raise ValueError(f"camera {camera!r}: walk | pan | static")
    target = centre if camera != "static" else centre[:1].expand(T, 3)
    return invert_rigid(look_at(C, target), C)


def _observations(kp_w: Tensor, R: Tensor, tw: Tensor, K: Tensor, width: int, height: int, kp_noise_px: float, dropout: float, g: torch.Generator):
    """What a 2D detector and a tracker report: keypoints ``(B,T,17,3)`` (pixels + confidence, 0
    where unseen) and track visibility ``vis (B,T)`` int8 (-1 outside the track, 0 missed, 1 seen).

    Keypoints are projected with pixel noise, random dropouts and truncation at the image border;
    each person is visible on a window covering at least 60 % of the chunk.
    """
    B, T, D = kp_w.shape[0], kp_w.shape[1], kp_w.dtype
    kp_c = transform_points(R, tw, kp_w)
    uv = project(kp_c, K)
    inside = (uv[..., 0] >= 0) & (uv[..., 0] < width) & (uv[..., 1] >= 0) & (uv[..., 1] < height) & (kp_c[..., 2] > 0.5)
    conf = (0.85 + 0.1 * torch.rand(B, T, 17, generator=g, dtype=D)) * inside
    conf[torch.rand(B, T, 17, generator=g, dtype=D) < dropout] = 0.0
    obs = torch.cat([uv + kp_noise_px * torch.randn(uv.shape, generator=g, dtype=D), conf[..., None]], -1) * (conf[..., None] > 0)
    vis_frames = (conf > 0).sum(-1) >= 6
    win = torch.zeros(B, T, dtype=torch.bool)
    for b in range(B):
        a = int(torch.randint(0, max(1, int(0.2 * T)), (1,), generator=g)) if b % 2 else 0
        e = T - (int(torch.randint(0, max(1, int(0.2 * T)), (1,), generator=g)) if b % 3 == 1 else 0)
        win[b, a:e] = True
    detected = vis_frames & win
    obs[~detected] = 0.0
    vis = torch.full((B, T), -1, dtype=torch.int8)
    for b in range(B):
        idx = torch.nonzero(detected[b]).flatten()
        if idx.numel():
            vis[b, idx[0] : idx[-1] + 1] = 0
            vis[b, detected[b]] = 1
    return obs, vis


def _tracker_init(body64: BodyModel, R: Tensor, tw: Tensor, R_root: Tensor, pose: Tensor, shape: Tensor, J: Tensor,
                  rot_noise: float, pose_noise: float, depth_noise: float, g: torch.Generator) -> tuple[Tensor, Tensor, Tensor]:
    """The tracker's camera-frame initialisation in SMPL's convention (``BodyModel.to_smpl``)
    ``(root_orient (B,T,3), pose_body (B,T,21,3), transl (B,T,3))``: rotation noise, and a depth
    error correlated over each track (the tracker assumes the mean shape)."""
    B, T, D = J.shape[0], J.shape[1], J.dtype
    R_cam_root = R[None] @ R_root
    noise = rotvec_to_rotmat(rot_noise * torch.randn(B, T, 3, generator=g, dtype=D))
    cam_root = rotmat_to_rotvec(noise @ R_cam_root)
    cam_pose = pose + pose_noise * torch.randn(pose.shape, generator=g, dtype=D)
    pelvis_c = transform_points(R, tw, J[:, :, 0:1])[:, :, 0]
    depth_scale = 1 + depth_noise * (torch.randn(B, 1, 1, generator=g, dtype=D) + 0.3 * torch.randn(B, T, 1, generator=g, dtype=D))
    root, pose_s, pelvis = body64.to_smpl(cam_root, cam_pose, pelvis_c * depth_scale)
    return root, pose_s, pelvis - body64.smpl_pelvis(torch.zeros(B, T, 10, dtype=D))


def _sfm_cameras(R: Tensor, tw: Tensor, g: torch.Generator) -> tuple[Tensor, Tensor]:
    """The true cameras in the first camera's frame ``(R_rel (T,3,3) with a slight rotation noise
    and R_rel[0] = I, t_rel (T,3) metric)``."""
    T, D = R.shape[0], R.dtype
    R0, t0 = R[0], tw[0]
    R_rel = R @ R0.T
    t_rel = tw - (R_rel @ t0[..., None])[..., 0]
    R_sfm = rotvec_to_rotmat(0.002 * torch.randn(T, 3, generator=g, dtype=D)) @ R_rel
    R_sfm[0] = torch.eye(3, dtype=D)
    return R_sfm, t_rel


def make_problem(
    body: BodyModel,
    people: int = 4,
    frames: int = 100,
    fps: float = 30.0,
    seed: int = 0,
    camera: str = "walk",
    true_alpha: float = 2.5,
    kp_noise_px: float = 3.0,
    dropout: float = 0.05,
    init_rot_noise: float = 0.08,
    init_pose_noise: float = 0.12,
    depth_noise: float = 0.12,
    width: int = 640,
    height: int = 480,
    focal: float = 500.0,
    dtype: torch.dtype = torch.float32,
    motion: str = "gait",
    clips: Sequence[Clip] = (),
) -> Problem:
    """A seeded synthetic problem (see the module docstring).

    ``camera``: walk | pan | static. ``motion``: gait (procedural) | mocap (``clips`` from
    :func:`load_clips`, each at least ``frames`` long and at ``fps``). One generator, drawn in a
    fixed order (people, observations, tracker, SfM noise), makes the problem.
    """
    g = torch.Generator().manual_seed(seed)
    B, T, D = people, frames, torch.float64
    body64 = copy.deepcopy(body).to(D)
    _, R_root, pose, trans, shape, J, kp_w, names = _people(body64, B, T, fps, motion, clips, g)
    R, tw = _camera(camera, J, fps)
    K = torch.tensor([focal, focal, width / 2, height / 2], dtype=D).expand(T, 4)
    obs, vis = _observations(kp_w, R, tw, K, width, height, kp_noise_px, dropout, g)
    cam_root, cam_pose, cam_trans = _tracker_init(body64, R, tw, R_root, pose, shape, J, init_rot_noise, init_pose_noise, depth_noise, g)
    R_sfm, t_rel = _sfm_cameras(R, tw, g)

    def f(x):
        return x.to(dtype)

    chunk = Chunk(
        track_ids=[f"{b + 1:03d}" for b in range(B)],
        frame_index=np.arange(T),
        vis=vis,
        keypoints=f(obs),
        cam_R=f(R_sfm),
        cam_t=f(t_rel / true_alpha),
        intrins=f(K.clone()),
        opt_scale=camera == "walk",
        cam_root_orient=f(cam_root),
        cam_pose_body=f(cam_pose),
        cam_trans=f(cam_trans),
        fps=fps,
        width=width,
        height=height,
        camera_method="synthetic",
    )
    # the ground truth in the first-camera world: pelvis' = R0 (J0s + trans) + t0 = J0s + trans'
    R0, t0 = R[0], tw[0]
    to_cam0 = lambda x: torch.einsum("ij,...j->...i", R0, x) + t0  # noqa: E731
    root_c0 = rotmat_to_rotvec(R0 @ R_root)
    J0s = body64.rest_joints(shape)[:, 0]
    trans_c0 = to_cam0(trans + J0s[:, None]) - J0s[:, None]
    return Problem(chunk, f(to_cam0(J)), vis >= 0, true_alpha, f(root_c0), f(trans_c0), f(pose), f(shape), names)
