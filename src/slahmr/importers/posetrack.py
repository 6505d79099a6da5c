"""PoseTrack 2018 annotations: ``annotations/<split>/<seq>.json`` (COCO-style).

``images``: ``id``, ``file_name`` (``images/<split>/<seq>/<frame>.jpg``), ``is_labeled``;
``annotations``: ``image_id``, ``track_id``, ``bbox`` [x, y, w, h], ``keypoints`` (17 x (x, y, v));
``categories[0].keypoints``: the joint names (nose, head_bottom, head_top, ears, shoulders, ...).
Keypoints are matched to COCO-17 by name; PoseTrack has no eyes (``head_bottom``/``head_top`` are
not COCO joints), so the COCO eyes are (0, 0, 0). A point with ``v > 0`` gets confidence 1.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import InputError
from .common import Detections, FrameMatcher, ImportLog, _TrackBuilder, build_tracks, to_coco17

POSETRACK18_KEYPOINTS = (
    "nose", "head_bottom", "head_top", "left_ear", "right_ear", "left_shoulder", "right_shoulder",
    "left_elbow", "right_elbow", "left_wrist", "right_wrist", "left_hip", "right_hip", "left_knee",
    "right_knee", "left_ankle", "right_ankle",
)


@dataclass
class PoseTrackPerson:
    image: str  # file name of the frame
    track_id: str
    box: np.ndarray  # (4,) xyxy
    keypoints: np.ndarray  # (17, 3) COCO-17


@dataclass
class PoseTrackSequence:
    path: Path
    images: list[str]  # all frame file names, in file order
    labeled: set[str]  # frames with annotations (is_labeled)
    people: list[PoseTrackPerson]


def read_posetrack_json(path: str | Path) -> PoseTrackSequence:
    """Parse one PoseTrack 2018 annotation file (errors name the file and the annotation)."""
    path = Path(path)
    try:
        d = json.loads(path.read_text())
    except FileNotFoundError:
        raise InputError(f"{path}: PoseTrack annotation file not found") from None
    except json.JSONDecodeError as e:
        raise InputError(f"{path}: not valid JSON: {e}") from None
    if not isinstance(d, dict) or "images" not in d or "annotations" not in d:
        raise InputError(f"{path}: expected a PoseTrack 2018 annotation object with 'images' and 'annotations'")
    names = POSETRACK18_KEYPOINTS
    cats = d.get("categories") or []
    if cats and isinstance(cats[0], dict) and "keypoints" in cats[0]:
        names = tuple(cats[0]["keypoints"])
        if len(names) != 17:
            raise InputError(f"{path}: categories[0].keypoints has {len(names)} names, expected 17")
    by_id: dict = {}
    images, labeled = [], set()
    for im in d["images"]:
        if "id" not in im or "file_name" not in im:
            raise InputError(f"{path}: an image entry lacks 'id' or 'file_name': {im}")
        fname = Path(im["file_name"]).name
        by_id[im["id"]] = fname
        images.append(fname)
        if im.get("is_labeled", True):
            labeled.add(fname)
    people = []
    for j, a in enumerate(d["annotations"]):
        where = f"{path}: annotation {j}"
        for k in ("image_id", "track_id", "keypoints"):
            if k not in a:
                raise InputError(f"{where}: missing '{k}'")
        if a["image_id"] not in by_id:
            raise InputError(f"{where}: image_id {a['image_id']} is not in 'images'")
        try:
            kp = np.asarray(a["keypoints"], dtype=np.float64).reshape(17, 3)
        except ValueError:
            raise InputError(f"{where}: keypoints must be 17 (x, y, v) triples, found {len(a['keypoints'])} values") from None
        if not np.isfinite(kp).all():
            raise InputError(f"{where}: keypoints contain NaN/inf")
        kp[:, 2] = (kp[:, 2] > 0).astype(np.float64)
        kp[kp[:, 2] == 0] = 0.0
        coco = to_coco17(kp, "", names=names)
        if "bbox" in a and a["bbox"] is not None and len(a["bbox"]) == 4:
            x, y, w, h = (float(v) for v in a["bbox"])
            box = np.array([x, y, x + w, y + h])
        else:
            vis = coco[coco[:, 2] > 0]
            if len(vis) < 2:
                continue  # an annotation with neither box nor two keypoints locates nobody
            box = np.array([vis[:, 0].min(), vis[:, 1].min(), vis[:, 0].max(), vis[:, 1].max()])
        people.append(PoseTrackPerson(by_id[a["image_id"]], str(a["track_id"]), box, coco))
    return PoseTrackSequence(path, images, labeled, people)


def read_posetrack_tracks(path: str | Path, matcher: FrameMatcher, log_: ImportLog | None = None) -> Detections:
    """Ground-truth tracks of a PoseTrack sequence: boxes and keypoints, no body parameters."""
    log_ = log_ or ImportLog()
    seq = read_posetrack_json(path)
    mapping = matcher.match(seq.images, str(path), log_)
    builders: dict[str, _TrackBuilder] = {}
    for p in seq.people:
        idx = mapping.get(p.image)
        if idx is None:
            continue
        builders.setdefault(p.track_id, _TrackBuilder(p.track_id)).add(
            idx, f"{path}: {p.image} track {p.track_id}", boxes=p.box, keypoints=p.keypoints, conf=np.array(1.0)
        )
    det = Detections(build_tracks(builders), "posetrack", Path(path), has_params=False, log=log_)
    for tr in det.tracks.values():
        tr.conf = tr.conf.reshape(-1)
    return det
