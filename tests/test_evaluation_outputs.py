"""Chunk evaluation end to end on a synthetic scene; tables, plots, report, exports, video."""

import math
import subprocess

import cv2
import numpy as np
import pandas as pd
import pytest
from PIL import Image
from scipy.spatial.transform import Rotation

from conftest import ffmpeg_exe
from slahmr import ArtifactError, InputError
from slahmr.config import step_params
from slahmr.evaluation import ChunkEvaluation, EvalParams, GroundTruth, PhasePrediction, evaluate_chunk
from slahmr.evaluation import export as E
from slahmr.evaluation import tables as TB
from slahmr.evaluation import video as V
from slahmr.evaluation.plots import (
    plot_alpha_histogram,
    plot_metric_bars,
    plot_trajectories,
)
from slahmr.evaluation.report import write_report
from slahmr.evaluation.topdown import ground_basis

RNG = np.random.default_rng(1)
T, FPS, W, H = 40, 30.0, 320, 240
K = np.array([300.0, 300.0, W / 2, H / 2])


def _sim(s, R, t, x):
    return s * x @ R.T + t


def _scene():
    """Two people walking in a z-up ground-truth world, seen by a camera sliding along x."""
    tmpl = np.zeros((14, 3))
    tmpl[:, 2] = np.linspace(0.05, 1.7, 14)
    tmpl[:, 0] = 0.15 * np.sin(np.arange(14))
    tmpl[:, 1] = 0.1 * np.cos(np.arange(14))
    t = np.arange(T) / FPS
    roots = np.stack(
        [np.stack([-1.0 + 0.8 * t, 0.3 * np.sin(t), 0 * t], -1), np.stack([1.2 - 0.5 * t, 1.0 + 0.2 * t, 0 * t], -1)]
    )  # (2, T, 3)
    gt_joints = roots[:, :, None] + tmpl  # (G, T, 14, 3)
    R_c2w = np.array([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]])  # columns: x=(1,0,0), y=(0,0,-1), z=(0,1,0)
    R_w2c = np.repeat(R_c2w.T[None], T, 0)
    centres = np.stack([0.05 * np.arange(T), np.full(T, -6.0), 1.0 + 0.3 * np.sin(np.arange(T) / 7)], -1)
    t_w2c = -np.einsum("tij,tj->ti", R_w2c, centres)
    cam = np.einsum("tij,gtnj->gtni", R_w2c, gt_joints) + t_w2c[None, :, None]
    assert (cam[..., 2] > 1).all()
    uv = cam[..., :2] / cam[..., 2:] * K[:2] + K[2:]
    gt_kps = np.concatenate([uv, np.ones(uv.shape[:-1] + (1,))], -1)
    return gt_joints, R_w2c, t_w2c, gt_kps


def _to_pred(x_gt, s, Q, tau):
    """Inverse of x_gt = s Q x_pred + tau."""
    return ((x_gt - tau) @ Q) / s


@pytest.fixture(scope="module")
def evaluation():
    return synthetic_evaluation()


def synthetic_evaluation():
    gt_joints, R_gt, t_gt, gt_kps = _scene()
    gt = GroundTruth(gt_joints, np.ones((2, T), bool), gt_kps, R_gt, t_gt, person_ids=("alice", "bob"), up=(0.0, 0.0, 1.0),
                     stature=np.array([1.62, 1.80]))
    Q, tau = Rotation.from_rotvec([0.3, -0.8, 0.2]).as_matrix(), np.array([2.0, -1.0, 0.5])
    # the prediction's world: first-camera-like frame, metric after α (s = 1)
    order = [1, None, 0]  # track 0 = bob, track 1 = a false positive, track 2 = alice
    pj = np.zeros((3, T, 14, 3))
    pkp = np.zeros((3, T, 14, 3))
    for b, g in enumerate(order):
        if g is None:
            pj[b] = _to_pred(gt_joints[0] + np.array([0, 30.0, 0]), 1.0, Q, tau)
            pkp[b, :, :, :2] = RNG.uniform(0, 20, size=(T, 14, 2)) + [280, 200]
            pkp[b, :, :, 2] = 0.9
        else:
            pj[b] = _to_pred(gt_joints[g], 1.0, Q, tau)
            pkp[b] = gt_kps[g] + np.concatenate([RNG.normal(size=(T, 14, 2)), np.zeros((T, 14, 1))], -1)
    mask = np.ones((3, T), bool)
    mask[2, 10:15] = False  # alice's track is lost for 5 frames
    pkp[2, 10:15] = 0
    # cameras of the same world; SfM units are half a metre, so the true α is 2
    R_p = R_gt @ Q
    t_metric = (np.einsum("tij,j->ti", R_gt, tau) + t_gt) / 1.0
    t_sfm = t_metric / 2.0
    phases = {
        "PHALP+": PhasePrediction(pj + RNG.normal(size=pj.shape) * 0.05, mask),
        "stage 1": PhasePrediction(pj + RNG.normal(size=pj.shape) * 0.01, mask, R_p, t_sfm * 1.0, alpha=1.0),
        "stage 2 (w/o last stage)": PhasePrediction(None, None, failed="diverged", fallbacks=("static_camera",)),
        "stage 3 (full system)": PhasePrediction(pj, mask, R_p, t_sfm * 2.0, alpha=2.0, stature=np.array([1.75, 1.70, 1.70]), ground="oracle"),
    }
    ev = evaluate_chunk(phases, gt, pkp, dataset="synthetic", seq="walk", chunk="all", fps=FPS, track_ids=["7", "8", "9"])
    return ev, gt


def test_chunk_rows_and_association(evaluation):
    ev, gt = evaluation
    assert [r["phase"] for r in ev.rows] == ["PHALP+", "stage 1", "stage 2 (w/o last stage)", "stage 3 (full system)"]
    assert all(list(r) == list(TB.COLUMNS) for r in ev.rows)
    assert (ev.match[0] == 1).all() and (ev.match[1] == -1).all()
    assert (ev.match[2, :10] == 0).all() and (ev.match[2, 10:15] == -1).all() and (ev.match[2, 15:] == 0).all()
    r = {x["phase"]: x for x in ev.rows}
    full = r["stage 3 (full system)"]
    for k in ("w_mpjpe_mm", "wa_mpjpe_mm", "pa_mpjpe_mm", "accel_mm", "accel_ms2", "ate_m", "rre_deg", "are_deg", "alpha_err_pct"):
        assert full[k] == pytest.approx(0, abs=1e-4), k
    assert full["alpha_true"] == pytest.approx(2.0, rel=1e-6)
    assert full["wa_scale"] == pytest.approx(1.0, rel=1e-6)  # the prediction is metric
    # bob (1.80) as 1.75, alice (1.62) as 1.70; the false positive matches no one
    assert full["height_err_cm"] == pytest.approx(1.5) and full["height_abs_err_cm"] == pytest.approx(6.5)
    assert full["ground"] == "oracle" and r["stage 1"]["ground"] == "" and math.isnan(r["stage 1"]["height_err_cm"])
    assert full["n_frames"] == 2 * T - 5 and full["n_triplets"] == (T - 2) + (10 - 2) + (T - 15 - 2)
    assert full["gt_frames"] == 2 * T and full["gt_unmatched"] == 5 and full["pred_unmatched"] == T
    assert r["stage 1"]["alpha_err_pct"] == pytest.approx(50.0, rel=1e-6)  # |1/2 - 1|
    assert r["stage 1"]["pa_mpjpe_mm"] < r["stage 1"]["w_mpjpe_mm"]
    assert math.isnan(r["PHALP+"]["ate_m"]) and math.isnan(r["PHALP+"]["alpha"])
    assert r["PHALP+"]["w_mpjpe_mm"] > r["stage 1"]["w_mpjpe_mm"] > 0
    failed = r["stage 2 (w/o last stage)"]
    assert failed["failed"] == "diverged" and failed["fallbacks"] == "static_camera" and math.isnan(failed["w_mpjpe_mm"])
    # the perfect phase lands on the ground truth in the ground-truth world
    p = ev.phases.index("stage 3 (full system)")
    np.testing.assert_allclose(ev.pred_root[p, 0], ev.gt_root[1], atol=1e-6)
    np.testing.assert_allclose(ev.cam_centres_pred[p], ev.cam_centres_gt, atol=1e-6)
    assert np.isnan(ev.pred_root[p, 2, 10:15]).all() and np.isnan(ev.error_w[p, 1]).all()


def test_chunk_evaluation_round_trips_as_an_artifact(evaluation, tmp_path):
    ev, _ = evaluation
    path = ev.save(tmp_path / "evaluate.h5", params={"min_iou": 0.3})
    back = ChunkEvaluation.load(path)
    assert back.phases == ev.phases and back.track_ids == ["7", "8", "9"] and back.up == (0.0, 0.0, 1.0)
    pd.testing.assert_frame_equal(TB.rows_frame(back.rows), TB.rows_frame(ev.rows))
    np.testing.assert_array_equal(back.match, ev.match)
    np.testing.assert_allclose(back.pred_root, ev.pred_root, atol=1e-5)


def test_bad_inputs_name_the_chunk_and_array(evaluation):
    _, gt = evaluation
    bad = {"stage 1": PhasePrediction(np.zeros((3, T, 13, 3)), np.ones((3, T), bool))}
    with pytest.raises(InputError, match=r"synthetic/walk/all phase 'stage 1': joints must have shape \(3, 40, 14, 3\)"):
        evaluate_chunk(bad, gt, np.zeros((3, T, 17, 3)), dataset="synthetic", seq="walk", chunk="all", fps=30.0)
    with pytest.raises(InputError, match="unknown joint protocol"):
        evaluate_chunk({}, gt, np.zeros((3, T, 17, 3)), dataset="d", seq="s", chunk="all", fps=30.0, protocol="x")
    assert EvalParams.from_dict({"min_iou": 0.5, "other": 1}) == EvalParams(min_iou=0.5)
    assert EvalParams.from_dict(step_params("evaluate")) == EvalParams()  # the config's defaults are the library's


def _row(chunk, phase, w, n, **kw):
    r = {"dataset": "d", "seq": "s", "chunk": chunk, "phase": phase, "protocol": "smpl22-eval14", "w_mpjpe_mm": w,
         "wa_mpjpe_mm": w / 2, "accel_mm": 1.0, "pa_mpjpe_mm": 10.0, "n_frames": n, "gt_frames": n, "gt_unmatched": 1}
    r.update(kw)
    return r


def test_dataset_table_is_unweighted_over_chunks_and_counts_failures():
    rows = [
        _row("0-100", "stage 3 (full system)", 100.0, 100, ground="found"),
        _row("100-300", "stage 3 (full system)", 200.0, 200, ground="none"),
        _row("0-100", "PHALP+", 400.0, 100, fallbacks="static_camera"),
        _row("100-300", "PHALP+", float("nan"), 0, failed="no tracks"),
    ]
    t = TB.aggregate(rows)
    assert list(t["phase"]) == ["PHALP+", "stage 3 (full system)"]  # the paper's order
    full = t[t["phase"] == "stage 3 (full system)"].iloc[0]
    assert full["w_mpjpe_mm"] == pytest.approx(150.0)  # not the frame-weighted 166.7
    assert full["n_chunks"] == 2 and full["n_eval"] == 2 and full["n_frames"] == 300 and full["gt_unmatched"] == 2
    ph = t[t["phase"] == "PHALP+"].iloc[0]
    assert ph["w_mpjpe_mm"] == pytest.approx(400.0) and ph["n_eval"] == 1 and ph["n_failed"] == 1 and ph["n_fallback"] == 1
    assert full["n_no_ground"] == 1 and full["ground"] == "found;none" and ph["n_no_ground"] == 0
    md = TB.markdown_table(t, "d", TB.PAPER_EGOBODY_TABLE1)
    assert "| Phase | W-MPJPE | WA-MPJPE | Acc | PA-MPJPE |" in md
    assert "Joints: smpl22-eval14" in md and "unweighted" in md
    assert "| PHALP+ | 400.0 | 200.0 | 1.00 | 10.0 |" in md
    assert "| no ground |" in md and "WA scale" in md
    assert "387.8" in md and "25.78" in md
    assert "| ratio stage 3 (full system) / PHALP+ | 0.364 | 0.494 | 0.084 | 0.375 | 0.375 | 1.000 |" in md


def test_write_tables_and_csv_round_trip(tmp_path):
    rows = [_row("0-100", "stage 1", 120.0, 50, fallbacks="", failed="", flags="")]
    paths = TB.write_tables(rows, tmp_path)["d"]
    assert [p.name for p in paths] == ["metrics_chunks.csv", "metrics.csv", "metrics.md"]
    back = TB.read_chunk_rows(paths[0])
    assert back[0]["w_mpjpe_mm"] == 120.0 and back[0]["failed"] == "" and back[0]["chunk"] == "0-100"
    assert pd.read_csv(paths[1])["n_chunks"].tolist() == [1]


def _png(path):
    im = Image.open(path)
    a = np.asarray(im.convert("RGB"))
    return im.size, a


def test_plots_are_written_and_not_blank(evaluation, tmp_path):
    ev, _ = evaluation
    size, a = _png(plot_trajectories([ev], tmp_path / "traj.png"))
    assert size == (1200, 600) and a.std() > 5
    table = TB.aggregate(ev.rows)
    size, a = _png(plot_metric_bars(table, tmp_path / "bars.png"))
    assert size == (1200, 400) and a.std() > 5
    size, a = _png(plot_alpha_histogram(ev.rows, tmp_path / "alpha.png"))
    assert size == (600, 400) and a.std() > 5
    assert not list(tmp_path.glob(".*"))  # no temporary files left


def test_report_writes_tables_and_plots(evaluation, tmp_path):
    ev, _ = evaluation
    paths = write_report([ev], tmp_path)["synthetic"]
    names = {p.relative_to(tmp_path / "synthetic").as_posix() for p in paths}
    assert names == {"metrics_chunks.csv", "metrics.csv", "metrics.md", "plots/metrics.png", "plots/alpha_error.png", "plots/trajectories/walk.png"}
    md = (tmp_path / "synthetic" / "metrics.md").read_text()
    assert "stage 3 (full system) | 0.0 | 0.0 | 0.00 | 0.0 |" in md


def test_ground_basis_is_right_handed_seen_from_above():
    e = ground_basis((0, -1, 0))
    np.testing.assert_allclose(e, [[1, 0, 0], [0, 0, 1]], atol=1e-12)
    for up in ((0, 0, 1), (1, 0, 0), (0.3, -1, 0.2)):
        e = ground_basis(up)
        np.testing.assert_allclose(np.cross(e[0], e[1]), np.asarray(up) / np.linalg.norm(up), atol=1e-12)


# ---- exports ----------------------------------------------------------------------------


def _world_results(B=2, Tn=5, **kw):
    args = dict(
        trans=RNG.normal(size=(B, Tn, 3)),
        root_orient=RNG.normal(size=(B, Tn, 3)),
        pose_body=RNG.normal(size=(B, Tn, 21, 3)) * 0.1,
        shape=RNG.normal(size=(B, 6)),
        cam_R=Rotation.random(Tn, random_state=0).as_matrix(),
        cam_t=RNG.normal(size=(Tn, 3)),
        intrins=np.tile(K, (Tn, 1)),
        track_mask=np.ones((B, Tn), bool),
        joints=RNG.normal(size=(B, Tn, 22, 3)),
        track_ids=["001", "004"][:B],
        frame_names=[f"{i:06d}.jpg" for i in range(Tn)],
        fps=30.0,
        phase="stage3",
        body_model="anny",
        world_scale=1.7,
        floor_plane=E.floor_plane_vector([0, -1, 0], -0.5),
    )
    args.update(kw)
    return args


def test_world_results_round_trip_with_official_keys_and_shapes(tmp_path):
    args = _world_results()
    res = E.make_world_results(**args)
    path = E.write_world_results(tmp_path / "stage3_world_results.npz", res)
    with np.load(path) as z:  # what an official tool sees: plain arrays, no pickles
        assert set(E.OFFICIAL_KEYS) - {"betas"} <= set(z.files)  # betas: SMPL-family body models only
        assert z["pose_body"].shape == (2, 5, 63) and z["cam_R"].shape == (2, 5, 3, 3) and z["cam_t"].shape == (2, 5, 3)
        assert z["intrins"].shape == (4,) and z["world_scale"].shape == (1, 1) and z["floor_plane"].shape == (1, 3)
        assert z["phenotype"].shape == (2, 6) and "betas" not in z.files  # anny: phenotypes, not SMPL betas
        assert z["track_mask"].dtype == bool and z["trans"].dtype == np.float32
        np.testing.assert_allclose(z["floor_plane"], [[0, 0.5, 0]])  # the official init value: the plane y = 0.5
        np.testing.assert_allclose(z["cam_R"][1], args["cam_R"], atol=1e-6)
    back = E.read_world_results(path)
    np.testing.assert_allclose(back.joints, args["joints"], atol=1e-6)
    np.testing.assert_allclose(back.pose_body.reshape(2, 5, 21, 3), args["pose_body"], atol=1e-6)
    assert back.track_ids.tolist() == ["001", "004"] and str(back.phase) == "stage3" and float(back.fps) == 30.0
    assert float(back.world_scale[0, 0]) == pytest.approx(1.7)


def test_world_results_validation(tmp_path):
    nofloor = E.make_world_results(**_world_results(floor_plane=None))
    assert np.isnan(nofloor.floor_plane).all()
    j = RNG.normal(size=(2, 5, 22, 3))
    j[1, 3] = np.nan
    mask = np.ones((2, 5), bool)
    with pytest.raises(InputError, match=r"joints: non-finite value inside the track mask \(track 1, frame 3\)"):
        E.make_world_results(**_world_results(joints=j, track_mask=mask))
    mask[1, 3] = False
    res = E.make_world_results(**_world_results(joints=j, track_mask=mask))
    assert (res.joints[1, 3] == 0).all()
    with pytest.raises(ArtifactError, match="cam_R is not a rotation"):
        E.make_world_results(**_world_results(cam_R=np.ones((5, 3, 3))))
    with pytest.raises(ArtifactError, match="joints"):
        E.make_world_results(**_world_results(joints=np.zeros((2, 5, 14, 3))))
    path = tmp_path / "bad.npz"
    d = E.make_world_results(**_world_results()).as_dict()
    del d["cam_t"]
    np.savez(path, **d)
    with pytest.raises(ArtifactError, match=r"bad.npz: missing dataset 'cam_t'"):
        E.read_world_results(path)
    with pytest.raises(ArtifactError, match="not found"):
        E.read_world_results(tmp_path / "none.npz")
    d = E.make_world_results(**_world_results()).as_dict()
    d["betas"] = d.pop("phenotype")
    np.savez(path, **d)
    with pytest.raises(ArtifactError, match="'anny' has its shape as 'phenotype'"):
        E.read_world_results(path)


def test_world_results_shape_key_follows_the_body_model(tmp_path):
    smplh = E.make_world_results(**_world_results(shape=RNG.normal(size=(2, 16)), body_model="smplh"))
    assert smplh.betas.shape == (2, 16) and smplh.phenotype is None and "phenotype" not in smplh.as_dict()
    back = E.read_world_results(E.write_world_results(tmp_path / "w.npz", smplh))
    np.testing.assert_array_equal(back.shape, smplh.betas)


def test_every_world_results_key_is_documented():
    from conftest import REPO

    doc = (REPO / "docs" / "outputs.md").read_text()
    assert E.world_results_markdown() in doc  # the table in the docs is the generated one


# ---- overlay video ----------------------------------------------------------------------


def _video_inputs(Tn=6):
    joints = np.zeros((1, Tn, 22, 3))
    joints[0, :, :, 1] = np.linspace(-0.5, 0.5, 22)  # a vertical line of joints 2 m ahead
    joints[0, :, :, 2] = 2.0
    R = np.repeat(np.eye(3)[None], Tn, 0)
    t = np.zeros((Tn, 3))
    t[:, 0] = np.linspace(0, 0.1, Tn)  # the camera moves 10 cm left (world moves right in the image)
    intr = np.array([100.0, 100.0, 80.0, 60.0])
    frames = [np.zeros((120, 160, 3), np.uint8) for _ in range(Tn)]
    return frames, joints, np.ones((1, Tn), bool), R, t, intr


def test_projected_skeleton_lands_where_expected():
    frames, joints, mask, R, t, intr = _video_inputs()
    uv, depth = V.project_joints(joints, R, t, intr)
    np.testing.assert_allclose(uv[0, 0, :, 0], 80.0)
    np.testing.assert_allclose(uv[0, 0, [0, -1], 1], [60 - 25, 60 + 25])
    np.testing.assert_allclose(uv[0, -1, :, 0], 80 + 100 * 0.1 / 2)
    r = V.OverlayRenderer(joints, mask, R, t, intr, 120, parents=tuple(range(-1, 21)))  # a chain: a vertical line
    canvas = r.frame(0, frames[0])
    assert canvas.shape == (120, 280, 3)
    np.testing.assert_array_equal(canvas[60, 80], V.track_color(0))  # on the line
    np.testing.assert_array_equal(canvas[60, 95], 0)  # beside it
    np.testing.assert_array_equal(canvas[20, 80], 0)  # above the head
    last = r.frame(len(frames) - 1, frames[-1])
    np.testing.assert_array_equal(last[60, 85], V.track_color(0))
    assert (canvas[:, 160:] != 0).any()  # the top-down panel


def test_overlay_video_has_the_right_frames_and_size(tmp_path):
    frames, joints, mask, R, t, intr = _video_inputs(Tn=12)
    path = V.render_overlay_video(tmp_path / "overlay.mp4", frames, joints, mask, R, t, intr, fps=30.0, track_ids=["001"])
    cap = cv2.VideoCapture(str(path))
    n, size = 0, None
    while True:
        ok, im = cap.read()
        if not ok:
            break
        n, size = n + 1, im.shape
    cap.release()
    assert n == 12 and size == (120, 280, 3)
    assert not list(tmp_path.glob(".*"))
    # H.264 (browsers and previews play it; OpenCV's mp4v they do not): the MP4 sample entry and ffmpeg agree
    assert b"avc1" in path.read_bytes()
    info = subprocess.run([ffmpeg_exe(), "-hide_banner", "-i", str(path)], capture_output=True, text=True, check=False).stderr  # no output: exits 1
    assert "Video: h264" in info and "yuv420p" in info and "280x120" in info, info
    # odd sides are padded by one black row / column (yuv420p needs even ones)
    odd = V.render_overlay_video(tmp_path / "odd.mp4", [f[:119, :159] for f in frames], joints, mask, R, t, intr, fps=30.0)
    info = subprocess.run([ffmpeg_exe(), "-hide_banner", "-i", str(odd)], capture_output=True, text=True, check=False).stderr
    assert "Video: h264" in info and "278x120" in info, info
    with pytest.raises(InputError, match="11 frames for 12"):
        V.render_overlay_video(tmp_path / "o2.mp4", frames[:-1], joints, mask, R, t, intr, fps=30.0)
    with pytest.raises(InputError, match="cannot read frame 0"):
        V.render_overlay_video(tmp_path / "o3.mp4", [tmp_path / "missing.jpg"] * 12, joints, mask, R, t, intr, fps=30.0)


def test_report_command(evaluation, tmp_path, capsys):
    from slahmr.cli import main

    ev, _ = evaluation
    p = ev.save(tmp_path / "work" / "evaluate.h5")
    assert main(["report", str(p), str(tmp_path / "results"), "--no-plots"]) == 0
    assert "synthetic: 3 files" in capsys.readouterr().out
    assert (tmp_path / "results" / "synthetic" / "metrics.md").is_file()
    assert main(["report", str(tmp_path / "missing.h5"), str(tmp_path / "r")]) == 1
    assert "missing.h5" in capsys.readouterr().err
