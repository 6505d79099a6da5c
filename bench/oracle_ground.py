"""ORACLE ground for benchmarks: the true floor of a synthetic sequence mapped into a chunk's SfM
world. Never used by the pipeline; it stands in for the cameras step's ground fit (the plane
fitted to the SfM points) where that is not available, and every output that uses it says
``oracle``.

The map from the SfM world to the ground-truth world is the similarity ``Y = s R_a X + t_a`` of
the camera centres: ``R_a`` from the cameras' orientations (``R_a = R_gᵀ R_s``, averaged over the
frames and projected onto SO(3)), ``s`` and ``t_a`` by least squares on the centres with that
rotation. The true floor ``n_g · Y + d_4 = 0`` (``gt.npz``'s ``floor_plane``, unit normal up) is
then ``(R_aᵀ n_g) · X = (−d_4 − n_g · t_a) / s`` in the SfM world. Cameras whose centres do not
move (static, rotation-only) have no such map: no oracle ground.

    python bench/oracle_ground.py <work>/<dataset>/<seq>/<chunk> <synth root>/<seq>
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "src"))

from slahmr import artifacts  # noqa: E402
from slahmr.datasets.ground_truth import read_cameras_npz, read_gt_npz  # noqa: E402
from slahmr.geometry import camera_centers  # noqa: E402
from slahmr.optim.ground import Ground  # noqa: E402


def sfm_to_truth(R_s: np.ndarray, t_s: np.ndarray, R_g: np.ndarray, t_g: np.ndarray, min_spread: float = 1e-6):
    """The similarity ``(s, R_a, t_a)`` with ``Y = s R_a X + t_a`` from SfM-world points ``X`` to
    ground-truth-world points ``Y``, from world-to-camera cameras (T,3,3), (T,3) of both; None
    when the SfM centres do not move (``min_spread``, SfM units)."""
    U, _, Vt = np.linalg.svd(np.einsum("tji,tjk->ik", R_g, R_s))  # sum of R_g^T R_s
    R_a = U @ np.diag([1.0, 1.0, np.linalg.det(U @ Vt)]) @ Vt
    X = camera_centers(R_s, t_s) @ R_a.T
    Y = camera_centers(R_g, t_g)
    Xc, Yc = X - X.mean(0), Y - Y.mean(0)
    var = float((Xc * Xc).sum())
    if var < min_spread**2 * len(X):
        return None
    s = float((Xc * Yc).sum() / var)
    return s, R_a, Y.mean(0) - s * X.mean(0)


def oracle_ground(chunk_dir: str | Path, seq_dir: str | Path) -> Ground | None:
    """The true floor of ``seq_dir`` (``gt.npz``, ``cameras_gt.npz``) in the SfM world of the
    chunk ``chunk_dir`` (``cameras.h5``; frames from ``../frames.h5``), status ``oracle``."""
    chunk_dir, seq_dir = Path(chunk_dir), Path(seq_dir)
    cams = artifacts.read(chunk_dir / "cameras.h5", "cameras")
    if cams.attrs["units"] == "m" or cams.attrs["method"] in ("static", "rotation_only"):
        return None
    frames = artifacts.read(chunk_dir.parent / "frames.h5", "frames")
    src = np.asarray(frames["source_index"])[np.asarray(cams["frame_index"])]
    gt = read_gt_npz(seq_dir / "gt.npz")
    gcams, _ = read_cameras_npz(seq_dir / "cameras_gt.npz")
    rows = {int(f): i for i, f in enumerate(gt.frame_index)}
    keep = np.array([int(s) in rows for s in src])
    if gt.floor_plane is None or keep.sum() < 2:
        return None
    r = np.array([rows[int(s)] for s in src[keep]])
    sim = sfm_to_truth(np.asarray(cams["R_w2c"])[keep], np.asarray(cams["t_w2c"])[keep], gcams.R_w2c[r], gcams.t_w2c[r])
    if sim is None:
        return None
    s, R_a, t_a = sim
    n_g, d4 = np.asarray(gt.floor_plane[:3], float), float(gt.floor_plane[3])
    n = R_a.T @ n_g
    return Ground(tuple(float(x) for x in n / np.linalg.norm(n)), float((-d4 - n_g @ t_a) / s), "oracle")


if __name__ == "__main__":
    g = oracle_ground(sys.argv[1], sys.argv[2])
    print("no oracle ground (the SfM centres do not move)" if g is None else f"ORACLE ground: normal={g.normal} offset={g.offset:.4f}")
