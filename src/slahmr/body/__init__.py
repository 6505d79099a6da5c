"""Body models behind one interface (:class:`~slahmr.body.base.BodyModel`).

Backends: ``anny`` (default, open: Apache-2.0 code, CC0 assets, from PyPI; :mod:`.anny_body`) and
``smplh`` / ``smpl`` (exact SMPL-H / SMPL from user-supplied model files, never downloaded;
:mod:`.smpl_body`). :func:`load_body_model` builds the one a config's ``body:`` section names.
Conventions and the anny joint mapping: ``docs/body_models.md``.
"""

from .base import BodyModel, BodyOutput, as_pose21, keypoint_layout, local_rotmats
from .factory import body_params, load_body_model
from .skeleton import (
    COCO17,
    COCO17_TO_OPENPOSE25,
    EVAL14_FROM_SMPL22,
    OPENPOSE25,
    SMPL_JOINTS,
    SMPL_PARENTS,
)

__all__ = [
    "COCO17",
    "COCO17_TO_OPENPOSE25",
    "EVAL14_FROM_SMPL22",
    "OPENPOSE25",
    "SMPL_JOINTS",
    "SMPL_PARENTS",
    "BodyModel",
    "BodyOutput",
    "as_pose21",
    "body_params",
    "keypoint_layout",
    "load_body_model",
    "local_rotmats",
]
