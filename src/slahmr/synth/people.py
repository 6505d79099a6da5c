"""People of the synthetic sequences: retargeted mocap clips, re-shaped, placed on the floor, animated.

World: the scene's (z up, metres, floor z = 0). A *clip* is a motion of the clip store
(:mod:`slahmr.mocap.store`, written by ``slahmr mocap import``): SMPL-convention parameters of the
body model (``root_orient``, ``pose_body``, ``trans``, one ``shape``) in a z-up world with the floor
at z = 0, 30 fps. The clips shipped for the demo (``assets/synth/clips.h5``) are held-out
*validation* clips of the open motion prior (``docs/synth.md``).

A :class:`Person` is one clip (or several chained, :func:`chain_clips`) played with a shape drawn
from the body model's shape space (:func:`random_shape`):

1. **Re-shaping** (:func:`reshape_motion`): the clip was fitted with its own shape; with another
   shape the legs are longer or shorter, so the pelvis path (all three coordinates) is scaled by
   the ratio of the rest hip heights (strides scale with the legs), then ``trans`` is rebuilt for
   the new shape's rest pelvis ``J0``.
2. **Placing** (:func:`place_motion`): a rotation about +z and a horizontal translation of the
   whole motion (``R' = Rz R``, ``pelvis' = Rz pelvis + d``).
3. **Floor** (:func:`floor_offsets`): the lowest mesh vertex per frame; the 10th percentile over
   the frames (every gait has stance frames) is moved to z = 0.
4. **Timing**: the clip's frame 0 plays at sequence frame ``start`` (may be negative); the person
   is *active* on the frames the clip covers and absent elsewhere (entering / leaving the scene).
"""

from __future__ import annotations

import functools
import logging
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np
import torch
from scipy.spatial.transform import Rotation

from .. import InputError
from ..body.base import BodyModel
from ..evaluation.body_size import rest_stature
from ..mocap.store import read_store

log = logging.getLogger(__name__)

CLIPS_FILE = "clips.h5"
# the clips the demo animates: validation clips of the open motion prior (priors/data.py rule)
CLIP_KINDS = {
    "dataset-2_walk_normal_006": "walk",
    "dataset-2_run_normal_006": "run",
    "dataset-2_walk-turn-left_normal_006": "turn",
    "131_01": "stop",  # CMU "Start Walk Stop" (Michael Jackson styled: also kneels and raises an arm)
}
HIP_JOINTS = (1, 2)


@dataclass(frozen=True)
class Clip:
    """One motion of the clip store (z-up world, floor z = 0)."""

    name: str
    root_orient: np.ndarray  # (L, 3) axis-angle
    pose_body: np.ndarray  # (L, 21, 3)
    trans: np.ndarray  # (L, 3) metres
    shape: np.ndarray  # (S,) the shape the clip was fitted with
    fps: float
    licence: str = ""
    source: str = ""

    def __len__(self) -> int:
        return len(self.trans)


def clips_path() -> Path:
    """The shipped clip store (package data)."""
    return Path(str(resources.files("slahmr").joinpath("assets", "synth", CLIPS_FILE)))


@functools.lru_cache(maxsize=4)
def load_clips(path: str | None = None) -> dict[str, Clip]:
    """All clips of a clip store (default: the shipped one), by name. Cached per path."""
    p = Path(path) if path else clips_path()
    if not p.is_file():
        raise InputError(f"{p}: clip store not found (the demo's clips ship with the package: reinstall slahmr)")
    store = read_store(p)
    out = {}
    for name in store.names:
        c, row = store.clip(name), store.row(name)
        out[name] = Clip(
            name, np.asarray(c["root_orient"], np.float64), np.asarray(c["pose_body"], np.float64),
            np.asarray(c["trans"], np.float64), np.asarray(c["shape"], np.float64), float(row["fps"]),
            str(row["licence"]), str(row["source"]),
        )
    return out


def get_clip(name: str, path: str | None = None) -> Clip:
    clips = load_clips(path)
    if name not in clips:
        raise InputError(f"no clip {name!r} in {path or clips_path()}; known: {sorted(clips)}")
    return clips[name]


# --------------------------------------------------------------------------------------------
# Motions (numpy, float64)
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Motion:
    """SMPL-convention parameters over L frames for one shape (z-up world)."""

    root_orient: np.ndarray  # (L, 3)
    pose_body: np.ndarray  # (L, 21, 3)
    trans: np.ndarray  # (L, 3)

    def __len__(self) -> int:
        return len(self.trans)

    def take(self, idx: np.ndarray) -> Motion:
        return Motion(self.root_orient[idx], self.pose_body[idx], self.trans[idx])


def as_f64(x) -> torch.Tensor:
    return torch.as_tensor(np.asarray(x), dtype=torch.float64)


def rest_pelvis(body: BodyModel, shape: np.ndarray) -> np.ndarray:
    """``J0(shape)`` (3,): the rest pelvis, the point ``root_orient`` rotates about."""
    with torch.no_grad():
        return body.rest_joints(as_f64(shape).to(model_dtype(body)))[0].double().numpy()


def hip_height(body: BodyModel, shape: np.ndarray) -> float:
    """Height of the rest hip joints above the rest feet (ankles), metres: the leg length."""
    with torch.no_grad():
        J = body.rest_joints(as_f64(shape).to(model_dtype(body))).double().numpy()
    return float(J[list(HIP_JOINTS), 1].mean() - J[[7, 8], 1].mean())


def rest_height(body: BodyModel, shape: np.ndarray) -> float:
    """Stature (m) of the rest mesh of ``shape`` (:func:`slahmr.evaluation.body_size.rest_stature`)."""
    return float(rest_stature(body, shape))


def model_dtype(body: BodyModel) -> torch.dtype:
    for b in body.buffers():
        if b.is_floating_point():
            return b.dtype
    return torch.float32


def reshape_motion(clip: Clip, shape: np.ndarray, body: BodyModel) -> Motion:
    """The clip's motion for another ``shape``: the pelvis path scaled by the leg-length ratio."""
    J0_clip, J0_new = rest_pelvis(body, clip.shape), rest_pelvis(body, shape)
    k = hip_height(body, shape) / hip_height(body, clip.shape)
    pelvis = clip.trans + J0_clip
    return Motion(clip.root_orient.copy(), clip.pose_body.copy(), k * pelvis - J0_new)


def place_motion(m: Motion, J0: np.ndarray, yaw: float, offset) -> Motion:
    """Rotate the whole motion by ``yaw`` (radians) about +z and shift it by ``offset`` (x, y)."""
    Rz = Rotation.from_rotvec([0.0, 0.0, float(yaw)])
    root = (Rz * Rotation.from_rotvec(m.root_orient)).as_rotvec()
    d = np.array([float(offset[0]), float(offset[1]), 0.0])
    trans = Rz.apply(m.trans + J0) + d - J0
    return Motion(root, m.pose_body, trans)


def heading(m: Motion) -> np.ndarray:
    """Facing direction on the floor (L,) radians (yaw of the body's +z axis; yaw 0 = +y)."""
    fwd = Rotation.from_rotvec(m.root_orient).apply([0.0, 0.0, 1.0])
    return np.arctan2(-fwd[:, 0], fwd[:, 1])


def blend_rotvecs(a: np.ndarray, b: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Per-row slerp from ``a`` to ``b`` (N, ..., 3) axis-angle with weights ``w`` (N,)."""
    shp = a.shape
    ra, rb = Rotation.from_rotvec(a.reshape(-1, 3)), Rotation.from_rotvec(b.reshape(-1, 3))
    ww = np.repeat(np.asarray(w, float), int(np.prod(shp[1:-1], dtype=int)) if len(shp) > 2 else 1)
    rel = (ra.inv() * rb).as_rotvec() * ww[:, None]
    return (ra * Rotation.from_rotvec(rel)).as_rotvec().reshape(shp)


def smoothstep_weights(blend: int) -> np.ndarray:
    """Cross-fade weights (blend,) at the frame centres, smoothstep-shaped."""
    w = (np.arange(blend) + 0.5) / blend
    return w * w * (3 - 2 * w)


def chain(motions: list, blend: int, heading, pivot, place, mix, concat):
    """Play motions one after another (any motion type with ``take`` and ``len``): each next one is
    turned (``place(m, yaw, (0, 0))``) and shifted (``place(m, 0, xy)``) so that its first frame
    continues the previous one's frame ``-blend`` (``pivot(m)`` (L, 3) on the floor and
    ``heading(m)`` (L,)), then the ``blend`` overlapping frames are cross-faded (``mix(a, b, w)``).

    Returns a motion of ``sum(len) - blend * (len(motions) - 1)`` frames.
    """
    out = motions[0]
    for nxt in motions[1:]:
        if len(out) <= blend or len(nxt) <= blend:
            raise ValueError(f"clips must be longer than the blend ({blend} frames)")
        k = len(out) - blend
        dyaw = heading(out)[k] - heading(nxt)[0]
        moved = place(nxt, dyaw, (0.0, 0.0))
        shift = (pivot(out)[k] - pivot(moved)[0])[:2]
        moved = place(moved, 0.0, shift)
        w = smoothstep_weights(blend)
        head, tail = out.take(np.arange(k, len(out))), moved.take(np.arange(blend))
        out = concat([out.take(np.arange(k)), mix(head, tail, w), moved.take(np.arange(blend, len(moved)))])
    return out


def _mix_motions(head: Motion, tail: Motion, w: np.ndarray) -> Motion:
    return Motion(
        blend_rotvecs(head.root_orient, tail.root_orient, w),
        blend_rotvecs(head.pose_body, tail.pose_body, w),
        head.trans * (1 - w[:, None]) + tail.trans * w[:, None],
    )


def _concat_motions(parts: list[Motion]) -> Motion:
    return Motion(*(np.concatenate([getattr(p, k) for p in parts]) for k in ("root_orient", "pose_body", "trans")))


def chain_clips(motions: list[Motion], J0: np.ndarray, blend: int = 10) -> Motion:
    """Play body-model motions one after another (:func:`chain`): the pelvis position on the floor
    and the body heading continue, the overlap is cross-faded (slerp of every rotation, linear
    pelvis, smoothstep weights)."""
    return chain(motions, blend, heading, lambda m: m.trans, lambda m, yaw, off: place_motion(m, J0, yaw, off),
                 _mix_motions, _concat_motions)


# --------------------------------------------------------------------------------------------
# People in a sequence
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Person:
    """One animated person over the T frames of a sequence (world frame, z up)."""

    name: str
    clips: tuple[str, ...]
    shape: np.ndarray  # (S,)
    root_orient: np.ndarray  # (T, 3); frames outside ``active`` hold the nearest active value
    pose_body: np.ndarray  # (T, 21, 3)
    trans: np.ndarray  # (T, 3)
    active: np.ndarray  # (T,) bool: the person is in the scene

    @property
    def T(self) -> int:
        return len(self.active)


def random_shape(rng: np.random.Generator, num_shape: int, std: float = 1.0, clip: float = 1.7) -> np.ndarray:
    """A shape from the body model's standardised shape space: N(0, std^2), clipped to ±clip."""
    return np.clip(rng.normal(0.0, std, num_shape), -clip, clip)


def schedule(motion: Motion, start: int, n_frames: int) -> tuple[Motion, np.ndarray]:
    """Lay ``motion`` (frame 0 at sequence frame ``start``) onto ``n_frames`` sequence frames.

    Returns the motion on the sequence grid (frames outside the clip hold its nearest frame) and
    the active mask (T,).
    """
    idx = np.arange(n_frames) - int(start)
    active = (idx >= 0) & (idx < len(motion))
    return motion.take(np.clip(idx, 0, len(motion) - 1)), active


def lowest_points(body: BodyModel, m: Motion, shape: np.ndarray) -> np.ndarray:
    """Lowest mesh vertex height (L,) per frame, metres."""
    return motion_vertices(body, m, shape)[..., 2].min(-1).astype(np.float64)


def floor_offsets(lowest: np.ndarray, q: float = 10.0) -> float:
    """The height to subtract so that the ``q``-th percentile of the lowest points is on the floor."""
    return float(np.percentile(lowest, q))


def animate(body: BodyModel, clip_names: list[str], shape: np.ndarray, yaw: float, anchor_xy, anchor_clip_frame: int,
            clips_file: str | None = None, blend: int = 10) -> Motion:
    """Chain the clips, re-shape them and place the result so that clip frame ``anchor_clip_frame``
    has its pelvis at ``anchor_xy`` and the body heading ``yaw`` (floor not yet fixed)."""
    J0 = rest_pelvis(body, shape)
    motions = [reshape_motion(get_clip(c, clips_file), shape, body) for c in clip_names]
    m = chain_clips(motions, J0, blend) if len(motions) > 1 else motions[0]
    a = int(np.clip(anchor_clip_frame, 0, len(m) - 1))
    m = place_motion(m, J0, yaw - heading(m)[a], (0.0, 0.0))
    p = m.trans[a] + J0
    return place_motion(m, J0, 0.0, (anchor_xy[0] - p[0], anchor_xy[1] - p[1]))


def on_floor(body: BodyModel, m: Motion, shape: np.ndarray) -> Motion:
    """``m`` moved vertically so that the 10th percentile of its lowest mesh points is at z = 0."""
    lo = lowest_points(body, m, shape)
    return Motion(m.root_orient, m.pose_body, m.trans - np.array([0.0, 0.0, floor_offsets(lo)]))


def motion_joints(body: BodyModel, m: Motion, shape: np.ndarray) -> np.ndarray:
    """The 22 joints (L, 22, 3) of a motion (fast path)."""
    dt = model_dtype(body)
    with torch.no_grad():
        return body.joints(as_f64(m.root_orient).to(dt), as_f64(m.pose_body).to(dt), as_f64(m.trans).to(dt), as_f64(shape).to(dt)).double().numpy()


@dataclass(frozen=True)
class BodyFrames:
    """Body-model outputs of P people over T frames (world, metres)."""

    joints: np.ndarray  # (P, T, 22, 3)
    keypoints: np.ndarray  # (P, T, 17, 3) COCO-17
    pelvis: np.ndarray  # (P, T, 3)


def body_frames(body: BodyModel, people: list[Person]) -> BodyFrames:
    """Joints and COCO-17 keypoints of every person and frame (fast paths, no skinning)."""
    dt = model_dtype(body)
    J, K = [], []
    with torch.no_grad():
        for p in people:
            args = (as_f64(p.root_orient).to(dt), as_f64(p.pose_body).to(dt), as_f64(p.trans).to(dt), as_f64(p.shape).to(dt))
            J.append(body.joints(*args).double().numpy())
            K.append(body.keypoints(*args).double().numpy())
    joints = np.stack(J) if J else np.zeros((0, 0, 22, 3))
    kps = np.stack(K) if K else np.zeros((0, 0, 17, 3))
    return BodyFrames(joints, kps, joints[:, :, 0] if len(J) else np.zeros((0, 0, 3)))


def motion_vertices(body: BodyModel, m: Motion, shape: np.ndarray, batch: int = 32) -> np.ndarray:
    """Mesh vertices (L, V, 3) float32 of a motion, skinned in batches of frames (the rest mesh of
    the shape is built once per batch)."""
    dt = model_dtype(body)
    out = []
    with torch.no_grad():
        s = as_f64(shape).to(dt)
        for a in range(0, len(m), batch):
            sl = slice(a, a + batch)
            v = body.forward(as_f64(m.root_orient[sl]).to(dt), as_f64(m.pose_body[sl]).to(dt), as_f64(m.trans[sl]).to(dt), s,
                             keypoints=False, vertices=True).vertices
            out.append(v.float().numpy())
    return np.concatenate(out)


def people_vertices(body: BodyModel, people: list[Person]) -> list[np.ndarray]:
    """Vertices (T, V, 3) float32 of every person over the whole sequence."""
    return [motion_vertices(body, Motion(p.root_orient, p.pose_body, p.trans), p.shape) for p in people]
