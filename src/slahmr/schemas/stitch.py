"""The ``stitch`` artifact (``stitch.h5``): a windowed sequence's last-stage results joined into one world."""

from dataclasses import replace

from ..artifacts import Attr, Field, Schema, schema_attr
from .fit import STAGE2

_WORLD = "world = the anchor's world (the first window with people: its first camera, OpenCV axes: y down), metric (alpha-scaled)"



def _fit(name: str, **changes) -> Field:
    """A stage artifact's field (same dtype and shape, one declaration), its description adapted."""
    return replace(STAGE2.field(name), **changes)


STITCH = Schema(
    step="stitch",
    version=2,
    doc="The windows of a long sequence (chunks of the `windows` setting, docs/long_videos.md) joined into one "
    "sequence-level result: every window's last-stage world mapped into the anchor's (the first window with people) by a similarity "
    "estimated on the frames it shares with the previous window (the people's joints or the cameras' centres, "
    "attribute `align`; cameras: the rotation from the shared frames' camera orientations, scale and translation from their centres), then the overlaps cross-faded (translations linearly, rotations by slerp). One world, one "
    "scale (the anchor's metric world; `window_scale` says how much each window had to be scaled into it; a window "
    "without people, fitted at alpha 1 in its SfM units, takes its whole scale from its neighbours through the shared cameras: "
    "`window_people` 0, `window_scale_from` neighbour) and one floor (the anchor's; `floor_offset_m` / `floor_angle_deg` say how far each window's floor, mapped, "
    "lies from it). The body datasets have the names of the stage artifacts, on the whole sequence; `joints` in an "
    "overlap are the blend of the windows' joints (not recomputed from the blended parameters).",
    dims={"B": "tracks (union over the windows, in order of first appearance)", "T": "frames of the sequence (frames.h5)",
          "K": "windows", "S": "shape coefficients", "F": "floor planes (1)"},
    fields=(
        Field("track_ids", "str", ("B",), "track ids (tracks.h5's ids: the same track in every window)"),
        Field("frame_index", "int64", ("T",), "index of each frame into frames.h5 (0 .. T-1)"),
        _fit("vis", doc="ternary visibility (-1 outside every window's track interval, 0 occluded, 1 detected in some window)"),
        Field("track_mask", "bool", ("B", "T"), "frames where the track has a result (vis >= 0)"),
        _fit("root_orient", frame=_WORLD),
        _fit("trans", doc="root translation (pelvis at J0 + trans, J0 of `shape`)", unit="m", frame=_WORLD),
        _fit("pose_body"),
        _fit("shape", shape=("B", "S"), doc="per-person shape: the one of the first window that fitted the track"),
        _fit("stature", doc="stature of that shape"),
        _fit("alpha", doc="the anchor's camera scale (cam_t below is already in the metric world; informative)"),
        _fit("joints", unit="m", frame=_WORLD),
        _fit("cam_R"),
        _fit("cam_t", doc="world-to-camera translation (metric)"),
        _fit("intrins"),
        Field("floor_planes", "float32", ("F", 3), "the sequence's floor (F = 1): the anchor's first floor plane as the official "
              "3-vector n d (plane n.x = d, n_y <= 0), the name and form of stage 3's; absent when the stitched stage has no floor",
              unit="m", frame=_WORLD, optional=True),
        Field("window_start", "int64", ("K",), "first frame of each window (frames.h5)"),
        Field("window_end", "int64", ("K",), "end of each window (exclusive)"),
        Field("window_alpha", "float64", ("K",), "each window's fitted camera scale alpha (in its own SfM units; NaN: a window without people)", allow_nan=True),
        Field("window_people", "int64", ("K",), "tracks each window fitted (0: no track long enough; the window is carried by its cameras alone)"),
        Field("window_scale_from", "str", ("K",), "where each window's metric scale comes from: people (its own alpha, then aligned), "
              "neighbour (no people: the whole scale from the similarity to its neighbour on the shared cameras) or none (no people and "
              "the shared cameras do not move: unknown, the neighbour's kept; flagged)"),
        Field("window_scale", "float64", ("K",), "scale s of the similarity x = s R x_k + t applied to window k (1 for the anchor)"),
        Field("window_rotation", "float64", ("K", 3, 3), "rotation R of that similarity"),
        Field("window_translation", "float64", ("K", 3), "translation t of that similarity", unit="m"),
        Field("window_scale_joints", "float64", ("K",), "the scale the joints alone give for window k against window k-1 (NaN: too few shared joints)", allow_nan=True),
        Field("window_scale_cameras", "float64", ("K",), "the scale the camera centres give for window k against window k-1 (the joints' when the centres spread less than 1 cm)", allow_nan=True),
        Field("align_rms_m", "float64", ("K",), "RMS distance of the shared detected joints of windows k and k-1 after the applied alignment (NaN: none shared; 0 for the first)", unit="m", allow_nan=True),
        Field("camera_rms_m", "float64", ("K",), "RMS distance of the shared frames' camera centres of windows k and k-1 after the applied alignment", unit="m", allow_nan=True),
        Field("floor_offset_m", "float64", ("K",), "window k's first floor, mapped into the sequence's world, minus the sequence floor's offset along its normal (NaN: no floor)", unit="m", allow_nan=True),
        Field("floor_angle_deg", "float64", ("K",), "angle between window k's mapped floor normal and the sequence floor's (NaN: no floor)", unit="deg", allow_nan=True),
    ),
    attrs=(
        Attr("stage", "str", "the stage artifact that was stitched (stage3, or the last stage fitted)"),
        Attr("windows", "json", "the window chunk names, in order"),
        Attr("anchor", "str", "the window whose world is the sequence's: the first one with people"),
        Attr("align", "str", "joints or cameras: what the similarities were estimated on"),
        Attr("scale_spread", "float", "max(window_scale) / min(window_scale) - 1 over the windows with people: how much the windows disagree on scale (a window without people has no scale of its own)"),
        Attr("alpha_spread", "float", "max(window_alpha) / min(window_alpha) - 1 over the windows with people (SfM units differ per window: informative)"),
        Attr("floor_offset_spread_m", "float", "largest |floor_offset_m| (NaN without floors)", unit="m"),
        *(schema_attr(STAGE2, k) for k in ("body_backend", "fps", "width", "height")),  # the windows' (all alike)
        Attr("flags", "json", "notable events: the windows' flags (prefixed by the window), e.g. '250-550: fallback_to_stage2', '500-800: no_people: ...', and the stitch's own ('700-1000: scale unknown: ...')"),
    ),
)
