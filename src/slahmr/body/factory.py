"""``load_body_model(cfg)``: the configured backend, built once per configuration and process."""

from __future__ import annotations

import copy
import functools
import json
from collections.abc import Mapping
from typing import Any

import torch

from .._util import canonical_json
from ..config import section_params
from .anny_body import AnnyBody
from .base import BodyModel
from .smpl_body import SMPLBody

DTYPES = {"float32": torch.float32, "float64": torch.float64}


def body_params(cfg: Mapping[str, Any] | None = None) -> dict:
    """The validated ``body`` section (defaults filled) from a whole config, the section, or None."""
    if cfg is not None and isinstance(cfg.get("body"), Mapping):
        cfg = cfg["body"]
    return section_params("body", cfg or {})


def load_body_model(cfg: Mapping[str, Any] | None = None) -> BodyModel:
    """The body model a configuration names (``body:`` section; default anny), built once.

    Each call returns a new module object sharing the cached model's tensors, so that
    ``load_body_model(cfg).to(dtype)`` converts only the caller's copy (``Module.to`` works in
    place); modifying a buffer's values in place would still be seen by every caller.
    """
    return _shallow_copy(_load(canonical_json(body_params(cfg))))


def _shallow_copy(model: BodyModel) -> BodyModel:
    out = copy.copy(model)
    out._buffers = dict(model._buffers)
    out._parameters = dict(model._parameters)
    out._modules = dict(model._modules)
    return out


@functools.lru_cache(maxsize=8)
def _load(params_json: str) -> BodyModel:
    p = json.loads(params_json)
    dtype = DTYPES[p["dtype"]]
    if p["backend"] == "anny":
        a = p["anny"]
        return AnnyBody(a["prior_mean"], a["prior_std"], a["extrapolate_phenotypes"], dtype=dtype)
    return SMPLBody.from_files(
        p["model_path"], p["backend"], p["gender"], p["num_betas"], p["h36m_regressor"], dtype=dtype
    )
