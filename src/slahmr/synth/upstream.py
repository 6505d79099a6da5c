"""Simulated upstream: what a PHALP-style tracker and a top-down 2D keypoint detector would report.

Everything here works on arrays of the true people and cameras and on per-frame visibility
measured by the renderer; the writers of :mod:`slahmr.importers.track_preds` put the result in the
official ``track_preds`` layout. Errors follow how the real tools fail (``docs/synth.md``):

**Tracker** (one track per person, the identity never switches):

* a person is *detected* on a frame when at least ``min_visible`` of its own silhouette is
  visible (not hidden by the scene or other people), the visible part covers ``min_pixels``
  (at 640 × 480; scaled with the image area) and ``min_keypoints`` COCO keypoints lie inside the
  image; detected frames are then dropped at random (``miss_rate``, in bursts of 1–4 frames);
* ``global_orient`` and ``body_pose``: the true camera-frame rotations composed with Gaussian
  axis-angle noise (``root_deg``, ``pose_deg`` per joint and frame); the two SMPL hand joints
  (22, 23), which the body model does not have, get the same noise around zero;
* ``betas``: 10 numbers, a per-track draw plus per-frame jitter (the body model's shape is not
  SMPL's; slahmr only carries them);
* ``cam_trans``: the official crop-camera convention of PHALP's export, i.e. the translation for
  a camera of focal ``f_d = 0.5 (W + H)`` at the image centre: the pelvis' pixel (with noise
  ``center_px``) is kept, its depth becomes ``z f_d / f`` times ``exp(e)``, and
  ``cam_trans = pelvis' - J0`` with ``J0`` SMPL's rest pelvis at its mean shape (SMPL's ``transl``
  convention; ``pelvis`` and the rotations are the SMPL-convention ones of the cast). The
  log-depth error ``e`` has a per-track part (the tracker half assumes a mean-sized body:
  ``height_bias`` times the log ratio of the mean to the true body height, plus
  N(0, ``depth_track``²)), a slow drift (``depth_drift``, 0.3 Hz) and a
  per-frame part N(0, (``depth_frame`` · 200 px / box height)²): small people get worse depths.

**Keypoint detector** (COCO-17 on the detected frames): the body model's keypoints projected with
the true intrinsics, plus pixel noise N(0, (``kp_px`` · box height / 200 px)²). Confidences: visible
points U(0.7, 0.98); points hidden by the body itself (its surface more than 0.2 m in front of
the point) U(0.35, 0.75); points hidden by the scene or another person U(0.05, 0.45) with 3× the
noise; points outside the image are clamped to its border with U(0, 0.2); and a random
``kp_dropout`` share of points gets U(0.05, 0.39) and 4× the noise. With the pipeline's
``conf_threshold`` 0.4 most hidden and truncated points are discarded, as with a real detector.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from .trajectories import smooth_noise

# keypoint visibility classes (per person, frame and keypoint)
OUTSIDE, VISIBLE, HIDDEN, SELF_HIDDEN = 0, 1, 2, 3
SELF_MARGIN_M = 0.2
REF_BOX_PX = 200.0
REF_AREA = 640 * 480


@dataclass(frozen=True)
class UpstreamNoise:
    """Error levels of the simulated tracker and detector (see the module docstring)."""

    pose_deg: float = 5.0
    root_deg: float = 3.0
    height_bias: float = 0.5
    depth_track: float = 0.05
    depth_drift: float = 0.03
    depth_frame: float = 0.03
    center_px: float = 1.5
    betas: float = 0.3
    miss_rate: float = 0.03
    kp_px: float = 2.0
    kp_dropout: float = 0.05

    def scaled(self, s: float) -> UpstreamNoise:
        """Every level times ``s`` (0 = a perfect tracker and detector, 1 = the defaults)."""
        return UpstreamNoise(**{k: v * float(s) for k, v in asdict(self).items()})


@dataclass(frozen=True)
class Detection:
    """Visibility rules of the simulated tracker."""

    min_visible: float = 0.3
    min_pixels: float = 300.0
    min_keypoints: int = 6


@dataclass(frozen=True)
class TrackOutput:
    """One simulated track: K detected frames of one person."""

    tid: str
    frames: np.ndarray  # (K,) frame indices
    root_orient: np.ndarray  # (K, 3) camera frame
    body_pose: np.ndarray  # (K, 23, 3)
    betas: np.ndarray  # (K, 10)
    cam_trans: np.ndarray  # (K, 3) metres, PHALP convention


def to_camera(R: np.ndarray, t: np.ndarray, x: np.ndarray) -> np.ndarray:
    """World points ``x`` (P, T, ..., 3) into the cameras ``R (T,3,3), t (T,3)``."""
    extra = x.ndim - 3
    Rb = R.reshape(R.shape[:1] + (1,) * extra + (3, 3))
    tb = t.reshape(t.shape[:1] + (1,) * extra + (3,))
    return np.einsum("t...ij,pt...j->pt...i", Rb, x) + tb


def project_points(xc: np.ndarray, intrins) -> np.ndarray:
    """Pixels (..., 2) of camera points (..., 3) (z clamped to 1e-6)."""
    fx, fy, cx, cy = np.asarray(intrins, float).reshape(4)
    z = np.maximum(xc[..., 2], 1e-6)
    return np.stack([fx * xc[..., 0] / z + cx, fy * xc[..., 1] / z + cy], -1)


def in_image(uv: np.ndarray, z: np.ndarray, width: int, height: int) -> np.ndarray:
    """(...) bool: in front of the camera and inside the image."""
    return (z > 0.05) & (uv[..., 0] >= 0) & (uv[..., 0] < width) & (uv[..., 1] >= 0) & (uv[..., 1] < height)


def keypoint_visibility(uv: np.ndarray, z: np.ndarray, person: int, ids: np.ndarray, depth: np.ndarray,
                        width: int, height: int) -> np.ndarray:
    """Visibility class (K,) of one person's keypoints on one rendered frame.

    Args:
        uv (K, 2), z (K,): the keypoints' pixels and depths; ids (H, W): visible person per pixel
        (-1 = scene); depth (H, W): the composited depth (scene and people).
    A point is hidden when its pixel shows another person, or the scene nearer than the point;
    self-hidden when it shows the person's own surface more than ``SELF_MARGIN_M`` in front of it.
    """
    ok = in_image(uv, z, width, height)
    out = np.full(len(uv), OUTSIDE, np.int8)
    j = np.clip(uv[:, 0].astype(np.int64), 0, width - 1)
    i = np.clip(uv[:, 1].astype(np.int64), 0, height - 1)
    who, d = ids[i, j], depth[i, j]
    hidden = ((who >= 0) & (who != person)) | ((who < 0) & (d < z - 0.05))
    selfh = (who == person) & (d < z - SELF_MARGIN_M)
    out[ok] = VISIBLE
    out[ok & hidden] = HIDDEN
    out[ok & selfh] = SELF_HIDDEN
    return out


def detected_frames(rng: np.random.Generator, visible_px: np.ndarray, own_px: np.ndarray, kp_in: np.ndarray,
                    width: int, height: int, rule: Detection, miss_rate: float) -> np.ndarray:
    """(P, T) bool: frames on which the tracker reports each person.

    ``visible_px``/``own_px`` (P, T): visible pixels and the silhouette's pixels without other
    objects; ``kp_in`` (P, T): keypoints inside the image.
    """
    min_px = rule.min_pixels * width * height / REF_AREA
    frac = visible_px / np.maximum(own_px, 1)
    det = (visible_px >= min_px) & (frac >= rule.min_visible) & (kp_in >= rule.min_keypoints)
    if miss_rate > 0:
        P, T = det.shape
        start = rng.uniform(size=(P, T)) < miss_rate / 2.5
        length = rng.integers(1, 5, size=(P, T))
        miss = np.zeros((P, T), bool)
        for p, t in zip(*np.nonzero(start)):
            miss[p, t : t + length[p, t]] = True
        det &= ~miss
    return det


def _perturb(rng: np.random.Generator, rotvecs: np.ndarray, std_rad: float) -> np.ndarray:
    """Compose axis-angle rotations (..., 3) with N(0, std²) axis-angle noise (on the right)."""
    shp = rotvecs.shape
    r = Rotation.from_rotvec(rotvecs.reshape(-1, 3))
    if std_rad > 0:
        r = r * Rotation.from_rotvec(rng.normal(0.0, std_rad, (r.__len__(), 3)))
    return r.as_rotvec().reshape(shp)


def simulate_tracks(
    rng: np.random.Generator,
    det: np.ndarray,
    root_world: np.ndarray,
    pose_body: np.ndarray,
    pelvis_world: np.ndarray,
    box_h: np.ndarray,
    body_height: np.ndarray,
    mean_height: float,
    J0_ref: np.ndarray,
    R: np.ndarray,
    t: np.ndarray,
    intrins,
    width: int,
    height: int,
    noise: UpstreamNoise,
    fps: float = 30.0,
) -> list[TrackOutput | None]:
    """PHALP-style per-frame camera-frame parameters of every person (None: never detected).

    Args:
        det (P, T): detected frames; root_world (P, T, 3), pose_body (P, T, 21, 3), pelvis_world
        (P, T, 3): the truth in SMPL's convention; box_h (P, T): box heights in pixels; body_height
        (P,): true rest heights; J0_ref (3,): SMPL's mean rest pelvis; R (T,3,3), t (T,3): true
        world-to-camera; intrins (4,): true intrinsics.
    """
    P, T = det.shape
    fx, fy, cx, cy = np.asarray(intrins, float).reshape(4)
    f_d = 0.5 * (width + height)  # the focal PHALP's crop camera assumes
    f_true = 0.5 * (fx + fy)
    out: list[TrackOutput | None] = []
    for p in range(P):
        k = np.flatnonzero(det[p])
        bias = noise.height_bias * np.log(mean_height / body_height[p]) + rng.normal(0.0, noise.depth_track)
        drift = smooth_noise(rng, T, fps, 0.3, noise.depth_drift) if noise.depth_drift > 0 else np.zeros(T)
        betas0 = rng.normal(0.0, noise.betas, 10)
        if k.size == 0:
            out.append(None)
            continue
        Rk = R[k]
        root_cam = (Rotation.from_matrix(Rk) * Rotation.from_rotvec(root_world[p, k])).as_rotvec()
        root_cam = _perturb(rng, root_cam, np.radians(noise.root_deg))
        pose = _perturb(rng, pose_body[p, k], np.radians(noise.pose_deg))
        hands = _perturb(rng, np.zeros((k.size, 2, 3)), np.radians(noise.pose_deg))
        pc = np.einsum("kij,kj->ki", Rk, pelvis_world[p, k]) + t[k]
        h = np.maximum(box_h[p, k], 1.0)
        u = fx * pc[:, 0] / pc[:, 2] + cx + rng.normal(0.0, 1.0, k.size) * noise.center_px * h / REF_BOX_PX
        v = fy * pc[:, 1] / pc[:, 2] + cy + rng.normal(0.0, 1.0, k.size) * noise.center_px * h / REF_BOX_PX
        e = bias + drift[k] + rng.normal(0.0, 1.0, k.size) * noise.depth_frame * REF_BOX_PX / h
        z = pc[:, 2] * f_d / f_true * np.exp(e)
        pel = np.stack([(u - width / 2) * z / f_d, (v - height / 2) * z / f_d, z], -1)
        betas = betas0 + rng.normal(0.0, 0.1 * noise.betas, (k.size, 10))
        out.append(TrackOutput(f"{p + 1:03d}", k, root_cam, np.concatenate([pose, hands], 1), betas, pel - J0_ref))
    return out


def simulate_keypoints(rng: np.random.Generator, uv: np.ndarray, vis: np.ndarray, box_h: np.ndarray,
                       width: int, height: int, noise: UpstreamNoise) -> np.ndarray:
    """Detector output (N, J, 3) for N detections of J keypoints (COCO-17: J = 17): true pixels
    ``uv`` (N, J, 2), visibility classes ``vis`` (N, J) (:func:`keypoint_visibility`) and box
    heights ``box_h`` (N,)."""
    shp = vis.shape
    sigma = (noise.kp_px * np.maximum(box_h, 50.0) / REF_BOX_PX)[:, None]
    scale = np.ones(shp)
    conf = rng.uniform(0.7, 0.98, shp)
    s = vis == SELF_HIDDEN
    conf[s] = rng.uniform(0.35, 0.75, int(s.sum()))
    hdn = vis == HIDDEN
    conf[hdn] = rng.uniform(0.05, 0.45, int(hdn.sum()))
    scale[hdn] = 3.0
    drop = rng.uniform(size=shp) < noise.kp_dropout
    conf[drop] = rng.uniform(0.05, 0.39, int(drop.sum()))
    scale[drop] = 4.0
    xy = uv + rng.normal(0.0, 1.0, shp + (2,)) * (sigma * scale)[..., None]
    out_ = vis == OUTSIDE
    conf[out_] = rng.uniform(0.0, 0.2, int(out_.sum()))
    xy[..., 0] = np.clip(xy[..., 0], 0.0, width - 1e-3)
    xy[..., 1] = np.clip(xy[..., 1], 0.0, height - 1e-3)
    return np.concatenate([xy, conf[..., None]], -1)
