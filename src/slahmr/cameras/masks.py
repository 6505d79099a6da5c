"""Person masks for structure from motion, from track boxes.

COLMAP reads one mask per image, ``<mask_dir>/<image_name>.png`` (the image's file name with
``.png`` appended), and detects no feature where the mask is 0. People move independently of the
scene, so their features must not reach the camera estimate; the tracker's boxes, dilated by a
margin, are a cheap and conservative mask.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np


def box_mask(boxes: np.ndarray, width: int, height: int, dilate_px: float = 10.0, scale: float = 1.0) -> np.ndarray:
    """Mask (height, width) uint8: 255 = use, 0 = inside a (dilated) box.

    Args:
        boxes (B,4): x0, y0, x1, y1 in pixels of the *source* image; rows with x1 <= x0 or
            y1 <= y0 (absent people) are ignored.
        width, height: size of the mask (the image given to SfM).
        dilate_px: margin added on every side, in mask pixels.
        scale: mask pixels per source pixel (SfM images are often downscaled).
    """
    mask = np.full((height, width), 255, np.uint8)
    b = np.asarray(boxes, float).reshape(-1, 4) * scale
    for x0, y0, x1, y1 in b:
        if not (x1 > x0 and y1 > y0) or not np.isfinite([x0, y0, x1, y1]).all():
            continue
        xa, ya = int(np.floor(max(x0 - dilate_px, 0))), int(np.floor(max(y0 - dilate_px, 0)))
        xb, yb = int(np.ceil(min(x1 + dilate_px, width))), int(np.ceil(min(y1 + dilate_px, height)))
        if xb > xa and yb > ya:
            mask[ya:yb, xa:xb] = 0
    return mask


def write_masks(
    mask_dir: str | Path,
    image_names: Sequence[str],
    boxes: np.ndarray,
    present: np.ndarray,
    width: int,
    height: int,
    dilate_px: float = 10.0,
    scale: float = 1.0,
) -> list[Path]:
    """Write COLMAP masks ``<mask_dir>/<image_name>.png`` for each image.

    Args:
        image_names (T,): SfM image file names.
        boxes (B,T,4): track boxes in source pixels; present (B,T) bool: where a box is valid
            (tracked or interpolated; not outside the track).
    Returns:
        the written paths (T,).
    """
    mask_dir = Path(mask_dir)
    mask_dir.mkdir(parents=True, exist_ok=True)
    boxes = np.asarray(boxes, float)
    present = np.asarray(present, bool)
    out = []
    for k, name in enumerate(image_names):
        sel = boxes[present[:, k], k] if boxes.size else np.zeros((0, 4))
        m = box_mask(sel, width, height, dilate_px, scale)
        p = mask_dir / f"{name}.png"
        if not cv2.imwrite(str(p), m):
            raise OSError(f"{p}: could not write the mask")
        out.append(p)
    return out
