"""Top-down 2D pose on the track boxes: RTMPose / ViTPose ONNX models through rtmlib + onnxruntime.

The model file is given in the config (``steps.keypoints.detector.model``) and is never downloaded
(rtmlib would fetch a URL; a missing path is an error here before rtmlib sees it). ``rtmpose``
models output SimCC vectors ``(1, 17, 2W)`` and ``(1, 17, 2H)``; ``vitpose`` models output heatmaps
``(1, 17, H/4, W/4)``. Both take ``(1, 3, H, W)`` BGR crops normalised by rtmlib (its convention).
Install with ``pip install "slahmr[pose]"``.
"""

from __future__ import annotations

import contextlib
import io
import logging
from pathlib import Path

import numpy as np

from .. import ConfigError, InputError
from .._util import progress

log = logging.getLogger(__name__)


def load_model(model: str | Path, kind: str = "rtmpose", input_size=(192, 256), device: str = "cpu"):
    """An rtmlib pose model for ``model`` (an existing ONNX file). Checks its outputs fit ``kind``."""
    if model is None:
        raise ConfigError("steps.keypoints.detector.model is not set: give the path of an RTMPose/ViTPose ONNX file")
    path = Path(model)
    if not path.is_file():
        raise InputError(f"{path}: pose model file not found (models are never downloaded; see docs/datasets.md)")
    try:
        import rtmlib
    except ImportError:
        raise ConfigError('the keypoint detector needs rtmlib and onnxruntime: pip install "slahmr[pose]"') from None
    cls = {"rtmpose": rtmlib.RTMPose, "vitpose": rtmlib.ViTPose}[kind]
    try:
        import onnxruntime as ort

        sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    except Exception as e:  # onnxruntime raises its own exception types
        raise InputError(f"{path}: not a loadable ONNX model: {e}") from None
    inp = sess.get_inputs()[0].shape
    if len(inp) != 4 or inp[1] not in (3, "3"):
        raise InputError(f"{path}: model input has shape {inp}, expected (1, 3, H, W)")
    if isinstance(inp[2], int) and isinstance(inp[3], int):
        if (inp[3], inp[2]) != tuple(input_size):
            log.info("%s: model input is %dx%d; using it instead of the configured %s", path, inp[3], inp[2], list(input_size))
        input_size = (inp[3], inp[2])
    outs = [o.shape for o in sess.get_outputs()]
    if kind == "rtmpose" and (len(outs) != 2 or any(len(s) != 3 for s in outs)):
        raise InputError(f"{path}: an rtmpose model has two outputs (1, K, 2W) and (1, K, 2H); this one has {outs}")
    if kind == "vitpose" and (len(outs) != 1 or len(outs[0]) != 4):
        raise InputError(f"{path}: a vitpose model has one heatmap output (1, K, H/4, W/4); this one has {outs}")
    K = outs[0][1]
    if isinstance(K, int) and K != 17:
        raise InputError(f"{path}: the model predicts {K} keypoints; COCO-17 models are supported")
    with contextlib.redirect_stdout(io.StringIO()):  # rtmlib prints on load
        return cls(onnx_model=str(path), model_input_size=tuple(input_size), backend="onnxruntime", device=device)


def detect_keypoints(frame_files: list[Path], boxes: np.ndarray, detected: np.ndarray, model) -> np.ndarray:
    """Run ``model`` on every detected box.

    Args:
        frame_files (T): image paths; boxes (B, T, 4) xyxy in their pixels; detected (B, T) bool.
    Returns:
        (B, T, 17, 3) x, y, score (scores clipped to [0, 1]); zeros where not detected.
    """
    import cv2

    B, T = detected.shape
    out = np.zeros((B, T, 17, 3))
    frames_used = np.flatnonzero(detected.any(0))
    for t in progress(frames_used, desc="keypoints", total=len(frames_used), unit="frame"):
        img = cv2.imread(str(frame_files[t]), cv2.IMREAD_COLOR)
        if img is None:
            raise InputError(f"{frame_files[t]}: unreadable frame")
        bs = np.flatnonzero(detected[:, t])
        kps, scores = model(img, bboxes=[boxes[b, t].tolist() for b in bs])
        kps, scores = np.asarray(kps).reshape(len(bs), -1, 2), np.asarray(scores).reshape(len(bs), -1)
        out[bs, t, :, :2] = kps
        out[bs, t, :, 2] = np.clip(scores, 0.0, 1.0)
    return out
