"""Full-covariance Gaussian mixtures: evaluation in float64 (torch, differentiable) and EM fitting.

Used for the initial-state prior of stage 3 (HuMoR's ``prior_gmm.npz``: 12 components over the
138-d :func:`slahmr.priors.state.init_state_features`) and for the open pose prior
(:mod:`slahmr.priors.pose`).

The fit follows scikit-learn's ``GaussianMixture(covariance_type="full", init_params="kmeans")``,
the recipe HuMoR used: k-means (k-means++ seeding, Lloyd iterations) gives the initial
responsibilities, then EM with ``reg_covar`` added to every covariance diagonal, stopping when the
mean log-likelihood changes by less than ``tol``. It is plain NumPy (float64, BLAS matrix
products), seeded, with no scikit-learn dependency.

File format (``.npz``): ``weights`` (K,), ``means`` (K, D), ``covariances`` (K, D, D) — the keys
of the official file — plus, in files this project writes, a ``meta`` JSON string (what it was
fitted on, licence, source).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import scipy.linalg
import torch
from torch import Tensor, nn

from .. import InputError
from .._util import single_threaded_blas
from . import _io
from .state import INIT_STATE_DIM

log = logging.getLogger(__name__)


class GaussianMixture(nn.Module):
    """A K-component full-covariance mixture over R^D; parameters are float64 buffers.

    Args:
        weights (K,), means (K, D), covariances (K, D, D): array-likes; covariances must be
            symmetric positive definite.
    """

    def __init__(self, weights, means, covariances):
        super().__init__()
        w = np.asarray(weights, dtype=np.float64)
        mu = np.asarray(means, dtype=np.float64)
        cov = np.asarray(covariances, dtype=np.float64)
        if mu.ndim != 2 or w.shape != mu.shape[:1] or cov.shape != mu.shape + mu.shape[1:]:
            raise ValueError(f"inconsistent mixture shapes: weights {w.shape}, means {mu.shape}, covariances {cov.shape}")
        if (w < 0).any() or abs(w.sum() - 1.0) > 1e-6:
            raise ValueError(f"mixture weights must be non-negative and sum to 1 (sum {w.sum():.6g})")
        K, D = mu.shape
        # (NumPy/SciPy here: torch's first linalg call in a process costs seconds of start-up; one BLAS
        # thread: the factors must not depend on the environment's thread count)
        with single_threaded_blas():
            L = np.empty_like(cov)
            bad = []
            for k in range(K):
                try:
                    L[k] = np.linalg.cholesky(cov[k])
                except np.linalg.LinAlgError:
                    bad.append(k)
            if bad:
                raise ValueError(f"covariances of components {bad} are not positive definite")
            # U_k = L_k^{-T}: Sigma_k^{-1} = U_k U_k^T and the Mahalanobis term is |(x - mu_k)^T U_k|^2
            U = np.stack([scipy.linalg.solve_triangular(L[k], np.eye(D), lower=True).T for k in range(K)])
        log_det = 2 * np.log(np.diagonal(L, axis1=-2, axis2=-1)).sum(-1)
        t = lambda a: torch.as_tensor(a, dtype=torch.float64)  # noqa: E731
        self.register_buffer("weights", t(w))
        self.register_buffer("means", t(mu))
        self.register_buffer("covariances", t(cov))
        self.register_buffer("prec_chol", t(U))
        # the Mahalanobis terms of all components as one matrix product: y_k = x U_k - mu_k U_k
        self.register_buffer("prec_chol_cat", t(U.transpose(1, 0, 2).reshape(D, K * D)))
        self.register_buffer("means_prec", t(np.einsum("kd,kde->ke", mu, U)))
        # log w_k - 0.5 log det(2 pi Sigma_k)
        self.register_buffer("log_norm", t(np.log(w) - 0.5 * (log_det + D * math.log(2 * math.pi))))

    @property
    def n_components(self) -> int:
        return self.means.shape[0]

    @property
    def dim(self) -> int:
        return self.means.shape[1]

    def _check_dim(self, x: Tensor) -> None:
        if x.shape[-1] != self.dim:
            raise ValueError(f"expected (..., {self.dim}) inputs, got {tuple(x.shape)}")

    def component_log_prob(self, x: Tensor, dtype: torch.dtype = torch.float64) -> Tensor:
        """``log w_k + log N(x; mu_k, Sigma_k)`` per component. (..., D) -> (..., K).

        Computed in ``dtype`` (default float64, also if the module was cast with ``.to``); one
        matrix product ``x [U_1 ... U_K]`` gives every component's whitened residual.
        """
        y = self.whitened(x, dtype)
        return self.log_norm.to(dtype) - 0.5 * (y * y).sum(-1)

    def whitened(self, x: Tensor, dtype: torch.dtype = torch.float64) -> Tensor:
        """Every component's whitened residual ``y_k = (x - mu_k)^T U_k`` (``Sigma_k^{-1} = U_k U_k^T``),
        in ``dtype``. (..., D) -> (..., K, D)."""
        self._check_dim(x)
        K, D = self.means.shape
        return (x.to(dtype) @ self.prec_chol_cat.to(dtype)).reshape(*x.shape[:-1], K, D) - self.means_prec.to(dtype)

    def log_prob(self, x: Tensor, dtype: torch.dtype = torch.float64) -> Tensor:
        """``log p(x)`` (logsumexp over components), computed in ``dtype``. (..., D) -> (...).

        One fused operation with its own backward, ``d log p / dx = -sum_k r_k y_k U_k^T`` (``r``
        the responsibilities, ``y_k`` the whitened residuals): the stages evaluate the pose prior
        at every step, and autograd's generic backward of the residual products was most of its cost.
        """
        self._check_dim(x)
        U = self.prec_chol_cat.to(dtype)
        lp = _MixtureLogProb.apply(x.to(dtype).reshape(-1, self.dim), U, self.means_prec.to(dtype).reshape(-1), self.log_norm.to(dtype))
        return lp.reshape(x.shape[:-1])

    def neg_log_prob(self, x: Tensor) -> Tensor:
        """``-log p(x)``, float64, differentiable in ``x``. (..., D) -> (...)."""
        return -self.log_prob(x)

    def arrays(self) -> dict[str, np.ndarray]:
        """``{"weights", "means", "covariances"}`` as float64 NumPy arrays (the file's keys)."""
        return {k: getattr(self, k).detach().cpu().numpy() for k in ("weights", "means", "covariances")}


class _MixtureLogProb(torch.autograd.Function):
    """``log sum_k exp(log_norm_k - |x U_k - mu_k U_k|^2 / 2)`` for rows ``x`` (N, D); the gradient
    flows to ``x`` only (the mixture's buffers are constants)."""

    @staticmethod
    def forward(ctx, x: Tensor, U: Tensor, bias: Tensor, log_norm: Tensor) -> Tensor:
        K = log_norm.shape[0]
        y = torch.addmm(bias.neg(), x, U).view(x.shape[0], K, -1)  # whitened residuals (N, K, D)
        comp = log_norm - 0.5 * (y * y).sum(-1)  # (N, K)
        lp = torch.logsumexp(comp, dim=-1)
        ctx.save_for_backward(y, comp, lp, U)
        return lp

    @staticmethod
    def backward(ctx, grad: Tensor):
        y, comp, lp, U = ctx.saved_tensors
        r = torch.exp(comp - lp[:, None])  # responsibilities (N, K)
        gy = (y * (-grad[:, None] * r)[..., None]).view(y.shape[0], -1)
        return gy @ U.T, None, None, None


def save_gmm(path: str | Path, gmm: GaussianMixture, meta: Mapping[str, Any], extra: Mapping[str, np.ndarray] | None = None) -> Path:
    """Write ``gmm`` (and ``extra`` arrays) with a ``meta`` record to an ``.npz``, atomically."""
    return _io.write_npz(path, {**gmm.arrays(), **dict(extra or {})}, meta)


def load_gmm(path: str | Path, dim: int | None = None, what: str = "Gaussian mixture") -> tuple[GaussianMixture, dict[str, np.ndarray], dict]:
    """Read a mixture ``.npz`` (the official ``prior_gmm.npz`` or one :func:`save_gmm` wrote).

    Returns:
        ``(gmm, extra arrays, meta)``; ``meta`` is ``{}`` for files without one (official).
    Raises:
        InputError naming the file when keys, shapes or the covariances are wrong.
    """
    arrays, meta = _io.read_npz(path, ("weights", "means", "covariances"), what)
    try:
        gmm = GaussianMixture(arrays.pop("weights"), arrays.pop("means"), arrays.pop("covariances"))
    except ValueError as e:
        raise InputError(f"{path}: not a valid {what}: {e}") from None
    if dim is not None and gmm.dim != dim:
        raise InputError(f"{path}: a {what} over {dim} dimensions was expected, the file has {gmm.dim}")
    return gmm, arrays, meta


# ---------------------------------------------------------------------------------------------
# fitting


def kmeans(X: np.ndarray, k: int, rng: np.random.Generator, max_iter: int = 100) -> np.ndarray:
    """Lloyd's k-means with k-means++ seeding. X (N, D) -> labels (N,) in [0, k)."""
    N = X.shape[0]
    sq = (X * X).sum(1)
    centers = [X[rng.integers(N)]]
    d2 = ((X - centers[0]) ** 2).sum(1)
    for _ in range(1, k):
        p = d2 / d2.sum() if d2.sum() > 0 else np.full(N, 1.0 / N)
        c = X[rng.choice(N, p=p)]
        centers.append(c)
        d2 = np.minimum(d2, ((X - c) ** 2).sum(1))
    C = np.stack(centers)
    labels = np.full(N, -1)
    for _ in range(max_iter):
        dist = sq[:, None] - 2 * X @ C.T + (C * C).sum(1)[None]
        new = dist.argmin(1)
        if np.array_equal(new, labels):
            break
        labels = new
        for j in range(k):
            members = labels == j
            if members.any():
                C[j] = X[members].mean(0)
            else:  # empty cluster: restart it at the point farthest from its centre
                far = dist[np.arange(N), labels].argmax()
                C[j] = X[far]
                labels[far] = j
    return labels


def _m_step(X: np.ndarray, resp: np.ndarray, reg_covar: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    nk = resp.sum(0) + 10 * np.finfo(np.float64).eps
    means = (resp.T @ X) / nk[:, None]
    K, D = means.shape
    covs = np.empty((K, D, D))
    for k in range(K):
        diff = X - means[k]
        covs[k] = (resp[:, k, None] * diff).T @ diff / nk[k]
        covs[k].flat[:: D + 1] += reg_covar
    return nk / X.shape[0], means, covs


def _e_step(X: np.ndarray, weights: np.ndarray, means: np.ndarray, covs: np.ndarray) -> tuple[float, np.ndarray]:
    """Mean log-likelihood and log-responsibilities (N, K)."""
    N, D = X.shape
    K = len(weights)
    logp = np.empty((N, K))
    for k in range(K):
        L = np.linalg.cholesky(covs[k])
        y = scipy.linalg.solve_triangular(L, (X - means[k]).T, lower=True, check_finite=False)  # (D, N)
        logp[:, k] = np.log(weights[k]) - np.log(np.diag(L)).sum() - 0.5 * D * np.log(2 * np.pi) - 0.5 * (y * y).sum(0)
    m = logp.max(1, keepdims=True)
    lse = m[:, 0] + np.log(np.exp(logp - m).sum(1))
    return float(lse.mean()), logp - lse[:, None]


def fit_gmm(
    X: np.ndarray,
    n_components: int,
    reg_covar: float = 1e-6,
    max_iter: int = 200,
    tol: float = 1e-3,
    seed: int = 0,
) -> tuple[GaussianMixture, dict[str, Any]]:
    """Fit a full-covariance mixture by EM from a k-means start (HuMoR's recipe, scikit-learn semantics).

    Args:
        X (N, D): samples (float64 internally).
        n_components: K.
        reg_covar: added to every covariance diagonal (1e-6 as HuMoR).
        max_iter, tol: EM stops after ``max_iter`` iterations or when the mean log-likelihood
            changes by less than ``tol``.
        seed: seeds the k-means++ initialisation; the fit is deterministic given it.
    Returns:
        ``(gmm, info)`` with ``info = {"converged", "n_iter", "mean_log_likelihood"}``.
    """
    X = np.asarray(X, dtype=np.float64)
    if X.ndim != 2 or X.shape[0] < n_components or not np.isfinite(X).all():
        raise ValueError(f"need finite samples (N, D) with N >= {n_components}; got shape {X.shape}")
    rng = np.random.default_rng(seed)
    labels = kmeans(X, n_components, rng)
    resp = np.zeros((X.shape[0], n_components))
    resp[np.arange(X.shape[0]), labels] = 1.0
    weights, means, covs = _m_step(X, resp, reg_covar)
    ll, converged, it = -np.inf, False, 0
    for it in range(1, max_iter + 1):  # noqa: B007 (the last `it` is the iteration count reported after the loop)
        new_ll, log_resp = _e_step(X, weights, means, covs)
        weights, means, covs = _m_step(X, np.exp(log_resp), reg_covar)
        if abs(new_ll - ll) < tol:
            ll, converged = new_ll, True
            break
        ll = new_ll
    if not converged:
        log.warning("GMM fit did not converge in %d iterations (mean log-likelihood %.4f)", max_iter, ll)
    weights = weights / weights.sum()
    return GaussianMixture(weights, means, covs), {"converged": converged, "n_iter": it, "mean_log_likelihood": ll}


# ---------------------------------------------------------------------------------------------
# the initial-state prior of stage 3


def load_init_gmm(path: str | Path) -> tuple[GaussianMixture, dict]:
    """The initial-state GMM over the 138-d init-state features (official ``prior_gmm.npz`` or ours)."""
    gmm, _, meta = load_gmm(path, dim=INIT_STATE_DIM, what="initial-state GMM")
    return gmm, meta
