"""Training data of the open priors: clips from the mocap clip stores, the validation split, transitions.

A clip store (``slahmr mocap import``, schema ``mocap``) holds SMPL-convention parameters and the
body model's joints of each clip in a z-up world with the floor at z = 0 (docs/mocap.md). Here
they become HuMoR motion states (:func:`slahmr.priors.state.build_states`), contact labels of
the 9 HuMoR contact joints and the body model's rest joints (for the body-model joint losses).

**Validation split.** Whole clips are held out by a fixed rule: a clip is a validation clip when
its name matches one of the ``validation`` glob patterns (``fnmatch``, case-sensitive), every
other clip trains. The default rule (``DEFAULT_VALIDATION``) holds out, of the Bandai-Namco
dataset 1, the style ``happy`` of every content label; of dataset 2, clip ``006`` of every
content and style (walk, walk-turn-left, walk-turn-right, run in 7 styles, the hand actions); of
CMU, ``131_01`` (a walk with start and stop). The synthetic demo and the independent ground truth
(``assets/synth/clips.h5``, ``skeletons.h5``) animate their people with validation clips only, so
that the prior is never evaluated on its own training data.
"""

from __future__ import annotations

import fnmatch
import hashlib
import logging
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import Tensor

from .. import InputError
from ..body import load_body_model
from ..body.skeleton import CONTACT_JOINTS, SMPL_JOINTS
from ..mocap.store import read_store
from .humor import transition_pairs
from .state import MotionState, build_states, canonicalize, init_state_features, transform_state

log = logging.getLogger(__name__)

DEFAULT_VALIDATION: tuple[str, ...] = ("dataset-1_*_happy_*", "dataset-2_*_006", "131_01")


@dataclass
class Clip:
    """One clip of a store, ready for training (float64 tensors)."""

    name: str
    source_set: str
    store: str
    licence: str
    content: str
    style: str
    states: MotionState  # (T,)
    contacts: Tensor  # (T, 9) float 0/1, HuMoR's contact joints
    rest_joints: Tensor  # (22, 3) body-model joints in the zero pose (SMPL frame), J0 first
    pose_body: np.ndarray  # (T, 21, 3) axis-angle
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def frames(self) -> int:
        return int(self.states.batch_shape[0])


@dataclass
class ClipSet:
    """All clips of the given stores, with the stores' shared facts."""

    clips: list[Clip]
    body: dict[str, Any]  # the stores' ``body:`` section (backend ...)
    body_model: str  # backend name
    fps: float
    stores: list[dict[str, Any]]  # per store: path, content digest, source sets
    licences: dict[str, dict[str, Any]]  # source set -> licence, attribution, clips

    def names(self) -> list[str]:
        return [c.name for c in self.clips]


def load_clip_sets(paths: Sequence[str | Path], min_frames: int = 2, dtype: torch.dtype = torch.float64) -> ClipSet:
    """Read clip stores and build every clip's states.

    All stores must share the body model (backend and ``body:`` section) and frame rate: a prior
    is trained for one skeleton. Clips shorter than ``min_frames`` are skipped (logged).

    Raises:
        InputError naming the store when it cannot be used (no stores, a custom body model,
        stores of different bodies or frame rates, clip names used twice).
    """
    if not paths:
        raise InputError("train-prior needs at least one clip store (slahmr mocap import ...)")
    clips: list[Clip] = []
    stores, licences = [], {}
    body = backend = fps = None
    model = None
    for path in paths:
        store = read_store(path)
        a = store.attrs
        if a.get("body") is None:
            raise InputError(f"{path}: fitted with a custom body model ({a.get('body_model')!r}); train-prior needs a built-in backend")
        this_body = {"backend": a["body_model"], **dict(a["body"])}
        if body is None:
            body, backend, fps = this_body, a["body_model"], float(a["fps"])
            model = load_body_model({**body, "dtype": "float64"})
        elif this_body != body or float(a["fps"]) != fps:
            raise InputError(f"{path}: body {this_body} at {a['fps']} fps, but {paths[0]} has body {body} at {fps} fps; a prior is trained for one body model")
        stores.append({"path": str(path), "content_digest": store.artifact.content_digest, "clips": len(store.names)})
        for k, v in a["source_sets"].items():
            licences.setdefault(k, {"licence": v["licence"], "attribution": v["attribution"], "clips": 0})["clips"] += v["clips"]
        for name in store.names:
            row = store.row(name)
            if int(row["frames"]) < min_frames:
                log.info("%s: clip %s has %d frames, skipped (< %d)", path, name, row["frames"], min_frames)
                continue
            clips.append(_clip(store.clip(name), row, str(path), model, fps, dtype))
    names = [c.name for c in clips]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise InputError(f"clip names used in several stores: {dup[:5]} ({', '.join(str(p) for p in paths)})")
    return ClipSet(clips, body, backend, fps, stores, licences)


def _clip(arrays: dict[str, np.ndarray], row: dict[str, Any], store: str, model, fps: float, dtype: torch.dtype) -> Clip:
    t = lambda k: torch.as_tensor(np.asarray(arrays[k]), dtype=dtype)  # noqa: E731
    states = build_states(t("trans"), t("root_orient"), t("pose_body"), t("joints"), fps=fps)
    with torch.no_grad():
        rest = model.rest_joints(torch.as_tensor(arrays["shape"], dtype=torch.float64)).to(dtype)
    contacts = torch.as_tensor(np.asarray(arrays["contacts"])[:, list(CONTACT_JOINTS)], dtype=dtype)
    return Clip(
        name=str(row["name"]), source_set=str(row["source_set"]), store=store, licence=str(row["licence"]),
        content=str(row["content"]), style=str(row["style"]), states=states, contacts=contacts, rest_joints=rest,
        pose_body=np.asarray(arrays["pose_body"], dtype=np.float64), extra={"shape": np.asarray(arrays["shape"])},
    )  # fmt: skip


def _lr_swap(names: Sequence[str]) -> list[int]:
    """For each joint, the index of its left/right counterpart (itself for centre joints)."""
    other = [n.replace("left", "\0").replace("right", "left").replace("\0", "right") for n in names]
    return [list(names).index(o) for o in other]


MIRROR_SUFFIX = "~mirror"
_SWAP22 = _lr_swap(SMPL_JOINTS)
_SWAP21 = [j - 1 for j in _SWAP22[1:]]
_SWAP_CONTACTS = [list(CONTACT_JOINTS).index(_SWAP22[j]) for j in CONTACT_JOINTS]
_M = torch.tensor([-1.0, 1.0, 1.0], dtype=torch.float64)  # reflection x -> -x


def mirror_clip(clip: Clip, fps: float) -> Clip:
    """The clip reflected left-right (data augmentation of the motion prior's training set).

    The reflection ``M = diag(-1, 1, 1)`` flips the world's x axis; SMPL's body frame has its
    left-right axis on x too, so every rotation becomes ``M R M`` (the root: world and body
    reflections) and every joint takes its left/right counterpart's value: joints
    ``M p_swap(j)``, body rotations ``M R_swap(j) M``, contacts swapped. The translation keeps
    the root joint on the reflected root joint, ``trans' = M (trans + J0) - J0``. Velocities are
    rebuilt from the reflected sequence (:func:`build_states`), as for any clip. Valid for a
    left-right symmetric body (anny's and SMPL's rest skeletons are); the clip's rest joints are
    reflected the same way. Its name gets ``MIRROR_SUFFIX``.
    """
    st = clip.states
    M = _M.to(st.trans.dtype)
    J0 = clip.rest_joints[0].to(st.trans.dtype)
    refl = lambda R: R * M[:, None] * M[None, :]  # noqa: E731  (M R M for the diagonal M)
    trans = (st.trans + J0) * M - J0
    root = refl(st.root_orient)
    pose = refl(st.pose_body[..., _SWAP21, :, :])
    joints = st.joints[..., _SWAP22, :] * M
    rest = clip.rest_joints[_SWAP22] * M.to(clip.rest_joints.dtype)
    aa = clip.pose_body[:, _SWAP21] * np.array([1.0, -1.0, -1.0])  # M R(w) M = R(-M w)
    return Clip(
        name=clip.name + MIRROR_SUFFIX, source_set=clip.source_set, store=clip.store, licence=clip.licence,
        content=clip.content, style=clip.style, states=build_states(trans, root, pose, joints, fps=fps),
        contacts=clip.contacts[:, _SWAP_CONTACTS], rest_joints=rest, pose_body=aa,
        extra={**clip.extra, "mirror_of": clip.name},
    )  # fmt: skip


def split_clips(names: Sequence[str], patterns: Sequence[str]) -> tuple[list[str], list[str]]:
    """The validation rule: names matching any pattern are validation, the rest train.

    Args:
        names: clip names; patterns: ``fnmatch`` globs (case-sensitive).
    Returns:
        ``(train, validation)`` names, each in the given order.
    Raises:
        InputError when either part would be empty.
    """
    val = [n for n in names if any(fnmatch.fnmatchcase(n, p) for p in patterns)]
    train = [n for n in names if n not in set(val)]
    if not train or not val:
        raise InputError(f"the validation rule {list(patterns)} leaves {len(train)} training and {len(val)} validation clips of {len(names)}; both must be non-empty")
    unused = [p for p in patterns if not any(fnmatch.fnmatchcase(n, p) for n in names)]
    if unused:
        log.warning("validation patterns matching no clip: %s", unused)
    return train, val


def data_digest(clips: Sequence[Clip]) -> str:
    """sha256 (16 hex) of the clips' names and motion arrays, in name order: what a prior was trained on."""
    h = hashlib.sha256()
    for c in sorted(clips, key=lambda c: c.name):
        h.update(c.name.encode())
        s = c.states
        for a in (s.trans, s.root_orient, s.pose_body, s.joints, c.contacts, c.rest_joints):
            h.update(np.ascontiguousarray(a.detach().cpu().numpy(), dtype=np.float32).tobytes())
    return h.hexdigest()[:16]


# ---------------------------------------------------------------------------------------------
# transitions


@dataclass
class Transitions:
    """Every transition ``x_t -> x_{t+1}`` of a set of clips, in the aligned frame of ``x_t``.

    ``prev``/``next`` are packed states (N, 339); ``contacts`` (N, 9) are the labels of ``x_{t+1}``;
    ``rest`` (N, 22, 3) the body's rest joints; clip ``k`` owns rows ``start[k] : start[k] + count[k]``.
    """

    prev: Tensor
    next: Tensor
    contacts: Tensor
    rest: Tensor
    start: np.ndarray  # (K,)
    count: np.ndarray  # (K,)
    names: list[str]

    def __len__(self) -> int:
        return int(self.prev.shape[0])

    def windows(self, length: int, rng: np.random.Generator | None = None) -> np.ndarray:
        """Start rows of disjoint windows of ``length`` consecutive transitions within each clip.

        Each clip is cut into windows from an offset drawn in ``[0, min(length, spare])`` (0 without
        ``rng``), so that over epochs every transition is seen. Clips with fewer transitions than
        ``length`` give none. Returns (M,) int64.
        """
        out = []
        for s, n in zip(self.start, self.count):
            if n < length:
                continue
            spare = n - length  # transitions left over by the first window
            o = int(rng.integers(0, min(length - 1, spare) + 1)) if rng is not None else 0
            out.append(s + o + length * np.arange((n - o) // length))
        return np.concatenate(out) if out else np.zeros(0, dtype=np.int64)


def build_transitions(clips: Sequence[Clip], exact_heading: bool = True, dtype: torch.dtype = torch.float32) -> Transitions:
    """:func:`~slahmr.priors.humor.transition_pairs` of every clip, concatenated (HuMoR's training data)."""
    prev, nxt, con, rest, count = [], [], [], [], []
    for c in clips:
        s = c.states.map(lambda v, _: v[None])
        p, n = transition_pairs(s, exact_heading)
        prev.append(p[0])
        nxt.append(n[0])
        con.append(c.contacts[1:])
        rest.append(c.rest_joints.expand(c.frames - 1, -1, -1))
        count.append(c.frames - 1)
    count = np.asarray(count, dtype=np.int64)
    start = np.concatenate([[0], np.cumsum(count)[:-1]]).astype(np.int64)
    cat = lambda xs: torch.cat(xs).to(dtype).contiguous()  # noqa: E731
    return Transitions(cat(prev), cat(nxt), cat(con), cat(rest), start, count, [c.name for c in clips])


def canonical_windows(clip: Clip, length: int, stride: int, exact_heading: bool = True) -> tuple[MotionState, Tensor]:
    """Windows of ``length + 1`` frames of a clip, each in the aligned frame of its first frame.

    Returns ``(states (M, length + 1), contacts (M, length + 1, 9))``; M may be 0. The first state
    of each window is canonical (a valid :meth:`~slahmr.priors.humor.HumorModel.roll_out` start).
    """
    T = clip.frames
    starts = list(range(0, T - length, stride))
    if not starts:
        return clip.states.map(lambda v, e: v[:0, None].expand(0, length + 1, *v.shape[1:])), clip.contacts[:0, None].expand(0, length + 1, 9)
    idx = torch.as_tensor(starts)[:, None] + torch.arange(length + 1)
    win = clip.states.map(lambda v, _: v[idx])
    first = win.index(slice(None), 0)
    _, R, t, t2j = canonicalize(first, exact=exact_heading)
    out = transform_state(win, R[:, None], t[:, None], t2j[:, None])
    return out, clip.contacts[idx]


def init_state_samples(clips: Sequence[Clip], exact_heading: bool = True) -> np.ndarray:
    """Every frame of the clips in its own aligned frame, as 138-d init-state features (N, 138) float64."""
    feats = [init_state_features(canonicalize(c.states, exact=exact_heading)[0]) for c in clips]
    return torch.cat(feats).double().numpy()
