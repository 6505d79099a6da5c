"""Frame sources: listing and decoding a video or an image folder, frame by frame.

* Videos (mp4/mov/avi/mkv/m4v/webm) are decoded with OpenCV. Rotation metadata is applied
  explicitly (clockwise degrees, as the container states them), not left to the backend.
* Image folders (jpg/jpeg/png) are read in natural sort order (``frame_2`` before ``frame_10``);
  they carry no timing, so their rate is given.

:func:`video_frames` and :func:`image_frames` return the source's metadata and a stream of
:class:`SourceFrame` (index, timestamp, name; the decoded image or the file).
"""

from __future__ import annotations

import logging
import os
import re
import stat
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
from PIL import Image, UnidentifiedImageError

from .. import InputError

log = logging.getLogger(__name__)

VIDEO_EXTS = {".mp4", ".mov", ".avi", ".mkv", ".m4v", ".webm"}
IMAGE_EXTS = {".jpg", ".jpeg", ".png"}
_ROTATE = {90: cv2.ROTATE_90_CLOCKWISE, 180: cv2.ROTATE_180, 270: cv2.ROTATE_90_COUNTERCLOCKWISE}


def regular_file(path: str | os.PathLike, what: str) -> Path:
    """``path`` if it is a regular file, else InputError (a named pipe or a device would block a reader)."""
    path = Path(path)
    try:
        mode = path.stat().st_mode
    except FileNotFoundError:
        raise InputError(f"{path}: {what} not found") from None
    if not stat.S_ISREG(mode):
        kind = "a named pipe" if stat.S_ISFIFO(mode) else "a folder" if stat.S_ISDIR(mode) else "not a regular file"
        raise InputError(f"{path}: the {what} is {kind}; give a regular file")
    return path


def natural_key(name: str) -> list:
    """Sort key that orders embedded numbers numerically: ``a2 < a10``."""
    return [int(t) if t.isdigit() else t.lower() for t in re.split(r"(\d+)", name)]


def list_images(folder: str | os.PathLike) -> list[Path]:
    """Image files (jpg/jpeg/png) of a folder, natural-sorted. Raises InputError if there are none."""
    folder = Path(folder)
    if not folder.is_dir():
        raise InputError(f"{folder}: image folder not found")
    files = [p for p in folder.iterdir() if p.suffix.lower() in IMAGE_EXTS and not p.is_dir()]
    for p in files:
        regular_file(p, "image")  # a named pipe among the images would block the decoder
    if not files:
        raise InputError(f"{folder}: no jpg/jpeg/png images in this folder")
    return sorted(files, key=lambda p: natural_key(p.name))


@dataclass
class SourceFrame:
    index: int
    time: float
    name: str
    image: np.ndarray | None = None  # decoded image (videos)
    path: Path | None = None  # source file (image folders)



def video_frames(path: Path, rotate: bool) -> tuple[dict, Iterator[SourceFrame]]:
    """The video's metadata (``count``: the container's frame count, 0 if unknown) and its frames."""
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

    def gen() -> Iterator[SourceFrame]:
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
                yield SourceFrame(index=i, time=t, name=f"frame_{i:06d}", image=img)
                i += 1
        finally:
            cap.release()

    return meta, gen()


def displayed_size(path: Path) -> tuple[int, int]:
    """(width, height) as displayed (EXIF orientation applied) of an image that decodes completely.

    The whole file is decoded (JPEGs at 1/8 scale, which still reads every byte of the image
    data), so a truncated or corrupt file is an InputError here rather than a grey frame later
    (OpenCV decodes a cut JPEG without an error).
    """
    try:
        with Image.open(path) as im:
            w, h = im.size
            orient = im.getexif().get(0x0112, 1) if path.suffix.lower() in (".jpg", ".jpeg") else 1
            im.draft("RGB", (max(1, w // 8), max(1, h // 8)))
            im.load()
    except (UnidentifiedImageError, OSError, SyntaxError, ValueError) as e:
        raise InputError(f"{path}: unreadable image (damaged, truncated or not an image): {e}") from None
    return (h, w) if orient in (5, 6, 7, 8) else (w, h)


def image_frames(folder: Path, fps: float) -> tuple[dict, Iterator[SourceFrame]]:
    """An image folder's metadata and frames; every image is decoded once here (:func:`displayed_size`)."""
    files = list_images(folder)
    sizes = {}
    for f in files:
        sizes[f] = displayed_size(f)
    first = sizes[files[0]]
    for f in files:
        if sizes[f] != first:
            raise InputError(
                f"{f}: image size {sizes[f][0]}x{sizes[f][1]} differs from {first[0]}x{first[1]} of {files[0].name}; "
                "an image folder must hold one video's frames"
            )
    meta = {"source_fps": float(fps), "source_width": first[0], "source_height": first[1], "rotation_deg": 0, "count": len(files)}
    frames = (SourceFrame(index=i, time=i / fps, name=f.name, path=f) for i, f in enumerate(files))
    return meta, frames
