"""Retargeting source motion to the body model: targets, floor, IK, contacts, errors.

The source side is joint positions (T, 22, 3) in SMPL order, z-up world, metres, at the output
rate; :func:`bvh_targets` builds them from a BVH file (drop a synthetic first frame, resample the
local rotations by slerp and the translations linearly, forward kinematics, units, axes, joint
map). :func:`retarget` then fits the clip's shape, places the spine targets, solves the IK,
puts the floor at z = 0 and labels contacts.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch

from ..body.base import BodyModel
from ..body.skeleton import CONTACT_JOINTS, SMPL_JOINTS
from ..config import step_params
from .bvh import BvhMotion, fk_local, has_synthetic_first_frame
from .ik import call_model, fit_shape, rest_joints, solve_ik
from .resample import resample_linear, resample_positions, resample_rotations, snap_fps
from .sources import SourceSet

log = logging.getLogger(__name__)

J = {n: i for i, n in enumerate(SMPL_JOINTS)}
FREE, DIRECT, SPINE = 0, 1, 2
KIND_NAMES = {FREE: "free", DIRECT: "direct", SPINE: "spine"}
SPINE_CHAIN = ("pelvis", "spine1", "spine2", "spine3", "neck")  # the model's spine, after the hip mid-point
FOOT_JOINTS = (J["left_ankle"], J["right_ankle"], J["left_foot"], J["right_foot"])

# y-up (BVH) to z-up world: x stays, y becomes z, z becomes -y (a +90 degree turn about x)
Y_UP_TO_Z_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])


def up_to_z(up: str) -> np.ndarray:
    """Rotation taking a ``"y"``- or ``"z"``-up frame to the z-up world (3x3)."""
    if up == "y":
        return Y_UP_TO_Z_UP
    if up == "z":
        return np.eye(3)
    raise ValueError(f"unsupported up axis {up!r} (y or z)")


@dataclass
class SourceClip:
    """Source joints of one clip, ready for :func:`retarget` (z-up world, metres)."""

    targets: np.ndarray  # (T, 22, 3); rows of non-direct joints are filled by retarget
    kinds: np.ndarray  # (22,) int8: FREE / DIRECT / SPINE
    spine: np.ndarray  # (T, K, 3) source spine polyline from the hip mid-point to the neck source joint
    fps: float
    source_fps: float
    dropped_first_frame: bool = False
    source_frames: int = 0
    rotations: np.ndarray | None = None  # (T, 22, 3, 3) world rotations of the direct source joints


def bvh_targets(motion: BvhMotion, source: SourceSet, fps: float = 30.0, drop_synthetic: bool = True) -> SourceClip:
    """Joint targets of a BVH clip: synthetic first frame dropped, resampled, metres, z-up, mapped.

    Resampling works on the local transforms (slerp of rotations, linear translations), then
    forward kinematics, so bone lengths are exact at every output frame.
    """
    dropped = bool(drop_synthetic and has_synthetic_first_frame(motion))
    n_src = motion.num_frames
    if dropped:
        motion = motion.frames(slice(1, None))
    src_fps = snap_fps(motion.fps)
    R = motion.local_rotations()
    t = motion.local_translations()
    if abs(src_fps - fps) > 1e-9:
        pos = resample_positions(motion.num_frames, src_fps, fps)
        R, t = resample_rotations(R, pos), resample_linear(t, pos)
    G, P = fk_local(R, t, motion.skeleton.parents)
    A = up_to_z(source.up)
    P = np.einsum("ij,tkj->tki", A, P * source.unit_m)
    G = np.einsum("ij,tkjl->tkil", A, G)  # world rotation of each source segment
    names = motion.skeleton.names
    X = np.zeros((P.shape[0], 22, 3))
    rot = np.tile(np.eye(3), (P.shape[0], 22, 1, 1))
    kinds = np.zeros(22, np.int8)
    for smpl, src in source.direct.items():
        X[:, J[smpl]] = P[:, names.index(src)]
        rot[:, J[smpl]] = G[:, names.index(src)]
        kinds[J[smpl]] = DIRECT
    hip_mid = 0.5 * (X[:, J["left_hip"]] + X[:, J["right_hip"]])
    spine = np.concatenate([hip_mid[:, None], P[:, [names.index(n) for n in source.spine]]], axis=1)
    spine = _drop_zero_segments(spine)
    if spine.shape[1] >= 2:  # pelvis and spine1-3 without a direct source joint go on the source spine
        kinds[[J[n] for n in SPINE_CHAIN if kinds[J[n]] != DIRECT]] = SPINE
    return SourceClip(
        targets=X, kinds=kinds, spine=spine, fps=fps, source_fps=src_fps,
        dropped_first_frame=dropped, source_frames=n_src, rotations=rot,
    )


def _drop_zero_segments(poly: np.ndarray, tol: float = 1e-4) -> np.ndarray:
    """Remove polyline points that coincide with their predecessor in every frame (zero bones)."""
    if poly.shape[1] < 2:
        return poly
    seg = np.linalg.norm(np.diff(poly, axis=1), axis=-1).max(0)  # (K-1,)
    keep = np.concatenate([[True], seg > tol])
    return poly[:, keep]


def points_along(poly: np.ndarray, fractions: np.ndarray) -> np.ndarray:
    """Points at arc-length ``fractions`` (F,) of a per-frame polyline (T, K, 3) -> (T, F, 3)."""
    seg = np.linalg.norm(np.diff(poly, axis=1), axis=-1)  # (T, K-1)
    cum = np.concatenate([np.zeros((len(poly), 1)), np.cumsum(seg, axis=1)], axis=1)  # (T, K)
    s = fractions[None, :] * cum[:, -1:]  # (T, F)
    idx = np.clip((cum[:, None, :] <= s[:, :, None]).sum(-1) - 1, 0, poly.shape[1] - 2)  # (T, F)
    t_ = np.take_along_axis(cum, idx, 1)
    L = np.take_along_axis(seg, idx, 1)
    a = np.clip((s - t_) / np.maximum(L, 1e-12), 0.0, 1.0)[..., None]
    p0 = np.take_along_axis(poly, idx[..., None], 1)
    p1 = np.take_along_axis(poly, idx[..., None] + 1, 1)
    return (1 - a) * p0 + a * p1


def spine_targets(spine: np.ndarray, rest: np.ndarray) -> np.ndarray:
    """Targets of pelvis, spine1..3 on the source spine at the model's arc-length fractions.

    Args:
        spine (T, K, 3): source polyline from the hip mid-point to the neck source joint.
        rest (22, 3): the model's rest joints (its spine: hip mid-point, pelvis, spine1..3, neck).
    Returns:
        (T, 4, 3) targets of ``pelvis, spine1, spine2, spine3``.
    """
    chain = np.concatenate([0.5 * (rest[[J["left_hip"]]] + rest[[J["right_hip"]]]), rest[[J[n] for n in SPINE_CHAIN]]])
    seg = np.linalg.norm(np.diff(chain, axis=0), axis=-1)
    frac = np.cumsum(seg)[:-1] / seg.sum()  # pelvis .. spine3
    return points_along(spine, frac)


# ------------------------------------------------------------------------------------------
# Floor and contacts
# ------------------------------------------------------------------------------------------


def speeds(x: np.ndarray, fps: float) -> np.ndarray:
    """Speed (m/s) of points (T, K, 3): the slower of the backward and forward differences, so a
    foot is still on the frame it lands and the frame it lifts. (T, K)."""
    if len(x) < 2:
        return np.zeros(x.shape[:-1])
    d = np.linalg.norm(np.diff(x, axis=0), axis=-1) * fps  # (T-1, K)
    back = np.concatenate([d[:1], d])
    fwd = np.concatenate([d, d[-1:]])
    return np.minimum(back, fwd)


def estimate_floor(heights: np.ndarray, speed: np.ndarray, max_speed: float = 0.2, fraction: float = 0.5) -> float:
    """Floor height from the lowest foot contacts.

    Args:
        heights (T, K): heights of foot points already offset to their soles (joint height minus
            its height above the sole when standing).
        speed (T, K): their speeds (m/s).
        max_speed: a point slower than this is in contact candidate.
        fraction: the floor is the median of the lowest ``fraction`` of the per-frame lowest
            contact heights (robust to a foot dragged high or a hop).
    Returns:
        the floor height; with no slow point in the clip, the 5th percentile of the per-frame minima.
    """
    h = np.where(speed < max_speed, heights, np.inf).min(1)
    h = h[np.isfinite(h)]
    if h.size == 0:
        log.warning("no foot contact found (every foot point moves faster than %.2f m/s); floor from the lowest points", max_speed)
        return float(np.percentile(heights.min(1), 5))
    h = np.sort(h)[: max(1, int(np.ceil(fraction * h.size)))]
    return float(np.median(h))


def sole_offsets(model: BodyModel, shape: torch.Tensor) -> np.ndarray:
    """Height above the sole of each foot joint (ankles, toe bases) in the model's rest pose (4,).

    From the lowest vertex when the model gives vertices; zeros (the joints are the floor) otherwise.
    """
    dtype = shape.dtype
    z = torch.zeros(3, dtype=dtype)
    with torch.no_grad():
        out = call_model(model, "forward", z, torch.zeros(21, 3, dtype=dtype), z, shape, keypoints=False, vertices=True)
    if out.vertices is None or out.vertices.shape[-2] == 0:
        log.warning("%s gives no vertices: the floor is put at the foot joints", model.name)
        return np.zeros(len(FOOT_JOINTS))
    low = float(out.vertices[..., 1].min())  # model frame: y up
    return out.joints[..., list(FOOT_JOINTS), 1].cpu().numpy().astype(float).reshape(-1) - low


def contacts(joints: np.ndarray, fps: float, sole: np.ndarray, params: dict[str, Any]) -> np.ndarray:
    """Contact labels (T, 22) bool: a joint is in contact when low and slow.

    Ankles and toe bases: height above the floor below their rest sole offset plus
    ``contact_margin_m``; pelvis, knees, wrists (HuMoR's other contact joints): below
    ``contact_height_m``; all: speed below ``contact_speed_mps``. Other joints are never in contact.
    """
    z = joints[..., 2]
    v = speeds(joints, fps)
    thr = np.full(22, -np.inf)
    for j in CONTACT_JOINTS:
        thr[j] = params["contact_height_m"]
    thr[list(FOOT_JOINTS)] = sole + params["contact_margin_m"]
    return (z < thr[None]) & (v < params["contact_speed_mps"])


# ------------------------------------------------------------------------------------------
# The whole retargeting of one clip
# ------------------------------------------------------------------------------------------

def mocap_params(overrides: dict[str, Any] | None = None) -> dict[str, Any]:
    """The ``steps.mocap`` parameters with their defaults (the config schema is their one source)."""
    return step_params("mocap", overrides or {})


@dataclass
class Retargeted:
    """One retargeted clip (z-up world, metres, floor at z = 0)."""

    root_orient: np.ndarray  # (T, 3)
    pose_body: np.ndarray  # (T, 21, 3)
    trans: np.ndarray  # (T, 3)
    shape: np.ndarray  # (S,)
    joints: np.ndarray  # (T, 22, 3) the body model's joints
    targets: np.ndarray  # (T, 22, 3) the source targets (same floor shift)
    kinds: np.ndarray  # (22,) int8
    err_mm: np.ndarray  # (T, 22) joint position error
    contacts: np.ndarray  # (T, 22) bool
    fps: float
    floor_shift: float  # metres subtracted from z
    stats: dict[str, float] = field(default_factory=dict)


def retarget(model: BodyModel, src: SourceClip, params: dict[str, Any] | None = None) -> Retargeted:
    """Fit shape and poses of ``model`` to a source clip; floor at z = 0; contacts; errors."""
    p = mocap_params(params)
    dtype = torch.float64
    X = np.array(src.targets, dtype=float)
    kinds = src.kinds
    direct = kinds == DIRECT
    Xt = torch.from_numpy(X)
    shape = fit_shape(model, Xt, direct, prior_weight=p["shape_prior_weight"]).to(dtype)
    with torch.no_grad():
        rest = rest_joints(model, shape).cpu().numpy()
    spine_idx = [J[n] for n in SPINE_CHAIN[:-1]]
    spine_mask = kinds[spine_idx] == SPINE
    if spine_mask.any():
        st = spine_targets(src.spine, rest)
        for k, j in enumerate(spine_idx):
            if spine_mask[k]:
                X[:, j] = st[:, k]
    w = np.where(kinds == DIRECT, 1.0, np.where(kinds == SPINE, p["spine_weight"], 0.0))
    Xt = torch.from_numpy(X)
    res = solve_ik(
        model, Xt, torch.from_numpy(w), shape, iters=p["ik_iters"], refine_shape=p["refine_shape"],
        shape_prior_weight=p["shape_prior_weight"],
        source_rotations=None if src.rotations is None or not p["source_twists"] else torch.from_numpy(src.rotations),
        source_mask=torch.from_numpy((kinds == DIRECT) & (np.arange(22) > 0)),
        pose_prior=p["pose_prior"],
        pose_smooth=p["pose_smooth"],
    )
    # floor from the lowest foot contacts of the fitted body
    with torch.no_grad():
        joints = call_model(model, "joints", res.root_orient, res.pose_body, res.trans, res.shape.expand(len(X), -1)).to(dtype).cpu().numpy()
    sole = sole_offsets(model, res.shape)
    feet = joints[:, list(FOOT_JOINTS)]
    floor = estimate_floor(feet[..., 2] - sole[None], speeds(feet, src.fps), max_speed=p["floor_speed_mps"])
    shift = np.array([0.0, 0.0, floor])
    joints = joints - shift
    X = X - shift
    trans = res.trans.cpu().numpy() - shift
    err = np.linalg.norm(joints - X, axis=-1) * 1000.0
    con = contacts(joints, src.fps, sole, p)
    stats = error_stats(err, kinds)
    return Retargeted(
        root_orient=res.root_orient.cpu().numpy(),
        pose_body=res.pose_body.cpu().numpy(),
        trans=trans,
        shape=res.shape.cpu().numpy(),
        joints=joints,
        targets=X,
        kinds=kinds,
        err_mm=err,
        contacts=con,
        fps=src.fps,
        floor_shift=floor,
        stats=stats,
    )


def error_stats(err_mm: np.ndarray, kinds: np.ndarray) -> dict[str, float]:
    """Mean and max joint error (mm) over the direct joints, and the mean over the spine targets."""
    d = err_mm[:, kinds == DIRECT]
    s = err_mm[:, kinds == SPINE]
    return {
        "mean_err_mm": float(d.mean()) if d.size else float("nan"),
        "max_err_mm": float(d.max()) if d.size else float("nan"),
        "spine_err_mm": float(s.mean()) if s.size else float("nan"),
    }
