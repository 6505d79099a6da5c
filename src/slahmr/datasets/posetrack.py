"""``posetrack`` datasets: PoseTrack 2018, the official layout.

Under ``root`` (``posetrack_data``):

* ``images/<split>/<seq>/<frame>.jpg``: the frames (option ``split``, default val);
* ``annotations/<split>/<seq>.json``: boxes, keypoints and track ids (ground truth for the tracking
  evaluation; see :mod:`slahmr.importers.posetrack`);
* tracker output of the official preprocessing: ``slahmr/<split>/track_preds/<seq>/`` +
  ``slahmr/<split>/shot_idcs/<seq>.json`` (also without the split level, or the raw pkl under ``phalp_out/``).

Sequences with a shot file are chunked by shot (``shot-<k>``, the official PoseTrack jobs); others
are one chunk ``all``. Option ``tracks: annotations`` uses the ground-truth tracks as the track
source (boxes only; no body parameters), ``keypoints: annotations`` the annotated keypoints.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .. import InputError
from ..frames import IMAGE_EXTS, natural_key
from . import register
from .base import Adapter, DataSource, Sequence, find_official_outputs, sanitize_name
from .ground_truth import GroundTruth


@register
class PoseTrackAdapter(Adapter):
    type = "posetrack"
    OPTIONS = {"split": "val", "fps": 30.0, "tracks": "tracker", "keypoints": "tracker"}

    def discover(self) -> list[Sequence]:
        self._require_root()
        split = self.options["split"]
        for k in ("tracks", "keypoints"):
            if self.options[k] not in ("tracker", "annotations"):
                raise InputError(f"dataset {self.name!r}: option {k} must be 'tracker' or 'annotations'")
        img_root = self.root / "images" / split
        if not img_root.is_dir():
            raise InputError(f"dataset {self.name!r}: {img_root} not found")
        seqs = []
        for d in sorted((p for p in img_root.iterdir() if p.is_dir()), key=lambda p: natural_key(p.name)):
            n = sum(1 for c in d.iterdir() if c.is_file() and c.suffix.lower() in IMAGE_EXTS)
            if n == 0:
                continue
            ann = self.root / "annotations" / split / f"{d.name}.json"
            src, shots = find_official_outputs(self.root / "slahmr", d.name, (split, ""))
            extra: dict = {"annotations": ann if ann.is_file() else None}
            if self.options["tracks"] == "annotations":
                if not ann.is_file():
                    raise InputError(f"dataset {self.name!r}: tracks: annotations, but {ann} does not exist")
                src = DataSource("posetrack", ann, shots)
            if src is not None:
                extra["tracks"] = src
            if self.options["keypoints"] == "annotations":
                if not ann.is_file():
                    raise InputError(f"dataset {self.name!r}: keypoints: annotations, but {ann} does not exist")
                extra["keypoints"] = DataSource("posetrack", ann)
            seqs.append(Sequence(sanitize_name(d.name), d, fps=float(self.options["fps"]), n_frames=n, extra=extra))
        return seqs

    def ground_truth(self, seq: Sequence) -> GroundTruth | None:
        """2D ground truth: per GT track id, boxes and COCO-17 keypoints on the annotated frames."""
        from ..importers.posetrack import read_posetrack_json  # lazy: the importers import torch; the workflow plans with this package

        ann = seq.extra.get("annotations")
        if ann is None:
            return None
        pt = read_posetrack_json(ann)
        images = sorted((c.name for c in Path(seq.frames).iterdir() if c.suffix.lower() in IMAGE_EXTS), key=natural_key)
        row = {n: i for i, n in enumerate(images)}
        ids = sorted({p.track_id for p in pt.people}, key=natural_key)
        col = {t: i for i, t in enumerate(ids)}
        T, P = len(images), len(ids)
        valid = np.zeros((P, T), bool)
        boxes = np.zeros((P, T, 4))
        kp = np.zeros((P, T, 17, 3))
        for p in pt.people:
            if p.image not in row:
                raise InputError(f"{ann}: annotated frame {p.image} is not in {seq.frames}")
            i, t = col[p.track_id], row[p.image]
            valid[i, t], boxes[i, t], kp[i, t] = True, p.box, p.keypoints
        return GroundTruth(frame_index=np.arange(T), valid=valid, person_ids=tuple(ids), keypoints2d=kp, boxes=boxes,
                           fps=float(self.options["fps"]), world="no 3D ground truth (PoseTrack is 2D)")
