"""Loading weights strictly: every key present, nothing extra, every shape as the module expects."""

from __future__ import annotations

import json
import logging
import pickle
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import torch

from .. import InputError, safe_pickle
from .._util import load_npz

log = logging.getLogger(__name__)


def torch_load(path: str | Path, mmap: bool = False, trust: bool | None = None) -> Any:
    """``torch.load`` on CPU with ``weights_only=True`` (PyTorch's restricted unpickler: tensors,
    containers, numbers; no code runs).

    A checkpoint that needs more (older training scripts pickled e.g. NumPy scalars next to the
    weights) is refused with an InputError naming the file and the global, unless ``trust`` (None:
    the ``trust_pickles`` opt-in, :func:`slahmr.safe_pickle.trusted`) allows full unpickling.
    ``mmap=True`` maps the tensors lazily; files in the legacy non-zip format are read in full.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: checkpoint not found")
    try:
        try:
            return torch.load(path, map_location="cpu", weights_only=True, mmap=mmap)
        except RuntimeError:
            if not mmap:
                raise
            return torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as e:
        if not (safe_pickle.trusted() if trust is None else trust):
            if m := re.search(r"Unsupported global: GLOBAL ([\w.]+)", str(e)):
                raise InputError(safe_pickle.refusal(path, "checkpoint", m.group(1))) from None
            why = str(e).split("WeightsUnpickler error:")[-1].strip().splitlines()[0]
            raise InputError(f"{path}: not a readable PyTorch checkpoint ({why}); a checkpoint that needs full "
                             "unpickling loads only with trust_pickles: true") from None
        log.warning("%s: holds non-tensor Python objects; loading it with full unpickling (trust_pickles)", path)
    except (RuntimeError, EOFError, OSError) as e:
        raise InputError(f"{path}: not a readable PyTorch checkpoint ({e})") from None
    try:
        return torch.load(path, map_location="cpu", weights_only=False)
    except Exception as e:  # noqa: BLE001 - any unpickling failure means an unusable file
        raise InputError(f"{path}: not a readable PyTorch checkpoint ({type(e).__name__}: {e})") from None


def strip_prefix(state: Mapping[str, torch.Tensor], prefix: str = "module.") -> dict[str, torch.Tensor]:
    """Remove a DataParallel-style ``module.`` prefix when every key has it."""
    if state and all(k.startswith(prefix) for k in state):
        return {k[len(prefix) :]: v for k, v in state.items()}
    return dict(state)


def load_state_strict(module: torch.nn.Module, state: Mapping[str, torch.Tensor], source: str, what: str) -> None:
    """Load ``state`` into ``module`` after checking keys and shapes exactly.

    Raises:
        InputError naming ``source`` and listing the missing, unexpected and mis-shaped keys.
    """
    expected = module.state_dict()
    missing = [k for k in expected if k not in state]
    unexpected = [k for k in state if k not in expected]
    shapes = [
        f"{k}: file {tuple(state[k].shape)} vs model {tuple(v.shape)}"
        for k, v in expected.items()
        if k in state and tuple(state[k].shape) != tuple(v.shape)
    ]
    if missing or unexpected or shapes:
        parts = []
        for label, items in (("missing keys", missing), ("unexpected keys", unexpected), ("shape mismatches", shapes)):
            if items:
                shown = ", ".join(items[:8]) + (f", ... ({len(items)} in all)" if len(items) > 8 else "")
                parts.append(f"{label}: {shown}")
        raise InputError(f"{source}: not a {what} state dict ({'; '.join(parts)})")
    module.load_state_dict({k: torch.as_tensor(v) for k, v in state.items()}, strict=True)


def freeze(module: torch.nn.Module) -> torch.nn.Module:
    """Eval mode and no parameter gradients (a prior is a fixed function during optimisation)."""
    module.eval()
    for p in module.parameters():
        p.requires_grad_(False)
    return module


def read_npz(path: str | Path, required: tuple[str, ...], what: str) -> tuple[dict[str, np.ndarray], dict]:
    """Arrays of an ``.npz`` with the ``required`` keys, plus its ``meta`` JSON (``{}`` if none)."""
    path = Path(path)
    arrays = load_npz(path, what)
    missing = [k for k in required if k not in arrays]
    if missing:
        raise InputError(f"{path}: not a {what} file (missing arrays {missing}; has {sorted(arrays)})")
    meta = {}
    if "meta" in arrays:
        try:
            meta = json.loads(str(arrays.pop("meta")))
        except json.JSONDecodeError as e:
            raise InputError(f"{path}: its 'meta' entry is not JSON ({e})") from None
    return arrays, meta


def write_npz(path: str | Path, arrays: Mapping[str, np.ndarray], meta: Mapping[str, Any]) -> Path:
    """Write arrays and a ``meta`` JSON string to ``path`` atomically (temporary file + rename)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    with open(tmp, "wb") as f:
        np.savez(f, meta=np.array(json.dumps(dict(meta), sort_keys=True)), **{k: np.asarray(v) for k, v in arrays.items()})
    tmp.replace(path)
    return path
