"""The independent ground truth of the synthetic sequences (``truth: skeleton``, docs/synth.md).

With ``truth: body`` the generator draws its people, their joints, keypoints and tracker with the
body model the fits use; here everything that is scored comes from a **motion-capture skeleton**
(BVH), so that a fit cannot look right only because it shares the generator's body model:

* **Joints** (:func:`map_joints`): the 22 SMPL-order joints of the BVH skeleton, mapped by the
  retargeting's joint map (:mod:`slahmr.mocap.sources`: hips, knees, ankles, toe bases, shoulders,
  elbows, wrists, neck, head are BVH joints); pelvis and spine1-3 on the BVH spine polyline at the
  arc-length fractions of the SMPL rest skeleton (:func:`slahmr.mocap.retarget.spine_targets`); the
  collars at the rig's shoulder-girdle joints (:data:`EXTRA_JOINTS`).
* **Size** (:func:`native_stature`, :func:`draw_stature`): the skeleton is scaled uniformly to a
  stature drawn from adult height statistics (ANSUR II, :data:`STATURE_M`). Stature is the height
  of the vertex standing: the head joint's height at the store's *neutral* frame (the performer
  standing still) plus the head model's vertex offset (:data:`HEAD_LANDMARKS`) -- the head joint
  is not the top of the head.
* **Keypoints** (:func:`coco_keypoints`): COCO-17 from this skeleton: limb keypoints are its
  joints, nose / eyes / ears a head model in the head's frame (:data:`HEAD_LANDMARKS`).
* **Tracker parameters** (:func:`smpl_parameters`): SMPL-convention rotations of a canonical
  SMPL-like rest skeleton (the SMPL neutral rest bone directions, :data:`SMPL_REST_OFFSETS`, with
  this skeleton's bone lengths): limbs follow the skeleton's bone directions exactly, with their
  twists from the BVH segments; the axial segments (pelvis, spine, neck, head) take the BVH
  segments' rotations, calibrated so that the neutral frame is the SMPL rest posture.

The BVH clips ship in ``assets/synth/skeletons.h5`` (schema ``synth_skeletons``, written by
:func:`write_skeletons`; ``slahmr synth skeletons``). Positions here are metres in the scene
world (z up, the capture's floor at z = 0).
"""

from __future__ import annotations

import functools
import logging
from collections.abc import Sequence
from dataclasses import dataclass, replace
from importlib import resources
from pathlib import Path

import numpy as np
import torch
from scipy.spatial.transform import Rotation

from .. import InputError, artifacts
from ..body.convention import SMPL_J0, SMPL_REST_OFFSETS, smpl_rest_joints
from ..body.kinematics import forward_kinematics
from ..body.skeleton import COCO17, NUM_JOINTS, SMPL_JOINTS, SMPL_PARENTS
from ..geometry import rotation_between, rotmat_to_rotvec, rotvec_to_rotmat
from ..mocap.bvh import BvhMotion, BvhSkeleton, fk_local, read_bvh
from ..mocap.ik import align_to_source, init_pose
from ..mocap.resample import (
    resample_linear,
    resample_positions,
    resample_rotations,
    snap_fps,
)
from ..mocap.retarget import DIRECT, FREE, SPINE, SPINE_CHAIN, up_to_z
from ..mocap.retarget import spine_targets as _spine_targets
from ..mocap.sources import KNOWN, SourceSet, detect, labels_for
from .people import blend_rotvecs

log = logging.getLogger(__name__)

STEP = "synth_skeletons"
SKELETONS_FILE = "skeletons.h5"
J = {n: i for i, n in enumerate(SMPL_JOINTS)}

# Adult stature (m): ANSUR II, the 2012 Anthropometric Survey of U.S. Army Personnel (Gordon et al. 2014,
# NATICK/TR-15/007), stature mean and standard deviation of 4,082 men and 1,986 women.
STATURE_M = {"male": (1.756, 0.0686), "female": (1.629, 0.0640)}
STATURE_CLIP_SD = 2.0  # draws beyond +-2 SD are clipped

# Head model, in the head's canonical frame (x left, y up, z forward; origin the skeleton's head
# joint, metres at the skeleton's native size; scaled with the skeleton). The Bandai-Namco rig's
# Head joint sits in the middle of the neck (6.5 cm above its Neck joint, 10 cm above the shoulder
# joints), taken 6 cm below the ear canal (tragion); tragion to vertex 13 cm, head breadth 15 cm,
# pupils 6.4 cm apart, 2.5 cm above and 8 cm in front of the tragion, nose tip 1.5 cm below the
# tragion and 10.5 cm in front of it.
HEAD_LANDMARKS = {
    "nose": (0.0, 0.045, 0.105),
    "left_eye": (0.032, 0.085, 0.080),
    "right_eye": (-0.032, 0.085, 0.080),
    "left_ear": (0.075, 0.060, -0.005),
    "right_ear": (-0.075, 0.060, -0.005),
    "vertex": (0.0, 0.190, 0.0),
}
# per source set: the BVH joint placed at each SMPL collar, and the BVH segment whose rotation drives
# each axial SMPL joint (the segment the SMPL joint's own body part lies on)
EXTRA_JOINTS = {"bandai-namco": {"left_collar": "Shoulder_L", "right_collar": "Shoulder_R"}}
AXIAL_SEGMENTS = {"bandai-namco": {"pelvis": "Hips", "spine1": "Spine", "spine2": "Spine", "spine3": "Chest",
                                   "neck": "Neck", "head": "Head"}}  # fmt: skip
AXIAL = tuple(J[n] for n in ("pelvis", "spine1", "spine2", "spine3", "neck", "head"))
LIMBS = tuple(j for j in range(1, NUM_JOINTS) if j not in AXIAL)  # hips ... feet, collars ... wrists
LIMB_CHILD = {j: SMPL_PARENTS.index(j) for j in LIMBS if j in SMPL_PARENTS}  # the one bone each non-leaf limb joint drives


def canonical_rest(bone_lengths: np.ndarray) -> np.ndarray:
    """The canonical SMPL-like rest skeleton (22, 3) of a person: SMPL's rest bone directions with
    the person's ``bone_lengths`` (22,) (entry 0 unused), the pelvis at :data:`SMPL_J0`."""
    d = SMPL_REST_OFFSETS / np.maximum(np.linalg.norm(SMPL_REST_OFFSETS, axis=1, keepdims=True), 1e-12)
    out = np.zeros((NUM_JOINTS, 3))
    out[0] = SMPL_J0
    for j in range(1, NUM_JOINTS):
        out[j] = out[SMPL_PARENTS[j]] + float(bone_lengths[j]) * d[j]
    return out


def bone_lengths(joints: np.ndarray) -> np.ndarray:
    """Median distance (22,) of every joint to its SMPL parent over the frames of ``joints`` (T, 22, 3)."""
    par = [max(p, 0) for p in SMPL_PARENTS]
    return np.median(np.linalg.norm(joints - joints[:, par], axis=-1), axis=0)


# --------------------------------------------------------------------------------------------
# The store of BVH clips
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class SkeletonClip:
    name: str
    motion: BvhMotion
    content: str = ""
    style: str = ""
    licence: str = ""
    source: str = ""

    def __len__(self) -> int:
        return self.motion.num_frames


@dataclass(frozen=True)
class SkeletonStore:
    """A read ``synth_skeletons`` file: one skeleton, its clips, the joint map, the neutral frame."""

    path: Path
    source: SourceSet  # unit_m and up as the file says
    clips: dict[str, SkeletonClip]
    neutral: tuple[str, int]
    licence: str
    attribution: str

    def clip(self, name: str) -> SkeletonClip:
        if name not in self.clips:
            raise InputError(f"no skeleton clip {name!r} in {self.path}; known: {sorted(self.clips)}")
        return self.clips[name]


def skeletons_path() -> Path:
    """The shipped skeleton store (package data)."""
    return Path(str(resources.files("slahmr").joinpath("assets", "synth", SKELETONS_FILE)))


def _source_set(name: str) -> SourceSet:
    for s in KNOWN:
        if s.name == name and name in EXTRA_JOINTS:
            return s
    raise InputError(f"skeleton source set {name!r}: the skeleton truth knows {sorted(EXTRA_JOINTS)}")


def write_skeletons(out: str | Path, files: Sequence[str | Path], neutral: tuple[str, int], source: SourceSet | None = None) -> Path:
    """Write the BVH ``files`` (one skeleton, e.g. Bandai-Namco's) into a ``synth_skeletons`` store.

    ``neutral`` names a clip (file stem) and frame where the performer stands still, upright and
    looking ahead. Every file must have the same skeleton (joints, parents, channels and bone
    lengths: the native stature is measured once, on the neutral frame).
    """
    motions = [read_bvh(f) for f in files]
    names = [Path(f).stem for f in files]
    if len(set(names)) != len(names):
        raise InputError(f"clip names used twice: {sorted({n for n in names if names.count(n) > 1})}")
    sk = motions[0].skeleton
    src = source or detect(sk.names, str(files[0]))
    _source_set(src.name)

    def bones(m: BvhMotion) -> np.ndarray:  # median length of each joint's bone over the clip
        return np.median(np.linalg.norm(m.local_translations(), axis=-1), axis=0)

    ref = bones(motions[0])
    fixed = np.linalg.norm(motions[0].local_translations(), axis=-1).std(0) < 1e-3  # not the moving root
    for f, m in zip(files, motions):
        o = m.skeleton
        same = o.names == sk.names and o.parents == sk.parents and o.channels == sk.channels and o.end_parents == sk.end_parents
        if not same or not np.allclose(bones(m)[fixed], ref[fixed], atol=1e-2):
            raise InputError(f"{f}: its skeleton (joints, channels or bone lengths) differs from {files[0]}'s; a store holds one skeleton")
    if neutral[0] not in names or not 0 <= int(neutral[1]) < motions[names.index(neutral[0])].num_frames:
        raise InputError(f"neutral frame {neutral}: not a clip and frame of the files")
    labels = [labels_for(src, f) for f in files]
    data = {
        "skeleton/names": list(sk.names),
        "skeleton/parents": np.asarray(sk.parents, np.int32),
        "skeleton/offsets": np.asarray(sk.offsets, np.float64),
        "skeleton/channels": [" ".join(c) for c in sk.channels],
        "skeleton/end_parents": np.asarray(sk.end_parents, np.int32),
        "skeleton/end_offsets": np.asarray(sk.end_offsets, np.float64).reshape(-1, 3),
        "index/name": names,
        "index/source": [str(Path(f).name) for f in files],
        "index/licence": [src.licence] * len(files),
        "index/content": [lab.content for lab in labels],
        "index/style": [lab.style for lab in labels],
        "index/fps": np.array([snap_fps(m.fps) for m in motions]),
        "index/frames": np.array([m.num_frames for m in motions], np.int64),
    }
    for n, m in zip(names, motions):
        data[f"clips/{n}/values"] = m.values.astype(np.float32)
    attrs = {"source_set": src.name, "unit_m": float(src.unit_m), "up": src.up,
             "neutral": {"clip": neutral[0], "frame": int(neutral[1])}, "licence": src.licence, "attribution": src.attribution}
    return artifacts.write(out, STEP, data, attrs, inputs={f"source{i}": f for i, f in enumerate(files)})


@functools.lru_cache(maxsize=4)
def load_skeletons(path: str | None = None) -> SkeletonStore:
    """The skeleton store ``path`` (default: the shipped one), validated. Cached per path."""
    p = Path(path) if path else skeletons_path()
    if not p.is_file():
        raise InputError(f"{p}: skeleton store not found (it ships with the package: reinstall slahmr)")
    a = artifacts.read(p, STEP)
    ch = tuple(tuple(str(c).split()) for c in a["skeleton/channels"])
    sk = BvhSkeleton(
        names=tuple(str(n) for n in a["skeleton/names"]), parents=tuple(int(x) for x in a["skeleton/parents"]),
        offsets=np.asarray(a["skeleton/offsets"], np.float64), channels=ch,
        end_parents=tuple(int(x) for x in a["skeleton/end_parents"]), end_offsets=np.asarray(a["skeleton/end_offsets"], np.float64),
    )
    n_ch = sum(len(c) for c in ch)
    clips = {}
    for i, name in enumerate(str(n) for n in a["index/name"]):
        vals = np.asarray(a[f"clips/{name}/values"], np.float64)
        if vals.shape[1] != n_ch:
            raise InputError(f"{p}: clips/{name}/values has {vals.shape[1]} channels, the skeleton {n_ch}")
        m = BvhMotion(sk, vals, 1.0 / float(a["index/fps"][i]), source=name)
        clips[name] = SkeletonClip(name, m, str(a["index/content"][i]), str(a["index/style"][i]), str(a["index/licence"][i]), str(a["index/source"][i]))
    src = replace(_source_set(str(a.attrs["source_set"])), unit_m=float(a.attrs["unit_m"]), up=str(a.attrs["up"]))
    neu = a.attrs["neutral"]
    if neu["clip"] not in clips:
        raise InputError(f"{p}: the neutral clip {neu['clip']!r} is not in the file")
    return SkeletonStore(p, src, clips, (str(neu["clip"]), int(neu["frame"])), str(a.attrs["licence"]), str(a.attrs["attribution"]))


# --------------------------------------------------------------------------------------------
# Rig motion: the BVH hierarchy's local transforms in the scene world
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class RigMotion:
    """The BVH hierarchy's motion over L frames, metres, z up. Joint 0's transform is relative to
    the world, every other joint's to its parent (``P_j = P_p + G_p t_j``, ``G_j = G_p R_j``)."""

    names: tuple[str, ...]
    parents: tuple[int, ...]
    rot: np.ndarray  # (L, J, 3, 3) local rotations
    trans: np.ndarray  # (L, J, 3) local translations

    def __len__(self) -> int:
        return len(self.rot)

    def take(self, idx) -> RigMotion:
        return replace(self, rot=self.rot[idx], trans=self.trans[idx])

    def world(self) -> tuple[np.ndarray, np.ndarray]:
        """Global rotations (L, J, 3, 3) and positions (L, J, 3) of the BVH joints."""
        return fk_local(self.rot, self.trans, self.parents)

    def index(self, name: str) -> int:
        return self.names.index(name)


def rig_motion(clip: SkeletonClip, source: SourceSet, fps: float = 30.0) -> RigMotion:
    """A clip of the store at ``fps`` (slerp / linear resampling of the local transforms), in metres
    with z up (the file's floor stays at z = 0)."""
    m = clip.motion
    R, t = m.local_rotations(), m.local_translations()
    src_fps = snap_fps(m.fps)
    if abs(src_fps - fps) > 1e-9:
        pos = resample_positions(m.num_frames, src_fps, fps)
        R, t = resample_rotations(R, pos), resample_linear(t, pos)
    A = up_to_z(source.up)
    t = t * source.unit_m
    R[:, 0] = A @ R[:, 0]
    t[:, 0] = t[:, 0] @ A.T
    return RigMotion(m.skeleton.names, m.skeleton.parents, R, t)


def place_rig(m: RigMotion, yaw: float, offset) -> RigMotion:
    """Rotate the whole motion by ``yaw`` (radians) about +z and shift it by ``offset`` (x, y)."""
    Rz = Rotation.from_rotvec([0.0, 0.0, float(yaw)]).as_matrix()
    rot, trans = m.rot.copy(), m.trans.copy()
    rot[:, 0] = Rz @ rot[:, 0]
    trans[:, 0] = trans[:, 0] @ Rz.T + np.array([float(offset[0]), float(offset[1]), 0.0])
    return replace(m, rot=rot, trans=trans)


def scale_rig(m: RigMotion, s: float) -> RigMotion:
    """The motion of the skeleton scaled by ``s`` about the world origin (the floor z = 0 stays)."""
    return replace(m, trans=m.trans * float(s))


def _hips(m: RigMotion, source: SourceSet) -> tuple[int, int]:
    return m.index(source.direct["left_hip"]), m.index(source.direct["right_hip"])


def rig_heading(m: RigMotion, source: SourceSet) -> np.ndarray:
    """Facing direction on the floor (L,) radians (yaw 0 = +y): perpendicular to the hip line."""
    _, P = m.world()
    l, r = _hips(m, source)
    left = P[:, l] - P[:, r]
    fwd = np.stack([left[:, 1], -left[:, 0]], -1)  # left x up (+z), on the floor
    return np.arctan2(-fwd[:, 0], fwd[:, 1])


def rig_pivot(m: RigMotion, source: SourceSet) -> np.ndarray:
    """The hip mid-point (L, 3)."""
    _, P = m.world()
    l, r = _hips(m, source)
    return 0.5 * (P[:, l] + P[:, r])


def blend_rigs(a: RigMotion, b: RigMotion, w: np.ndarray) -> RigMotion:
    """Per-frame cross-fade of two motions of equal length: slerp of every local rotation, linear
    translations, weights ``w`` (L,) from ``a`` (0) to ``b`` (1)."""
    rv = [Rotation.from_matrix(x.reshape(-1, 3, 3)).as_rotvec().reshape(x.shape[:-1]) for x in (a.rot, b.rot)]
    rot = Rotation.from_rotvec(blend_rotvecs(rv[0], rv[1], w).reshape(-1, 3)).as_matrix().reshape(a.rot.shape)
    trans = a.trans * (1 - w[:, None, None]) + b.trans * w[:, None, None]
    return replace(a, rot=rot, trans=trans)


def concat_rigs(parts: Sequence[RigMotion]) -> RigMotion:
    return replace(parts[0], rot=np.concatenate([p.rot for p in parts]), trans=np.concatenate([p.trans for p in parts]))


# --------------------------------------------------------------------------------------------
# Ground truth from the rig
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class MappedJoints:
    """The SMPL-order view of a rig motion (L frames)."""

    joints: np.ndarray  # (L, 22, 3) world, metres
    segments: np.ndarray  # (L, 22, 3, 3) world rotation of the BVH segment driving each SMPL joint
    spine: np.ndarray  # (L, K, 3) the BVH spine polyline from the hip mid-point to the neck joint
    kinds: np.ndarray  # (22,) int8: DIRECT (a BVH joint), SPINE (on the polyline), FREE (collars)


def map_joints(m: RigMotion, source: SourceSet) -> MappedJoints:
    """The 22 SMPL-order joints of a rig motion (module docstring) and their driving segments."""
    G, P = m.world()
    L = len(m)
    X = np.zeros((L, NUM_JOINTS, 3))
    S = np.tile(np.eye(3), (L, NUM_JOINTS, 1, 1))
    kinds = np.full(NUM_JOINTS, FREE, np.int8)
    for smpl, name in {**source.direct, **EXTRA_JOINTS[source.name]}.items():
        X[:, J[smpl]], S[:, J[smpl]] = P[:, m.index(name)], G[:, m.index(name)]
        kinds[J[smpl]] = DIRECT if smpl in source.direct else FREE
    for smpl, name in AXIAL_SEGMENTS[source.name].items():
        S[:, J[smpl]] = G[:, m.index(name)]
    hip_mid = 0.5 * (X[:, J["left_hip"]] + X[:, J["right_hip"]])
    poly = np.concatenate([hip_mid[:, None], P[:, [m.index(n) for n in source.spine]]], axis=1)
    spine_idx = [J[n] for n in SPINE_CHAIN[:-1]]  # pelvis, spine1, spine2, spine3
    X[:, spine_idx] = _spine_targets(poly, smpl_rest_joints())
    kinds[spine_idx] = SPINE
    return MappedJoints(X, S, poly, kinds)


def body_frame(joints: np.ndarray) -> np.ndarray:
    """Upright body frame (..., 3, 3) from SMPL-order joints (..., 22, 3): columns left (the
    horizontal hip line), up (+z), forward (left x up): the SMPL model axes of an upright person."""
    left = joints[..., J["left_hip"], :] - joints[..., J["right_hip"], :]
    left = left * np.array([1.0, 1.0, 0.0])
    left = left / np.linalg.norm(left, axis=-1, keepdims=True)
    up = np.broadcast_to(np.array([0.0, 0.0, 1.0]), left.shape)
    return np.stack([left, up, np.cross(left, up)], axis=-1)


@dataclass(frozen=True)
class Calibration:
    """Constants of one rig: per axial SMPL joint, ``C`` with ``G_smpl = G_segment C`` (22, 3, 3;
    identity for limbs), and the native stature (m)."""

    C: np.ndarray
    stature: float


@functools.lru_cache(maxsize=4)
def calibration(path: str | None = None) -> Calibration:
    """The rig's axial calibration and native stature from the store's neutral frame: there the
    pelvis, spine, neck and head take the upright body frame (:func:`body_frame`), i.e. the SMPL rest
    posture, and the stature is the vertex height (:func:`head_points`) above the floor."""
    store = load_skeletons(path)
    name, k = store.neutral
    mj = map_joints(rig_motion(store.clip(name), store.source).take(np.array([k])), store.source)
    F = body_frame(mj.joints[0])
    C = np.tile(np.eye(3), (NUM_JOINTS, 1, 1))
    for j in AXIAL:
        C[j] = mj.segments[0, j].T @ F
    vertex = head_points(mj.joints, mj.segments, C, 1.0)["vertex"][0]
    return Calibration(C, float(vertex[2]))


def head_frames(segments: np.ndarray, C: np.ndarray) -> np.ndarray:
    """The head's canonical frame (L, 3, 3) (columns left, up, forward) from the driving segments."""
    return segments[:, J["head"]] @ C[J["head"]]


def head_points(joints: np.ndarray, segments: np.ndarray, C: np.ndarray, scale: float) -> dict[str, np.ndarray]:
    """World positions (L, 3) of the head model's landmarks (:data:`HEAD_LANDMARKS`), the model
    scaled with the skeleton (``scale`` = the skeleton's scale from its native size)."""
    H = head_frames(segments, C)
    head = joints[:, J["head"]]
    return {k: head + float(scale) * (H @ np.asarray(v, float)) for k, v in HEAD_LANDMARKS.items()}


def coco_keypoints(joints: np.ndarray, head: dict[str, np.ndarray]) -> np.ndarray:
    """COCO-17 (L, 17, 3): limb keypoints at the skeleton's joints, the face from the head model."""
    out = np.zeros((len(joints), len(COCO17), 3))
    for i, name in enumerate(COCO17):
        out[:, i] = head[name] if name in head else joints[:, J[name]]
    return out


def draw_stature(rng: np.random.Generator) -> tuple[str, float]:
    """A sex (equal odds) and a stature (m) from :data:`STATURE_M`, clipped to +-:data:`STATURE_CLIP_SD`."""
    sex = "female" if rng.uniform() < 0.5 else "male"
    mu, sd = STATURE_M[sex]
    return sex, float(mu + sd * np.clip(rng.normal(), -STATURE_CLIP_SD, STATURE_CLIP_SD))


def mean_stature() -> float:
    """The population mean stature (both sexes, equal odds)."""
    return float(np.mean([mu for mu, _ in STATURE_M.values()]))


# --------------------------------------------------------------------------------------------
# The tracker's SMPL-convention parameters
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class SmplParams:
    """SMPL-convention parameters of a skeleton motion (world, z up)."""

    root_orient: np.ndarray  # (L, 3) axis-angle: SMPL model frame -> world
    pose_body: np.ndarray  # (L, 21, 3)
    trans: np.ndarray  # (L, 3): pelvis = SMPL_J0 + trans
    rest: np.ndarray  # (22, 3) the canonical rest skeleton the rotations apply to

    def joints(self) -> np.ndarray:
        """(L, 22, 3): the canonical rest skeleton posed with these parameters."""
        t = torch.from_numpy
        local = rotvec_to_rotmat(t(np.concatenate([self.root_orient[:, None], self.pose_body], 1)))
        _, P = forward_kinematics(local, t(self.rest), SMPL_PARENTS)
        return P.numpy() + self.trans[:, None]


def smpl_parameters(mj: MappedJoints, C: np.ndarray) -> SmplParams:
    """SMPL-convention rotations of the canonical rest skeleton (:func:`canonical_rest` of the
    skeleton's bone lengths) that pose it like the skeleton:

    1. limbs (hips, knees, ankles, toe bases, collars, shoulders, elbows, wrists) point their bones
       exactly along the skeleton's bones, with each segment's twist from its BVH segment: the
       retargeting's closed form (:func:`slahmr.mocap.ik.init_pose`) and source twists
       (:func:`slahmr.mocap.ik.align_to_source`) with this rest skeleton;
    2. the axial joints (pelvis, spine1-3, neck, head) take their BVH segments' rotations with the
       rig calibration ``C`` (:func:`calibration`): the neutral frame is SMPL's rest posture;
    3. ``trans`` puts the pelvis on the skeleton's pelvis (``pelvis = SMPL_J0 + trans``).
    """
    t = torch.from_numpy
    rest = canonical_rest(bone_lengths(mj.joints))
    X, S = t(mj.joints), t(mj.segments)
    local, _ = init_pose(t(rest), X, torch.ones(NUM_JOINTS, dtype=X.dtype))
    limbs = torch.zeros(NUM_JOINTS, dtype=torch.bool)
    limbs[list(LIMBS)] = True
    local = align_to_source(local, t(rest), S, limbs)
    G, _ = forward_kinematics(local, t(rest), SMPL_PARENTS)
    G = G.clone()
    for j, c in LIMB_CHILD.items():  # swing each limb exactly onto its bone (init_pose's regulariser leaves ~0.03 deg)
        v = (G[:, j] @ t(rest[c] - rest[j]))
        G[:, j] = rotation_between(v, X[:, c] - X[:, j]) @ G[:, j]
    G[:, list(AXIAL)] = S[:, list(AXIAL)] @ t(C[list(AXIAL)])
    par = [max(p, 0) for p in SMPL_PARENTS]
    local = G[:, par].transpose(-1, -2) @ G
    local[:, 0] = G[:, 0]
    rv = rotmat_to_rotvec(local).numpy()
    return SmplParams(rv[:, 0], rv[:, 1:], mj.joints[:, 0] - rest[0], rest)
