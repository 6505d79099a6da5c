"""Camera trajectory errors against ground truth (benchmarks and tests).

* ATE: RMSE of the camera centres after a Sim(3) Umeyama alignment of the estimate onto the
  ground truth (scale free, so SfM units do not matter), also as % of the ground-truth path length.
* Rotation error: mean geodesic angle after the best global rotation (fitted on the rotations
  themselves, so it is defined for rotation-only and static estimates too).
"""

from __future__ import annotations

import numpy as np
import torch

from ..geometry import umeyama
from .checks import centers
from .rotations import project_so3, rotation_angle


def rotation_errors_deg(R_est: np.ndarray, R_gt: np.ndarray) -> np.ndarray:
    """Per-frame angle (deg, (T,)) between ``R_est`` and ``R_gt Q`` for the best world rotation Q.

    World-to-camera rotations (T,3,3): a world change ``X_gt = Q X_est`` gives ``R_est = R_gt Q``.
    """
    Q = project_so3(np.einsum("tji,tjk->ik", R_gt, R_est))
    return np.degrees(rotation_angle(R_est @ np.swapaxes(R_gt @ Q, -1, -2)))


def trajectory_errors(R_est: np.ndarray, t_est: np.ndarray, R_gt: np.ndarray, t_gt: np.ndarray) -> dict:
    """ATE (metres and % of path), mean/max rotation error (deg), fitted scale, path length.

    Args:
        R_est (T,3,3), t_est (T,3): estimated world-to-camera cameras (any world, any scale);
        R_gt (T,3,3), t_gt (T,3): ground truth in metres.
    """
    C_est, C_gt = centers(R_est, t_est), centers(R_gt, t_gt)
    path = float(np.linalg.norm(np.diff(C_gt, axis=0), axis=1).sum())
    spread = float(np.linalg.norm(C_est - C_est.mean(0), axis=1).max())
    if spread < 1e-9 or len(C_est) < 3:  # no translation estimated: compare with a single point
        aligned = np.broadcast_to(C_gt.mean(0), C_gt.shape)
        s = 0.0
    else:
        s_, R_, t_ = umeyama(torch.from_numpy(C_est), torch.from_numpy(C_gt), with_scale=True)
        s = float(s_)
        aligned = (s * C_est @ R_.numpy().T) + t_.numpy()
    ate = float(np.sqrt(((aligned - C_gt) ** 2).sum(1).mean()))
    rot = rotation_errors_deg(R_est, R_gt)
    return {
        "ate_m": ate,
        "ate_pct": 100.0 * ate / path if path > 0 else float("nan"),
        "rot_deg": float(rot.mean()),
        "rot_max_deg": float(rot.max()),
        "scale": s,
        "path_m": path,
    }
