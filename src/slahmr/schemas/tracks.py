"""The ``tracks`` artifact (``tracks.h5``): a tracker's people tracks on the frame grid."""

from ..artifacts import Attr, Field, Schema

TRACKS = Schema(
    step="tracks",
    version=2,
    doc="People tracks of one sequence with the tracker's camera-frame body parameters (SMPL "
    "convention), on the frame grid of frames.h5. Missing frames inside a track are interpolated "
    "(SO(3) slerp for rotations, linear otherwise) and flagged in `interpolated`.",
    dims={"B": "selected tracks", "T": "frames of the sequence (frames.h5 N)"},
    fields=(
        Field("track_ids", "str", ("B",), "the tracker's id of each track (e.g. '001')"),
        Field(
            "vis",
            "int8",
            ("B", "T"),
            "ternary visibility: -1 outside the track's interval, 0 inside but not detected (occluded), 1 detected",
        ),
        Field("boxes", "float32", ("B", "T", 4), "detection box x0, y0, x1, y1 (interpolated inside the interval, 0 outside)", unit="px"),
        Field("root_orient", "float32", ("B", "T", 3), "root orientation, axis-angle", unit="rad", frame="camera (OpenCV axes)"),
        Field("pose_body", "float32", ("B", "T", 21, 3), "body joint rotations 1..21 (SMPL order), axis-angle", unit="rad"),
        Field("betas", "float32", ("B", "T", 10), "the tracker's SMPL shape coefficients (informational; fits start from the mean shape)"),
        Field("cam_trans", "float32", ("B", "T", 3), "root translation (SMPL `transl`: pelvis at J0 + trans)", unit="m", frame="camera (OpenCV axes)"),
        Field("interpolated", "bool", ("B", "T"), "parameters filled by interpolation (inside the interval, not detected)"),
        Field("shot", "int32", ("T",), "shot index of each frame (0 when the source has no shots)"),
        Field("conf", "float32", ("B", "T"), "detection confidence (0 where not detected)", optional=True),
    ),
    attrs=(
        Attr("source_format", "str", "phalp_pkl | 4dhumans_pkl | track_preds_json | posetrack | ground_truth | synth | detect (the open front end, docs/frontend.md)"),
        Attr("source", "str", "path of the imported file or folder"),
        Attr("focal", "float", "focal length the camera-frame translations assume (official: 0.5 (W + H))", unit="px"),
        Attr("width", "int", "frame width the boxes refer to", unit="px"),
        Attr("height", "int", "frame height the boxes refer to", unit="px"),
        Attr("selection", "json", "track selection: rule, thresholds, ids kept and dropped (with reasons), per-chunk selections"),
        Attr("warnings", "json", "counted import warnings (e.g. skipped frames), list of strings"),
        Attr("has_params", "bool", "false when the source has no body parameters (PoseTrack ground-truth tracks): "
             "root_orient, pose_body, betas and cam_trans are then zero", optional=True),
        Attr("image_scale", "float", "frame pixels per tracker pixel (boxes were multiplied by it)", optional=True),
    ),
)
