"""Synthetic sequences of people and a moving camera, written in the ``generic`` dataset layout.

:class:`SequenceSpec` describes one sequence (people, camera, size, noise, seed); :func:`generate`
renders it and writes, under one folder (``docs/datasets.md``, "generic")::

    frames/000001.jpg ...        rendered frames (scene + people, sensor noise, JPEG)
    meta.json                    fps and a description (the spec as JSON, the clips' licences)
    track_preds/<tid>/<stem>_smpl.json, <stem>_keypoints.json
                                 the simulated PHALP tracks and COCO-17 detections (official export format)
    shot_idcs.json               one shot
    gt.npz                       world joints, validity, COCO-17 keypoints, boxes, floor plane, fps
    cameras_gt.npz               true world-to-camera cameras (metres) and intrinsics

:data:`DEMO` is the built-in demo (``config.yaml``'s ``demo`` dataset, type ``synth``). Generation
is deterministic: the same spec gives the same files (every random draw comes from the spec's
seed; the npz containers differ only in their zip timestamps).
"""

from __future__ import annotations

import json
import logging
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from scipy.ndimage import gaussian_filter1d
from scipy.spatial.transform import Rotation

from .. import ConfigError, InputError
from .._util import atomic_dir, progress
from ..body import load_body_model
from ..datasets.generic import GenericPaths, write_meta
from ..datasets.ground_truth import GroundTruth, write_cameras_npz, write_gt_npz
from ..importers.track_preds import write_shot_idcs, write_track_preds
from . import upstream as up
from .cast import Placed, Truth, make_cast
from .people import BodyFrames, Person, people_vertices, schedule
from .render_people import (
    LIGHT_WORLD,
    composite,
    face_colors,
    palette,
    part_labels,
    rasterize,
)
from .scene import BOXES, make_scene, render
from .spec import GENERATOR_VERSION, SequenceSpec
from .trajectories import (
    c2w_to_w2c,
    centers_of,
    look_at_c2w,
    make_trajectory,
    smooth_noise,
)

log = logging.getLogger(__name__)

# --------------------------------------------------------------------------------------------
# Placing people and the camera
# --------------------------------------------------------------------------------------------


def _yaw_of(d: np.ndarray) -> float:
    """Yaw (radians) of a floor direction (2,) (yaw 0 = +y)."""
    return float(np.arctan2(-d[0], d[1]))


def _horiz(v: np.ndarray) -> np.ndarray:
    h = np.array([v[0], v[1]], float)
    n = np.linalg.norm(h)
    return h / n if n > 1e-9 else np.array([0.0, 1.0])


def follow_camera(pelvis: np.ndarray, yaw: np.ndarray, fps: float, seed: int, distance: float = 2.8,
                  height: float = 1.5, side: float = 0.35, look_down: float = 0.3, smooth_s: float = 0.6,
                  shake_m: float = 0.01, shake_deg: float = 0.7, shake_hz: float = 1.5) -> tuple[np.ndarray, np.ndarray]:
    """A handheld camera following a person: ``distance`` behind and ``side`` to the right of the
    person's smoothed pelvis path (along the smoothed body heading ``yaw`` (T,)), at ``height``,
    looking at the pelvis, with handheld shake. Returns world-to-camera ``R (T,3,3), t (T,3)``."""
    rng = np.random.default_rng(seed)
    T = len(pelvis)
    sig = max(smooth_s * fps, 0.5)
    p = gaussian_filter1d(pelvis, sig, axis=0, mode="nearest")
    y = gaussian_filter1d(np.unwrap(yaw), sig, mode="nearest")
    fwd = np.stack([-np.sin(y), np.cos(y), np.zeros(T)], -1)
    right = np.stack([np.cos(y), np.sin(y), np.zeros(T)], -1)
    C = p - distance * fwd + side * right
    C[:, 2] = height
    C = C + smooth_noise(rng, T, fps, shake_hz, shake_m, 3)
    target = p - np.array([0.0, 0.0, look_down])
    R_c2w = look_at_c2w(C, target)
    shake = Rotation.from_rotvec(np.radians(smooth_noise(rng, T, fps, shake_hz, shake_deg, 3))).as_matrix()
    return c2w_to_w2c(R_c2w @ shake, C)


@dataclass
class _Candidate:
    motion: Any  # on the sequence grid
    clips: tuple[str, ...]
    draw: Any
    score: float


def _choose_clips(rng: np.random.Generator, n_frames: int, given, cast) -> list[str]:
    """Clip names whose chained length covers ``n_frames`` (the given entry first, if any), drawn by
    kind with the cast's ``kind_weights`` (people walk more than they run)."""
    names = list(cast.kinds)
    kinds = cast.kinds
    w = np.array([cast.kind_weights[kinds[n]] / sum(kinds[m] == kinds[n] for m in names) for n in names])
    w /= w.sum()
    out: list[str] = list(given) if isinstance(given, tuple) else ([given] if given else [])
    total = sum(cast.length(c) for c in out) - 10 * max(len(out) - 1, 0)
    while total < n_frames:
        c = str(rng.choice(names, p=w))
        out.append(c)
        total += cast.length(c) - (10 if len(out) > 1 else 0)
    return out


def _violations(pel: np.ndarray, others: list[np.ndarray], cam_C: np.ndarray | None, bounds, in_view: np.ndarray | None) -> float:
    """How badly a pelvis path (T,3) breaks the placement rules (0 = fine)."""
    xmin, xmax, ymin, ymax = bounds
    x, y = pel[:, 0], pel[:, 1]
    bad = ((x < xmin + 0.6) | (x > xmax - 0.6) | (y < ymin + 0.6) | (y > ymax - 0.6)).sum()
    for (bx, by), (sx, sy, _), yaw in BOXES:
        c, s = np.cos(np.radians(yaw)), np.sin(np.radians(yaw))
        lx = (x - bx) * c + (y - by) * s
        ly = -(x - bx) * s + (y - by) * c
        bad += ((np.abs(lx) < sx / 2 + 0.35) & (np.abs(ly) < sy / 2 + 0.35)).sum()
    for o in others:
        bad += (np.linalg.norm((pel - o)[:, :2], axis=1) < 0.7).sum()
    if cam_C is not None:
        bad += (np.linalg.norm((pel - cam_C)[:, :2], axis=1) < 1.3).sum()
    if in_view is not None:
        bad += max(0.0, 0.35 * len(pel) - in_view.sum()) * 0.5
    return float(bad)


def _in_view(J: np.ndarray, R, t, K, W, H) -> np.ndarray:
    xc = np.einsum("tij,tkj->tki", R, J) + t[:, None]
    uv = up.project_points(xc, K)
    return up.in_image(uv, xc[..., 2], W, H).sum(-1) >= 6


def place_people(spec: SequenceSpec, cast, rng: np.random.Generator, cams: tuple[np.ndarray, np.ndarray] | None,
                 scene_bounds, tries: int = 60) -> tuple[list[Placed], tuple[np.ndarray, np.ndarray]]:
    """Draw and place the people (and, for ``follow``, build the camera from the first one).

    Each person plays chained clips covering the sequence (clip frame 0 up to 2 s before the first
    frame). It is placed by an *anchor*: at a random frame of the middle of the sequence its pelvis
    is at a random bearing and distance in front of the camera, moving across the view (``cross``)
    or in any direction (``random``); with ``occlude`` every other person after the first is put on
    the line of sight to the first one, nearer, so that it passes in front of it. Candidates that
    leave the room, walk through a box, come within 0.7 m of another person or 1.3 m of the camera,
    or are in view on fewer than 35 % of the frames are redrawn (the best of ``tries`` is kept).
    """
    T, fps = spec.frames, spec.fps
    K, W, H = spec.intrinsics, spec.width, spec.height
    half = np.radians(spec.hfov_deg) / 2
    people: list[Placed] = []
    pelvis_paths: list[np.ndarray] = []
    R = t = None
    best_cam = None
    if cams is not None:
        R, t = cams
    for i in range(spec.people):
        given = spec.clips[i] if i < len(spec.clips) else None
        best: _Candidate | None = None
        for _attempt in range(tries):
            draw = cast.draw(rng)
            start = -int(rng.integers(0, int(2 * fps) + 1))
            clips = _choose_clips(rng, T - start, given, cast)
            if spec.camera == "follow" and i == 0:
                # the followed person: starts in front of the room's south end, walking north
                anchor_xy = np.array([rng.uniform(-1.0, 1.5), rng.uniform(-5.5, -4.0)])
                yaw = np.radians(rng.uniform(-15, 15))
                ta = 0
            else:
                ta = int(rng.integers(int(0.3 * T), max(int(0.7 * T), int(0.3 * T) + 1)))
                C = centers_of(R[ta : ta + 1], t[ta : ta + 1])[0]
                fwd = _horiz(R[ta][2])
                right = np.array([fwd[1], -fwd[0]])
                if spec.occlude and i % 2 == 1 and pelvis_paths:
                    tgt = pelvis_paths[0][ta, :2] - C[:2]
                    d = np.linalg.norm(tgt) * rng.uniform(0.45, 0.7)
                    bearing = np.arctan2(tgt @ right, tgt @ fwd)
                else:
                    d = rng.uniform(2.8, 7.0)
                    bearing = rng.uniform(-0.6, 0.6) * half
                anchor_xy = C[:2] + d * (np.cos(bearing) * fwd + np.sin(bearing) * right)
                if spec.layout == "cross":
                    side = right if rng.uniform() < 0.5 else -right
                    ang = np.radians(rng.uniform(-25, 25))
                    rot = np.array([[np.cos(ang), -np.sin(ang)], [np.sin(ang), np.cos(ang)]])
                    yaw = _yaw_of(rot @ side)
                else:
                    yaw = rng.uniform(-np.pi, np.pi)
            m = cast.animate(clips, draw, yaw, anchor_xy, ta - start)
            on_grid, active = schedule(m, start, T)
            if not active.all():
                continue  # the chained clips did not cover the sequence (cannot happen with _choose_clips)
            J = cast.joints(on_grid, draw)
            pel = J[:, 0]
            if spec.camera == "follow" and i == 0:
                path, yaw_t = cast.follow_path(on_grid, draw)
                R, t = follow_camera(path, yaw_t, fps, int(rng.integers(1 << 31)), **dict(spec.camera_options))
            C_all = centers_of(R, t)
            score = _violations(pel, pelvis_paths, C_all, scene_bounds, _in_view(J, R, t, K, W, H))
            if spec.camera == "follow" and i == 0:
                score += _violations(C_all, [], None, scene_bounds, None)
            if best is None or score < best.score:
                best = _Candidate(on_grid, tuple(clips), draw, score)
                best_cam = (R, t)
            if score == 0:
                break
        if best is None:
            raise InputError(f"synthetic sequence {spec.name!r}: could not place person {i}")
        if best.score > 0:
            log.warning("%s: person %d placed with %.0f rule violations (best of %d tries)", spec.name, i, best.score, tries)
        if spec.camera == "follow" and i == 0:
            R, t = best_cam
        m = cast.on_floor(best.motion, best.draw)
        people.append(Placed(f"person{i}", best.clips, best.draw, m, np.ones(T, bool)))
        pelvis_paths.append(cast.joints(m, best.draw)[:, 0])
    if R is None:
        raise InputError(f"synthetic sequence {spec.name!r}: no camera")
    return people, (R, t)


def make_camera(spec: SequenceSpec, seed: int) -> tuple[np.ndarray, np.ndarray] | None:
    """The trajectory of cameras that do not depend on the people (None for ``follow``)."""
    if spec.camera == "follow":
        return None
    opts = dict(spec.camera_options)
    if spec.camera == "tum" and "path" not in opts:
        raise ConfigError(f"synthetic sequence {spec.name!r}: camera tum needs camera_options.path (a TUM groundtruth.txt)")
    return make_trajectory(spec.camera, spec.frames, spec.fps, seed, **opts)


# --------------------------------------------------------------------------------------------
# Rendering and measuring
# --------------------------------------------------------------------------------------------


@dataclass
class Rendered:
    """Per-frame measurements of the rendered people (P people, T frames)."""

    visible_px: np.ndarray  # (P, T) pixels where the person is the visible surface
    own_px: np.ndarray  # (P, T) pixels of the person's silhouette without other objects
    boxes: np.ndarray  # (P, T, 4) amodal boxes (projected mesh, clipped to the image); 0 = not in view
    kp_vis: np.ndarray  # (P, T, 17) keypoint visibility classes (upstream.OUTSIDE ...)
    render_s: float = 0.0


def mesh_box(uv: np.ndarray, width: int, height: int) -> np.ndarray:
    """Box (4,) of projected points (N, 2) clipped to the image; zeros when it misses the image."""
    x0, y0 = np.clip(uv.min(0), 0, [width, height])
    x1, y1 = np.clip(uv.max(0), 0, [width, height])
    if x1 - x0 < 1 or y1 - y0 < 1:
        return np.zeros(4)
    return np.array([x0, y0, x1, y1])


def render_frames(spec: SequenceSpec, body, people: list[Person], R: np.ndarray, t: np.ndarray, bf: BodyFrames,
                  out_dir: Path, rng: np.random.Generator) -> Rendered:
    """Render every frame (scene, then the people z-tested against it), write ``out_dir/000001.jpg``
    ... and measure what the upstream simulation needs."""
    T, P, W, H, K = spec.frames, len(people), spec.width, spec.height, spec.intrinsics
    scene = make_scene(spec.scene_seed, spec.texture)
    faces = body.faces.cpu().numpy()
    parts = part_labels(body.weights.cpu().numpy()) if hasattr(body, "weights") else np.zeros(int(faces.max()) + 1, int)
    pal_rng = np.random.default_rng([spec.seed, 7])
    colors = [face_colors(parts, faces, palette(pal_rng)) for _ in people]
    res = Rendered(np.zeros((P, T)), np.zeros((P, T)), np.zeros((P, T, 4)), np.zeros((P, T, 17), np.int8))
    kp_c = up.to_camera(R, t, bf.keypoints) if P else np.zeros((0, T, 17, 3))
    kp_uv = up.project_points(kp_c, K)
    light = LIGHT_WORLD / np.linalg.norm(LIGHT_WORLD)
    out_dir.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    verts = people_vertices(body, people)
    for k in progress(range(T), desc=f"render {spec.name}", total=T, unit="frame"):
        img, depth = render(scene, K, R[k], t[k], W, H)
        cam = [v[k] @ R[k].T.astype(np.float32) + t[k].astype(np.float32) if p.active[k] else None for v, p in zip(verts, people)]
        ras = rasterize(cam, faces, K, W, H)
        img, ids, depth = composite(img, depth, ras, cam, faces, colors, R[k] @ light)
        if P:
            res.visible_px[:, k] = np.bincount(ids[ids >= 0].astype(np.int64), minlength=P)[:P]
            res.own_px[:, k] = ras.coverage
        for p, v in enumerate(cam):
            if v is None:
                continue
            front = v[:, 2] > 0.05
            if front.any():
                res.boxes[p, k] = mesh_box(up.project_points(v[front], K), W, H)
            res.kp_vis[p, k] = up.keypoint_visibility(kp_uv[p, k], kp_c[p, k, :, 2], p, ids, depth, W, H)
        if spec.image_noise > 0:
            noisy = img + rng.standard_normal(img.shape, dtype=np.float32) * np.float32(spec.image_noise)
            img = np.clip(noisy, 0, 255).astype(np.uint8)
        path = out_dir / frame_name(k, spec.image_format)
        opts = [cv2.IMWRITE_JPEG_QUALITY, int(spec.jpeg_quality)] if spec.image_format == "jpg" else []
        if not cv2.imwrite(str(path), img[..., ::-1], opts):
            raise OSError(f"{path}: could not write the frame")
    res.render_s = time.perf_counter() - t0
    return res


def frame_name(k: int, ext: str = "jpg") -> str:
    """File name of frame ``k`` (0-based): ``000001.jpg`` ..."""
    return f"{k + 1:06d}.{ext}"


# --------------------------------------------------------------------------------------------
# The whole sequence
# --------------------------------------------------------------------------------------------


def generator_body():
    """The body model the generator animates and draws: anny (the shipped clips are fitted to it)."""
    return load_body_model({"backend": "anny", "dtype": "float32"})


def generate(spec: SequenceSpec, out_dir: str | os.PathLike, overwrite: bool = False, clips_file: str | None = None) -> dict[str, Any]:
    """Render ``spec`` and write its generic-layout folder ``out_dir`` (see the module docstring).

    ``clips_file`` replaces the shipped clip store (``truth: body``) or skeleton store
    (``truth: skeleton``).

    The files are written into a temporary sibling folder that replaces ``out_dir`` at the end
    (``slahmr._util.atomic_dir``; an existing non-empty ``out_dir`` needs ``overwrite``).
    Returns a summary (counts, seconds).
    """
    t_start = time.perf_counter()
    out_dir = Path(out_dir)
    if out_dir.exists() and any(out_dir.iterdir()) and not overwrite:
        raise InputError(f"{out_dir}: exists and is not empty (pass overwrite to replace it)")
    ss = np.random.SeedSequence([GENERATOR_VERSION, spec.seed])
    r_people, r_cam, r_image, r_up = (np.random.default_rng(s) for s in ss.spawn(4))
    body = generator_body()
    cams = make_camera(spec, int(r_cam.integers(1 << 31)))
    scene = make_scene(spec.scene_seed, spec.texture)
    cast = make_cast(spec, body, clips_file)
    placed, (R, t) = place_people(spec, cast, r_people, cams, scene.bounds)
    truth: Truth = cast.truth(placed)
    people = truth.drawn
    T, P, W, H, K = spec.frames, len(people), spec.width, spec.height, spec.intrinsics
    bf = BodyFrames(truth.joints, truth.keypoints, truth.pelvis)
    with atomic_dir(out_dir) as tmp:
        paths = GenericPaths(tmp)
        rend = render_frames(spec, body, people, R, t, bf, paths.frames, r_image)
        names = [frame_name(k, spec.image_format) for k in range(T)]

        # ground truth
        kp_c = up.to_camera(R, t, bf.keypoints) if P else np.zeros((0, T, 17, 3))
        kp_uv = up.project_points(kp_c, K)
        kp_in = up.in_image(kp_uv, kp_c[..., 2], W, H)
        active = np.stack([p.active for p in people]) if P else np.zeros((0, T), bool)
        valid = active & (kp_in.sum(-1) >= 6)
        gt_kp = np.concatenate([kp_uv, kp_in[..., None].astype(float)], -1) * kp_in[..., None]
        gt = GroundTruth(
            frame_index=np.arange(T), valid=valid, person_ids=tuple(p.name for p in people),
            joints_world=bf.joints * active[..., None, None], keypoints2d=gt_kp, boxes=rend.boxes,
            floor_plane=np.array([0.0, 0.0, 1.0, 0.0]), statures=np.asarray(truth.heights, float), fps=spec.fps,
            world="synthetic scene: z up, metres, floor z = 0 (slahmr.synth.scene)",
        )
        write_gt_npz(paths.gt, gt)
        write_cameras_npz(paths.cameras_gt, R, t, np.tile(K, (T, 1)))

        # simulated tracker and detector
        noise = up.UpstreamNoise().scaled(spec.noise)
        det = up.detected_frames(r_up, rend.visible_px, rend.own_px, kp_in.sum(-1) if P else np.zeros((0, T)), W, H,
                                 up.Detection(), noise.miss_rate) & active
        box_h = rend.boxes[..., 3] - rend.boxes[..., 1]
        tracks = up.simulate_tracks(r_up, det, truth.root_orient, truth.pose_body, truth.tracker_pelvis, box_h, truth.heights,
                                    truth.mean_height, truth.J0_ref, R, t, K, W, H, noise, spec.fps)
        paths.track_preds.mkdir()
        counts = {}
        for p, tr in enumerate(tracks):
            if tr is None:
                continue
            kp = up.simulate_keypoints(r_up, kp_uv[p, tr.frames], rend.kp_vis[p, tr.frames], box_h[p, tr.frames], W, H, noise)
            write_track_preds(paths.track_preds, tr.tid, [names[k] for k in tr.frames], tr.root_orient, tr.body_pose,
                              tr.betas, tr.cam_trans, kp)
            counts[tr.tid] = int(tr.frames.size)
        write_shot_idcs(paths.shots, names, [0] * T)
        desc = {"generator": f"slahmr synth v{GENERATOR_VERSION}", "spec": spec.to_dict(), "people": truth.meta,
                "motion_licences": truth.licences}
        write_meta(paths.meta, spec.fps, json.dumps(desc, sort_keys=True))
    return {
        "name": spec.name, "frames": T, "people": P, "tracks": counts, "valid_frames": valid.sum(1).tolist(),
        "hidden_keypoints": int((rend.kp_vis == up.HIDDEN).sum()),
        "render_s": round(rend.render_s, 2), "render_ms_per_frame": round(1000 * rend.render_s / T, 1),
        "seconds": round(time.perf_counter() - t_start, 2), "out": str(out_dir),
    }
