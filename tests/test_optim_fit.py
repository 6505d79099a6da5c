"""slahmr fit end to end on artifacts written to disk (test-only body model)."""

import numpy as np
import pytest

from slahmr import InputError
from slahmr.optim.fit import run_fit
from optim_problem import make_problem, write_chunk_artifacts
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
