"""Injected faults: a broken sequence among good ones, names that would escape their folder,
damaged inputs, messages for configuration mistakes. Each test failed before its fix (issue 21)."""

import re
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
    # the run's failures: sequence, step, error and log path (slahmr.failures, written by onerror)
    from slahmr.failures import read_csv

    (f,) = read_csv(tmp_path / "results" / "v" / "failures.csv")
    assert (f.sequence, f.chunk, f.step) == ("broken", "", "frames")
    assert "broken.mp4: cannot open the video" in f.error and f.log.endswith("logs/v/broken/frames.log")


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


# ---- damaged inputs ----------------------------------------------------------------------------


def _cut_avi(path: Path, n: int = 30) -> Path:
    import cv2

    from conftest import make_frame

    path.parent.mkdir(parents=True, exist_ok=True)
    vw = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 30.0, (160, 120))
    for i in range(n):
        vw.write(make_frame(i))
    vw.release()
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    return path


def test_fault_cut_video_fails_or_warns_by_setting(tmp_path, caplog):
    from slahmr.frames import extract_frames

    cut = _cut_avi(tmp_path / "cut.avi")
    with pytest.raises(InputError, match=r"cut\.avi: the container says 30 frames but only \d+ decode"):
        extract_frames(cut, tmp_path / "a" / "frames.h5")
    assert not (tmp_path / "a" / "frames.h5").exists()
    art = extract_frames(cut, tmp_path / "b" / "frames.h5", params={"truncated": "warn"})
    assert 0 < art.dims["N"] < 30 and "the container says 30 frames" in caplog.text
    # a selected range that ends early is not a truncation
    assert extract_frames(cut, tmp_path / "c" / "frames.h5", params={"end": 5}).dims["N"] == 5


def test_fault_cut_jpeg_in_an_image_folder_is_named(tmp_path):
    from slahmr.frames import extract_frames

    src = write_images(tmp_path / "imgs", 4, w=320, h=240)
    jpg = src / "img_2.jpg"
    jpg.write_bytes(jpg.read_bytes()[: jpg.stat().st_size // 3])
    with pytest.raises(InputError, match=r"img_2\.jpg: unreadable image \(damaged, truncated"):
        extract_frames(src, tmp_path / "out" / "frames.h5")


def test_fault_named_pipe_source_is_refused_not_read(tmp_path):
    import os

    from slahmr.frames import extract_frames
    from slahmr.tracks import import_tracks

    fifo = tmp_path / "clip.mp4"
    os.mkfifo(fifo)
    with pytest.raises(InputError, match=r"clip\.mp4: the video is a named pipe"):
        extract_frames(fifo, tmp_path / "out" / "frames.h5")  # before: blocked forever opening it
    frames = extract_frames(write_images(tmp_path / "imgs", 3), tmp_path / "w" / "frames.h5")
    os.mkfifo(tmp_path / "tracks.pkl")
    with pytest.raises(InputError, match=r"tracks\.pkl: the track source is a named pipe"):
        import_tracks(frames.path, tmp_path / "tracks.pkl", tmp_path / "w" / "tracks.h5")


def test_fault_output_path_that_is_a_folder_is_an_error(tmp_path, capsys):
    src = write_images(tmp_path / "imgs", 3)
    (tmp_path / "out.h5").mkdir()
    assert main(["frames", str(src), str(tmp_path / "out.h5")]) == 1  # before: an IsADirectoryError traceback
    assert "out.h5: the output path is a folder" in capsys.readouterr().err


@pytest.fixture
def track_seq(tmp_path):
    from datafixtures import TruthTrack, image_names, write_frames, write_track_preds_tree
    from slahmr.frames import extract_frames

    names = image_names(30)
    write_frames(tmp_path / "imgs", names)
    extract_frames(tmp_path / "imgs", tmp_path / "work" / "frames.h5")
    tp = write_track_preds_tree(tmp_path / "tp", names, [TruthTrack(1, list(range(2, 28)))])
    return tmp_path, tp


def _edit_json(path: Path, key: str, value) -> None:
    import json

    d = json.loads(path.read_text())
    d[key] = value
    path.write_text(json.dumps(d))


def test_fault_implausible_translations_name_the_input(track_seq):
    from slahmr.tracks import import_tracks

    tmp, tp = track_seq
    f = tp / "001" / "000010_smpl.json"
    _edit_json(f, "cam_trans", [0.0, 0.0, 1e300])  # before: reported against tracks.h5 (overflow on writing)
    with pytest.raises(InputError, match=r"000010_smpl\.json: track 001: cam_trans = \[0, 0, 1e\+300\] m is farther than"):
        import_tracks(tmp / "work" / "frames.h5", tp, tmp / "work" / "tracks.h5")
    _edit_json(f, "cam_trans", [0.1, 0.2, -2.0])  # before: stored
    with pytest.raises(InputError, match=r"000010_smpl\.json: track 001: cam_trans = .* a person behind the camera"):
        import_tracks(tmp / "work" / "frames.h5", tp, tmp / "work" / "tracks.h5")
    assert not (tmp / "work" / "tracks.h5").exists()


def test_fault_keypoint_confidences_above_one_are_clamped_with_a_warning(track_seq):
    import json

    import numpy as np

    from slahmr.keypoints import import_keypoints
    from slahmr.tracks import import_tracks

    tmp, tp = track_seq
    f = tp / "001" / "000011_keypoints.json"
    d = json.loads(f.read_text())
    d["people"][0]["pose_keypoints_2d"][0][2] = 7.5  # OpenPose slot 0 = the nose
    f.write_text(json.dumps(d))
    import_tracks(tmp / "work" / "frames.h5", tp, tmp / "work" / "tracks.h5")
    kp = import_keypoints(tmp / "work" / "tracks.h5", tmp / "work" / "frames.h5", tmp / "work" / "keypoints.h5")
    assert kp["keypoints"][..., 2].max() <= 1.0 and kp["keypoints"][0, 10, 0, 2] == 1.0  # before: 7.5 was stored
    warn = [w for w in kp.attrs["warnings"] if "outside [0, 1] clamped" in w]
    assert warn and "7.5" in warn[0] and "track 001, frame 10, joint 0" in warn[0]
    assert np.isfinite(kp["keypoints"]).all()


# ---- artifacts and digests ---------------------------------------------------------------------


def test_fault_tampered_artifact_fails_its_digest_in_every_reader_and_inspect(tmp_path, capsys):
    import h5py

    from slahmr import ArtifactError, artifacts
    from slahmr.frames import extract_frames

    out = tmp_path / "w" / "frames.h5"
    extract_frames(write_images(tmp_path / "imgs", 4), out)
    assert main(["inspect", str(out)]) == 0
    with h5py.File(out, "r+") as h:
        h["timestamp"][1] = 99.0  # same shape and dtype: only the digest can tell
    with pytest.raises(ArtifactError, match=r"frames\.h5: content digest \w+ differs from the recorded \w+.*--forcerun frames"):
        artifacts.read(out, "frames")
    capsys.readouterr()
    assert main(["inspect", str(out)]) == 1  # before: "valid"
    assert "differs from the recorded" in capsys.readouterr().err


def test_fault_damaged_artifact_says_how_to_rebuild(tmp_path):
    from slahmr import ArtifactError, artifacts
    from slahmr.frames import extract_frames

    out = tmp_path / "w" / "frames.h5"
    extract_frames(write_images(tmp_path / "imgs", 4), out)
    out.write_bytes(out.read_bytes()[:500])
    with pytest.raises(ArtifactError, match=r"frames\.h5: cannot open as HDF5 .*delete it and rerun .*--forcerun frames"):
        artifacts.read(out, "frames")


def test_fault_frames_pair_stays_consistent_when_writing_fails(tmp_path, monkeypatch):
    import os

    from slahmr import artifacts
    from slahmr.frames import extract_frames, frame_paths

    video = write_video(tmp_path / "clip.mp4", n=12)
    out = tmp_path / "w" / "frames.h5"
    extract_frames(video, out)

    def fail(*a, **k):
        raise OSError("disk full")

    monkeypatch.setattr(artifacts, "write", fail)
    with pytest.raises(OSError, match="disk full"):
        extract_frames(video, out, params={"end": 5})
    monkeypatch.undo()
    art = artifacts.read(out, "frames")  # before: frames.h5 (12 frames) beside the new frames/ (5)
    assert art.dims["N"] == len(os.listdir(tmp_path / "w" / "frames")) == 12
    assert all(p.is_file() for p in frame_paths(art))


def test_fault_stale_temporary_folders_are_cleaned_and_frames_folder_is_not_private(tmp_path):
    import os
    import stat

    from slahmr._util import umask
    from slahmr.frames import extract_frames

    work = tmp_path / "w"
    stale = work / ".frames.tmp-killed"
    stale.mkdir(parents=True)
    (stale / "000001.jpg").write_bytes(b"x")
    (work / ".frames.h5.abc.tmp").write_bytes(b"half")  # a killed writer's temporary artifact
    extract_frames(write_images(tmp_path / "imgs", 3), work / "frames.h5")
    assert sorted(p.name for p in work.iterdir()) == ["frames", "frames.h5"]
    assert stat.S_IMODE(os.stat(work / "frames").st_mode) == 0o777 & ~umask()  # before: 0700


def test_fault_track_preds_edited_in_place_reruns_tracks(tmp_path):
    import os
    import time

    from datafixtures import TruthTrack, image_names, write_frames, write_track_preds_tree

    root = tmp_path / "custom"
    names = image_names(24)
    write_frames(root / "images" / "street", names)
    tp = write_track_preds_tree(root / "slahmr" / "track_preds" / "street", names, [TruthTrack(1, list(range(1, 23)))])
    cfg = _write_config(tmp_path, [{"name": "c", "type": "video", "root": str(root)}])
    run = _smk(cfg, "--until", "tracks")
    assert run.returncode == 0, run.stderr[-2000:]
    assert re.search(r"total\s+0\b", _smk(cfg, "-n", "--until", "tracks").stdout)
    f = tp / "001" / "000005_smpl.json"
    _edit_json(f, "betas", [0.5] * 10)  # edited in place: the folder's mtime does not change
    later = time.time() + 5
    os.utime(f, (later, later))
    dry = _smk(cfg, "-n", "--until", "tracks")
    assert re.search(r"^tracks\s+1\b", dry.stdout, re.M), dry.stdout[-2000:]  # before: nothing to do


def test_fault_cut_ground_truth_file_is_named(tmp_path):
    import numpy as np

    from slahmr.datasets.ground_truth import GroundTruth, read_gt_npz, write_gt_npz

    gt = GroundTruth(frame_index=np.arange(3), valid=np.ones((1, 3), bool), person_ids=("0",),
                     joints_world=np.zeros((1, 3, 22, 3)), fps=30.0, world="test")
    path = write_gt_npz(tmp_path / "gt.npz", gt)
    path.write_bytes(path.read_bytes()[:200])
    with pytest.raises(InputError, match=r"gt\.npz: not a readable \.npz file"):  # before: zipfile.BadZipFile
        read_gt_npz(path)
