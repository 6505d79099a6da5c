"""Pose priors behind one interface, for the optimisation stages.

The optimiser holds one pose *variable* per person and frame, maps it to a body pose with
:meth:`PosePrior.decode`, and adds :meth:`PosePrior.energy` (per frame) to its loss; stage 3 scores
rolled-out poses with :meth:`PosePrior.pose_energy`. Two implementations:

* :class:`VPoserPrior` (the official choice, when the user configures VPoser v1.0): variable =
  the 32-d latent, initialised with the encoder mean; energy = ``sum(z**2)``.
* :class:`GMMPosePrior` (the open default): a full-covariance Gaussian mixture over the 63
  axis-angle values of the body pose. Variable = the *whitened* pose
  ``u = L^{-1} (pose - m)`` (``m``, ``L L^T``: mean and covariance of the training poses), so
  the optimiser sees a well-conditioned, unit-scale variable as with VPoser's latent. Energy =
  ``-2 log p(pose) + c``, with the constant ``c`` chosen so that for a single Gaussian the
  energy is exactly the squared Mahalanobis distance (``sum(u**2)`` when the component is the
  whitening Gaussian) — the same scale as VPoser's ``sum(z**2)``, so the official pose weight
  (0.04) keeps its meaning. The mixture is evaluated with logsumexp over components, not the
  SMPLify max-component approximation: the exact NLL is smooth everywhere, while the max
  switches components with a kink that upsets L-BFGS's strong-Wolfe line search, and the two
  cost the same.
"""

from __future__ import annotations

import datetime as _dt
from abc import ABC, abstractmethod
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import scipy.linalg
import torch
from torch import Tensor, nn

from .. import InputError
from ..body.skeleton import NUM_BODY_JOINTS
from .gmm import GaussianMixture, fit_gmm, load_gmm, save_gmm
from .vposer import VPoserV1

POSE_DIM = 3 * NUM_BODY_JOINTS  # 63
POSE_GMM_FORMAT = "slahmr-pose-gmm"


class PosePrior(nn.Module, ABC):
    """A per-frame pose variable with a prior energy. Frozen (no trainable parameters)."""

    kind: str = "base"
    dim: int

    def train(self, mode: bool = True) -> PosePrior:
        """Always eval mode (VPoser's batch norms must use their running statistics)."""
        return super().train(False)

    @abstractmethod
    def encode(self, pose_body: Tensor) -> Tensor:
        """The variable that represents a pose: (..., 21, 3) axis-angle -> (..., dim)."""

    @abstractmethod
    def decode(self, var: Tensor) -> Tensor:
        """The pose of a variable: (..., dim) -> (..., 21, 3) axis-angle."""

    @abstractmethod
    def energy(self, var: Tensor) -> Tensor:
        """Prior energy per frame (a negative log-prior up to scale and constant): (..., dim) -> (...)."""

    def pose_energy(self, pose_body: Tensor) -> Tensor:
        """Energy of a pose given directly (stage 3 re-encodes rolled-out poses): (..., 21, 3) -> (...)."""
        return self.energy(self.encode(pose_body))


class VPoserPrior(PosePrior):
    """VPoser v1.0: variable = latent z (32), energy = ``sum(z**2)``."""

    kind = "vposer"

    def __init__(self, vposer: VPoserV1):
        super().__init__()
        self.vposer = vposer.eval()
        self.dim = vposer.latent_dim

    def encode(self, pose_body: Tensor) -> Tensor:
        return self.vposer.encode(pose_body)[0]

    def decode(self, var: Tensor) -> Tensor:
        return self.vposer.decode(var)

    def energy(self, var: Tensor) -> Tensor:
        return (var * var).sum(-1)


class GMMPosePrior(PosePrior):
    """Gaussian mixture over the 63-d axis-angle body pose, in whitened coordinates.

    Args:
        gmm: the mixture over raw poses (63-d, flattened (21, 3) row-major).
        whiten_mean (63,), whiten_chol (63, 63): ``m`` and lower-triangular ``L`` of the whitening.
        meta: provenance (training data, licence), saved with the weights.
    """

    kind = "gmm"
    dim = POSE_DIM

    def __init__(self, gmm: GaussianMixture, whiten_mean, whiten_chol, meta: Mapping[str, Any] | None = None):
        super().__init__()
        if gmm.dim != POSE_DIM:
            raise ValueError(f"a pose GMM is over {POSE_DIM} values, got {gmm.dim}")
        m = np.asarray(whiten_mean, dtype=np.float64)
        L = np.tril(np.asarray(whiten_chol, dtype=np.float64))
        if m.shape != (POSE_DIM,) or L.shape != (POSE_DIM, POSE_DIM) or (np.diagonal(L) <= 0).any():
            raise ValueError("whitening needs a (63,) mean and a (63, 63) lower-triangular factor with a positive diagonal")
        self.raw = gmm
        self.meta = dict(meta or {})
        Linv = scipy.linalg.solve_triangular(L, np.eye(POSE_DIM), lower=True)
        raw = gmm.arrays()
        means_u = (raw["means"] - m) @ Linv.T
        covs_u = Linv @ raw["covariances"] @ Linv.T
        self.white = GaussianMixture(raw["weights"], means_u, 0.5 * (covs_u + covs_u.transpose(0, 2, 1)))
        self.register_buffer("whiten_mean", torch.as_tensor(m))
        self.register_buffer("whiten_chol", torch.as_tensor(L))
        self.register_buffer("whiten_inv", torch.as_tensor(Linv))
        self.register_buffer("offset", -2 * self.white.log_norm.max())

    def encode(self, pose_body: Tensor) -> Tensor:
        x = pose_body.reshape(*pose_body.shape[:-2], POSE_DIM) if pose_body.shape[-1] == 3 else pose_body
        return (x - self.whiten_mean.to(x.dtype)) @ self.whiten_inv.to(x.dtype).T

    def decode(self, var: Tensor) -> Tensor:
        x = self.whiten_mean.to(var.dtype) + var @ self.whiten_chol.to(var.dtype).T
        return x.reshape(*var.shape[:-1], NUM_BODY_JOINTS, 3)

    def energy(self, var: Tensor) -> Tensor:
        # in the variable's dtype: whitened coordinates are well scaled, and float32 halves the cost
        return -2 * self.white.log_prob(var, var.dtype) - self.offset.to(var.dtype)

    def save(self, path: str | Path, meta: Mapping[str, Any] | None = None) -> Path:
        """Write the raw mixture, the whitening and ``meta`` (licence, source...) to an ``.npz``."""
        full = {"format": POSE_GMM_FORMAT, "feature": "axis-angle of SMPL body joints 1..21, (21, 3) row-major", **self.meta, **dict(meta or {})}
        extra = {"whiten_mean": self.whiten_mean.numpy(), "whiten_chol": self.whiten_chol.numpy()}
        return save_gmm(path, self.raw, full, extra)


def fit_pose_gmm(
    poses: np.ndarray,
    n_components: int = 8,
    reg_covar: float = 1e-4,
    seed: int = 0,
    meta: Mapping[str, Any] | None = None,
    **em: Any,
) -> GMMPosePrior:
    """Fit the open pose prior to body poses.

    Args:
        poses (N, 21, 3) or (N, 63): axis-angle body poses (e.g. every frame of the retargeted mocap).
        n_components: mixture size (SMPLify used 8).
        reg_covar: added to covariance diagonals, rad^2. Larger than HuMoR's 1e-6 on purpose: a
            joint the mocap never moves would otherwise get a ~1e-3 rad standard deviation and
            pin the optimiser.
        seed: seeds the k-means start; ``em`` goes to :func:`slahmr.priors.gmm.fit_gmm`.
        meta: provenance to store (``licence``, ``source``...).
    """
    X = np.asarray(poses, dtype=np.float64).reshape(len(poses), -1)
    if X.shape[1] != POSE_DIM:
        raise ValueError(f"poses must be (N, 21, 3) or (N, 63), got {np.shape(poses)}")
    gmm, info = fit_gmm(X, n_components, reg_covar=reg_covar, seed=seed, **em)
    m = X.mean(0)
    C = np.cov(X, rowvar=False) + reg_covar * np.eye(POSE_DIM)
    L = np.linalg.cholesky(C)
    record = {
        "n_samples": int(len(X)),
        "n_components": n_components,
        "reg_covar": reg_covar,
        "seed": seed,
        "fit": info,
        "created": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        **dict(meta or {}),
    }
    return GMMPosePrior(gmm, m, L, record)


def load_pose_gmm(path: str | Path) -> GMMPosePrior:
    """Read a pose GMM written by :meth:`GMMPosePrior.save`."""
    gmm, extra, meta = load_gmm(path, dim=POSE_DIM, what="pose GMM")
    if meta.get("format") != POSE_GMM_FORMAT or not {"whiten_mean", "whiten_chol"} <= set(extra):
        raise InputError(f"{path}: not a pose GMM written by slahmr (format {meta.get('format')!r}; arrays {sorted(extra)})")
    try:
        return GMMPosePrior(gmm, extra["whiten_mean"], extra["whiten_chol"], meta)
    except ValueError as e:
        raise InputError(f"{path}: {e}") from None
