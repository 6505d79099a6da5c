"""Gaussian mixtures: official-format loading, parity of the log-density, EM on a known mixture."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from conftest import REPO
from parity_weights import make_gmm
from slahmr import InputError
from slahmr.priors.gmm import GaussianMixture, fit_gmm, load_gmm, load_init_gmm, save_gmm
from slahmr.priors.state import INIT_STATE_DIM, MotionState, init_state_features

DATA = np.load(REPO / "tests" / "data" / "humor_parity.npz")


def write_official(path, w, m, c):
    np.savez(path, weights=w, means=m, covariances=c)  # the keys and dtypes of prior_gmm.npz
    return path


def test_init_gmm_parity_with_the_official_distribution(tmp_path):
    path = write_official(tmp_path / "prior_gmm.npz", *make_gmm(12, 138, seed=0))
    gmm, meta = load_init_gmm(path)
    assert meta == {} and gmm.n_components == 12 and gmm.dim == INIT_STATE_DIM
    x = torch.tensor(DATA["gmm_x"])
    lp = gmm.log_prob(x)
    assert lp.dtype == torch.float64
    np.testing.assert_allclose(lp.numpy(), DATA["gmm_log_prob"], rtol=1e-10, atol=1e-8)
    # float32 inputs are evaluated in float64 too
    np.testing.assert_allclose(gmm.neg_log_prob(x.float()).numpy(), -DATA["gmm_log_prob"], rtol=1e-5)


def test_neg_log_prob_is_batched_and_differentiable():
    w, m, c = make_gmm(3, 5, seed=1)
    gmm = GaussianMixture(w, m, c)
    x = torch.randn(4, 2, 5, dtype=torch.float64, requires_grad=True)
    nll = gmm.neg_log_prob(x)
    assert nll.shape == (4, 2)
    nll.sum().backward()
    # gradient against the closed form: sum_k r_k Sigma_k^{-1} (x - mu_k)
    r = torch.softmax(gmm.component_log_prob(x), -1).detach()
    prec = torch.linalg.inv(torch.tensor(c))
    g = torch.einsum("abk,kde,abke->abd", r, prec, x.detach()[..., None, :] - torch.tensor(m))
    torch.testing.assert_close(x.grad, g)


def test_init_state_features_order():
    B = 2
    s = MotionState(
        trans=torch.zeros(B, 3),
        trans_vel=torch.full((B, 3), 2.0),
        root_orient=torch.eye(3).expand(B, 3, 3),
        root_orient_vel=torch.full((B, 3), 3.0),
        pose_body=torch.eye(3).expand(B, 21, 3, 3),
        joints=torch.arange(66.0).reshape(1, 22, 3).expand(B, 22, 3),
        joints_vel=torch.ones(B, 22, 3),
    )
    f = init_state_features(s)
    assert f.shape == (B, 138)
    assert torch.equal(f[0, :66], torch.arange(66.0)) and (f[:, 66:132] == 1).all()
    assert (f[:, 132:135] == 2).all() and (f[:, 135:] == 3).all()


def test_loading_errors(tmp_path):
    w, m, c = make_gmm(2, 138, seed=2)
    with pytest.raises(InputError, match="not found"):
        load_init_gmm(tmp_path / "none.npz")
    np.savez(tmp_path / "nokey.npz", weights=w, means=m)
    with pytest.raises(InputError, match=r"missing arrays \['covariances'\]"):
        load_init_gmm(tmp_path / "nokey.npz")
    write_official(tmp_path / "dim.npz", *make_gmm(2, 10, seed=2))
    with pytest.raises(InputError, match="over 138 dimensions"):
        load_init_gmm(tmp_path / "dim.npz")
    c_bad = c.copy()
    c_bad[1] = -np.eye(138)
    write_official(tmp_path / "npd.npz", w, m, c_bad)
    with pytest.raises(InputError, match=r"components \[1\] are not positive definite"):
        load_init_gmm(tmp_path / "npd.npz")


def known_mixture(n, seed):
    rng = np.random.default_rng(seed)
    w = np.array([0.5, 0.3, 0.2])
    means = np.array([[0.0, 0.0, 0.0], [6.0, 0.0, 1.0], [0.0, -6.0, 3.0]])
    A = rng.normal(size=(3, 3, 3)) * 0.5
    covs = A @ A.transpose(0, 2, 1) + 0.2 * np.eye(3)
    k = rng.choice(3, size=n, p=w)
    X = np.stack([rng.multivariate_normal(means[i], covs[i]) for i in k])
    return X, w, means, covs


def test_fit_recovers_a_known_mixture():
    X, w, means, covs = known_mixture(4000, seed=3)
    gmm, info = fit_gmm(X, 3, seed=0)
    assert info["converged"]
    order = [int(np.argmin(((gmm.means.numpy() - mu) ** 2).sum(1))) for mu in means]
    assert sorted(order) == [0, 1, 2]
    np.testing.assert_allclose(gmm.weights.numpy()[order], w, atol=0.03)
    np.testing.assert_allclose(gmm.means.numpy()[order], means, atol=0.1)
    np.testing.assert_allclose(gmm.covariances.numpy()[order], covs, atol=0.1, rtol=0.1)  # sampling error ~ sqrt(2/n)
    # the fitted likelihood is as good as the true one (it is the maximiser on this sample)
    true_ll = GaussianMixture(w, means, covs).log_prob(torch.tensor(X)).mean().item()
    assert info["mean_log_likelihood"] >= true_ll - 1e-3


def test_fit_is_seeded_and_saves(tmp_path):
    X, *_ = known_mixture(600, seed=4)
    a, _ = fit_gmm(X, 3, seed=7)
    b, _ = fit_gmm(X, 3, seed=7)
    assert all(np.array_equal(x, y) for x, y in zip(a.arrays().values(), b.arrays().values()))
    path = save_gmm(tmp_path / "g.npz", a, {"licence": "CC0", "source": "synthetic"})
    back, extra, meta = load_gmm(path)
    assert meta == {"licence": "CC0", "source": "synthetic"} and extra == {}
    torch.testing.assert_close(back.log_prob(torch.tensor(X)), a.log_prob(torch.tensor(X)))
    with pytest.raises(ValueError, match="N >= 3"):
        fit_gmm(X[:2], 3)


def test_log_prob_is_the_logsumexp_of_the_components_with_an_exact_gradient():
    """log_prob is one fused operation with its own backward: values and gradients checked."""
    g = torch.Generator().manual_seed(3)
    K, D = 3, 5
    A = torch.randn(K, D, D, generator=g, dtype=torch.float64)
    gmm = GaussianMixture(torch.tensor([0.2, 0.3, 0.5]), torch.randn(K, D, generator=g, dtype=torch.float64), A @ A.transpose(1, 2) + 0.5 * torch.eye(D))
    x = torch.randn(2, 4, D, generator=g, dtype=torch.float64, requires_grad=True)
    torch.testing.assert_close(gmm.log_prob(x), torch.logsumexp(gmm.component_log_prob(x), -1), rtol=1e-12, atol=1e-12)
    assert gmm.log_prob(x).shape == (2, 4)
    assert torch.autograd.gradcheck(lambda a: gmm.log_prob(a), (x,))
