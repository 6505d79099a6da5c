"""slahmr evaluate / export on stage artifacts of a synthetic problem (test-only body model)."""

import cv2
import numpy as np
import pytest

from optim_problem import make_problem, write_chunk_artifacts
from slahmr import InputError, artifacts
from slahmr.datasets.ground_truth import GroundTruth, write_gt_npz
from slahmr.evaluation.evaluate import ChunkEvaluation
from slahmr.evaluation.export import read_world_results
from slahmr.evaluation.export_cli import export_chunk, world_to_zup
from slahmr.evaluation.report import write_report
from slahmr.evaluation.run import evaluate_files
from slahmr.body.skeleton import SMPL_JOINTS
from slahmr.mocap.bvh import read_bvh
from slahmr.optim.fit import run_fit
from toy_body import IdentityPosePrior

PARAMS = {"dtype": "float64", "stage1": {"steps": 5}, "stage2": {"steps": 10, "weights": {"pose_prior": 0.001}}}


@pytest.fixture(scope="module")
def fitted(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("eval")
    chunk, truth, body = make_problem(B=2, T=30, sfm_scale=2.0, speed=0.0)
    root = tmp / "dataset"
    seq = root / "seqA"
    (seq / "frames").mkdir(parents=True)
    N = chunk.T + 5
    for i in range(N):
        cv2.imwrite(str(seq / "frames" / f"{i:06d}.jpg"), np.full((480, 640, 3), 30, np.uint8))
    work = tmp / "work"
    work.mkdir()
    paths = write_chunk_artifacts(work, chunk, frame_dir=str(seq / "frames"))
    fi = np.arange(5, 5 + chunk.T)
    P = chunk.B
    valid = np.zeros((P, N), bool)
    valid[:, fi] = True
    joints = np.zeros((P, N, 22, 3))
    joints[:, fi] = truth["joints"].numpy()
    kp = np.zeros((P, N, 17, 3))
    kp[:, fi] = chunk.keypoints.numpy()
    write_gt_npz(seq / "gt.npz", GroundTruth(frame_index=np.arange(N), valid=valid, joints_world=joints, keypoints2d=kp, fps=30.0))
    models = (body, IdentityPosePrior(sigma=10.0))
    run_fit(1, *paths.values(), work / "stage1.h5", params=PARAMS, models=models)
    run_fit(2, *paths.values(), work / "stage2.h5", init=work / "stage1.h5", params=PARAMS, models=models)
    spec = {"name": "toy", "type": "generic", "root": str(root)}
    return {"tmp": tmp, "work": work, "paths": paths, "spec": spec, "body": body}


def test_evaluate_every_phase(fitted):
    w = fitted["work"]
    ev = evaluate_files(
        dataset_spec=fitted["spec"], seq="seqA", chunk="5-35", frames=fitted["paths"]["frames"], keypoints=fitted["paths"]["keypoints"],
        stages={"stage1": w / "stage1.h5", "stage2": w / "stage2.h5"}, out=w / "evaluate.h5",
    )
    rows = {r["phase"]: r for r in ev.rows}
    assert list(rows) == ["PHALP+", "PHALP+ w/ SfM", "stage 1", "stage 2 (w/o last stage)"]
    for r in rows.values():
        assert r["protocol"] == "smpl22-eval14" and np.isfinite(r["wa_mpjpe_mm"])
    # the fits improve on the tracker placed with the cameras at alpha = 1 (true scale 2.0)
    assert rows["stage 2 (w/o last stage)"]["w_mpjpe_mm"] < rows["PHALP+ w/ SfM"]["w_mpjpe_mm"]
    assert rows["stage 2 (w/o last stage)"]["wa_mpjpe_mm"] < rows["PHALP+ w/ SfM"]["wa_mpjpe_mm"]
    again = ChunkEvaluation.load(w / "evaluate.h5")
    assert [r["phase"] for r in again.rows] == list(rows)
    written = write_report([again], fitted["tmp"] / "results")
    md = (fitted["tmp"] / "results" / "toy" / "metrics.md").read_text()
    assert "stage 2 (w/o last stage)" in md and "smpl22-eval14" in md
    assert any(str(p).endswith("metrics.csv") for p in written["toy"])


def test_evaluate_without_ground_truth_is_a_clear_error(fitted, tmp_path):
    (tmp_path / "noGT" / "frames").mkdir(parents=True)
    cv2.imwrite(str(tmp_path / "noGT" / "frames" / "000000.jpg"), np.zeros((4, 4, 3), np.uint8))
    w = fitted["work"]
    with pytest.raises(InputError, match="no ground truth"):
        evaluate_files(
            dataset_spec={"name": "x", "type": "generic", "root": str(tmp_path)}, seq="noGT", chunk="all",
            frames=fitted["paths"]["frames"], keypoints=fitted["paths"]["keypoints"], stages={"stage1": w / "stage1.h5"},
            out=tmp_path / "evaluate.h5",
        )


def test_export_world_results_bvh_and_video(fitted):
    w = fitted["work"]
    out = fitted["tmp"] / "results" / "toy" / "seqA" / "5-35"
    paths = export_chunk({"stage1": w / "stage1.h5", "stage2": w / "stage2.h5"}, fitted["paths"]["frames"], out, body=fitted["body"])
    names = sorted(p.name for p in paths)
    assert names == sorted(["world_results_init.npz", "world_results_stage1.npz", "world_results_stage2.npz", "000.bvh", "001.bvh", "overlay.mp4"])
    res = read_world_results(out / "world_results_stage2.npz")
    assert res.joints.shape == (2, 30, 22, 3) and float(res.world_scale[0, 0]) != 1.0
    assert res.frame_names[0] == "000005.jpg"
    cap = cv2.VideoCapture(str(out / "overlay.mp4"))
    assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == 30
    motion = read_bvh(out / "bvh" / "000.bvh")
    assert motion.frame_time == pytest.approx(1 / 30)
    # round trip: the BVH re-imported by our reader gives the exported joints (z-up world) within 1 mm
    s2 = artifacts.read(fitted["work"] / "stage2.h5", "stage2")
    idx = np.flatnonzero(np.asarray(s2["vis"])[0] >= 0)
    R, t = world_to_zup(np.array([0.0, -1.0, 0.0]), None)  # stage 2 has no floor: the camera world's -y is up
    expected = res.joints[0, idx].astype(np.float64) @ R.T + t
    _, positions = motion.world()  # joints in the file's (depth-first) order
    positions = positions[:, [motion.skeleton.index(n) for n in SMPL_JOINTS]]
    assert motion.num_frames == len(idx) and positions.shape == (len(idx), 22, 3)
    err = np.abs(positions - expected).max(axis=(0, 2))
    assert err.max() < 1e-3, err.round(4)
