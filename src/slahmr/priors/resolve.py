"""The ``priors:`` configuration section: which files the stages load, and what may go together.

Settings (all strings):

* ``motion``: ``open`` (the project's HuMoR-architecture prior shipped with the package) or a
  path to a HuMoR checkpoint: the official ``best_model.pth`` or one written by
  :func:`slahmr.priors.humor.save_humor`;
* ``init_gmm``: ``open`` or a path to an initial-state GMM ``.npz`` (official ``prior_gmm.npz``
  or ours);
* ``pose``: ``gmm`` (the shipped open pose GMM), a path to a ``vposer_v1_0`` folder, or a path to
  a pose-GMM ``.npz``.

The official HuMoR checkpoint and initial-state GMM were trained on AMASS with SMPL-H joints;
their state (joints, the trans-to-root-joint offset) only means something for a body model with
SMPL-H's skeleton, so they are refused with the ``anny`` body backend (:func:`check_prior_body`).
Files this project writes record the body backends they were trained for.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from importlib import resources
from pathlib import Path
from typing import Any

from .. import ConfigError, InputError

OPEN = "open"
GMM = "gmm"
DEFAULTS = {"motion": OPEN, "init_gmm": OPEN, "pose": GMM}
# the shipped open priors (package data, written by `slahmr train-prior`)
OPEN_FILES = {"motion": "motion_prior.pt", "init_gmm": "init_state_gmm.npz", "pose": "pose_gmm.npz"}
TRAINING_RECORD = "training.json"  # written beside them: metadata, split, metrics, history
# body backends the official (AMASS / SMPL-H) files are valid for: SMPL-H exactly; SMPL shares its
# 22-joint body skeleton
OFFICIAL_BACKENDS = ("smplh", "smpl")
BODY_BACKENDS = ("anny", "smplh", "smpl")


def open_path(which: str) -> Path:
    """Where the shipped open prior ``which`` (motion / init_gmm / pose) lives in the package."""
    return Path(str(resources.files("slahmr").joinpath("assets", "priors", OPEN_FILES[which])))


def resolve_path(which: str, setting: str) -> Path:
    """The file a setting names (``open``/``gmm`` -> the shipped file)."""
    if setting in (OPEN, GMM):
        return open_path(which)
    return Path(setting).expanduser()


def prior_backends(which: str, setting: str) -> tuple[tuple[str, ...], str]:
    """Body backends a motion / init-GMM setting is valid for, and a description of the file.

    Official files (no slahmr ``meta``) -> :data:`OFFICIAL_BACKENDS`. A shipped open prior that is
    not there yet -> every backend (loading it later says it is missing).
    """
    path = resolve_path(which, setting)
    if setting == OPEN and not path.exists():
        return BODY_BACKENDS, "the open prior (not shipped yet)"
    record = path.with_name(TRAINING_RECORD)
    if setting == OPEN and record.is_file():  # the shipped record: no torch import for config validation
        backends = tuple(json.loads(record.read_text())["body_backends"])
        return backends, f"the open {which} prior {path} (trained for {list(backends)})"
    if which == "motion":
        from . import _io  # lazy: torch: config validation reads priors without it
        from .humor import checkpoint_info  # lazy: torch: config validation reads priors without it

        ckpt = _io.torch_load(path, mmap=True)
        if not isinstance(ckpt, Mapping):
            raise InputError(f"{path}: not a HuMoR checkpoint")
        info = checkpoint_info(ckpt)
        official, meta = info["official"], info["meta"]
    else:
        from ._io import read_npz  # lazy: torch: config validation reads priors without it

        _, meta = read_npz(path, ("weights", "means", "covariances"), "initial-state GMM")
        official = not meta
    if official:
        return OFFICIAL_BACKENDS, f"the official HuMoR {'checkpoint' if which == 'motion' else 'initial-state GMM'} {path} (SMPL-H joints)"
    return tuple(meta.get("body_backends", BODY_BACKENDS)), f"{path} (trained for {meta.get('body_backends', 'any backend')})"


def check_prior_body(priors: Mapping[str, Any], body_backend: str, where: str = "priors",
                     read_checkpoints: bool = True) -> None:
    """Refuse motion / init-state priors that do not fit the body backend.

    Args:
        priors: the ``priors`` section (missing keys take :data:`DEFAULTS`).
        body_backend: ``body.backend`` (anny, smplh or smpl).
        read_checkpoints: read a configured motion checkpoint to learn its backends. The
            configuration check passes False (it never opens a checkpoint: a dry run must not
            unpickle anything); the fit steps check it when they load the priors.
    Raises:
        ConfigError, e.g. for the official HuMoR checkpoint with the anny backend.
    """
    if body_backend not in BODY_BACKENDS:
        raise ConfigError(f"body.backend: {body_backend!r} is not one of {list(BODY_BACKENDS)}")
    for which in ("motion", "init_gmm"):
        setting = priors.get(which, DEFAULTS[which])
        if which == "motion" and setting != OPEN and not read_checkpoints:
            continue
        try:
            backends, desc = prior_backends(which, setting)
        except InputError as e:
            raise ConfigError(f"{where}.{which}: {e}") from None
        if body_backend not in backends:
            raise ConfigError(
                f"{where}.{which}: {desc} is valid only with body.backend in {list(backends)}, not {body_backend!r}. "
                f"Use body.backend: smplh with the official SMPL-H model, or {where}.{which}: open with anny."
            )


def check_priors(priors: Mapping[str, Any], body_backend: str = "anny", where: str = "priors",
                 read_checkpoints: bool = True) -> None:
    """Validate the ``priors`` section beyond the schema: given paths exist, and fit the backend
    (a configured motion checkpoint only with ``read_checkpoints``: :func:`check_prior_body`)."""
    for which, setting in priors.items():
        if which not in DEFAULTS:
            continue
        if setting in (OPEN, GMM):
            if (setting == GMM) != (which == "pose"):
                raise ConfigError(f"{where}.{which}: {setting!r} is not a choice here (use {DEFAULTS[which]!r} or a path)")
            continue
        path = Path(setting).expanduser()
        if not path.exists():
            raise ConfigError(f"{where}.{which}: {path} does not exist")
        if which == "pose" and not path.is_dir() and path.suffix != ".npz":
            raise ConfigError(f"{where}.pose: {path} is neither a vposer_v1_0 folder nor a pose-GMM .npz")
    check_prior_body(priors, body_backend, where, read_checkpoints)


# ---------------------------------------------------------------------------------------------
# loading by setting


def _existing(which: str, setting: str) -> Path:
    path = resolve_path(which, setting)
    if not path.exists():
        if setting in (OPEN, GMM):
            raise InputError(f"the open {which} prior is not in this installation ({path}); train it with `slahmr train-prior` or configure priors.{which}")
        raise InputError(f"{path}: priors.{which} file not found")
    return path


def load_motion_prior(setting: str = OPEN):
    """The HuMoR model of a ``priors.motion`` setting: ``(model, info)`` (see :func:`~slahmr.priors.humor.load_humor`)."""
    from .humor import load_humor  # lazy: torch: config validation reads priors without it

    return load_humor(_existing("motion", setting))


def load_init_prior(setting: str = OPEN):
    """The initial-state GMM of a ``priors.init_gmm`` setting: ``(gmm, meta)``."""
    from .gmm import load_init_gmm  # lazy: torch: config validation reads priors without it

    return load_init_gmm(_existing("init_gmm", setting))


def load_pose_prior(setting: str = GMM):
    """The :class:`~slahmr.priors.pose.PosePrior` of a ``priors.pose`` setting."""
    from .pose import VPoserPrior, load_pose_gmm  # lazy: torch: config validation reads priors without it
    from .vposer import load_vposer  # lazy: torch: config validation reads priors without it

    path = _existing("pose", setting)
    if path.is_dir():
        return VPoserPrior(load_vposer(path))
    return load_pose_gmm(path)
