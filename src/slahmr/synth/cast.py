"""Who plays the people of a synthetic sequence, and the ground truth they give (``truth`` field).

A *cast* animates people for :func:`slahmr.synth.demo.place_people` and turns the placed people
into the :class:`Truth` that the renderer, the simulated upstream and the ground-truth files use:

* :class:`BodyCast` (``truth: body``): retargeted clips of the fits' body model (anny) with drawn
  shapes; joints and keypoints are the body model's own, the tracker's parameters the same poses in
  SMPL's convention (:func:`smpl_convention`), as a real tracker reports them.
* :class:`SkeletonCast` (``truth: skeleton``): motion-capture skeletons scaled to drawn statures
  (:mod:`slahmr.synth.skeleton`); the body model is only *drawn*, retargeted to the skeleton.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from .. import InputError
from ..body.convention import SMPL_J0
from ..mocap.retarget import SourceClip, mocap_params, retarget
from . import skeleton as sk
from .people import (
    CLIP_KINDS,
    Person,
    animate,
    as_f64,
    body_frames,
    chain,
    get_clip,
    heading,
    model_dtype,
    motion_joints,
    on_floor,
    random_shape,
    rest_height,
    rest_pelvis,
)
from .spec import SequenceSpec

log = logging.getLogger(__name__)

# clip choice weights by kind (people walk more than they run)
BODY_KIND_WEIGHTS = {"walk": 0.4, "turn": 0.3, "run": 0.15, "stop": 0.15}
SKELETON_KIND_WEIGHTS = {"walk": 0.4, "turn": 0.3, "run": 0.15, "action": 0.15}


@dataclass
class Placed:
    """One placed person: its clips, its body draw (a shape, or a sex and stature), its motion on
    the sequence grid (on the floor) and the frames it is in the scene."""

    name: str
    clips: tuple[str, ...]
    draw: Any
    motion: Any
    active: np.ndarray


@dataclass(frozen=True)
class Truth:
    """The people of a sequence (P people, T frames, world z up, metres)."""

    drawn: list[Person]  # the body-model people drawn into the frames
    joints: np.ndarray  # (P, T, 22, 3) ground-truth joints, SMPL order
    keypoints: np.ndarray  # (P, T, 17, 3) ground-truth COCO-17 points
    root_orient: np.ndarray  # (P, T, 3) SMPL-convention world root orientation the tracker reports
    pose_body: np.ndarray  # (P, T, 21, 3) SMPL-convention body pose the tracker reports
    heights: np.ndarray  # (P,) statures, m
    mean_height: float  # the stature the tracker half assumes (m)
    J0_ref: np.ndarray  # (3,) the pelvis offset of the tracker's cam_trans convention (SMPL's mean J0)
    tracker_pelvis: np.ndarray  # (P, T, 3) world pelvis of the SMPL-convention parameters (J0_ref + transl)
    meta: list[dict]  # per person, for meta.json
    licences: list[str]

    @property
    def pelvis(self) -> np.ndarray:
        return self.joints[:, :, 0]


class BodyCast:
    """People of the body model the fits use (the generator's original ground truth)."""

    def __init__(self, spec: SequenceSpec, body, clips_file: str | None = None):
        self.spec, self.body, self.clips_file = spec, body, clips_file
        self.kind_weights = BODY_KIND_WEIGHTS
        self.kinds = CLIP_KINDS

    def length(self, name: str) -> int:
        return len(get_clip(name, self.clips_file))

    def draw(self, rng: np.random.Generator):
        return random_shape(rng, self.body.num_shape, self.spec.shape_std)

    def animate(self, clips, draw, yaw, anchor_xy, anchor_frame):
        return animate(self.body, clips, draw, yaw, anchor_xy, anchor_frame, self.clips_file)

    def joints(self, m, draw) -> np.ndarray:
        return motion_joints(self.body, m, draw)

    def follow_path(self, m, draw) -> tuple[np.ndarray, np.ndarray]:
        """The pelvis path (L, 3) and heading (L,) a follow camera keeps behind."""
        return m.trans + rest_pelvis(self.body, draw), heading(m)

    def on_floor(self, m, draw):
        return on_floor(self.body, m, draw)

    def truth(self, placed: list[Placed]) -> Truth:
        body = self.body
        people = [Person(p.name, p.clips, p.draw, p.motion.root_orient, p.motion.pose_body, p.motion.trans, p.active) for p in placed]
        bf = body_frames(body, people)
        mean = body.mean_shape().double().numpy()
        P, T = len(people), self.spec.frames
        joints = bf.joints.reshape(P, T, 22, 3)
        smpl = [smpl_convention(body, p, joints[i, :, 0]) for i, p in enumerate(people)]

        def stack(i, shape):
            return np.stack([x[i] for x in smpl]) if P else np.zeros((0, T) + shape)

        return Truth(
            drawn=people, joints=joints, keypoints=bf.keypoints.reshape(P, T, 17, 3),
            root_orient=stack(0, (3,)), pose_body=stack(1, (21, 3)),
            heights=np.array([rest_height(body, p.shape) for p in people]), mean_height=rest_height(body, mean),
            J0_ref=np.array(SMPL_J0), tracker_pelvis=stack(2, (3,)),
            meta=[{"name": p.name, "clips": list(p.clips), "shape": np.round(p.shape, 6).tolist()} for p in people],
            licences=sorted({get_clip(c, self.clips_file).licence for p in people for c in p.clips}),
        )


def smpl_convention(body, person: Person, pelvis: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A body-model person's world pose and ``pelvis`` (T, 3) as a tracker reports them, in SMPL's
    convention (:meth:`slahmr.body.base.BodyModel.to_smpl`): ``(root_orient (T, 3), pose_body
    (T, 21, 3), pelvis (T, 3))``, the pelvis SMPL's (``SMPL_J0 + transl``)."""
    root, pose, pel = (as_f64(x).to(model_dtype(body)) for x in (person.root_orient, person.pose_body, pelvis))
    with torch.no_grad():
        out = body.to_smpl(root, pose, pel)
    return tuple(x.double().numpy() for x in out)


def _skeleton_kind(content: str) -> str:
    if content.startswith("walk-turn"):
        return "turn"
    return content if content in ("walk", "run") else "action"


class SkeletonCast:
    """People of motion-capture skeletons (:mod:`slahmr.synth.skeleton`): clips of the skeleton
    store, each person's skeleton scaled to a drawn stature; the body model is retargeted to it
    for drawing only."""

    def __init__(self, spec: SequenceSpec, body, skeletons_file: str | None = None):
        self.kind_weights = SKELETON_KIND_WEIGHTS

        self.sk, self.spec, self.body = sk, spec, body
        self.store = sk.load_skeletons(skeletons_file)
        self.cal = sk.calibration(skeletons_file)
        self.source = self.store.source
        self.kinds = {n: _skeleton_kind(c.content) for n, c in self.store.clips.items()}
        self._rigs: dict[str, Any] = {}

    def length(self, name: str) -> int:
        return len(self._rig(name))

    def _rig(self, name: str):
        if name not in self._rigs:
            self._rigs[name] = self.sk.rig_motion(self.store.clip(name), self.source, self.spec.fps)
        return self._rigs[name]

    def draw(self, rng: np.random.Generator) -> tuple[str, float]:
        return self.sk.draw_stature(rng)

    def scale(self, draw) -> float:
        return draw[1] / self.cal.stature

    def animate(self, clips, draw, yaw, anchor_xy, anchor_frame, blend: int = 10):
        sk, src = self.sk, self.source
        rigs = [sk.scale_rig(self._rig(c), self.scale(draw)) for c in clips]
        m = chain(rigs, blend, lambda r: sk.rig_heading(r, src), lambda r: sk.rig_pivot(r, src), sk.place_rig,
                  sk.blend_rigs, sk.concat_rigs) if len(rigs) > 1 else rigs[0]
        a = int(np.clip(anchor_frame, 0, len(m) - 1))
        m = sk.place_rig(m, yaw - sk.rig_heading(m, src)[a], (0.0, 0.0))
        p = sk.rig_pivot(m, src)[a]
        return sk.place_rig(m, 0.0, (anchor_xy[0] - p[0], anchor_xy[1] - p[1]))

    def joints(self, m, draw) -> np.ndarray:
        return self.sk.map_joints(m, self.source).joints

    def follow_path(self, m, draw) -> tuple[np.ndarray, np.ndarray]:
        return self.joints(m, draw)[:, 0], self.sk.rig_heading(m, self.source)

    def on_floor(self, m, draw):
        return m  # the capture's floor is z = 0 and the skeleton scales about it

    def drawn_person(self, name: str, clips, mj, active: np.ndarray) -> tuple[Person, dict]:
        """The body model retargeted to a skeleton's joints (drawn only), and its fit errors."""
        fps = self.spec.fps
        src = SourceClip(targets=mj.joints, kinds=mj.kinds, spine=mj.spine, fps=fps, source_fps=fps, rotations=mj.segments)
        r = retarget(self.body, src, mocap_params())
        # retarget puts the body's own soles on z = 0; undo that shift so the body stays on the skeleton
        trans = r.trans + np.array([0.0, 0.0, r.floor_shift])
        info = {"shape": np.round(r.shape, 6).tolist(), "fit_mean_err_mm": round(r.stats["mean_err_mm"], 2),
                "fit_max_err_mm": round(r.stats["max_err_mm"], 2), "floor_shift_m": round(float(r.floor_shift), 4)}
        return Person(name, tuple(clips), r.shape, r.root_orient, r.pose_body, trans, active), info

    def truth(self, placed: list[Placed]) -> Truth:
        sk = self.sk
        T = self.spec.frames
        drawn, joints, kps, root, pose, meta = [], [], [], [], [], []
        for p in placed:
            mj = sk.map_joints(p.motion, self.source)
            s = self.scale(p.draw)
            kps.append(sk.coco_keypoints(mj.joints, sk.head_points(mj.joints, mj.segments, self.cal.C, s)))
            sp = sk.smpl_parameters(mj, self.cal.C)
            person, info = self.drawn_person(p.name, p.clips, mj, p.active)
            drawn.append(person)
            joints.append(mj.joints)
            root.append(sp.root_orient)
            pose.append(sp.pose_body)
            meta.append({"name": p.name, "clips": list(p.clips), "sex": p.draw[0], "stature_m": round(p.draw[1], 6),
                         "scale": round(s, 6), "drawn_body": info})
            log.info("%s: %s %.3f m (skeleton x %.3f), drawn body fitted to %.1f mm", p.name, p.draw[0], p.draw[1], s, info["fit_mean_err_mm"])
        P = len(placed)

        def stack(x, shape):
            return np.stack(x) if x else np.zeros((0, T) + shape)

        return Truth(
            drawn=drawn, joints=stack(joints, (22, 3)), keypoints=stack(kps, (17, 3)), root_orient=stack(root, (3,)),
            pose_body=stack(pose, (21, 3)), heights=np.array([p.draw[1] for p in placed]), mean_height=sk.mean_stature(),
            J0_ref=np.array(sk.SMPL_J0), tracker_pelvis=stack(joints, (22, 3))[:, :, 0], meta=meta, licences=[self.store.licence] if P else [],
        )


def make_cast(spec: SequenceSpec, body, clips_file: str | None = None):
    """The cast of ``spec.truth``; ``clips_file`` is the clip store (body) or skeleton store (skeleton)."""
    if spec.truth == "body":
        return BodyCast(spec, body, clips_file)
    if spec.truth == "skeleton":
        return SkeletonCast(spec, body, clips_file)
    raise InputError(f"synthetic sequence {spec.name!r}: unknown truth {spec.truth!r}")
