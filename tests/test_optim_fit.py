"""slahmr fit end to end on artifacts written to disk (test-only body model)."""

import numpy as np
import pytest
import torch

from optim_problem import make_problem, write_chunk_artifacts
from slahmr import InputError, artifacts
from slahmr.optim.fit import run_fit
from toy_body import IdentityPosePrior

PARAMS = {"dtype": "float64", "stage1": {"steps": 5}, "stage2": {"steps": 8, "weights": {"pose_prior": 0.001}}}


def test_fit_stages_1_and_2_write_valid_artifacts(tmp_path):
    chunk, truth, body = make_problem(B=2, T=30, sfm_scale=2.0, speed=0.0)
    paths = write_chunk_artifacts(tmp_path, chunk)
    models = (body, IdentityPosePrior(sigma=10.0))
    s1 = run_fit(1, *paths.values(), tmp_path / "stage1.h5", params=PARAMS, models=models)
    assert s1.dims == {"B": 2, "T": 30}
    assert s1["frame_index"].tolist() == list(range(5, 35))
    assert s1.attrs["stage"] == 1 and not s1.attrs["diverged"]
    assert len(s1["losses/total"]) == s1.attrs["steps"] + 1
    assert np.isfinite(s1["baseline/phalp_joints"]).all()
    assert float(s1["alpha"]) == 1.0
    s2 = run_fit(2, *paths.values(), tmp_path / "stage2.h5", init=tmp_path / "stage1.h5", params=PARAMS, models=models)
    a2 = float(s2["alpha"])
    assert a2 != 1.0 and s2.attrs["opt_scale"]
    np.testing.assert_allclose(s2["cam_t"], chunk.cam_t.numpy() * a2, rtol=1e-5)
    e_init = np.linalg.norm(s1["baseline/init_joints"] - truth["joints"].numpy(), axis=-1).mean()
    e2 = np.linalg.norm(s2["joints"] - truth["joints"].numpy(), axis=-1).mean()
    assert e2 < e_init
    assert s2.provenance["inputs"]["init"] == s1.content_digest
    # deterministic: the same inputs give the same numbers
    again = run_fit(2, *paths.values(), tmp_path / "again.h5", init=tmp_path / "stage1.h5", params=PARAMS, models=models)
    assert again.content_digest == s2.content_digest


def test_short_tracks_are_dropped_with_a_reason(tmp_path):
    chunk, _, body = make_problem(B=2, T=30)
    paths = write_chunk_artifacts(tmp_path, chunk, drop_track=1)
    s1 = run_fit(1, *paths.values(), tmp_path / "stage1.h5", params=PARAMS, models=(body, IdentityPosePrior()))
    assert s1["track_ids"].tolist() == ["000"]
    assert "001" in s1.attrs["dropped_tracks"]


def test_no_usable_track_is_a_clear_error(tmp_path):
    chunk, _, body = make_problem(B=1, T=15)  # 15 detected frames <= 20
    paths = write_chunk_artifacts(tmp_path, chunk)
    with pytest.raises(InputError, match="no track has more than 20 detected frames"):
        run_fit(1, *paths.values(), tmp_path / "stage1.h5", params=PARAMS, models=(body, IdentityPosePrior()))
    assert not (tmp_path / "stage1.h5").exists()


def test_fit_stage3_writes_a_valid_artifact(tmp_path):
    from stage3_models import tiny_init_gmm, tiny_motion

    n = torch.get_num_threads()
    chunk, truth, body = make_problem(B=2, T=24, sfm_scale=2.0)
    paths = write_chunk_artifacts(tmp_path, chunk)
    prior = IdentityPosePrior(sigma=10.0)
    params = {**PARAMS, "threads": 1, "stage3": {"max_steps": 3, "max_iter": 3, "fallback": {"data_ratio": 1e6, "loss": False}}}
    try:
        run_fit(1, *paths.values(), tmp_path / "stage1.h5", params=params, models=(body, prior))
        run_fit(2, *paths.values(), tmp_path / "stage2.h5", init=tmp_path / "stage1.h5", params=params, models=(body, prior))
        with pytest.raises(InputError, match="needs --init stage2.h5"):
            run_fit(3, *paths.values(), tmp_path / "stage3.h5", params=params, models=(body, prior, tiny_motion(), tiny_init_gmm()))
        s3 = run_fit(3, *paths.values(), tmp_path / "stage3.h5", init=tmp_path / "stage2.h5", params=params,
                     models=(body, prior, tiny_motion(), tiny_init_gmm()))
    finally:
        torch.set_num_threads(n)
    s2 = artifacts.read(tmp_path / "stage2.h5", "stage2")
    assert s3.attrs["stage"] == 3 and s3.dims["B"] == 2 and s3.dims["T"] == 24 and not s3.attrs["fallback"]
    assert s3.attrs["fallbacks"] == 0 and s3.attrs["mode"] == "full" and s3.attrs["steps"] == 3
    for k in ("trans", "root_orient", "pose_body", "joints", "shape", "cam_R", "intrins"):  # the stage-2 layout
        assert s3[k].shape == s2[k].shape
    assert s3["contacts"].shape == (2, 24, 22) and s3["track_mask"].all()
    assert s3["floor_planes"].shape == (1, 3) and s3["floor_index"].tolist() == [0, 0]
    assert len(s3["horizon"]) == len(s3["losses/total"]) == 4
    assert s3.attrs["loss"] > 0 and s3.attrs["stage2_loss"] > 0  # the default formulation represents stage 2
    np.testing.assert_allclose(s3["cam_t"], chunk.cam_t.numpy() * float(s3["alpha"]), rtol=1e-5)
    assert s3.provenance["inputs"]["init"] == s2.content_digest


def test_cli_fit_stage3_loads_the_configured_priors(tmp_path, capsys):
    """`slahmr fit --stage 3` with prior files given by path (anny body, tiny random priors)."""
    import json

    from slahmr.cli import main
    from slahmr.priors.gmm import save_gmm
    from slahmr.priors.humor import save_humor
    from slahmr.priors.pose import fit_pose_gmm
    from stage3_models import tiny_init_gmm, tiny_motion

    chunk, _, _ = make_problem(B=1, T=22, sfm_scale=2.0)
    paths = write_chunk_artifacts(tmp_path, chunk)
    meta = {"skeleton": "anny", "body_backends": ["anny"], "fps": 30}
    save_humor(tmp_path / "motion.pt", tiny_motion(width=64).float(), meta)
    save_gmm(tmp_path / "init.npz", tiny_init_gmm(), meta)
    poses = 0.2 * np.random.default_rng(0).normal(size=(300, 21, 3))
    fit_pose_gmm(poses, n_components=2, seed=0).save(tmp_path / "pose.npz", meta)
    priors = json.dumps({"motion": str(tmp_path / "motion.pt"), "init_gmm": str(tmp_path / "init.npz"), "pose": str(tmp_path / "pose.npz")})
    params = json.dumps({"stage1": {"steps": 2}, "stage2": {"steps": 2}, "stage3": {"max_steps": 2, "max_iter": 2}})
    inputs = [str(paths[k]) for k in ("frames", "tracks", "keypoints", "cameras")]
    common = ["--priors", priors, "--params", params, "--threads", "1"]
    n = torch.get_num_threads()
    try:
        assert main(["fit", *inputs, str(tmp_path / "stage1.h5"), "--stage", "1", *common]) == 0
        assert main(["fit", *inputs, str(tmp_path / "stage2.h5"), "--stage", "2", "--init", str(tmp_path / "stage1.h5"), *common]) == 0
        assert main(["fit", *inputs, str(tmp_path / "stage3.h5"), "--stage", "3", "--init", str(tmp_path / "stage2.h5"), *common]) == 0
    finally:
        torch.set_num_threads(n)
    out = capsys.readouterr().out
    assert "stage 3, 1 tracks x 22 frames" in out and "floor(s)" in out
    s3 = artifacts.read(tmp_path / "stage3.h5", "stage3")
    assert s3.attrs["body_backend"] == "anny" and "motion.pt" in s3.attrs["motion_prior"] and "width 64" in s3.attrs["motion_prior"]
