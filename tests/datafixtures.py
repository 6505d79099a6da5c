"""Writers of tiny datasets in the exact on-disk layouts of PHALP, SLAHMR, EgoBody, 3DPW, PoseTrack
and the generic layout. Values follow closed forms, so tests know the answers."""

from __future__ import annotations

import json
import pickle
from dataclasses import dataclass
from pathlib import Path

import joblib
import numpy as np
from scipy.spatial.transform import Rotation

from conftest import write_images
from slahmr.body.skeleton import COCO17_TO_OPENPOSE25

W, H = 64, 48  # tiny frames


@dataclass
class TruthTrack:
    """A track with closed-form parameters: rotations about fixed axes with linear angles, so slerp
    between detections reproduces the truth exactly; linear translation."""

    tid: int
    frames: list[int]  # detected frames (0-based, on the full source)

    def root_orient(self, t):
        t = np.asarray(t, float)
        return (0.05 * t + 0.1 * self.tid)[:, None] * np.array([0.0, 1.0, 0.0])

    def pose(self, t):  # (K, 23, 3)
        t = np.asarray(t, float)
        axes = np.array([[np.cos(j), np.sin(j), 0.3] for j in range(23)])
        axes /= np.linalg.norm(axes, axis=1, keepdims=True)
        ang = 0.2 + 0.01 * t[:, None] + 0.02 * np.arange(23)[None]
        return ang[..., None] * axes[None]

    def betas(self, t):
        return np.tile(np.linspace(-1, 1, 10) * (0.5 + 0.1 * self.tid), (len(t), 1))

    def keypoints(self, t):  # (K, 17, 3) COCO in source pixels
        t = np.asarray(t, float)
        k = np.arange(17)
        x = 10 + 2 * self.tid + 0.5 * t[:, None] + k[None] * 1.5
        y = 8 + 1.0 * k[None] + 0 * t[:, None]
        c = np.tile(np.where(k % 5 == 4, 0.3, 0.9), (len(t), 1))  # every 5th point below 0.4
        return np.stack([x, y, c], -1)

    # crop camera and boxes for the pkl
    def bbox_xywh(self, t):
        t = np.asarray(t, float)
        return np.stack([5 + 0.5 * t, 4 + 0 * t, 20 + 0 * t, 30 + 0.1 * t], -1)

    def center(self, t):
        b = self.bbox_xywh(t)
        return b[:, :2] + b[:, 2:] / 2 + np.array([0.5, -0.5])  # the padded box centre differs slightly

    def cam_bbox(self, t):
        t = np.asarray(t, float)
        return np.stack([0.8 + 0.001 * t, 0.02 * t, -0.01 * t], -1)


def op25_from_coco(kp):
    op = np.zeros(kp.shape[:-2] + (25, 3))
    op[..., list(COCO17_TO_OPENPOSE25), :] = kp
    return op


def phalp_frames(names: list[str], tracks: list[TruthTrack], flavour: str = "4dhumans", size=(H, W),
                 stale: bool = True, shots: list[int] | None = None, frame_dir: str = "/data/imgs") -> dict:
    """A PHALP pkl dict: per frame, entries for every confirmed track, tracked_ids = detected ones.
    With ``stale``, tracks that are not detected in a frame still appear under ``tid`` with NaN junk."""
    cam_key, kp_key = ("camera_bbox", "extra_data") if flavour == "4dhumans" else ("camera", "vitpose")
    out = {}
    for i, name in enumerate(names):
        fr = {k: [] for k in ("tid", "bbox", "tracked_time", "center", "scale", "size", "img_path", "img_name",
                              "class_name", "conf", "annotations", "smpl", cam_key, "3d_joints", "2d_joints", "mask", kp_key)}
        if flavour == "4dhumans":
            fr["camera"] = []
        fr.update(time=i, shot=int(shots[i]) if shots else 0, frame_path=f"{frame_dir}/{name}", tracked_ids=[], tracked_bbox=[])
        for tr in tracks:
            detected = i in tr.frames
            confirmed = tr.frames[0] <= i <= tr.frames[-1] + 2
            if not (detected or (stale and confirmed)):
                continue
            t = np.array([i])
            R = Rotation.from_rotvec(np.concatenate([tr.root_orient(t), tr.pose(t)[0]], 0)).as_matrix()
            junk = np.full(3, np.nan)
            fr["tid"].append(tr.tid)
            fr["bbox"].append(tr.bbox_xywh(t)[0] if detected else np.full(4, np.nan))
            fr["tracked_time"].append(0 if detected else 1)
            fr["center"].append(tr.center(t)[0])
            fr["scale"].append(np.array([30.0]))
            fr["size"].append(list(size))
            fr["img_path"].append(f"{frame_dir}/{name}")
            fr["img_name"].append(name)
            fr["class_name"].append(0)
            fr["conf"].append(0.95)
            fr["annotations"].append([])
            fr["smpl"].append({"global_orient": R[:1], "body_pose": R[1:], "betas": tr.betas(t)[0]})
            fr[cam_key].append(tr.cam_bbox(t)[0] if detected else junk)
            if flavour == "4dhumans":
                fr["camera"].append(np.array([9.0, 9.0, 9.0]))  # full-image camera: must not be used
            fr["3d_joints"].append(np.zeros((45, 3)))
            fr["2d_joints"].append(np.zeros(90))
            fr["mask"].append(None)
            fr[kp_key].append(op25_from_coco(tr.keypoints(t)[0]))
            if detected:
                fr["tracked_ids"].append(tr.tid)
                fr["tracked_bbox"].append(tr.bbox_xywh(t)[0])
        out[f"{frame_dir}/{name}"] = fr
    return out


def write_pkl(path: Path, data: dict) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    joblib.dump(data, path, compress=3)
    return path


def write_track_preds_tree(root: Path, names: list[str], tracks: list[TruthTrack], flat: bool = False) -> Path:
    """The official export of ``tracks``: ``root/<tid:03d>/<stem>_smpl.json`` + ``_keypoints.json``."""
    from slahmr.importers.phalp import crop_camera_to_translation

    for tr in tracks:
        d = root / f"{tr.tid:03d}"
        d.mkdir(parents=True, exist_ok=True)
        for i in tr.frames:
            t = np.array([i])
            stem = Path(names[i]).stem
            b = tr.bbox_xywh(t)
            trans = crop_camera_to_translation(tr.cam_bbox(t), tr.center(t), b[:, 2:].max(1), np.array([[H, W]]))[0]
            smpl = {"betas": tr.betas(t)[0].tolist(), "body_pose": tr.pose(t)[0].tolist(),
                    "global_orient": tr.root_orient(t)[0].tolist(), "cam_trans": trans.tolist()}
            (d / f"{stem}_smpl.json").write_text(json.dumps(smpl, indent=1))
            op = op25_from_coco(tr.keypoints(t)[0])
            kp = op.reshape(-1).tolist() if flat else op.tolist()
            (d / f"{stem}_keypoints.json").write_text(json.dumps({"people": [{"pose_keypoints_2d": kp}]}, indent=1))
    return root


def write_shots(path: Path, names: list[str], shots: list[int]) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(dict(zip(names, shots)), indent=1))
    return path


def image_names(n: int, fmt: str = "{:06d}.jpg", start: int = 1) -> list[str]:
    return [fmt.format(i + start) for i in range(n)]


def write_frames(folder: Path, names: list[str]) -> Path:
    return write_images(folder, len(names), w=W, h=H, names=names)


# ---- EgoBody ---------------------------------------------------------------------------------

EGO_C2W_T = np.array([0.1, 0.2, 0.3])


def write_egobody(root: Path, seqs: dict[str, int], gender: str = "female", with_calib: bool = True) -> Path:
    """EgoBody layout with ``seqs = {name: n_frames}``; all in the val split; interactee body 1."""
    root.mkdir(parents=True, exist_ok=True)
    names = list(seqs)
    (root / "data_splits.csv").write_text("train,val,test\n" + "\n".join(f"other_{i},{n}," for i, n in enumerate(names)) + "\n")
    (root / "data_info_release.csv").write_text(
        "recording_name,start_frame,end_frame,body_idx_fpv,scene_name\n"
        + "\n".join(f"{n},1,{seqs[n]},1 {gender},seminar" for n in names) + "\n"
    )
    for name, n in seqs.items():
        rec = root / "egocentric_color" / name / "2021-09-07-155421"
        ts = [132754997786223116 + 333333 * i for i in range(n)]
        files = [f"{t}_frame_{i + 1:05d}.jpg" for i, t in enumerate(ts)]
        write_frames(rec / "PV", files)
        rows = [f"{W / 2 + 1},{H / 2 - 1},{W},{H}"]
        for i, t in enumerate(ts):
            c2w = np.eye(4)
            c2w[:3, :3] = Rotation.from_rotvec([0, 0.01 * i, 0]).as_matrix()
            c2w[:3, 3] = EGO_C2W_T + [0.01 * i, 0, 0]
            rows.append(",".join([str(t), f"{50 + i * 0.1}", f"{51 + i * 0.1}"] + [f"{v:.9f}" for v in c2w.reshape(-1)]))
        (rec / f"{ts[0]}_pv.txt").write_text("\n".join(rows) + "\n")
        kp = np.tile(op25_from_coco(TruthTrack(1, []).keypoints(np.arange(n))), (1, 1, 1))
        keep = [i for i in range(n) if i != 2]  # frame 3 has no keypoints entry
        np.savez(rec / "keypoints.npz", imgname=np.array([f"PV/{files[i]}" for i in keep]), keypoints=kp[keep])
        np.savez(rec / "valid_frame.npz", imgname=np.array([f"PV/{f}" for f in files]), valid=np.array([i % 7 != 6 for i in range(n)]))
        res = root / "smpl_interactee_val" / name / "body_idx_1" / "results"
        for i in range(n):
            if i == 4:
                continue  # a frame without a fit
            d = res / f"frame_{i + 1:05d}"
            d.mkdir(parents=True, exist_ok=True)
            with open(d / "000.pkl", "wb") as f:
                pickle.dump({"transl": np.array([[0.0, 0.0, 2.0 + 0.01 * i]]), "global_orient": np.array([[0.1, 0.0, 0.0]]),
                             "body_pose": np.full((1, 63), 0.01 * i), "betas": np.linspace(0, 1, 10)[None]}, f)
        if with_calib:
            cal = root / "calibrations" / name / "cal_trans"
            cal.mkdir(parents=True, exist_ok=True)
            h2k = np.eye(4)
            h2k[:3, 3] = [1.0, 0.0, 0.0]
            (cal / "holo_to_kinect12.json").write_text(json.dumps({"trans": h2k.tolist()}))
    return root


# ---- 3DPW ---------------------------------------------------------------------------------------


def write_3dpw(root: Path, seqs: dict[str, int], M: int = 2, split: str = "test") -> Path:
    for name, n in seqs.items():
        write_frames(root / "imageFiles" / name, [f"image_{i:05d}.jpg" for i in range(n)])
        rng = np.random.default_rng(len(name))
        poses2d = []
        for m in range(M):
            k = np.zeros((n, 3, 18))
            k[:, 0, :] = 10 + m * 20 + np.arange(18)[None]
            k[:, 1, :] = 5 + np.arange(18)[None]
            k[:, 2, :] = 0.8
            k[3, :, :] = 0  # no keypoints in frame 3
            poses2d.append(k)
        w2c = np.tile(np.eye(4), (n, 1, 1))
        w2c[:, 2, 3] = 3.0
        d = {
            "sequence": name,
            "poses": [rng.normal(0, 0.1, (n, 72)) for _ in range(M)],
            "trans": [np.tile([m * 1.0, 0.0, 0.0], (n, 1)) for m in range(M)],
            "betas": [np.linspace(0, 1, 10 if m else 300) for m in range(M)],
            "poses2d": poses2d,
            "campose_valid": [np.array([i != 5 for i in range(n)]) for _ in range(M)],
            "cam_intrinsics": np.array([[60.0, 0, 31.0], [0, 61.0, 23.0], [0, 0, 1]]),
            "cam_poses": w2c,
            "jointPositions": [rng.normal(0, 1, (n, 72)) for _ in range(M)],
            "genders": ["m", "f"][:M],
        }
        (root / "sequenceFiles" / split).mkdir(parents=True, exist_ok=True)
        with open(root / "sequenceFiles" / split / f"{name}.pkl", "wb") as f:
            pickle.dump(d, f, protocol=2)
    return root


# ---- PoseTrack ----------------------------------------------------------------------------------

POSETRACK_CATS = [{"supercategory": "person", "id": 1, "name": "person", "keypoints": [
    "nose", "head_bottom", "head_top", "left_ear", "right_ear", "left_shoulder", "right_shoulder", "left_elbow",
    "right_elbow", "left_wrist", "right_wrist", "left_hip", "right_hip", "left_knee", "right_knee", "left_ankle",
    "right_ankle"], "skeleton": []}]


def posetrack_annotations(seq: str, names: list[str], people: dict[int, list[int]], split: str = "val") -> dict:
    """PoseTrack 2018 JSON: ``people = {track_id: frames}``; keypoints of person k at frame i are
    x = 10 + 20 k + j, y = 5 + j + i (joint j), v = 1 except head_top (v = 0)."""
    images = [{"file_name": f"images/{split}/{seq}/{n}", "id": 10000 + i, "frame_id": 10000 + i, "vid_id": seq,
               "nframes": len(names), "is_labeled": True} for i, n in enumerate(names)]
    anns = []
    for k, frames in people.items():
        for i in frames:
            kp = []
            for j in range(17):
                kp += [10 + 20 * k + j, 5 + j + i, 0 if j == 2 else 1]
            anns.append({"image_id": 10000 + i, "track_id": k, "id": len(anns), "category_id": 1,
                         "bbox": [8 + 20 * k, 3 + i, 20, 22], "bbox_head": [0, 0, 1, 1], "keypoints": kp})
    return {"images": images, "annotations": anns, "categories": POSETRACK_CATS}
