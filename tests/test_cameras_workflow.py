"""The cameras rule in the workflow: planned per chunk, parameters and camera sources from the plan."""

import subprocess
import sys

import pytest
import yaml

from conftest import REPO, write_video
from slahmr import ConfigError
from slahmr.pipeline import Plan


def _cfg(tmp_path, cameras=None):
    vids = tmp_path / "videos"
    write_video(vids / "walk.mp4", n=12)
    return {
        "work_dir": str(tmp_path / "work"),
        "results_dir": str(tmp_path / "results"),
        "datasets": [{"name": "clips", "type": "video", "root": str(vids), "steps": {"cameras": cameras or {}}}],
    }


def test_plan_fills_camera_source_placeholders(tmp_path):
    plan = Plan(_cfg(tmp_path, {"method": "droid", "source": "/data/{dataset}/{seq}/{chunk}/cameras.npz"}))
    p = plan.params("cameras", "clips", "walk", "0-100")
    assert p["source"] == "/data/clips/walk/0-100/cameras.npz"
    assert p["method"] == "droid" and p["stride"] is None and p["checks"]["rotation_share"] == 0.9
    assert Plan(_cfg(tmp_path)).params("cameras", "clips", "walk", "all")["source"] is None  # sfm needs none
    with pytest.raises(ConfigError, match="needs steps.cameras.source"):
        Plan(_cfg(tmp_path, {"method": "gt"})).params("cameras", "clips", "walk", "all")
    with pytest.raises(ConfigError, match="placeholder"):
        Plan(_cfg(tmp_path, {"method": "gt", "source": "/x/{sequence}.npz"})).params("cameras", "clips", "walk", "all")
    with pytest.raises(ConfigError, match="method"):
        Plan(_cfg(tmp_path, {"method": "colmap"})).params("cameras", "clips", "walk", "all")


def test_dataset_intrinsics_are_held_fixed_by_sfm(tmp_path):
    import numpy as np

    from slahmr.datasets import Intrinsics

    plan = Plan(_cfg(tmp_path))
    plan.intrinsics = lambda d, s: Intrinsics(np.array([[1000.0, 1001.0, 960.0, 540.0], [1002.0, 1003.0, 960.0, 540.0]]), "test")
    p = plan.params("cameras", "clips", "walk", "all")
    assert p["intrins"] == [1001.0, 1002.0, 960.0, 540.0] and p["intrins_units"] == "source"  # median of the rows
    plan = Plan(_cfg(tmp_path, {"intrins": [500.0, 500.0, 320.0, 240.0]}))
    plan.intrinsics = lambda d, s: Intrinsics(np.array([1000.0, 1000.0, 960.0, 540.0]), "test")
    assert plan.params("cameras", "clips", "walk", "all")["intrins"] == [500.0, 500.0, 320.0, 240.0]  # config wins


def test_dry_run_plans_one_cameras_job_per_chunk(tmp_path):
    cfg = tmp_path / "config.yaml"
    cfg.write_text(yaml.safe_dump(_cfg(tmp_path)))
    target = str(tmp_path / "work" / "clips" / "walk" / "all" / "cameras.h5")  # no tracker output: not a default target
    r = subprocess.run(
        [sys.executable, "-m", "snakemake", target, "-n", "--cores", "2", "-p", "--configfile", str(cfg)],
        cwd=REPO,
        capture_output=True,
        text=True,
    )
    assert r.returncode == 0, r.stdout + r.stderr
    out = r.stdout + r.stderr
    assert "work/clips/walk/all/cameras.h5" in out and "--chunk all" in out
    assert "--work-dir" in out and "clips/walk/all/colmap" in out
