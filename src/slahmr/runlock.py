"""Snakemake's working-directory lock after a hard kill, released without ``--unlock`` by hand.

Snakemake 9 locks a working directory with plain files under ``.snakemake/locks/`` and removes
them when it exits. A run killed with SIGKILL (or a lost login node) cannot remove them, and the
next run stops with "Directory cannot be locked" until ``snakemake --unlock``: Snakemake has no
way to tell a stale lock from a live one (the files hold no process id), and neither
``--rerun-incomplete`` nor a profile setting changes that (``--nolock`` would drop the protection
against two runs writing the same files).

This module gives the workflow that missing bit: every main ``snakemake`` process of this
workflow holds an OS lock (``flock``) on ``.snakemake/slahmr-run.lock`` for its whole life; the
kernel drops it when the process dies, however it dies. A run that gets that lock knows that no
other run of this workflow is alive in the directory, so any Snakemake lock files there are stale,
and removes them (logged) before Snakemake checks its lock. A run that does not get it leaves
everything to Snakemake (which then refuses to run beside a live run on the same files, as usual).
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

LOCK_NAME = "slahmr-run.lock"
_held: dict[str, object] = {}  # folder -> the open lock file (kept open: the lock lives with the process)


def release_stale_locks(workdir: str | os.PathLike = ".") -> list[Path]:
    """Take this process's run lock in ``workdir/.snakemake``; when it is free, remove stale Snakemake locks.

    Returns the lock files removed ([] when another run of this workflow holds the run lock, when
    there were none, or when ``flock`` is not available). Idempotent within one process.
    """
    meta = Path(workdir).resolve() / ".snakemake"
    key = str(meta)
    if key in _held:
        return []
    try:
        import fcntl  # lazy: POSIX only: without fcntl no lock is taken

        meta.mkdir(parents=True, exist_ok=True)
        f = open(meta / LOCK_NAME, "a")
    except (ImportError, OSError):
        return []
    try:
        fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:  # another live run of this workflow: its locks are real
        f.close()
        return []
    _held[key] = f
    locks = meta / "locks"
    stale = sorted(locks.glob("*.lock")) if locks.is_dir() else []
    for p in stale:
        p.unlink(missing_ok=True)
    if stale:
        print(f"slahmr: removed {len(stale)} stale Snakemake lock file(s) in {locks} (left by a killed run)", file=sys.stderr)
    return stale
