"""BVH export of body-model motion (the SMPL 22-joint skeleton), e.g. for Blender.

The file's rest pose is the model's T-pose standing upright in the export frame (z up by
default, metres); the root carries the pelvis position and every joint three Euler rotation
channels. Joint positions read back from the file (by any BVH reader using the usual
conventions, e.g. :func:`slahmr.mocap.bvh.read_bvh`) are the model's joints.

In Blender: File > Import > Motion Capture (.bvh), Forward ``Y``, Up ``Z``, scale 1 (for the
default ``up="z"``), or the importer's defaults (``-Z`` forward, ``Y`` up) for ``up="y"``.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from ..body.skeleton import SMPL_JOINTS, SMPL_PARENTS
from .bvh import write_bvh
from .retarget import Y_UP_TO_Z_UP

J = {n: i for i, n in enumerate(SMPL_JOINTS)}


def body_bvh_arrays(
    root_orient: np.ndarray,
    pose_body: np.ndarray,
    trans: np.ndarray,
    rest_joints: np.ndarray,
    up: str = "z",
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """BVH offsets (22, 3), local rotations (T, 22, 3, 3) and root positions (T, 3).

    Args:
        root_orient (T, 3), pose_body (T, 21, 3), trans (T, 3): body parameters in a z-up world.
        rest_joints (22, 3): the model's rest joints for the clip's shape (model frame, y up).
        up: ``"z"`` keeps the z-up world; ``"y"`` turns it to y up (x stays, z-up becomes y-up).
    """
    A = Y_UP_TO_Z_UP  # model frame (y up) -> z-up rest pose
    W = np.eye(3) if up == "z" else Y_UP_TO_Z_UP.T  # z-up world -> export frame
    if up not in ("z", "y"):
        raise ValueError(f"up must be 'z' or 'y', got {up!r}")
    rest = np.asarray(rest_joints, float)
    aa = np.concatenate([np.asarray(root_orient, float)[:, None], np.asarray(pose_body, float).reshape(-1, 21, 3)], axis=1)
    L = Rotation.from_rotvec(aa.reshape(-1, 3)).as_matrix().reshape(-1, 22, 3, 3)
    B = W @ A  # model frame -> export rest frame
    local = np.einsum("ij,tkjl,ml->tkim", B, L, B)  # B L B^T
    local[:, 0] = W @ L[:, 0] @ B.T  # root: world rotation after the rest turn
    par = np.array([max(p, 0) for p in SMPL_PARENTS])
    offsets = (rest - rest[par]) @ B.T
    offsets[0] = B @ rest[0]
    root = (rest[0] + np.asarray(trans, float)) @ W.T
    return offsets, local, root


def end_sites(rest_joints: np.ndarray, up: str = "z") -> dict[int, np.ndarray]:
    """End Site offsets for the leaves (head, toe bases, wrists), in the export rest frame."""
    rest = np.asarray(rest_joints, float)
    B = (np.eye(3) if up == "z" else Y_UP_TO_Z_UP.T) @ Y_UP_TO_Z_UP

    def along(a: str, b: str, length: float) -> np.ndarray:
        d = rest[J[b]] - rest[J[a]]
        return B @ (length * d / max(np.linalg.norm(d), 1e-9))

    return {
        J["head"]: B @ np.array([0.0, 0.12, 0.0]),
        J["left_foot"]: along("left_ankle", "left_foot", 0.06),
        J["right_foot"]: along("right_ankle", "right_foot", 0.06),
        J["left_wrist"]: along("left_elbow", "left_wrist", 0.08),
        J["right_wrist"]: along("right_elbow", "right_wrist", 0.08),
    }


def write_body_bvh(
    path: str | os.PathLike,
    root_orient: np.ndarray,
    pose_body: np.ndarray,
    trans: np.ndarray,
    rest_joints: np.ndarray,
    fps: float,
    *,
    up: str = "z",
    order: str = "ZXY",
) -> Path:
    """Write body-model motion (z-up world, metres) as a BVH file of the 22 SMPL joints."""
    offsets, local, root = body_bvh_arrays(root_orient, pose_body, trans, rest_joints, up=up)
    return write_bvh(
        path, SMPL_JOINTS, SMPL_PARENTS, offsets, local, root, 1.0 / fps, end_sites=end_sites(rest_joints, up), order=order
    )
