"""slahmr: people and camera trajectories in one world frame from monocular video.

A reimplementation of SLAHMR (Ye et al., CVPR 2023) as a staged, resumable pipeline.
Each pipeline step is a module with a plain function and a ``slahmr <step>`` command;
every step writes one HDF5 artifact whose schema lives in :mod:`slahmr.artifacts`.
"""

import logging

__version__ = "0.1.0"

logging.getLogger(__name__).addHandler(logging.NullHandler())


class SlahmrError(Exception):
    """Base class of the errors this package raises on purpose (bad input, bad config)."""


class InputError(SlahmrError):
    """An input file or folder is missing, unreadable or inconsistent."""


class ConfigError(SlahmrError):
    """The configuration does not validate against the schema."""


class ArtifactError(SlahmrError):
    """An artifact file does not match its schema (names the file, dataset and expectation)."""
