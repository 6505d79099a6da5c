"""Reading and writing ``detections.h5`` (its schema: :data:`slahmr.schemas.DETECTIONS`).

The reader adds the check the schema cannot state: rows sorted by frame, frame indices inside the
sequence.
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np

from .. import artifacts

STEP = "detections"


def write_detections(path: str | os.PathLike, data: dict[str, Any], attrs: dict[str, Any], *, params: dict[str, Any],
                     inputs: dict[str, Any]):
    """Validate and write ``detections.h5`` atomically (:func:`slahmr.artifacts.write`)."""
    return artifacts.write(path, STEP, data, attrs, params=params, inputs=inputs)


def read_detections(path: str | os.PathLike) -> artifacts.Artifact:
    """Open and validate ``detections.h5``; ArtifactError naming the file and dataset otherwise."""
    art = artifacts.read(path, STEP)
    f = art["frame"]
    if f.size and ((np.diff(f) < 0).any() or f.min() < 0 or f.max() >= art["masks"].shape[0]):
        from .. import ArtifactError

        raise ArtifactError(f"{path}: dataset 'frame' must be non-decreasing frame indices in [0, {art['masks'].shape[0]})")
    return art


def frame_rows(frame: np.ndarray, n_frames: int) -> list[np.ndarray]:
    """Rows of each frame (N lists) from the sorted ``frame`` column (D,)."""
    edges = np.searchsorted(frame, np.arange(n_frames + 1))
    return [np.arange(edges[t], edges[t + 1]) for t in range(n_frames)]
