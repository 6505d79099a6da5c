"""The fit artifacts (``stage1.h5``, ``stage2.h5``, ``stage3.h5``): shared datasets and attributes, then one schema per stage."""

from ..artifacts import Attr, Field, Schema

_WORLD = "world = the chunk's first camera (OpenCV axes: y down)"
_FIT_FIELDS = (
    Field("track_ids", "str", ("B",), "track ids (the fitted subset of tracks.h5, in its order)"),
    Field("frame_index", "int64", ("T",), "index of each chunk frame into frames.h5"),
    Field("vis", "int8", ("B", "T"), "ternary visibility inside the chunk (-1 outside the track interval, 0 occluded, 1 detected)"),
    Field("root_orient", "float32", ("B", "T", 3), "root orientation, axis-angle", unit="rad", frame=_WORLD),
    Field("trans", "float32", ("B", "T", 3), "root translation (pelvis at J0 + trans)", unit="m (alpha-scaled world)", frame=_WORLD),
    Field("pose_body", "float32", ("B", "T", 21, 3), "body joint rotations 1..21, axis-angle", unit="rad"),
    Field("pose_latent", "float32", ("B", "T", None), "the pose prior's variable (VPoser latent, or the pose feature of the open prior)"),
    Field("shape", "float32", ("B", None), "per-person shape of the body backend"),
    Field("stature", "float32", ("B",), "stature of each fitted body: the extent of its rest mesh along the model's up axis (NaN for a backend without a mesh)", unit="m", allow_nan=True),
    Field("alpha", "float64", (), "camera scale: world-to-camera is x_c = R x_w + alpha t (t of cameras.h5)"),
    Field("joints", "float32", ("B", "T", 22, 3), "the 22 SMPL joints", unit="m (alpha-scaled world)", frame=_WORLD),
    Field("cam_R", "float32", ("T", 3, 3), "world-to-camera rotation", frame="world -> camera"),
    Field("cam_t", "float32", ("T", 3), "world-to-camera translation, already multiplied by alpha", unit="m", frame="world -> camera"),
    Field("intrins", "float32", ("T", 4), "fx, fy, cx, cy", unit="px"),
    Field("losses/*", "float64", (None,), "weighted loss term after each L-BFGS step (index 0: before the first); `total` is their sum"),
)
_FIT_ATTRS = (
    Attr("stage", "int", "1 (root fit), 2 (smooth fit) or 3 (motion prior)"),
    Attr("steps", "int", "L-BFGS steps run"),
    Attr("evaluations", "int", "loss evaluations"),
    Attr("wall_time_s", "float", "time spent optimising", unit="s", volatile=True),
    Attr("diverged", "bool", "a non-finite loss or parameter appeared; the last good state was kept"),
    Attr("diverged_step", "int", "step at which it diverged (-1: never)"),
    Attr("converged", "bool", "stopped early because the loss stopped changing"),
    Attr("opt_scale", "bool", "whether alpha was optimised"),
    Attr("body_backend", "str", "body model backend (anny, smplh, smpl)"),
    Attr("pose_prior", "str", "pose prior (vposer, gmm)"),
    Attr("fps", "float", "frame rate of the sequence", unit="1/s"),
    Attr("width", "int", "frame width", unit="px"),
    Attr("height", "int", "frame height", unit="px"),
    Attr("dropped_tracks", "json", "track id -> reason, for tracks of tracks.h5 not fitted in this chunk"),
    Attr("flags", "json", "list of notable events (e.g. 'diverged', 'fallback_to_stage2')"),
    Attr(
        "ground",
        "json",
        "the scene's ground and this stage's use of it (docs/optimisation.md, 'The ground and the scale'): status "
        "(found, oracle or none), reason (why none or unused), normal and offset of the plane n.X = d (SfM units), applies "
        "(the stage's objective uses a ground), used, closed_form (stage 2: alpha, frames, stance, per_track, spread of "
        "the closed-form scale), alpha_input and alpha_start (stage 2: the input's alpha and the one it started at)",
    ),
)

STAGE1 = Schema(
    step="stage1",
    version=2,
    doc="Stage 1 (root fit): world initialisation of every track, then root orientation and translation fitted "
    "to the 2D keypoints. Also holds the two baselines of the ablation: the tracker's camera-frame output "
    "('PHALP+', identity cameras) and its placement in the world at alpha = 1 ('PHALP+ w/ SfM').",
    dims={"B": "tracks", "T": "frames of the chunk"},
    fields=_FIT_FIELDS
    + (
        Field("baseline/phalp_joints", "float32", ("B", "T", 22, 3), "tracker joints in the camera frame of each frame", unit="m", frame="camera"),
        Field("baseline/init_joints", "float32", ("B", "T", 22, 3), "world initialisation at alpha = 1", unit="m", frame=_WORLD),
        Field("baseline/init_root_orient", "float32", ("B", "T", 3), "world initialisation: root orientation", unit="rad", frame=_WORLD),
        Field("baseline/init_trans", "float32", ("B", "T", 3), "world initialisation: translation", unit="m", frame=_WORLD),
        Field("baseline/init_pose_body", "float32", ("B", "T", 21, 3), "world initialisation: body pose", unit="rad"),
    ),
    attrs=_FIT_ATTRS,
)
STAGE2 = Schema(
    step="stage2",
    version=2,
    doc="Stage 2 (smooth fit): adds body pose, shape and the camera scale alpha, with pose and shape priors "
    "and joint smoothness.",
    dims={"B": "tracks", "T": "frames of the chunk"},
    fields=_FIT_FIELDS,
    attrs=_FIT_ATTRS,
)

STAGE3 = Schema(
    step="stage3",
    version=3,
    doc="Stage 3 (motion prior): every track rolled out by the HuMoR motion prior from an optimised first state "
    "and transition latents (or, by default, per-frame states tied by the decoder), with floor(s), contacts and the "
    "camera scale (docs/optimisation.md). The world-frame "
    "result has the datasets of stages 1-2, so downstream code treats all stages alike. When stage 3 fails "
    "(`fallback`), the result datasets hold stage 2's, and `contacts` the prior's contacts along it.",
    dims={"B": "tracks", "T": "frames of the chunk", "F": "floor planes", "K": "outer L-BFGS steps + 1"},
    fields=_FIT_FIELDS
    + (
        Field("contacts", "float32", ("B", "T", 22), "contact probability of each SMPL joint (HuMoR's 9 contact joints; 0 elsewhere and outside the track)"),
        Field("track_mask", "bool", ("B", "T"), "frames covered by the track's rollout (its interval)"),
        Field("floor_planes", "float32", ("F", 3), "floor planes as the official 3-vector: unit up normal (n_y <= 0) times offset d, plane n.x = d (default objective with a ground: floor_ground's is alpha x the ground)", unit="m", frame=_WORLD),
        Field("floor_ground", "bool", ("F",), "the floor is the scene's ground (alpha x the SfM plane, not a free variable)"),
        Field("floor_index", "int64", ("B",), "floor plane of each track"),
        Field("latent_motion", "float32", ("B", None, None), "transition latents (B, S-1, L), track time (step s -> s+1 from each track's first frame)"),
        Field("horizon", "int64", ("K",), "rollout horizon (frames) of each entry of losses/* (index 0: the initial state)"),
    ),
    attrs=_FIT_ATTRS
    + (
        Attr("mode", "str", "full (official schedule) or fast"),
        Attr("motion_prior", "str", "the motion prior: checkpoint file and architecture"),
        Attr("fallback", "bool", "stage 3 failed; the result is stage 2's"),
        Attr("fallback_reason", "str", "why it fell back ('' when it did not)"),
        Attr("fallbacks", "int", "number of fallbacks in this chunk (0 or 1; summed over chunks by reports)"),
        Attr("data_error_px2", "float", "final stage-3 robust 2D error per observed keypoint coordinate (NaN after a numerical failure)", unit="px^2"),
        Attr("stage2_data_error_px2", "float", "the same for stage 2's result", unit="px^2"),
        Attr("max_defect_m", "float", "segmented formulation: largest mean joint distance between a segment's start and its predecessor's prediction of it (0: one rollout per track)", unit="m"),
        Attr("loss", "float", "stage 3's weighted objective at its result, over every track's whole interval (NaN after a numerical failure)"),
        Attr("stage2_loss", "float", "the same objective at stage 2's trajectory (NaN where the formulation cannot represent it: segments longer than one frame or started from the rollout)"),
        Attr("schedule_log", "json", "horizon events: [step, horizon, event]"),
    ),
)
