"""Configuration: one JSON schema (``schemas/config.schema.yaml``) for the pipeline and every step.

Snakemake validates ``config.yaml`` against the same file at start-up; the functions here do the
same outside Snakemake (tests, ``slahmr <step> --params``) and resolve a step's parameters for
one dataset (the dataset's ``steps`` overrides merged over the global ``steps`` section).
"""

from __future__ import annotations

import copy
import difflib
import functools
import json
import os
import re
from collections.abc import Mapping
from importlib import resources
from pathlib import Path
from typing import Any

import jsonschema
import yaml

from . import ConfigError, InputError
from .priors.resolve import check_priors


class _Loader(yaml.SafeLoader):
    """PyYAML's safe loader with YAML 1.2 / JSON floats: ``1e-9`` and ``1E+3`` are numbers (YAML 1.1,
    PyYAML's default, wants a dot, ``1.0e-9``, and reads ``1e-9`` as a string), so a JSON file reads
    as JSON does."""


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
    |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
    |\.[0-9_]+(?:[eE][-+]?[0-9]+)?
    |[-+]?\.(?:inf|Inf|INF)
    |\.(?:nan|NaN|NAN))$""", re.X),
    list("-+0123456789."),
)


def load_yaml_text(text: str) -> Any:
    """YAML (or JSON) text -> Python values (:class:`_Loader`: exponent floats are numbers)."""
    return yaml.load(text, Loader=_Loader)


def read_yaml(path: str | os.PathLike, what: str, error: type[Exception] | None = None) -> Any:
    """The content of a YAML (or JSON) file, None for an empty one (:func:`load_yaml_text`).

    Raises:
        ``error`` (default :class:`~slahmr.InputError`) naming the file (and ``what`` it should be)
        when it is missing or not valid YAML.
    """
    error = error or InputError
    path = Path(path)
    try:
        return load_yaml_text(path.read_text())
    except FileNotFoundError:
        raise error(f"{path}: {what} not found") from None
    except yaml.YAMLError as e:
        raise error(f"{path}: not valid YAML: {e}") from None


@functools.cache
def schema() -> dict:
    text = resources.files("slahmr").joinpath("schemas/config.schema.yaml").read_text()
    return yaml.safe_load(text)


def _with_defaults(validator_cls):
    validate_props = validator_cls.VALIDATORS["properties"]

    def set_defaults(validator, properties, instance, schema):
        if isinstance(instance, dict):
            for prop, sub in properties.items():
                if prop not in instance:
                    default = _resolve(validator, sub).get("default", _MISSING)
                    if default is not _MISSING:
                        instance[prop] = copy.deepcopy(default)
        yield from validate_props(validator, properties, instance, schema)

    return jsonschema.validators.extend(validator_cls, {"properties": set_defaults})


_MISSING = object()


def _resolve(validator, sub: dict) -> dict:
    """A property's schema with a local ``$ref`` folded in (siblings of ``$ref`` win)."""
    if "$ref" in sub:
        target = validator._resolver.lookup(sub["$ref"]).contents
        return {**target, **{k: v for k, v in sub.items() if k != "$ref"}}
    return sub


_Validator = _with_defaults(jsonschema.Draft202012Validator)


def _validate(instance: Any, sub_schema: dict, where: str) -> Any:
    instance = copy.deepcopy(instance)
    full = sub_schema if sub_schema is schema() else {"$defs": schema()["$defs"], **sub_schema}
    v = _Validator(full)
    errors = list(v.iter_errors(instance))
    if errors:
        first = jsonschema.exceptions.best_match(errors)
        loc = ".".join(str(p) for p in first.absolute_path)
        msg = f"{where}: {loc + ': ' if loc else ''}{_describe(first)}"
        if len(errors) > 1:
            msg += f" (and {len(errors) - 1} more)"
        raise _invalid([msg])
    return instance


def _describe(e: jsonschema.ValidationError) -> str:
    """One line for a schema error: what is wrong and what is allowed (no schema dump)."""
    if e.validator == "additionalProperties" and isinstance(e.instance, Mapping):
        allowed = sorted(e.schema.get("properties") or {})
        unknown = sorted(k for k in e.instance if k not in allowed)
        hints = [f"did you mean {m[0]!r} for {k!r}?" for k in unknown if (m := difflib.get_close_matches(str(k), allowed, 1))]
        return (f"unknown key{'s' if len(unknown) > 1 else ''} {', '.join(map(repr, unknown))}; "
                f"allowed: {', '.join(allowed)}" + (f"; {' '.join(hints)}" if hints else ""))
    if e.validator == "enum" and isinstance(e.instance, str):
        m = difflib.get_close_matches(e.instance, [str(x) for x in e.validator_value], 1)
        return f"{e.instance!r} is not one of {list(e.validator_value)}" + (f"; did you mean {m[0]!r}?" if m else "")
    text = e.message if len(e.message) <= 300 else e.message[:300] + " ..."
    if e.validator == "type" and isinstance(e.instance, str) and "number" in str(e.validator_value):
        try:
            float(e.instance)
        except ValueError:
            pass
        else:  # Snakemake reads config.yaml as YAML 1.1, where 1e-9 is text (our own readers: load_yaml_text)
            text += f"; YAML 1.1 reads {e.instance!r} as text: write it with a dot, e.g. {float(e.instance):.1e}"
    return text


def _invalid(msgs: list[str]) -> ConfigError:
    return ConfigError("invalid configuration:\n  " + "\n  ".join(msgs))


GLOBAL_STEPS = ("mocap", "train_prior")  # steps that run once for all datasets: no per-dataset overrides


def validate_config(config: Mapping[str, Any], where: str = "config") -> dict:
    """Validate a whole configuration and return a copy with every default filled in.

    Beyond the schema: every dataset's ``steps`` overrides, merged over the global ``steps``, must
    fit the step's schema (as :func:`dataset_step_params` resolves them later); the files named in
    ``priors`` must exist and fit ``body.backend`` (a configured motion checkpoint is not opened
    here: the fit steps check it when they load it).
    """
    out = _validate(dict(config), schema(), where)
    for ds in out["datasets"]:
        _check_dataset_steps(out, ds, where)
    check_priors(out.get("priors", {}), (out.get("body") or {}).get("backend", "anny"), where=f"{where}: priors",
                 read_checkpoints=False)  # never unpickle at start-up: the fit steps check the checkpoint
    return out


def _check_dataset_steps(config: Mapping[str, Any], ds: Mapping[str, Any], where: str) -> None:
    known = schema()["properties"]["steps"]["properties"]
    for step in ds["steps"]:
        loc = f"{where}: datasets[{ds['name']}].steps.{step}"
        if step not in known:
            allowed = sorted(set(known) - set(GLOBAL_STEPS))
            m = difflib.get_close_matches(step, allowed, 1)
            raise _invalid([f"{loc}: unknown step; known: {allowed}" + (f"; did you mean {m[0]!r}?" if m else "")])
        if step in GLOBAL_STEPS:
            raise _invalid([f"{loc}: {step} runs once for all datasets and has no per-dataset parameters; set steps.{step}"])
        dataset_step_params(config, step, ds["name"], where=where)


def load_config(path: str | Path) -> dict:
    raw = read_yaml(path, "configuration file", ConfigError) or {}
    return validate_config(raw, str(path))


def step_schema(step: str) -> dict:
    props = schema()["properties"]["steps"]["properties"]
    if step not in props:
        raise ConfigError(f"unknown step {step!r}; known: {sorted(props)}")
    return {k: v for k, v in props[step].items() if k != "default"}


def step_params(step: str, overrides: Mapping[str, Any] | None = None, where: str | None = None,
                seed: int | None = None) -> dict:
    """A step's parameters: ``overrides`` validated against the step's schema, defaults filled.

    A step whose schema has a ``seed`` that is null (its default) gets the global ``seed``: the
    argument, or the default of the configuration's ``seed`` outside a configuration.
    """
    p = _validate(dict(overrides or {}), step_schema(step), where or f"steps.{step}")
    if "seed" in p and p["seed"] is None:
        p["seed"] = int(seed if seed is not None else schema()["properties"]["seed"]["default"])
    return p


def section_params(section: str, overrides: Mapping[str, Any] | None = None) -> dict:
    """A top-level section (e.g. ``body``): ``overrides`` validated, defaults filled."""
    props = schema()["properties"]
    if section not in props or section == "steps":
        raise ConfigError(f"unknown configuration section {section!r}")
    sub = {k: v for k, v in props[section].items() if k != "default"}
    return _validate(dict(overrides or {}), sub, section)


def dataset_step_params(config: Mapping[str, Any], step: str, dataset: str, where: str = "config") -> dict:
    """Resolved parameters of ``step`` for ``dataset``: dataset overrides merged over ``steps.<step>``.

    A step ``seed`` left null takes the configuration's global ``seed``.
    """
    base = dict(config.get("steps", {}).get(step, {}))
    ds = next((d for d in config.get("datasets", []) if d["name"] == dataset), None)
    if ds is None:
        raise ConfigError(f"no dataset named {dataset!r} in the configuration")
    merged = _deep_merge(base, ds.get("steps", {}).get(step, {}))
    return step_params(step, merged, where=f"{where}: datasets[{dataset}].steps.{step}", seed=config.get("seed"))


def _deep_merge(a: Mapping[str, Any], b: Mapping[str, Any]) -> dict:
    out = dict(a)
    for k, v in b.items():
        out[k] = _deep_merge(out[k], v) if isinstance(v, Mapping) and isinstance(out.get(k), Mapping) else v
    return out


PARAMS_FILE_SUFFIXES = (".json", ".yaml", ".yml")
JSON_OPTION = "inline JSON, or a JSON/YAML file (@path, or a path ending in .json/.yaml/.yml)"  # the help of every JSON option


def parse_params_arg(text: str | None, option: str = "--params") -> dict:
    """The value of a JSON option of the CLI (``--params``, ``--body``, ``--priors``, ``--spec``...):
    an inline JSON object, or a JSON/YAML file given as ``@path`` or as a path ending in
    .json/.yaml/.yml. ``option`` names the option in error messages."""
    if not text:
        return {}
    path = Path(text[1:]) if text.startswith("@") else Path(text) if text.lower().endswith(PARAMS_FILE_SUFFIXES) else None
    if path is not None:
        out = read_yaml(path, f"{option} file", ConfigError) or {}  # YAML reads JSON too
        where = f"{option}: {path}"
    else:
        try:
            out = json.loads(text)
        except json.JSONDecodeError as e:
            raise ConfigError(f"{option} is not valid JSON: {e}") from None
        where = option
    if not isinstance(out, dict):
        raise ConfigError(f"{where} must be a JSON object (a mapping), got {type(out).__name__}")
    return out
