"""Every benchmark script still runs: they reach into the package's internals and would rot silently.

Each ``bench/*.py`` with a command line must import and print its help (its imports at the top
resolve), every helper module of bench/ must import, and ``bench/optim.py`` runs stages 1-2 end
to end on a tiny problem and prints its result lines.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SCRIPTS = sorted(p for p in (REPO / "bench").glob("*.py") if "argparse" in p.read_text())
LIBRARY = [p for p in (REPO / "bench").glob("*.py") if p not in SCRIPTS]  # helpers other scripts import


def _run(args, timeout=600):
    env = {**os.environ, "PYTHONPATH": str(REPO / "src") + os.pathsep + os.environ.get("PYTHONPATH", ""), "OMP_NUM_THREADS": "1"}
    return subprocess.run([sys.executable, *map(str, args)], capture_output=True, text=True, cwd=REPO, env=env, timeout=timeout)


@pytest.mark.parametrize("script", SCRIPTS, ids=lambda p: p.name)
def test_bench_script_imports_and_prints_help(script):
    r = _run([script, "--help"])
    assert r.returncode == 0, r.stderr[-2000:]
    assert "usage:" in r.stdout


@pytest.mark.parametrize("module", LIBRARY, ids=lambda p: p.name)
def test_bench_helper_module_imports(module):
    r = _run(["-c", f"import sys; sys.path.insert(0, 'bench'); import {module.stem}"])
    assert r.returncode == 0, r.stderr[-2000:]


def test_bench_optim_runs_on_a_tiny_problem():
    r = _run(["bench/optim.py", "--stages", "1,2", "--people", "1", "--frames", "12"])
    assert r.returncode == 0, r.stderr[-2000:]
    lines = dict(line.split("=", 1) for line in r.stdout.split() if "=" in line)
    assert float(lines["seconds"]) > 0 and float(lines["w_mpjpe_mm"]) >= 0
