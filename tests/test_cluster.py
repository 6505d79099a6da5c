"""A cluster run: every job submitted through snakemake-executor-plugin-cluster-generic to a local
"scheduler" (each job a separate background process) gives the same artifacts as a local run."""

import os
import subprocess
import sys

import pytest
import yaml

from conftest import REPO
from datafixtures import TruthTrack, image_names, write_frames, write_track_preds_tree
from slahmr import artifacts

pytest.importorskip("snakemake_executor_plugin_cluster_generic")

SUBMIT = """#!/bin/sh
# a local scheduler: run the job script in the background, print its process id as the job id
log="{logs}/job-$$-$(date +%s%N).log"
nohup "$@" > "$log" 2>&1 &
echo $!
"""


def _dataset(tmp_path, work: str) -> tuple:
    root = tmp_path / "custom"
    if not root.exists():
        for seq, n in (("street", 24), ("park", 26)):
            names = image_names(n)
            write_frames(root / "images" / seq, names)
            write_track_preds_tree(root / "slahmr" / "track_preds" / seq, names, [TruthTrack(1, list(range(1, n - 1)))])
    cfg = tmp_path / f"{work}.yaml"
    cfg.write_text(yaml.safe_dump({"work_dir": str(tmp_path / work), "results_dir": str(tmp_path / f"results-{work}"),
                                   "datasets": [{"name": "c", "type": "video", "root": str(root)}]}))
    return cfg, tmp_path / work


@pytest.mark.slow
def test_cluster_generic_executor_gives_the_local_artifacts(tmp_path):
    logs = tmp_path / "cluster-logs"
    logs.mkdir()
    submit = tmp_path / "submit.sh"
    submit.write_text(SUBMIT.format(logs=logs))
    submit.chmod(0o755)
    base = [sys.executable, "-m", "snakemake", "--until", "keypoints"]
    cfg_local, local = _dataset(tmp_path, "local")
    run = subprocess.run([*base, "--cores", "2", "--configfile", str(cfg_local)], cwd=REPO, capture_output=True, text=True)
    assert run.returncode == 0, run.stderr[-3000:]
    cfg_cluster, cluster = _dataset(tmp_path, "cluster")
    env = dict(os.environ, PYTHONPATH=str(REPO / "src"))  # the jobs import this checkout's package
    run = subprocess.run([*base, "--executor", "cluster-generic", "--cluster-generic-submit-cmd", str(submit),
                          "--jobs", "4", "--latency-wait", "30", "--configfile", str(cfg_cluster)],
                         cwd=REPO, capture_output=True, text=True, env=env, timeout=900)
    job_logs = "\n".join(p.read_text()[-1500:] for p in logs.glob("*.log"))
    assert run.returncode == 0, run.stderr[-3000:] + job_logs
    assert len(list(logs.glob("*.log"))) == 6  # frames, tracks and keypoints of two sequences: one process each
    for seq in ("street", "park"):
        for step in ("frames", "tracks", "keypoints"):
            a = artifacts.read(local / "c" / seq / f"{step}.h5", step)
            b = artifacts.read(cluster / "c" / seq / f"{step}.h5", step)
            assert a.content_digest == b.content_digest, (seq, step)


def test_cluster_conda_env_installs_this_checkout(tmp_path, monkeypatch):
    """--use-conda: Snakemake creates the environment from a copy of envs/slahmr.yaml in
    .snakemake/conda/<hash>.yaml, and conda hands the pip lines to pip from the copy's folder."""
    import shutil
    import tomllib

    from pip._internal.req.req_file import expand_env_variables  # pip's own ${VAR} expansion

    copy = tmp_path / "work" / ".snakemake" / "conda" / "8c1d0f2e.yaml"
    copy.parent.mkdir(parents=True)
    shutil.copy(REPO / "envs" / "slahmr.yaml", copy)
    pip = next(d["pip"] for d in yaml.safe_load(copy.read_text())["dependencies"] if isinstance(d, dict))
    (editable,) = [line for line in pip if line.startswith("-e")]
    # the workflow sets SLAHMR_ROOT to its own folder before any environment is created
    assert "os.environ.update(SLAHMR_ROOT=workflow.basedir)" in (REPO / "workflow" / "rules" / "common.smk").read_text()
    monkeypatch.setenv("SLAHMR_ROOT", str(REPO))
    (_, line), = expand_env_variables([(1, editable)])
    target = (copy.parent / line.split(maxsplit=1)[1]).resolve()  # a relative path: against the copy's folder
    assert target == REPO.resolve()  # before: `-e ..` -> work/.snakemake
    assert tomllib.loads((target / "pyproject.toml").read_text())["project"]["name"] == "slahmr"
