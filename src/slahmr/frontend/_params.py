"""Parameter dataclasses of the front-end steps: built from a mapping, unknown keys refused."""

from __future__ import annotations

from dataclasses import fields
from typing import Any

from .. import ConfigError


def from_mapping(cls, d: dict[str, Any] | None, what: str):
    """``cls(**d)`` for a dataclass ``cls``; ConfigError naming ``what`` for keys it does not have."""
    d = dict(d or {})
    known = {f.name for f in fields(cls)}
    bad = sorted(set(d) - known)
    if bad:
        raise ConfigError(f"unknown {what} parameters {bad}; known: {sorted(known)}")
    return cls(**d)


def as_dict(obj) -> dict[str, Any]:
    """The fields of a parameter dataclass as a plain dict (for provenance)."""
    return {f.name: getattr(obj, f.name) for f in fields(obj)}


def field_names(cls) -> tuple[str, ...]:
    """The field names of a parameter dataclass (the keys its config block shares with it)."""
    return tuple(f.name for f in fields(cls))
