"""Top-down 2D pose on the track boxes: RTMPose / ViTPose COCO-17 ONNX models run by onnxruntime.

The model file is given in the config (``steps.keypoints.detector.model``) and is never
downloaded. ``rtmpose`` models output SimCC vectors ``(N, 17, 2W)`` and ``(N, 17, 2H)``;
``vitpose`` models output heatmaps ``(N, 17, h, w)`` (``h, w = H/4, W/4`` for the published
ones). Install with ``pip install "slahmr[pose]"`` (onnxruntime only).

Pre- and post-processing follow the conventions of rtmlib 0.0.16 (``rtmlib.RTMPose`` /
``rtmlib.ViTPose``, the reference for these exports), checked against it to 1e-3 px and 1e-5 in
score (``tests/data/pose_parity.npz``):

* **box -> crop** (:func:`box_crops`): centre of the xyxy box; size = box size x 1.25, then the
  short side relative to the model's aspect ``W / H`` is lengthened (never shortened).
* **crop** (:func:`crop_matrix`, :func:`crop_image`): ``cv2.warpAffine`` (bilinear, black outside)
  with the similarity taking the crop centre to ``(W/2, H/2)`` and its width to ``W``, solved by
  ``cv2.getAffineTransform`` from three float32 points (centre, top centre and top-left corner of
  the square of side the crop width).
* **pixels** (:func:`normalise`): ``(value - mean) / std`` with ImageNet mean (123.675, 116.28,
  103.53) and std (58.395, 57.12, 57.375) over the channels in ``channel_order``. rtmlib feeds the
  frame as OpenCV reads it (BGR, the default here); the mmpose training configs of these models
  convert to RGB first (``channel_order: rgb``; see Tau-J/rtmlib#48).
* **SimCC** (:func:`decode_simcc`): per-axis argmax (first of ties) / split ratio 2 = input pixels;
  score = mean of the two axis maxima.
* **heatmaps** (:func:`decode_heatmaps`): argmax, score = its value; one DARK/UDP Newton step on
  ``log(clip(blur(heatmap), 0.001, 50))`` (Gaussian 11x11, sigma 2) with central differences at
  the peak (edges replicated); the heatmap spans the crop as ``(w - 1, h - 1)`` intervals.
* **back to the image** (:func:`to_image`): ``x = u * crop_w + cx - crop_w / 2`` for the position
  ``u`` as a fraction of the crop.

Difference from rtmlib: a point whose score is <= 0 (no positive response) is returned as
``(0, 0, 0)``, where rtmlib gives an arbitrary location (-1 in crop units).
"""

from __future__ import annotations

import functools
import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from .. import ConfigError, InputError
from .._util import progress

log = logging.getLogger(__name__)

MEAN = (123.675, 116.28, 103.53)
STD = (58.395, 57.12, 57.375)
PADDING = 1.25  # box enlargement before the aspect fix
SIMCC_SPLIT = 2.0  # SimCC bins per input pixel
DARK_KERNEL = 11  # Gaussian blur of the heatmaps before the sub-pixel step (sigma from OpenCV's rule: 2.0)
NUM_KEYPOINTS = 17


# --------------------------------------------------------------------------------------------
# Pre-processing
# --------------------------------------------------------------------------------------------


def box_crops(boxes: np.ndarray, input_size: tuple[int, int], padding: float = PADDING) -> tuple[np.ndarray, np.ndarray]:
    """Crop centre and size for xyxy boxes.

    Args:
        boxes (N, 4): x0, y0, x1, y1 in image pixels; input_size: model input (W, H).
    Returns:
        centre (N, 2) and size (N, 2) = (w, h) in image pixels with ``w / h == W / H``.
    """
    b = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    centre = 0.5 * (b[:, :2] + b[:, 2:])
    size = padding * (b[:, 2:] - b[:, :2])
    aspect = input_size[0] / input_size[1]
    w, h = size[:, 0], size[:, 1]
    wide = w > h * aspect
    size = np.stack([np.where(wide, w, h * aspect), np.where(wide, w / aspect, h)], -1)
    return centre, size


def crop_matrix(centre: np.ndarray, size: np.ndarray, input_size: tuple[int, int]) -> np.ndarray:
    """The 2x3 affine image pixel -> model input pixel of one crop (centre (2,), size (2,))."""
    W, H = input_size
    src = np.zeros((3, 2), np.float32)
    src[0] = centre
    src[1] = centre + np.array([0.0, -0.5 * size[0]])
    src[2] = src[1] + np.array([src[1, 1] - src[0, 1], src[0, 0] - src[1, 0]], np.float32)  # (src0 - src1) turned by +90°
    dst = np.array([[W / 2, H / 2], [W / 2, H / 2 - W / 2], [0.0, H / 2 - W / 2]], np.float32)
    return cv2.getAffineTransform(src, dst)


def crop_image(image: np.ndarray, centre: np.ndarray, size: np.ndarray, input_size: tuple[int, int]) -> np.ndarray:
    """The model-input crop (H, W, C) of ``image`` (h, w, C) uint8, bilinear, black outside."""
    W, H = input_size
    return cv2.warpAffine(image, crop_matrix(centre, size, input_size), (int(W), int(H)), flags=cv2.INTER_LINEAR)


def normalise(crops: np.ndarray, channel_order: str = "bgr") -> np.ndarray:
    """Model input from uint8 crops.

    Args:
        crops (N, H, W, 3): BGR pixels (as OpenCV reads them); channel_order: ``bgr`` (rtmlib's
        convention, channels as read) or ``rgb`` (reversed first).
    Returns:
        (N, 3, H, W) float32 ``(value - MEAN) / STD`` per channel.
    """
    if channel_order == "rgb":
        crops = crops[..., ::-1]
    elif channel_order != "bgr":
        raise ConfigError(f"steps.keypoints.detector.channel_order must be bgr or rgb, not {channel_order!r}")
    if crops.dtype != np.uint8:
        raise InputError(f"pose crops must be uint8 images, not {crops.dtype}")
    # a table of the 256 values per channel, computed in float64 and rounded once (as rtmlib's
    # float64 arithmetic then float32 cast): the same numbers, ~25x faster (bench/detector.py)
    table = _normalise_table()
    N, H, W, _ = crops.shape
    out = np.empty((N, 3, H, W), np.float32)
    for n in range(N):
        for c, channel in enumerate(cv2.split(np.ascontiguousarray(crops[n]))):
            out[n, c] = cv2.LUT(channel, table[c][None])
    return out


@functools.cache
def _normalise_table() -> np.ndarray:
    """(3, 256) float32: (v - MEAN[c]) / STD[c] for every uint8 value v of channel c."""
    v = np.arange(256, dtype=np.float64)
    return ((v[None] - np.asarray(MEAN)[:, None]) / np.asarray(STD)[:, None]).astype(np.float32)


# --------------------------------------------------------------------------------------------
# Decoding (positions as fractions of the crop, scores)
# --------------------------------------------------------------------------------------------


def decode_simcc(simcc_x: np.ndarray, simcc_y: np.ndarray, input_size: tuple[int, int],
                 split: float = SIMCC_SPLIT) -> tuple[np.ndarray, np.ndarray]:
    """SimCC vectors -> positions and scores.

    Args:
        simcc_x (N, K, Wx), simcc_y (N, K, Wy): per-axis responses (``Wx = split * W``).
    Returns:
        uv (N, K, 2): argmax / split / (W, H), a fraction of the crop; score (N, K): the mean of
        the two axis maxima (dtype of the outputs).
    """
    loc = np.stack([simcc_x.argmax(-1), simcc_y.argmax(-1)], -1) / split
    score = 0.5 * (simcc_x.max(-1) + simcc_y.max(-1))
    return loc / np.asarray(input_size, dtype=np.float64), score


def _blurred_log(heatmaps: np.ndarray, kernel: int) -> np.ndarray:
    """(N, K, h, w) -> log(clip(GaussianBlur(heatmap), 0.001, 50)), float32, per map."""
    hm = np.ascontiguousarray(heatmaps, dtype=np.float32)
    out = np.empty_like(hm)
    for n, k in np.ndindex(hm.shape[:2]):
        out[n, k] = cv2.GaussianBlur(hm[n, k], (kernel, kernel), 0)
    return np.log(np.clip(out, np.float32(0.001), np.float32(50.0)))


def decode_heatmaps(heatmaps: np.ndarray, kernel: int = DARK_KERNEL) -> tuple[np.ndarray, np.ndarray]:
    """Heatmaps -> sub-pixel positions (DARK/UDP) and scores.

    Args:
        heatmaps (N, K, h, w).
    Returns:
        uv (N, K, 2): refined (x, y) / (w - 1, h - 1), a fraction of the crop; score (N, K): the
        heatmap maximum (before the blur).
    """
    N, K, h, w = heatmaps.shape
    flat = heatmaps.reshape(N, K, h * w)
    idx, score = flat.argmax(-1), flat.max(-1)
    x, y = idx % w, idx // w
    pad = np.pad(_blurred_log(heatmaps, kernel), ((0, 0), (0, 0), (1, 1), (1, 1)), mode="edge")
    n, k = np.meshgrid(np.arange(N), np.arange(K), indexing="ij")

    def at(dy: int, dx: int) -> np.ndarray:
        return pad[n, k, y + 1 + dy, x + 1 + dx]

    c, xp, xm, yp, ym = at(0, 0), at(0, 1), at(0, -1), at(1, 0), at(-1, 0)
    gx, gy = 0.5 * (xp - xm), 0.5 * (yp - ym)
    eps = float(np.finfo(np.float32).eps)
    hxx = (xp - 2 * c + xm).astype(np.float64) + eps
    hyy = (yp - 2 * c + ym).astype(np.float64) + eps
    hxy = (0.5 * (at(1, 1) - xp - yp + c + c - xm - ym + at(-1, -1))).astype(np.float64)
    det = hxx * hyy - hxy * hxy
    ok = (det != 0) & np.isfinite(det)
    det = np.where(ok, det, 1.0)
    dx = np.where(ok, (hyy * gx - hxy * gy) / det, 0.0)  # Newton step H^-1 g
    dy = np.where(ok, (hxx * gy - hxy * gx) / det, 0.0)
    # the refined position is kept in float32, as rtmlib keeps it
    xy = np.stack([(x - dx).astype(np.float32), (y - dy).astype(np.float32)], -1)
    return xy / (np.array([w, h], dtype=np.float64) - 1), score


def to_image(uv: np.ndarray, centre: np.ndarray, size: np.ndarray) -> np.ndarray:
    """Crop fractions uv (N, K, 2) of crops centre (N, 2), size (N, 2) -> image pixels (N, K, 2)."""
    return uv * size[:, None] + centre[:, None] - size[:, None] / 2


def to_keypoints(uv: np.ndarray, score: np.ndarray, centre: np.ndarray, size: np.ndarray) -> np.ndarray:
    """(N, K, 3) x, y (image pixels), score from :func:`decode_simcc` / :func:`decode_heatmaps`
    output; (0, 0, 0) where the score is <= 0."""
    kp = np.concatenate([to_image(uv, centre, size), score[..., None]], -1)
    kp[score <= 0] = 0.0
    return kp


# --------------------------------------------------------------------------------------------
# The model
# --------------------------------------------------------------------------------------------


@dataclass
class PoseModel:
    """An ONNX RTMPose / ViTPose session with the pre/post-processing above (see :func:`load_model`)."""

    session: Any
    kind: str  # rtmpose | vitpose
    input_size: tuple[int, int]  # (W, H)
    batched: bool  # the input's batch dimension is dynamic: all boxes of a frame in one run
    channel_order: str = "bgr"
    path: str = ""

    def _run(self, x: np.ndarray) -> list[np.ndarray]:
        name = self.session.get_inputs()[0].name
        if self.batched:
            outs = self.session.run(None, {name: x})
        else:
            runs = [self.session.run(None, {name: x[i : i + 1]}) for i in range(len(x))]
            outs = [np.concatenate(o) for o in zip(*runs)]
        for o in outs:
            if o.shape[:2] != (len(x), NUM_KEYPOINTS) or not np.isfinite(o).all():
                raise InputError(f"{self.path}: model output of shape {o.shape} (expected ({len(x)}, 17, ...)) "
                                 "or with non-finite values")
        return outs

    def __call__(self, image: np.ndarray, boxes: np.ndarray) -> np.ndarray:
        """Keypoints in ``image`` (h, w, 3) uint8 BGR for ``boxes`` (N, 4) xyxy.

        Returns:
            (N, 17, 3) x, y (image pixels) and the raw score; (0, 0, 0) where the score is <= 0.
        """
        centre, size = box_crops(boxes, self.input_size)
        if len(centre) == 0:
            return np.zeros((0, NUM_KEYPOINTS, 3))
        crops = np.stack([crop_image(image, c, s, self.input_size) for c, s in zip(centre, size)])
        outs = self._run(normalise(crops, self.channel_order))
        if self.kind == "rtmpose":
            W, H = self.input_size
            if outs[0].shape[2] != SIMCC_SPLIT * W or outs[1].shape[2] != SIMCC_SPLIT * H:
                raise InputError(f"{self.path}: SimCC outputs of length {outs[0].shape[2]} and {outs[1].shape[2]}; "
                                 f"expected {int(SIMCC_SPLIT * W)} and {int(SIMCC_SPLIT * H)} for a {W}x{H} input")
            uv, score = decode_simcc(outs[0], outs[1], self.input_size)
        else:
            uv, score = decode_heatmaps(outs[0])
        return to_keypoints(uv, score, centre, size)


def _providers(device: str) -> list[str]:
    import onnxruntime as ort  # lazy: onnxruntime is an optional extra (pose)

    if device == "cpu":
        return ["CPUExecutionProvider"]
    if "CUDAExecutionProvider" not in ort.get_available_providers():
        raise ConfigError(f"steps.keypoints.detector.device is {device!r} but this onnxruntime has no CUDA provider "
                          f"(available: {ort.get_available_providers()}); install onnxruntime-gpu or use cpu")
    return ["CUDAExecutionProvider", "CPUExecutionProvider"]


def load_model(model: str | Path | None, kind: str = "rtmpose", input_size=(192, 256), device: str = "cpu",
               channel_order: str = "bgr") -> PoseModel:
    """A :class:`PoseModel` for ``model`` (an existing ONNX file). Checks its signature fits ``kind``."""
    if model is None:
        raise ConfigError("steps.keypoints.detector.model is not set: give the path of an RTMPose/ViTPose ONNX file")
    path = Path(model)
    if not path.is_file():
        raise InputError(f"{path}: pose model file not found (models are never downloaded; see docs/tracks.md, 'The detector backend')")
    if kind not in ("rtmpose", "vitpose"):
        raise ConfigError(f"steps.keypoints.detector.kind must be rtmpose or vitpose, not {kind!r}")
    if channel_order not in ("bgr", "rgb"):
        raise ConfigError(f"steps.keypoints.detector.channel_order must be bgr or rgb, not {channel_order!r}")
    try:
        import onnxruntime as ort  # lazy: onnxruntime is an optional extra (pose)
    except ImportError:
        raise ConfigError('the keypoint detector needs onnxruntime: pip install "slahmr[pose]"') from None
    providers = _providers(device)
    try:
        sess = ort.InferenceSession(str(path), providers=providers)
    except Exception as e:  # onnxruntime raises its own exception types
        raise InputError(f"{path}: not a loadable ONNX model: {e}") from None
    inp = sess.get_inputs()[0].shape
    if len(inp) != 4 or inp[1] not in (3, "3"):
        raise InputError(f"{path}: model input has shape {inp}, expected (N, 3, H, W)")
    if isinstance(inp[0], int) and inp[0] != 1:
        raise InputError(f"{path}: model input has a fixed batch of {inp[0]}; expected 1 or a dynamic batch")
    input_size = (int(input_size[0]), int(input_size[1]))
    if isinstance(inp[2], int) and isinstance(inp[3], int):
        if (inp[3], inp[2]) != input_size:
            log.info("%s: model input is %dx%d; using it instead of the configured %s", path, inp[3], inp[2], list(input_size))
        input_size = (inp[3], inp[2])
    outs = [o.shape for o in sess.get_outputs()]
    if kind == "rtmpose":
        if len(outs) != 2 or any(len(s) != 3 for s in outs):
            raise InputError(f"{path}: an rtmpose model has two outputs (N, K, 2W) and (N, K, 2H); this one has {outs}")
        for s, n, axis in ((outs[0], input_size[0], "x"), (outs[1], input_size[1], "y")):
            if isinstance(s[2], int) and s[2] != SIMCC_SPLIT * n:
                raise InputError(f"{path}: SimCC {axis} output has {s[2]} bins; expected {int(SIMCC_SPLIT * n)} "
                                 f"(split ratio 2) for a {input_size[0]}x{input_size[1]} input")
    if kind == "vitpose" and (len(outs) != 1 or len(outs[0]) != 4):
        raise InputError(f"{path}: a vitpose model has one heatmap output (N, K, h, w); this one has {outs}")
    K = outs[0][1]
    if isinstance(K, int) and K != NUM_KEYPOINTS:
        raise InputError(f"{path}: the model predicts {K} keypoints; COCO-17 models are supported")
    return PoseModel(sess, kind, input_size, batched=not isinstance(inp[0], int), channel_order=channel_order,
                     path=str(path))


def detect_keypoints(frame_files: list[Path], boxes: np.ndarray, detected: np.ndarray, model: PoseModel) -> np.ndarray:
    """Run ``model`` on every detected box.

    Args:
        frame_files (T): image paths; boxes (B, T, 4) xyxy in their pixels; detected (B, T) bool.
    Returns:
        (B, T, 17, 3) x, y, score (scores clipped to [0, 1]); zeros where not detected.
    """
    B, T = detected.shape
    out = np.zeros((B, T, NUM_KEYPOINTS, 3))
    bad = detected & ~(np.isfinite(boxes).all(-1) & ((boxes[..., 2:] - boxes[..., :2]) > 0).any(-1))
    if bad.any():
        b, t = np.argwhere(bad)[0]
        raise InputError(f"{frame_files[t]}: track row {b} has an empty or non-finite box {boxes[b, t].tolist()} "
                         f"at a detected frame ({int(bad.sum())} such boxes)")
    frames_used = np.flatnonzero(detected.any(0))
    for t in progress(frames_used, desc="keypoints", total=len(frames_used), unit="frame"):
        img = cv2.imread(str(frame_files[t]), cv2.IMREAD_COLOR)
        if img is None:
            raise InputError(f"{frame_files[t]}: unreadable frame")
        bs = np.flatnonzero(detected[:, t])
        kp = model(img, boxes[bs, t])
        kp[..., 2] = np.clip(kp[..., 2], 0.0, 1.0)
        out[bs, t] = kp
    return out
