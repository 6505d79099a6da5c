"""Injected faults: a broken sequence among good ones, names that would escape their folder,
damaged inputs, messages for configuration mistakes. Each test failed before its fix (issue 21)."""

import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from conftest import REPO, write_images, write_video
from slahmr import ConfigError, InputError
from slahmr.cli import main
from slahmr.config import validate_config
from slahmr.pipeline import Plan

SNAKEMAKE = [sys.executable, "-m", "snakemake"]


def _write_config(tmp_path: Path, datasets: list[dict], **extra) -> Path:
    cfg = {"work_dir": str(tmp_path / "work"), "results_dir": str(tmp_path / "results"), "datasets": datasets, **extra}
    p = tmp_path / "config.yaml"
    p.write_text(yaml.safe_dump(cfg))
    return p


def _smk(cfg: Path, *args: str, cores: str = "2") -> subprocess.CompletedProcess:
    """A plain `snakemake` in the checkout, as a user types it: the default profile applies."""
    return subprocess.run([*SNAKEMAKE, "--cores", cores, "--configfile", str(cfg), *args], cwd=REPO,
                          capture_output=True, text=True)


# ---- the default profile ---------------------------------------------------------------------


def test_fault_default_profile_keeps_going_past_a_broken_sequence(tmp_path):
    vids = tmp_path / "videos"
    write_video(vids / "good.mp4", n=8)
    (vids / "broken.mp4").write_bytes(b"\x00" * 100)
    cfg = _write_config(tmp_path, [{"name": "v", "type": "video", "root": str(vids)}])
    run = _smk(cfg, "--until", "frames")  # no --keep-going: the profile says so
    assert "profiles/default" in run.stderr  # Snakemake reports the workflow profile it uses
    assert run.returncode != 0
    assert (tmp_path / "work" / "v" / "good" / "frames.h5").is_file(), run.stderr[-2000:]
    assert not (tmp_path / "work" / "v" / "broken" / "frames.h5").exists()


# ---- names that escape their folder ------------------------------------------------------------


def test_fault_dataset_name_dots_are_rejected():
    for bad in ("..", ".", ".hidden", "a/b"):
        with pytest.raises(ConfigError, match=r"datasets\.0\.name"):
            validate_config({"datasets": [{"name": bad, "type": "video", "root": "."}]})


def test_fault_sequence_names_cannot_escape_and_do_not_merge(tmp_path):
    root = tmp_path / "videos"
    write_video(root / "...mp4", n=3)  # stem '..'
    with pytest.raises(InputError, match=r"sequence name '\.\.' cannot be a folder name"):
        Plan({"datasets": [{"name": "v", "type": "video", "root": str(root)}]}).sequences("v")
    (root / "...mp4").unlink()
    write_video(root / "a b.mp4", n=3)
    write_video(root / "a_b.mp4", n=3)
    with pytest.raises(InputError, match=r"a b\.mp4 and .*a_b\.mp4 both become sequence 'a_b'"):
        Plan({"datasets": [{"name": "v", "type": "video", "root": str(root)}]}).sequences("v")
    (root / "a_b.mp4").unlink()
    write_images(root / "a_b", 3)  # a folder and a video of one name: also ambiguous
    with pytest.raises(InputError, match="both become sequence 'a_b'"):
        Plan({"datasets": [{"name": "v", "type": "video", "root": str(root)}]}).sequences("v")


def test_fault_official_layout_images_win_over_the_same_video_only(tmp_path):
    root = tmp_path / "custom"
    write_video(root / "videos" / "dance.mp4", n=5)
    write_images(root / "images" / "dance", 4)
    seqs = Plan({"datasets": [{"name": "c", "type": "video", "root": str(root)}]}).sequences("c")
    assert [(s.name, s.frames.name) for s in seqs] == [("dance", "dance")]  # images/<seq>/ wins (documented)
    write_images(root / "images" / "dan ce", 4)
    write_video(root / "videos" / "dan_ce.mp4", n=5)
    with pytest.raises(InputError, match="both become sequence 'dan_ce'"):
        Plan({"datasets": [{"name": "c", "type": "video", "root": str(root)}]}).sequences("c")


# ---- messages ----------------------------------------------------------------------------------


def test_fault_config_error_is_one_line_with_did_you_mean(tmp_path):
    cfg = _write_config(tmp_path, [{"name": "v", "type": "video", "root": str(tmp_path)}], steps={"frames": {"fsp": 3}})
    run = _smk(cfg, "-n")
    out = run.stdout + run.stderr
    assert run.returncode != 0
    assert "steps.frames: unknown key 'fsp'; allowed: end, format, fps," in out and "did you mean 'fps'" in out
    assert "Failed validating" not in out and len(out.splitlines()) < 20, out  # no schema dump
    with pytest.raises(ConfigError, match=r"datasets\.0\.type: 'vidoe' is not one of .*did you mean 'video'"):
        validate_config({"datasets": [{"name": "v", "type": "vidoe", "root": "."}]})


def test_fault_empty_or_misplaced_dataset_root_says_so(tmp_path):
    empty = tmp_path / "empty"
    empty.mkdir()
    cfg = _write_config(tmp_path, [{"name": "v", "type": "video", "root": str(empty)}])
    run = _smk(cfg, "-n")
    out = run.stdout + run.stderr
    assert run.returncode != 0 and "no sequence found under" in out and "the folder is empty" in out, out
    imgs = write_images(tmp_path / "imgs", 3)
    with pytest.raises(InputError, match="holds images itself.*set root to its parent folder"):
        Plan({"datasets": [{"name": "v", "type": "video", "root": str(imgs)}]}).sequences("v")
    vid = write_video(tmp_path / "one.mp4", n=3)
    with pytest.raises(InputError, match="root .*one.mp4 is a file, not a folder"):
        Plan({"datasets": [{"name": "v", "type": "video", "root": str(vid)}]}).sequences("v")


def test_fault_schema_of_an_unknown_step_exits_non_zero(capsys):
    assert main(["schema", "--step", "nope"]) != 0
    assert "no artifact schema named 'nope'" in capsys.readouterr().err
    assert main(["schema", "--step", "frames"]) == 0
