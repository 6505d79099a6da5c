"""Dataset adapters: which sequences a dataset has, where their inputs and ground truth are.

One adapter per ``type`` in the config (``video``, ``generic``, ``egobody``, ``posetrack``,
``3dpw``, ``synth``). Adapters only look at the file system; they never run a step. Sequences are
discovered when the workflow is built (no Snakemake checkpoints needed for folder datasets).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from .. import ConfigError
from .base import Adapter, DataSource, Intrinsics, Sequence, default_intrinsics, fixed_chunks, sanitize_name

_ADAPTERS: dict[str, type[Adapter]] = {}


def register(cls: type[Adapter]) -> type[Adapter]:
    _ADAPTERS[cls.type] = cls
    return cls


def get_adapter(spec: Mapping[str, Any]) -> Adapter:
    """The adapter for one ``datasets[]`` entry of a validated config."""
    _load_builtin()
    try:
        cls = _ADAPTERS[spec["type"]]
    except KeyError:
        raise ConfigError(
            f"dataset {spec.get('name')!r}: type {spec.get('type')!r} has no adapter in this version; "
            f"available: {sorted(_ADAPTERS)}"
        ) from None
    return cls(spec)


def _load_builtin() -> None:
    from . import egobody, generic, posetrack, synth, threedpw, video  # noqa: F401  (lazy: circular, each registers itself in this package)


__all__ = [
    "Adapter",
    "DataSource",
    "Intrinsics",
    "Sequence",
    "default_intrinsics",
    "fixed_chunks",
    "get_adapter",
    "register",
    "sanitize_name",
]
