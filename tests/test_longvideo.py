"""Long videos (issue 21): the window plan, the stitch of windows into one world, and the workflow."""

import itertools
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from scipy.spatial.transform import Rotation

from conftest import REPO
from slahmr import ConfigError, InputError
from slahmr.datasets.base import window_chunk_names, window_chunks
from slahmr.evaluation.metrics import w_mpjpe
from slahmr.geometry import camera_centers, slerp_rotmats
from slahmr.pipeline import Plan
from slahmr.stitch import Similarity, Window, blend_weights, slerp_mean, stitch_windows


def _plan(tmp_path: Path, frames=(700, 120), windows=None, steps=None) -> Plan:
    specs = [{"name": f"walk{n}", "frames": n, "people": 1, "camera": "walk"} for n in frames]
    cfg = {"work_dir": str(tmp_path / "work"), "results_dir": str(tmp_path / "results"),
           "datasets": [{"name": "long", "type": "synth", "root": str(tmp_path / "synth"),
                         "options": {"preset": "none", "specs": specs}, **({"steps": steps} if steps else {})}]}
    if windows is not None:
        cfg["windows"] = windows
    return Plan(cfg)


# ---- the window plan ---------------------------------------------------------------------------


def test_longvideo_window_chunks():
    assert window_chunks(1000, 300, 50) == [(0, 300), (250, 550), (500, 800), (700, 1000)]
    assert window_chunk_names(550, 300, 50) == ["0-300", "250-550"]
    assert window_chunk_names(300, 300, 50) == ["all"]  # fits one window: unchanged
    for n in (301, 551, 810, 1000, 2345):
        w = window_chunks(n, 300, 50)
        assert w[0][0] == 0 and w[-1][1] == n
        assert all(e - s == 300 for s, e in w)
        assert all(b[0] <= a[1] - 50 for a, b in itertools.pairwise(w))  # consecutive windows share >= overlap
        assert len(w) <= -(-(n - 50) // 250)  # linear: ceil((n - overlap) / step) windows
    with pytest.raises(ConfigError, match="overlap"):
        window_chunks(1000, 50, 50)


def test_longvideo_plan_windows_long_sequences_only(tmp_path, caplog):
    plan = _plan(tmp_path)
    assert plan.chunks("long", "walk700") == ["0-300", "250-550", "400-700"]
    assert plan.chunks("long", "walk120") == ["shot-0"]  # short: as before
    assert plan.is_windowed("long", "walk700") and not plan.is_windowed("long", "walk120")
    assert plan.params("tracks", "long", "walk700")["chunks"] == ["0-300", "250-550", "400-700"]  # one tracks.h5, ids shared
    assert plan.stitch_windows("long", "walk700") == {
        c: str(tmp_path / "work" / "long" / "walk700" / c / "stage3.h5") for c in ("0-300", "250-550", "400-700")}
    targets = plan.final_targets()
    assert plan.stitch_target("long", "walk700") in targets
    assert not any(t.endswith("stitch.h5") and "walk120" in t for t in targets)
    # off: one chunk, as before
    assert _plan(tmp_path, windows={"size": None}).chunks("long", "walk700") == ["shot-0"]
    assert _plan(tmp_path, windows={"size": 0}).chunks("long", "walk700") == ["shot-0"]
    assert _plan(tmp_path, windows={"size": 400, "overlap": 100}).chunks("long", "walk700") == ["0-400", "300-700"]
    # a resampled frame rate: the count is unknown before frames.h5, so no windows (said once)
    p = _plan(tmp_path, steps={"frames": {"fps": 10}})
    assert p.chunks("long", "walk700") == ["shot-0"] and p.chunks("long", "walk700") == ["shot-0"]
    assert sum("not cut into windows" in r.message for r in caplog.records) == 1
    # an index range is known
    assert _plan(tmp_path, steps={"frames": {"start": 100, "end": 500}}).chunks("long", "walk700") == ["0-300", "100-400"]


def test_longvideo_windows_config_is_validated(tmp_path):
    with pytest.raises(ConfigError, match="overlap"):
        _plan(tmp_path, windows={"size": 100, "overlap": 100})
    with pytest.raises(ConfigError, match="windows"):
        _plan(tmp_path, windows={"size": 300, "overlapp": 10})
    with pytest.raises(ConfigError, match="align"):
        _plan(tmp_path, windows={"align": "floor"})


# ---- the stitch on a known world -------------------------------------------------------------


def _truth(N=160, B=2, seed=0):
    """A world of B walking people and a moving camera: pelvis (B,N,3), root rotations, joints, cameras."""
    rng = np.random.default_rng(seed)
    t = np.arange(N) / 30.0
    pelvis = np.stack([np.stack([0.8 * t + b, -0.9 + 0.02 * np.sin(6 * t), 4.0 + 0.3 * b + 0.2 * np.sin(t)], -1) for b in range(B)])
    root = Rotation.from_rotvec(np.stack([np.stack([0.1 * np.sin(t), 0.5 * t + b, 0.05 * np.cos(2 * t)], -1) for b in range(B)]).reshape(-1, 3))
    rest = rng.normal(0, 0.3, (B, 22, 3))
    rest[:, 0] = 0.0
    offsets = np.einsum("bnij,bkj->bnki", root.as_matrix().reshape(B, N, 3, 3), rest)
    joints = pelvis[:, :, None] + offsets
    centres = np.stack([0.5 * t, -1.5 + 0.1 * np.sin(3 * t), 0.2 * t + 0.3 * np.cos(2 * t)], -1)  # curved: not collinear
    cam_R = Rotation.from_rotvec(np.stack([0.05 * np.sin(t), 0.2 * t, 0.0 * t], -1)).as_matrix()
    pose = rng.normal(0, 0.2, (B, N, 21, 3))
    J0 = rng.normal(0, 0.05, (B, 3))
    floor = np.array([0.0, -1.0, 0.0]) * 0.95  # n = -y (up), d = 0.95: the plane y = -0.95
    return {"pelvis": pelvis, "root": root.as_matrix().reshape(B, N, 3, 3), "joints": joints, "centres": centres, "cam_R": cam_R,
            "pose": pose, "J0": J0, "floor": floor}  # fmt: skip


def _window(truth, name, s, e, S: Similarity, alpha, drop=()):
    """The truth on frames [s, e) seen in a window's own world: x_truth = S(x_window). Bodies keep their size."""
    inv_R, sl = S.R.T, slice(s, e)
    to_w = lambda x: np.einsum("ij,...j->...i", inv_R, x - S.t) / S.s
    pelvis = to_w(truth["pelvis"][:, sl])
    joints = pelvis[:, :, None] + np.einsum("ij,btnj->btni", inv_R, truth["joints"][:, sl] - truth["pelvis"][:, sl, None])
    root = np.einsum("ij,btjk->btik", inv_R, truth["root"][:, sl])
    cam_R = truth["cam_R"][sl] @ S.R
    cam_t = -np.einsum("nij,nj->ni", cam_R, to_w(truth["centres"][sl]))
    n, d = truth["floor"] / np.linalg.norm(truth["floor"]), np.linalg.norm(truth["floor"])
    n_w = inv_R @ n
    d_w = (d - n @ S.t) / S.s
    keep = [b for b in range(truth["pelvis"].shape[0]) if b not in drop]
    B, T = len(keep), e - s
    vis = np.ones((B, T), np.int8)
    return Window.from_arrays(name, {
        "frame_index": np.arange(s, e), "track_ids": [f"{b:03d}" for b in keep], "vis": vis,
        "root_orient": Rotation.from_matrix(root[keep].reshape(-1, 3, 3)).as_rotvec().reshape(B, T, 3),
        "trans": pelvis[keep] - truth["J0"][keep, None], "pose_body": truth["pose"][keep, sl],
        "shape": np.zeros((B, 4)), "stature": np.full(B, 1.7), "joints": joints[keep], "cam_R": cam_R, "cam_t": cam_t,
        "intrins": np.tile([500.0, 500.0, 320.0, 240.0], (T, 1)), "alpha": alpha,
        "floor_planes": (n_w * d_w)[None],
    })  # fmt: skip


def _sim(s, rotvec, t):
    return Similarity(s, Rotation.from_rotvec(rotvec).as_matrix(), np.asarray(t, float))


@pytest.mark.parametrize("align", ["joints", "cameras"])
def test_longvideo_stitch_recovers_the_world(align):
    """Three windows, each the same world under a different rigid motion (its own first camera) and
    its own alpha: the stitch puts them back into window 0's world exactly."""
    truth = _truth()
    S0, S1, S2 = _sim(1.0, [0, 0, 0], [0, 0, 0]), _sim(1.0, [0.1, -0.7, 0.2], [1.0, -0.3, 2.0]), _sim(1.0, [-0.3, 1.2, 0.1], [-2.0, 0.5, 0.7])
    wins = [_window(truth, "0-70", 0, 70, S0, 0.5), _window(truth, "50-120", 50, 120, S1, 2.0),
            _window(truth, "90-160", 90, 160, S2, 1.1)]  # fmt: skip
    d = stitch_windows(wins, 160, align)
    assert list(d["track_ids"]) == ["000", "001"] and d["track_mask"].all()
    np.testing.assert_allclose(d["joints"], truth["joints"], atol=1e-6)
    np.testing.assert_allclose(d["trans"], truth["pelvis"] - truth["J0"][:, None], atol=1e-6)
    np.testing.assert_allclose(Rotation.from_rotvec(d["root_orient"].reshape(-1, 3)).as_matrix().reshape(truth["root"].shape), truth["root"], atol=1e-6)
    np.testing.assert_allclose(d["pose_body"], truth["pose"], atol=1e-6)
    np.testing.assert_allclose(camera_centers(d["cam_R"], d["cam_t"]), truth["centres"], atol=1e-6)
    np.testing.assert_allclose(d["cam_R"], truth["cam_R"], atol=1e-6)
    np.testing.assert_allclose(d["window_scale"], 1.0, atol=1e-9)
    np.testing.assert_allclose(d["window_alpha"], [0.5, 2.0, 1.1])
    assert d["scale_spread"] < 1e-9 and d["alpha_spread"] == pytest.approx(3.0)
    np.testing.assert_allclose(d["align_rms_m"], 0.0, atol=1e-6)
    np.testing.assert_allclose(d["floor_offset_m"], 0.0, atol=1e-6)
    np.testing.assert_allclose(d["floor_angle_deg"], 0.0, atol=1e-4)
    np.testing.assert_allclose(d["floor_planes"][0], truth["floor"], atol=1e-9)  # the first window's floor
    assert w_mpjpe(d["joints"].reshape(-1, 22, 3), truth["joints"].reshape(-1, 22, 3)) < 1e-6  # m, whole sequence


def test_longvideo_stitch_reconciles_scale_and_blends():
    """A window whose world is also scaled (its alpha off by 1.3x: positions scale, bodies do not):
    the cameras recover it exactly, the joints nearly; the scale is reported, the overlap is a
    cross-fade, a track one window did not fit comes from the other, ids are kept."""
    truth = _truth()
    S1 = _sim(1.3, [0.1, -0.7, 0.2], [1.0, -0.3, 2.0])
    wins = [_window(truth, "0-100", 0, 100, _sim(1.0, [0, 0, 0], [0, 0, 0]), 1.0),
            _window(truth, "60-160", 60, 160, S1, 1.0 / 1.3)]
    cams = stitch_windows(wins, 160, "cameras")
    assert cams["window_scale"][1] == pytest.approx(1.3, rel=1e-9)
    assert cams["scale_spread"] == pytest.approx(0.3, rel=1e-9)
    np.testing.assert_allclose(cams["trans"], truth["pelvis"] - truth["J0"][:, None], atol=1e-6)
    np.testing.assert_allclose(cams["floor_offset_m"], 0.0, atol=1e-6)
    joints = stitch_windows(wins, 160, "joints")
    assert joints["window_scale_cameras"][1] == pytest.approx(1.3, rel=1e-9)
    assert 1.0 < joints["window_scale"][1] < 1.3  # bodies do not scale: the joints cue is pulled towards 1
    assert joints["align_rms_m"][1] > 0.05  # and the shared joints no longer meet (0.093 m measured)
    assert w_mpjpe(joints["joints"].reshape(-1, 22, 3), truth["joints"].reshape(-1, 22, 3)) < 0.1  # m (0.074 measured)
    assert w_mpjpe(cams["joints"].reshape(-1, 22, 3), truth["joints"].reshape(-1, 22, 3)) < 1e-6
    # a track only window 0 fitted: its frames after window 0 have no result, ids kept
    part = stitch_windows([wins[0], _window(truth, "60-160", 60, 160, S1, 1.0 / 1.3, drop=(1,))], 160, "cameras")
    assert list(part["track_ids"]) == ["000", "001"]
    assert part["track_mask"][1, :100].all() and not part["track_mask"][1, 100:].any()
    assert (part["vis"][1, 100:] == -1).all()
    np.testing.assert_allclose(part["joints"][1, :100], truth["joints"][1, :100], atol=1e-6)


def test_longvideo_slerp_mean_is_the_successive_slerp_vectorised():
    """The batched blend against the element-wise successive slerp it replaces (scipy's Slerp per
    element): three windows, weights with zeros (skipped), an element without any weight (the
    identity); exact for two rotations at their weights."""
    g = np.random.default_rng(7)
    K, shape = 3, (4, 5)
    R = Rotation.random(K * 20, random_state=3).as_matrix().reshape(K, *shape, 3, 3)
    w = g.uniform(size=(K, *shape)) * (g.uniform(size=(K, *shape)) > 0.3)
    w[:, 0, 0] = 0.0
    s = w.sum(0)
    w = np.where(s > 0, w / np.where(s > 0, s, 1), 0.0)
    ref = np.empty((*shape, 3, 3))
    for i in np.ndindex(*shape):
        acc, acc_w = None, 0.0
        for k in np.flatnonzero(w[(slice(None), *i)] > 0):
            wk = w[(k, *i)]
            acc = R[(k, *i)] if acc is None else slerp_rotmats(np.array([0.0, 1.0]), np.stack([acc, R[(k, *i)]]), np.array([wk / (acc_w + wk)]))[0]
            acc_w += wk
        ref[i] = np.eye(3) if acc is None else acc
    out = slerp_mean(R, w)
    np.testing.assert_allclose(out, ref, atol=1e-12)
    np.testing.assert_array_equal(out[0, 0], np.eye(3))
    two = slerp_mean(R[:2, 0, 1][:, None], np.array([[0.25], [0.75]]))[0]
    np.testing.assert_allclose(two, slerp_rotmats(np.array([0.0, 1.0]), R[:2, 0, 1], np.array([0.75]))[0], atol=1e-12)


def test_longvideo_blend_weights_cross_fade():
    truth = _truth(N=120)
    I = _sim(1.0, [0, 0, 0], [0, 0, 0])
    w = blend_weights([_window(truth, "a", 0, 70, I, 1.0), _window(truth, "b", 50, 120, I, 1.0)], 120)
    np.testing.assert_allclose(w.sum(0), 1.0)
    assert (w[0, :50] == 1).all() and (w[1, 70:] == 1).all()
    np.testing.assert_allclose(w[1, 50:70], (np.arange(20) + 0.5) / 20)  # linear across the overlap


def test_longvideo_stitch_refuses_disjoint_windows():
    truth = _truth()
    I = _sim(1.0, [0, 0, 0], [0, 0, 0])
    with pytest.raises(ValueError, match="shares no frame"):
        stitch_windows([_window(truth, "0-70", 0, 70, I, 1.0), _window(truth, "80-160", 80, 160, I, 1.0)], 160)


# ---- the workflow ------------------------------------------------------------------------------


def test_longvideo_workflow_dry_run_shows_windows_and_stitch(tmp_path):
    specs = [{"name": "walk700", "frames": 700, "people": 1, "camera": "walk"}]
    cfg = {"work_dir": str(tmp_path / "work"), "results_dir": str(tmp_path / "results"),
           "datasets": [{"name": "long", "type": "synth", "root": str(tmp_path / "work" / "synth"),
                         "options": {"preset": "none", "specs": specs}}]}  # fmt: skip
    p = tmp_path / "config.yaml"
    p.write_text(yaml.safe_dump(cfg))
    r = subprocess.run([sys.executable, "-m", "snakemake", "-n", "-p", "--cores", "1", "--configfile", str(p)], cwd=REPO,
                       capture_output=True, text=True, check=False)  # fmt: skip
    assert r.returncode == 0, r.stderr
    out = r.stdout
    for c in ("0-300", "250-550", "400-700"):
        assert f"walk700/{c}/stage3.h5" in out and f"walk700/{c}/cameras.h5" in out
    assert "rule stitch:" in out and "walk700/stitch.h5" in out
    assert "--window 0-300=" in out or "stitch" in out
    fits = [line for line in out.splitlines() if "slahmr fit " in line]
    assert len(fits) == 9 and all("--allow-empty" in line for line in fits)  # a window without people: its cameras alone
    counts = dict(line.split() for line in out.splitlines() if line.strip() and len(line.split()) == 2
                  and line.split()[0] in ("cameras", "stage3", "stitch", "tracks", "stitch_evaluate", "report"))  # fmt: skip
    assert counts == {"tracks": "1", "cameras": "3", "stage3": "3", "stitch": "1", "stitch_evaluate": "1", "report": "1"}
    assert "slahmr stitch-evaluate " in out and "walk700/stitch_evaluate.h5" in out


def _write_stage(path: Path, w: Window, stage: str = "stage2", backend: str = "anny") -> Path:
    from slahmr import artifacts

    B, T = w.vis.shape
    data = {"track_ids": list(w.track_ids), "frame_index": w.frame_index, "vis": w.vis, "root_orient": w.root_orient,
            "trans": w.trans, "pose_body": w.pose_body, "pose_latent": np.zeros((B, T, 2)), "shape": w.shape,
            "stature": w.stature, "alpha": np.float64(w.alpha), "joints": w.joints, "cam_R": w.cam_R, "cam_t": w.cam_t,
            "intrins": w.intrins, "losses/total": np.zeros(3)}  # fmt: skip
    attrs = {"stage": 2, "steps": 2, "evaluations": 3, "wall_time_s": 0.1, "diverged": False, "diverged_step": -1, "converged": True,
             "opt_scale": True, "body_backend": backend, "pose_prior": "gmm", "fps": 30.0, "width": 640, "height": 480,
             "dropped_tracks": {}, "flags": ["test_flag"], "ground": {"status": "none"}}  # fmt: skip
    return artifacts.write(path, stage, data, attrs)


def _write_frames(path: Path, n: int) -> Path:
    from slahmr import artifacts

    data = {"file_name": [f"{i:06d}.jpg" for i in range(n)], "source_index": np.arange(n), "source_name": [f"{i:06d}.jpg" for i in range(n)],
            "timestamp": np.arange(n) / 30.0, "image_size": np.tile([640, 480], (n, 1)).astype(np.int32)}  # fmt: skip
    attrs = {"fps": 30.0, "source_fps": 30.0, "source": "x", "source_kind": "images", "source_width": 640, "source_height": 480,
             "rotation_deg": 0, "scale": 1.0, "width": 640, "height": 480, "frame_dir": "frames"}  # fmt: skip
    return artifacts.write(path, "frames", data, attrs)


def test_longvideo_stitch_step_writes_the_artifact(tmp_path):
    """``slahmr stitch`` on window artifacts: stitch.h5 validates, keeps the provenance of every
    window, carries the windows' flags; a gap between windows is refused naming the frame."""
    from slahmr.cli import main
    from slahmr.stitch.step import stitch_files

    truth = _truth(N=120)
    wins = [_window(truth, "0-70", 0, 70, _sim(1.0, [0, 0, 0], [0, 0, 0]), 1.0),
            _window(truth, "50-120", 50, 120, _sim(1.0, [0.2, 0.3, 0.0], [0.5, 0.0, 1.0]), 0.7)]  # fmt: skip
    paths = [_write_stage(tmp_path / w.name / "stage2.h5", w) for w in wins]
    frames = _write_frames(tmp_path / "frames.h5", 120)
    out = tmp_path / "stitch.h5"
    rc = main(["stitch", "--frames", str(frames), "--stage", "stage2", "--out", str(out),
               "--window", f"50-120={paths[1]}", "--window", f"0-70={paths[0]}"])  # fmt: skip
    assert rc == 0
    from slahmr import artifacts

    a = artifacts.read(out, "stitch")
    assert a.attrs["windows"] == ["0-70", "50-120"] and a.attrs["stage"] == "stage2" and a.attrs["align"] == "cameras"
    assert a.attrs["flags"] == ["0-70: test_flag", "50-120: test_flag"]
    assert set(a.provenance["inputs"]) == {"frames", "window_0-70", "window_50-120"}
    np.testing.assert_allclose(a["joints"], truth["joints"], atol=1e-4)  # float32 storage
    assert "floor_planes" not in a.data and np.isnan(a["floor_offset_m"]).all()
    with pytest.raises(InputError, match="uncovered"):
        stitch_files([("0-70", paths[0]), ("50-120", paths[1])], _write_frames(tmp_path / "f130.h5", 130), tmp_path / "x.h5", stage="stage2")


def test_longvideo_stitched_exports(tmp_path):
    """The stitched sequence's world_results, BVH and camera, as the per-chunk export writes them."""
    from slahmr.evaluation.export import read_world_results
    from slahmr.stitch.export import export_stitched
    from slahmr.stitch.step import stitch_files
    from toy_body import ToyBody

    truth = _truth(N=120)
    wins = [_window(truth, "0-70", 0, 70, _sim(1.0, [0, 0, 0], [0, 0, 0]), 1.0),
            _window(truth, "50-120", 50, 120, _sim(1.0, [0.2, 0.3, 0.0], [0.5, 0.0, 1.0]), 0.7)]  # fmt: skip
    wins = [Window(**{**w.__dict__, "shape": np.zeros((2, 2))}) for w in wins]
    paths = [(w.name, _write_stage(tmp_path / w.name / "stage2.h5", w, backend="toy")) for w in wins]
    frames = _write_frames(tmp_path / "frames.h5", 120)
    stitch_files(paths, frames, tmp_path / "stitch.h5", stage="stage2")
    written = export_stitched(tmp_path / "stitch.h5", frames, tmp_path / "out", body=ToyBody())
    names = sorted(p.relative_to(tmp_path / "out").as_posix() for p in written)
    assert names == ["bvh/000.bvh", "bvh/001.bvh", "bvh/world.json", "camera.glb", "world_results_stage2.npz"]
    res = read_world_results(tmp_path / "out" / "world_results_stage2.npz")
    np.testing.assert_allclose(res.joints, truth["joints"], atol=1e-4)
    assert res.trans.shape == (2, 120, 3)


def test_longvideo_failed_stitch_is_listed(tmp_path):
    """A stitch that failed (its log, no stitch.h5) is the sequence's failure in failures.csv."""
    from slahmr import failures

    plan = _plan(tmp_path, frames=(700,))
    log = tmp_path / "work" / "logs" / "long" / "walk700" / "stitch.log"
    log.parent.mkdir(parents=True)
    log.write_text("slahmr stitch: error: stitch: window 250-550 shares no frame with 0-300\n")
    got = failures.collect(plan, "long")
    assert [(f.sequence, f.chunk, f.step) for f in got] == [("walk700", "", "stitch")]
    assert "shares no frame" in got[0].error


def test_longvideo_camera_cue_with_a_still_camera():
    """A camera that stands still (turning only): its centres fix no rotation or scale, its
    orientations fix the rotation, the joints the scale; the world is still recovered exactly."""
    truth = _truth()
    truth["centres"] = np.zeros_like(truth["centres"]) + [0.3, -1.5, 0.0]
    S1 = _sim(1.0, [0.1, -0.7, 0.2], [1.0, -0.3, 2.0])
    wins = [_window(truth, "0-100", 0, 100, _sim(1.0, [0, 0, 0], [0, 0, 0]), 1.0), _window(truth, "60-160", 60, 160, S1, 1.0)]
    d = stitch_windows(wins, 160, "cameras")
    np.testing.assert_allclose(d["window_rotation"][1], S1.R, atol=1e-9)
    assert d["window_scale_cameras"][1] == pytest.approx(1.0, abs=1e-9)  # from the joints
    np.testing.assert_allclose(d["joints"], truth["joints"], atol=1e-6)
    np.testing.assert_allclose(camera_centers(d["cam_R"], d["cam_t"]), truth["centres"], atol=1e-6)


# ---- windows without people ------------------------------------------------------------------


def test_longvideo_window_without_people_is_carried_by_its_cameras():
    """A middle window without people (fitted at alpha 1: its SfM world, here 1.7x the metric one)
    takes its scale and place from its neighbours through the shared cameras; the cameras cover
    every frame, the people's windows are joined through it; flagged per window."""
    truth = _truth()
    wins = [_window(truth, "0-70", 0, 70, _sim(1.0, [0, 0, 0], [0, 0, 0]), 1.0),
            _window(truth, "50-120", 50, 120, _sim(1.7, [0.1, -0.7, 0.2], [1.0, -0.3, 2.0]), 1.0, drop=(0, 1)),
            _window(truth, "90-160", 90, 160, _sim(1.2, [-0.3, 1.2, 0.1], [-2.0, 0.5, 0.7]), 1.0)]  # fmt: skip
    assert [w.people for w in wins] == [2, 0, 2]
    for align in ("cameras", "joints"):  # no shared joints with the empty window: both take the cameras
        d = stitch_windows(wins, 160, align)
        np.testing.assert_allclose(camera_centers(d["cam_R"], d["cam_t"]), truth["centres"], atol=1e-6)  # all 160 frames
        np.testing.assert_allclose(d["cam_R"], truth["cam_R"], atol=1e-6)
        np.testing.assert_allclose(d["window_scale"], [1.0, 1.7, 1.2], rtol=1e-9)
        assert d["window_people"].tolist() == [2, 0, 2] and d["window_scale_from"].tolist() == ["people", "neighbour", "people"]
        assert d["anchor"] == "0-70" and np.isnan(d["window_alpha"][1]) and d["alpha_spread"] == pytest.approx(0.0)
        assert d["scale_spread"] == pytest.approx(0.2)  # 1.2 / 1: the windows with people (the empty one's 1.7 is its SfM units)
        assert np.isnan(d["align_rms_m"][1:]).all()  # no person shared with the empty window
        m = d["track_mask"]
        assert m[:, :70].all() and not m[:, 70:90].any() and m[:, 90:].all()  # nobody fitted 70-90
        np.testing.assert_allclose(d["joints"][m], truth["joints"][m], atol=1e-6)
        np.testing.assert_allclose(d["floor_offset_m"][[0, 2]], 0.0, atol=1e-6)


def test_longvideo_first_or_every_window_without_people():
    """An empty first window: the world is the first window with people (the anchor), the empty
    one mapped into it backwards; no window with people: nothing gives a metric scale, an error."""
    truth = _truth()
    S0 = _sim(0.6, [0.2, 0.1, 0.0], [0.3, 0.2, -0.1])
    wins = [_window(truth, "0-70", 0, 70, S0, 1.0, drop=(0, 1)), _window(truth, "50-160", 50, 160, _sim(1.0, [0, 0, 0], [0, 0, 0]), 1.0)]
    d = stitch_windows(wins, 160, "cameras")
    assert d["anchor"] == "50-160" and d["window_scale_from"].tolist() == ["neighbour", "people"]
    assert d["window_scale"][0] == pytest.approx(0.6, rel=1e-9) and d["window_scale"][1] == pytest.approx(1.0)
    np.testing.assert_allclose(camera_centers(d["cam_R"], d["cam_t"]), truth["centres"], atol=1e-6)
    assert not d["track_mask"][:, :50].any() and d["track_mask"][:, 50:].all()
    np.testing.assert_allclose(d["joints"][:, 50:], truth["joints"][:, 50:], atol=1e-6)
    empty = [_window(truth, "0-100", 0, 100, S0, 1.0, drop=(0, 1)), _window(truth, "60-160", 60, 160, S0, 1.0, drop=(0, 1))]
    with pytest.raises(ValueError, match="no window has people"):
        stitch_windows(empty, 160)


def test_longvideo_fit_writes_a_window_without_people(tmp_path):
    """``slahmr fit --allow-empty`` (the workflow passes it for windows) on a chunk whose only track
    is too short: stages 1-3 write valid artifacts without people (B = 0, the chunk's cameras at
    alpha 1, flag no_people), which the stitch joins; without the flag it is an error, as before."""
    from optim_problem import make_problem, write_chunk_artifacts
    from slahmr import artifacts
    from slahmr.optim.fit import run_fit
    from slahmr.stitch.step import stitch_files
    from stage3_models import tiny_init_gmm, tiny_motion
    from toy_body import IdentityPosePrior

    chunk, _, body = make_problem(B=1, T=15)  # 15 detected frames <= 20: no usable track
    paths = write_chunk_artifacts(tmp_path, chunk)
    params = {"dtype": "float64", "threads": 1}
    models = (body, IdentityPosePrior())
    with pytest.raises(InputError, match="no track has more than 20"):
        run_fit(1, *paths.values(), tmp_path / "x.h5", params=params, models=models)
    run_fit(1, *paths.values(), tmp_path / "stage1.h5", params=params, models=models, allow_empty=True)
    run_fit(2, *paths.values(), tmp_path / "stage2.h5", init=tmp_path / "stage1.h5", params=params, models=models, allow_empty=True)
    s3 = run_fit(3, *paths.values(), tmp_path / "stage3.h5", init=tmp_path / "stage2.h5", params=params,
                 models=(*models, tiny_motion(), tiny_init_gmm()), allow_empty=True)  # fmt: skip
    assert s3.dims["B"] == 0 and s3.dims["T"] == 15 and float(s3["alpha"]) == 1.0
    assert s3.attrs["flags"][0].startswith("no_people:") and "000" in s3.attrs["dropped_tracks"]
    np.testing.assert_allclose(s3["cam_t"], chunk.cam_t.numpy(), rtol=1e-6)
    # stitched after a window with people on frames 0-10 of the same 20 frames (frames.h5), whose
    # cameras on the 5 shared frames are the empty window's: the stitched cameras cover all 20
    s2 = artifacts.read(tmp_path / "stage2.h5", "stage2")
    fi = s2["frame_index"]
    assert fi.tolist() == list(range(5, 20)) and s2.dims["B"] == 0
    w = _window(_truth(N=20), "0-10", 0, 10, _sim(1.0, [0, 0, 0], [0, 0, 0]), 1.0)
    cam_R, cam_t = np.empty((10, 3, 3)), np.empty((10, 3))
    cam_R[5:], cam_t[5:] = s2["cam_R"][:5], s2["cam_t"][:5]
    cam_R[:5], cam_t[:5] = s2["cam_R"][0], s2["cam_t"][0]
    w = Window(**{**w.__dict__, "cam_R": cam_R, "cam_t": cam_t})
    people = _write_stage(tmp_path / "0-10" / "stage2.h5", w, backend="toy")
    a = stitch_files([("0-10", people), ("5-20", tmp_path / "stage2.h5")], paths["frames"], tmp_path / "stitch.h5", stage="stage2")
    assert a["window_people"].tolist() == [2, 0] and a["window_scale_from"].tolist() == ["people", "neighbour"]
    assert a.attrs["anchor"] == "0-10" and any(f.startswith("5-20: no_people:") for f in a.attrs["flags"])
    centres = camera_centers(a["cam_R"].astype(np.float64), a["cam_t"].astype(np.float64))
    assert centres.shape == (20, 3) and np.isfinite(centres).all()
    np.testing.assert_allclose(centres[10:], camera_centers(s2["cam_R"][5:].astype(np.float64), s2["cam_t"][5:].astype(np.float64)), atol=1e-4)
    assert a["track_mask"][:, :10].all() and not a["track_mask"][:, 10:].any()
    # its evaluation: no person matched, no alpha error (alpha 1 solved nothing)
    from slahmr.evaluation import GroundTruth, PhasePrediction, evaluate_chunk

    T, R = s3.dims["T"], s3["cam_R"].astype(np.float64)
    gt = GroundTruth(np.zeros((1, T, 14, 3)), np.zeros((1, T), bool), np.zeros((1, T, 17, 3)), R, 2.0 * s3["cam_t"])  # metric: 2x SfM
    pred = PhasePrediction(np.zeros((0, T, 14, 3)), np.zeros((0, T), bool), R, s3["cam_t"], 1.0, tuple(s3.attrs["flags"]))
    row = evaluate_chunk({"stage 3": pred}, gt, np.zeros((0, T, 17, 3)), dataset="d", seq="s", chunk="5-20", fps=30.0).rows[0]
    assert np.isnan(row["w_mpjpe_mm"]) and np.isnan(row["alpha_err_pct"]) and row["matched"] == 0
    assert row["alpha_true"] == pytest.approx(2.0, rel=1e-4) and row["ate_m"] < 1e-4  # the cameras are evaluated
    assert row["fallbacks"].startswith("no_people:")
    # the window's own exports: no person, its cameras and world
    from slahmr.evaluation.export_cli import export_chunk

    written = export_chunk({k: tmp_path / f"{k}.h5" for k in ("stage1", "stage2", "stage3")}, paths["frames"], tmp_path / "out",
                           outputs=("npz", "bvh", "camera"), body=body)  # fmt: skip
    assert sorted(p.name for p in written) == ["camera.glb", "world.json", "world_results_init.npz", "world_results_stage1.npz",
                                                "world_results_stage2.npz", "world_results_stage3.npz"]  # fmt: skip


# ---- the stitched evaluation in the report -----------------------------------------------------


def test_longvideo_report_lists_the_stitched_sequences(tmp_path):
    """``slahmr report`` on the windows' evaluations and a stitched one (chunk ``stitched``): the
    phase means are over the windows only, the stitched sequence has its own section in
    metrics.md and metrics_stitched.csv; the plan feeds the report the stitched evaluation."""
    import dataclasses

    import pandas as pd

    from slahmr.evaluation.report import write_report
    from slahmr.evaluation.tables import STITCHED
    from test_evaluation_outputs import synthetic_evaluation

    ev, _ = synthetic_evaluation()
    windows = [dataclasses.replace(ev, chunk=c, rows=[{**r, "chunk": c} for r in ev.rows]) for c in ("0-300", "250-550")]
    far = [{**r, "chunk": STITCHED, "w_mpjpe_mm": 1234.5} for r in ev.rows if r["phase"] == "stage 3 (full system)"]
    stitched = dataclasses.replace(ev, chunk=STITCHED, rows=far, phases=[far[0]["phase"]])
    written = write_report([*windows, stitched], tmp_path, plots=False)
    d = tmp_path / "synthetic"
    assert d / "metrics_stitched.csv" in written["synthetic"]
    md = (d / "metrics.md").read_text()
    assert "## Stitched long sequences" in md
    row = next(line for line in md.splitlines() if line.startswith("| walk | stage 3"))
    assert "1234.5" in row
    means = pd.read_csv(d / "metrics.csv")
    s3 = means[means["phase"] == "stage 3 (full system)"].iloc[0]
    assert s3["n_chunks"] == 2 and s3["w_mpjpe_mm"] == pytest.approx(ev.rows[-1]["w_mpjpe_mm"])  # the windows only
    st = pd.read_csv(d / "metrics_stitched.csv")
    assert st["chunk"].tolist() == [STITCHED] and st["w_mpjpe_mm"].tolist() == [1234.5]
    assert STITCHED not in pd.read_csv(d / "metrics_chunks.csv")["chunk"].tolist()
    # without stitched sequences: no section, no file
    write_report(windows, tmp_path / "plain", plots=False)
    assert "Stitched" not in (tmp_path / "plain" / "synthetic" / "metrics.md").read_text()
    assert not (tmp_path / "plain" / "synthetic" / "metrics_stitched.csv").exists()
    plan = _plan(tmp_path)
    inputs = plan.report_inputs("long")
    assert inputs[-1] == str(tmp_path / "work" / "long" / "walk700" / "stitch_evaluate.h5")
    assert [p for p in inputs if "stitch" in p] == [inputs[-1]]  # the short sequence is not stitched


def test_longvideo_window_without_people_and_a_still_camera_is_flagged():
    """No people and a camera that does not move over the shared frames: nothing fixes the
    window's scale; it keeps its neighbour's (1 relative), flagged, the rotation still recovered."""
    truth = _truth()
    truth["centres"] = np.zeros_like(truth["centres"]) + [0.3, -1.5, 0.0]
    S1 = _sim(1.0, [0.1, -0.7, 0.2], [1.0, -0.3, 2.0])
    wins = [_window(truth, "0-100", 0, 100, _sim(1.0, [0, 0, 0], [0, 0, 0]), 1.0), _window(truth, "60-160", 60, 160, S1, 1.0, drop=(0, 1))]
    d = stitch_windows(wins, 160, "cameras")
    assert d["window_scale_from"].tolist() == ["people", "none"] and d["window_scale"][1] == pytest.approx(1.0)
    assert len(d["stitch_flags"]) == 1 and d["stitch_flags"][0].startswith("60-160: scale unknown")
    np.testing.assert_allclose(d["window_rotation"][1], S1.R, atol=1e-9)
    np.testing.assert_allclose(d["cam_R"], truth["cam_R"], atol=1e-6)
