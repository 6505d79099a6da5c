"""The Snakemake workflow on a small video dataset: dry run, lint, run until frames, reruns."""

import re
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from conftest import REPO, write_images, write_video
from slahmr import ConfigError, InputError, artifacts
from slahmr.pipeline import Plan

SNAKEMAKE = [sys.executable, "-m", "snakemake"]


def _config(tmp_path: Path, **frames) -> Path:
    vids = tmp_path / "videos"
    write_video(vids / "walk.mp4", n=20)
    write_video(vids / "pan two.mp4", n=10)
    cfg = {
        "work_dir": str(tmp_path / "work"),
        "results_dir": str(tmp_path / "results"),
        "datasets": [{"name": "clips", "type": "video", "root": str(vids), "steps": {"frames": frames}}],
    }
    p = tmp_path / "config.yaml"
    p.write_text(yaml.safe_dump(cfg))
    return p


def _smk(cfg: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [*SNAKEMAKE, "--cores", "2", "--configfile", str(cfg), *args], cwd=REPO, capture_output=True, text=True
    )


def test_plan_discovers_sequences_and_paths(tmp_path):
    cfg = yaml.safe_load(_config(tmp_path).read_text())
    write_images(tmp_path / "videos" / "imgs", 3)
    plan = Plan(cfg)
    assert [s.name for s in plan.sequences("clips")] == ["imgs", "pan_two", "walk"]
    assert plan.sequence("clips", "imgs").n_frames == 3
    assert plan.targets("frames")[0].endswith("work/clips/imgs/frames.h5")
    assert plan.chunks("clips", "walk") == ["all"]
    assert plan.artifact("cameras", "clips", "walk", "all").endswith("clips/walk/all/cameras.h5")


def test_plan_official_video_layout(tmp_path):
    root = tmp_path / "custom"
    write_video(root / "videos" / "dance.mp4", n=5)
    write_images(root / "images" / "street", 4)
    (root / "slahmr" / "track_preds" / "street").mkdir(parents=True)
    plan = Plan({"datasets": [{"name": "c", "type": "video", "root": str(root)}]})
    seqs = {s.name: s for s in plan.sequences("c")}
    assert set(seqs) == {"dance", "street"}
    assert seqs["street"].frames.name == "street" and "track_preds" in seqs["street"].extra


def test_plan_errors(tmp_path):
    with pytest.raises(InputError, match="root folder .* not found"):
        Plan({"datasets": [{"name": "c", "type": "video", "root": str(tmp_path / "none")}]}).sequences("c")
    with pytest.raises(ConfigError, match="used twice"):
        Plan({"datasets": [{"name": "c", "type": "video", "root": "."}] * 2})


def test_lint_is_clean():
    r = subprocess.run([*SNAKEMAKE, "--lint"], cwd=REPO, capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "good condition" in r.stdout + r.stderr


def test_dry_run_then_frames_then_param_change_reruns(tmp_path):
    cfg = _config(tmp_path)
    dry = _smk(cfg, "-n", "--until", "frames")
    assert dry.returncode == 0, dry.stderr
    assert "frames" in dry.stdout and "2" in dry.stdout
    run = _smk(cfg, "--until", "frames")
    assert run.returncode == 0, run.stderr
    for seq, n in (("walk", 20), ("pan_two", 10)):
        art = artifacts.read(tmp_path / "work" / "clips" / seq / "frames.h5", "frames")
        assert art.dims["N"] == n
        assert (tmp_path / "work" / "logs" / "clips" / seq / "frames.log").is_file()
        assert (tmp_path / "work" / "benchmarks" / "clips" / seq / "frames.tsv").is_file()
    # nothing to do on a second run
    again = _smk(cfg, "-n", "--until", "frames")
    out = again.stdout + again.stderr
    assert "Nothing to be done" in out or re.search(r"total\s+0\b", out), out  # later steps are not built
    # a changed frames parameter reruns exactly the frames jobs
    cfg2 = _config(tmp_path, fps=10)
    changed = _smk(cfg2, "-n", "--until", "frames")
    assert changed.returncode == 0
    assert "params" in (changed.stdout + changed.stderr).lower()
    forced = _smk(cfg, "-n", "--forcerun", "frames", "--until", "frames")
    assert "frames" in forced.stdout


def test_bad_sequence_does_not_stop_the_others(tmp_path):
    cfg = _config(tmp_path)
    (tmp_path / "videos" / "broken.mp4").write_bytes(b"\x00" * 100)
    run = _smk(cfg, "--until", "frames", "--keep-going")
    assert run.returncode != 0
    assert (tmp_path / "work" / "clips" / "walk" / "frames.h5").is_file()
    assert not (tmp_path / "work" / "clips" / "broken" / "frames.h5").exists()
    log = (tmp_path / "work" / "logs" / "clips" / "broken" / "frames.log").read_text()
    assert "broken.mp4" in log and "cannot open the video" in log
