"""The adapter interface shared by every dataset type.

An adapter answers, for one configured dataset, only questions about the file system:

* :meth:`Adapter.sequences` / :meth:`Adapter.chunks`: what to process;
* :attr:`Sequence.frames`: the frame source (a video or an image folder);
* :meth:`Adapter.tracks_source` / :meth:`Adapter.keypoints_source`: where the tracker output and
  the 2D keypoints are (a :class:`DataSource`, or None when the dataset has none);
* :meth:`Adapter.intrinsics`: ground-truth intrinsics in *source* pixels, or None (the default
  camera, focal ``0.5 (W + H)`` at the image centre, applies);
* :meth:`Adapter.ground_truth`: a :class:`~slahmr.datasets.ground_truth.GroundTruth`, or None.

Adapters never run a step.
"""

from __future__ import annotations

import json
import logging
import re
from abc import ABC, abstractmethod
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from .. import ConfigError, InputError
from ..frames import IMAGE_EXTS

if TYPE_CHECKING:  # pragma: no cover
    from .ground_truth import GroundTruth

log = logging.getLogger(__name__)

SEQ_PATTERN = r"[A-Za-z0-9_.+-]+"
CHUNK_PATTERN = r"all|[0-9]+-[0-9]+|shot-[0-9]+"

TRACK_FORMATS = ("phalp_pkl", "track_preds", "posetrack")
KEYPOINT_FORMATS = ("vitpose_pkl", "track_preds_json", "openpose_json", "posetrack")


def sanitize_name(name: str) -> str:
    """A sequence name safe for paths and shell commands (other characters become ``_``)."""
    return re.sub(r"[^A-Za-z0-9_.+-]", "_", name)


def check_name(kind: str, name: str, where: str) -> str:
    """``name`` if it can be one folder of the work layout, else InputError.

    A sequence name becomes a folder (``work/<dataset>/<seq>/``; dataset names are checked by the
    configuration schema's pattern): it must match :data:`SEQ_PATTERN` (no ``/`` or other
    separators) and must not start with a dot, so never be ``.``/``..`` (``...mp4`` would be the
    sequence ``..`` and write into the dataset's parent folder).
    """
    if not re.fullmatch(SEQ_PATTERN, name) or name.startswith("."):
        raise InputError(
            f"{where}: {kind} name {name!r} cannot be a folder name (allowed: letters, digits and _ . + -, "
            "not starting with a dot); rename the source"
        )
    return name


@dataclass(frozen=True)
class Sequence:
    """One sequence of a dataset, as the workflow sees it."""

    name: str
    frames: Path  # a video file or an image folder
    fps: float | None = None  # rate of an image folder; None: the video's own rate
    n_frames: int | None = None  # known at discovery time for image folders
    extra: Mapping[str, Any] = field(default_factory=dict)  # adapter-specific paths (tracks, ground truth, ...)


@dataclass(frozen=True)
class DataSource:
    """Where a step's input lives: a file format name, the path, and the shot file if any.

    Track formats: ``phalp_pkl`` (a PHALP / 4D-Humans joblib pkl), ``track_preds`` (SLAHMR's exported
    ``track_preds/<seq>/`` folder), ``posetrack`` (a PoseTrack annotation JSON: ground-truth tracks).
    Keypoint formats: ``vitpose_pkl``, ``track_preds_json``, ``openpose_json``, ``posetrack``.
    """

    format: str
    path: Path
    shots: Path | None = None


@dataclass(frozen=True)
class Intrinsics:
    """Known intrinsics ``[fx, fy, cx, cy]`` in pixels of the *source* frames.

    ``values`` is (4,) for a constant camera or (N, 4) with one row per source frame (row ``i`` =
    source frame ``i``, the frames.h5 ``source_index``). ``origin`` says where they come from.
    """

    values: np.ndarray
    origin: str

    def for_frames(self, source_index: np.ndarray, scale: float = 1.0) -> np.ndarray:
        """(T, 4) intrinsics of the extracted frames with these source indices, scaled by ``scale``
        (frames.h5 ``scale``: extracted pixels per source pixel)."""
        v = np.asarray(self.values, dtype=np.float64)
        idx = np.asarray(source_index, dtype=np.int64)
        if v.ndim == 1:
            out = np.tile(v, (len(idx), 1))
        else:
            if idx.size and idx.max() >= len(v):
                raise InputError(
                    f"{self.origin}: intrinsics have {len(v)} rows but frame {int(idx.max())} of the source is used"
                )
            out = v[idx]
        return out * scale


def default_intrinsics(width: int, height: int) -> np.ndarray:
    """:func:`slahmr.geometry.default_intrinsics` (``[f, f, W/2, H/2]``, ``f = 0.5 (W + H)``), imported
    when called, so that importing :mod:`slahmr.datasets` (the pipeline plans with it) loads no torch."""
    from ..geometry import default_intrinsics as official_default  # lazy: geometry imports torch; the workflow plans with this package

    return official_default(width, height)


def fixed_chunks(n_frames: int, size: int = 100) -> list[tuple[int, int]]:
    """The official EgoBody/3DPW chunking: boundaries ``range(0, N, size)`` with the last one set to N.

    ``[(0, 100), (100, 200), ..., (k*100, N)]``: the last chunk absorbs the remainder (101..200
    frames). A sequence of ``N <= size`` frames yields **no** chunk (the official rule).
    """
    bounds = list(range(0, int(n_frames), size))
    if not bounds:
        return []
    bounds[-1] = int(n_frames)
    return list(zip(bounds[:-1], bounds[1:]))


def fixed_chunk_names(n_frames: int, size: int = 100, short_sequences: str = "skip") -> list[str]:
    """``["0-100", "100-250"]``: :func:`fixed_chunks` as chunk names; with ``short_sequences="whole"``
    a sequence too short for any chunk becomes one chunk ``0-N``."""
    if short_sequences not in ("skip", "whole"):
        raise ConfigError(f"option short_sequences must be 'skip' or 'whole', found {short_sequences!r}")
    ch = fixed_chunks(n_frames, size)
    if not ch and short_sequences == "whole" and n_frames > 0:
        ch = [(0, int(n_frames))]
    return [f"{s}-{e}" for s, e in ch]


def window_chunks(n_frames: int, size: int, overlap: int) -> list[tuple[int, int]]:
    """Overlapping windows of a long sequence: ``[k (size - overlap), k (size - overlap) + size)``,
    the last one shifted back to end at ``n_frames`` (so every window has ``size`` frames and
    consecutive windows share at least ``overlap``). A sequence of ``n_frames <= size`` is one
    window ``(0, n_frames)``.

    >>> window_chunks(1000, 300, 50)
    [(0, 300), (250, 550), (500, 800), (700, 1000)]
    """
    n, size, overlap = int(n_frames), int(size), int(overlap)
    if not 0 < overlap < size:
        raise ConfigError(f"windows: overlap must be at least 1 and less than size, found size {size}, overlap {overlap}")
    if n <= size:
        return [(0, n)]
    step = size - overlap
    starts = list(range(0, n - size, step)) + [n - size]
    return [(s, s + size) for s in starts]


def window_chunk_names(n_frames: int, size: int, overlap: int) -> list[str]:
    """``["0-300", "250-550", ...]``: :func:`window_chunks` as chunk names; ``["all"]`` for a
    sequence that fits one window."""
    if int(n_frames) <= int(size):
        return ["all"]
    return [f"{s}-{e}" for s, e in window_chunks(n_frames, size, overlap)]


def read_shot_idcs(path: Path) -> dict[str, int]:
    """A ``shot_idcs`` JSON: ``{frame file name: shot index}``. Raises InputError on bad content."""
    try:
        data = json.loads(Path(path).read_text())
    except FileNotFoundError:
        raise InputError(f"{path}: shot file not found") from None
    except json.JSONDecodeError as e:
        raise InputError(f"{path}: not valid JSON: {e}") from None
    if not isinstance(data, dict) or not data:
        raise InputError(f"{path}: expected a non-empty object {{frame file name: shot index}}")
    out = {}
    for k, v in data.items():
        if isinstance(v, bool) or not isinstance(v, (int, float)) or v != int(v) or v < 0:
            raise InputError(f"{path}: frame {k!r}: shot index must be a non-negative integer, found {v!r}")
        out[str(k)] = int(v)
    return out


def shot_chunk_names(path: Path) -> list[str]:
    """``["shot-0", "shot-1", ...]``: the distinct shot indices of a shot file, in order."""
    return [f"shot-{k}" for k in sorted(set(read_shot_idcs(path).values()))]


class Adapter(ABC):
    """Lists a dataset's sequences and chunks; subclasses implement :meth:`discover`.

    ``options`` (the dataset's ``options`` in the config) are checked against :attr:`OPTIONS`
    (name -> default); an unknown option is a ConfigError.
    """

    type: ClassVar[str]
    OPTIONS: ClassVar[dict[str, Any]] = {}

    def __init__(self, spec: Mapping[str, Any]):
        self.spec = dict(spec)
        self.name: str = spec["name"]
        root = spec.get("root")
        if root is None:
            raise ConfigError(f"dataset {self.name!r}: 'root' is required for type {self.type!r}")
        self.root = Path(root)
        given = dict(spec.get("options") or {})
        unknown = sorted(set(given) - set(self.OPTIONS))
        if unknown:
            raise ConfigError(
                f"dataset {self.name!r} (type {self.type}): unknown options {unknown}; "
                f"known: {sorted(self.OPTIONS)} (see docs/datasets.md)"
            )
        self.options: dict[str, Any] = {**self.OPTIONS, **given}
        self._seqs: dict[str, Sequence] | None = None

    @abstractmethod
    def discover(self) -> list[Sequence]:
        """All sequences found under the root."""

    def sequences(self) -> list[Sequence]:
        if self._seqs is None:
            seqs = self.discover()
            for s in seqs:
                check_name("sequence", s.name, f"dataset {self.name!r}: {s.frames}")
            if not seqs:
                raise self._no_sequences()
            wanted = self.spec.get("sequences")
            if wanted:
                by_name = {s.name: s for s in seqs}
                missing = [w for w in wanted if w not in by_name]
                if missing:
                    raise InputError(f"dataset {self.name!r}: sequences {missing} not found under {self.root}")
                seqs = [by_name[w] for w in wanted]
            names = [s.name for s in seqs]
            dup = {n for n in names if names.count(n) > 1}
            if dup:
                raise InputError(f"dataset {self.name!r}: several sources map to the sequence names {sorted(dup)}")
            self._seqs = {s.name: s for s in seqs}
        return list(self._seqs.values())

    def sequence(self, name: str) -> Sequence:
        self.sequences()
        try:
            return self._seqs[name]  # type: ignore[index]
        except KeyError:
            raise InputError(f"dataset {self.name!r}: no sequence {name!r}") from None

    def chunks(self, seq: Sequence) -> list[str]:
        """Evaluation units of a sequence: ``shot-k`` per shot when a shot file is known, else ``["all"]``."""
        src = self.tracks_source(seq)
        if src is not None and src.shots is not None:
            return shot_chunk_names(src.shots)
        return ["all"]

    # ---- inputs of the later steps (defaults: read from Sequence.extra) ----------------------

    def tracks_source(self, seq: Sequence) -> DataSource | None:
        """The tracker output of a sequence, or None when the dataset has none for it."""
        src = seq.extra.get("tracks")
        return src if isinstance(src, DataSource) else None

    def keypoints_source(self, seq: Sequence) -> DataSource | None:
        """Where the 2D keypoints of a sequence come from by default, or None (a detector is needed)."""
        src = seq.extra.get("keypoints")
        if isinstance(src, DataSource):
            return src
        t = self.tracks_source(seq)
        if t is None:
            return None
        fmt = {"phalp_pkl": "vitpose_pkl", "track_preds": "track_preds_json", "posetrack": "posetrack"}[t.format]
        return DataSource(fmt, t.path, t.shots)

    def intrinsics(self, seq: Sequence) -> Intrinsics | None:
        """Known intrinsics in source pixels, or None for the default camera."""
        return None

    def has_ground_truth(self, seq: Sequence) -> bool:
        """Whether the sequence can be evaluated (cheap: asked when the workflow is built)."""
        files = self.ground_truth_files(seq)
        return bool(files) if files else self.ground_truth(seq) is not None

    def ground_truth_files(self, seq: Sequence) -> list[Path]:
        """The files the ground truth is read from, when the adapter can list them (else [])."""
        return []

    def ground_truth(self, seq: Sequence) -> GroundTruth | None:
        """Ground truth for evaluation, or None when the dataset has none."""
        return None

    def _require_root(self) -> None:
        if self.root.is_file():
            raise InputError(f"dataset {self.name!r}: root {self.root} is a file, not a folder; set root to the folder that holds the dataset")
        if not self.root.is_dir():
            raise InputError(f"dataset {self.name!r}: root folder {self.root} not found")

    def _no_sequences(self) -> InputError:
        """The error for a dataset without any sequence, saying what the root holds instead."""
        root = self.root
        files = [c for c in root.iterdir()] if root.is_dir() else []
        if not files:
            what = "the folder is empty"
        elif any(c.is_file() and c.suffix.lower() in IMAGE_EXTS for c in files):
            what = ("it holds images itself, so it is one sequence's image folder: set root to its parent folder "
                    "(one sub-folder per sequence)")
        else:
            what = f"it holds {', '.join(sorted(c.name for c in files)[:5])}{' ...' if len(files) > 5 else ''}"
        return InputError(f"dataset {self.name!r} (type {self.type}): no sequence found under {root}: {what} (layouts: docs/datasets.md)")


def find_official_outputs(base: Path, seq: str, splits: tuple[str, ...] = ("",)) -> tuple[DataSource | None, Path | None]:
    """Tracker outputs of the official preprocessing under ``base`` (a ``{root}/slahmr`` folder).

    Looks, for each split prefix (``""`` or e.g. ``"val"``, since the official launch scripts write
    under ``slahmr/{split}/`` for every dataset), for ``track_preds/<seq>/`` (preferred: it is what
    the official optimiser reads) and then the raw pkl at ``phalp_out/<seq>/<seq>.pkl``,
    ``phalp_out/results/<seq>.pkl`` or ``phalp_out/results/demo_<seq>.pkl``. Returns the source
    and the ``shot_idcs/<seq>.json`` file (or None for either).
    """
    for split in splits:
        b = base / split if split else base
        shots = b / "shot_idcs" / f"{seq}.json"
        shots_p = shots if shots.is_file() else None
        tp = b / "track_preds" / seq
        if tp.is_dir():
            return DataSource("track_preds", tp, shots_p), shots_p
        for pkl in (b / "phalp_out" / seq / f"{seq}.pkl", b / "phalp_out" / "results" / f"{seq}.pkl",
                    b / "phalp_out" / "results" / f"demo_{seq}.pkl"):
            if pkl.is_file():
                return DataSource("phalp_pkl", pkl, shots_p), shots_p
        if shots_p is not None:
            return None, shots_p
    return None, None
