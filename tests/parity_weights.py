"""Deterministic stand-in weights for parity checks against the official code.

Both sides (the official model run outside the repository, and ours in the tests) fill every
parameter and buffer with a fixed function of its name and shape, so no weights are stored.
"""

from __future__ import annotations

import zlib

import numpy as np
import torch


def param_array(name: str, shape: tuple[int, ...]) -> np.ndarray:
    """The value of state-dict entry ``name`` of ``shape`` (float64; int64 for counters)."""
    shape = tuple(int(s) for s in shape)
    if name.endswith("num_batches_tracked"):
        return np.zeros(shape, np.int64)
    rng = np.random.default_rng(zlib.crc32(f"{name}:{shape}".encode()))
    u = rng.uniform(-1.0, 1.0, size=shape)
    if name.endswith("running_mean"):
        return 0.1 * u
    if name.endswith("running_var"):
        return 1.0 + 0.5 * u
    if name.endswith("bias"):
        return 0.1 * u
    if len(shape) == 2:  # Linear weight: unit-variance-preserving uniform, halved
        return 0.5 * np.sqrt(3.0 / shape[1]) * u
    return 1.0 + 0.2 * u  # norm-layer scale


def fill_module(module: torch.nn.Module) -> torch.nn.Module:
    """Overwrite every state-dict entry of ``module`` with :func:`param_array` (in place)."""
    sd = module.state_dict()
    new = {k: torch.as_tensor(param_array(k, tuple(v.shape))).to(v.dtype) for k, v in sd.items()}
    module.load_state_dict(new, strict=True)
    return module


def make_gmm(n_components: int = 12, dim: int = 138, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A fixed full-covariance mixture: ``(weights (K,), means (K,D), covariances (K,D,D))``."""
    rng = np.random.default_rng(seed)
    w = rng.dirichlet(np.full(n_components, 2.0))
    means = rng.normal(size=(n_components, dim))
    A = rng.normal(size=(n_components, dim, dim)) / np.sqrt(dim)
    covs = 0.5 * A @ A.transpose(0, 2, 1) + 0.05 * np.eye(dim)
    return w, means, covs
