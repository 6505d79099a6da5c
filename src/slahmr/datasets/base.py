"""The adapter interface shared by every dataset type."""

from __future__ import annotations

import re
from abc import ABC, abstractmethod
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

from .. import ConfigError, InputError

SEQ_PATTERN = r"[A-Za-z0-9_.+-]+"
CHUNK_PATTERN = r"all|[0-9]+-[0-9]+|shot-[0-9]+"


def sanitize_name(name: str) -> str:
    """A sequence name safe for paths and shell commands (other characters become ``_``)."""
    return re.sub(r"[^A-Za-z0-9_.+-]", "_", name)


@dataclass(frozen=True)
class Sequence:
    """One sequence of a dataset, as the workflow sees it."""

    name: str
    frames: Path  # a video file or an image folder
    fps: float | None = None  # rate of an image folder; None: the video's own rate
    n_frames: int | None = None  # known at discovery time for image folders
    extra: Mapping[str, Any] = field(default_factory=dict)  # adapter-specific paths (tracks, ground truth, ...)


class Adapter(ABC):
    """Lists a dataset's sequences and chunks; subclasses implement :meth:`discover`."""

    type: ClassVar[str]

    def __init__(self, spec: Mapping[str, Any]):
        self.spec = dict(spec)
        self.name: str = spec["name"]
        root = spec.get("root")
        if root is None:
            raise ConfigError(f"dataset {self.name!r}: 'root' is required for type {self.type!r}")
        self.root = Path(root)
        self.options: dict[str, Any] = dict(spec.get("options") or {})
        self._seqs: dict[str, Sequence] | None = None

    @abstractmethod
    def discover(self) -> list[Sequence]:
        """All sequences found under the root."""

    def sequences(self) -> list[Sequence]:
        if self._seqs is None:
            seqs = self.discover()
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
        """Evaluation units of a sequence: ``["all"]`` unless the dataset protocol chunks it."""
        return ["all"]

    def _require_root(self) -> None:
        if not self.root.is_dir():
            raise InputError(f"dataset {self.name!r}: root folder {self.root} not found")
