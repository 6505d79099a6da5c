"""``video`` datasets: a folder of videos or image folders, one sequence each.

Two layouts are recognised under ``root``:

* plain: ``root/<name>.mp4`` (any video extension) and ``root/<name>/*.jpg|png``;
* the official SLAHMR custom-video layout: ``root/videos/<seq>.mp4`` or ``root/images/<seq>/``
  (``images/<seq>/`` wins: the official preprocessing extracted it and the tracker ran on it), with
  the tracker output of the official preprocessing when it ran:
  ``root/slahmr/track_preds/<seq>/`` (or the raw pkl ``root/slahmr/phalp_out/<seq>/<seq>.pkl``)
  and ``root/slahmr/shot_idcs/<seq>.json``. Sequences with a shot file are chunked by shot.

Options: ``fps`` (rate of image folders).
"""

from __future__ import annotations

from pathlib import Path

from .. import InputError
from ..frames import IMAGE_EXTS, VIDEO_EXTS, natural_key
from . import register
from .base import Adapter, Sequence, find_official_outputs, sanitize_name


def _is_image_folder(p: Path) -> bool:
    return p.is_dir() and any(c.suffix.lower() in IMAGE_EXTS for c in p.iterdir() if c.is_file())


def _count_images(p: Path) -> int:
    return sum(1 for c in p.iterdir() if c.is_file() and c.suffix.lower() in IMAGE_EXTS)


@register
class VideoAdapter(Adapter):
    type = "video"
    OPTIONS = {"fps": None}

    def discover(self) -> list[Sequence]:
        self._require_root()
        official = (self.root / "videos").is_dir() or (self.root / "images").is_dir()
        seqs: dict[str, Sequence] = {}
        raw_names: dict[str, str] = {}  # sequence name -> the file/folder name it was cleaned from
        fps = self.options.get("fps")

        def add(raw: str, seq: Sequence, replaces_same_raw: bool = False) -> None:
            """One sequence per cleaned name: two sources that clean to one name are an error, except
            ``images/<seq>/`` over ``videos/<seq>.mp4`` of the same raw name (the official layout)."""
            old = seqs.get(seq.name)
            if old is not None and not (replaces_same_raw and raw_names[seq.name] == raw):
                raise InputError(
                    f"dataset {self.name!r}: {old.frames} and {seq.frames} both become sequence {seq.name!r} "
                    "(names are cleaned to letters, digits and _ . + -); rename one of them"
                )
            seqs[seq.name], raw_names[seq.name] = seq, raw

        if official:
            vids = self.root / "videos"
            for v in sorted(vids.glob("*"), key=lambda p: natural_key(p.name)) if vids.is_dir() else []:
                if v.suffix.lower() in VIDEO_EXTS:
                    add(v.stem, Sequence(sanitize_name(v.stem), v, extra=self._official_extra(v.stem)))
            img_root = self.root / "images"
            for d in sorted(img_root.iterdir(), key=lambda p: natural_key(p.name)) if img_root.is_dir() else []:
                if _is_image_folder(d):
                    n = sanitize_name(d.name)
                    add(d.name, Sequence(n, d, fps=fps, n_frames=_count_images(d), extra=self._official_extra(d.name)), True)
        else:
            for p in sorted(self.root.iterdir(), key=lambda p: natural_key(p.name)):
                if p.is_file() and p.suffix.lower() in VIDEO_EXTS:
                    add(p.stem, Sequence(sanitize_name(p.stem), p))
                elif _is_image_folder(p):
                    add(p.name, Sequence(sanitize_name(p.name), p, fps=fps, n_frames=_count_images(p)))
        return list(seqs.values())

    def _official_extra(self, stem: str) -> dict:
        src, shots = find_official_outputs(self.root / "slahmr", stem)
        extra: dict = {}
        if src is not None:
            extra["tracks"] = src
            if src.format == "track_preds":
                extra["track_preds"] = src.path
        if shots is not None:
            extra["shot_idcs"] = shots
        return extra
