"""The ``frames`` step: a source's selected frames -> a folder of image files plus ``frames.h5``.

Frames that need no change are hard-linked (or copied) unchanged; others are written as JPEG (or
PNG), downscaled by ``max_side`` (never upscaled). The frame folder and the artifact change as a
pair: both are built beside the old ones, the old ``frames.h5`` is removed, the folder swapped in,
then the new ``frames.h5`` renamed into place, so a ``frames.h5`` always describes the folder
beside it (an interrupted run leaves no ``frames.h5``, and the next run redoes the step).

Damaged sources are errors: every image of a folder is decoded once (a cut JPEG fails here), and
a video that decodes fewer frames than its container states fails (``truncated: warn`` keeps
them); a named pipe or device as the source is refused before anything opens it.
"""

from __future__ import annotations

import logging
import os
import shutil
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from .. import InputError, artifacts
from .._util import atomic_dir, progress
from ..config import step_params
from .select import Selector
from .sources import VIDEO_EXTS, SourceFrame, image_frames, regular_file, video_frames

log = logging.getLogger(__name__)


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
    source, out_h5 = Path(source), artifacts.check_output_path(out_h5)
    frames_dir = Path(frames_dir) if frames_dir is not None else out_h5.parent / "frames"
    p = step_params("frames", params)
    if not source.exists():
        raise InputError(f"{source}: frame source not found")
    if source.is_dir():
        kind = "images"
        meta, stream = image_frames(source, p["image_fps"])
    elif source.suffix.lower() in VIDEO_EXTS:
        kind = "video"
        meta, stream = video_frames(regular_file(source, "video"), p["rotate"])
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
    sel = Selector(p["fps"], p["start"], p["end"], src_fps)

    rows: list[tuple[int, float, str, str]] = []
    artifacts.remove_stale_temporaries(out_h5)  # a killed run's; atomic_dir removes its folders
    with atomic_dir(frames_dir) as tmp:

        def write(f: SourceFrame) -> None:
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

        n_read, to_end = 0, True
        for f in progress(stream, desc=f"frames {source.name}", total=meta["count"] or None, unit="frame"):
            n_read += 1
            for g in sel.feed(f):
                write(g)
            if sel.past_end(f):
                to_end = False
                break
        for g in sel.flush():
            write(g)
        if n_read == 0:
            raise InputError(f"{source}: the {kind} has no readable frames")
        if to_end and kind == "video":
            _check_complete(source, n_read, meta["count"], p["truncated"])
        if not rows:
            raise InputError(f"{source}: no frames in the selected range start={p['start']!r} end={p['end']!r} ({n_read} frames read)")
        # the pair frames/ + frames.h5 changes together: the artifact is written beside the new
        # folder before it is swapped in, and the old artifact removed first, so frames.h5 (the
        # commit record) never describes another folder, whatever step is interrupted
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
        staged = artifacts.write(out_h5.with_name(f".{out_h5.name}.staged.tmp"), "frames", data, attrs, params=p,
                                 inputs={"source": source})
        out_h5.unlink(missing_ok=True)
    os.replace(staged, out_h5)
    log.info(
        "%s: %d frames at %.3f fps (%dx%d) from %s %s", out_h5, len(rows), out_fps, width, height, kind, source
    )
    return artifacts.read(out_h5, "frames")


def _check_complete(source: Path, n_read: int, count: int, policy: str) -> None:
    """Compare the decoded frames with the container's frame count (``steps.frames.truncated``).

    A container count is exact for most formats and an estimate from the duration for some, so
    a shortfall of at most 1 frame or 1 % passes.
    """
    short = count - n_read
    if count <= 0 or short <= max(1, 0.01 * count):
        return
    msg = (f"{source}: the container says {count} frames but only {n_read} decode: the file is cut or damaged "
           f"(steps.frames.truncated: warn keeps the {n_read} frames)")
    if policy == "error":
        raise InputError(msg)
    log.warning("%s; keeping them (steps.frames.truncated: warn)", msg.split(" (steps")[0])


def _link_or_copy(src: Path, dst: Path) -> None:
    try:
        os.link(src, dst)
    except OSError:
        shutil.copyfile(src, dst)


def frame_paths(frames: artifacts.Artifact) -> list[Path]:
    """Absolute paths of the extracted image files of a frames artifact, in time order."""
    base = frames.path.parent / frames.attrs["frame_dir"]
    return [base / n for n in frames["file_name"]]
