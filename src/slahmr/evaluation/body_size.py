"""Body-size metrics: the scale of the WA-MPJPE similarity and per-person stature errors.

* **WA similarity scale** (:func:`wa_similarity_scale`): the scale ``s`` of the one similarity
  ``gt ≈ s R pred + t`` that the WA-MPJPE alignment fits on all evaluated joints
  (:func:`slahmr.evaluation.metrics.align_global`). ``s > 1``: the prediction is too small (and,
  placed by a camera that sees it at the right pixel size, too near); ``s = 1`` for a
  metrically right reconstruction.
* **Stature** (:func:`rest_stature`): the height of a fitted body, measured on the body model's
  **rest mesh** of its shape: the extent of the rest vertices along the model frame's up axis
  (y in the SMPL model frame every backend uses), i.e. sole to vertex standing in the rest pose.
* **Height error** (:func:`height_errors`): each predicted track's stature minus the stature of
  the ground-truth person it is matched to most often (the evaluation's match table).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch

from .. import InputError
from .metrics import align_global


def wa_similarity_scale(pred: np.ndarray, gt: np.ndarray) -> float:
    """Scale of the WA-MPJPE similarity (``gt ≈ s R pred + t``) of flattened joints ``pred``, ``gt``
    (N, J, 3) (:func:`slahmr.evaluation.metrics.flatten_matched`). NaN without frames."""
    if len(pred) == 0:
        return float("nan")
    _, (s, _, _) = align_global(np.asarray(pred, np.float64), np.asarray(gt, np.float64))
    return float(s)


def stature(body, shape: torch.Tensor) -> torch.Tensor:
    """Stature (m) of the rest mesh of each shape (B,S) -> (B,): the extent of the rest vertices
    along the model frame's up axis (y). Differentiable; needs a backend with vertices (else
    :class:`~slahmr.InputError`)."""
    B = shape.shape[0]
    z = shape.new_zeros(B, 3)
    v = body.forward(z, shape.new_zeros(B, 21, 3), z, shape, keypoints=False, vertices=True).vertices
    if v is None or v.shape[-2] == 0:
        raise InputError(f"body model {getattr(body, 'name', body)!r} gives no vertices: stature needs the rest mesh")
    return v[..., 1].amax(-1) - v[..., 1].amin(-1)


def rest_stature(body, shape) -> np.ndarray:
    """Stature (m) of a body model's rest mesh for each shape ``(..., S)`` -> ``(...)``
    (:func:`stature`, without gradients)."""
    dtype = next((b.dtype for b in body.buffers() if b.is_floating_point()), torch.float32)
    shape = torch.as_tensor(np.asarray(shape, np.float64)).to(dtype)
    lead = shape.shape[:-1]
    with torch.no_grad():
        out = stature(body, shape.reshape(-1, shape.shape[-1])).double().numpy()
    return out.reshape(tuple(lead))


def majority_person(match: np.ndarray) -> np.ndarray:
    """Per predicted track, the ground-truth person it is matched to on most frames, (B,) (-1: never)."""
    match = np.asarray(match)
    out = np.full(match.shape[0], -1, np.int64)
    for b, row in enumerate(match):
        g = row[row >= 0]
        if g.size:
            out[b] = int(np.bincount(g).argmax())
    return out


def height_errors(pred_stature: Sequence[float], true_stature: Sequence[float], match: np.ndarray) -> np.ndarray:
    """Predicted minus true stature (B,) metres per predicted track (NaN for a track never matched).

    Args:
        pred_stature (B,): each track's fitted stature (:func:`rest_stature`).
        true_stature (G,): each ground-truth person's stature.
        match (B, T): the evaluation's match table (ground-truth person per track and frame, -1: none).
    """
    pred = np.asarray(pred_stature, np.float64)
    true = np.asarray(true_stature, np.float64)
    who = majority_person(match)
    if len(pred) != len(who):
        raise ValueError(f"{len(pred)} statures for {len(who)} tracks")
    return np.where(who >= 0, pred - true[np.maximum(who, 0)], np.nan)
