"""The ``detections`` artifact (``detections.h5``): every person the open front end found in every frame.

One row per detection (``D`` rows, sorted by frame), plus a per-frame label map of the people's
masks on a reduced grid. The cameras step reads the masks (people are not scene); the association
(:mod:`slahmr.frontend.associate`) turns the rows into tracks (docs/frontend.md).
"""

from ..artifacts import Attr, Field, Schema

DETECTIONS = Schema(
    step="detections",
    version=1,
    doc="People found in every frame by the open front end (BlazePose detector + landmarker, "
    "docs/frontend.md): one row per detection, sorted by frame; no identities across frames "
    "(`parent` links a person re-cropped from the previous frame). Masks are a per-frame label map "
    "on a grid of `mask_scale` grid pixels per frame pixel (its longer side `mask_side`, 320 by default).",
    dims={"D": "detections", "N": "frames of the sequence (frames.h5 N)", "h": "mask grid rows", "w": "mask grid columns"},
    fields=(
        Field("frame", "int64", ("D",), "index of the detection's frame into frames.h5 (non-decreasing)"),
        Field("source", "int8", ("D",), "how it was found: 0 detector on the whole frame, 1 detector on a tile, "
              "2 re-cropped from the previous frame's landmarks"),
        Field("parent", "int64", ("D",), "row of the previous frame's detection it was re-cropped from (-1: none)"),
        Field("det_score", "float32", ("D",), "detector score (0 for re-cropped people)"),
        Field("presence", "float32", ("D",), "landmarker pose presence"),
        Field("roi", "float32", ("D", 4), "landmarker ROI: centre x, y (px), side (px), angle (rad, clockwise on screen)"),
        Field("boxes", "float32", ("D", 4), "person box x0, y0, x1, y1 (extent of the 33 landmarks, 10 % margin per side, clipped to the frame)", unit="px"),
        Field("landmarks", "float32", ("D", 33, 5), "BlazePose landmarks: x, y (px), z (px scale, relative to the hips), "
              "visibility, presence"),
        Field("world", "float32", ("D", 33, 3), "metric landmarks, origin between the hips", unit="m", frame="camera axes (OpenCV)"),
        Field("keypoints", "float32", ("D", 17, 3), "COCO-17 x, y (px) and confidence (the landmark's visibility)", unit="px"),
        Field("cam_root", "float32", ("D", 3), "camera-frame position of the world landmarks' origin (mid-hip) at the "
              "focal `focal`, from the 2D landmarks and the body's metric size", unit="m", frame="camera (OpenCV axes)"),
        Field("reproj_px", "float32", ("D",), "visibility-weighted RMS residual of that placement", unit="px"),
        Field("masks", "int8", ("N", "h", "w"), "per-frame label map: which of the frame's detections covers the grid pixel "
              "(k: the frame's k-th row; -1: no person)"),
        Field("segmentation", "uint8", ("N", "h", "w"), "selfie segmentation of the whole frame, probability x 255", optional=True),
    ),
    attrs=(
        Attr("width", "int", "frame width", unit="px"),
        Attr("height", "int", "frame height", unit="px"),
        Attr("focal", "float", "focal length `cam_root` assumes (default 0.5 (W + H), as tracks.h5)", unit="px"),
        Attr("mask_scale", "float", "mask grid pixels per frame pixel"),
        Attr("detector_frames", "int", "frames on which the detector ran"),
        Attr("models", "json", "model kind -> {file, sha256-16}: the TFLite files used"),
        Attr("warnings", "json", "counted warnings, list of strings"),
    ),
)
