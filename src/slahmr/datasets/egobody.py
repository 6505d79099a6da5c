"""``egobody`` datasets: EgoBody (HoloLens egocentric video of an interactee), the official layout.

Under ``root``:

* ``data_splits.csv``: columns ``train``/``val``/``test`` of recording names (option ``split``, default val);
* ``data_info_release.csv``: ``recording_name``, ``body_idx_fpv`` = ``"<body idx> <gender>"`` of the interactee;
* ``egocentric_color/<seq>/<date>/PV/<timestamp>_frame_<idx:05d>.jpg``: the frames (30 fps);
* ``egocentric_color/<seq>/<date>/<...>_pv.txt``: line 1 ``cx,cy,w,h``; then per frame
  ``timestamp,fx,fy,<16 numbers of the PV camera-to-world 4x4, row-major>`` (HoloLens world, OpenGL axes);
* ``egocentric_color/<seq>/<date>/keypoints.npz`` (``imgname``, ``keypoints`` (N, 25, 3) OpenPose) and
  ``valid_frame.npz`` (``imgname``, ``valid``): ground-truth 2D keypoints and valid frames;
* ``smpl_interactee_<split>/<seq>/body_idx_<i>/results/frame_<idx>/000.pkl`` (or ``smpl_interactee/``):
  the interactee's SMPL fit per frame (``transl``, ``global_orient``, ``body_pose`` (1, 63), ``betas`` (1, 10)),
  in the Kinect-12 frame;
* ``calibrations/<seq>/cal_trans/holo_to_kinect12.json`` (``trans``: 4x4): optional; with it the
  ground-truth cameras are given in the Kinect-12 (body) frame;
* tracker output of the official preprocessing: ``slahmr/track_preds/<seq>/`` + ``slahmr/shot_idcs/<seq>.json``
  (or the raw pkl under ``slahmr/phalp_out/``; also under ``slahmr/<split>/``).

Chunks: 100 frames, the last absorbing the remainder (``range(0, N, 100)``, last boundary = N); a
sequence of at most 100 frames has no chunk (official), unless option ``short_sequences: whole``.
"""

from __future__ import annotations

import csv
import json
import logging
from pathlib import Path

import numpy as np

from .. import InputError, safe_pickle
from .._util import load_npz
from ..frames import natural_key
from . import register
from .base import Adapter, Intrinsics, Sequence, find_official_outputs, fixed_chunk_names
from .generic import read_intrinsics_txt
from .ground_truth import GroundTruth, GTCameras, SmplParams, boxes_from_keypoints

log = logging.getLogger(__name__)

GL_TO_CV = np.diag([1.0, -1.0, -1.0, 1.0])  # OpenGL camera axes (y up, z back) -> OpenCV


def read_split(root: Path, split: str) -> list[str]:
    path = root / "data_splits.csv"
    if not path.is_file():
        raise InputError(f"{path}: EgoBody split file not found (or list the sequences in the config)")
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows or split not in rows[0]:
        raise InputError(f"{path}: no column {split!r} (columns: {list(rows[0]) if rows else []})")
    return [r[split] for r in rows if r.get(split)]


def read_body_info(root: Path, seq: str) -> tuple[int, str]:
    """(interactee body index, gender) from ``data_info_release.csv`` ``body_idx_fpv``."""
    path = root / "data_info_release.csv"
    if not path.is_file():
        raise InputError(f"{path}: EgoBody recording info not found (needed for the interactee's body index and gender)")
    with open(path, newline="") as f:
        for r in csv.DictReader(f):
            if r.get("recording_name") == seq:
                try:
                    idx, gender = r["body_idx_fpv"].split()
                    return int(idx), gender
                except (KeyError, ValueError):
                    raise InputError(f"{path}: {seq}: body_idx_fpv must be '<index> <gender>', found {r.get('body_idx_fpv')!r}") from None
    raise InputError(f"{path}: no recording named {seq!r}")


def read_pv_txt(path: Path) -> tuple[np.ndarray, dict[str, tuple[float, float, np.ndarray]]]:
    """``*_pv.txt`` -> ([cx, cy, w, h], {timestamp: (fx, fy, c2w 4x4)})."""
    lines = [ln.strip() for ln in path.read_text().splitlines() if ln.strip()]
    if not lines:
        raise InputError(f"{path}: empty camera file")
    try:
        head = np.array([float(x) for x in lines[0].replace("(", "").replace(")", "").split(",")])
    except ValueError:
        raise InputError(f"{path}: line 1 must be 'cx,cy,w,h'") from None
    if head.shape != (4,):
        raise InputError(f"{path}: line 1 must hold 4 numbers cx,cy,w,h, found {len(head)}")
    rows = {}
    for i, ln in enumerate(lines[1:], 2):
        tok = ln.split(",")
        if len(tok) != 19:
            raise InputError(f"{path}: line {i}: expected timestamp,fx,fy and 16 numbers, found {len(tok)} fields")
        try:
            v = np.array([float(x) for x in tok[1:]])
        except ValueError:
            raise InputError(f"{path}: line {i}: non-numeric field") from None
        if not np.isfinite(v).all():
            raise InputError(f"{path}: line {i}: non-finite value")
        rows[tok[0].strip()] = (v[0], v[1], v[2:].reshape(4, 4))
    return head, rows


def _frame_id(name: str) -> str:
    """``<timestamp>_frame_01888.jpg`` -> ``frame_01888``."""
    return Path(name).stem.split("_", 1)[1] if "_" in Path(name).stem else Path(name).stem


def _npz_by_name(path: Path, key: str) -> dict[str, np.ndarray]:
    z = load_npz(path, "EgoBody npz")
    if "imgname" not in z or key not in z:
        raise InputError(f"{path}: expected keys 'imgname' and {key!r}, found {sorted(z)}")
    return {Path(str(n)).name: v for n, v in zip(z["imgname"], z[key])}


@register
class EgoBodyAdapter(Adapter):
    type = "egobody"
    OPTIONS = {"split": "val", "fps": 30.0, "short_sequences": "skip", "chunk_size": 100, "smpl_dir": None}

    def discover(self) -> list[Sequence]:
        self._require_root()
        names = self.spec.get("sequences") or read_split(self.root, self.options["split"])
        seqs = []
        for name in names:
            matches = sorted(self.root.glob(f"egocentric_color/{name}/*/PV"))
            if len(matches) != 1:
                if not matches:
                    log.warning("dataset %s: %s has no egocentric_color/%s/*/PV folder; skipped", self.name, name, name)
                    continue
                raise InputError(f"dataset {self.name!r}: {name} has {len(matches)} PV folders {matches}; expected one")
            pv = matches[0]
            images = sorted((p.name for p in pv.glob("*.jpg")), key=natural_key)  # the frames step's order
            if not images:
                raise InputError(f"{pv}: no jpg frames")
            src, shots = find_official_outputs(self.root / "slahmr", name, ("", self.options["split"]))
            extra = {"pv_dir": pv, "rec_dir": pv.parent, "images": images}
            if src is not None:
                extra["tracks"] = src
            seqs.append(Sequence(name, pv, fps=float(self.options["fps"]), n_frames=len(images), extra=extra))
        return seqs

    def chunks(self, seq: Sequence) -> list[str]:
        return fixed_chunk_names(seq.n_frames or 0, int(self.options["chunk_size"]), self.options["short_sequences"])

    def _pv(self, seq: Sequence) -> tuple[np.ndarray, list]:
        files = list(seq.extra["rec_dir"].glob("*pv.txt"))
        if len(files) != 1:
            raise InputError(f"{seq.extra['rec_dir']}: expected one *_pv.txt camera file, found {len(files)}")
        head, rows = read_pv_txt(files[0])
        per = []
        for name in seq.extra["images"]:
            ts = name.split("_")[0]
            if ts not in rows:
                raise InputError(f"{files[0]}: no camera row for frame {name} (timestamp {ts})")
            per.append(rows[ts])
        return head, per

    def intrinsics(self, seq: Sequence) -> Intrinsics | None:
        pv = list(seq.extra["rec_dir"].glob("*pv.txt"))
        if pv:
            head, per = self._pv(seq)
            cx, cy = head[0], head[1]
            return Intrinsics(np.array([[fx, fy, cx, cy] for fx, fy, _ in per]), str(pv[0]))
        exported = self.root / "slahmr" / "cameras_gt" / seq.name / "intrinsics.txt"
        if exported.is_file():
            return Intrinsics(read_intrinsics_txt(exported), str(exported))
        return None

    def _smpl_dir(self, seq: Sequence, body_idx: int) -> Path:
        cands = [self.options["smpl_dir"]] if self.options["smpl_dir"] else [
            f"smpl_interactee_{self.options['split']}", "smpl_interactee"]
        for c in cands:
            d = self.root / c / seq.name / f"body_idx_{body_idx}" / "results"
            if d.is_dir():
                return d
        raise InputError(f"dataset {self.name!r}: no interactee SMPL folder {cands[0]}/{seq.name}/body_idx_{body_idx}/results under {self.root}")

    def ground_truth(self, seq: Sequence) -> GroundTruth:
        """The interactee: gendered SMPL per frame (Kinect-12 frame), valid frames, OpenPose keypoints,
        per-frame intrinsics, and metric cameras when the HoloLens-to-Kinect calibration exists."""
        images = seq.extra["images"]
        T = len(images)
        body_idx, gender = read_body_info(self.root, seq.name)
        d = self._smpl_dir(seq, body_idx)
        ro, pb, tr, be = (np.zeros((1, T, 3)), np.zeros((1, T, 21, 3)), np.zeros((1, T, 3)), np.zeros((1, T, 10)))
        have = np.zeros(T, bool)
        for t, name in enumerate(images):
            f = d / _frame_id(name) / "000.pkl"
            if not f.is_file():
                continue
            p = safe_pickle.load(f, "EgoBody SMPL-X fit", encoding="ASCII")
            try:
                ro[0, t] = np.asarray(p["global_orient"]).reshape(3)
                pb[0, t] = np.asarray(p["body_pose"]).reshape(-1, 3)[:21]
                tr[0, t] = np.asarray(p["transl"]).reshape(3)
                be[0, t] = np.asarray(p["betas"]).reshape(-1)[:10]
            except (KeyError, ValueError) as e:
                raise InputError(f"{f}: expected transl (1,3), global_orient (1,3), body_pose (1,63), betas (1,10): {e}") from None
            if not all(np.isfinite(a[0, t]).all() for a in (ro, pb, tr, be)):
                raise InputError(f"{f}: non-finite SMPL parameter")
            have[t] = True
        rec = seq.extra["rec_dir"]
        valid = have.copy()
        if (rec / "valid_frame.npz").is_file():
            vd = _npz_by_name(rec / "valid_frame.npz", "valid")
            valid &= np.array([bool(vd.get(n, False)) for n in images])
        kp2d = None
        if (rec / "keypoints.npz").is_file():
            from ..importers.common import layout_for, to_coco17  # lazy: the importers import torch; the workflow plans with this package

            kd = _npz_by_name(rec / "keypoints.npz", "keypoints")
            raw = np.stack([np.asarray(kd[n], dtype=np.float64).reshape(-1, 3) if n in kd else np.zeros((25, 3)) for n in images])
            kp2d = to_coco17(raw, layout_for(raw.shape[1], str(rec / "keypoints.npz")))[None]
        intr = self.intrinsics(seq)
        cams, world, notes = None, "EgoBody Kinect-12 frame (metres)", ()
        calib = self.root / "calibrations" / seq.name / "cal_trans" / "holo_to_kinect12.json"
        if calib.is_file() and list(rec.glob("*pv.txt")):
            h2k = np.array(json.loads(calib.read_text())["trans"], dtype=np.float64)
            k2h = np.linalg.inv(h2k)
            _, per = self._pv(seq)
            w2c = np.stack([GL_TO_CV @ np.linalg.inv(c2w) @ k2h for _, _, c2w in per])
            cams = GTCameras(w2c[:, :3, :3], w2c[:, :3, 3])
        else:
            notes = ("no holo_to_kinect12 calibration: no ground-truth cameras",)
        return GroundTruth(
            frame_index=np.arange(T),
            valid=valid[None],
            person_ids=(f"interactee_{body_idx}",),
            smpl=SmplParams(ro, pb, tr, be, (gender,)),
            keypoints2d=kp2d,
            boxes=None if kp2d is None else boxes_from_keypoints(kp2d),
            cameras=cams,
            intrinsics=None if intr is None else intr.values,
            fps=float(self.options["fps"]),
            world=world,
            notes=notes,
        )
