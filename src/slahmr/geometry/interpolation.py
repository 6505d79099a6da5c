"""Filling gaps in per-frame sequences: SO(3) slerp for rotations, linear for vectors (numpy).

Used on import (missing tracker frames) and for cameras (frames skipped by SfM). Values are only
interpolated *between* valid frames; outside the first/last valid frame they are held (or left,
``hold_ends=False``), and a mask of filled frames is returned so callers can flag them.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation, Slerp


def slerp_rotmats(times: np.ndarray, R: np.ndarray, query: np.ndarray) -> np.ndarray:
    """Slerp between key rotations.

    Args:
        times (K,): increasing key times; R (K,3,3): key rotations; query (Q,): times inside
            ``[times[0], times[-1]]`` (clipped to it).
    Returns:
        (Q,3,3) rotations.
    """
    times = np.asarray(times, dtype=float)
    if len(times) == 1:
        return np.repeat(np.asarray(R)[:1], len(query), axis=0)
    q = np.clip(np.asarray(query, dtype=float), times[0], times[-1])
    return Slerp(times, Rotation.from_matrix(R))(q).as_matrix()


def _segments(valid: np.ndarray) -> np.ndarray:
    idx = np.flatnonzero(valid)
    if idx.size == 0:
        raise ValueError("no valid frame to interpolate from")
    return idx


def fill_gaps_rotations(R: np.ndarray, valid: np.ndarray, hold_ends: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Fill invalid frames of a rotation sequence by slerp between the nearest valid frames.

    Args:
        R (T,3,3) or (T,3) axis-angle; valid (T,) bool.
    Returns:
        ``(filled, was_filled)``: same representation as ``R``; ``was_filled`` (T,) marks frames
        that were interpolated (or held at the ends).
    """
    R = np.asarray(R, dtype=float)
    rotvec = R.shape[-1] == 3 and R.ndim == 2
    mats = Rotation.from_rotvec(R).as_matrix() if rotvec else R.copy()
    valid = np.asarray(valid, bool)
    idx = _segments(valid)
    T = len(valid)
    out = mats.copy()
    inner = np.arange(idx[0], idx[-1] + 1)
    out[inner] = slerp_rotmats(idx, mats[idx], inner)
    if hold_ends:
        out[: idx[0]] = mats[idx[0]]
        out[idx[-1] + 1 :] = mats[idx[-1]]
    filled = ~valid
    if not hold_ends:
        filled &= (np.arange(T) >= idx[0]) & (np.arange(T) <= idx[-1])
    return (Rotation.from_matrix(out).as_rotvec() if rotvec else out), filled


def fill_gaps_linear(x: np.ndarray, valid: np.ndarray, hold_ends: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Linear interpolation of invalid frames of ``x`` (T, ...) between valid frames."""
    x = np.asarray(x, dtype=float)
    valid = np.asarray(valid, bool)
    idx = _segments(valid)
    T = len(valid)
    flat = x.reshape(T, -1).copy()
    t = np.arange(T)
    lo, hi = (0, T) if hold_ends else (idx[0], idx[-1] + 1)
    for j in range(flat.shape[1]):
        flat[lo:hi, j] = np.interp(t[lo:hi], idx, flat[idx, j])
    filled = ~valid
    if not hold_ends:
        filled &= (t >= idx[0]) & (t <= idx[-1])
    return flat.reshape(x.shape), filled
