"""Relative cameras of a chunk: SfM with people masked (pycolmap), checks, fallbacks, imports.

``slahmr cameras`` / :func:`estimate_cameras` writes ``cameras.h5`` (schema ``cameras`` in
:mod:`slahmr.artifacts`). Modules: :mod:`.step` (I/O, chunks, methods, CLI), :mod:`.solve`
(the SfM decision flow), :mod:`.sfm` (pycolmap calls), :mod:`.rotations` (homography rotations,
rotation averaging), :mod:`.checks`, :mod:`.assemble` (models -> every frame), :mod:`.masks`,
:mod:`.imports` (DROID ``cameras.npz``, ground truth, EgoBody), :mod:`.ground` (the ground plane
and its reader for the fits). See ``docs/cameras.md``.

The names below are imported on first use: the fits read the ground through :mod:`.ground`
without loading the SfM step (OpenCV, the frame readers).
"""

import importlib

_LAZY = {"estimate_cameras": "step", "keyframes": "step", "select_chunk": "step"}

__all__ = sorted(_LAZY)


def __getattr__(name):
    if name in _LAZY:
        return getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
