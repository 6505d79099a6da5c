"""Small helpers shared by the steps: digests, atomic paths, progress reporting."""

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
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any, TypeVar

T = TypeVar("T")
log = logging.getLogger(__name__)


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


def _update_file(h: "hashlib._Hash", f: Path) -> None:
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
        import fcntl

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
        from tqdm import tqdm

        yield from tqdm(iterable, desc=desc, total=total, unit=unit, leave=False)
        return
    import time

    step = max(1, (total or 0) // 10)
    i, last = 0, time.monotonic()
    for i, item in enumerate(iterable, 1):
        if total and i % step == 0 and i < total and time.monotonic() - last > 5.0:
            log.info("%s: %d/%d %s", desc, i, total, unit)
            last = time.monotonic()
        yield item
