"""A picture of one frame of a generic-layout sequence with its ground truth drawn over it.

Per ground-truth person (its colour): the COCO-17 keypoints of ``gt.npz`` as a skeleton and the
box; per track of ``track_preds/`` on that frame: the detector's keypoints as rings, filled when
their confidence reaches ``min_conf`` (the pipeline's ``conf_threshold``, 0.4).
"""

from __future__ import annotations

import os
from pathlib import Path

import cv2
import numpy as np

from .. import InputError
from ..datasets.generic import GenericPaths
from ..datasets.ground_truth import read_gt_npz
from ..evaluation.video import draw_skeleton, track_color
from ..frames import IMAGE_EXTS, natural_key
from ..importers.common import ImportLog
from ..importers.track_preds import KP_SUFFIX, read_keypoints_json

# a COCO-17 tree for drawing: eyes and shoulders hang from the nose, ears from the eyes, ...
COCO17_PARENTS = (-1, 0, 0, 1, 2, 0, 0, 5, 6, 7, 8, 5, 6, 11, 12, 13, 14)


def frame_files(frames_dir: Path) -> list[Path]:
    files = sorted((p for p in frames_dir.iterdir() if p.suffix.lower() in IMAGE_EXTS), key=lambda p: natural_key(p.name))
    if not files:
        raise InputError(f"{frames_dir}: no frames")
    return files


def preview(seq_dir: str | os.PathLike, frame: int, out: str | os.PathLike, min_conf: float = 0.4) -> Path:
    """Write ``out`` (PNG/JPEG): frame ``frame`` (0-based; negative counts from the end) of the
    sequence folder ``seq_dir`` with the ground-truth keypoints and boxes and the detections."""
    paths = GenericPaths(Path(seq_dir))
    files = frame_files(paths.frames)
    if not -len(files) <= frame < len(files):
        raise InputError(f"{paths.frames}: frame {frame} out of range (0..{len(files) - 1})")
    f = files[frame]
    img = cv2.imread(str(f))
    if img is None:
        raise InputError(f"{f}: unreadable image")
    row = frame % len(files)
    if paths.gt.is_file():
        gt = read_gt_npz(paths.gt)
        rows = np.flatnonzero(gt.frame_index == row)
        for p in range(gt.num_people):
            if not rows.size or not gt.valid[p, rows[0]]:
                continue
            color = track_color(p)
            if gt.keypoints2d is not None:
                kp = gt.keypoints2d[p, rows[0]]
                draw_skeleton(img, kp[:, :2], kp[:, 2] > 0, color, COCO17_PARENTS, thickness=1)
            if gt.boxes is not None and gt.boxes[p, rows[0]].any():
                x0, y0, x1, y1 = np.round(gt.boxes[p, rows[0]]).astype(int)
                cv2.rectangle(img, (x0, y0), (x1, y1), color, 1)
                cv2.putText(img, gt.person_ids[p], (x0, max(y0 - 4, 10)), cv2.FONT_HERSHEY_SIMPLEX, 0.4, color, 1, cv2.LINE_AA)
    if paths.track_preds.is_dir():
        log_ = ImportLog()
        for k, d in enumerate(sorted(paths.track_preds.iterdir(), key=lambda p: natural_key(p.name))):
            kf = d / f"{f.stem}{KP_SUFFIX}"
            if not kf.is_file():
                continue
            kp = read_keypoints_json(kf, log_)
            for x, y, c in kp:
                if c <= 0:
                    continue
                cv2.circle(img, (int(round(x)), int(round(y))), 3, (255, 255, 255), -1 if c >= min_conf else 1, cv2.LINE_AA)
            cv2.putText(img, f"track {d.name}", (4, 14 + 14 * k), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (255, 255, 255), 1, cv2.LINE_AA)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(out), img):
        raise InputError(f"{out}: could not write the picture (extension .png or .jpg?)")
    return out
