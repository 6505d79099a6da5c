"""Priors of the optimisation stages (docs/priors.md).

* :mod:`~slahmr.priors.state`: HuMoR's 339-d motion state, finite-difference velocities, canonicalisation.
* :mod:`~slahmr.priors.humor`: the HuMoR CVAE (official checkpoint exact, width/depth configurable),
  rollout, latent inference, the transition NLL.
* :mod:`~slahmr.priors.gmm`: full-covariance Gaussian mixtures (initial-state prior, EM fitting).
* :mod:`~slahmr.priors.vposer`: VPoser v1.0 (a user's ``vposer_v1_0`` folder, exact).
* :mod:`~slahmr.priors.pose`: the pose-prior interface (VPoser latent or the open pose GMM).
* :mod:`~slahmr.priors.resolve`: the ``priors:`` config section, loading by setting, the
  official-prior / body-backend rule.

Submodules import torch; this package's ``__init__`` does not, so config validation stays light.
"""
