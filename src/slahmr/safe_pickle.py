"""Reading Python pickles without running their code.

A pickle names the functions that rebuild its objects, and loading it calls them: any pickle can
run any code (``exec``, ``os.system``, or less obvious ones such as NumPy's
``numpy.testing._private.utils.runstring``). The pickles slahmr reads that only need arrays
(SMPL model files, 3DPW sequence files, EgoBody SMPL-X fits) go through
:class:`RestrictedUnpickler`, which builds only the exact globals of an allow-list
(:data:`NUMPY_GLOBALS`: arrays, dtypes and scalars; plain containers) and refuses everything
else, naming it. PyTorch checkpoints are read with ``torch.load(weights_only=True)``, PyTorch's
own restricted unpickler (:func:`slahmr.priors._io.torch_load`).

A file that needs more is refused unless the user opts in: ``trust_pickles: true`` in the
configuration (the workflow passes it to its jobs as ``SLAHMR_TRUST_PICKLES=1``), or that
variable set by hand for a ``slahmr`` command; :func:`trusted` reads it. PHALP / 4D-Humans
joblib pkls are the exception: their format needs full unpickling, so they are read only by the
tracks and keypoints steps (never while the workflow is planned, validated or dry-run).
"""

from __future__ import annotations

import os
import pickle
from collections.abc import Callable
from pathlib import Path
from typing import Any

from . import InputError

TRUST_ENV = "SLAHMR_TRUST_PICKLES"

# (module, name) pairs that build arrays, dtypes and scalars, under NumPy 1 and 2 module names
NUMPY_GLOBALS: frozenset[tuple[str, str]] = frozenset(
    [("numpy", "ndarray"), ("numpy", "dtype")]
    + [(m, n) for m in ("numpy.core.multiarray", "numpy._core.multiarray") for n in ("_reconstruct", "scalar")]
    + [(m, "_frombuffer") for m in ("numpy.core.numeric", "numpy._core.numeric")]
    + [("copy_reg", "_reconstructor"), ("copyreg", "_reconstructor"), ("_codecs", "encode")]
    + [(m, n) for m in ("builtins", "__builtin__")
       for n in ("object", "set", "frozenset", "dict", "list", "tuple", "slice", "complex", "bytearray")]
)


def trusted() -> bool:
    """Whether the user opted in to full unpickling (``SLAHMR_TRUST_PICKLES`` set and not 0/false/no)."""
    return os.environ.get(TRUST_ENV, "").strip().lower() not in ("", "0", "false", "no")


def refusal(path: str | os.PathLike, what: str, detail: str, can_trust: bool = True) -> str:
    """The message for a pickle refused by a restricted unpickler: the file, what it holds, the opt-in."""
    msg = f"{path}: this {what} holds {detail}, which slahmr does not unpickle (loading it could run code)"
    if not can_trust:
        return msg + f"; a {what} is read while the workflow is planned, so it is never fully unpickled"
    return msg + f"; if you trust the file, set trust_pickles: true in the configuration (or {TRUST_ENV}=1 for a slahmr command)"


class Refused(pickle.UnpicklingError):
    """A global outside the allow-list; ``name`` is ``module.name``."""

    def __init__(self, name: str):
        super().__init__(name)
        self.name = name


class RestrictedUnpickler(pickle.Unpickler):
    """An unpickler that builds only the ``allowed`` (module, name) globals.

    ``stand_in(module, name)`` may return a class to use instead of a global (e.g. a stand-in for
    chumpy objects in SMPL files); return None to fall through to the allow-list.
    """

    def __init__(self, file, allowed: frozenset[tuple[str, str]] = NUMPY_GLOBALS,
                 stand_in: Callable[[str, str], type | None] | None = None, **kwargs):
        super().__init__(file, **kwargs)
        self.allowed, self.stand_in = allowed, stand_in

    def find_class(self, module: str, name: str):
        if self.stand_in is not None and (cls := self.stand_in(module, name)) is not None:
            return cls
        if (module, name) in self.allowed:
            return super().find_class(module, name)
        raise Refused(f"{module}.{name}")


def load(path: str | os.PathLike, what: str, allowed: frozenset[tuple[str, str]] = NUMPY_GLOBALS,
         stand_in: Callable[[str, str], type | None] | None = None, encoding: str = "latin1",
         trust: bool | None = None) -> Any:
    """The object in the pickle at ``path``, built by :class:`RestrictedUnpickler`.

    Args:
        what: what the file is, for messages ("3DPW sequence file").
        trust: allow full unpickling when the restricted one refuses a global; None reads
            :func:`trusted` (False: never, e.g. for files read while the workflow is planned).
    Raises:
        InputError: missing or unreadable file, or a refused global without the opt-in (naming the
        file and the global).
    """
    path = Path(path)
    try:
        with open(path, "rb") as f:
            try:
                return RestrictedUnpickler(f, allowed, stand_in, encoding=encoding).load()
            except Refused as e:
                if not (trusted() if trust is None else trust):
                    raise InputError(refusal(path, what, e.name, can_trust=trust is None)) from None
                f.seek(0)
                return pickle.load(f, encoding=encoding)
    except FileNotFoundError:
        raise InputError(f"{path}: {what} not found") from None
    except InputError:
        raise
    except (OSError, EOFError, ValueError, pickle.UnpicklingError, AttributeError, ImportError, TypeError,
            KeyError, IndexError) as e:
        raise InputError(f"{path}: not a readable {what} ({type(e).__name__}: {e})") from None
