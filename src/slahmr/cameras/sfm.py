"""The pycolmap side of the cameras step: images and masks, features, matching, mapping, reading.

Follows the measured recipe of ``shared/reference/pycolmap.md`` (pycolmap 4.2.1), with the changes
measured for this project (``docs/cameras.md``): SIFT without the upsampled first octave, a
2-pixel geometric-verification threshold (at COLMAP's default 4 px most forward-motion pairs are
classified ``PLANAR_OR_PANORAMIC`` and the global mapper drifts), and the global mapper limited
to a few hundred tracks per image (its global positioning is otherwise most of the run time).

Everything works in a COLMAP work folder::

    <work>/images/<name>      keyframes given to SfM (linked, or downscaled copies)
    <work>/masks/<name>.png   person masks (0 = no features)
    <work>/database.db        features, matches, two-view geometries
    <work>/global/, incremental/   models written by the mappers
"""

from __future__ import annotations

import contextlib
import logging
import os
import shutil
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from .. import InputError
from .masks import write_masks

log = logging.getLogger(__name__)

CONFIG_NAMES = {
    0: "UNDEFINED",
    1: "DEGENERATE",
    2: "CALIBRATED",
    3: "UNCALIBRATED",
    4: "PLANAR",
    5: "PANORAMIC",
    6: "PLANAR_OR_PANORAMIC",
    7: "WATERMARK",
    8: "MULTIPLE",
    9: "CALIBRATED_RIG",
}
ROTATION_CONFIGS = (5, 6)  # PANORAMIC, PLANAR_OR_PANORAMIC: a homography explains the pair


def _pycolmap():
    import pycolmap  # lazy: pycolmap only for SfM (methods gt, droid and static do without)

    return pycolmap


@contextlib.contextmanager
def colmap_logging(verbose: bool = False, log_file: Path | None = None):
    """Silence glog unless ``verbose``; with ``log_file``, send everything there instead.

    COLMAP logs expected outcomes ("Failed to create any sparse model") as errors; the step reports
    them through its checks, so by default only fatal messages get through.
    """
    pc = _pycolmap()
    L = pc.logging
    old = (L.minloglevel, L.stderrthreshold, L.logtostderr, L.alsologtostderr)
    try:
        if verbose:
            L.minloglevel, L.stderrthreshold, L.logtostderr = 0, 0, True
        elif log_file is not None:
            L.logtostderr, L.alsologtostderr = False, False
            L.minloglevel, L.stderrthreshold = 0, 3
            L.set_log_destination(L.INFO, str(log_file) + ".")
        else:
            L.minloglevel, L.stderrthreshold, L.logtostderr = 3, 3, False
        yield
    finally:
        if log_file is not None and not verbose:
            L.set_log_destination(L.INFO, "")  # glog: an empty name stops file logging
        L.minloglevel, L.stderrthreshold, L.logtostderr, L.alsologtostderr = old


# --------------------------------------------------------------------------------------------
# Images and masks
# --------------------------------------------------------------------------------------------


@dataclass
class SfmImages:
    """The keyframes handed to COLMAP."""

    names: list[str]  # image names in <dir>, in keyframe order
    dir: Path
    mask_dir: Path | None
    width: int  # SfM image size
    height: int
    scale: float  # SfM pixels per frame pixel


def prepare_images(
    frame_paths: Sequence[Path],
    work: Path,
    frame_size: tuple[int, int],
    max_side: int,
    boxes: np.ndarray | None = None,
    present: np.ndarray | None = None,
    dilate_px: float = 10.0,
    people=None,
) -> SfmImages:
    """Link (or downscale) the keyframes into ``work/images`` and write person masks.

    Args:
        frame_paths (K,): keyframe image files; frame_size: their (width, height).
        max_side: downscale so that the longer side is at most this (never upscale).
        boxes (B,K,4), present (B,K): track boxes in frame pixels at the keyframes, or None;
        people: :class:`~slahmr.cameras.masks.PeopleMasks` of the keyframes (instead of boxes), or None.
    """
    img_dir = work / "images"
    img_dir.mkdir(parents=True, exist_ok=True)
    W, H = frame_size
    s = min(1.0, max_side / max(W, H)) if max_side else 1.0
    w, h = (W, H) if s == 1.0 else (int(round(W * s)), int(round(H * s)))
    s = w / W
    names = []
    for k, p in enumerate(frame_paths):
        p = Path(p)
        if s == 1.0:
            name = f"{k:06d}{p.suffix.lower()}"
            dst = img_dir / name
            try:
                os.link(p, dst)
            except OSError:
                shutil.copyfile(p, dst)
        else:
            name = f"{k:06d}.jpg"
            img = cv2.imread(str(p), cv2.IMREAD_COLOR)
            if img is None:
                raise InputError(f"{p}: unreadable frame")
            img = cv2.resize(img, (w, h), interpolation=cv2.INTER_AREA)
            if not cv2.imwrite(str(img_dir / name), img, [cv2.IMWRITE_JPEG_QUALITY, 95]):
                raise OSError(f"{img_dir / name}: could not write")
        names.append(name)
    mask_dir = None
    if people is not None or (boxes is not None and np.asarray(boxes).size and np.asarray(present).any()):
        mask_dir = work / "masks"
        write_masks(mask_dir, names, boxes, present, w, h, dilate_px=dilate_px, scale=s, people=people)
    return SfmImages(names, img_dir, mask_dir, w, h, s)


# --------------------------------------------------------------------------------------------
# Features and matches
# --------------------------------------------------------------------------------------------


def seed_colmap(seed: int) -> None:
    """Seed COLMAP's global random generator (``pycolmap.set_random_seed``) for what no option seeds."""
    _pycolmap().set_random_seed(int(seed))


def extract_and_match(db: Path, images: SfmImages, p: dict, intrins_sfm: np.ndarray | None, seed: int, threads: int) -> None:
    """SIFT features (one shared camera) and sequential matching with geometric verification.

    ``intrins_sfm`` (4,) fixes a PINHOLE camera; None lets COLMAP guess a ``p['unknown_camera_model']``.
    """
    pc = _pycolmap()
    rd = pc.ImageReaderOptions()
    if intrins_sfm is not None:
        rd.camera_model = "PINHOLE"
        rd.camera_params = ",".join(f"{float(v):.6f}" for v in intrins_sfm)
    else:
        rd.camera_model = p["unknown_camera_model"]
    if images.mask_dir is not None:
        rd.mask_path = str(images.mask_dir)
    ex = pc.FeatureExtractionOptions()
    ex.num_threads = threads
    ex.max_image_size = -1
    f = p["features"]
    ex.sift.max_num_features = f["max_num_features"]
    ex.sift.first_octave = f["first_octave"]
    ex.sift.peak_threshold = f["peak_threshold"]
    pc.extract_features(
        db, images.dir, image_names=images.names, camera_mode=pc.CameraMode.SINGLE, reader_options=rd, extraction_options=ex, device=pc.Device.cpu
    )
    # matching and verification in one thread: with several, COLMAP's approximate nearest-neighbour
    # search and its per-thread RANSAC generators depend on scheduling (measured: 2-12 of 155 pairs
    # differ between reruns); one thread costs ~0.3 s on 34 keyframes
    mo = pc.FeatureMatchingOptions()
    mo.num_threads = 1
    mo.sift.max_ratio = p["matching"]["max_ratio"]
    mo.skip_geometric_verification = True
    po = pc.SequentialPairingOptions()
    po.overlap = p["matching"]["overlap"]
    po.quadratic_overlap = bool(p["matching"]["quadratic_overlap"])
    po.loop_detection = False
    pc.match_sequential(db, matching_options=mo, pairing_options=po, device=pc.Device.cpu)
    vo = pc.TwoViewGeometryOptions()
    vo.ransac.max_error = p["verification"]["max_error_px"]
    vo.min_num_inliers = p["verification"]["min_num_inliers"]
    vo.ransac.random_seed = seed
    go = pc.GeometricVerifierOptions()
    go.num_threads = 1
    pc.geometric_verification(db, verifier_options=go, two_view_geometry_options=vo)


@dataclass
class ViewGraph:
    """Verified image pairs of the database, indexed by keyframe."""

    n: int
    pairs: np.ndarray  # (P,2) keyframe indices i < j
    config: np.ndarray  # (P,) TwoViewGeometryConfiguration codes
    H: np.ndarray  # (P,3,3) homographies x_j ~ H x_i (SfM pixels)
    E: np.ndarray = field(default_factory=lambda: np.zeros((0, 3, 3)))  # (P,3,3) essential matrices x_jᵀ E x_i = 0 (zeros: none)
    x1: list[np.ndarray] = field(default_factory=list)  # (M_p,2) inlier keypoints in image i
    x2: list[np.ndarray] = field(default_factory=list)  # (M_p,2) in image j
    num_keypoints: np.ndarray = field(default_factory=lambda: np.zeros(0, int))  # (K,)

    @property
    def num_inliers(self) -> np.ndarray:
        return np.array([len(x) for x in self.x1], int)

    def rotation_share(self) -> float:
        """Share of verified pairs that a homography explains (PANORAMIC / PLANAR_OR_PANORAMIC)."""
        return float(np.isin(self.config, ROTATION_CONFIGS).mean()) if len(self.config) else 0.0

    def config_counts(self) -> dict[str, int]:
        names, counts = np.unique(self.config, return_counts=True)
        return {CONFIG_NAMES.get(int(c), str(int(c))): int(k) for c, k in zip(names, counts)}


def read_view_graph(db: Path, names: Sequence[str]) -> ViewGraph:
    """Pairs, configurations, homographies and inlier keypoints from the database."""
    pc = _pycolmap()
    index = {n: k for k, n in enumerate(names)}
    d = pc.Database.open(str(db))
    try:
        id_to_k = {im.image_id: index[im.name] for im in d.read_all_images() if im.name in index}
        kps = {iid: d.read_keypoints(iid)[:, :2] for iid in id_to_k}
        nkp = np.zeros(len(names), int)
        for iid, k in id_to_k.items():
            nkp[k] = len(kps[iid])
        pids, geos = d.read_two_view_geometries()
        rows = []
        for pid, g in zip(pids, geos):
            a, b = pc.pair_id_to_image_pair(pid)
            if a not in id_to_k or b not in id_to_k:
                continue
            m = np.asarray(g.inlier_matches)
            if m.size == 0:
                continue
            i, j = id_to_k[a], id_to_k[b]
            x1, x2 = kps[a][m[:, 0]], kps[b][m[:, 1]]
            H, E = np.asarray(g.H, float), np.asarray(g.E, float)
            if E.shape != (3, 3):  # not estimated (an uncalibrated pair)
                E = np.zeros((3, 3))
            if i > j:
                i, j, x1, x2 = j, i, x2, x1
                H = np.linalg.inv(H) if abs(np.linalg.det(H)) > 1e-12 else H
                E = E.T
            rows.append((i, j, int(g.config), H, x1, x2, E))
    finally:
        d.close()
    rows.sort(key=lambda r: (r[0], r[1]))
    return ViewGraph(
        n=len(names),
        pairs=np.array([(r[0], r[1]) for r in rows], int).reshape(-1, 2),
        config=np.array([r[2] for r in rows], int),
        H=np.array([r[3] for r in rows], float).reshape(-1, 3, 3),
        E=np.array([r[6] for r in rows], float).reshape(-1, 3, 3),
        x1=[r[4] for r in rows],
        x2=[r[5] for r in rows],
        num_keypoints=nkp,
    )


def calibrate(db: Path, seed: int) -> bool:
    """``calibrate_view_graph``: focal length from the fundamental matrices (written to the db)."""
    pc = _pycolmap()
    o = pc.ViewGraphCalibrationOptions()
    o.random_seed = seed
    try:
        return bool(pc.calibrate_view_graph(str(db), o))
    except Exception as e:  # a failed calibration is a fallback, not an error of the step
        log.warning("view-graph calibration failed: %s", e)
        return False


def database_camera(db: Path) -> tuple[str, np.ndarray]:
    """Model name and parameters of the (single) camera in the database."""
    pc = _pycolmap()
    d = pc.Database.open(str(db))
    try:
        cams = d.read_all_cameras()
    finally:
        d.close()
    c = cams[0]
    return str(c.model.name), np.asarray(c.params, float)


def set_database_camera(db: Path, model: str, params: np.ndarray) -> None:
    """Overwrite the single camera of the database (e.g. the default focal after a failed estimate)."""
    pc = _pycolmap()
    d = pc.Database.open(str(db))
    try:
        c = d.read_all_cameras()[0]
        c.model = getattr(pc.CameraModelId, model)
        c.params = np.asarray(params, float)
        d.update_camera(c)
    finally:
        d.close()


# --------------------------------------------------------------------------------------------
# Mapping
# --------------------------------------------------------------------------------------------


@dataclass
class ScenePoints:
    """The sparse 3D points of a model (its world and units)."""

    xyz: np.ndarray  # (P,3)
    rgb: np.ndarray  # (P,3) uint8
    track_length: np.ndarray  # (P,) keyframes observing the point
    error: np.ndarray  # (P,) mean reprojection error, SfM pixels
    tri_angle_deg: np.ndarray  # (P,) largest angle between two of its viewing rays (depth is uncertain when small)

    @classmethod
    def empty(cls) -> ScenePoints:
        return cls(np.zeros((0, 3)), np.zeros((0, 3), np.uint8), np.zeros(0, np.int32), np.zeros(0), np.zeros(0))

    def __len__(self) -> int:
        return len(self.xyz)

    def transformed(self, s: float, Q: np.ndarray, tau: np.ndarray) -> ScenePoints:
        """The points under the world similarity ``X' = s Q X + τ``."""
        return ScenePoints(s * self.xyz @ np.asarray(Q).T + tau, self.rgb, self.track_length, self.error, self.tri_angle_deg)


@dataclass
class Model:
    """One reconstruction, cameras indexed by keyframe."""

    kf: np.ndarray  # (M,) keyframe indices, increasing
    R: np.ndarray  # (M,3,3) world-to-camera
    t: np.ndarray  # (M,3)
    reproj_px: float
    num_points: int
    camera_model: str
    camera_params: np.ndarray
    ref_depth: float  # median depth of the 3D points seen by the first registered keyframe
    points: ScenePoints = field(default_factory=ScenePoints.empty)

    @property
    def size(self) -> int:
        return len(self.kf)

    def intrins(self) -> np.ndarray:
        """[fx, fy, cx, cy] (SfM pixels) of the model's camera (pinhole part)."""
        p = self.camera_params
        if self.camera_model in ("PINHOLE", "OPENCV", "FULL_OPENCV"):
            return p[:4].copy()
        return np.array([p[0], p[0], p[1], p[2]])


def max_ray_angle_deg(X: np.ndarray, C: np.ndarray) -> float:
    """Largest angle (deg) between the rays from the centres ``C (L,3)`` to the point ``X (3,)``."""
    if len(C) < 2:
        return 0.0
    u = X - C
    u /= np.maximum(np.linalg.norm(u, axis=1, keepdims=True), 1e-12)
    return float(np.degrees(np.arccos(np.clip((u @ u.T).min(), -1.0, 1.0))))


def _to_models(recs: dict, names: Sequence[str]) -> list[Model]:
    index = {n: k for k, n in enumerate(names)}
    out = []
    for rec in recs.values():
        rows = []
        for im in rec.images.values():
            if im.has_pose and im.name in index:
                P = im.cam_from_world()
                rows.append((index[im.name], np.asarray(P.rotation.matrix()), np.asarray(P.translation), im))
        if not rows:
            continue
        rows.sort(key=lambda r: r[0])
        first = rows[0][3]
        R0, t0 = rows[0][1], rows[0][2]
        depths = [
            (R0 @ rec.points3D[p.point3D_id].xyz + t0)[2] for p in first.points2D if p.has_point3D() and rec.exists_point3D(p.point3D_id)
        ]
        cam = rec.cameras[first.camera_id]
        pts = [q for _, q in sorted(rec.points3D.items())]  # by point id: a stable order
        centre = {im.image_id: np.asarray(im.projection_center()) for im in rec.images.values() if im.has_pose}
        xyz = np.array([q.xyz for q in pts], float).reshape(-1, 3)
        points = ScenePoints(
            xyz=xyz,
            rgb=np.array([q.color for q in pts], np.uint8).reshape(-1, 3),
            track_length=np.array([q.track.length() for q in pts], np.int32),
            error=np.array([q.error for q in pts], float),
            tri_angle_deg=np.array([max_ray_angle_deg(X, np.array([centre[e.image_id] for e in q.track.elements if e.image_id in centre]))
                                    for X, q in zip(xyz, pts)]),
        )
        out.append(
            Model(
                kf=np.array([r[0] for r in rows]),
                R=np.array([r[1] for r in rows]),
                t=np.array([r[2] for r in rows]),
                reproj_px=float(rec.compute_mean_reprojection_error()),
                num_points=int(rec.num_points3D()),
                camera_model=str(cam.model.name),
                camera_params=np.asarray(cam.params, float),
                ref_depth=float(np.median(depths)) if depths else float("nan"),
                points=points,
            )
        )
    out.sort(key=lambda m: (-m.size, m.kf[0]))
    return out


def _run_mapper(fn, db: Path, images: SfmImages, out: Path, options) -> list[Model]:
    """Run a pycolmap mapper; a mapper that raises counts as one that found no model (a check fires)."""
    out.mkdir(parents=True, exist_ok=True)
    try:
        recs = fn(str(db), str(images.dir), str(out), options=options)
    except Exception as e:  # COLMAP raises on degenerate input; the caller falls back
        log.warning("%s raised: %s", fn.__name__, e)
        recs = {}
    return _to_models(recs, images.names)


def map_global(db: Path, images: SfmImages, out: Path, p: dict, refine_intrinsics: bool, seed: int, threads: int) -> list[Model]:
    """GLOMAP global mapping (CPU) -> models, largest first (empty when it fails)."""
    pc = _pycolmap()
    g = pc.GlobalPipelineOptions()
    g.num_threads = threads
    g.random_seed = seed
    g.mapper.random_seed = seed
    g.mapper.num_threads = threads
    g.mapper.global_positioning.use_gpu = False
    g.mapper.global_positioning.random_seed = seed
    g.mapper.rotation_averaging.random_seed = seed
    g.mapper.retriangulation.random_seed = seed
    ba = g.mapper.bundle_adjustment
    ba.ceres.use_gpu = False
    ba.ceres.solver_options.num_threads = threads
    ba.refine_focal_length = refine_intrinsics
    ba.refine_principal_point = False
    ba.refine_extra_params = refine_intrinsics
    gp = p["global"]
    if gp["tracks_per_view"]:
        g.mapper.track_required_tracks_per_view = int(gp["tracks_per_view"])
    g.mapper.skip_retriangulation = bool(gp["skip_retriangulation"])
    g.mapper.ba_num_iterations = int(gp["ba_iterations"])
    return _run_mapper(pc.global_mapping, db, images, out, g)


def map_incremental(db: Path, images: SfmImages, out: Path, p: dict, refine_intrinsics: bool, seed: int, threads: int) -> list[Model]:
    """COLMAP incremental mapping (multiple models allowed) -> models, largest first."""
    pc = _pycolmap()
    o = pc.IncrementalPipelineOptions()
    o.num_threads = threads
    o.random_seed = seed
    o.multiple_models = True
    ip = p["incremental"]
    o.min_model_size = max(3, int(ip["min_model_size"]))
    o.mapper.init_min_tri_angle = float(ip["init_min_tri_angle_deg"])
    o.mapper.filter_min_tri_angle = float(ip["min_tri_angle_deg"])
    o.triangulation.min_angle = float(ip["min_tri_angle_deg"])
    o.mapper.ba_local_min_tri_angle = float(ip["ba_local_min_tri_angle_deg"])
    o.mapper.abs_pose_min_num_inliers = int(ip["abs_pose_min_num_inliers"])
    o.triangulation.ignore_two_view_tracks = bool(ip["ignore_two_view_tracks"])
    o.ba_refine_focal_length = refine_intrinsics
    o.ba_refine_principal_point = False
    o.ba_refine_extra_params = refine_intrinsics
    o.mapper.abs_pose_refine_focal_length = refine_intrinsics
    o.mapper.abs_pose_refine_extra_params = refine_intrinsics
    o.mapper.random_seed = seed
    o.mapper.num_threads = threads
    o.triangulation.random_seed = seed
    o.extract_colors = True  # the points' RGB (0.1 s on 34 keyframes)
    return _run_mapper(pc.incremental_mapping, db, images, out, o)
