"""``3dpw`` datasets: 3D Poses in the Wild, the official layout.

Under ``root``:

* ``imageFiles/<seq>/image_<idx:05d>.jpg``: the frames (30 fps);
* ``sequenceFiles/<split>/<seq>.pkl`` (pickle, latin1, numpy arrays only; option ``split``, default test) with, per
  person m of M: ``poses`` (T, 72) SMPL axis-angle, ``trans`` (T, 3), ``betas`` (>= 10,),
  ``poses2d`` (T, 3, 18) OpenPose COCO-18 channel-first, ``campose_valid`` (T,), ``genders``
  ('m'/'f'); and ``cam_intrinsics`` (3, 3), ``cam_poses`` (T, 4, 4) world-to-camera, optional
  ``jointPositions`` (T, 72): the 24 SMPL joints in the world;
* tracker output: ``slahmr/track_preds/<seq>/`` (or ``slahmr/track_gt/<seq>/`` for the "3DPW*"
  ground-truth tracks, option ``tracks: track_gt``) + ``slahmr/shot_idcs/<seq>.json``.

Validity as the official evaluation: ``campose_valid & any(poses2d > 0)``. Chunks: 100 frames as
EgoBody (sequences of at most 100 frames have none unless ``short_sequences: whole``). The official
3DPW jobs use ``track_ids: longest-2`` (set it under the dataset's ``steps.tracks``).
"""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np

from .. import InputError, safe_pickle
from ..frames import natural_key
from . import register
from .base import Adapter, DataSource, Intrinsics, Sequence, find_official_outputs, fixed_chunk_names
from .ground_truth import GroundTruth, GTCameras, SmplParams, boxes_from_keypoints

_REQUIRED = ("poses", "trans", "betas", "poses2d", "campose_valid", "cam_intrinsics", "genders")


@functools.lru_cache(maxsize=4)
def load_sequence_pkl(path: Path) -> dict:
    """A 3DPW sequence file (pickle, latin1), with its required keys checked.

    Read with the restricted unpickler (numpy arrays and containers: :mod:`slahmr.safe_pickle`),
    never with full unpickling: the workflow reads the intrinsics while it is planned (a dry run).
    """
    d = safe_pickle.load(path, "3DPW sequence file", trust=False)
    if not isinstance(d, dict):
        raise InputError(f"{path}: expected a dict")
    missing = [k for k in _REQUIRED if k not in d]
    if missing:
        raise InputError(f"{path}: missing keys {missing} of a 3DPW sequence file")
    return d


@register
class ThreeDPWAdapter(Adapter):
    type = "3dpw"
    OPTIONS = {"split": "test", "fps": 30.0, "short_sequences": "skip", "chunk_size": 100, "tracks": "track_preds"}

    def discover(self) -> list[Sequence]:
        self._require_root()
        sdir = self.root / "sequenceFiles" / self.options["split"]
        if not sdir.is_dir():
            raise InputError(f"dataset {self.name!r}: {sdir} not found")
        if self.options["tracks"] not in ("track_preds", "track_gt"):
            raise InputError(f"dataset {self.name!r}: option tracks must be track_preds or track_gt")
        seqs = []
        for pkl in sorted(sdir.glob("*.pkl"), key=lambda p: natural_key(p.name)):
            name = pkl.stem
            img = self.root / "imageFiles" / name
            if not img.is_dir():
                raise InputError(f"dataset {self.name!r}: {pkl.name} has no image folder {img}")
            n = sum(1 for p in img.glob("*.jpg"))
            extra: dict = {"sequence_file": pkl}
            src, shots = find_official_outputs(self.root / "slahmr", name)
            if self.options["tracks"] == "track_gt":
                gt_dir = self.root / "slahmr" / "track_gt" / name
                src = DataSource("track_preds", gt_dir, shots) if gt_dir.is_dir() else None
            if src is not None:
                extra["tracks"] = src
            seqs.append(Sequence(name, img, fps=float(self.options["fps"]), n_frames=n, extra=extra))
        return seqs

    def chunks(self, seq: Sequence) -> list[str]:
        return fixed_chunk_names(seq.n_frames or 0, int(self.options["chunk_size"]), self.options["short_sequences"])

    def intrinsics(self, seq: Sequence) -> Intrinsics:
        K = np.asarray(load_sequence_pkl(seq.extra["sequence_file"])["cam_intrinsics"], dtype=np.float64)
        if K.shape != (3, 3):
            raise InputError(f"{seq.extra['sequence_file']}: cam_intrinsics has shape {K.shape}, expected (3, 3)")
        return Intrinsics(np.array([K[0, 0], K[1, 1], K[0, 2], K[1, 2]]), str(seq.extra["sequence_file"]))

    def ground_truth(self, seq: Sequence) -> GroundTruth:
        from ..importers.common import to_coco17  # lazy: the importers import torch; the workflow plans with this package

        path = seq.extra["sequence_file"]
        d = load_sequence_pkl(path)
        M = len(d["poses"])
        poses = np.stack([np.asarray(x, dtype=np.float64) for x in d["poses"]])  # (M, T, 72)
        if poses.ndim != 3 or poses.shape[-1] != 72:
            raise InputError(f"{path}: poses must be M x (T, 72), found {poses.shape}")
        T = poses.shape[1]

        def stack(key, shape):
            a = np.stack([np.asarray(x, dtype=np.float64) for x in d[key]])
            if a.shape[:2] != (M, T) or a.shape[2:] != shape:
                raise InputError(f"{path}: {key} must be M x (T, {', '.join(map(str, shape))}), found {a.shape}")
            return a

        trans = stack("trans", (3,))
        kp = stack("poses2d", (3, 18))
        cam_valid = stack("campose_valid", ()).astype(bool)
        for name, a in (("poses", poses), ("trans", trans), ("poses2d", kp)):
            if not np.isfinite(a).all():
                raise InputError(f"{path}: {name} has non-finite values")
        betas = np.stack([np.asarray(b, dtype=np.float64).reshape(-1)[:10] for b in d["betas"]])
        genders = tuple("male" if str(g).startswith("m") else "female" for g in d["genders"])
        valid = cam_valid & (kp.reshape(M, T, -1) > 0).any(-1)
        kp2d = to_coco17(np.swapaxes(kp, -1, -2), "openpose18")
        cams = None
        if "cam_poses" in d:
            w2c = np.asarray(d["cam_poses"], dtype=np.float64)
            if w2c.shape != (T, 4, 4):
                raise InputError(f"{path}: cam_poses has shape {w2c.shape}, expected ({T}, 4, 4)")
            cams = GTCameras(w2c[:, :3, :3], w2c[:, :3, 3])
        joints = None
        if "jointPositions" in d:
            jp = stack("jointPositions", (72,)).reshape(M, T, 24, 3)
            joints = jp[:, :, :22]
        return GroundTruth(
            frame_index=np.arange(T),
            valid=valid,
            person_ids=tuple(str(i) for i in range(M)),
            joints_world=joints,
            smpl=SmplParams(poses[..., :3], poses[..., 3:66].reshape(M, T, 21, 3), trans,
                            np.repeat(betas[:, None], T, axis=1), genders),
            keypoints2d=kp2d,
            boxes=boxes_from_keypoints(kp2d),
            cameras=cams,
            intrinsics=self.intrinsics(seq).values,
            fps=float(self.options["fps"]),
            world="3DPW world frame (metres)",
        )
