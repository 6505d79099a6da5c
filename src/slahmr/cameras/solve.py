"""The SfM camera solver: keyframes -> COLMAP -> checks -> fallbacks -> one camera per frame.

Decision flow (thresholds in ``steps.cameras.checks``; see ``docs/cameras.md``):

1. features and sequential matches on the keyframes (people masked);
2. the homography rotation track: ``R_ij = K⁻¹ H_ij K`` for every verified pair, chordal averaging;
3. **static** when the track rotates less than ``static_rot_deg`` and the matches move less than
   ``static_flow_px`` -> identity cameras, ``opt_scale`` false;
4. **rotation only** when a homography explains nearly every pair (``rotation_share``) and, once the
   rotation is removed, matches move less than ``rotation_parallax_px`` -> the rotation track with
   zero translation, ``opt_scale`` false;
5. otherwise the first mapper (global by default; incremental with small triangulation angles in
   the *low-parallax* regime of a handheld pan); when its checks fire, the second mapper on the
   same database; the model whose checks pass (fewest fired, then most keyframes) wins; models
   sharing keyframes are chained, frames outside the kept model take the rotation track (low
   confidence);
6. no model at all -> the rotation track (low confidence), or identity cameras when even that is
   undetermined (texture-poor input).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..geometry import default_intrinsics, intrinsics_matrix, rotation_angle
from . import sfm
from .assemble import STATUS, fill_frames, merge_models, points_to_first_frame, to_first_frame
from .checks import HARD_CHECKS, model_checks, relative_rotation_disagreement_deg
from .rotations import chordal_average, compensated_flow, essential_rotations, homography_rotation

log = logging.getLogger(__name__)

REFERENCE_SIDE = 640.0  # verification.max_error_px refers to SfM images with this long side
MIN_VERIFY_PX = 1.0  # SIFT localisation noise is ~0.3-0.5 px whatever the image size


@dataclass
class Cameras:
    """Per-frame cameras of a chunk (the content of cameras.h5 before writing)."""

    R: np.ndarray  # (T,3,3) world-to-camera, world = camera of frame 0
    t: np.ndarray  # (T,3)
    intrins: np.ndarray  # (T,4) pixels of the extracted frames
    status: np.ndarray  # (T,) int8 codes of artifacts.CAMERA_STATUS
    method: str
    units: str = "sfm"
    opt_scale: bool = True
    diagnostics: dict = field(default_factory=dict)
    points: sfm.ScenePoints = field(default_factory=sfm.ScenePoints.empty)  # the chunk's world, SfM units
    timings: dict = field(default_factory=dict)  # wall seconds per stage (the artifact's volatile `timings`)


@dataclass
class RotationTrack:
    R: np.ndarray  # (K,3,3) keyframe rotations (world of keyframe 0)
    solved: np.ndarray  # (K,) bool
    raw_flow_px: float  # median over pairs of the median match displacement
    parallax_px: float  # median over pairs of the 90th-percentile displacement after removing the rotation
    range_deg: float  # largest rotation from keyframe 0
    residual_deg: float  # mean residual of the averaging


def rotation_track(vg: sfm.ViewGraph, K: np.ndarray) -> RotationTrack:
    """Homography rotations of all verified pairs, averaged; flow and parallax statistics."""
    n = vg.n
    if len(vg.pairs) == 0:
        return RotationTrack(np.tile(np.eye(3), (n, 1, 1)), np.arange(n) == 0, 0.0, 0.0, 0.0, 0.0)
    R_rel = np.array([homography_rotation(H, K)[0] for H in vg.H])
    R, solved = chordal_average(n, vg.pairs, R_rel, weights=vg.num_inliers.astype(float))
    raw, par = [], []
    for (i, j), x1, x2 in zip(vg.pairs, vg.x1, vg.x2):
        raw.append(float(np.median(np.linalg.norm(x2 - x1, axis=1))))
        if solved[i] and solved[j]:
            par.append(float(np.percentile(compensated_flow(x1, x2, R[j] @ R[i].T, K), 90)))
    e = rotation_angle(R[vg.pairs[:, 1]] @ np.swapaxes(R[vg.pairs[:, 0]], -1, -2) @ np.swapaxes(R_rel, -1, -2))
    ok = solved[vg.pairs[:, 0]] & solved[vg.pairs[:, 1]]
    return RotationTrack(
        R,
        solved,
        raw_flow_px=float(np.median(raw)),
        parallax_px=float(np.median(par)) if par else float("inf"),
        range_deg=float(np.degrees(rotation_angle(R[solved] @ R[0].T)).max()),
        residual_deg=float(np.degrees(e[ok]).mean()) if ok.any() else float("nan"),
    )


def _intrinsics_ok(model: sfm.Model, w: int, h: int, thr: dict) -> bool:
    f = model.intrins()[0]
    k1 = model.camera_params[3] if model.camera_model in ("SIMPLE_RADIAL", "RADIAL") else 0.0
    return thr["min_focal_ratio"] * w < f < thr["max_focal_ratio"] * w and abs(k1) < thr["max_abs_k1"]


@dataclass
class MapperRun:
    """One mapper's outcome: its models, the chained model (None without one), check values, fired checks."""

    mapper: str
    models: list[sfm.Model]
    merged: sfm.Model | None
    values: dict
    fired: list[str]

    def rank(self) -> tuple:
        """Sort key of the winner: fewest hard checks fired, fewest checks, most keyframes, lowest error."""
        return (sum(f in HARD_CHECKS for f in self.fired), len(self.fired), -self.merged.size, self.merged.reproj_px)


@dataclass
class _Solve:
    """What the steps of one chunk's decision flow share.

    ``K_sfm`` is ``[fx, fy, cx, cy]`` in SfM-image pixels (``images.scale`` per frame pixel);
    ``intr_source`` says where it comes from (fixed / estimated / default); ``diag`` collects the
    diagnostics in the order they are decided.
    """

    p: dict
    key_frames: np.ndarray
    n_frames: int
    work: Path
    images: sfm.SfmImages
    db: Path
    vg: sfm.ViewGraph
    K_sfm: np.ndarray
    intr_source: str
    diag: dict
    timings: dict
    t_start: float
    two_view: tuple[np.ndarray, np.ndarray] | None = None  # the pairs' essential-matrix rotations and where determined

    @property
    def seed(self) -> int:
        return int(self.p["seed"])

    @property
    def refine(self) -> bool:
        """Refine the intrinsics in the mapper (they were estimated, not fixed or defaulted)."""
        return self.intr_source == "estimated"

    def cameras(self, R: np.ndarray, t: np.ndarray, status: np.ndarray, method: str, units_scale: float = 1.0, opt_scale: bool = True,
                points: sfm.ScenePoints | None = None) -> Cameras:
        """The chunk's cameras (and the model's points) from keyframe-world ones, re-expressed in the first frame."""
        R1, t1 = to_first_frame(R, t, units_scale)
        if points is None:
            points = sfm.ScenePoints.empty()
        else:
            points = sfm.ScenePoints(points_to_first_frame(points.xyz, R[0], t[0], units_scale), points.rgb, points.track_length, points.error,
                                     points.tri_angle_deg)
        self.diag["intrinsics_source"] = self.intr_source
        self.diag["confidence"] = "low" if (status == STATUS["low_confidence"]).any() else "high"
        intr = np.tile(np.asarray(self.K_sfm, float) / self.images.scale, (self.n_frames, 1))
        timings = {k: round(v, 3) for k, v in {**self.timings, "solve": time.perf_counter() - self.t_start}.items()}
        return Cameras(R1, t1, intr, status.astype(np.int8), method, "sfm", opt_scale, self.diag, points, timings)


def _match(frame_paths: Sequence[Path], frame_size: tuple[int, int], work: Path, p: dict, intrins: np.ndarray | None,
           boxes: np.ndarray | None, present: np.ndarray | None, diag: dict, timings: dict,
           people=None) -> tuple[sfm.SfmImages, dict, Path, sfm.ViewGraph]:
    """Step 1: SfM images (people masked), features and verified matches. Returns ``(images, p
    with the scaled verification threshold, database, view graph)``."""
    t0 = time.perf_counter()
    images = sfm.prepare_images(frame_paths, work, frame_size, p["max_side"], boxes, present, p["mask"]["dilate_px"] if p["mask"]["enabled"] else 0,
                                people)
    if not p["mask"]["enabled"]:
        images.mask_dir = None
    # the verification threshold separates parallax (which shrinks with the image) from noise
    # (which does not): it is given for a 640-pixel long side and scaled, down to 1 px at least
    ve = max(MIN_VERIFY_PX, p["verification"]["max_error_px"] * max(images.width, images.height) / REFERENCE_SIDE)
    p = {**p, "verification": {**p["verification"], "max_error_px": ve}}
    diag["verification_max_error_px"] = ve
    K_sfm = np.asarray(intrins, float) * images.scale if intrins is not None else None
    db = work / "database.db"
    sfm.extract_and_match(db, images, p, K_sfm, int(p["seed"]), int(p["threads"]))
    timings["features_matching"] = time.perf_counter() - t0
    vg = sfm.read_view_graph(db, images.names)
    diag["masked"] = images.mask_dir is not None
    diag["sfm_size"] = [images.width, images.height]
    diag["keypoints_median"] = int(np.median(vg.num_keypoints)) if len(vg.num_keypoints) else 0
    diag["verified_pairs"] = int(len(vg.pairs))
    diag["pair_configs"] = vg.config_counts()
    diag["rot_only_pair_share"] = vg.rotation_share()
    return images, p, db, vg


def _intrinsics(db: Path, vg: sfm.ViewGraph, images: sfm.SfmImages, intrins: np.ndarray | None, p: dict, diag: dict, timings: dict) -> tuple[np.ndarray, str]:
    """Intrinsics in SfM-image pixels and their source: fixed, or view-graph calibration (before
    the rotation track needs K) with the default focal when it fails or is implausible."""
    if intrins is not None:
        return np.asarray(intrins, float) * images.scale, "fixed"
    thr = p["checks"]
    t0 = time.perf_counter()
    ok = len(vg.pairs) > 0 and sfm.calibrate(db, int(p["seed"]))
    _, params = sfm.database_camera(db)
    f_est = float(params[0])
    source = "estimated" if ok else "default"
    K_sfm = np.array([f_est, f_est, params[1], params[2]]) if ok else default_intrinsics(images.width, images.height)
    if ok and not (thr["min_focal_ratio"] * images.width < f_est < thr["max_focal_ratio"] * images.width):
        source = "default"
        K_sfm = default_intrinsics(images.width, images.height)
    if source == "default":
        sfm.set_database_camera(db, "PINHOLE", K_sfm)
    timings["calibration"] = time.perf_counter() - t0
    diag["calibrated_focal_px"] = f_est / images.scale if ok else None
    return K_sfm, source


def _run_mappers(st: _Solve) -> list[MapperRun]:
    """Step 5: the first mapper, and the second when the first one's checks fire. A refined focal
    that fails its sanity check makes the mapper run again with the default focal."""
    p, thr, images = st.p, st.p["checks"], st.images
    runs: list[MapperRun] = []
    for k, mapper in enumerate(p["mappers"] if len(st.vg.pairs) else []):  # nothing to map without a verified pair
        if k > 0 and runs and not runs[-1].fired:
            break  # the previous mapper passed its checks
        t0 = time.perf_counter()
        fn = sfm.map_global if mapper == "global" else sfm.map_incremental
        models = fn(st.db, images, st.work / mapper, p, st.refine, st.seed, int(p["threads"]))
        if st.refine and models and not _intrinsics_ok(models[0], images.width, images.height, thr):
            log.info("%s mapper: estimated focal %.1f px (k=%s) fails the sanity check; redoing with the default focal", mapper, models[0].intrins()[0], models[0].camera_params[3:])
            st.diag["checks_fired"].append(f"{mapper}:bad_intrinsics")
            st.intr_source = "default"
            st.K_sfm = default_intrinsics(images.width, images.height)
            sfm.set_database_camera(st.db, "PINHOLE", st.K_sfm)
            models = fn(st.db, images, st.work / f"{mapper}_default_focal", p, False, st.seed, int(p["threads"]))
        st.timings[f"map_{mapper}"] = time.perf_counter() - t0
        st.diag["mappers_run"].append(mapper)
        merged, used = merge_models(models, p["merge_min_shared"])
        K_check = intrinsics_matrix(merged.intrins() if (merged is not None and st.refine) else st.K_sfm)
        vals, fired = model_checks(merged, len(st.key_frames), st.vg, K_check, thr, st.two_view)
        vals["models"] = [m.size for m in models]
        vals["models_chained"] = len(used)
        st.diag[mapper] = vals
        st.diag["checks_fired"] += [f"{mapper}:{f}" for f in fired]
        runs.append(MapperRun(mapper, models, merged, vals, fired))
    if len(runs) == 2 and runs[0].merged is not None and runs[1].merged is not None:
        dis, n_common = relative_rotation_disagreement_deg(runs[0].merged, runs[1].merged)
        st.diag["mapper_rotation_disagreement_deg"] = dis
        if n_common and dis > thr["max_rotation_disagreement_deg"]:
            st.diag["checks_fired"].append("mappers_disagree")
    return runs


def _from_model(st: _Solve, best: MapperRun, track: RotationTrack) -> Cameras:
    """Cameras from the winning model; frames outside it take the rotation track (low confidence)."""
    model = best.merged
    st.diag["chosen_mapper"] = best.mapper
    st.diag["models"] = [m.size for m in best.models]
    st.diag["registered_fraction"] = model.size / len(st.key_frames)
    st.diag["reproj_px"] = model.reproj_px
    if st.refine:
        st.K_sfm = model.intrins()
        st.diag["estimated_focal_px"] = float(st.K_sfm[0] / st.images.scale)
    R, t, status = fill_frames(st.n_frames, st.key_frames, model, track.R, track.solved)
    # the second mapper ran because the first looked suspicious: when they disagree, only a
    # winner that passed all its checks is trusted
    low = any(f in HARD_CHECKS for f in best.fired) or ("mappers_disagree" in st.diag["checks_fired"] and bool(best.fired))
    scale = model.ref_depth if np.isfinite(model.ref_depth) and model.ref_depth > 0 else 1.0
    st.diag["scale_reference"] = "median depth of the points seen by the first registered keyframe = 1" if scale != 1.0 else "sfm"
    out = st.cameras(R, t, status, f"sfm_{best.mapper}", units_scale=scale, points=model.points)
    if low:
        out.diagnostics["confidence"] = "low"
        out.diagnostics["checks_fired"].append("low_confidence")
    return out


def solve_sfm(
    frame_paths: Sequence[Path],
    frame_size: tuple[int, int],
    key_frames: np.ndarray,
    n_frames: int,
    work: Path,
    p: dict,
    intrins: np.ndarray | None = None,
    boxes: np.ndarray | None = None,
    present: np.ndarray | None = None,
    people=None,
) -> Cameras:
    """Cameras for ``n_frames`` chunk frames from SfM on the keyframes (the decision flow of the
    module docstring, one helper per step).

    Args:
        frame_paths (K,): image files of the keyframes; frame_size: (width, height) of the frames.
        key_frames (K,): chunk frame index of each keyframe (increasing, first 0, last n_frames-1).
        work: an empty COLMAP work folder.
        p: ``steps.cameras`` parameters.
        intrins (4,): known intrinsics in frame pixels (held fixed), or None to estimate.
        boxes (B,K,4), present (B,K): person boxes at the keyframes (frame pixels), or None;
        people: :class:`~slahmr.cameras.masks.PeopleMasks` of the keyframes (instead of boxes), or None.
    """
    t_start = time.perf_counter()
    thr = p["checks"]
    timings: dict[str, float] = {}
    diag: dict = {"n_keyframes": len(key_frames), "mappers_run": [], "checks_fired": []}
    log_file = work / "colmap.log" if p["colmap_log"] else None
    with sfm.colmap_logging(log.isEnabledFor(logging.DEBUG), log_file):
        sfm.seed_colmap(int(p["seed"]))
        images, p, db, vg = _match(frame_paths, frame_size, work, p, intrins, boxes, present, diag, timings, people)
        K_sfm, intr_source = _intrinsics(db, vg, images, intrins, p, diag, timings)
        st = _Solve(p, key_frames, n_frames, work, images, db, vg, K_sfm, intr_source, diag, timings, t_start)
        t0 = time.perf_counter()
        track = rotation_track(vg, intrinsics_matrix(K_sfm))
        timings["rotation_track"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        st.two_view = essential_rotations(vg.E, vg.x1, vg.x2, intrinsics_matrix(K_sfm))
        timings["two_view_rotations"] = time.perf_counter() - t0
        diag.update(
            rotation_range_deg=track.range_deg,
            raw_flow_px=track.raw_flow_px,
            parallax_px=track.parallax_px,
            rotation_track_residual_deg=track.residual_deg,
            rotation_track_solved=float(track.solved.mean()),
        )
        T = n_frames
        # 3. static camera
        if len(vg.pairs) and track.range_deg < thr["static_rot_deg"] and track.raw_flow_px < thr["static_flow_px"]:
            diag["checks_fired"].append("static_camera")
            return st.cameras(np.tile(np.eye(3), (T, 1, 1)), np.zeros((T, 3)), np.full(T, STATUS["static"]), "static", opt_scale=False)
        # 4. pure rotation
        if len(vg.pairs) and diag["rot_only_pair_share"] >= thr["rotation_share"] and track.parallax_px < thr["rotation_parallax_px"] and track.solved.all():
            diag["checks_fired"].append("rotation_only")
            R, t, _ = fill_frames(T, key_frames, None, track.R, track.solved)
            return st.cameras(R, t, np.full(T, STATUS["rotation_only"]), "rotation_only", opt_scale=False)
        # 5. mapping (a rotation-dominated clip with parallax, e.g. a handheld pan, has its own mappers)
        lp = p["low_parallax"]
        low_parallax = diag["rot_only_pair_share"] >= thr["rotation_share"] and track.parallax_px < lp["max_parallax_px"]
        diag["regime"] = "low_parallax" if low_parallax else "general"
        if low_parallax:  # its true motion is jitter: the step-length check does not apply (the truth of the bench's pan scores 3.2)
            st.p = {**p, "mappers": lp["mappers"], "incremental": {**p["incremental"], **lp["incremental"]},
                    "checks": {**thr, "max_step_jump": float("inf")}}
        good = [r for r in _run_mappers(st) if r.merged is not None]
        if good:
            return _from_model(st, min(good, key=MapperRun.rank), track)
        # 6. nothing mapped: rotation track (if any), flagged low confidence
        diag["checks_fired"].append("no_model")
        if len(vg.pairs) and track.solved.sum() > 1:
            R, t, _ = fill_frames(T, key_frames, None, track.R, track.solved)
            out = st.cameras(R, t, np.full(T, STATUS["low_confidence"]), "rotation_only", opt_scale=False)
        else:
            diag["checks_fired"].append("no_features")
            out = st.cameras(np.tile(np.eye(3), (T, 1, 1)), np.zeros((T, 3)), np.full(T, STATUS["low_confidence"]), "static", opt_scale=False)
        out.diagnostics["confidence"] = "low"
        return out
