"""Frame extraction: a video file or an image folder -> a folder of frames plus ``frames.h5``.

Modules: :mod:`.sources` (listing and decoding videos and image folders), :mod:`.select` (range
and resampling), :mod:`.step` (writing the frames and the artifact), :mod:`.cli` (``slahmr frames``).

The motion prior assumes a frame rate, so the true rate of the extracted sequence is data: it is
recorded in ``frames.h5`` (attribute ``fps``) together with the source timestamps of every frame.

* Videos (mp4/mov/avi/mkv/m4v/webm) are decoded with OpenCV. Rotation metadata is applied
  explicitly (clockwise degrees, as the container states them), not left to the backend.
* Image folders (jpg/jpeg/png) are read in natural sort order (``frame_2`` before ``frame_10``);
  they carry no timing, so their rate is the ``image_fps`` parameter.
* Resampling to a target ``fps`` picks, for every target time ``t0 + k/fps``, the source frame with
  the nearest timestamp (never upsampling). ``start``/``end`` select a range by 0-based source
  index or by time (``"2.5s"``); ``end`` is exclusive.
* ``max_side`` downscales (never upscales). Frames that need no change are hard-linked (or copied)
  unchanged; others are written as JPEG (or PNG).

Nothing is half-written: the frame folder and the artifact are each written atomically.
"""

from .select import parse_frame_index
from .sources import IMAGE_EXTS, VIDEO_EXTS, list_images, natural_key, regular_file
from .step import extract_frames, frame_paths

__all__ = ["IMAGE_EXTS", "VIDEO_EXTS", "extract_frames", "frame_paths", "list_images", "natural_key", "parse_frame_index",
           "regular_file"]
