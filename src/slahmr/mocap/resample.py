"""Rotation-aware resampling of skeletal motion: slerp of local rotations, linear translations.

Resampling happens on the *local* transforms (then forward kinematics), so bone lengths stay
exact and joints move on arcs, not chords. For an integer rate ratio (120 -> 30 fps) the output
frames coincide with source frames and the result is exact decimation.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation


def snap_fps(fps: float, rel_tol: float = 1e-4) -> float:
    """A rate written with a rounded frame time (``0.0333333`` s) back to the integer it means."""
    r = round(fps)
    return float(r) if r > 0 and abs(fps - r) <= rel_tol * fps else float(fps)


def resample_positions(n_src: int, src_fps: float, dst_fps: float) -> np.ndarray:
    """Fractional source frame index of every output frame, (N,).

    Output frame ``k`` is at time ``k / dst_fps`` from the first source frame; frames past the last
    source frame are not produced (never extrapolates).
    """
    if n_src < 1 or src_fps <= 0 or dst_fps <= 0:
        raise ValueError(f"cannot resample {n_src} frames from {src_fps} to {dst_fps} fps")
    duration = (n_src - 1) / src_fps
    n = int(np.floor(duration * dst_fps + 1e-6)) + 1
    return np.minimum(np.arange(n) * (src_fps / dst_fps), n_src - 1)


def quat_slerp(q0: np.ndarray, q1: np.ndarray, alpha: np.ndarray) -> np.ndarray:
    """Shortest-arc slerp between unit quaternions (...x4), ``alpha`` (...) in [0, 1] broadcast."""
    dot = np.sum(q0 * q1, axis=-1)
    q1 = np.where(dot[..., None] < 0, -q1, q1)
    dot = np.clip(np.abs(dot), 0.0, 1.0)
    theta = np.arccos(dot)
    s = np.sin(theta)
    small = s < 1e-8
    a = np.asarray(alpha, float)
    w0 = np.where(small, 1.0 - a, np.sin((1.0 - a) * theta) / np.where(small, 1.0, s))
    w1 = np.where(small, a, np.sin(a * theta) / np.where(small, 1.0, s))
    q = w0[..., None] * q0 + w1[..., None] * q1
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def resample_rotations(R: np.ndarray, pos: np.ndarray) -> np.ndarray:
    """Rotations (T, ..., 3, 3) at fractional frame positions ``pos`` (N,) by slerp -> (N, ..., 3, 3)."""
    R = np.asarray(R, float)
    lo, hi, a = _brackets(pos, R.shape[0])
    alpha = a.reshape(-1, *([1] * (R.ndim - 3)))
    q = Rotation.from_matrix(R.reshape(-1, 3, 3)).as_quat().reshape(*R.shape[:-2], 4)
    qi = quat_slerp(q[lo], q[hi], np.broadcast_to(alpha, q[lo].shape[:-1]))
    return Rotation.from_quat(qi.reshape(-1, 4)).as_matrix().reshape(len(pos), *R.shape[1:])


def resample_linear(x: np.ndarray, pos: np.ndarray) -> np.ndarray:
    """Values (T, ...) at fractional frame positions ``pos`` (N,) by linear interpolation."""
    x = np.asarray(x, float)
    lo, hi, a = _brackets(pos, x.shape[0])
    a = a.reshape(-1, *([1] * (x.ndim - 1)))
    return (1.0 - a) * x[lo] + a * x[hi]


def _brackets(pos: np.ndarray, T: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Source frames before and after each fractional position, and the weight of the later one."""
    lo = np.clip(np.floor(pos).astype(int), 0, T - 1)
    return lo, np.minimum(lo + 1, T - 1), pos - lo
