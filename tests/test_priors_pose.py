"""The pose-prior interface: VPoser and the open GMM behave the same way for the optimiser."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from parity_weights import fill_module
from slahmr import InputError
from slahmr.priors.gmm import GaussianMixture
from slahmr.priors.pose import GMMPosePrior, VPoserPrior, fit_pose_gmm, load_pose_gmm
from slahmr.priors.vposer import VPoserV1


def synthetic_poses(n, seed=0):
    """Two pose clusters (e.g. standing and sitting) with correlated joints, (n, 21, 3)."""
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(63, 8)) * 0.08
    centres = np.stack([np.zeros(63), rng.normal(size=63) * 0.4])
    k = rng.integers(0, 2, n)
    x = centres[k] + rng.normal(size=(n, 8)) @ A.T + 0.02 * rng.normal(size=(n, 63))
    return x.reshape(n, 21, 3), centres


@pytest.fixture(scope="module")
def gmm_prior():
    poses, _ = synthetic_poses(3000)
    return fit_pose_gmm(poses, n_components=2, seed=0, meta={"licence": "CC0", "source": "synthetic"})


def test_gmm_energy_prefers_the_training_modes(gmm_prior):
    _, centres = synthetic_poses(1)
    c = torch.tensor(centres).reshape(2, 21, 3)
    far = c[0] + 0.3
    e = gmm_prior.pose_energy(torch.stack([c[0], c[1], far]))
    assert e.shape == (3,) and e[0] < e[2] and e[1] < e[2]
    # the energy is -2 log p + const: differences are twice the log-density ratio
    lp = gmm_prior.raw.log_prob(torch.stack([c[0], far]).reshape(2, 63))
    assert (e[2] - e[0]).item() == pytest.approx(-2 * (lp[1] - lp[0]).item(), rel=1e-9)


def test_gmm_whitening_roundtrip(gmm_prior):
    poses, _ = synthetic_poses(50, seed=1)
    p = torch.tensor(poses, dtype=torch.float32)
    u = gmm_prior.encode(p)
    assert u.shape == (50, 63) and u.dtype == torch.float32
    torch.testing.assert_close(gmm_prior.decode(u), p, atol=1e-5, rtol=0)
    # whitened training poses have unit covariance, less the regularisation added before whitening
    w = gmm_prior.encode(torch.tensor(synthetic_poses(3000)[0])).numpy()
    Linv = gmm_prior.whiten_inv.numpy()
    np.testing.assert_allclose(np.cov(w, rowvar=False) + 1e-4 * Linv @ Linv.T, np.eye(63), atol=1e-8)


def test_single_gaussian_energy_is_the_squared_whitened_norm():
    rng = np.random.default_rng(2)
    A = rng.normal(size=(63, 63)) * 0.1
    C = A @ A.T + 0.01 * np.eye(63)
    m = rng.normal(size=63) * 0.1
    prior = GMMPosePrior(GaussianMixture([1.0], m[None], C[None]), m, np.linalg.cholesky(C))
    u = torch.randn(7, 63, dtype=torch.float64)
    torch.testing.assert_close(prior.energy(u), (u * u).sum(-1))


def test_same_interface_for_vposer_and_gmm(gmm_prior):
    """A tiny stage-2-like fit: data term on the decoded pose + weight x energy, same code for both."""
    vposer = VPoserPrior(fill_module(VPoserV1()).eval())
    assert not vposer.train().vposer.bodyprior_enc_bn1.training  # stays in eval mode
    target, _ = synthetic_poses(4, seed=3)
    target = torch.tensor(target, dtype=torch.float32)
    for prior, dim in ((vposer, 32), (gmm_prior, 63)):
        var = prior.encode(target).detach().clone().requires_grad_(True)
        assert var.shape == (4, dim)
        assert prior.decode(var).shape == (4, 21, 3) and prior.energy(var).shape == (4,)
        opt = torch.optim.Adam([var], lr=0.05)

        def loss(prior=prior, var=var):
            return ((prior.decode(var) - target) ** 2).sum() + 0.04 * prior.energy(var).sum()

        first = loss().item()
        for _ in range(20):
            opt.zero_grad()
            ell = loss()
            ell.backward()
            opt.step()
        assert torch.isfinite(var.grad).all() and loss().item() < first
        assert prior.pose_energy(target).shape == (4,)
    z = torch.randn(3, 32)
    torch.testing.assert_close(vposer.energy(z), (z * z).sum(-1))
    # a float32 copy of the GMM prior still evaluates its density in float64
    g32 = GMMPosePrior(GaussianMixture(**gmm_prior.raw.arrays()), gmm_prior.whiten_mean, gmm_prior.whiten_chol).to(torch.float32)
    u = torch.randn(2, 63)
    torch.testing.assert_close(g32.energy(u), gmm_prior.energy(u), rtol=1e-5, atol=1e-4)


def test_pose_gmm_save_load(tmp_path, gmm_prior):
    path = gmm_prior.save(tmp_path / "pose_gmm.npz", {"body_backends": ["anny"]})
    back = load_pose_gmm(path)
    assert back.meta["licence"] == "CC0" and back.meta["format"] == "slahmr-pose-gmm" and back.meta["n_samples"] == 3000
    u = torch.randn(5, 63, dtype=torch.float64)
    torch.testing.assert_close(back.energy(u), gmm_prior.energy(u))
    np.savez(tmp_path / "plain.npz", **gmm_prior.raw.arrays())
    with pytest.raises(InputError, match="not a pose GMM written by slahmr"):
        load_pose_gmm(tmp_path / "plain.npz")


def test_fit_input_checks():
    with pytest.raises(ValueError, match=r"\(N, 21, 3\)"):
        fit_pose_gmm(np.zeros((10, 22, 3)))
