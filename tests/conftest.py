"""Shared fixtures: tiny videos and image folders made on the fly (nothing is downloaded)."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import cv2
import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("SLAHMR_SHARED", REPO.parent / "shared"))  # override for checkouts elsewhere


def make_frame(i: int, w: int = 160, h: int = 120) -> np.ndarray:
    """A frame whose index can be read back: a white block at column 4*i (mod width) on grey."""
    im = np.full((h, w, 3), 40, np.uint8)
    x = (4 * i) % (w - 4)
    im[: h // 2, x : x + 4] = 255
    im[h // 2 :, : min(w, 8)] = (0, 0, 255)  # red marker bottom-left: reveals rotations
    return im


def write_video(path: Path, n: int, fps: float = 30.0, w: int = 160, h: int = 120) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    vw = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), fps, (w, h))
    assert vw.isOpened()
    for i in range(n):
        vw.write(make_frame(i, w, h))
    vw.release()
    return path


def write_images(folder: Path, n: int, w: int = 160, h: int = 120, ext: str = ".jpg", names=None) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    for i in range(n):
        name = names[i] if names else f"img_{i}{ext}"
        cv2.imwrite(str(folder / name), make_frame(i, w, h))
    return folder


def ffmpeg_exe() -> str:
    imageio_ffmpeg = pytest.importorskip("imageio_ffmpeg")
    return imageio_ffmpeg.get_ffmpeg_exe()


def with_rotation(src: Path, dst: Path, display_rotation: int) -> Path:
    """Copy ``src`` with a display-rotation side-data entry (counter-clockwise degrees, ffmpeg's sense)."""
    subprocess.run(
        [ffmpeg_exe(), "-y", "-loglevel", "error", "-display_rotation", str(display_rotation), "-i", str(src), "-c", "copy", str(dst)],
        check=True,
    )
    return dst


@pytest.fixture
def video30(tmp_path: Path) -> Path:
    return write_video(tmp_path / "src" / "clip.mp4", n=30, fps=30.0)
