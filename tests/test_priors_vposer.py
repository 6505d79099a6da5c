"""VPoser v1.0: parity with the official code, the 6D layout, strict folder loading."""

from __future__ import annotations

import os

import numpy as np
import pytest
import torch

from conftest import REPO
from parity_weights import fill_module
from slahmr import InputError
from slahmr.geometry import rotvec_to_rotmat
from slahmr.priors.vposer import VPoserV1, load_vposer, read_vposer_settings, vposer_6d_to_rotmat

DATA = np.load(REPO / "tests" / "data" / "vposer_parity.npz")

# the settings file of the published vposer_v1_0 folder has this shape (Configer .ini)
INI = """[general]
verbosity : 0
fp_precision: 32
bm_path: None # Path to SMPLH body model path in npz form
[network]
num_neurons : 512
data_shape : [1, 21, 3]
latentD : 32
[training]
base_lr : 5e-3
"""


def close(a, b, atol=1e-5):
    np.testing.assert_allclose(np.asarray(a.detach(), np.float64), b, rtol=0, atol=atol)


@pytest.fixture(scope="module")
def vp64():
    return fill_module(VPoserV1().double()).eval()


def test_parity_encoder_and_decoder(vp64):
    with torch.no_grad():
        mean, std = vp64.encode(torch.tensor(DATA["pose"])[:, 0])
        R = vp64.decode_rotmat(torch.tensor(DATA["z"]))
        aa = vp64.decode(torch.tensor(DATA["z"]))
    close(mean, DATA["enc_mean"])
    close(std, DATA["enc_std"])
    close(R.reshape(-1, 1, 21, 9), DATA["dec_matrot"])
    close(aa[:, None], DATA["dec_aa"])
    # flat (N, 63) input is the same as (N, 21, 3)
    close(vp64.encode(torch.tensor(DATA["pose"]).reshape(-1, 63))[0], DATA["enc_mean"])


def test_six_d_layout_is_a_row_major_3x2_of_the_first_two_columns():
    R = rotvec_to_rotmat(torch.tensor([[0.3, -1.2, 2.0], [0.0, 0.1, 0.0]], dtype=torch.float64))
    x = R[..., :, :2].reshape(2, 6)  # [[r00, r01], [r10, r11], [r20, r21]] row-major
    torch.testing.assert_close(vposer_6d_to_rotmat(x), R)
    # unnormalised input: the first column's direction wins, the second is orthogonalised
    y = torch.tensor([[2.0, 1.0, 0.0, 1.0, 0.0, 0.0]], dtype=torch.float64)
    torch.testing.assert_close(vposer_6d_to_rotmat(y), torch.eye(3, dtype=torch.float64)[None])


def make_folder(root, state, snapshots=("TR00_E001.pt", "TR00_E096.pt")):
    folder = root / "vposer_v1_0"
    (folder / "snapshots").mkdir(parents=True)
    (folder / "TR00_004_00_WO_accad.ini").write_text(INI)
    for i, name in enumerate(snapshots):
        p = folder / "snapshots" / name
        torch.save(state if i == len(snapshots) - 1 else {k: torch.zeros_like(v) for k, v in state.items()}, p)
        os.utime(p, (1_600_000_000 + i, 1_600_000_000 + i))
    return folder


def test_load_folder_uses_the_newest_snapshot(tmp_path, vp64):
    state = fill_module(VPoserV1()).state_dict()
    folder = make_folder(tmp_path, state)
    assert read_vposer_settings(folder) == {"num_neurons": 512, "latent_dim": 32, "num_joints": 21}
    vp = load_vposer(folder)
    assert not vp.training and not any(p.requires_grad for p in vp.parameters())
    with torch.no_grad():
        close(vp.encode(torch.tensor(DATA["pose"], dtype=torch.float32)[:, 0])[0], DATA["enc_mean"], 1e-4)


def test_strict_folder_loading_errors(tmp_path):
    state = fill_module(VPoserV1()).state_dict()
    with pytest.raises(InputError, match="folder not found"):
        load_vposer(tmp_path / "nowhere")
    bad = dict(state)
    bad.pop("bodyprior_dec_out.bias")
    bad["bodyprior_extra.weight"] = torch.zeros(3)
    folder = make_folder(tmp_path / "a", bad, snapshots=("TR00_E096.pt",))
    with pytest.raises(InputError, match=r"TR00_E096.pt: not a VPoser v1.0 state dict \(missing keys: bodyprior_dec_out.bias; unexpected keys: bodyprior_extra.weight\)"):
        load_vposer(folder)
    folder = make_folder(tmp_path / "b", state)
    (folder / "TR00_004_00_WO_accad.ini").unlink()
    with pytest.raises(InputError, match=r"no VPoser settings \(\*\.ini\)"):
        load_vposer(folder)
    folder = make_folder(tmp_path / "c", state)
    (folder / "TR00_004_00_WO_accad.ini").write_text(INI.replace("latentD : 32", "latentD : 16"))
    with pytest.raises(InputError, match=r"shape mismatches: bodyprior_enc_mu.weight: file \(32, 512\) vs model \(16, 512\)"):
        load_vposer(folder)
    folder = make_folder(tmp_path / "d", state, snapshots=())
    with pytest.raises(InputError, match=r"no snapshots/\*\.pt"):
        load_vposer(folder)
