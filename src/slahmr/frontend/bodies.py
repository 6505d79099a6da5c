"""Initial bodies without a tracker's SMPL output: camera-frame placement and IK of the landmarks.

* **Placement** (:func:`camera_root`): the landmarker's world landmarks ``X_i`` (metres, camera
  axes, origin between the hips) are a rigid body of known size; the translation ``t`` that
  projects ``X_i + t`` onto the 2D landmarks ``u_i`` with the pinhole ``(f, c)`` is solved in
  closed form from the linear equations ``f (X_i + t)_x - (u_i - c)_x (X_i + t)_z = 0`` (and y),
  weighted by visibility, then refined by a few Gauss-Newton steps on the pixel residuals. ``t``
  is the camera-frame position of the mid-hip; its depth comes from the body's metric size.
* **Pose** (:func:`track_bodies`): per track, SMPL-22 targets from the camera-frame landmarks
  (:func:`slahmr.frontend.layout.smpl_targets`), one body shape fitted to the track's median bone
  lengths and the batched IK of :mod:`slahmr.mocap.ik` over the track's frames. The result is in
  the tracks artifact's convention, a tracker's (SMPL's: ``BodyModel.to_smpl``): ``root_orient``
  in the camera frame (OpenCV axes), ``pose_body`` (21 joints), ``cam_trans`` with the pelvis at
  ``J0_smpl + cam_trans``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

IK_KEYS = ("ik_iters", "spine_weight", "shape_prior_weight", "pose_prior", "pose_smooth")  # the steps.mocap keys of the IK

MIN_WEIGHT = 0.5  # landmarks with visibility below this do not place the body (unless too few do)
GN_STEPS = 3


def camera_root(world: np.ndarray, uv: np.ndarray, vis: np.ndarray, focal: float, centre: tuple[float, float],
                min_weight: float = MIN_WEIGHT) -> tuple[np.ndarray, np.ndarray]:
    """Camera-frame translation of rigid landmark sets from their 2D projections.

    Args:
        world (D, K, 3): metric landmarks (camera axes, any origin); uv (D, K, 2) pixels; vis (D, K)
            weights in [0, 1]; focal (px), centre (cx, cy) px.
    Returns:
        t (D, 3) metres (``world + t`` is camera-frame) and the weighted RMS pixel residual (D,).
    """
    world, uv = np.asarray(world, float), np.asarray(uv, float)
    w = np.asarray(vis, float)
    w = np.where((w >= min_weight).sum(-1, keepdims=True) >= 4, np.where(w >= min_weight, w, 0.0), np.maximum(w, 1e-3))
    c = np.asarray(centre, float)
    D, K = w.shape
    t = np.zeros((D, 3))
    rms = np.zeros(D)
    for d in range(D):
        X, u, sw = world[d], uv[d] - c, np.sqrt(w[d])
        # rows: f t_x - u_x t_z = u_x Z - f X ; f t_y - u_y t_z = u_y Z - f Y
        A = np.zeros((2 * K, 3))
        b = np.zeros(2 * K)
        A[0::2, 0], A[0::2, 2], b[0::2] = focal, -u[:, 0], u[:, 0] * X[:, 2] - focal * X[:, 0]
        A[1::2, 1], A[1::2, 2], b[1::2] = focal, -u[:, 1], u[:, 1] * X[:, 2] - focal * X[:, 1]
        s = np.repeat(sw, 2)
        td = np.linalg.lstsq(A * s[:, None], b * s, rcond=None)[0]
        if td[2] <= 0.1:  # behind or at the camera: start from a plausible depth in front of it
            td = np.array([0.0, 0.0, max(2.0, abs(td[2]))])
        for _ in range(GN_STEPS):
            P = X + td
            z = np.maximum(P[:, 2], 1e-3)
            r = np.stack([focal * P[:, 0] / z - u[:, 0], focal * P[:, 1] / z - u[:, 1]], -1)
            J = np.zeros((K, 2, 3))
            J[:, 0, 0] = focal / z
            J[:, 1, 1] = focal / z
            J[:, 0, 2] = -focal * P[:, 0] / z**2
            J[:, 1, 2] = -focal * P[:, 1] / z**2
            Jw = (J * sw[:, None, None]).reshape(-1, 3)
            rw = (r * sw[:, None]).reshape(-1)
            step = np.linalg.lstsq(Jw, -rw, rcond=None)[0]
            td = td + step
            td[2] = max(td[2], 0.1)
        P = X + td
        z = np.maximum(P[:, 2], 1e-3)
        r = np.stack([focal * P[:, 0] / z - u[:, 0], focal * P[:, 1] / z - u[:, 1]], -1)
        t[d] = td
        rms[d] = np.sqrt((w[d] * (r**2).sum(-1)).sum() / max(w[d].sum(), 1e-9))
    return t, rms


@dataclass
class Bodies:
    """IK result of one track over its K detections (tracks-artifact convention)."""

    root_orient: np.ndarray  # (K, 3) axis-angle, camera frame
    pose_body: np.ndarray  # (K, 21, 3)
    cam_trans: np.ndarray  # (K, 3) metres, camera frame (SMPL's transl: pelvis at J0_smpl + cam_trans)
    shape: np.ndarray  # (S,) the body model's shape fitted to the track
    err_mm: float  # mean joint distance to the direct targets


def track_bodies(model, world: np.ndarray, cam_root: np.ndarray, ik: dict | None = None) -> Bodies:
    """Body-model parameters of one track from its landmarks.

    Args:
        model: a :class:`slahmr.body.base.BodyModel`; world (K, 33, 3) world landmarks (camera axes,
            origin between the hips); cam_root (K, 3) their camera-frame origin (:func:`camera_root`);
        ik: overrides of the IK settings (``steps.mocap`` keys, :data:`IK_KEYS`).
    """
    import torch

    from ..mocap.ik import call_model, fit_shape, rest_joints, solve_ik
    from ..mocap.retarget import DIRECT, SPINE, mocap_params
    from .layout import smpl_targets

    p = mocap_params({k: v for k, v in (ik or {}).items()})
    cam = np.asarray(world, float) + np.asarray(cam_root, float)[:, None, :]
    X0, kinds = smpl_targets(cam, None)
    direct = kinds == DIRECT
    shape = fit_shape(model, torch.from_numpy(X0), direct, prior_weight=p["shape_prior_weight"]).to(torch.float64)
    with torch.no_grad():
        rest = rest_joints(model, shape).cpu().numpy()
    X, kinds = smpl_targets(cam, rest)
    w = np.where(kinds == DIRECT, 1.0, np.where(kinds == SPINE, p["spine_weight"], 0.0))
    res = solve_ik(model, torch.from_numpy(X), torch.from_numpy(w), shape, iters=p["ik_iters"],
                   shape_prior_weight=p["shape_prior_weight"], pose_prior=p["pose_prior"], pose_smooth=p["pose_smooth"])
    joints = res.joints.cpu().numpy()
    err = float(np.linalg.norm(joints[:, direct] - X[:, direct], axis=-1).mean() * 1000.0)
    with torch.no_grad():  # the model's parameters as a tracker reports them (SMPL's convention)
        J0_smpl = call_model(model, "smpl_pelvis", res.trans.new_zeros(len(res.trans), 10))
        smpl = call_model(model, "to_smpl", res.root_orient, res.pose_body, res.joints[:, 0])
    root, pose, pelvis = (x.double().cpu().numpy() for x in smpl)
    return Bodies(root, pose, pelvis - J0_smpl.double().cpu().numpy(), res.shape.cpu().numpy(), err)
