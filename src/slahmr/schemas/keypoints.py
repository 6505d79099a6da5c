"""The ``keypoints`` artifact (``keypoints.h5``): 2D keypoints per track and frame."""

from ..artifacts import Attr, Field, Schema

KEYPOINTS = Schema(
    step="keypoints",
    version=1,
    doc="COCO-17 2D keypoints per track and frame, in the track order of tracks.h5. A confidence "
    "below `conf_threshold` is stored as 0 (the point is ignored downstream); missing points are (0, 0, 0).",
    dims={"B": "tracks (same order as tracks.h5)", "T": "frames of the sequence"},
    fields=(
        Field("track_ids", "str", ("B",), "track ids, identical to tracks.h5 `track_ids`"),
        Field("keypoints", "float32", ("B", "T", 17, 3), "x, y (pixels of the extracted frames) and confidence in [0, 1]", unit="px"),
    ),
    attrs=(
        Attr("source_format", "str", "vitpose_pkl | track_preds_json | openpose_json | posetrack | onnx (the detector; files of slahmr <= 0.1.0 say rtmlib) | synth | detect (the open front end)"),
        Attr("source", "str", "path of the imported file(s), or the detector model"),
        Attr("conf_threshold", "float", "confidences below this were set to 0"),
        Attr("warnings", "json", "counted import warnings, list of strings"),
    ),
)
