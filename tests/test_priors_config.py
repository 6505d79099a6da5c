"""The ``priors:`` config section: defaults, missing paths, and the official-prior/body-backend rule."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from parity_weights import make_gmm
from slahmr import ConfigError, InputError
from slahmr.config import validate_config
from slahmr.priors.humor import HumorModel, save_humor
from slahmr.priors.resolve import check_prior_body, check_priors, load_motion_prior, load_pose_prior, prior_backends


@pytest.fixture
def files(tmp_path):
    official = tmp_path / "best_model.pth"
    torch.save({"model": {}, "epoch": 1}, official)  # only the format matters for the rule
    ours = save_humor(tmp_path / "ours.pt", HumorModel(width=32, depth=1, decoder_depth=1), {"body_backends": ["anny"]})
    gmm = tmp_path / "prior_gmm.npz"
    w, m, c = make_gmm(2, 138, seed=0)
    np.savez(gmm, weights=w, means=m, covariances=c)
    vposer = tmp_path / "vposer_v1_0"
    vposer.mkdir()
    return {"official": str(official), "ours": str(ours), "gmm": str(gmm), "vposer": str(vposer)}


def test_defaults():
    cfg = validate_config({})
    assert cfg["priors"] == {"motion": "open", "init_gmm": "open", "pose": "gmm"}


@pytest.mark.parametrize(
    "priors,msg",
    [
        ({"motion": "/no/such/best_model.pth"}, r"priors\.motion: /no/such/best_model\.pth does not exist"),
        ({"pose": "/no/vposer_v1_0"}, r"priors\.pose: /no/vposer_v1_0 does not exist"),
        ({"motion": "gmm"}, r"priors\.motion: 'gmm' is not a choice here"),
        ({"pose": "open"}, r"priors\.pose: 'open' is not a choice here"),
        ({"bogus": "x"}, "unknown key 'bogus'"),
        ({"motion": ""}, "priors.motion"),
    ],
)
def test_invalid_settings(priors, msg):
    with pytest.raises(ConfigError, match=msg):
        validate_config({"priors": priors})


def test_official_files_are_refused_with_anny(files):
    with pytest.raises(ConfigError, match=r"priors\.motion: the official HuMoR checkpoint .*best_model\.pth \(SMPL-H joints\) is valid only with body\.backend in \['smplh', 'smpl'\], not 'anny'"):
        check_prior_body({"motion": files["official"]}, "anny")
    with pytest.raises(ConfigError, match=r"priors\.init_gmm: the official HuMoR initial-state GMM"):
        check_prior_body({"init_gmm": files["gmm"]}, "anny")
    check_prior_body({"motion": files["official"], "init_gmm": files["gmm"]}, "smplh")
    check_prior_body({"motion": files["official"], "init_gmm": files["gmm"]}, "smpl")
    # the shipped open initial-state GMM (the default) is trained for anny: refused with SMPL
    with pytest.raises(ConfigError, match=r"priors\.init_gmm: the open init_gmm prior .* not 'smpl'"):
        check_prior_body({"motion": files["official"]}, "smpl")
    # validate_config never opens a checkpoint (a dry run unpickles nothing, issue 21); the fit steps
    # apply the rule when they load the priors (check_priors reads it); without a body section: anny
    validate_config({"priors": {"motion": files["official"]}})
    with pytest.raises(ConfigError, match="not 'anny'"):
        check_priors(validate_config({"priors": {"motion": files["official"]}})["priors"], "anny")
    with pytest.raises(ConfigError, match=r"priors\.init_gmm: the official HuMoR initial-state GMM"):
        validate_config({"priors": {"init_gmm": files["gmm"]}})  # an .npz without pickles is still checked


def test_own_checkpoints_follow_their_record(files):
    assert prior_backends("motion", files["ours"])[0] == ("anny",)
    check_prior_body({"motion": files["ours"]}, "anny")
    with pytest.raises(ConfigError, match=r"valid only with body\.backend in \['anny'\], not 'smplh'"):
        check_prior_body({"motion": files["ours"]}, "smplh")
    with pytest.raises(ConfigError, match="body.backend: 'smplx' is not one of"):
        check_prior_body({}, "smplx")


def test_paths_that_exist_pass(files):
    check_priors({"motion": files["ours"], "init_gmm": "open", "pose": files["vposer"]}, "anny")
    with pytest.raises(ConfigError, match="neither a vposer_v1_0 folder nor a pose-GMM .npz"):
        check_priors({"pose": files["official"]}, "anny")


def test_loading_by_setting(files, tmp_path):
    model, info = load_motion_prior(files["ours"])
    assert model.width == 32 and info["meta"]["body_backends"] == ["anny"]
    with pytest.raises(InputError, match=r"priors\.pose file not found"):
        load_pose_prior(str(tmp_path / "none.npz"))


def test_open_priors_not_shipped_yet_say_so(monkeypatch):
    from slahmr.priors import resolve

    monkeypatch.setitem(resolve.OPEN_FILES, "motion", "no_such_prior.pt")
    with pytest.raises(InputError, match=r"the open motion prior is not in this installation .*slahmr train-prior"):
        load_motion_prior("open")
    assert prior_backends("motion", "open")[0] == ("anny", "smplh", "smpl")
