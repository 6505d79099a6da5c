"""Tiny random-weight priors and a stage-2 start for the stage-3 tests (toy body, float64)."""

from __future__ import annotations

import numpy as np
import torch

from optim_problem import make_problem
from parity_weights import fill_module
from slahmr.config import step_params
from slahmr.optim.stages import fit_stage1, fit_stage2, initial_state
from slahmr.priors.gmm import GaussianMixture
from slahmr.priors.humor import HumorModel
from slahmr.priors.state import INIT_STATE_DIM
from toy_body import IdentityPosePrior

D = torch.float64


def tiny_motion(scale: float = 0.2, width: int = 32, exact_heading: bool = False) -> HumorModel:
    """A narrow HuMoR with deterministic small weights (rollouts stay finite), frozen. (Width 32 has
    one channel per GroupNorm group in the decoder's last layer: use >= 64 for a single track.)"""
    m = fill_module(HumorModel(width=width, depth=2, decoder_depth=2, exact_heading=exact_heading).double()).eval()
    with torch.no_grad():
        for name, p in m.named_parameters():
            if "decoder" in name and p.dim() == 2:
                p.mul_(scale)
            p.requires_grad_(False)
    return m


def tiny_init_gmm() -> GaussianMixture:
    g = np.random.default_rng(0)
    return GaussianMixture([0.4, 0.6], 0.1 * g.normal(size=(2, INIT_STATE_DIM)), np.stack([np.eye(INIT_STATE_DIM) * 2.0] * 2))


def stage2_start(B=2, T=30, seed=0, speed=0.03):
    """(chunk, truth, body, pose prior, stage-2 FitState, fit params) of the toy problem."""
    chunk, truth, body = make_problem(B=B, T=T, sfm_scale=2.0, seed=seed, speed=speed)
    prior = IdentityPosePrior(sigma=10.0)
    p = step_params("fit", {"dtype": "float64", "stage1": {"steps": 5}, "stage2": {"steps": 8, "weights": {"pose_prior": 0.001}}})
    s0, _ = initial_state(chunk, body, prior)
    s1 = fit_stage1(chunk, body, s0, p["stage1"], p["lbfgs"], p["sigma_px"])
    s2 = fit_stage2(chunk, body, prior, s1, p["stage2"], p["lbfgs"], p["sigma_px"], objective="official")
    return chunk, truth, body, prior, s2, p
