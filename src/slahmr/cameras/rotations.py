"""Rotation-only geometry: rotations from homographies, chordal rotation averaging, parallax.

For a camera that only rotates, two views are related by the infinite homography
``x_j ~ K R_ij K⁻¹ x_i`` with ``R_ij = R_j R_iᵀ`` (world-to-camera rotations). So every verified
image pair gives a relative rotation ``R_ij = proj_SO3(K⁻¹ H_ij K)``, and the absolute rotations
follow from chordal L2 rotation averaging (a sparse linear least-squares problem with the first
camera fixed, projected back onto SO(3), re-weighted against outliers; Martinec & Pajdla 2007).

All functions are numpy, shapes in the docstrings; ``K`` is the 3x3 calibration matrix
(:func:`slahmr.geometry.intrinsics_matrix`); the nearest rotation and rotation angles are
:func:`slahmr.geometry.project_so3` and :func:`slahmr.geometry.rotation_angle`.
"""

from __future__ import annotations

import cv2
import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components
from scipy.sparse.linalg import spsolve

from ..geometry import project_so3, rotation_angle


def homography_rotation(H: np.ndarray, K: np.ndarray) -> tuple[np.ndarray, float]:
    """Relative rotation of a (near) pure-rotation homography ``x_j ~ H x_i``.

    Args:
        H (3,3): homography from image i to image j (pixels); K (3,3): calibration of both.
    Returns:
        ``(R_ij (3,3), spread)``: the nearest rotation to ``K⁻¹ H K`` (scaled to unit determinant)
        and ``σ_max / σ_min - 1`` of that matrix (0 for an exact rotation; grows with parallax,
        a wrong focal length or a planar scene seen with translation).
    """
    M = np.linalg.inv(K) @ H @ K
    det = np.linalg.det(M)
    if not np.isfinite(det) or abs(det) < 1e-12:
        return np.eye(3), np.inf
    M = M / np.cbrt(det)
    s = np.linalg.svd(M, compute_uv=False)
    return project_so3(M), float(s[0] / max(s[2], 1e-12) - 1.0)


def essential_rotations(E: np.ndarray, x1: list[np.ndarray], x2: list[np.ndarray], K: np.ndarray, min_points: int = 15) -> tuple[np.ndarray, np.ndarray]:
    """Relative rotations of image pairs from their essential matrices (the cheirality-checked
    decomposition, ``cv2.recoverPose``), independent of any mapper.

    Args:
        E (P,3,3): essential matrices ``x_jᵀ E x_i = 0`` (all zeros: none stored).
        x1, x2 (P lists of (M_p,2)): inlier keypoints of each pair in images i and j (pixels).
        K (3,3): calibration of both images.
    Returns:
        ``R_ij (P,3,3)`` (identity where undetermined) and ``ok (P,)``: determined (an E, at least
        ``min_points`` matches, a decomposition with points in front of both cameras).
    """
    P = len(E)
    R = np.tile(np.eye(3), (P, 1, 1))
    ok = np.zeros(P, bool)
    for p in range(P):
        if len(x1[p]) < min_points or not np.abs(E[p]).sum() or not np.isfinite(E[p]).all():
            continue
        n, R_p, _, _ = cv2.recoverPose(E[p], np.asarray(x1[p], float), np.asarray(x2[p], float), K)
        if n > 0:
            R[p], ok[p] = project_so3(R_p), True
    return R, ok


def rotation_residuals(R_abs: np.ndarray, pairs: np.ndarray, R_rel: np.ndarray) -> np.ndarray:
    """Angles (radians, (P,)) between ``R_rel[p]`` and ``R_j R_iᵀ`` for pairs (P,2) of indices into R_abs (N,3,3)."""
    i, j = pairs[:, 0], pairs[:, 1]
    E = R_abs[j] @ np.swapaxes(R_abs[i], -1, -2) @ np.swapaxes(R_rel, -1, -2)
    return rotation_angle(E)


def chordal_average(
    n: int,
    pairs: np.ndarray,
    R_rel: np.ndarray,
    weights: np.ndarray | None = None,
    anchor: int = 0,
    irls_iters: int = 5,
    irls_sigma_deg: float = 2.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Absolute rotations from relative ones by robust chordal L2 averaging.

    Minimises ``Σ w_ij ||R_j - R_ij R_i||_F²`` over the connected component of ``anchor`` with
    ``R_anchor = I`` (linear, per column, sparse normal equations), projects to SO(3), then
    re-weights with a Cauchy function of the residual angle (scale ``irls_sigma_deg``) and solves
    again. Nodes outside the anchor's component keep the identity and are reported as unsolved.

    Args:
        n: number of cameras; pairs (P,2) int: (i, j) with ``R_rel[p] ≈ R_j R_iᵀ``; R_rel (P,3,3);
        weights (P,): non-negative prior weights (e.g. inlier counts), default 1.
    Returns:
        ``(R (n,3,3), solved (n,) bool)``.
    """
    pairs = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    R_rel = np.asarray(R_rel, float).reshape(-1, 3, 3)
    w0 = np.ones(len(pairs)) if weights is None else np.asarray(weights, float)
    R = np.tile(np.eye(3), (n, 1, 1))
    solved = np.zeros(n, bool)
    solved[anchor] = True
    if len(pairs) == 0 or n < 2:
        return R, solved
    graph = sp.coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, labels = connected_components(graph, directed=False)
    comp = labels == labels[anchor]
    keep = comp[pairs[:, 0]] & comp[pairs[:, 1]] & (w0 > 0)
    pairs, R_rel, w0 = pairs[keep], R_rel[keep], w0[keep]
    nodes = np.flatnonzero(comp)
    if len(nodes) < 2 or len(pairs) == 0:
        return R, solved
    index = -np.ones(n, np.int64)
    others = nodes[nodes != anchor]
    index[others] = np.arange(len(others))
    m = len(others)
    w = w0.copy()
    for it in range(irls_iters + 1):
        # residual rows: R_j[:, c] - R_ij R_i[:, c] = 0, three rows per pair and column c
        rows, cols, vals = [], [], []
        rhs = np.zeros((3 * len(pairs), 3))
        sw = np.sqrt(w)
        for p, (i, j) in enumerate(pairs):
            r0 = 3 * p
            for side, node, block in ((1, j, np.eye(3)), (-1, i, R_rel[p])):
                if node == anchor:
                    rhs[r0 : r0 + 3] -= side * block * sw[p]  # known R_anchor = I moves to the right
                    continue
                c0 = 3 * index[node]
                rr, cc = np.meshgrid(np.arange(3), np.arange(3), indexing="ij")
                rows.append((r0 + rr).ravel())
                cols.append((c0 + cc).ravel())
                vals.append((side * block * sw[p]).ravel())
        A = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(3 * len(pairs), 3 * m))
        AtA = (A.T @ A).tocsc() + sp.identity(3 * m, format="csc") * 1e-12
        X = spsolve(AtA, A.T @ rhs)
        X = np.asarray(X).reshape(m, 3, 3)  # column c of R_node is X[node, :, c]
        R[others] = project_so3(X)
        if it == irls_iters:
            break
        e = rotation_residuals(R, pairs, R_rel)
        w = w0 / (1.0 + (e / np.radians(irls_sigma_deg)) ** 2)
    solved[nodes] = True
    return R, solved


def compensated_flow(x1: np.ndarray, x2: np.ndarray, R_ij: np.ndarray, K: np.ndarray) -> np.ndarray:
    """Displacement left after removing the rotation: ``|x2 - π(K R_ij K⁻¹ x1)|`` (M,) pixels.

    Args:
        x1, x2 (M,2): matched pixel coordinates in images i and j; R_ij (3,3): ``R_j R_iᵀ``.
    """
    if len(x1) == 0:
        return np.zeros(0)
    h = np.c_[x1, np.ones(len(x1))] @ (K @ R_ij @ np.linalg.inv(K)).T
    pred = h[:, :2] / np.where(np.abs(h[:, 2:]) < 1e-12, 1e-12, h[:, 2:])
    return np.linalg.norm(x2 - pred, axis=1)
