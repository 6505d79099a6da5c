"""PHALP / 4D-Humans tracker output: the joblib pkl ``{frame path: per-frame dict}``.

Per frame, the lists under ``tid``, ``bbox``, ``center``, ``size``, ``smpl``, ``conf``, the camera
and the keypoints hold one entry per *confirmed* track; only entries whose ``tid`` is in
``tracked_ids`` were updated in that frame (the others are stale predictions) and only those are
imported, as the official exporter does. Two key flavours exist:

* ``4dhumans_pkl`` (SLAHMR main branch, PHALP with HMR 2.0): crop camera ``camera_bbox``,
  ViTPose keypoints ``extra_data`` (OpenPose-25 slots filled from COCO-17);
* ``phalp_pkl`` (SLAHMR release branch, PHALP_plus): crop camera ``camera``, keypoints ``vitpose``.

The camera-frame translation comes from the crop's weak-perspective camera by the official formula
(:func:`crop_camera_to_translation`).
"""

from __future__ import annotations

import logging
from pathlib import Path

import joblib
import numpy as np
import torch

from .. import InputError
from ..geometry import rotmat_to_rotvec
from .common import (
    Detections,
    FrameMatcher,
    ImportLog,
    _TrackBuilder,
    as_array,
    build_tracks,
    frame_stem,
    to_coco17,
)

log = logging.getLogger(__name__)

FLAVOURS = {
    # flavour: (crop camera key, keypoints key)
    "4dhumans_pkl": ("camera_bbox", "extra_data"),
    "phalp_pkl": ("camera", "vitpose"),
}
_REQUIRED = ("tid", "tracked_ids", "bbox", "center", "size", "smpl")


def crop_camera_to_translation(cam: np.ndarray, center: np.ndarray, box_size: np.ndarray, img_hw: np.ndarray) -> np.ndarray:
    """Camera-frame root translation from PHALP's crop camera (the official export formula).

    With ``f = 0.5 (H + W)``, ``b`` the larger side of the *unpadded* detection box and ``(cx, cy)``
    the centre of the *padded* box::

        tz  = 2 f / (b s + 1e-6)
        tx' = tx + tz (cx - W/2) / f
        ty' = ty + tz (cy - H/2) / f

    Args:
        cam (..., 3): crop camera ``(s, tx, ty)``.
        center (..., 2): padded box centre, pixels.
        box_size (...): ``max(w, h)`` of the unpadded box, pixels.
        img_hw (..., 2): image ``(H, W)``, pixels.
    Returns:
        (..., 3) translation ``(tx', ty', tz)`` in metres, camera frame (OpenCV axes).
    """
    cam, center, img_hw = (np.asarray(a, dtype=np.float64) for a in (cam, center, img_hw))
    b = np.asarray(box_size, dtype=np.float64)
    H, W = img_hw[..., 0], img_hw[..., 1]
    f = 0.5 * (H + W)
    tz = 2.0 * f / (b * cam[..., 0] + 1e-6)
    tx = cam[..., 1] + tz * (center[..., 0] - W / 2) / f
    ty = cam[..., 2] + tz * (center[..., 1] - H / 2) / f
    return np.stack([tx, ty, tz], axis=-1)


def load_pkl(path: str | Path) -> dict:
    """Load a PHALP joblib pkl. InputError if it is missing, unreadable or not a frame dict."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: PHALP pkl not found")
    try:
        data = joblib.load(path)
    except Exception as e:  # joblib raises many kinds on a corrupt file
        raise InputError(f"{path}: cannot load as a joblib pkl: {type(e).__name__}: {e}") from None
    if not isinstance(data, dict) or not data:
        raise InputError(f"{path}: expected a non-empty dict {{frame path: per-frame dict}}, found {type(data).__name__}")
    return data


def detect_flavour(data: dict, path: Path) -> str:
    for key, frame in data.items():
        if not isinstance(frame, dict):
            raise InputError(f"{path}: frame {key!r}: expected a dict, found {type(frame).__name__}")
        if "camera_bbox" in frame:
            return "4dhumans_pkl"
        if len(frame.get("tid", [])) and "camera" in frame:
            return "phalp_pkl"
    raise InputError(f"{path}: no frame has a crop camera ('camera_bbox' of 4D-Humans or 'camera' of PHALP)")


def _tid_str(tid) -> str:
    if isinstance(tid, (int, np.integer)):
        return f"{int(tid):03d}"
    return str(tid)


def read_phalp_pkl(path: str | Path, matcher: FrameMatcher, log_: ImportLog | None = None, data: dict | None = None) -> Detections:
    """Read a PHALP / 4D-Humans pkl onto the frames.h5 grid (tracker pixels).

    Returns :class:`Detections` with boxes (xyxy of the unpadded ``bbox``), camera-frame SMPL
    parameters (body joints 1..21; SMPL's hand joints 22, 23 dropped), translation from the crop
    camera, detection confidence, COCO-17 keypoints (from the OpenPose-25 ViTPose array) and the
    shot index (``cumsum`` of the per-frame ``shot`` flags in sorted frame order, as the official
    ``shot_idcs`` export).
    """
    path = Path(path)
    log_ = log_ or ImportLog()
    data = load_pkl(path) if data is None else data
    flavour = detect_flavour(data, path)
    cam_key, kp_key = FLAVOURS[flavour]
    keys = list(data)
    mapping = matcher.match(keys, str(path), log_)

    builders: dict[str, _TrackBuilder] = {}
    sizes: set[tuple[float, float]] = set()
    rows_cam, rows_center, rows_b, rows_hw, rows_R, rows_ref = [], [], [], [], [], []
    for key in keys:
        fr = data[key]
        idx = mapping[key]
        where = f"{path}: frame {frame_stem(key)!r}"
        if not isinstance(fr, dict):
            raise InputError(f"{where}: expected a dict, found {type(fr).__name__}")
        missing = [k for k in _REQUIRED + (cam_key,) if k not in fr]
        if missing and len(fr.get("tid", [])):
            raise InputError(f"{where}: missing keys {missing} ({flavour} format)")
        tids = list(fr.get("tid", []))
        tracked = {(_tid_str(t)) for t in fr.get("tracked_ids", [])}
        n = len(tids)
        for k in _REQUIRED[2:] + (cam_key,):
            if k in fr and len(fr[k]) != n:
                raise InputError(f"{where}: '{k}' has {len(fr[k])} entries for {n} track ids")
        if kp_key not in fr and n:
            log_.warn(f"frames without '{kp_key}' keypoints", where)
        for i, tid in enumerate(tids):
            t = _tid_str(tid)
            if t not in tracked:
                continue  # stale: not updated in this frame
            if idx is None:
                continue  # frame dropped by the frames step (already counted)
            w = f"{where}, track {t}"
            box = as_array(w, "bbox", fr["bbox"][i], ((4,),))
            center = as_array(w, "center", fr["center"][i], ((2,),))
            hw = as_array(w, "size", fr["size"][i], ((2,),))
            cam = as_array(w, cam_key, fr[cam_key][i], ((3,),))
            smpl = fr["smpl"][i]
            if not isinstance(smpl, dict) or not {"global_orient", "body_pose", "betas"} <= set(smpl):
                raise InputError(f"{w}: 'smpl' must be a dict with global_orient, body_pose and betas")
            go = as_array(w, "smpl.global_orient", smpl["global_orient"], ((3, 3),))
            bp = as_array(w, "smpl.body_pose", smpl["body_pose"], ((23, 3, 3), (21, 3, 3)))
            betas = as_array(w, "smpl.betas", smpl["betas"], ((10,),))
            kp = None
            if kp_key in fr:
                raw = as_array(w, kp_key, fr[kp_key][i], ((25, 3), (17, 3)))
                kp = to_coco17(raw, "openpose25" if raw.shape[0] == 25 else "coco17")
            conf = float(np.asarray(fr["conf"][i]).reshape(-1)[0]) if "conf" in fr and len(fr["conf"]) == n else 1.0
            sizes.add((float(hw[1]), float(hw[0])))
            rows_cam.append(cam)
            rows_center.append(center)
            rows_b.append(max(box[2], box[3]))
            rows_hw.append(hw)
            rows_R.append(np.concatenate([go[None], bp[:21]], 0))
            rows_ref.append((t, idx, w))
            builders.setdefault(t, _TrackBuilder(t))
            builders[t].add(idx, w, boxes=np.array([box[0], box[1], box[0] + box[2], box[1] + box[3]]),
                            betas=betas, conf=np.array(conf), keypoints=kp)
    if len(sizes) > 1:
        raise InputError(f"{path}: detections record different image sizes {sorted(sizes)}; one video has one size")
    if rows_ref:
        trans = crop_camera_to_translation(np.stack(rows_cam), np.stack(rows_center), np.array(rows_b), np.stack(rows_hw))
        rotvec = rotmat_to_rotvec(torch.from_numpy(np.stack(rows_R))).numpy()  # (K, 22, 3)
        for (t, idx, _), tr, rv in zip(rows_ref, trans, rotvec):
            row = builders[t].rows[idx]
            row["cam_trans"] = tr
            row["root_orient"] = rv[0]
            row["pose_body"] = rv[1:]
    det = Detections(build_tracks(builders), flavour, path, log=log_)
    for tr in det.tracks.values():
        tr.conf = tr.conf.reshape(-1)
    det.image_size = next(iter(sizes)) if sizes else None
    det.shot = _shots(data, keys, mapping, matcher.n)
    return det


def _shots(data: dict, keys: list, mapping: dict, n: int) -> np.ndarray | None:
    """Per frames.h5 frame: cumsum of the per-frame ``shot`` flags in sorted key order."""
    if not all("shot" in data[k] for k in keys):
        return None
    order = sorted(keys)
    cum = np.cumsum([int(data[k]["shot"]) for k in order])
    shot = np.full(n, -1, dtype=np.int64)
    for k, s in zip(order, cum):
        if mapping.get(k) is not None:
            shot[mapping[k]] = s
    last = int(shot[shot >= 0][0]) if (shot >= 0).any() else 0
    for i in range(n):  # frames the tracker did not see take the previous frame's shot
        if shot[i] < 0:
            shot[i] = last
        last = shot[i]
    return shot
