"""Small helpers shared by the steps: digests, atomic paths, progress reporting, reading ``.npz`` files."""

from __future__ import annotations

import contextlib
import glob
import hashlib
import json
import logging
import os
import shutil
import sys
import tempfile
import time
import zipfile
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
from threadpoolctl import threadpool_limits

from . import InputError

T = TypeVar("T")
log = logging.getLogger(__name__)


def single_threaded_blas():
    """Context manager: NumPy/SciPy's BLAS and LAPACK on one thread inside it.

    Multi-threaded BLAS splits blocked factorisations (Cholesky, triangular solves) differently
    for different thread counts, so the rounding — and with it every later optimisation step —
    would depend on ``OMP_NUM_THREADS`` / ``OPENBLAS_NUM_THREADS`` of the caller's environment
    (measured: the 138-dimensional initial-state GMM's precision factors moved by 1.7e-7 and
    stage 3 took another L-BFGS path). Wrap linear algebra whose results must be reproducible.
    """
    return threadpool_limits(limits=1, user_api="blas")


def canonical_json(obj: Any) -> str:
    """JSON with sorted keys and no whitespace: the text that config digests are taken of."""
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), default=_json_default)


def _json_default(o: Any) -> Any:
    if isinstance(o, Path):
        return str(o)
    if hasattr(o, "tolist"):
        return o.tolist()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def digest_obj(obj: Any) -> str:
    """sha256 of the canonical JSON of ``obj`` (hex, first 16 characters)."""
    return hashlib.sha256(canonical_json(obj).encode()).hexdigest()[:16]


def digest_path(path: str | os.PathLike) -> str:
    """sha256 of a file's bytes, or of a folder's sorted file names and bytes (hex, 16 chars)."""
    path = Path(path)
    h = hashlib.sha256()
    if path.is_dir():
        for f in sorted(p for p in path.rglob("*") if p.is_file()):
            h.update(str(f.relative_to(path)).encode())
            _update_file(h, f)
    else:
        _update_file(h, path)
    return h.hexdigest()[:16]


def _update_file(h: hashlib._Hash, f: Path) -> None:
    with open(f, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)


def umask() -> int:
    """The process's file-creation mask."""
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_dir(final: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary folder beside ``final``; on success it replaces ``final``.

    On any exception the temporary folder is removed and ``final`` is left as it was. Temporary
    folders of ``final`` that a killed process left (``.<name>.tmp-*``) are removed first: a
    folder has one writer at a time (Snakemake runs one job per output). The folder gets the
    ordinary permissions (``0777 & ~umask``), not ``mkdtemp``'s 0700.
    """
    final = Path(final)
    final.parent.mkdir(parents=True, exist_ok=True)
    for stale in final.parent.glob(f".{glob.escape(final.name)}.tmp-*"):
        if stale.is_dir():
            log.info("removing %s, left by an interrupted run", stale)
            shutil.rmtree(stale, ignore_errors=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{final.name}.tmp-", dir=final.parent))
    os.chmod(tmp, 0o777 & ~umask())
    try:
        yield tmp
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    if final.exists():
        shutil.rmtree(final)
    os.replace(tmp, final)


@contextlib.contextmanager
def file_lock(path: str | os.PathLike) -> Iterator[None]:
    """Hold an exclusive advisory lock on ``path`` (created if missing) while the block runs.

    POSIX ``flock``: other processes taking the same lock wait. Where it is not available (or the
    folder is not writable) the block runs unlocked.
    """
    try:
        import fcntl  # lazy: POSIX only: without fcntl the block runs unlocked

        Path(path).parent.mkdir(parents=True, exist_ok=True)
        f = open(path, "a")
    except (ImportError, OSError):
        yield
        return
    with f:
        fcntl.flock(f, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


def progress(iterable: Iterable[T], desc: str, total: int | None = None, unit: str = "it") -> Iterator[T]:
    """A tqdm bar on an interactive terminal; a log line every ~10 % otherwise (rule logs stay short)."""
    if sys.stderr.isatty():
        from tqdm import tqdm  # lazy: tqdm only on an interactive terminal

        yield from tqdm(iterable, desc=desc, total=total, unit=unit, leave=False)
        return
    step = max(1, (total or 0) // 10)
    i, last = 0, time.monotonic()
    for i, item in enumerate(iterable, 1):
        if total and i % step == 0 and i < total and time.monotonic() - last > 5.0:
            log.info("%s: %d/%d %s", desc, i, total, unit)
            last = time.monotonic()
        yield item


def load_npz(path: str | os.PathLike, what: str, error: type[Exception] | None = None) -> dict[str, Any]:
    """Every array of an ``.npz`` file (no pickles), read into memory.

    Raises:
        ``error`` (default :class:`~slahmr.InputError`) naming the file and ``what`` it should be
        when it is missing or not a readable ``.npz``.
    """
    error = error or InputError
    path = Path(path)
    if not path.is_file():
        raise error(f"{path}: {what} file not found")
    try:
        with np.load(path, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as e:  # a cut file is not a zip any more
        raise error(f"{path}: not a readable .npz file ({e})") from None
