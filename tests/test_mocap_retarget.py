"""Resampling, floor, contacts, IK on a synthetic clip, AMASS, the clip store, the commands."""

import numpy as np
import pytest
import torch
import yaml
from scipy.spatial.transform import Rotation

from conftest import SHARED
from slahmr import ArtifactError, InputError, artifacts
from slahmr.body.kinematics import forward_kinematics
from slahmr.body.skeleton import SMPL_JOINTS, SMPL_PARENTS
from slahmr.cli import main
from slahmr.geometry import angle_between, rotvec_to_rotmat, slerp_rotmats
from slahmr.mocap.amass import read_amass, write_amass
from slahmr.mocap.export import write_body_bvh
from slahmr.mocap.ik import fit_shape, solve_ik
from slahmr.mocap.importer import clip_names, find_sources, import_files, import_to_store
from slahmr.mocap.resample import resample_linear, resample_positions, resample_rotations, snap_fps
from slahmr.mocap.retarget import contacts, estimate_floor, mocap_params, points_along
from slahmr.mocap.sources import load_joint_map
from slahmr.mocap.store import read_store, write_store
from toy_body import LinearSkeletonModel

MOCAP = SHARED / "mocap"
MODEL = "toy_body:LinearSkeletonModel"


@pytest.fixture(autouse=True)
def one_thread():
    n = torch.get_num_threads()
    torch.set_num_threads(1)  # small batched ops: threads only add overhead
    yield
    torch.set_num_threads(n)


def synthetic_motion(T=60, seed=0, shape=(0.5, -0.3, 0.4, 0.2), fps=30.0):
    """Known parameters: a walk-like root path and smooth random joint rotations (z-up world)."""
    g = torch.Generator().manual_seed(seed)
    t = torch.arange(T, dtype=torch.float64)[:, None, None] / fps
    amp = 0.6 * torch.rand(1, 21, 3, generator=g, dtype=torch.float64) - 0.3
    phase = 6 * torch.rand(1, 21, 3, generator=g, dtype=torch.float64)
    pose = amp * torch.sin(2 * t + phase)
    s = t[:, 0, 0]
    root = torch.stack([torch.full((T,), np.pi / 2), 0.3 * torch.sin(s), 0.2 * torch.cos(s)], -1)  # y-up model -> z-up
    trans = torch.stack([s, 0.1 * s, torch.full((T,), 0.95)], -1)
    return root, pose, trans, torch.tensor(shape, dtype=torch.float64)


# ---- resampling ---------------------------------------------------------------------------


def test_resample_120_to_30_is_exact_decimation():
    pos = resample_positions(121, 120.0, 30.0)
    np.testing.assert_array_equal(pos, np.arange(0, 121, 4))
    R = Rotation.random(121 * 3, random_state=0).as_matrix().reshape(121, 3, 3, 3)
    np.testing.assert_allclose(resample_rotations(R, pos), R[::4], atol=1e-12)
    assert snap_fps(1 / 0.0083333) == 120.0 and snap_fps(1 / 0.0333333) == 30.0 and snap_fps(29.97) == 29.97


def test_resample_is_rotation_aware():
    R = Rotation.random(6 * 2, random_state=1).as_matrix().reshape(6, 2, 3, 3)
    pos = resample_positions(6, 50.0, 30.0)  # non-integer ratio: frames fall between sources
    out = resample_rotations(R, pos)
    for j in range(2):
        np.testing.assert_allclose(out[:, j], slerp_rotmats(np.arange(6), R[:, j], pos), atol=1e-10)
    # halfway between two rotations about z by 0 and 170 degrees is 85 degrees (a chord would shrink)
    key = Rotation.from_euler("z", [[0], [170]], degrees=True).as_matrix()[:, None]
    mid = resample_rotations(key, np.array([0.5]))[0, 0]
    assert Rotation.from_matrix(mid).magnitude() == pytest.approx(np.radians(85))
    x = np.arange(6, dtype=float)[:, None] * [1.0, 2.0]
    np.testing.assert_allclose(resample_linear(x, pos), pos[:, None] * [1.0, 2.0])


def test_points_along_polyline():
    poly = np.array([[[0, 0, 0], [0, 0, 1], [0, 0, 3]]], float)  # lengths 1 and 2
    np.testing.assert_allclose(points_along(poly, np.array([0.0, 1 / 3, 0.5, 1.0]))[0], [[0, 0, 0], [0, 0, 1], [0, 0, 1.5], [0, 0, 3]])


# ---- floor and contacts -------------------------------------------------------------------


def test_floor_from_the_lowest_foot_contacts():
    rng = np.random.default_rng(0)
    T = 90
    floor = 0.137
    h = floor + np.abs(rng.normal(0, 0.002, size=(T, 2)))  # two soles, mostly on the floor
    v = np.full((T, 2), 0.05)
    h[20:40, 0] += 0.3  # a swing: high and fast
    v[20:40, 0] = 2.0
    h[50:55] -= 0.1  # a noise dip, but moving fast: not a contact
    v[50:55] = 3.0
    assert estimate_floor(h, v, max_speed=0.2) == pytest.approx(floor, abs=0.003)
    assert estimate_floor(h, np.full((T, 2), 9.0)) < floor  # no contact: lowest points


def test_contacts_low_and_slow():
    T, fps = 30, 30.0
    joints = np.zeros((T, 22, 3))
    joints[:, :, 2] = 1.0
    la = SMPL_JOINTS.index("left_ankle")
    joints[:10, la, 2] = 0.08  # standing
    joints[10:20, la] = np.linspace([0, 0, 0.08], [1.0, 0, 0.3], 10)  # lifted, fast
    joints[20:, la] = [1.0, 0, 0.08]  # down again
    p = mocap_params()
    c = contacts(joints, fps, sole=np.full(4, 0.08), params=p)
    assert c.shape == (T, 22) and c[:8, la].all() and not c[11:19, la].any() and c[22:, la].all()
    assert not c[:, SMPL_JOINTS.index("head")].any()


# ---- inverse kinematics -------------------------------------------------------------------


def test_ik_recovers_a_synthetic_clip_below_1mm():
    model = LinearSkeletonModel()
    root, pose, trans, shape = synthetic_motion(T=90)
    X = model.joints(root, pose, trans, shape)
    s = fit_shape(model, X, np.ones(22, bool))
    np.testing.assert_allclose(s, shape, atol=1e-4)
    res = solve_ik(model, X, torch.ones(22, dtype=torch.float64), s, iters=10)
    J = model.joints(res.root_orient, res.pose_body, res.trans, res.shape)
    err = (J - X).norm(dim=-1)
    assert err.max() < 1e-3, f"max joint error {err.max() * 1000:.3f} mm"
    # positions fix the root rotation (the pelvis has three children) but not the twist of a
    # joint about a single child's bone: compare the root, and bone directions through the joints
    ang = angle_between(rotvec_to_rotmat(root), rotvec_to_rotmat(res.root_orient))
    assert ang.max() < 1e-4
    np.testing.assert_allclose(res.trans, trans, atol=1e-4)


def _smpl_map(tmp_path, up="z"):
    p = tmp_path / "smpl_map.yaml"
    p.write_text(yaml.safe_dump({"name": "synthetic", "direct": {n: n for n in SMPL_JOINTS}, "spine": [], "unit_m": 1.0, "up": up, "licence": "CC0"}))
    return p


def test_retarget_bvh_end_to_end_floor_and_resampling(tmp_path):
    """Export a known motion at 60 fps with the floor 0.3 m up, import it at 30 fps."""
    model = LinearSkeletonModel()
    root, pose, trans, shape = synthetic_motion(T=121, fps=60.0)
    trans = trans.clone()
    rest = model.rest_joints(shape)
    # stand the soles on z = 0.3 in the first frame
    v0 = model.forward(root[:1], pose[:1], trans[:1], shape, vertices=True).vertices
    trans[:, 2] += 0.3 - v0[0, 22:, 2].min()
    bvh = write_body_bvh(tmp_path / "clip.bvh", root.numpy(), pose.numpy(), trans.numpy(), rest.numpy(), 60.0)
    source = load_joint_map(_smpl_map(tmp_path))
    (rec,) = import_files([bvh], model, {"fps": 30, "shape_prior_weight": 1e-5}, source=source)
    r = rec.result
    assert len(r.trans) == 61 and r.fps == 30 and rec.source_fps == 60
    assert r.stats["mean_err_mm"] < 1.0 and r.stats["max_err_mm"] < 1.0
    np.testing.assert_allclose(r.shape, shape, atol=1e-3)
    # floor: the soles of the standing foot touch z = 0 (the sole points of the test model)
    X = model.joints(root[::2], pose[::2], trans[::2], shape).numpy()
    np.testing.assert_allclose(r.joints, X - [0, 0, r.floor_shift], atol=1e-3)
    out = model.forward(*(torch.from_numpy(a) for a in (r.root_orient, r.pose_body, r.trans)), torch.from_numpy(r.shape), vertices=True)
    assert abs(out.vertices[:, 22:, 2].min(-1).values.median()) < 0.01
    assert r.floor_shift > 0.2 and rec.licence == "CC0"
    # twists about the bones and the leaves' rotations (head, wrists, toes) come from the source's
    # joint rotations, up to one constant per joint: G_est(t) = G_true(t) K_j
    rest = model.rest_joints(shape)
    G_true, _ = forward_kinematics(rotvec_to_rotmat(torch.cat([root[::2, None], pose[::2]], 1)), rest, SMPL_PARENTS)
    for twists, limit in ((True, 1.5e-2), (False, None)):
        (rec2,) = import_files([bvh], model, {"fps": 30, "shape_prior_weight": 1e-5, "source_twists": twists}, source=source)
        q = rec2.result
        G_est, _ = forward_kinematics(rotvec_to_rotmat(torch.from_numpy(np.concatenate([q.root_orient[:, None], q.pose_body], 1))), rest, SMPL_PARENTS)
        K = G_true.transpose(-1, -2) @ G_est
        drift = angle_between(K, K[:1]).max()
        if limit:
            assert drift < limit, f"twist drift {np.degrees(float(drift)):.2f} deg with source twists"
        else:
            assert drift > 0.1, float(drift)  # positions alone: twists wander


# ---- AMASS --------------------------------------------------------------------------------


def test_amass_read_and_import(tmp_path):
    model = LinearSkeletonModel()
    root, pose, trans, shape = synthetic_motion(T=41, fps=120.0)
    poses = np.zeros((41, 156))
    poses[:, :3] = root.numpy()
    poses[:, 3:66] = pose.reshape(41, 63).numpy()
    betas = np.zeros(16)
    betas[:4] = shape.numpy()
    path = write_amass(tmp_path / "walk_poses.npz", poses, trans.numpy(), betas, 120, gender="female")
    m = read_amass(path)
    assert m.num_frames == 41 and m.fps == 120 and m.gender == "female" and m.pose_body.shape == (41, 21, 3)
    np.testing.assert_allclose(m.root_orient, root.numpy())
    (rec,) = import_files([path], model, {"fps": 30}, source_model=model)
    assert len(rec.result.trans) == 11 and rec.source_set == "amass" and rec.source_fps == 120
    assert rec.result.stats["mean_err_mm"] < 1.0
    np.savez(tmp_path / "bad.npz", poses=poses, betas=betas)
    with pytest.raises(InputError, match="bad.npz: missing array 'trans'"):
        read_amass(tmp_path / "bad.npz")
    np.savez(tmp_path / "short.npz", poses=poses[:, :30], trans=trans.numpy(), mocap_framerate=120)
    with pytest.raises(InputError, match=r"'poses' must be \(T, 3\*joints\)"):
        read_amass(tmp_path / "short.npz")
    with pytest.raises(InputError, match="needs the source body model"):
        import_files([path], model, {"fps": 30})
    with pytest.raises(InputError, match="nope.npz: AMASS file not found"):
        read_amass(tmp_path / "nope.npz")
    (tmp_path / "torn.npz").write_bytes(path.read_bytes()[:200])  # a zip cut short
    with pytest.raises(InputError, match=r"torn.npz: not a readable \.npz file"):
        read_amass(tmp_path / "torn.npz")


# ---- the clip store and the commands ------------------------------------------------------


def _two_clip_folder(tmp_path):
    model = LinearSkeletonModel()
    folder = tmp_path / "src"
    for i, T in enumerate((31, 45)):
        root, pose, trans, shape = synthetic_motion(T=T, seed=i)
        sub = folder / f"s{i}"
        sub.mkdir(parents=True)
        write_body_bvh(sub / f"take_{i}.bvh", root.numpy(), pose.numpy(), trans.numpy(), model.rest_joints(shape).numpy(), 30.0)
    return folder


def test_store_round_trip_and_per_clip_dims(tmp_path):
    model = LinearSkeletonModel()
    files = find_sources([_two_clip_folder(tmp_path)])
    assert [f.name for f in files] == ["take_0.bvh", "take_1.bvh"]
    recs = import_files(files, model, {"fps": 30}, source=load_joint_map(_smpl_map(tmp_path)))
    path = write_store(tmp_path / "store.h5", recs, body_model=model.name, fps=30.0, params={"fps": 30})
    store = read_store(path)
    assert store.names == ["take_0", "take_1"]
    c = store.clip("take_1")
    assert c["joints"].shape == (45, 22, 3) and c["pose_body"].shape == (45, 21, 3) and c["contacts"].dtype == bool
    np.testing.assert_allclose(c["trans"], recs[1].result.trans, atol=1e-6)
    row = store.row("take_0")
    assert row["frames"] == 31 and row["licence"] == "CC0" and row["source"].endswith("take_0.bvh")
    assert store.attrs["source_sets"]["synthetic"]["clips"] == 2 and store.attrs["body_model"] == "test-linear"
    with pytest.raises(ArtifactError, match="no clip 'nope'"):
        store.clip("nope")
    # each clip's T is checked within its group
    import h5py

    with h5py.File(path, "a") as h:
        del h["clips/take_0/trans"]
        h["clips/take_0/trans"] = np.zeros((30, 3), np.float32)
    with pytest.raises(ArtifactError, match=r"clips/take_0/trans'.*T=31"):
        read_store(path)


def test_clip_names_disambiguate_repeated_stems(tmp_path):
    files = [tmp_path / "a" / "x.bvh", tmp_path / "b" / "x.bvh", tmp_path / "b" / "y.bvh"]
    assert clip_names(files) == ["a__x", "b__x", "y"]


def test_mocap_commands(tmp_path, capsys):
    folder = _two_clip_folder(tmp_path)
    out = tmp_path / "store.h5"
    rc = main(["mocap", "import", str(folder), str(out), "--body", MODEL, "--joint-map", str(_smpl_map(tmp_path)), "--params", '{"ik_iters": 8}'])
    text = capsys.readouterr().out
    assert rc == 0, text
    lines = [ln for ln in text.splitlines() if ln.startswith("take_")]
    assert len(lines) == 2 and all("mean_err_mm=" in ln and "max_err_mm=" in ln for ln in lines)
    assert float(lines[0].split("mean_err_mm=")[1].split()[0]) < 1.0
    assert artifacts.read(out, "mocap").provenance["params"]["ik_iters"] == 8
    assert main(["mocap", "plot", str(out), "take_1", "10", str(tmp_path / "f.png")]) == 0
    assert (tmp_path / "f.png").stat().st_size > 10_000
    assert main(["mocap", "export", str(out), "take_0", str(tmp_path / "e.bvh"), "--body", MODEL]) == 0
    assert (tmp_path / "e.bvh").read_text().startswith("HIERARCHY\nROOT pelvis")
    capsys.readouterr()
    assert main(["mocap", "plot", str(out), "take_1", "999", str(tmp_path / "g.png")]) == 1
    assert "frame 999 is out of range" in capsys.readouterr().err
    assert main(["mocap", "import", str(tmp_path / "none"), str(out), "--body", MODEL]) == 1
    # an AMASS file: joints from the source body model
    root, pose, trans, shape = synthetic_motion(T=25, fps=60.0)
    poses = np.concatenate([root.numpy(), pose.reshape(25, 63).numpy(), np.zeros((25, 90))], 1)
    npz = write_amass(tmp_path / "a_poses.npz", poses, trans.numpy(), np.r_[shape.numpy(), np.zeros(12)], 60)
    capsys.readouterr()
    assert main(["mocap", "import", str(npz), str(tmp_path / "amass.h5"), "--body", MODEL, "--source-body", MODEL]) == 0
    line = capsys.readouterr().out.splitlines()[0]
    assert line.startswith("a_poses: frames=13") and float(line.split("mean_err_mm=")[1].split()[0]) < 1.0


@pytest.mark.shared
@pytest.mark.skipif(not MOCAP.is_dir(), reason="needs ../shared/mocap")
def test_import_real_bandai_and_cmu_clips(tmp_path):
    """One Bandai-Namco and one CMU clip, with the test-only body model (its shape space is too
    small for a low error: the figures with the real backends are in docs/benchmarks.md)."""
    model = LinearSkeletonModel()
    bandai = MOCAP / "bandai-namco-research-motiondataset/dataset/Bandai-Namco-Research-Motiondataset-2/data/dataset-2_walk_normal_001.bvh"
    recs = import_to_store([bandai, MOCAP / "cmu" / "131_01.bvh"], tmp_path / "real.h5", model, {"fps": 30})
    b, c = recs
    assert (b.source_set, b.content, b.style, b.licence) == ("bandai-namco", "walk", "normal", "CC BY-NC 4.0")
    assert c.source_set == "cmu" and "mocap.cs.cmu.edu" in c.attribution and not c.dropped_first_frame
    assert len(c.result.trans) == (994 - 1) // 4 + 1
    for r in recs:
        assert r.result.stats["mean_err_mm"] < 40 and np.isfinite(r.result.stats["max_err_mm"])
        res = r.result
        out = model.forward(*(torch.from_numpy(a.astype(float)) for a in (res.root_orient, res.pose_body, res.trans)), torch.from_numpy(res.shape.astype(float)), vertices=True)
        sole = out.vertices[:, 22:, 2].min(-1).values.numpy()  # the lowest sole point per frame
        assert abs(np.percentile(sole, 25)) < 0.015  # walking: the soles stand on z = 0
        assert r.result.contacts[:, [7, 8, 10, 11]].any(1).mean() > 0.5  # walking: a foot is down most of the time
    store = read_store(tmp_path / "real.h5")
    assert "CC BY-NC 4.0" in store.attrs["licence"] and "NSF EIA-0196217" in store.attrs["attribution"]


@pytest.mark.shared
@pytest.mark.skipif(not MOCAP.is_dir(), reason="needs ../shared/mocap")
def test_anny_retargeting_error_below_20mm(tmp_path):
    """The issue's target: a mean joint error under 20 mm on Bandai-Namco and CMU clips with anny."""
    from slahmr.mocap.cli import load_body_model

    model = load_body_model({"backend": "anny"})
    bandai = MOCAP / "bandai-namco-research-motiondataset/dataset/Bandai-Namco-Research-Motiondataset-2/data/dataset-2_walk_normal_001.bvh"
    for rec in import_files([bandai, MOCAP / "cmu" / "131_01.bvh"], model, {"fps": 30}):
        s = rec.result.stats
        assert s["mean_err_mm"] < 20 and s["max_err_mm"] < 60, (rec.name, s)
        R = rotvec_to_rotmat(torch.from_numpy(rec.result.pose_body))
        step = angle_between(R[1:], R[:-1])  # no flips: local rotations move smoothly
        assert np.percentile(step.numpy(), 99) < np.radians(35), rec.name


def test_snakemake_mocap_target_dry_run(tmp_path):
    import subprocess
    import sys

    from conftest import REPO

    src = _two_clip_folder(tmp_path)
    cfg = tmp_path / "config.yaml"
    cfg.write_text(yaml.safe_dump({"work_dir": str(tmp_path / "work"), "mocap": {"sources": {"synth": str(src)}}}))
    r = subprocess.run([sys.executable, "-m", "snakemake", "mocap_all", "-n", "--cores", "1", "--configfile", str(cfg)], cwd=REPO, capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "mocap_import" in r.stdout and str(tmp_path / "work" / "mocap" / "synth.h5") in r.stdout
