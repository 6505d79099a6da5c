"""Every schema of slahmr, in one place.

* ``config.schema.yaml``: the pipeline configuration (read by :mod:`slahmr.config` and Snakemake);
* one module per step declaring its HDF5 artifact schema with :class:`~slahmr.artifacts.Field`,
  :class:`~slahmr.artifacts.Attr` and :class:`~slahmr.artifacts.Schema`: :mod:`.frames`,
  :mod:`.detections` (the open front end), :mod:`.tracks`, :mod:`.keypoints`, :mod:`.cameras`, :mod:`.evaluate`, :mod:`.mocap`,
  :mod:`.synth` (the generator's skeletons), :mod:`.fit` (stages 1-3) and :mod:`.stitch` (windows joined).

Importing this package registers the artifact schemas with :mod:`slahmr.artifacts` in the order of
:data:`ARTIFACTS` (the order of ``docs/artifacts.md``); :mod:`slahmr.artifacts` imports it on first
use. Read and write artifacts through :func:`slahmr.artifacts.read` / :func:`slahmr.artifacts.write`.
"""

from ..artifacts import register
from .cameras import CAMERA_STATUS, CAMERAS
from .detections import DETECTIONS
from .evaluate import EVALUATE
from .fit import STAGE1, STAGE2, STAGE3
from .frames import FRAMES
from .keypoints import KEYPOINTS
from .mocap import MOCAP
from .stitch import STITCH
from .synth import SYNTH_SKELETONS
from .tracks import TRACKS

ARTIFACTS = (FRAMES, DETECTIONS, TRACKS, KEYPOINTS, CAMERAS, EVALUATE, MOCAP, SYNTH_SKELETONS, STAGE1, STAGE2, STAGE3, STITCH)
for _schema in ARTIFACTS:
    register(_schema)

__all__ = ["ARTIFACTS", "CAMERAS", "CAMERA_STATUS", "DETECTIONS", "EVALUATE", "FRAMES", "KEYPOINTS", "MOCAP", "STAGE1", "STAGE2", "STAGE3", "STITCH",
           "SYNTH_SKELETONS", "TRACKS"]
