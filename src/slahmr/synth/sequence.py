"""Render a camera trajectory through the scene into an image folder, with moving stand-ins.

A *stand-in* is a textured billboard (a vertical rectangle that turns to face the camera every
frame) walking along a straight line: enough to test that moving people are masked out of camera
estimation. Its projected box per frame is what a tracker would report, so
:func:`standin_boxes` doubles as ground-truth track boxes. Images get Gaussian noise and JPEG
compression like a real camera. Ground truth is returned (and saved by the callers) as
world-to-camera ``R``, ``t`` and intrinsics.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from .._util import progress
from .scene import Quad, Scene, Texture, render, texture_image
from .trajectories import centers_of

log = logging.getLogger(__name__)


@dataclass(frozen=True, eq=False)
class StandIn:
    """A billboard ``width`` x ``height`` metres on the floor, moving from ``start`` (x, y) with ``velocity`` (vx, vy) m/s."""

    start: tuple[float, float]
    velocity: tuple[float, float]
    texture: Texture
    width: float = 0.55
    height: float = 1.7

    def position(self, time_s: float) -> np.ndarray:
        """Floor position (2,) at ``time_s``."""
        return np.asarray(self.start, float) + time_s * np.asarray(self.velocity, float)

    def quad(self, time_s: float, camera_center: np.ndarray) -> Quad:
        """The billboard at ``time_s`` facing ``camera_center`` (3,) (rotates about +z only)."""
        p = self.position(time_s)
        to_cam = np.asarray(camera_center, float)[:2] - p
        n = to_cam / max(np.linalg.norm(to_cam), 1e-9)
        right = np.array([-n[1], n[0], 0.0])  # seen from the camera: u must point to its right
        origin = np.array([p[0], p[1], self.height]) - right * self.width / 2
        return Quad(origin, right * self.width, [0.0, 0.0, -self.height], self.texture, name="standin", two_sided=True)


def make_standins(rng: np.random.Generator, specs: Sequence[tuple[tuple[float, float], tuple[float, float]]]) -> list[StandIn]:
    """Stand-ins from ``(start_xy, velocity_xy)`` pairs, each with its own photo-collage texture."""
    out = []
    for start, vel in specs:
        img = texture_image(rng, 110, 340, "rich", photo_px=(40, 120), photos_per_mpx=400.0)
        out.append(StandIn(tuple(start), tuple(vel), Texture.from_image(img)))
    return out


def _project_box(quad: Quad, intrins, R, t, width: int, height: int) -> np.ndarray | None:
    """Pixel box x0, y0, x1, y1 (clipped) of a quad's corners, or None when behind or off-screen."""
    P = quad.corners @ np.asarray(R).T + np.asarray(t)
    if (P[:, 2] <= 0.05).any():
        return None
    fx, fy, cx, cy = intrins
    x, y = fx * P[:, 0] / P[:, 2] + cx, fy * P[:, 1] / P[:, 2] + cy
    box = np.array([max(x.min(), 0), max(y.min(), 0), min(x.max(), width), min(y.max(), height)])
    if box[2] <= box[0] or box[3] <= box[1]:
        return None
    return box


def standin_boxes(standins: Sequence[StandIn], intrins, R: np.ndarray, t: np.ndarray, fps: float, width: int, height: int):
    """Track boxes of the stand-ins as a tracker would give them.

    Returns:
        ``boxes (B,T,4)`` float32 x0, y0, x1, y1 pixels (0 where not visible) and ``vis (B,T)`` int8
        ternary (-1 outside the visible interval, 0 inside but off-screen, 1 visible).
    """
    C = centers_of(R, t)
    B, T = len(standins), len(R)
    boxes = np.zeros((B, T, 4), np.float32)
    seen = np.zeros((B, T), bool)
    for b, s in enumerate(standins):
        for k in range(T):
            box = _project_box(s.quad(k / fps, C[k]), intrins, R[k], t[k], width, height)
            if box is not None:
                boxes[b, k], seen[b, k] = box, True
    vis = np.full((B, T), -1, np.int8)
    for b in range(B):
        idx = np.flatnonzero(seen[b])
        if idx.size:
            vis[b, idx[0] : idx[-1] + 1] = 0
            vis[b, seen[b]] = 1
    return boxes, vis


def render_sequence(
    scene: Scene,
    intrins,
    R: np.ndarray,
    t: np.ndarray,
    width: int,
    height: int,
    out_dir: str | Path,
    fps: float = 30.0,
    standins: Sequence[StandIn] = (),
    noise_sigma: float = 2.0,
    jpeg_quality: int = 92,
    seed: int = 0,
) -> list[Path]:
    """Render every camera of ``R (T,3,3), t (T,3)`` into ``out_dir/000001.jpg ...``.

    Stand-ins are placed at time ``k / fps``. Gaussian noise of ``noise_sigma`` grey levels is added
    before JPEG encoding at ``jpeg_quality``. Returns the image paths in time order.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    C = centers_of(R, t)
    paths = []
    for k in progress(range(len(R)), desc=f"render {out_dir.name}", total=len(R), unit="frame"):
        extra = [s.quad(k / fps, C[k]) for s in standins]
        img, _ = render(scene, intrins, R[k], t[k], width, height, extra=extra)
        if noise_sigma > 0:
            img = np.clip(img + rng.normal(0, noise_sigma, img.shape), 0, 255).astype(np.uint8)
        p = out_dir / f"{k + 1:06d}.jpg"
        if not cv2.imwrite(str(p), img[..., ::-1], [cv2.IMWRITE_JPEG_QUALITY, jpeg_quality]):
            raise OSError(f"{p}: could not write the frame")
        paths.append(p)
    return paths


def tracks_data(boxes: np.ndarray, vis: np.ndarray, width: int, height: int, focal: float, source: str = "synth") -> tuple[dict, dict]:
    """Datasets and attributes of a ``tracks`` artifact holding only boxes (body parameters zero).

    For tests and benchmarks that need person boxes (e.g. SfM masks) without a tracker.
    ``boxes (B,T,4)``, ``vis (B,T)`` as returned by :func:`standin_boxes`.
    """
    B, T = vis.shape
    data = {
        "track_ids": [f"{b:03d}" for b in range(B)],
        "vis": vis.astype(np.int8),
        "boxes": boxes.astype(np.float32),
        "root_orient": np.zeros((B, T, 3), np.float32),
        "pose_body": np.zeros((B, T, 21, 3), np.float32),
        "betas": np.zeros((B, T, 10), np.float32),
        "cam_trans": np.zeros((B, T, 3), np.float32),
        "interpolated": vis == 0,
        "shot": np.zeros(T, np.int32),
    }
    attrs = {
        "source_format": "synth",
        "source": source,
        "focal": float(focal),
        "width": int(width),
        "height": int(height),
        "selection": {"rule": "all"},
        "warnings": [],
    }
    return data, attrs
