"""Kill and resume: a run SIGKILLed mid-SfM and mid-stage-3, rerun with the same command (no
``--unlock`` by hand), ends with the same table as an uninterrupted run; stale Snakemake locks."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from conftest import REPO
from slahmr.runlock import release_stale_locks

SPEC = {"name": "one", "frames": 30, "people": 1, "camera": "walk", "clips": ["dataset-2_walk_normal_006"],
        "width": 320, "height": 240, "seed": 1}


def _config(tmp_path: Path, name: str) -> tuple[Path, Path]:
    work = tmp_path / name
    cfg = {"work_dir": str(work / "work"), "results_dir": str(work / "results"),
           "datasets": [{"name": "tiny", "type": "synth", "root": str(work / "synth"),
                         "options": {"preset": "none", "specs": [SPEC]}, "steps": {"tracks": {"min_length": 5}}}],
           "steps": {"fit": {"stage3": {"mode": "fast"}}}}
    p = tmp_path / f"{name}.yaml"
    p.write_text(yaml.safe_dump(cfg))
    return p, work


def _cmd(cfg: Path, work: Path) -> list[str]:
    # the report's table is the target (the exports' overlay videos would only add minutes)
    return [sys.executable, "-m", "snakemake", str(work / "results" / "tiny" / "metrics.md"), "--cores", "2", "--configfile", str(cfg)]


def _kill_when(cmd: list[str], ready, what: str, timeout: float = 600) -> None:
    """Start ``cmd``, SIGKILL its whole process group as soon as ``ready()`` holds."""
    p = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    deadline = time.time() + timeout
    try:
        while not ready():
            if p.poll() is not None:
                raise AssertionError(f"the run ended (rc {p.returncode}) before {what}")
            if time.time() > deadline:
                raise AssertionError(f"no {what} within {timeout} s")
            time.sleep(0.1)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
        p.wait()


@pytest.mark.slow
def test_resume_after_sigkill_mid_sfm_and_mid_stage3_gives_the_same_table(tmp_path):
    cfg_a, a = _config(tmp_path, "uninterrupted")
    run = subprocess.run(_cmd(cfg_a, a), cwd=REPO, capture_output=True, text=True)
    assert run.returncode == 0, run.stderr[-3000:]
    cfg_b, b = _config(tmp_path, "killed")
    chunk = b / "work" / "tiny" / "one" / "shot-0"
    _kill_when(_cmd(cfg_b, b), lambda: any(chunk.glob(".cameras-colmap-*/*")), "SfM running")  # COLMAP's work folder
    assert not (chunk / "cameras.h5").exists()
    log3 = b / "work" / "logs" / "tiny" / "one" / "shot-0" / "stage3.log"
    _kill_when(_cmd(cfg_b, b), lambda: log3.is_file() and "1 tracks x 30 frames" in log3.read_text(), "stage 3 running")
    assert (chunk / "stage2.h5").is_file() and not (chunk / "stage3.h5").exists()
    run = subprocess.run(_cmd(cfg_b, b), cwd=REPO, capture_output=True, text=True)  # the same command, nothing by hand
    assert run.returncode == 0, run.stderr[-3000:]
    assert "stale Snakemake lock" in run.stderr and "IncompleteFilesException" not in run.stderr
    table = lambda w: (w / "results" / "tiny" / "metrics.csv").read_text()  # noqa: E731
    assert table(b) == table(a)


def test_resume_stale_locks_are_removed_only_when_no_run_is_alive(tmp_path):
    locks = tmp_path / ".snakemake" / "locks"
    locks.mkdir(parents=True)
    (locks / "0.input.lock").write_text("x\n")
    holder = subprocess.Popen([sys.executable, "-c", "import sys, time; from slahmr.runlock import release_stale_locks; "
                               "release_stale_locks(sys.argv[1]); print('held', flush=True); time.sleep(60)", str(tmp_path)],
                              stdout=subprocess.PIPE, text=True, env=dict(os.environ, PYTHONPATH=str(REPO / "src")))
    try:
        assert holder.stdout.readline().strip() == "held"  # a live run: it removed the stale lock first
        (locks / "0.input.lock").write_text("x\n")  # ... and now holds a real one
        probe = [sys.executable, "-c", "import sys; from slahmr.runlock import release_stale_locks; "
                 "print(len(release_stale_locks(sys.argv[1])))", str(tmp_path)]
        env = dict(os.environ, PYTHONPATH=str(REPO / "src"))
        assert subprocess.run(probe, capture_output=True, text=True, env=env).stdout.strip() == "0"
        assert (locks / "0.input.lock").is_file()
    finally:
        holder.kill()  # SIGKILL: the kernel drops its flock
        holder.wait()
    assert [p.name for p in release_stale_locks(tmp_path)] == ["0.input.lock"]
    assert not (locks / "0.input.lock").exists()
