"""The clip store: one HDF5 file (schema ``mocap``) of retargeted clips, with an index table."""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .. import ArtifactError, artifacts
from .retarget import KIND_NAMES, Retargeted

STEP = "mocap"
INDEX_FIELDS = (
    "name", "source", "source_set", "licence", "content", "style", "fps", "source_fps", "frames",
    "dropped_first_frame", "floor_shift", "mean_err_mm", "max_err_mm", "spine_err_mm",
)  # fmt: skip
CLIP_FIELDS = ("root_orient", "pose_body", "trans", "shape", "joints", "source_joints", "joint_kind", "err_mm", "contacts")


@dataclass
class ClipRecord:
    """One retargeted clip with the metadata the store keeps."""

    name: str
    source: str
    source_set: str
    licence: str
    attribution: str
    result: Retargeted
    content: str = ""
    style: str = ""
    source_fps: float = 0.0
    dropped_first_frame: bool = False
    seconds: float = 0.0  # time the import of this clip took
    extra: dict[str, Any] = field(default_factory=dict)


def clip_arrays(r: Retargeted) -> dict[str, np.ndarray]:
    """The per-clip datasets of a retargeted clip (free joints' targets and errors are NaN)."""
    free = r.kinds == 0
    src = r.targets.astype(np.float32)
    src[:, free] = np.nan
    err = r.err_mm.astype(np.float32)
    err[:, free] = np.nan
    return {
        "root_orient": r.root_orient,
        "pose_body": r.pose_body,
        "trans": r.trans,
        "shape": r.shape,
        "joints": r.joints,
        "source_joints": src,
        "joint_kind": r.kinds.astype(np.int8),
        "err_mm": err,
        "contacts": r.contacts,
    }


def write_store(
    path: str | os.PathLike,
    records: Sequence[ClipRecord],
    *,
    body_model: str,
    fps: float,
    body: Mapping[str, Any] | None = None,
    params: Mapping[str, Any] | None = None,
    inputs: Mapping[str, str | os.PathLike] | None = None,
) -> Path:
    """Write the clip store atomically (validated against the ``mocap`` schema)."""
    names = [r.name for r in records]
    if len(set(names)) != len(names):
        dup = sorted({n for n in names if names.count(n) > 1})
        raise ArtifactError(f"{path}: clip names used twice: {dup}")
    data: dict[str, Any] = {}
    for rec in records:
        for k, v in clip_arrays(rec.result).items():
            data[f"clips/{rec.name}/{k}"] = v
    rows = {
        "name": names,
        "source": [r.source for r in records],
        "source_set": [r.source_set for r in records],
        "licence": [r.licence for r in records],
        "content": [r.content for r in records],
        "style": [r.style for r in records],
        "fps": [r.result.fps for r in records],
        "source_fps": [r.source_fps for r in records],
        "frames": [len(r.result.trans) for r in records],
        "dropped_first_frame": [r.dropped_first_frame for r in records],
        "floor_shift": [r.result.floor_shift for r in records],
        "mean_err_mm": [r.result.stats["mean_err_mm"] for r in records],
        "max_err_mm": [r.result.stats["max_err_mm"] for r in records],
        "spine_err_mm": [r.result.stats["spine_err_mm"] for r in records],
    }
    for k in INDEX_FIELDS:
        data[f"index/{k}"] = np.asarray(rows[k]) if k not in ("name", "source", "source_set", "licence", "content", "style") else rows[k]
    sets: dict[str, dict[str, Any]] = {}
    for r in records:
        s = sets.setdefault(r.source_set, {"licence": r.licence, "attribution": r.attribution, "clips": 0})
        s["clips"] += 1
    attrs = {
        "fps": float(fps),
        "body_model": body_model,
        "body": dict(body) if body is not None else None,
        "licence": "; ".join(f"{k}: {v['licence']}" for k, v in sets.items()),
        "attribution": "\n".join(v["attribution"] for v in sets.values() if v["attribution"]),
        "source_sets": sets,
        "joint_kind_names": {str(k): v for k, v in KIND_NAMES.items()},
    }
    return artifacts.write(path, STEP, data, attrs, params=params, inputs=inputs)


@dataclass
class ClipStore:
    """A read clip store: ``store.clip(name)`` -> arrays; ``store.index`` -> the index table."""

    artifact: artifacts.Artifact

    @property
    def names(self) -> list[str]:
        return list(self.artifact["index/name"])

    @property
    def index(self) -> dict[str, np.ndarray]:
        return self.artifact.group("index")

    @property
    def attrs(self) -> dict[str, Any]:
        return self.artifact.attrs

    def row(self, name: str) -> dict[str, Any]:
        i = self._pos(name)
        return {k: (v[i].item() if hasattr(v[i], "item") else v[i]) for k, v in self.index.items()}

    def clip(self, name: str) -> dict[str, np.ndarray]:
        self._pos(name)
        return self.artifact.group(f"clips/{name}")

    def _pos(self, name: str) -> int:
        try:
            return self.names.index(name)
        except ValueError:
            near = ", ".join(self.names[:10])
            raise ArtifactError(f"{self.artifact.path}: no clip {name!r} in this store (clips: {near}{'...' if len(self.names) > 10 else ''})") from None


def read_store(path: str | os.PathLike) -> ClipStore:
    """Open and validate a clip store; checks that the index and the clip groups agree."""
    art = artifacts.read(path, STEP)
    names = list(art["index/name"])
    groups = {k.split("/")[1] for k in art if k.startswith("clips/")}
    if set(names) != groups:
        raise ArtifactError(f"{path}: index/name and clips/ disagree: {sorted(set(names) ^ groups)[:5]}")
    for i, n in enumerate(names):
        T = len(art[f"clips/{n}/trans"])
        if T != int(art["index/frames"][i]):
            raise ArtifactError(f"{path}: clip {n!r} has {T} frames, index/frames says {int(art['index/frames'][i])}")
    return ClipStore(art)
