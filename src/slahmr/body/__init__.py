"""Body models behind one interface (:class:`~slahmr.body.base.BodyModel`).

Backends: ``anny`` (default, open: Apache-2.0 code, CC0 assets, from PyPI) and ``smplh``
(exact SMPL-H / SMPL from user-supplied model files; never downloaded).
"""

from .base import BodyModel, BodyOutput, as_pose21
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
]
