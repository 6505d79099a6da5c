"""The synthetic demo: people on mocap clips, the mesh renderer, the simulated upstream, the files
it writes (generic layout) read back by the importers and adapters, determinism, the workflow."""

import fnmatch
import json
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml
from scipy.spatial.transform import Rotation

from conftest import REPO, SHARED
from slahmr import ConfigError, artifacts
from slahmr.body.convention import SMPL_J0
from slahmr.cli import main
from slahmr.datasets import get_adapter
from slahmr.datasets.ground_truth import read_cameras_npz, read_gt_npz
from slahmr.pipeline import Plan
from slahmr.synth import upstream as up
from slahmr.synth.demo import follow_camera, generate, generator_body
from slahmr.synth.people import (
    Motion,
    chain_clips,
    clips_path,
    get_clip,
    load_clips,
    on_floor,
    reshape_motion,
    rest_pelvis,
)
from slahmr.synth.render_people import composite, rasterize
from slahmr.synth.scene import make_scene, render
from slahmr.synth.spec import CAMERAS, DEMO, SequenceSpec
from slahmr.synth.trajectories import TRAJECTORIES
from synth_helpers import assert_same_tree

TINY = SequenceSpec("tiny", frames=10, people=2, camera="follow", width=160, height=120, seed=5,
                    clips=("dataset-2_walk_normal_006", "dataset-2_run_normal_006"))
# the open motion prior's validation rule (priors/data.py, train_prior.validation)
VALIDATION = ("dataset-1_*_happy_*", "dataset-2_*_006", "131_01")


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """A tiny generated sequence (with the default noise) and the same without any noise."""
    root = tmp_path_factory.mktemp("synth")
    a = generate(TINY, root / "tiny")
    b = generate(replace(TINY, name="exact", noise=0.0, image_noise=0.0, image_format="png"), root / "exact")
    return root, a, b


# ---- building blocks ---------------------------------------------------------------------------


def test_rasterizer_depth_coverage_culling_and_occlusion():
    # a 1 m square at z = 2 facing the camera: pixel centres 75.5..124.5 -> 50 x 50 pixels at depth 2
    sq = np.array([[-0.5, -0.5, 2.0], [0.5, -0.5, 2.0], [0.5, 0.5, 2.0], [-0.5, 0.5, 2.0]])
    front = np.array([[0, 2, 1], [0, 3, 2]])  # normals towards -z (the camera)
    K = np.array([100.0, 100.0, 100.0, 100.0])
    r = rasterize([sq], front, K, 200, 200)
    assert r.coverage.tolist() == [2500] and (r.mesh == 0).sum() == 2500
    np.testing.assert_allclose(r.depth[r.mesh == 0], 2.0, rtol=1e-6)
    assert (r.mesh[75:125, 75:125] == 0).all() and (r.mesh[:75] == -1).all()
    assert (rasterize([sq], front[:, ::-1], K, 200, 200).mesh == -1).all()  # back faces are culled
    # a second, nearer square covering the left half hides the first there; both count their own coverage
    near = sq.copy()
    near[:, 2] = 1.0
    near[:, 0] = near[:, 0] * 0.5 - 0.25  # x in [-0.5, 0]
    r2 = rasterize([sq, near], front, K, 200, 200)
    assert r2.coverage[0] == 2500 and (r2.mesh == 1).sum() == r2.coverage[1] > 0
    assert (r2.mesh[100, 60:99] == 1).all() and (r2.mesh[100, 101:124] == 0).all()
    # the scene in front (depth 1.5) on the right half hides the far square there
    scene_depth = np.full((200, 200), np.inf, np.float32)
    scene_depth[:, 110:] = 1.5
    img = np.zeros((200, 200, 3), np.uint8)
    out, ids, depth = composite(img, scene_depth, r, [sq], front, [np.full((2, 3), 200.0)], np.array([0.0, 0.0, -1.0]))
    assert (ids[100, 80:110] == 0).all() and (ids[100, 110:125] == -1).all()
    assert (out[100, 80:110] == 200).all() and (out[100, 110:] == 0).all() and depth[100, 115] == 1.5


def test_shipped_clips_are_validation_clips_with_licences():
    assert clips_path().stat().st_size < 1_000_000
    clips = load_clips()
    assert set(clips) == {"dataset-2_walk_normal_006", "dataset-2_run_normal_006", "dataset-2_walk-turn-left_normal_006", "131_01"}
    try:  # the prior's own rule when it is there
        from slahmr.priors.data import DEFAULT_VALIDATION as rule
    except ImportError:
        rule = VALIDATION
    for name, c in clips.items():
        assert any(fnmatch.fnmatchcase(name, p) for p in rule), name
        assert c.fps == 30 and c.licence and c.source.endswith(".bvh")
        assert ("CC BY-NC 4.0" in c.licence) == name.startswith("dataset-"), c.licence
    for spec in DEMO:
        for entry in spec.clips:
            assert entry in clips


def test_reshaped_chained_motion_is_continuous_and_on_the_floor():
    body = generator_body()
    shape = np.array([0.0, 0.0, 0.0, 0.0, 1.5, 0.0])  # tall
    a = reshape_motion(get_clip("dataset-2_walk_normal_006"), shape, body)
    b = reshape_motion(get_clip("dataset-2_run_normal_006"), shape, body)
    J0 = rest_pelvis(body, shape)
    m = chain_clips([a, b], J0, blend=10)
    assert len(m) == len(a) + len(b) - 10
    step = np.linalg.norm(np.diff(m.trans[:, :2], axis=0), axis=1)
    assert step.max() < 4 * np.median(step)  # no jump where the clips meet
    rot = Rotation.from_rotvec(m.root_orient)
    assert np.degrees((rot[1:] * rot[:-1].inv()).magnitude()).max() < 15
    m = on_floor(body, Motion(m.root_orient[:60], m.pose_body[:60], m.trans[:60]), shape)
    from slahmr.synth.people import lowest_points

    lo = lowest_points(body, m, shape)
    assert abs(np.percentile(lo, 10)) < 1e-3 and lo.min() > -0.03


def test_spec_validation_and_camera_names():
    assert set(CAMERAS) == set(TRAJECTORIES) | {"follow", "tum"}
    with pytest.raises(ConfigError, match="unknown keys"):
        SequenceSpec.from_dict({"name": "x", "peple": 2})
    with pytest.raises(ConfigError, match="camera must be"):
        SequenceSpec.from_dict({"name": "x", "camera": "drone"})
    assert SequenceSpec.from_dict({"name": "x", "frames": "30", "clips": [["a", "b"]]}).frames == 30
    s = SequenceSpec("x", width=640, height=480, hfov_deg=65)
    np.testing.assert_allclose(s.intrinsics, [502.2994, 502.2994, 320, 240], rtol=1e-6)


def test_follow_camera_stays_behind_its_target():
    T = 60
    pel = np.stack([np.zeros(T), np.linspace(0, 3, T), np.full(T, 0.9)], -1)
    R, t = follow_camera(pel, np.zeros(T), 30.0, seed=0)
    C = -np.einsum("tji,tj->ti", R, t)
    assert np.all(C[:, 1] < pel[:, 1] - 2.0) and np.allclose(C[:, 2], 1.5, atol=0.05)
    xc = np.einsum("tij,tj->ti", R, pel) + t  # the target is near the image centre
    assert np.all(xc[:, 2] > 2) and np.abs(xc[:, 0] / xc[:, 2]).max() < 0.2


# ---- the generated files ----------------------------------------------------------------------


def test_projected_ground_truth_lands_on_the_rendered_people(tiny):
    """Re-render the empty scene with the true cameras: where the frames differ are the people;
    the ground-truth keypoints and boxes must be there."""
    root, summary, _ = tiny
    seq = root / "exact"
    gt = read_gt_npz(seq / "gt.npz")
    cams, K = read_cameras_npz(seq / "cameras_gt.npz")
    spec = replace(TINY, noise=0.0, image_noise=0.0, image_format="png")
    scene = make_scene(spec.scene_seed, spec.texture)
    on, total, boxed, person_px = 0, 0, 0, 0
    for k in range(spec.frames):
        frame = cv2.imread(str(seq / "frames" / f"{k + 1:06d}.png"))[..., ::-1].astype(int)
        empty, _ = render(scene, K[k], cams.R_w2c[k], cams.t_w2c[k], spec.width, spec.height)
        mask = (frame != empty).any(-1)  # lossless frames: exactly the people
        mask = cv2.dilate(mask.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
        inbox = np.zeros_like(mask)
        for p in range(gt.num_people):
            if not gt.valid[p, k]:
                continue
            kp = gt.keypoints2d[p, k]
            ok = kp[:, 2] > 0
            uv = np.floor(kp[ok, :2]).astype(int)
            on += int(mask[uv[:, 1], uv[:, 0]].sum())
            total += int(ok.sum())
            x0, y0, x1, y1 = gt.boxes[p, k]
            inbox[int(y0) : int(np.ceil(y1)) + 1, int(x0) : int(np.ceil(x1)) + 1] = True
        boxed += int((mask & inbox).sum())
        person_px += int(mask.sum())
    assert total > 100
    assert on / total > 0.85, (on, total)
    assert boxed / person_px > 0.95, (boxed, person_px)


def test_noise_free_upstream_is_the_truth_in_the_phalp_convention(tiny):
    root, _, _ = tiny
    seq = root / "exact"
    gt = read_gt_npz(seq / "gt.npz")
    cams, K = read_cameras_npz(seq / "cameras_gt.npz")
    W, H = TINY.width, TINY.height
    f_d, f = 0.5 * (W + H), K[0, 0]
    J0 = SMPL_J0  # SMPL's `transl` convention
    delta = generator_body().smpl_alignment()[1].double().numpy()  # anny's pelvis from SMPL's, root frame
    tracks = sorted(p.name for p in (seq / "track_preds").iterdir())
    assert tracks == ["001", "002"][: len(tracks)] and tracks
    checked = 0
    for tid in tracks:
        p = int(tid) - 1
        for fsm in sorted((seq / "track_preds" / tid).glob("*_smpl.json")):
            k = int(fsm.name[:6]) - 1
            d = json.loads(fsm.read_text())
            assert np.shape(d["body_pose"]) == (23, 3) and len(d["betas"]) == 10
            pel_c = np.asarray(d["cam_trans"]) + J0  # SMPL's pelvis for PHALP's camera (focal f_d, centred)
            R_root = Rotation.from_rotvec(d["global_orient"]).as_matrix()  # SMPL's root, camera frame
            true_c = cams.R_w2c[k] @ gt.joints_world[p, k, 0] + cams.t_w2c[k] - R_root @ delta  # SMPL's pelvis
            np.testing.assert_allclose(pel_c[2], true_c[2] * f_d / f, rtol=1e-6)  # depth in the f_d convention
            uv_d = f_d * pel_c[:2] / pel_c[2] + [W / 2, H / 2]
            uv = f * true_c[:2] / true_c[2] + K[k, 2:]
            np.testing.assert_allclose(uv_d, uv, atol=1e-4)  # same pixel (the SMPL convention is converted in float32)
            kp = json.loads((seq / "track_preds" / tid / fsm.name.replace("_smpl", "_keypoints")).read_text())
            op = np.asarray(kp["people"][0]["pose_keypoints_2d"])
            assert op.shape == (25, 3) and (op[[1, 8]] == 0).all()  # neck and mid-hip are not COCO points
            coco = op[[0, 16, 15, 18, 17, 5, 2, 6, 3, 7, 4, 12, 9, 13, 10, 14, 11]]
            inside = gt.keypoints2d[p, k, :, 2] > 0
            np.testing.assert_allclose(coco[inside, :2], gt.keypoints2d[p, k, inside, :2], atol=1e-6)  # no pixel noise
            checked += 1
    assert checked >= 8


def test_written_files_parse_with_the_importers_and_adapters(tiny, tmp_path):
    root, summary, _ = tiny
    seq = root / "tiny"
    work = tmp_path / "work"
    assert main(["frames", str(seq / "frames"), str(work / "frames.h5"), "--frames-dir", str(work / "frames")]) == 0
    assert main(["tracks", str(work / "frames.h5"), str(seq / "track_preds"), str(work / "tracks.h5"),
                 "--shots", str(seq / "shot_idcs.json"), "--params", '{"min_length": 1}']) == 0
    assert main(["keypoints", str(work / "tracks.h5"), str(work / "frames.h5"), str(work / "keypoints.h5"),
                 "--source", "track_preds_json", "--path", str(seq / "track_preds")]) == 0
    tr = artifacts.read(work / "tracks.h5", "tracks")
    assert sorted(tr["track_ids"]) == sorted(summary["tracks"])  # longest first
    for b, tid in enumerate(tr["track_ids"]):
        assert int((tr["vis"][b] == 1).sum()) == summary["tracks"][tid]
    kp = artifacts.read(work / "keypoints.h5", "keypoints")
    assert kp["keypoints"].shape == (len(summary["tracks"]), TINY.frames, 17, 3)
    low = kp["keypoints"][..., 2]
    assert ((low == 0) | (low >= 0.4)).all()  # the official threshold removed the low-confidence points
    # the generic adapter reads the folder; the synth adapter knows it from the config alone
    g = get_adapter({"name": "g", "type": "generic", "root": str(root)})
    seqs = {s.name: s for s in g.sequences()}
    assert set(seqs) == {"tiny", "exact"} and seqs["tiny"].fps == 30.0 and seqs["tiny"].n_frames == TINY.frames
    gt = g.ground_truth(seqs["tiny"])
    assert gt.joints_world.shape == (2, TINY.frames, 22, 3) and gt.cameras.R_w2c.shape == (TINY.frames, 3, 3)
    np.testing.assert_allclose(gt.floor_plane, [0, 0, 1, 0])
    assert g.chunks(seqs["tiny"]) == ["shot-0"] and g.tracks_source(seqs["tiny"]).format == "track_preds"
    s = get_adapter({"name": "s", "type": "synth", "root": str(root), "options": {"preset": "none", "specs": [TINY.to_dict()]}})
    (one,) = s.sequences()
    gts = s.ground_truth(one)
    np.testing.assert_allclose(gts.joints_world, gt.joints_world)
    np.testing.assert_allclose(gts.intrinsics[0], TINY.intrinsics)
    # on the floor: the lower toe-base joint (SMPL 10/11) a few centimetres up, the ankles above it
    toe = gt.joints_world[..., [10, 11], 2].min(-1)[gt.valid]
    ank = gt.joints_world[..., [7, 8], 2].min(-1)[gt.valid]
    assert (toe > 0.0).all() and np.median(toe) < 0.1 and (ank > toe).all() and (ank < 0.3).all()


def test_generation_is_deterministic(tiny, tmp_path):
    root, _, _ = tiny
    again = tmp_path / "tiny"
    generate(TINY, again)
    assert_same_tree(root / "tiny", again)
    other = generate(replace(TINY, seed=6, frames=3), tmp_path / "other")
    assert (tmp_path / "other" / "frames" / "000001.jpg").read_bytes() != (again / "frames" / "000001.jpg").read_bytes()
    assert other["frames"] == 3


def test_upstream_errors_and_detections(tiny):
    root, summary, _ = tiny
    seq = root / "tiny"
    gt = read_gt_npz(seq / "gt.npz")
    # noisy keypoints: near the truth (a few pixels at this size), confidences in (0, 1)
    errs, confs = [], []
    for tid in summary["tracks"]:
        p = int(tid) - 1
        for f in (seq / "track_preds" / tid).glob("*_keypoints.json"):
            k = int(f.name[:6]) - 1
            op = np.asarray(json.loads(f.read_text())["people"][0]["pose_keypoints_2d"])
            coco = op[[0, 16, 15, 18, 17, 5, 2, 6, 3, 7, 4, 12, 9, 13, 10, 14, 11]]
            ok = (coco[:, 2] >= 0.7) & (gt.keypoints2d[p, k, :, 2] > 0)
            errs += np.linalg.norm(coco[ok, :2] - gt.keypoints2d[p, k, ok, :2], axis=1).tolist()
            confs += coco[:, 2].tolist()
    assert 0.1 < np.median(errs) < 5.0 and 0 < min(confs) and max(confs) < 1
    # the detector's visibility classes
    uv = np.array([[10.0, 10.0], [50.0, 50.0], [70.0, 70.0], [-5.0, 10.0]])
    z = np.array([3.0, 3.0, 3.0, 3.0])
    ids = np.full((100, 100), -1, np.int16)
    ids[50, 50] = 0
    ids[70, 70] = 1
    depth = np.full((100, 100), 10.0, np.float32)
    depth[50, 50] = 2.5  # the person's own surface 0.5 m in front: self-hidden
    depth[10, 10] = 1.0  # the scene in front
    vis = up.keypoint_visibility(uv, z, 0, ids, depth, 100, 100)
    assert vis.tolist() == [up.HIDDEN, up.SELF_HIDDEN, up.HIDDEN, up.OUTSIDE]
    rng = np.random.default_rng(0)
    kp = up.simulate_keypoints(rng, uv[None].repeat(200, 0), vis[None].repeat(200, 0), np.full(200, 100.0), 100, 100,
                                replace(up.UpstreamNoise(), kp_dropout=0.0))
    assert (kp[:, 0, 2] < 0.45).all() and (kp[:, 3, 2] <= 0.2).all() and (kp[:, 3, 0] >= 0).all()
    assert 0.35 <= kp[:, 1, 2].min() and kp[:, 1, 2].max() <= 0.75


# ---- commands, adapter, workflow ----------------------------------------------------------------


def test_preview_command_draws_the_ground_truth(tiny, tmp_path, capsys):
    root, _, _ = tiny
    out = tmp_path / "p.png"
    assert main(["synth", "preview", str(root / "tiny"), "4", str(out)]) == 0
    img, frame = cv2.imread(str(out)), cv2.imread(str(root / "tiny" / "frames" / "000005.jpg"))
    assert img.shape == frame.shape and np.abs(img.astype(int) - frame).sum(-1).astype(bool).sum() > 50
    assert main(["synth", "preview", str(root / "tiny"), "99", str(out)]) == 1
    assert "out of range" in capsys.readouterr().err


def test_synth_adapter_and_plan_without_generated_files(tmp_path):
    root = tmp_path / "gen" / "demo"
    cfg = {"work_dir": str(tmp_path / "work"), "results_dir": str(tmp_path / "results"),
           "datasets": [{"name": "demo", "type": "synth", "root": str(root), "options": {"overrides": {"frames": 40}}}]}
    plan = Plan(cfg)
    assert [s.name for s in plan.sequences("demo")] == [s.name for s in DEMO]
    assert plan.generated_datasets() == {"demo": str(root)}
    assert plan.chunks("demo", "walk1") == ["shot-0"] and plan.sequence("demo", "walk1").n_frames == 40
    assert plan.tracks_inputs("demo", "cross2")["source"] == str(root / "cross2" / "track_preds")
    assert plan.ground_truth_files("demo", "crowd4") == [str(root / "crowd4" / f) for f in ("gt.npz", "cameras_gt.npz", "meta.json")]
    assert set(plan.generated_outputs("demo", "walk1").values()) >= {str(root / "walk1" / "frames"), *plan.ground_truth_files("demo", "walk1")}
    cam = plan.params("cameras", "demo", "walk1", "shot-0")
    np.testing.assert_allclose(cam["intrins"], DEMO[0].intrinsics)
    assert cam["intrins_units"] == "source"
    spec = json.loads(plan.generator_spec_json("demo", "cross2"))
    assert spec["frames"] == 40 and spec["camera"] == "follow"
    assert plan.report_target("demo") in plan.final_targets() and not root.exists()
    with pytest.raises(ConfigError, match="unknown options"):
        Plan({"datasets": [{"name": "d", "type": "synth", "root": str(root), "options": {"presets": "demo"}}]})
    with pytest.raises(ConfigError, match="unknown keys"):
        Plan({"datasets": [{"name": "d", "type": "synth", "root": str(root), "options": {"overrides": {"frame": 3}}}]}).sequences("d")


def _smk(cfg: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "snakemake", *args, "--cores", "2", "--configfile", str(cfg)],
                          cwd=REPO, capture_output=True, text=True)


def test_workflow_generates_then_imports_a_synth_dataset(tmp_path):
    spec = replace(TINY, name="mini", frames=8, people=1, clips=("dataset-2_walk_normal_006",)).to_dict()
    root = tmp_path / "synth" / "mini"
    cfg = tmp_path / "config.yaml"
    cfg.write_text(yaml.safe_dump({"work_dir": str(tmp_path / "work"), "results_dir": str(tmp_path / "results"),
                                   "datasets": [{"name": "mini", "type": "synth", "root": str(root),
                                                 "options": {"preset": "none", "specs": [spec]},
                                                 "steps": {"tracks": {"min_length": 3}}}]}))
    dry = _smk(cfg, "-n")  # the whole default run plans with nothing generated yet
    assert dry.returncode == 0, dry.stdout[-3000:] + dry.stderr[-3000:]
    for rule in ("synth_mini", "frames", "tracks", "keypoints", "cameras", "stage1", "stage2", "evaluate", "export", "report"):
        assert rule in dry.stdout, rule
    target = str(tmp_path / "work" / "mini" / "mini" / "keypoints.h5")
    run = _smk(cfg, target)
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-3000:]
    kp = artifacts.read(target, "keypoints")
    assert kp.attrs["source_format"] == "track_preds_json" and kp.dims["T"] == 8
    assert (root / "mini" / "gt.npz").is_file() and (tmp_path / "work" / "benchmarks" / "mini" / "mini" / "synth.tsv").is_file()
    assert "files beside the track folders" not in (tmp_path / "work" / "logs" / "mini" / "mini" / "tracks.log").read_text()
    again = _smk(cfg, "-n", target)
    assert "Nothing to be done" in again.stdout + again.stderr


def test_file_lock_serialises_the_first_body_model_build(tmp_path):
    import threading
    import time

    from slahmr._util import file_lock

    lock = tmp_path / "x.lock"
    held = threading.Event()

    def hold():
        with file_lock(lock):
            held.set()
            time.sleep(0.4)

    th = threading.Thread(target=hold)
    th.start()
    held.wait()
    t0 = time.perf_counter()
    with file_lock(lock):
        waited = time.perf_counter() - t0
    th.join()
    assert waited > 0.25


TUM = SHARED / "cameras" / "tum-rgbd" / "freiburg1_xyz-groundtruth.txt"


@pytest.mark.shared
@pytest.mark.skipif(not TUM.is_file(), reason="needs ../shared (TUM RGB-D trajectories)")
def test_tum_replay_camera(tmp_path):
    from slahmr.synth.trajectories import tum_trajectory

    spec = replace(TINY, name="tum", camera="tum", people=1, frames=6, clips=(), camera_options={"path": str(TUM), "start_s": 2.0})
    generate(spec, tmp_path / "tum")
    cams, _ = read_cameras_npz(tmp_path / "tum" / "cameras_gt.npz")
    R, t = tum_trajectory(TUM, 6, 30.0, start_s=2.0)
    np.testing.assert_allclose(cams.R_w2c, R, atol=1e-12)
    np.testing.assert_allclose(cams.t_w2c, t, atol=1e-12)
