"""Readers of third-party tracker and keypoint files (PHALP / 4D-Humans pkl, SLAHMR's
``track_preds`` JSON, OpenPose JSON, PoseTrack annotations), and the frame-name matching that puts
their detections on the frames.h5 grid.

Every reader returns :class:`Detections` in the *tracker's* pixels; the ``tracks`` and ``keypoints``
steps rescale them to the extracted frames, interpolate and select.
"""

from .common import Detections, FrameMatcher, ImportLog

__all__ = ["Detections", "FrameMatcher", "ImportLog"]
