"""Association of predicted tracks with ground-truth people, frame by frame.

Boxes are the extent of each skeleton's **confident** keypoints only (confidence above
``min_conf`` and not the (0, 0) placeholder of a missing point); a skeleton with fewer than
``min_points`` such points has no box that frame. In every frame the predicted and true boxes are
matched one-to-one by the Hungarian algorithm on IoU (``scipy.optimize.linear_sum_assignment``),
and a pair is kept only if its IoU is at least ``min_iou``.

Differences from the official ``eval/associate.py`` (see ``docs/evaluation.md``): the official
track boxes include the (0, 0) rows of missing keypoints (so most boxes start at the image
corner); each ground-truth person takes the argmax-IoU track with no threshold (IoU 0 matches
track 0, and one track can take two people); and ``compute_iou`` clips the product of the overlap
sides instead of each side (two negative sides give a positive "intersection").
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

from .. import InputError


def keypoint_boxes(kps: np.ndarray, min_conf: float = 0.0, min_points: int = 2) -> tuple[np.ndarray, np.ndarray]:
    """Boxes of the confident keypoints.

    Args:
        kps (...xKx3): x, y (pixels) and confidence.
        min_conf: a point counts if its confidence is strictly above this.
        min_points: fewer counted points give no box.
    Returns:
        ``boxes (...x4)`` as x0, y0, x1, y1 (zeros where there is none) and ``ok (...)`` bool.
    """
    kps = np.asarray(kps, np.float64)
    if kps.shape[-1] != 3:
        raise InputError(f"keypoints must be (..., K, 3) with x, y, confidence; got shape {kps.shape}")
    use = (kps[..., 2] > min_conf) & ~((kps[..., 0] == 0) & (kps[..., 1] == 0)) & np.isfinite(kps[..., :2]).all(-1)
    xy = kps[..., :2]
    big = np.inf
    lo = np.where(use[..., None], xy, big).min(-2)
    hi = np.where(use[..., None], xy, -big).max(-2)
    ok = use.sum(-1) >= min_points
    boxes = np.where(ok[..., None], np.concatenate([lo, hi], -1), 0.0)
    return boxes, ok


def box_iou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """IoU of boxes x0, y0, x1, y1, broadcast: (...x4, ...x4) -> (...). Empty union gives 0.

    Each overlap side is clipped at 0 before multiplying (the official code clips the product).
    """
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    w = np.clip(np.minimum(a[..., 2], b[..., 2]) - np.maximum(a[..., 0], b[..., 0]), 0, None)
    h = np.clip(np.minimum(a[..., 3], b[..., 3]) - np.maximum(a[..., 1], b[..., 1]), 0, None)
    inter = w * h
    area = lambda x: np.clip(x[..., 2] - x[..., 0], 0, None) * np.clip(x[..., 3] - x[..., 1], 0, None)  # noqa: E731
    union = area(a) + area(b) - inter
    return np.where(union > 0, inter / np.where(union > 0, union, 1.0), 0.0)


@dataclass(frozen=True)
class Association:
    """The match table of one chunk and what could not be matched.

    Attributes:
        match (BxT): ground-truth person of each predicted track and frame, ``-1`` for none.
        iou (BxT): IoU of that match (0 where unmatched).
        pred_ok (BxT), gt_ok (GxT): the skeleton had a box and was eligible that frame.
        gt_valid (GxT): ground truth valid (before needing a box).
        min_iou: the threshold used.
    """

    match: np.ndarray
    iou: np.ndarray
    pred_ok: np.ndarray
    gt_ok: np.ndarray
    gt_valid: np.ndarray
    min_iou: float

    def counts(self) -> dict[str, int]:
        """Person-frame counts, reported in every table row.

        * ``gt_frames``: valid ground-truth person-frames;
        * ``gt_no_box``: of those, frames without enough confident ground-truth keypoints;
        * ``gt_unmatched``: valid person-frames with no predicted track (no box, or IoU too low);
        * ``matched``: matched pairs;
        * ``pred_frames`` / ``pred_unmatched``: predicted track-frames with a box, and those
          left without a person (false positives, or people without ground truth).
        """
        matched_g = np.zeros_like(self.gt_valid, bool)
        b, t = np.nonzero(self.match >= 0)
        matched_g[self.match[b, t], t] = True
        return {
            "gt_frames": int(self.gt_valid.sum()),
            "gt_no_box": int((self.gt_valid & ~self.gt_ok).sum()),
            "gt_unmatched": int((self.gt_valid & ~matched_g).sum()),
            "matched": int((self.match >= 0).sum()),
            "pred_frames": int(self.pred_ok.sum()),
            "pred_unmatched": int((self.pred_ok & (self.match < 0)).sum()),
        }


def associate_boxes(
    pred_boxes: np.ndarray,
    pred_ok: np.ndarray,
    gt_boxes: np.ndarray,
    gt_ok: np.ndarray,
    min_iou: float = 0.3,
    gt_valid: np.ndarray | None = None,
) -> Association:
    """Per-frame one-to-one matching of boxes by Hungarian assignment on IoU.

    Args:
        pred_boxes (BxTx4), pred_ok (BxT): predicted boxes and whether each exists.
        gt_boxes (GxTx4), gt_ok (GxT): ground-truth boxes and whether each exists (and is valid).
        min_iou: pairs with a lower IoU are not matched (must be > 0).
        gt_valid (GxT): ground truth valid, for the counts (default ``gt_ok``).
    Returns:
        :class:`Association`.
    """
    if not min_iou > 0:
        raise InputError(f"min_iou must be > 0 (IoU 0 is not a match), got {min_iou}")
    pred_ok, gt_ok = np.asarray(pred_ok, bool), np.asarray(gt_ok, bool)
    B, T = pred_ok.shape
    if gt_ok.shape[1] != T:
        raise InputError(f"predicted tracks have {T} frames, ground truth has {gt_ok.shape[1]}")
    gt_valid = gt_ok if gt_valid is None else np.asarray(gt_valid, bool)
    iou_all = box_iou(np.asarray(pred_boxes)[:, None], np.asarray(gt_boxes)[None])  # (B, G, T)
    # pairs below the threshold are not admissible: zero them before the assignment, so it
    # maximises the summed IoU of admissible pairs only
    iou_all = np.where(pred_ok[:, None] & gt_ok[None] & (iou_all >= min_iou), iou_all, 0.0)
    match = np.full((B, T), -1, np.int64)
    iou = np.zeros((B, T))
    for t in np.nonzero(pred_ok.any(0) & gt_ok.any(0))[0]:
        cost = iou_all[:, :, t]
        rows, cols = linear_sum_assignment(cost, maximize=True)
        keep = cost[rows, cols] > 0
        match[rows[keep], t] = cols[keep]
        iou[rows[keep], t] = cost[rows[keep], cols[keep]]
    return Association(match=match, iou=iou, pred_ok=pred_ok, gt_ok=gt_ok & gt_valid, gt_valid=gt_valid, min_iou=float(min_iou))


def associate_keypoints(
    pred_kps: np.ndarray,
    gt_kps: np.ndarray,
    gt_valid: np.ndarray | None = None,
    pred_valid: np.ndarray | None = None,
    *,
    min_iou: float = 0.3,
    min_conf: float = 0.0,
    min_points: int = 2,
) -> Association:
    """Match predicted tracks to ground-truth people by boxes of confident keypoints.

    Args:
        pred_kps (BxTxKx3): predicted tracks' keypoints (e.g. keypoints.h5, COCO-17).
        gt_kps (GxTxK'x3): ground-truth 2D keypoints (any layout; only their extent is used).
        gt_valid (GxT): ground truth valid (default: every frame with a box).
        pred_valid (BxT): track frames allowed to match (default: every frame with a box).
        min_iou, min_conf, min_points: see :func:`associate_boxes` and :func:`keypoint_boxes`.
    """
    pb, pok = keypoint_boxes(pred_kps, min_conf, min_points)
    gb, gok = keypoint_boxes(gt_kps, min_conf, min_points)
    if pred_valid is not None:
        pok = pok & np.asarray(pred_valid, bool)
    gv = gok if gt_valid is None else np.asarray(gt_valid, bool)
    return associate_boxes(pb, pok, gb, gok & gv, min_iou=min_iou, gt_valid=gv)
