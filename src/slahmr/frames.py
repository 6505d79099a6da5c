"""Frame extraction: a video file or an image folder -> a folder of frames plus ``frames.h5``.

The motion prior assumes a frame rate, so the true rate of the extracted sequence is data: it is
recorded in ``frames.h5`` (attribute ``fps``) together with the source timestamps of every frame.

* Videos (mp4/mov/avi/mkv/m4v/webm) are decoded with OpenCV. Rotation metadata is applied
  explicitly (clockwise degrees, as the container states them), not left to the backend.
* Image folders (jpg/jpeg/png) are read in natural sort order (``frame_2`` before ``frame_10``);
  they carry no timing, so their rate is the ``image_fps`` parameter.
* Resampling to a target ``fps`` picks, for every target time ``t0 + k/fps``, the source frame with
  the nearest timestamp (never upsampling). ``start``/``end`` select a range by 0-based source
  index or by time (``"2.5s"``); ``end`` is exclusive.
* ``max_side`` downscales (never upscales). Frames that need no change are hard-linked (or copied)
  unchanged; others are written as JPEG (or PNG).

Nothing is half-written: the frame folder and the artifact are each written atomically.
"""

from __future__ import annotations

import logging
import os
import re
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterator

import cv2
import numpy as np

from . import InputError, artifacts
from ._util import atomic_dir, progress
from .config import step_params

log = logging.getLogger(__name__)

VIDEO_EXTS = {".mp4", ".mov", ".avi", ".mkv", ".m4v", ".webm"}
IMAGE_EXTS = {".jpg", ".jpeg", ".png"}
_ROTATE = {90: cv2.ROTATE_90_CLOCKWISE, 180: cv2.ROTATE_180, 270: cv2.ROTATE_90_COUNTERCLOCKWISE}


def natural_key(name: str) -> list:
    """Sort key that orders embedded numbers numerically: ``a2 < a10``."""
    return [int(t) if t.isdigit() else t.lower() for t in re.split(r"(\d+)", name)]


def list_images(folder: str | os.PathLike) -> list[Path]:
    """Image files (jpg/jpeg/png) of a folder, natural-sorted. Raises InputError if there are none."""
    folder = Path(folder)
    if not folder.is_dir():
        raise InputError(f"{folder}: image folder not found")
    files = [p for p in folder.iterdir() if p.is_file() and p.suffix.lower() in IMAGE_EXTS]
    if not files:
        raise InputError(f"{folder}: no jpg/jpeg/png images in this folder")
    return sorted(files, key=lambda p: natural_key(p.name))


def parse_frame_index(value: Any) -> tuple[str, float] | None:
    """``None`` | int index | ``"<seconds>s"`` -> None | ("index", i) | ("time", seconds)."""
    if value is None:
        return None
    if isinstance(value, str):
        if not re.fullmatch(r"[0-9]+(\.[0-9]*)?s", value):
            raise InputError(f"frame range value {value!r}: expected an index or '<seconds>s'")
        return ("time", float(value[:-1]))
    return ("index", int(value))


@dataclass
class _Frame:
    index: int
    time: float
    name: str
    image: np.ndarray | None = None  # decoded image (videos)
    path: Path | None = None  # source file (image folders)


class _Selector:
    """Streaming frame selection: range by index/time, then nearest-timestamp resampling."""

    def __init__(self, fps: float | None, start, end, source_fps: float):
        self.fps = fps
        self.source_fps = source_fps
        self.start, self.end = parse_frame_index(start), parse_frame_index(end)
        self.next_t: float | None = None
        self.t0 = 0.0
        self.k = 0  # index of the next target time t0 + k / fps (no accumulated rounding)
        self.prev: _Frame | None = None
        self.last_emitted = -1

    def _in_range(self, f: _Frame) -> bool:
        eps = 1e-6
        for bound, is_start in ((self.start, True), (self.end, False)):
            if bound is None:
                continue
            kind, v = bound
            x = f.index if kind == "index" else f.time
            if is_start and x < v - (eps if kind == "time" else 0):
                return False
            if not is_start and x >= v - (eps if kind == "time" else 0):
                return False
        return True

    def past_end(self, f: _Frame) -> bool:
        if self.end is None:
            return False
        kind, v = self.end
        return (f.index if kind == "index" else f.time) >= v - (1e-6 if kind == "time" else 0)

    def _emit(self, f: _Frame) -> list[_Frame]:
        if f.index <= self.last_emitted:
            return []  # variable frame rate: this target maps to a frame already taken
        self.last_emitted = f.index
        return [f]

    def feed(self, f: _Frame) -> list[_Frame]:
        if not self._in_range(f):
            return []
        if self.fps is None:
            return self._emit(f)
        out: list[_Frame] = []
        if self.next_t is None:
            self.t0, self.k = f.time, 1
            self.next_t = self.t0 + 1.0 / self.fps
            self.prev = f
            return self._emit(f)
        while self.next_t <= f.time + 1e-9:
            p = self.prev
            chosen = p if p is not None and (self.next_t - p.time) <= (f.time - self.next_t) else f
            out += self._emit(chosen)
            self.k += 1
            self.next_t = self.t0 + self.k / self.fps
        self.prev = f
        return out

    def flush(self) -> list[_Frame]:
        p = self.prev
        if self.fps is None or p is None or self.next_t is None:
            return []
        # a pending target still inside the last frame's half period is nearest to that frame
        if self.next_t - p.time < 0.5 / self.source_fps - 1e-6:
            return self._emit(p)
        return []


def _video_frames(path: Path, rotate: bool) -> tuple[dict, Iterator[_Frame]]:
    cap = cv2.VideoCapture(str(path))
    if not cap.isOpened():
        raise InputError(f"{path}: cannot open the video (unreadable, corrupt or an unsupported codec)")
    cap.set(cv2.CAP_PROP_ORIENTATION_AUTO, 0)  # we apply the rotation ourselves, explicitly
    fps = float(cap.get(cv2.CAP_PROP_FPS) or 0.0)
    meta = {
        "source_fps": fps,
        "source_width": int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)),
        "source_height": int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT)),
        "rotation_deg": int(round(cap.get(cv2.CAP_PROP_ORIENTATION_META) or 0)) % 360 if rotate else 0,
        "count": int(cap.get(cv2.CAP_PROP_FRAME_COUNT) or 0),
    }
    if meta["rotation_deg"] not in (0, 90, 180, 270):
        log.warning("%s: rotation metadata %d° is not a multiple of 90; ignored", path, meta["rotation_deg"])
        meta["rotation_deg"] = 0
    if fps <= 0:
        cap.release()
        raise InputError(f"{path}: the video reports no frame rate")

    def gen() -> Iterator[_Frame]:
        i, prev_t, warned = 0, None, False
        try:
            while True:
                ok, img = cap.read()
                if not ok or img is None:
                    break
                t = float(cap.get(cv2.CAP_PROP_POS_MSEC)) / 1000.0
                if prev_t is not None and t <= prev_t:
                    if not warned:
                        log.warning("%s: timestamps do not increase at frame %d; using 1/fps steps", path, i)
                        warned = True
                    t = prev_t + 1.0 / fps
                prev_t = t
                if meta["rotation_deg"]:
                    img = cv2.rotate(img, _ROTATE[meta["rotation_deg"]])
                yield _Frame(index=i, time=t, name=f"frame_{i:06d}", image=img)
                i += 1
        finally:
            cap.release()

    return meta, gen()


def _image_size(path: Path) -> tuple[int, int]:
    """(width, height) as displayed (EXIF orientation applied), from the header only."""
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(path) as im:
            w, h = im.size
            orient = im.getexif().get(0x0112, 1) if path.suffix.lower() in (".jpg", ".jpeg") else 1
    except (UnidentifiedImageError, OSError) as e:
        raise InputError(f"{path}: unreadable image: {e}") from None
    return (h, w) if orient in (5, 6, 7, 8) else (w, h)


def _image_frames(folder: Path, fps: float) -> tuple[dict, Iterator[_Frame]]:
    files = list_images(folder)
    sizes = {}
    for f in files:
        sizes[f] = _image_size(f)
    first = sizes[files[0]]
    for f in files:
        if sizes[f] != first:
            raise InputError(
                f"{f}: image size {sizes[f][0]}x{sizes[f][1]} differs from {first[0]}x{first[1]} of {files[0].name}; "
                "an image folder must hold one video's frames"
            )
    meta = {"source_fps": float(fps), "source_width": first[0], "source_height": first[1], "rotation_deg": 0, "count": len(files)}
    frames = (_Frame(index=i, time=i / fps, name=f.name, path=f) for i, f in enumerate(files))
    return meta, frames


def _scaled_size(w: int, h: int, max_side: int | None) -> tuple[int, int]:
    if not max_side or max(w, h) <= max_side:
        return w, h
    s = max_side / max(w, h)
    return max(1, int(round(w * s))), max(1, int(round(h * s)))


def extract_frames(
    source: str | os.PathLike,
    out_h5: str | os.PathLike,
    frames_dir: str | os.PathLike | None = None,
    params: dict[str, Any] | None = None,
) -> artifacts.Artifact:
    """Extract frames from ``source`` (video or image folder) and write ``out_h5``.

    ``params`` is the ``steps.frames`` section of the config (defaults filled from the schema).
    Returns the written, validated artifact.
    """
    source, out_h5 = Path(source), Path(out_h5)
    frames_dir = Path(frames_dir) if frames_dir is not None else out_h5.parent / "frames"
    p = step_params("frames", params)
    if not source.exists():
        raise InputError(f"{source}: frame source not found")
    if source.is_dir():
        kind = "images"
        meta, stream = _image_frames(source, p["image_fps"])
    elif source.suffix.lower() in VIDEO_EXTS:
        kind = "video"
        meta, stream = _video_frames(source, p["rotate"])
    else:
        raise InputError(f"{source}: not a video ({', '.join(sorted(VIDEO_EXTS))}) or an image folder")

    src_fps = meta["source_fps"]
    if p["fps"] is not None and p["fps"] > src_fps * 1.001:
        raise InputError(f"{source}: target fps {p['fps']} exceeds the source rate {src_fps:.3f}; slahmr never upsamples")
    out_fps = float(p["fps"]) if p["fps"] is not None else src_fps

    rw, rh = meta["source_width"], meta["source_height"]
    if meta["rotation_deg"] in (90, 270):
        rw, rh = rh, rw
    width, height = _scaled_size(rw, rh, p["max_side"])
    resize = (width, height) != (rw, rh)
    ext = "." + p["format"]
    sel = _Selector(p["fps"], p["start"], p["end"], src_fps)

    rows: list[tuple[int, float, str, str]] = []
    with atomic_dir(frames_dir) as tmp:

        def write(f: _Frame) -> None:
            k = len(rows) + 1
            if f.path is not None and not resize:
                name = f"{k:06d}{f.path.suffix.lower()}"
                _link_or_copy(f.path, tmp / name)
            else:
                img = f.image if f.image is not None else cv2.imread(str(f.path), cv2.IMREAD_COLOR)
                if img is None:
                    raise InputError(f"{f.path}: unreadable image")
                if img.shape[1] != rw or img.shape[0] != rh:
                    raise InputError(f"{f.path or source}: frame {f.index} is {img.shape[1]}x{img.shape[0]}, expected {rw}x{rh}")
                if resize:
                    img = cv2.resize(img, (width, height), interpolation=cv2.INTER_AREA)
                name = f"{k:06d}{ext}"
                opts = [cv2.IMWRITE_JPEG_QUALITY, p["jpeg_quality"]] if ext == ".jpg" else []
                if not cv2.imwrite(str(tmp / name), img, opts):
                    raise OSError(f"{tmp / name}: could not write the frame")
            rows.append((f.index, f.time, f.name, name))

        n_read = 0
        for f in progress(stream, desc=f"frames {source.name}", total=meta["count"] or None, unit="frame"):
            n_read += 1
            for g in sel.feed(f):
                write(g)
            if sel.past_end(f):
                break
        for g in sel.flush():
            write(g)
        if n_read == 0:
            raise InputError(f"{source}: the {kind} has no readable frames")
        if not rows:
            raise InputError(f"{source}: no frames in the selected range start={p['start']!r} end={p['end']!r} ({n_read} frames read)")

    data = {
        "source_index": np.array([r[0] for r in rows], dtype=np.int64),
        "timestamp": np.array([r[1] for r in rows], dtype=np.float64),
        "source_name": [r[2] for r in rows],
        "file_name": [r[3] for r in rows],
        "image_size": np.tile(np.array([width, height], dtype=np.int32), (len(rows), 1)),
    }
    attrs = {
        "fps": out_fps,
        "source_fps": src_fps,
        "source": str(source),
        "source_kind": kind,
        "source_width": meta["source_width"],
        "source_height": meta["source_height"],
        "rotation_deg": meta["rotation_deg"],
        "scale": width / rw,
        "width": width,
        "height": height,
        "frame_dir": os.path.relpath(frames_dir, out_h5.parent),
    }
    artifacts.write(out_h5, "frames", data, attrs, params=p, inputs={"source": source})
    log.info(
        "%s: %d frames at %.3f fps (%dx%d) from %s %s", out_h5, len(rows), out_fps, width, height, kind, source
    )
    return artifacts.read(out_h5, "frames")


def _link_or_copy(src: Path, dst: Path) -> None:
    try:
        os.link(src, dst)
    except OSError:
        shutil.copyfile(src, dst)


def frame_paths(frames: artifacts.Artifact) -> list[Path]:
    """Absolute paths of the extracted image files of a frames artifact, in time order."""
    base = frames.path.parent / frames.attrs["frame_dir"]
    return [base / n for n in frames["file_name"]]


# --------------------------------------------------------------------------------------------
# Command line: slahmr frames
# --------------------------------------------------------------------------------------------


def add_arguments(p) -> None:
    p.add_argument("source", help="video file or image folder")
    p.add_argument("out", help="output frames.h5")
    p.add_argument("--frames-dir", help="folder for the image files (default: 'frames' beside OUT)")
    p.add_argument("--params", help="steps.frames parameters as JSON, or @file.yaml")
    p.add_argument("--fps", type=float, help="target frame rate (default: keep the source rate)")
    p.add_argument("--start", help="first frame: 0-based index or '<seconds>s'")
    p.add_argument("--end", help="end (exclusive): 0-based index or '<seconds>s'")
    p.add_argument("--max-side", type=int, help="downscale so the longer side is at most this")
    p.add_argument("--no-rotate", action="store_true", help="ignore the video's rotation metadata")
    p.add_argument("--image-fps", type=float, help="frame rate of an image folder (default 30)")


def run(args) -> int:
    from .config import parse_params_arg

    params = parse_params_arg(args.params)
    for key in ("fps", "max_side", "image_fps"):
        if getattr(args, key) is not None:
            params[key] = getattr(args, key)
    for key in ("start", "end"):
        v = getattr(args, key)
        if v is not None:
            params[key] = int(v) if v.isdigit() else v
    if args.no_rotate:
        params["rotate"] = False
    art = extract_frames(args.source, args.out, args.frames_dir, params)
    print(f"{art.path}: {art.dims['N']} frames, {art.attrs['width']}x{art.attrs['height']}, {art.attrs['fps']:.3f} fps")
    return 0
