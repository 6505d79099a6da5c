"""Dataset adapters on fixtures in the exact official layouts: EgoBody, 3DPW, PoseTrack, the official
custom-video layout and the generic layout; chunking, intrinsics, ground truth, errors."""

import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from datafixtures import (
    EGO_C2W_T,
    H,
    TruthTrack,
    W,
    image_names,
    phalp_frames,
    posetrack_annotations,
    write_3dpw,
    write_egobody,
    write_frames,
    write_pkl,
    write_shots,
    write_track_preds_tree,
)
from slahmr import ConfigError, InputError
from slahmr.datasets import default_intrinsics, fixed_chunks, get_adapter
from slahmr.datasets.generic import GenericPaths, write_meta
from slahmr.datasets.ground_truth import (
    GroundTruth,
    SmplParams,
    read_cameras_npz,
    read_gt_npz,
    write_cameras_npz,
    write_gt_npz,
)
from slahmr.pipeline import Plan


def test_fixed_chunks_official_rule():
    assert fixed_chunks(80) == [] and fixed_chunks(100) == []
    assert fixed_chunks(101) == [(0, 101)]
    assert fixed_chunks(200) == [(0, 200)]
    assert fixed_chunks(250) == [(0, 100), (100, 250)]
    assert fixed_chunks(399) == [(0, 100), (100, 200), (200, 399)]
    assert fixed_chunks(400) == [(0, 100), (100, 200), (200, 400)]


def test_default_intrinsics():
    assert default_intrinsics(640, 480).tolist() == [560, 560, 320, 240]


def test_unknown_adapter_option():
    with pytest.raises(ConfigError, match=r"unknown options \['spilt'\]"):
        get_adapter({"name": "e", "type": "egobody", "root": ".", "options": {"spilt": "val"}})


# ---- EgoBody -------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def egobody(tmp_path_factory):
    root = write_egobody(tmp_path_factory.mktemp("egobody"), {"recording_20210907_S02_S01_01": 12, "recording_short": 3})
    tp = root / "slahmr" / "track_preds" / "recording_20210907_S02_S01_01"
    tp.mkdir(parents=True)
    return root


def test_egobody_discovery_chunks_intrinsics(egobody):
    a = get_adapter({"name": "eb", "type": "egobody", "root": str(egobody), "options": {"chunk_size": 5}})
    seqs = {s.name: s for s in a.sequences()}
    assert list(seqs) == ["recording_20210907_S02_S01_01", "recording_short"]
    s = seqs["recording_20210907_S02_S01_01"]
    assert s.frames.name == "PV" and s.n_frames == 12 and s.fps == 30.0
    assert a.chunks(s) == ["0-5", "5-12"]  # the last chunk absorbs the remainder
    assert a.chunks(seqs["recording_short"]) == []  # <= chunk size: no chunk (official)
    whole = get_adapter({"name": "eb", "type": "egobody", "root": str(egobody), "options": {"chunk_size": 5, "short_sequences": "whole"}})
    assert whole.chunks(whole.sequence("recording_short")) == ["0-3"]
    assert a.tracks_source(s).format == "track_preds" and a.tracks_source(seqs["recording_short"]) is None
    k = a.intrinsics(s)
    assert k.values.shape == (12, 4)
    np.testing.assert_allclose(k.values[3], [50.3, 51.3, W / 2 + 1, H / 2 - 1])
    np.testing.assert_allclose(k.for_frames(np.array([3, 4]), scale=0.5)[0], 0.5 * k.values[3])


def test_egobody_ground_truth(egobody):
    a = get_adapter({"name": "eb", "type": "egobody", "root": str(egobody)})
    s = a.sequence("recording_20210907_S02_S01_01")
    gt = a.ground_truth(s)
    assert gt.num_people == 1 and gt.smpl.genders == ("female",) and gt.joints_world is None
    # valid = a fit exists (not frame 5) and valid_frame.npz (not frame 7)
    assert gt.valid[0].tolist() == [i not in (4, 6) for i in range(12)]
    np.testing.assert_allclose(gt.smpl.trans[0, 3], [0, 0, 2.03])
    np.testing.assert_allclose(gt.smpl.pose_body[0, 3], np.full((21, 3), 0.03))
    # OpenPose-25 keypoints -> COCO-17; frame 3 had no entry -> zeros
    truth = TruthTrack(1, []).keypoints(np.arange(12))
    np.testing.assert_allclose(gt.keypoints2d[0, 5], truth[5])
    assert (gt.keypoints2d[0, 2] == 0).all()
    assert gt.boxes[0, 5, 0] == pytest.approx(truth[5, :, 0].min())
    # cameras: x_cv = F inv(c2w) inv(holo_to_kinect12) x_kinect
    i = 4
    c2w = np.eye(4)
    c2w[:3, :3] = Rotation.from_rotvec([0, 0.01 * i, 0]).as_matrix()
    c2w[:3, 3] = EGO_C2W_T + [0.01 * i, 0, 0]
    x_k = np.array([0.3, -0.2, 2.5])
    x_h = x_k + [-1.0, 0, 0]  # kinect -> holo world = inverse of the +x shift
    x_gl = np.linalg.inv(c2w) @ np.r_[x_h, 1]
    expect = np.diag([1, -1, -1]) @ x_gl[:3]
    np.testing.assert_allclose(gt.cameras.R_w2c[i] @ x_k + gt.cameras.t_w2c[i], expect, atol=1e-6)
    with pytest.raises(InputError, match="configure the gendered SMPL"):
        gt.joints()
    j = gt.joints(lambda smpl: np.zeros(smpl.trans.shape[:2] + (22, 3)))
    assert j.shape == (1, 12, 22, 3)


def test_egobody_errors(tmp_path):
    with pytest.raises(InputError, match="data_splits.csv: EgoBody split file not found"):
        get_adapter({"name": "eb", "type": "egobody", "root": str(tmp_path)}).sequences()
    root = write_egobody(tmp_path / "eb", {"rec_a": 4})
    with pytest.raises(InputError, match=r"data_splits.csv: no column 'tset'"):
        get_adapter({"name": "eb", "type": "egobody", "root": str(root), "options": {"split": "tset"}}).sequences()
    (root / "data_info_release.csv").write_text("recording_name,body_idx_fpv\nrec_a,1\n")
    a = get_adapter({"name": "eb", "type": "egobody", "root": str(root)})
    with pytest.raises(InputError, match="body_idx_fpv must be '<index> <gender>'"):
        a.ground_truth(a.sequence("rec_a"))


# ---- 3DPW ----------------------------------------------------------------------------------------


def test_3dpw_adapter_and_ground_truth(tmp_path):
    root = write_3dpw(tmp_path / "3dpw", {"downtown_walking_00": 12, "office_phoneCall_00": 4})
    write_track_preds_tree(root / "slahmr" / "track_preds" / "downtown_walking_00", [f"image_{i:05d}.jpg" for i in range(12)],
                           [TruthTrack(1, list(range(12)))])
    (root / "slahmr" / "track_gt" / "downtown_walking_00").mkdir(parents=True)
    a = get_adapter({"name": "pw", "type": "3dpw", "root": str(root), "options": {"chunk_size": 5}})
    seqs = {s.name: s for s in a.sequences()}
    assert list(seqs) == ["downtown_walking_00", "office_phoneCall_00"]
    s = seqs["downtown_walking_00"]
    assert a.chunks(s) == ["0-5", "5-12"] and a.chunks(seqs["office_phoneCall_00"]) == []
    assert a.tracks_source(s).path.parent.name == "track_preds"
    gt_tracks = get_adapter({"name": "pw", "type": "3dpw", "root": str(root), "options": {"tracks": "track_gt"}})
    assert gt_tracks.tracks_source(gt_tracks.sequence("downtown_walking_00")).path.parent.name == "track_gt"
    assert a.intrinsics(s).values.tolist() == [60, 61, 31, 23]
    gt = a.ground_truth(s)
    assert gt.num_people == 2 and gt.smpl.genders == ("male", "female")
    assert gt.smpl.betas.shape == (2, 12, 10)  # first 10 of 300 betas
    assert gt.smpl.pose_body.shape == (2, 12, 21, 3) and gt.joints_world.shape == (2, 12, 22, 3)
    # valid = campose_valid (not frame 5) & any keypoint (not frame 3)
    assert gt.valid[0].tolist() == [i not in (3, 5) for i in range(12)]
    # poses2d (3, 18) OpenPose COCO-18 -> COCO-17: left_shoulder = OP18 joint 5
    np.testing.assert_allclose(gt.keypoints2d[1, 0, 5], [10 + 20 + 5, 5 + 5, 0.8])
    np.testing.assert_allclose(gt.cameras.t_w2c[0], [0, 0, 3])
    shifted = gt.on_frames(np.array([2, 11, 40]))
    assert shifted.valid.shape == (2, 3) and not shifted.valid[:, 2].any()
    np.testing.assert_allclose(shifted.smpl.trans[1, 0], [1, 0, 0])


# ---- PoseTrack -----------------------------------------------------------------------------------


def test_posetrack_adapter(tmp_path):
    root = tmp_path / "posetrack_data"
    names = image_names(6, "{:06d}.jpg", start=0)
    for seq in ("000342_mpii_test", "000522_mpii_test"):
        write_frames(root / "images" / "val" / seq, names)
    (root / "annotations" / "val").mkdir(parents=True)
    (root / "annotations" / "val" / "000342_mpii_test.json").write_text(
        json.dumps(posetrack_annotations("000342_mpii_test", names, {0: [0, 1, 2], 4: [2, 3]})))
    tp = write_track_preds_tree(root / "slahmr" / "val" / "track_preds" / "000342_mpii_test", names, [TruthTrack(1, [0, 1, 2, 3])])
    write_shots(root / "slahmr" / "val" / "shot_idcs" / "000342_mpii_test.json", names, [0, 0, 0, 1, 1, 1])
    a = get_adapter({"name": "pt", "type": "posetrack", "root": str(root)})
    seqs = {s.name: s for s in a.sequences()}
    s = seqs["000342_mpii_test"]
    assert a.chunks(s) == ["shot-0", "shot-1"] and a.chunks(seqs["000522_mpii_test"]) == ["all"]
    assert a.tracks_source(s).path == tp and a.keypoints_source(s).format == "track_preds_json"
    assert a.intrinsics(s) is None and a.ground_truth(seqs["000522_mpii_test"]) is None
    gt = a.ground_truth(s)
    assert gt.person_ids == ("0", "4") and gt.valid.tolist() == [[1, 1, 1, 0, 0, 0], [0, 0, 1, 1, 0, 0]]
    np.testing.assert_allclose(gt.boxes[1, 3], [88, 6, 108, 28])
    np.testing.assert_allclose(gt.keypoints2d[0, 1, 0], [10, 6, 1])  # nose of person 0 in frame 1
    ann = get_adapter({"name": "pt", "type": "posetrack", "root": str(root), "options": {"tracks": "annotations"}})
    with pytest.raises(InputError, match="tracks: annotations, but .*000522_mpii_test.json does not exist"):
        ann.sequences()


# ---- video (official custom layout) ---------------------------------------------------------


def test_video_official_layout_with_pkl_and_shots(tmp_path):
    root = tmp_path / "custom"
    names = image_names(5)
    write_frames(root / "images" / "street", names)
    write_frames(root / "images" / "park", names)
    write_pkl(root / "slahmr" / "phalp_out" / "street" / "street.pkl", phalp_frames(names, [TruthTrack(1, [0, 1, 2])]))
    write_track_preds_tree(root / "slahmr" / "track_preds" / "park", names, [TruthTrack(1, [0, 1, 2])])
    write_shots(root / "slahmr" / "shot_idcs" / "park.json", names, [0, 0, 1, 1, 1])
    plan = Plan({"datasets": [{"name": "c", "type": "video", "root": str(root)}]})
    assert plan.tracks_source("c", "street").format == "phalp_pkl"
    assert plan.keypoints_source("c", "street").format == "vitpose_pkl"
    assert plan.chunks("c", "street") == ["all"] and plan.chunks("c", "park") == ["shot-0", "shot-1"]
    p = plan.params("tracks", "c", "park")
    assert p["format"] == "track_preds" and p["shots"].endswith("park.json") and p["chunks"] == ["shot-0", "shot-1"]
    assert plan.tracks_inputs("c", "park")["shots"].endswith("park.json")
    targets = plan.final_targets()  # exports of every chunk; no report (no ground truth)
    assert targets[0].endswith("results/c/park/shot-0/world_results_stage3.npz")
    assert targets[1].endswith("results/c/park/shot-1/world_results_stage3.npz")
    assert not any(t.endswith("metrics.md") for t in targets)


# ---- generic ---------------------------------------------------------------------------------


def _gt(P=1, T=6):
    rng = np.random.default_rng(0)
    return GroundTruth(frame_index=np.arange(T), valid=np.ones((P, T), bool), person_ids=tuple(f"p{i}" for i in range(P)),
                       joints_world=rng.normal(size=(P, T, 22, 3)), floor_plane=np.array([0, -1.0, 0, 1.2]), fps=25.0,
                       world="demo world, y down")


def test_generic_layout_roundtrip(tmp_path):
    names = image_names(6)
    seq = GenericPaths(tmp_path / "ds" / "walk")
    write_frames(seq.frames, names)
    write_meta(seq.meta, 25.0)
    write_track_preds_tree(seq.track_preds, names, [TruthTrack(1, list(range(6)))])
    write_shots(seq.shots, names, [0] * 6)
    write_gt_npz(seq.gt, _gt())
    R = np.tile(np.eye(3), (6, 1, 1))
    write_cameras_npz(seq.cameras_gt, R, np.tile([0, 0, 2.0], (6, 1)), np.tile([40, 40, 32, 24.0], (6, 1)))
    vid = GenericPaths(tmp_path / "ds" / "clip")
    vid.dir.mkdir()
    (vid.dir / "video.mp4").write_bytes(b"")
    (vid.intrinsics).write_text("50 50 32 24\n")
    (tmp_path / "ds" / "notes").mkdir()  # no frame source: not a sequence
    a = get_adapter({"name": "g", "type": "generic", "root": str(tmp_path / "ds")})
    seqs = {s.name: s for s in a.sequences()}
    assert list(seqs) == ["clip", "walk"]
    w = seqs["walk"]
    assert w.fps == 25.0 and w.n_frames == 6 and seqs["clip"].fps is None
    assert a.chunks(w) == ["shot-0"] and a.chunks(seqs["clip"]) == ["all"]
    assert a.tracks_source(w).format == "track_preds" and a.tracks_source(seqs["clip"]) is None
    assert a.keypoints_source(w).format == "track_preds_json"
    assert a.intrinsics(w).values.shape == (6, 4) and a.intrinsics(seqs["clip"]).values.tolist() == [50, 50, 32, 24]
    gt = a.ground_truth(w)
    assert gt.fps == 25.0 and gt.person_ids == ("p0",) and gt.world == "demo world, y down"
    np.testing.assert_allclose(gt.joints(), _gt().joints_world)
    np.testing.assert_allclose(gt.cameras.t_w2c[2], [0, 0, 2])
    assert gt.intrinsics.shape == (6, 4)
    np.testing.assert_allclose(gt.floor_plane, [0, -1, 0, 1.2])
    assert a.ground_truth(seqs["clip"]) is None


def test_generic_smpl_ground_truth_and_errors(tmp_path):
    P, T = 2, 4
    smpl = SmplParams(np.zeros((P, T, 3)), np.zeros((P, T, 21, 3)), np.ones((P, T, 3)), np.zeros((P, T, 10)), ("male", "neutral"))
    write_gt_npz(tmp_path / "gt.npz", GroundTruth(frame_index=np.arange(T), valid=np.ones((P, T), bool), smpl=smpl))
    gt = read_gt_npz(tmp_path / "gt.npz")
    assert gt.smpl.genders == ("male", "neutral") and gt.joints_world is None
    np.savez(tmp_path / "bad.npz", valid=np.ones((1, 3), bool), joints=np.zeros((1, 3, 22, 3)))
    with pytest.raises(InputError, match=r"bad.npz: unknown keys \['joints'\]"):
        read_gt_npz(tmp_path / "bad.npz")
    np.savez(tmp_path / "bad.npz", valid=np.ones((1, 3), bool), joints_world=np.zeros((1, 3, 21, 3)))
    with pytest.raises(InputError, match=r"joints_world has shape \(1, 3, 21, 3\), expected \(1, 3, 22, 3\)"):
        read_gt_npz(tmp_path / "bad.npz")
    jw = np.zeros((1, 3, 22, 3))
    jw[0, 1, 5, 2] = np.nan
    np.savez(tmp_path / "bad.npz", valid=np.ones((1, 3), bool), joints_world=jw)
    with pytest.raises(InputError, match=r"'joints_world' has a non-finite value at index \(0, 1, 5, 2\)"):
        read_gt_npz(tmp_path / "bad.npz")
    np.savez(tmp_path / "cams.npz", R_w2c=np.tile(2 * np.eye(3), (3, 1, 1)), t_w2c=np.zeros((3, 3)), intrins=np.ones((3, 4)))
    with pytest.raises(InputError, match=r"R_w2c\[0\] is not a rotation"):
        read_cameras_npz(tmp_path / "cams.npz")
    np.savez(tmp_path / "cams.npz", R_w2c=np.tile(np.eye(3), (3, 1, 1)), t_w2c=np.zeros((3, 3)))
    with pytest.raises(InputError, match=r"missing \['intrins'\]"):
        read_cameras_npz(tmp_path / "cams.npz")
    d = tmp_path / "ds" / "s"
    write_frames(d / "frames", image_names(2))
    (d / "video.mp4").write_bytes(b"")
    with pytest.raises(InputError, match="both frames/ and video.mp4"):
        get_adapter({"name": "g", "type": "generic", "root": str(tmp_path / "ds")}).sequences()
    (d / "video.mp4").unlink()
    (d / "meta.json").write_text(json.dumps({"fps": 30, "rate": 2}))
    with pytest.raises(InputError, match=r"meta.json: unknown keys \['rate'\]"):
        get_adapter({"name": "g", "type": "generic", "root": str(tmp_path / "ds")}).sequences()
