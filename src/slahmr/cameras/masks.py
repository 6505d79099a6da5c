"""Person masks for structure from motion, from track boxes or the front end's per-person masks.

COLMAP reads one mask per image, ``<mask_dir>/<image_name>.png`` (the image's file name with
``.png`` appended), and detects no feature where the mask is 0. People move independently of the
scene, so their features must not reach the camera estimate; the tracker's boxes, dilated by a
margin, are a cheap and conservative mask. The open front end (``detections.h5``) has each
person's silhouette (:class:`PeopleMasks`): dilated by the same margin, it masks the people and
leaves the scene between their limbs and around them to SfM.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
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


@dataclass(frozen=True)
class PeopleMasks:
    """Per-frame people masks on a reduced grid (``detections.h5`` ``masks``, read by
    :meth:`from_detections`): ``labels`` (K, h, w) int, >= 0 where a person covers the grid pixel;
    ``scale`` grid pixels per frame pixel."""

    labels: np.ndarray
    scale: float

    @classmethod
    def from_detections(cls, detections, idx: np.ndarray) -> PeopleMasks:
        """The masks of frames ``idx`` (into frames.h5) of a detections artifact."""
        return cls(np.asarray(detections["masks"])[np.asarray(idx)], float(detections.attrs["mask_scale"]))

    def mask(self, k: int, width: int, height: int, dilate_px: float = 10.0, scale: float = 1.0) -> np.ndarray:
        """Mask (height, width) uint8 of frame ``k``: 255 = use, 0 = a person (dilated by ``dilate_px``
        mask pixels); ``scale``: mask pixels per frame pixel."""
        person = (np.asarray(self.labels[k]) >= 0).astype(np.uint8)
        person = cv2.resize(person, (width, height), interpolation=cv2.INTER_NEAREST)  # grid -> mask pixels
        r = int(np.ceil(dilate_px + 0.5 * scale / self.scale))  # the margin plus half a grid cell
        if r > 0 and person.any():
            person = cv2.dilate(person, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1)))
        return np.where(person > 0, 0, 255).astype(np.uint8)


def write_masks(
    mask_dir: str | Path,
    image_names: Sequence[str],
    boxes: np.ndarray,
    present: np.ndarray,
    width: int,
    height: int,
    dilate_px: float = 10.0,
    scale: float = 1.0,
    people: PeopleMasks | None = None,
) -> list[Path]:
    """Write COLMAP masks ``<mask_dir>/<image_name>.png`` for each image.

    Args:
        image_names (T,): SfM image file names.
        boxes (B,T,4): track boxes in source pixels; present (B,T) bool: where a box is valid
            (tracked or interpolated; not outside the track).
        people: per-person masks of the T images (used instead of the boxes).
    Returns:
        the written paths (T,).
    """
    mask_dir = Path(mask_dir)
    mask_dir.mkdir(parents=True, exist_ok=True)
    boxes = np.asarray(boxes, float)
    present = np.asarray(present, bool)
    out = []
    for k, name in enumerate(image_names):
        if people is not None:
            m = people.mask(k, width, height, dilate_px, scale)
        else:
            sel = boxes[present[:, k], k] if boxes.size else np.zeros((0, 4))
            m = box_mask(sel, width, height, dilate_px, scale)
        p = mask_dir / f"{name}.png"
        if not cv2.imwrite(str(p), m):
            raise OSError(f"{p}: could not write the mask")
        out.append(p)
    return out
