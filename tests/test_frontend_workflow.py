"""The open front end in the workflow: config blocks, the DAG's choice between imported and
front-end tracks, the cameras' people masks, the tracking table, and a plain video run end to end."""

from __future__ import annotations

import re
import subprocess
import sys
from dataclasses import asdict
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from conftest import REPO
from slahmr import ConfigError, artifacts
from slahmr.config import schema, step_params, validate_config
from slahmr.pipeline import Plan

DATA = Path(__file__).parent / "data" / "frontend"
SNAKEMAKE = [sys.executable, "-m", "snakemake"]


def write_pan_video(path: Path, n: int = 24, w: int = 240, h: int = 240, step: int = 3) -> Path:
    """A short mp4 of the soccer photograph (two players) seen through a window panning ``step`` px per frame."""
    img = cv2.imread(str(DATA / "soccer.jpg"))  # 600 x 400
    img = cv2.resize(img, (int(img.shape[1] * h / img.shape[0]), h), interpolation=cv2.INTER_AREA)
    path.parent.mkdir(parents=True, exist_ok=True)
    vw = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), 30.0, (w, h))
    assert vw.isOpened()
    x0 = (img.shape[1] - w - step * n) // 2
    assert x0 >= 0
    for i in range(n):
        vw.write(np.ascontiguousarray(img[:, x0 + step * i: x0 + step * i + w]))
    vw.release()
    return path


def _plan(tmp_path: Path, **tracks) -> Plan:
    vids = tmp_path / "videos"
    write_pan_video(vids / "myclip.mp4", n=6)
    return Plan({"work_dir": str(tmp_path / "work"), "results_dir": str(tmp_path / "results"),
                 "datasets": [{"name": "mine", "type": "video", "root": str(vids), "steps": {"tracks": tracks}}]})


def test_config_blocks_have_the_front_end_defaults_and_are_validated():
    from slahmr.frontend.associate import AssociateParams
    from slahmr.frontend.people import DetectParams

    assert step_params("detect") == asdict(DetectParams())
    a = step_params("associate")
    assert {k: a[k] for k in asdict(AssociateParams())} == asdict(AssociateParams())
    assert (a["cameras"], a["alpha"], a["bodies"]) == (True, 1.0, True)
    assert step_params("tracks")["source"] == "auto"
    for block in ("detect", "associate"):  # a description for every key
        props = schema()["$defs"][block]["properties"]
        assert all(v.get("description") for v in props.values()), block
    with pytest.raises(ConfigError, match="tile_fraq"):
        validate_config({"steps": {"detect": {"tile_fraq": 0.5}}})
    with pytest.raises(ConfigError, match="detect_every"):
        validate_config({"steps": {"detect": {"detect_every": 0}}})
    with pytest.raises(ConfigError, match="'fetch' is not one of"):
        validate_config({"steps": {"tracks": {"source": "fetch"}}})
    assert Plan({"datasets": [{"name": "a", "type": "video", "root": "."}], "skip_datasets": ["nope"]}).datasets() == ["a"]


def test_plan_schedules_the_front_end_without_tracker_output(tmp_path):
    plan = _plan(tmp_path)
    assert plan.tracks_origin("mine", "myclip") == "detect"
    assert plan.chunks("mine", "myclip") == ["all"]
    assert plan.cameras_inputs("mine", "myclip") == {"frames": plan.artifact("frames", "mine", "myclip"),
                                                     "detections": plan.artifact("detections", "mine", "myclip")}
    ins = plan.associate_inputs("mine", "myclip")
    assert ins["cameras"] == plan.artifact("cameras", "mine", "myclip", "all")
    assert ".unscheduled" in plan.tracks_inputs("mine", "myclip")["source"]  # the import rules cannot run
    assert ".unscheduled" in plan.keypoints_inputs("mine", "myclip")["source"]
    assert plan.final_targets() == [plan.export_marker("mine", "myclip", "all")]  # no ground truth: no report
    p = plan.associate_params("mine", "myclip")
    assert set(p) == {"associate", "tracks", "keypoints", "ik"} and p["tracks"]["source"] == "auto"
    # source: import keeps the old behaviour (frames only); cameras: false drops the world cue
    plan = _plan(tmp_path / "b", source="import")
    assert plan.tracks_origin("mine", "myclip") is None
    assert plan.final_targets() == [plan.artifact("frames", "mine", "myclip")]


def test_dry_run_of_a_folder_with_only_an_mp4_schedules_the_front_end(tmp_path):
    vids = tmp_path / "videos"
    write_pan_video(vids / "myclip.mp4", n=4)
    cfg = tmp_path / "config.yaml"
    cfg.write_text(yaml.safe_dump({"work_dir": str(tmp_path / "work"), "results_dir": str(tmp_path / "results"),
                                   "datasets": [{"name": "mine", "type": "video", "root": str(vids)}], "skip_datasets": []}))
    r = subprocess.run([*SNAKEMAKE, "-n", "--cores", "2", "--configfile", str(cfg)], cwd=REPO, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr[-3000:]
    jobs = dict(re.findall(r"^(\w+)\s+(\d+)$", r.stdout, re.M))
    assert {k: jobs.get(k) for k in ("frames", "detect", "cameras", "associate", "stage3", "export", "tracks", "keypoints")} == {
        "frames": "1", "detect": "1", "cameras": "1", "associate": "1", "stage3": "1", "export": "1", "tracks": None, "keypoints": None}


def test_imports_win_and_detect_can_be_forced(tmp_path):
    root = tmp_path / "custom"
    write_pan_video(root / "videos" / "dance.mp4", n=4)
    (root / "slahmr" / "track_preds" / "dance").mkdir(parents=True)
    cfg = {"datasets": [{"name": "c", "type": "video", "root": str(root)}]}
    plan = Plan(cfg)
    assert plan.tracks_origin("c", "dance") == "import"
    assert plan.cameras_inputs("c", "dance")["tracks"] == plan.artifact("tracks", "c", "dance")
    assert ".unscheduled" in plan.associate_inputs("c", "dance")["detections"]
    cfg["datasets"][0]["steps"] = {"tracks": {"source": "detect"}}
    plan = Plan(cfg)
    assert plan.tracks_origin("c", "dance") == "detect" and "format" in plan.params("tracks", "c", "dance")
    assert plan.params("tracks", "c", "dance")["format"] == "auto"  # the tracker output is not read


def test_demo_frontend_shares_the_demo_sequences_and_is_opt_in():
    cfg = yaml.safe_load((REPO / "config.yaml").read_text())
    plan = Plan(cfg)
    assert plan.datasets() == ["demo"]  # skipped by default: the README's main command is unchanged
    both = Plan({**cfg, "skip_datasets": []})
    assert both.datasets() == ["demo", "demo_frontend"]
    assert both.generated_roots() == {"work/synth/demo": "demo"}  # one generator rule for both
    seqs = [s.name for s in both.sequences("demo_frontend")]
    assert all(both.tracks_origin("demo_frontend", s) == "detect" for s in seqs)
    assert all(both.tracks_origin("demo", s) == "import" for s in seqs)
    assert both.tracking_target("demo_frontend") in both.final_targets()
    assert both.tracking_target("demo") not in both.final_targets()


def test_people_masks_from_detections_mask_the_silhouette_not_the_box():
    from slahmr.cameras.masks import PeopleMasks, box_mask

    labels = np.full((1, 40, 40), -1, np.int8)
    labels[0, 10:30, 18:22] = 0  # a thin person on a 40 x 40 grid of an 80 x 80 frame
    m = PeopleMasks(labels, 0.5).mask(0, 80, 80, dilate_px=2, scale=1.0)
    assert m.shape == (80, 80) and m.dtype == np.uint8
    assert m[40, 40] == 0 and m[5, 5] == 255 and m[40, 20] == 255  # beside the limb: scene
    assert m[40, 34] == 0 and m[40, 48] == 255  # dilated by the margin (+ half a grid cell)
    assert (box_mask(np.array([[36, 20, 44, 60]]), 80, 80, 2) == 0).sum() < (m == 0).sum() + 400


def test_tracking_table_rows_and_counts():
    from slahmr.frontend.metrics import CUES, _overall, tracking_markdown

    row = {"num_switches": 1.0, "mota": 0.5, "idf1": 0.5, "num_misses": 2.0, "num_false_positives": 1.0,
           "num_objects": 10.0, "num_matches": 7.0, "motp": 0.2, "idtp": 5.0, "idfp": 2.0, "idfn": 3.0}
    o = _overall([row, row])
    assert o["num_switches"] == 2 and o["mota"] == pytest.approx(1 - 8 / 20) and o["idf1"] == pytest.approx(20 / 30)
    text = tracking_markdown("ds", {"a": dict.fromkeys(CUES, row), "b": dict.fromkeys(CUES, row)}, {"a": 1.0, "b": 2.5})
    assert text.count("\n| ") == 1 + len(CUES) and "| + cameras and alpha | 2 | 0.600 | 0.667 |" in text


class _Art(dict):
    """An artifact stand-in: datasets by name, ``attrs`` and ``path``."""

    def __init__(self, data, attrs=None, path="mem.h5"):
        super().__init__(data)
        self.attrs, self.path = attrs or {}, path


def test_tracking_rows_on_a_camera_jump_need_the_fits_alpha():
    from slahmr.frontend.metrics import sequence_tracking
    from test_frontend_associate import camera_jump

    obs, truth, R, t_m = camera_jump()
    T = len(R)
    D = len(obs.frame)
    det = _Art({"frame": obs.frame, "boxes": obs.boxes, "keypoints": obs.keypoints, "cam_root": obs.loc,
                "presence": np.ones(D), "parent": np.full(D, -1), "masks": np.full((T, 4, 4), -1, np.int8)},
               {"mask_scale": 4 / 640})
    cams = _Art({"frame_index": np.arange(T), "R_w2c": R, "t_w2c": 4 * t_m})
    gt_boxes, gt_valid = np.zeros((2, T, 4)), np.zeros((2, T), bool)
    gt_boxes[truth, obs.frame], gt_valid[truth, obs.frame] = obs.boxes, True
    rows = sequence_tracking(det, cams, 0.25, gt_boxes, gt_valid)
    assert rows["+ cameras (alpha = 1)"]["num_switches"] >= 1  # alpha = 1 puts the jump 3 m off
    assert rows["+ cameras and alpha"]["num_switches"] == 0 and rows["+ cameras and alpha"]["idf1"] == pytest.approx(1.0)


@pytest.mark.slow
def test_a_plain_video_runs_end_to_end_with_the_front_end(tmp_path):
    pytest.importorskip("ai_edge_litert")
    vids = tmp_path / "videos"
    write_pan_video(vids / "myclip.mp4", n=24)
    cfg = {"work_dir": str(tmp_path / "work"), "results_dir": str(tmp_path / "results"),
           "datasets": [{"name": "mine", "type": "video", "root": str(vids)}],
           "skip_datasets": [],
           "steps": {"tracks": {"min_length": 5}, "detect": {"threads": 2},
                     "fit": {"min_track_frames": 5, "lbfgs": {"max_iter": 3}, "stage1": {"steps": 2}, "stage2": {"steps": 2},
                             "stage3": {"mode": "fast", "fast": {"max_steps": 1, "max_iter": 2}}}}}
    cfg_path = tmp_path / "config.yaml"
    cfg_path.write_text(yaml.safe_dump(cfg))
    r = subprocess.run([*SNAKEMAKE, "--cores", "2", "--configfile", str(cfg_path)], cwd=REPO, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr[-4000:]
    work, res = tmp_path / "work" / "mine" / "myclip", tmp_path / "results" / "mine" / "myclip" / "all"
    det = artifacts.read(work / "detections.h5", "detections")
    assert det.dims["N"] == 24 and det.dims["D"] >= 40  # two players in (almost) every frame
    tr = artifacts.read(work / "tracks.h5", "tracks")
    # both players, in every frame (the 3D cue may break one track where the detector re-runs)
    assert tr.attrs["source_format"] == "detect" and tr.dims["B"] >= 2 and tr.attrs["has_params"]
    assert (np.asarray(tr["vis"]) == 1).sum() >= 40 and ((np.asarray(tr["vis"]) == 1).sum(0) >= 1).all()
    cams = artifacts.read(work / "all" / "cameras.h5", "cameras")
    assert "detections" in cams.provenance["inputs"]
    log = (tmp_path / "work" / "logs" / "mine" / "myclip" / "associate.log").read_text()
    assert "steps.tracks.source: auto: the sequence has no tracker output" in log
    assert "world" in log
    for f in ("world_results_stage3.npz", "overlay.mp4", "camera.glb"):
        assert (res / f).is_file(), f
    assert len([p for p in (res / "bvh").iterdir() if p.suffix == ".bvh"]) == tr.dims["B"]  # one per person
