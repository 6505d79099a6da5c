"""The independent ground truth (``truth: skeleton``): BVH skeletons scaled to drawn statures, COCO
landmarks on the skeleton, the tracker in SMPL convention from the skeleton, the shipped store."""

import fnmatch
import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch

from slahmr import InputError, artifacts
from slahmr.body.kinematics import forward_kinematics
from slahmr.body.skeleton import COCO17, SMPL_PARENTS
from slahmr.cli import main
from slahmr.datasets.ground_truth import read_cameras_npz, read_gt_npz
from slahmr.geometry import rotvec_to_rotmat
from slahmr.synth import skeleton as sk
from slahmr.synth.cast import SkeletonCast
from slahmr.synth.demo import generate
from slahmr.synth.spec import SequenceSpec
from synth_helpers import assert_same_tree

TINY = SequenceSpec("tinysk", frames=10, people=2, camera="walk", width=160, height=120, seed=3, truth="skeleton",
                    clips=("dataset-2_walk_masculine_006", "dataset-2_run_exhausted_006"))
VALIDATION = ("dataset-1_*_happy_*", "dataset-2_*_006", "131_01")  # train_prior.validation
LIMB_BONES = ((1, 4), (4, 7), (2, 5), (5, 8), (16, 18), (18, 20), (17, 19), (19, 21))  # thighs, shins, arms, forearms


@pytest.fixture(scope="module")
def seqs(tmp_path_factory):
    root = tmp_path_factory.mktemp("synthsk")
    a = generate(TINY, root / "noisy")
    b = generate(replace(TINY, name="exact", noise=0.0, image_noise=0.0, image_format="png"), root / "exact")
    return root, a, b


def _people(seq: Path) -> list[dict]:
    return json.loads(json.loads((seq / "meta.json").read_text())["description"])["people"]


def test_shipped_store_is_held_out_bandai_data_with_its_licence():
    store = sk.load_skeletons()
    assert store.source.name == "bandai-namco" and len(store.clips) >= 10
    for name, clip in store.clips.items():
        assert any(fnmatch.fnmatchcase(name, p) for p in VALIDATION), name  # never a training clip of the priors
        assert clip.licence == "CC BY-NC 4.0" and len(clip) > 10
    assert "Bandai Namco" in store.attribution and store.neutral[0] in store.clips
    cal = sk.calibration()
    assert 1.5 < cal.stature < 1.7  # the capture performer, measured at the neutral frame
    # a missing file fails with its name
    with pytest.raises(InputError, match="not found"):
        sk.load_skeletons("/nonexistent/skeletons.h5")


def _bvh_text(m) -> str:
    """A BVH file of a parsed motion (hierarchy and rows as they are)."""
    s = m.skeleton
    kids = {j: [k for k, p in enumerate(s.parents) if p == j] for j in range(s.num_joints)}
    ends = {p: s.end_offsets[e] for e, p in enumerate(s.end_parents)}
    out = ["HIERARCHY"]

    def emit(j, d):
        ind = "\t" * d
        out.append(f"{ind}{'ROOT' if d == 0 else 'JOINT'} {s.names[j]}")
        out.append(ind + "{")
        out.append(f"{ind}\tOFFSET " + " ".join(f"{v:.6f}" for v in s.offsets[j]))
        out.append(f"{ind}\tCHANNELS {len(s.channels[j])} " + " ".join(s.channels[j]))
        for k in kids[j]:
            emit(k, d + 1)
        if j in ends:
            out.extend([f"{ind}\tEnd Site", ind + "\t{", f"{ind}\t\tOFFSET " + " ".join(f"{v:.6f}" for v in ends[j]), ind + "\t}"])
        out.append(ind + "}")

    emit(0, 0)
    out += ["MOTION", f"Frames: {m.num_frames}", f"Frame Time: {m.frame_time:.7f}"]
    out += [" ".join(f"{v:.6f}" for v in row) for row in m.values]
    return "\n".join(out) + "\n"


def test_store_writer_round_trip_and_checks(tmp_path):
    store = sk.load_skeletons()
    files = []
    for name in list(store.clips)[:2]:
        m = store.clip(name).motion.frames(slice(0, 4))
        f = tmp_path / f"{name}.bvh"
        f.write_text(_bvh_text(m))
        files.append(f)
    out = tmp_path / "s.h5"
    assert main(["synth", "skeletons", *map(str, files), str(out), "--neutral", f"{files[0].stem}:1"]) == 0
    again = sk.load_skeletons(str(out))
    assert again.neutral == (files[0].stem, 1) and again.source.unit_m == 0.01
    for f in files:
        a, b = again.clip(f.stem).motion, store.clip(f.stem).motion.frames(slice(0, 4))
        np.testing.assert_allclose(a.world()[1], b.world()[1], atol=1e-3)  # file units (cm)
    assert artifacts.read(out, sk.STEP).attrs["licence"] == "CC BY-NC 4.0"
    with pytest.raises(InputError, match="neutral"):
        sk.write_skeletons(tmp_path / "t.h5", files, ("nope", 0))
    m = store.clip(files[0].stem).motion.frames(slice(0, 4))  # another performer: a longer thigh
    col = int(m.skeleton.channel_start()[m.skeleton.index("LowerLeg_L")])
    vals = m.values.copy()
    vals[:, col : col + 3] *= 1.1
    other = tmp_path / "other.bvh"
    other.write_text(_bvh_text(replace(m, values=vals)))
    with pytest.raises(InputError, match="bone lengths"):
        sk.write_skeletons(tmp_path / "t.h5", [files[0], other], (files[0].stem, 0))


def test_statures_follow_the_published_statistics_and_scale_the_skeleton():
    rng = np.random.default_rng(0)
    draws = [sk.draw_stature(rng) for _ in range(4000)]
    for sex, (mu, sd) in sk.STATURE_M.items():
        h = np.array([s for x, s in draws if x == sex])
        assert abs(h.mean() - mu) < 0.006 and abs(h.std() - sd) < 0.006 and len(h) > 1800
        assert h.min() >= mu - 2 * sd - 1e-9 and h.max() <= mu + 2 * sd + 1e-9
    # a skeleton scaled to a stature stands that tall at the neutral frame (vertex above the floor)
    cast = SkeletonCast(SequenceSpec("x", truth="skeleton"), body=None)
    name, k = cast.store.neutral
    for stature in (1.52, 1.75, 1.88):
        m = cast.animate([name], ("male", stature), 0.3, (1.0, 2.0), 0)
        mj = sk.map_joints(m, cast.source)
        v = sk.head_points(mj.joints, mj.segments, cast.cal.C, cast.scale(("male", stature)))["vertex"]
        assert abs(v[k, 2] - stature) < 1e-9
        assert np.allclose(mj.joints[k, 15, :2], v[k, :2], atol=1e-9)  # the vertex is straight above the head joint there


def test_mapped_joints_are_the_skeleton_and_smpl_parameters_follow_its_bones():
    store, cal = sk.load_skeletons(), sk.calibration()
    clip = store.clip("dataset-2_walk_masculine_006")
    m = sk.rig_motion(clip, store.source)
    _, P = m.world()
    mj = sk.map_joints(m, store.source)
    for smpl, bvh in store.source.direct.items():
        np.testing.assert_allclose(mj.joints[:, sk.J[smpl]], P[:, m.index(bvh)], atol=1e-12)
    # the capture floor: toe bases a few centimetres up on stance frames, never below the floor
    toe = mj.joints[:, [10, 11], 2].min(1)
    assert 0.02 < np.percentile(toe, 5) < 0.06 and toe.min() > 0.0
    p = sk.smpl_parameters(mj, cal.C)
    Y = p.joints()
    np.testing.assert_allclose(Y[:, 0], mj.joints[:, 0], atol=1e-9)  # pelvis = SMPL_J0 + trans
    for a, b in LIMB_BONES:
        u, v = Y[:, b] - Y[:, a], mj.joints[:, b] - mj.joints[:, a]
        cos = (u * v).sum(-1) / np.linalg.norm(u, axis=-1) / np.linalg.norm(v, axis=-1)
        assert np.degrees(np.arccos(np.clip(cos, -1, 1))).max() < 1e-4
    err = np.linalg.norm(Y - mj.joints, axis=-1)
    assert err.max() < 0.05  # the canonical rest's proportions are SMPL's, not the rig's (docs/synth.md)
    # the axial calibration: at the neutral frame the spine, neck and head rotations are SMPL's rest
    n = sk.map_joints(sk.rig_motion(store.clip(store.neutral[0]), store.source), store.source)
    q = sk.smpl_parameters(n, cal.C)
    axial_local = q.pose_body[store.neutral[1], [j - 1 for j in sk.AXIAL[1:]]]
    assert np.abs(axial_local).max() < 1e-9


def test_generated_people_are_scaled_skeletons_on_the_floor(seqs):
    root, summary, _ = seqs
    seq = root / "noisy"
    gt = read_gt_npz(seq / "gt.npz")
    people = _people(seq)
    store = sk.load_skeletons()
    off = {n: np.linalg.norm(o) * store.source.unit_m for n, o in zip(store.clip(store.neutral[0]).motion.skeleton.names,
                                                                       store.clip(store.neutral[0]).motion.skeleton.offsets)}
    src = store.source.direct
    for p, meta in enumerate(people):
        assert meta["scale"] == pytest.approx(meta["stature_m"] / sk.calibration().stature, abs=1e-5)
        J = gt.joints_world[p]
        for a, b in ((1, 4), (4, 7), (16, 18), (18, 20)):  # BVH bones keep their length x scale on every frame
            L = np.linalg.norm(J[:, b] - J[:, a], axis=-1)
            assert np.allclose(L, off[src[_name(b)]] * meta["scale"], atol=1e-6), (a, b)
        assert J[:, [10, 11], 2].min() > 0.0 and J[:, [10, 11], 2].min() < 0.08  # feet on the capture floor
        assert meta["drawn_body"]["fit_mean_err_mm"] < 30  # the drawn body follows the skeleton
    assert summary["tracks"] and all(n > 0 for n in summary["valid_frames"])


def _name(j: int) -> str:
    from slahmr.body.skeleton import SMPL_JOINTS

    return SMPL_JOINTS[j]


def test_keypoints_are_the_skeletons_landmarks(seqs):
    root, _, _ = seqs
    seq = root / "exact"
    gt = read_gt_npz(seq / "gt.npz")
    cams, K = read_cameras_npz(seq / "cameras_gt.npz")
    people = _people(seq)
    coco = {n: i for i, n in enumerate(COCO17)}
    checked = 0
    for p in range(len(people)):
        for k in range(TINY.frames):
            kp = gt.keypoints2d[p, k]
            xc = gt.joints_world[p, k] @ cams.R_w2c[k].T + cams.t_w2c[k]
            uv = K[k, :2] * xc[:, :2] / xc[:, 2:] + K[k, 2:]
            for name in ("left_shoulder", "right_elbow", "left_wrist", "right_hip", "left_knee", "right_ankle"):
                i = coco[name]
                if kp[i, 2] > 0:
                    np.testing.assert_allclose(kp[i, :2], uv[_smpl(name)], atol=1e-6)
                    checked += 1
    assert checked > 50
    # face landmarks: at the head model's distances from the head joint, scaled with the skeleton
    cast = SkeletonCast(SequenceSpec("x", truth="skeleton"), body=None)
    m = cast.animate(["dataset-2_walk_elderly_006"], ("female", 1.62), 0.0, (0.0, 0.0), 0).take(np.arange(30))
    mj = sk.map_joints(m, cast.source)
    s = cast.scale(("female", 1.62))
    pts = sk.coco_keypoints(mj.joints, sk.head_points(mj.joints, mj.segments, cast.cal.C, s))
    for name in ("nose", "left_eye", "right_ear"):
        d = np.linalg.norm(pts[:, coco[name]] - mj.joints[:, 15], axis=-1)
        np.testing.assert_allclose(d, s * np.linalg.norm(sk.HEAD_LANDMARKS[name]), atol=1e-9)
    # the face looks where the body walks (forward of the head joint, along the heading)
    fwd = pts[:, coco["nose"]] - 0.5 * (pts[:, coco["left_ear"]] + pts[:, coco["right_ear"]])
    yaw = sk.rig_heading(m, cast.source)
    heading = np.stack([-np.sin(yaw), np.cos(yaw)], -1)
    cos = (fwd[:, :2] * heading).sum(-1) / np.linalg.norm(fwd[:, :2], axis=-1)
    assert np.median(cos) > 0.9
    walk = np.diff(sk.rig_pivot(m, cast.source)[:, :2], axis=0)  # and the body walks forward
    assert np.median((walk * heading[1:]).sum(-1) / np.linalg.norm(walk, axis=-1)) > 0.9


def _smpl(coco_name: str) -> int:
    from slahmr.body.skeleton import SMPL_JOINTS

    return SMPL_JOINTS.index(coco_name)


def test_noise_free_tracker_is_the_skeleton_in_smpl_convention(seqs, tmp_path):
    """Read back through the pipeline's own import (``slahmr tracks``): the pelvis in PHALP's
    crop-camera convention with SMPL's J0, and rotations that pose the canonical rest skeleton
    along the skeleton's bones."""
    root, _, _ = seqs
    seq = root / "exact"
    work = tmp_path / "work"
    assert main(["frames", str(seq / "frames"), str(work / "frames.h5"), "--frames-dir", str(work / "frames")]) == 0
    assert main(["tracks", str(work / "frames.h5"), str(seq / "track_preds"), str(work / "tracks.h5"),
                 "--shots", str(seq / "shot_idcs.json"), "--params", '{"min_length": 1}']) == 0
    tr = artifacts.read(work / "tracks.h5", "tracks")
    gt = read_gt_npz(seq / "gt.npz")
    cams, K = read_cameras_npz(seq / "cameras_gt.npz")
    W, H = TINY.width, TINY.height
    f_d, f = 0.5 * (W + H), K[0, 0]
    checked = 0
    for b, tid in enumerate(tr["track_ids"]):
        p = int(tid) - 1
        rest = sk.canonical_rest(sk.bone_lengths(gt.joints_world[p]))
        det = np.flatnonzero(tr["vis"][b] == 1)
        ro = torch.as_tensor(np.asarray(tr["root_orient"][b, det], np.float64))
        pb = torch.as_tensor(np.asarray(tr["pose_body"][b, det], np.float64))
        local = rotvec_to_rotmat(torch.cat([ro[:, None], pb], 1))
        _, Pc = forward_kinematics(local, torch.from_numpy(rest), SMPL_PARENTS)
        Pc = Pc.numpy() - rest[0]  # camera-frame joints relative to the pelvis
        for i, k in enumerate(det):
            true_c = gt.joints_world[p, k] @ cams.R_w2c[k].T + cams.t_w2c[k]
            pel = np.asarray(tr["cam_trans"][b, k], np.float64) + sk.SMPL_J0
            np.testing.assert_allclose(pel[2], true_c[0, 2] * f_d / f, rtol=1e-5)
            np.testing.assert_allclose(f_d * pel[:2] / pel[2] + [W / 2, H / 2], f * true_c[0, :2] / true_c[0, 2] + K[k, 2:], atol=1e-3)
            rel = true_c - true_c[0]
            for a, c in LIMB_BONES:
                u, v = Pc[i, c] - Pc[i, a], rel[c] - rel[a]
                assert np.dot(u, v) / np.linalg.norm(u) / np.linalg.norm(v) > 1 - 1e-8
            assert np.linalg.norm(Pc[i] - rel, axis=-1).max() < 0.05
            checked += 1
    assert checked >= 10


def test_skeleton_generation_is_deterministic(seqs, tmp_path):
    root, _, _ = seqs
    again = tmp_path / "noisy"
    generate(TINY, again)
    assert_same_tree(root / "noisy", again)


def test_skeleton_truth_spec_and_unknown_clip():
    from slahmr import ConfigError

    with pytest.raises(ConfigError, match="truth"):
        SequenceSpec("x", truth="mesh")
    assert SequenceSpec.from_dict({"truth": "skeleton"}).truth == "skeleton"
    cast = SkeletonCast(SequenceSpec("x", truth="skeleton"), body=None)
    with pytest.raises(InputError, match="no skeleton clip"):
        cast.length("dataset-2_walk_normal_001")
    assert set(cast.kinds.values()) == {"walk", "turn", "run", "action"}
