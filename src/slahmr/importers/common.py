"""Shared pieces of the importers: detections, counted warnings, frame matching, layouts, boxes."""

from __future__ import annotations

import logging
import os
import re
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import InputError
from ..body.skeleton import COCO17, OPENPOSE25
from ..frames import natural_key

log = logging.getLogger(__name__)

# OpenPose COCO-18 (BODY_18) order; 3DPW `poses2d` and OpenPose's COCO model use it.
OPENPOSE18: tuple[str, ...] = (
    "nose", "neck", "right_shoulder", "right_elbow", "right_wrist", "left_shoulder", "left_elbow",
    "left_wrist", "right_hip", "right_knee", "right_ankle", "left_hip", "left_knee", "left_ankle",
    "right_eye", "left_eye", "right_ear", "left_ear",
)
LAYOUTS: dict[str, tuple[str, ...]] = {"coco17": COCO17, "openpose18": OPENPOSE18, "openpose25": OPENPOSE25}
_LAYOUT_BY_SIZE = {17: "coco17", 18: "openpose18", 25: "openpose25"}


def layout_for(num_joints: int, where: str) -> str:
    try:
        return _LAYOUT_BY_SIZE[num_joints]
    except KeyError:
        raise InputError(
            f"{where}: {num_joints} keypoints per person; expected 17 (COCO), 18 (OpenPose COCO-18) or 25 (OpenPose BODY_25)"
        ) from None


def to_coco17(kp: np.ndarray, layout: str, names: Iterable[str] | None = None) -> np.ndarray:
    """Reorder keypoints (..., J, 3) of ``layout`` (or of the given joint ``names``) into COCO-17.

    COCO joints the layout lacks are (0, 0, 0). For OpenPose-25 this inverts the official
    ViTPose -> OpenPose map (OP slots 1, 8 and 19-24 are dropped).
    """
    src = tuple(names) if names is not None else LAYOUTS[layout]
    kp = np.asarray(kp, dtype=np.float64)
    out = np.zeros(kp.shape[:-2] + (17, 3))
    for i, n in enumerate(COCO17):
        if n in src:
            out[..., i, :] = kp[..., src.index(n), :]
    return out


def threshold_keypoints(kp: np.ndarray, conf_threshold: float) -> np.ndarray:
    """Zero x, y and confidence of points with confidence below ``conf_threshold`` (official rule). (..., J, 3)."""
    kp = np.array(kp, dtype=np.float64, copy=True)
    low = kp[..., 2] < conf_threshold
    kp[low] = 0.0
    return kp


def keypoint_boxes(kp: np.ndarray, min_conf: float, margin: float) -> tuple[np.ndarray, np.ndarray]:
    """Boxes around keypoints with confidence >= ``min_conf``, enlarged by ``margin`` x (w, h) per side.

    Args:
        kp (..., J, 3).
    Returns:
        boxes (..., 4) xyxy and ok (...) bool: at least two qualifying points (a box needs an extent).
    """
    kp = np.asarray(kp, dtype=np.float64)
    good = (kp[..., 2] >= min_conf) & (kp[..., 2] > 0)
    inf = np.inf
    x0 = np.where(good, kp[..., 0], inf).min(-1)
    y0 = np.where(good, kp[..., 1], inf).min(-1)
    x1 = np.where(good, kp[..., 0], -inf).max(-1)
    y1 = np.where(good, kp[..., 1], -inf).max(-1)
    ok = good.sum(-1) >= 2
    w, h = np.where(ok, x1 - x0, 0), np.where(ok, y1 - y0, 0)
    boxes = np.stack([x0 - margin * w, y0 - margin * h, x1 + margin * w, y1 + margin * h], -1)
    return np.where(ok[..., None], boxes, 0.0), ok


def box_iou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """IoU of xyxy boxes a (N, 4) and b (M, 4) -> (N, M); 0 where a box has no area."""
    a, b = np.asarray(a, float)[:, None], np.asarray(b, float)[None]
    iw = np.clip(np.minimum(a[..., 2], b[..., 2]) - np.maximum(a[..., 0], b[..., 0]), 0, None)
    ih = np.clip(np.minimum(a[..., 3], b[..., 3]) - np.maximum(a[..., 1], b[..., 1]), 0, None)
    inter = iw * ih
    area = lambda x: np.clip(x[..., 2] - x[..., 0], 0, None) * np.clip(x[..., 3] - x[..., 1], 0, None)  # noqa: E731
    union = area(a) + area(b) - inter
    return np.where(union > 0, inter / np.where(union > 0, union, 1), 0.0)


def check_finite(where: str, **arrays) -> None:
    """InputError naming ``where`` and the first NaN/inf entry of any array."""
    for name, a in arrays.items():
        a = np.asarray(a, dtype=np.float64)
        if not np.isfinite(a).all():
            bad = tuple(int(i) for i in np.argwhere(~np.isfinite(a))[0])
            raise InputError(f"{where}: {name} has a non-finite value (NaN/inf) at index {bad}")


MAX_DISTANCE = 1e4  # metres: no tracker sees a person farther away; larger translations are corrupt values


def check_translations(det: Detections) -> None:
    """InputError naming the source file (or frame) of the first implausible camera translation.

    A person is in front of the camera (``z > 0``, OpenCV axes) and closer than
    :data:`MAX_DISTANCE`; a value such as ``1e300`` would otherwise overflow later and be
    reported against the output file.
    """
    for tid, tr in det.tracks.items():
        if tr.cam_trans is None:
            continue
        bad = (tr.cam_trans[:, 2] <= 0) | (np.abs(tr.cam_trans) > MAX_DISTANCE).any(-1)
        if bad.any():
            k = int(np.argmax(bad))
            t = tr.cam_trans[k]
            why = ("a person behind the camera (z must be > 0: OpenCV camera axes, z forward)" if t[2] <= 0
                   else f"farther than {MAX_DISTANCE:g} m: not a plausible person translation")
            raise InputError(f"{tr.sources[k]}: track {tid}: cam_trans = [{t[0]:.4g}, {t[1]:.4g}, {t[2]:.4g}] m is {why}"
                             + (f" ({int(bad.sum())} detections of this track)" if bad.sum() > 1 else ""))


def clamp_confidences(kp: np.ndarray, ids: list[str], log_: ImportLog) -> np.ndarray:
    """Keypoint confidences clamped to [0, 1], with a counted warning naming the first example.

    Args:
        kp: (B, T, 17, 3) keypoints per track row and frame (confidence last).
        ids: the B track ids (for the message).
    Heatmap detectors may report peaks slightly above 1; the fits weight 2D residuals by the
    confidence, so values outside [0, 1] would over- or under-weight points.
    """
    c = kp[..., 2]
    out = (c > 1) | (c < 0)
    if not out.any():
        return kp
    b, t, j = (int(i) for i in np.argwhere(out)[0])
    log_.warn(f"keypoint confidences outside [0, 1] clamped (range found: {c.min():.4g} .. {c.max():.4g})",
              f"track {ids[b]}, frame {t}, joint {j}: {c[b, t, j]:.4g}")
    kp = kp.copy()
    kp[..., 2] = np.clip(c, 0.0, 1.0)
    return kp


def as_array(where: str, name: str, value, shapes: tuple[tuple[int, ...], ...]) -> np.ndarray:
    """``value`` as float64 with one of the allowed ``shapes`` (after squeezing), else InputError."""
    try:
        a = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise InputError(f"{where}: {name} is not numeric: {e}") from None
    if a.shape not in shapes:
        sq = a.squeeze()
        if sq.shape in shapes:
            a = sq
        else:
            for s in shapes:
                if a.size == int(np.prod(s)):
                    a = a.reshape(s)
                    break
            else:
                raise InputError(f"{where}: {name} has shape {a.shape}, expected one of {list(shapes)}")
    check_finite(where, **{name: a})
    return a


def frame_stem(name: str) -> str:
    """File name without folder and extension: ``/x/000012.jpg`` -> ``000012``."""
    base = re.split(r"[\\/]", str(name))[-1]
    stem, ext = os.path.splitext(base)
    return stem if ext.lower() in (".jpg", ".jpeg", ".png") else base


class ImportLog:
    """Counted import warnings: each distinct message once, with a count and the first example."""

    def __init__(self):
        self._items: dict[str, list] = {}

    def warn(self, message: str, example: str = "") -> None:
        item = self._items.setdefault(message, [0, example])
        item[0] += 1

    def as_list(self) -> list[str]:
        return [f"{n}x {msg}" + (f" (first: {ex})" if ex else "") for msg, (n, ex) in self._items.items()]

    def count(self, message_prefix: str = "") -> int:
        return sum(n for m, (n, _) in self._items.items() if m.startswith(message_prefix))

    def emit(self, where: str) -> None:
        for line in self.as_list():
            log.warning("%s: %s", where, line)


class FrameMatcher:
    """Puts tracker frame names on the frames.h5 grid.

    ``mode="name"``: a tracker frame ``/any/dir/<stem>.<ext>`` is frame ``i`` of frames.h5 when
    ``stem(source_name[i]) == stem`` (image folders record the source file names; videos record
    ``frame_<index>``). ``mode="order"``: the k-th tracker frame in natural name order is the source
    frame with ``source_index == k`` (a tracker that ran on every frame of the same source).

    Tracker frames that frames.h5 does not have are counted warnings when the frames step kept only
    part of the source (fps resampling or a range), and an InputError otherwise.
    """

    def __init__(self, frames, mode: str = "name"):
        if mode not in ("name", "order"):
            raise InputError(f"frame matching mode {mode!r}: expected 'name' or 'order'")
        self.mode = mode
        self.frames_path = frames.path
        self.n = int(frames.dims["N"])
        self.by_stem: dict[str, int] = {}
        for i, n in enumerate(frames["source_name"].tolist()):
            self.by_stem.setdefault(frame_stem(n), i)
        self.by_source = {int(s): i for i, s in enumerate(frames["source_index"].tolist())}
        p = frames.provenance.get("params", {}) or {}
        self.subset = any(p.get(k) is not None for k in ("fps", "start", "end"))
        self.example_names = [frames["source_name"][i] for i in range(min(3, self.n))]

    def match(self, names: Iterable[str], where: str, log_: ImportLog) -> dict[str, int | None]:
        """Map tracker frame names (any folder/extension) -> frames.h5 index, or None if dropped."""
        names = list(dict.fromkeys(names))
        if self.mode == "name":
            out = {n: self.by_stem.get(frame_stem(n)) for n in names}
        else:
            ordered = sorted(names, key=lambda n: natural_key(frame_stem(n)))
            out = {n: self.by_source.get(k) for k, n in enumerate(ordered)}
        missing = [n for n, i in out.items() if i is None]
        if names and len(missing) == len(names):
            raise InputError(
                f"{where}: none of its {len(names)} frames (e.g. {names[:3]}) is a frame of {self.frames_path} "
                f"(e.g. {self.example_names}); match mode {self.mode!r}"
                + ("; try steps.tracks.match: order if the tracker ran on every frame of this video" if self.mode == "name" else "")
            )
        if missing:
            if not self.subset:
                raise InputError(
                    f"{where}: frame {missing[0]!r} (and {len(missing) - 1} more) is not a frame of {self.frames_path}, "
                    "which holds the whole source: the tracker output belongs to another video or frame set"
                )
            for n in missing:
                log_.warn("tracker frames not in frames.h5 (dropped by the frames step's fps/range) skipped", n)
        idx = [i for i in out.values() if i is not None]
        if len(set(idx)) != len(idx):
            dup = sorted(n for n, i in out.items() if i is not None and idx.count(i) > 1)
            raise InputError(f"{where}: tracker frames {dup[:4]} map to the same frame of {self.frames_path}")
        return out


@dataclass
class TrackDetections:
    """One track's detections on the frames.h5 grid, in tracker pixels (K detections)."""

    tid: str
    frames: np.ndarray  # (K,) int64, increasing frames.h5 indices
    boxes: np.ndarray | None = None  # (K, 4) xyxy
    root_orient: np.ndarray | None = None  # (K, 3)
    pose_body: np.ndarray | None = None  # (K, 21, 3)
    betas: np.ndarray | None = None  # (K, 10)
    cam_trans: np.ndarray | None = None  # (K, 3) metres, camera frame
    conf: np.ndarray | None = None  # (K,)
    keypoints: np.ndarray | None = None  # (K, 17, 3) COCO-17 (raw confidences)
    sources: list[str] = field(default_factory=list)  # per detection: the file/frame it came from


@dataclass
class Detections:
    """All tracks of one sequence as read from one source."""

    tracks: dict[str, TrackDetections]
    source_format: str
    source: Path
    shot: np.ndarray | None = None  # (N,) per frames.h5 frame
    image_size: tuple[float, float] | None = None  # tracker image (W, H), when the source records it
    has_params: bool = True
    log: ImportLog = field(default_factory=ImportLog)


class _TrackBuilder:
    """Collects per-detection rows of one track, then stacks them sorted by frame."""

    def __init__(self, tid: str):
        self.tid = tid
        self.rows: dict[int, dict] = {}

    def add(self, frame: int, where: str, **values) -> None:
        if frame in self.rows:
            raise InputError(f"{where}: track {self.tid} has two detections at frame {frame}")
        self.rows[frame] = {"_where": where, **values}

    def build(self) -> TrackDetections:
        frames = np.array(sorted(self.rows), dtype=np.int64)
        rows = [self.rows[int(f)] for f in frames]
        keys = {k for r in rows for k in r if k != "_where"}
        out = TrackDetections(self.tid, frames, sources=[r["_where"] for r in rows])
        for k in keys:
            vals = [r.get(k) for r in rows]
            if any(v is None for v in vals):
                if k == "keypoints":  # missing keypoint files: zeros (official)
                    vals = [np.zeros((17, 3)) if v is None else v for v in vals]
                else:
                    raise InputError(f"track {self.tid}: {k} missing at some detections (e.g. {rows[vals.index(None)]['_where']})")
            setattr(out, k, np.stack(vals).astype(np.float64))
        return out


def build_tracks(builders: dict[str, _TrackBuilder]) -> dict[str, TrackDetections]:
    return {tid: b.build() for tid, b in sorted(builders.items(), key=lambda kv: natural_key(kv[0]))}


def shots_from_names(shot_of_name: dict[str, int], matcher: FrameMatcher, where: str, log_: ImportLog) -> np.ndarray:
    """(N,) shot index per frames.h5 frame from ``{frame file name: shot}``; frames missing from the
    mapping take the previous frame's shot (counted warning)."""
    m = matcher.match(list(shot_of_name), where, log_)
    shot = np.full(matcher.n, -1, dtype=np.int64)
    for name, i in m.items():
        if i is not None:
            shot[i] = shot_of_name[name]
    missing = np.flatnonzero(shot < 0)
    if missing.size:
        log_.warn("frames.h5 frames missing from the shot file took the previous frame's shot", f"frame {int(missing[0])}")
        last = shot[shot >= 0][0]
        for i in range(matcher.n):
            if shot[i] < 0:
                shot[i] = last
            last = shot[i]
    if (np.diff(shot) < 0).any():
        i = int(np.flatnonzero(np.diff(shot) < 0)[0]) + 1
        raise InputError(f"{where}: shot indices decrease at frame {i} of {matcher.frames_path}")
    return shot
