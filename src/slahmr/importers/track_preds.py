"""SLAHMR's exported tracks: ``track_preds/<seq>/<tid>/<stem>_smpl.json`` + ``<stem>_keypoints.json``.

* ``_smpl.json``: ``{"betas": [10], "body_pose": [[3]] x 23, "global_orient": [3], "cam_trans": [3]}``
  (axis-angle, camera frame, metres);
* ``_keypoints.json``: ``{"people": [{"pose_keypoints_2d": ...}]}``, the first person only; a nested
  25x3 list (the official export) or OpenPose's flat list, reshaped to (-1, 3); 25 rows are
  OpenPose BODY_25 (filled from COCO-17 by the official export), 18 OpenPose COCO-18, 17 COCO-17.

A track's detections are the frames with an ``_smpl.json``. The files carry no box: the box is the
extent of the confident keypoints enlarged by a margin (``steps.tracks.box_margin``).
:func:`write_track_preds` writes the same layout (the synthetic demo uses it).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .. import InputError
from ..body.skeleton import COCO17_TO_OPENPOSE25
from ..frames import natural_key
from .common import (
    Detections,
    FrameMatcher,
    ImportLog,
    _TrackBuilder,
    as_array,
    build_tracks,
    layout_for,
    to_coco17,
)

SMPL_KEYS = ("betas", "body_pose", "global_orient", "cam_trans")
SMPL_SUFFIX = "_smpl.json"
KP_SUFFIX = "_keypoints.json"


def _load_json(path: Path):
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise InputError(f"{path}: not valid JSON: {e}") from None
    except OSError as e:
        raise InputError(f"{path}: unreadable: {e}") from None


def read_smpl_json(path: Path, log_: ImportLog) -> dict[str, np.ndarray]:
    """One ``_smpl.json`` -> root_orient (3,), pose_body (21, 3), betas (10,), cam_trans (3,)."""
    d = _load_json(path)
    if not isinstance(d, dict):
        raise InputError(f"{path}: expected a JSON object with keys {list(SMPL_KEYS)}")
    missing = [k for k in SMPL_KEYS if k not in d]
    if missing:
        raise InputError(f"{path}: missing keys {missing}; an official _smpl.json has {list(SMPL_KEYS)}")
    for k in sorted(set(d) - set(SMPL_KEYS)):
        log_.warn(f"unknown key {k!r} in _smpl.json files ignored", str(path))
    pose = as_array(str(path), "body_pose", d["body_pose"], ((23, 3), (21, 3)))
    return {
        "root_orient": as_array(str(path), "global_orient", d["global_orient"], ((3,),)),
        "pose_body": pose[:21],
        "betas": as_array(str(path), "betas", d["betas"], ((10,),)),
        "cam_trans": as_array(str(path), "cam_trans", d["cam_trans"], ((3,),)),
    }


def read_people_json(path: Path, log_: ImportLog) -> list[np.ndarray]:
    """All people of an OpenPose-style keypoint JSON, each (J, 3) with J in {17, 18, 25}."""
    d = _load_json(path)
    if not isinstance(d, dict) or "people" not in d or not isinstance(d["people"], list):
        raise InputError(f"{path}: expected an OpenPose keypoint object {{'people': [...]}}")
    out = []
    for j, person in enumerate(d["people"]):
        if not isinstance(person, dict) or "pose_keypoints_2d" not in person:
            raise InputError(f"{path}: person {j} has no 'pose_keypoints_2d'")
        try:
            a = np.asarray(person["pose_keypoints_2d"], dtype=np.float64).reshape(-1, 3)
        except ValueError:
            raise InputError(f"{path}: person {j}: pose_keypoints_2d is not a list of (x, y, c) triples") from None
        layout_for(a.shape[0], f"{path}: person {j}")
        if not np.isfinite(a).all():
            bad = tuple(int(i) for i in np.argwhere(~np.isfinite(a))[0])
            raise InputError(f"{path}: person {j}: keypoint {bad[0]} has a non-finite value")
        out.append(a)
    return out


def read_keypoints_json(path: Path, log_: ImportLog) -> np.ndarray:
    """First person of a ``_keypoints.json`` as COCO-17 (17, 3); zeros (and a counted warning) if empty."""
    people = read_people_json(path, log_)
    if not people:
        log_.warn("keypoint files with no person read as zeros", str(path))
        return np.zeros((17, 3))
    a = people[0]
    return to_coco17(a, layout_for(a.shape[0], str(path)))


def list_track_files(root: Path, log_: ImportLog) -> dict[str, dict[str, dict[str, Path]]]:
    """``{tid: {stem: {"smpl": path, "keypoints": path}}}`` of a ``track_preds/<seq>`` folder."""
    root = Path(root)
    if not root.is_dir():
        raise InputError(f"{root}: track_preds folder not found")
    out: dict[str, dict[str, dict[str, Path]]] = {}
    for d in sorted(root.iterdir(), key=lambda p: natural_key(p.name)):
        if d.name.startswith("."):
            continue  # hidden files (e.g. Snakemake's .snakemake_timestamp in a directory output)
        if not d.is_dir():
            log_.warn("files beside the track folders ignored", str(d))
            continue
        files: dict[str, dict[str, Path]] = {}
        for f in d.iterdir():
            if f.name.endswith(SMPL_SUFFIX):
                files.setdefault(f.name[: -len(SMPL_SUFFIX)], {})["smpl"] = f
            elif f.name.endswith(KP_SUFFIX):
                files.setdefault(f.name[: -len(KP_SUFFIX)], {})["keypoints"] = f
            else:
                log_.warn("unexpected files in track folders ignored", str(f))
        out[d.name] = files
    if not out:
        raise InputError(f"{root}: no track folders (<tid>/<frame>_smpl.json) inside")
    return out


def read_track_preds(root: str | Path, matcher: FrameMatcher, log_: ImportLog | None = None,
                     with_params: bool = True) -> Detections:
    """Read a ``track_preds/<seq>`` folder onto the frames.h5 grid (tracker pixels).

    With ``with_params`` (the tracks step) a detection is a frame with an ``_smpl.json``; keypoint
    files of frames without one are counted and ignored. Without (the keypoints step) every
    ``_keypoints.json`` is read and the SMPL files are not opened.
    """
    root = Path(root)
    log_ = log_ or ImportLog()
    files = list_track_files(root, log_)
    stems = [s for per in files.values() for s in per]
    mapping = matcher.match(stems, str(root), log_)
    builders: dict[str, _TrackBuilder] = {}
    for tid, per in files.items():
        b = builders.setdefault(tid, _TrackBuilder(tid))
        for stem, fs in sorted(per.items(), key=lambda kv: natural_key(kv[0])):
            idx = mapping[stem]
            if idx is None:
                continue
            kp = read_keypoints_json(fs["keypoints"], log_) if "keypoints" in fs else None
            if with_params:
                if "smpl" not in fs:
                    log_.warn("keypoint files without an _smpl.json (no detection) ignored", str(fs["keypoints"]))
                    continue
                if kp is None:
                    log_.warn("detections without a _keypoints.json (keypoints zero)", str(fs["smpl"]))
                b.add(idx, str(fs["smpl"]), keypoints=kp, **read_smpl_json(fs["smpl"], log_))
            elif kp is not None:
                b.add(idx, str(fs["keypoints"]), keypoints=kp)
    tracks = {t: tr for t, tr in build_tracks(builders).items()}
    return Detections(tracks, "track_preds_json", root, log=log_)


# --------------------------------------------------------------------------------------------
# Writing (the synthetic demo and the tests write the official layout with these)
# --------------------------------------------------------------------------------------------


def write_track_preds(
    root: str | Path,
    tid: str,
    frame_names: list[str],
    root_orient: np.ndarray,
    pose_body: np.ndarray,
    betas: np.ndarray,
    cam_trans: np.ndarray,
    keypoints: np.ndarray | None = None,
) -> Path:
    """Write one track in the official ``track_preds`` layout.

    Args:
        root: the ``track_preds/<seq>`` folder; files go to ``root/<tid>/<stem>_smpl.json`` etc.
        frame_names (K): frame file names (or stems) of the detections.
        root_orient (K, 3), pose_body (K, 21|23, 3), betas (K, 10), cam_trans (K, 3): camera frame.
        keypoints (K, 17, 3): COCO-17, written as the official nested OpenPose-25 list.
    """
    d = Path(root) / tid
    d.mkdir(parents=True, exist_ok=True)
    K = len(frame_names)
    pose = np.asarray(pose_body, dtype=np.float64).reshape(K, -1, 3)
    if pose.shape[1] == 21:  # the official files hold 23 joints; hands are zero
        pose = np.concatenate([pose, np.zeros((K, 2, 3))], axis=1)
    for k, name in enumerate(frame_names):
        stem = Path(name).stem if Path(name).suffix.lower() in (".jpg", ".jpeg", ".png") else name
        smpl = {"betas": np.asarray(betas[k]).tolist(), "body_pose": pose[k].tolist(),
                "global_orient": np.asarray(root_orient[k]).tolist(), "cam_trans": np.asarray(cam_trans[k]).tolist()}
        (d / f"{stem}{SMPL_SUFFIX}").write_text(json.dumps(smpl, indent=1))
        if keypoints is not None:
            op = np.zeros((25, 3))
            op[list(COCO17_TO_OPENPOSE25)] = np.asarray(keypoints[k], dtype=np.float64)
            (d / f"{stem}{KP_SUFFIX}").write_text(json.dumps({"people": [{"pose_keypoints_2d": op.tolist()}]}, indent=1))
    return d


def write_shot_idcs(path: str | Path, frame_names: list[str], shots: list[int] | np.ndarray) -> Path:
    """Write a ``shot_idcs`` JSON ``{frame file name: shot index}``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({str(n): int(s) for n, s in zip(frame_names, shots)}, indent=1))
    return path
