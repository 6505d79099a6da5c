"""Snakemake on a tiny generic dataset: frames -> tracks -> keypoints, then `slahmr summary`."""

import subprocess
import sys

import numpy as np
import yaml

from conftest import REPO, write_video
from datafixtures import TruthTrack, image_names, phalp_frames, write_frames, write_pkl, write_shots, write_track_preds_tree
from slahmr import artifacts
from slahmr.cli import main
from slahmr.datasets.generic import GenericPaths, write_meta

A = TruthTrack(1, [i for i in range(1, 28) if i != 9])
SHORT = TruthTrack(2, list(range(3, 9)))


def _dataset(tmp_path):
    root = tmp_path / "demo"
    names = image_names(30)
    walk = GenericPaths(root / "walk")
    write_frames(walk.frames, names)
    write_meta(walk.meta, 30.0)
    write_track_preds_tree(walk.track_preds, names, [A, SHORT])
    write_shots(walk.shots, names, [0] * 30)
    clip = GenericPaths(root / "clip")
    write_video(clip.dir / "video.mp4", n=30, w=64, h=48)
    write_pkl(clip.tracks_pkl, phalp_frames([f"frame_{i:06d}.jpg" for i in range(30)], [A]))
    cfg = {"work_dir": str(tmp_path / "work"), "results_dir": str(tmp_path / "results"),
           "datasets": [{"name": "demo", "type": "generic", "root": str(root)}]}
    p = tmp_path / "config.yaml"
    p.write_text(yaml.safe_dump(cfg))
    return p


def _smk(cfg, *args):
    # --configfile takes several values: targets and options go before it
    return subprocess.run([sys.executable, "-m", "snakemake", *args, "--cores", "2", "--configfile", str(cfg)],
                          cwd=REPO, capture_output=True, text=True)


def test_generic_dataset_through_frames_tracks_keypoints(tmp_path, capsys):
    cfg = _dataset(tmp_path)
    targets = [str(tmp_path / "work" / "demo" / s / "keypoints.h5") for s in ("walk", "clip")]
    run = _smk(cfg, *targets)
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-3000:]
    work = tmp_path / "work" / "demo"
    tr = artifacts.read(work / "walk" / "tracks.h5", "tracks")
    assert tr["track_ids"].tolist() == ["001"] and tr.attrs["selection"]["chunks"]["shot-0"]["tracks"] == ["001"]
    assert tr.attrs["source_format"] == "track_preds_json" and tr["interpolated"][0, 9]
    kp = artifacts.read(work / "walk" / "keypoints.h5", "keypoints")
    assert kp.attrs["source_format"] == "track_preds_json"
    np.testing.assert_allclose(kp["keypoints"][0, 1, 0, :2], A.keypoints(np.array([1]))[0, 0, :2], rtol=1e-6)
    ctr = artifacts.read(work / "clip" / "tracks.h5", "tracks")
    assert ctr.attrs["source_format"] == "4dhumans_pkl" and ctr.dims["T"] == 30 and (ctr["vis"][0, A.frames] == 1).all()
    ckp = artifacts.read(work / "clip" / "keypoints.h5", "keypoints")
    assert ckp.attrs["source_format"] == "vitpose_pkl" and (ckp["keypoints"][0, A.frames, 0, 2] > 0).all()
    for step in ("tracks", "keypoints"):
        assert (tmp_path / "work" / "logs" / "demo" / "walk" / f"{step}.log").is_file()
        assert (tmp_path / "work" / "benchmarks" / "demo" / "walk" / f"{step}.tsv").is_file()
    again = _smk(cfg, "-n", *targets)
    assert "Nothing to be done" in again.stdout + again.stderr
    # a changed tracks parameter reruns tracks and keypoints
    c = yaml.safe_load(cfg.read_text())
    c["steps"] = {"tracks": {"min_length": 3}}
    cfg.write_text(yaml.safe_dump(c))
    changed = _smk(cfg, "-n", *targets)
    assert "tracks" in changed.stdout and "keypoints" in changed.stdout
    assert main(["summary", str(cfg), "demo"]) == 0
    out = capsys.readouterr().out
    assert "walk: chunks shot-0" in out and "001" in out and "dropped 002: at most 6 detected frames" in out
    assert "0.9-1:" in out and "visible" in out and "clip: chunks all" in out
