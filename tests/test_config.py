import json
import subprocess
import sys

import pytest
import yaml

from conftest import REPO
from slahmr import ConfigError
from slahmr.config import dataset_step_params, load_config, parse_params_arg, step_params, validate_config
from slahmr.pipeline import Plan


def test_default_config_validates_and_fills_defaults():
    cfg = load_config(REPO / "config.yaml")
    assert cfg["work_dir"] and cfg["steps"]["frames"]["rotate"] is True
    assert "seed" in cfg


def test_workflow_schema_is_the_package_schema():
    a = (REPO / "workflow" / "schemas" / "config.schema.yaml").read_text()
    b = (REPO / "src" / "slahmr" / "schemas" / "config.schema.yaml").read_text()
    assert a == b


@pytest.mark.parametrize(
    "cfg,msg",
    [
        ({"bogus": 1}, "unknown key 'bogus'"),
        ({"datasets": [{"name": "x y", "type": "video", "root": "."}]}, "datasets.0.name"),
        ({"datasets": [{"name": "x", "type": "mp4"}]}, "datasets.0.type"),
        ({"datasets": [{"type": "video"}]}, "'name' is a required property"),
        ({"steps": {"frames": {"fps": 0}}}, "steps.frames.fps"),
        ({"steps": {"frames": {"start": "2"}}}, "steps.frames.start"),
        ({"steps": {"frames": {"typo": 1}}}, "unknown key 'typo'"),
        ({"seed": "zero"}, "seed"),
    ],
)
def test_invalid_configs_name_the_key(cfg, msg):
    with pytest.raises(ConfigError, match=msg):
        validate_config(cfg)


def test_load_config_errors(tmp_path):
    with pytest.raises(ConfigError, match="not found"):
        load_config(tmp_path / "none.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("datasets: [\n")
    with pytest.raises(ConfigError, match="not valid YAML"):
        load_config(bad)


def test_dataset_overrides_merge_over_global_step_params():
    cfg = validate_config(
        {
            "steps": {"frames": {"fps": 15, "max_side": 640}},
            "datasets": [{"name": "a", "type": "video", "root": ".", "steps": {"frames": {"fps": 10}}}, {"name": "b", "type": "video", "root": "."}],
        }
    )
    assert dataset_step_params(cfg, "frames", "a")["fps"] == 10
    assert dataset_step_params(cfg, "frames", "a")["max_side"] == 640
    assert dataset_step_params(cfg, "frames", "b")["fps"] == 15


def _with_override(steps: dict) -> dict:
    return {"datasets": [{"name": "c", "type": "video", "root": ".", "steps": steps}]}


@pytest.mark.parametrize(
    "steps,msg",
    [
        ({"frames": {"fps": -2}}, r"datasets\[c\]\.steps\.frames: fps: -2 is less than or equal to the minimum of 0"),
        ({"cameras": {"threads": 0}}, r"datasets\[c\]\.steps\.cameras: threads: 0 is less than the minimum of 1"),
        ({"tracks": {"typo": 1}}, r"datasets\[c\]\.steps\.tracks: unknown key 'typo'"),
        ({"frame": {"fps": 30}}, r"datasets\[c\]\.steps\.frame: unknown step; known: \['associate', 'cameras', "),
        ({"mocap": {"fps": 30}}, r"datasets\[c\]\.steps\.mocap: mocap runs once for all datasets"),
    ],
)
def test_dataset_overrides_are_checked_at_start_up(steps, msg):
    with pytest.raises(ConfigError, match=msg):
        validate_config(_with_override(steps))
    with pytest.raises(ConfigError, match=msg):
        Plan(_with_override(steps))


def test_bad_dataset_override_stops_a_dry_run(tmp_path):
    cfg = tmp_path / "config.yaml"
    cfg.write_text(yaml.safe_dump({"work_dir": str(tmp_path / "work"), **_with_override({"frames": {"fps": -2}})}))
    r = subprocess.run([sys.executable, "-m", "snakemake", "-n", "--cores", "1", "--configfile", str(cfg)],
                       cwd=REPO, capture_output=True, text=True)
    assert r.returncode != 0
    assert "datasets[c].steps.frames: fps: -2 is less than or equal to the minimum of 0" in r.stdout + r.stderr


def test_a_step_seed_left_null_is_the_global_seed():
    assert step_params("cameras")["seed"] == 0  # outside a configuration: the default global seed
    assert step_params("cameras", {"seed": 5})["seed"] == 5
    cfg = validate_config({"seed": 11, **_with_override({})})
    assert cfg["steps"]["cameras"]["seed"] is None and dataset_step_params(cfg, "cameras", "c")["seed"] == 11


def test_step_params_and_params_argument(tmp_path):
    assert step_params("frames")["jpeg_quality"] == 95
    assert parse_params_arg('{"fps": 12}') == {"fps": 12}
    f = tmp_path / "p.yaml"
    f.write_text(yaml.safe_dump({"fps": 5}))
    assert parse_params_arg(f"@{f}") == {"fps": 5}
    with pytest.raises(ConfigError, match="not valid JSON"):
        parse_params_arg("{fps:")
    # a JSON file reads as JSON: exponent floats are numbers (PyYAML's YAML 1.1 reads 1e-09 as a string)
    params = {"lbfgs": {"tolerance_change": 1e-09, "lr": 1.0}, "big": -2e5, "text": "1e-3", "n": 3}
    j = tmp_path / "p.json"
    j.write_text(json.dumps(params))
    assert parse_params_arg(str(j)) == params == parse_params_arg(json.dumps(params))
    j.write_text(json.dumps({"lbfgs": params["lbfgs"]}))
    assert step_params("fit", parse_params_arg(str(j)))["lbfgs"]["tolerance_change"] == 1e-09
    with pytest.raises(ConfigError, match="unknown step"):
        step_params("nope")


def test_an_exponent_read_as_text_by_yaml_1_1_gets_a_hint():
    # Snakemake loads config.yaml with PyYAML's YAML 1.1 rules: `1e-9` arrives as the string '1e-9'
    assert yaml.safe_load("x: 1e-9")["x"] == "1e-9" and yaml.safe_load("x: 1.0e-9")["x"] == 1e-9
    with pytest.raises(ConfigError, match=r"write it with a dot, e.g. 1.0e-09"):
        step_params("fit", {"lbfgs": {"tolerance_change": "1e-9"}})
    with pytest.raises(ConfigError) as e:
        step_params("fit", {"lbfgs": {"tolerance_change": "small"}})
    assert "with a dot" not in str(e.value)
