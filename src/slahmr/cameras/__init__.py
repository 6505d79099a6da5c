"""Relative cameras of a chunk: SfM with people masked (pycolmap), checks, fallbacks, imports.

``slahmr cameras`` / :func:`estimate_cameras` writes ``cameras.h5`` (schema ``cameras`` in
:mod:`slahmr.artifacts`). Modules: :mod:`.step` (I/O, chunks, methods, CLI), :mod:`.solve`
(the SfM decision flow), :mod:`.sfm` (pycolmap calls), :mod:`.rotations` (homography rotations,
rotation averaging), :mod:`.checks`, :mod:`.assemble` (models -> every frame), :mod:`.masks`,
:mod:`.imports` (DROID ``cameras.npz``, ground truth, EgoBody). See ``docs/cameras.md``.
"""

from .step import estimate_cameras, keyframes, select_chunk

__all__ = ["estimate_cameras", "keyframes", "select_chunk"]
