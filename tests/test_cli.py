import argparse
import json
import subprocess
import sys

import h5py
import pytest
import yaml

from conftest import write_video
from slahmr import ConfigError, __version__
from slahmr.cli import COMMANDS, build_parser, main
from slahmr.config import parse_params_arg


def test_top_help_lists_every_command(capsys):
    assert main(["--help"]) == 0
    out = capsys.readouterr().out
    for name in COMMANDS:
        assert name in out


def test_commands_are_listed_in_pipeline_order():
    steps = ["synth", "frames", "detect", "tracks", "keypoints", "cameras", "associate", "fit", "stitch", "evaluate", "export", "report"]
    assert list(COMMANDS)[: len(steps)] == steps
    assert COMMANDS["fit"][0] == "slahmr.optim.cli"  # (a second "fit" key once replaced the first silently)


def test_every_command_has_help():
    for name in COMMANDS:
        r = subprocess.run([sys.executable, "-m", "slahmr.cli", name, "--help"], capture_output=True, text=True)
        assert r.returncode == 0, r.stderr
        assert f"slahmr {name}" in r.stdout


def _actions(parser: argparse.ArgumentParser, where: str):
    """(where, action) of every argument of a parser and of its sub-commands' parsers."""
    for a in parser._actions:
        if isinstance(a, argparse._SubParsersAction):
            for name, sub in a.choices.items():
                yield from _actions(sub, f"{where} {name}")
        else:
            yield where, a


@pytest.mark.parametrize("command", list(COMMANDS))
def test_every_option_has_a_help_string(command):
    missing = [f"{w}: {a.option_strings or a.dest}" for w, a in _actions(build_parser(command), f"slahmr {command}") if not a.help]
    assert not missing, missing


def test_version(capsys):
    assert main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == __version__


def test_json_option_from_a_file_equals_the_inline_one(tmp_path, capsys):
    value = {"jpeg_quality": 80, "rotate": False, "nested": {"a": [1, 2.5]}}
    (tmp_path / "p.json").write_text(json.dumps(value))
    (tmp_path / "p.yaml").write_text(yaml.safe_dump(value))
    inline = parse_params_arg(json.dumps(value))
    assert inline == value
    for form in ("p.json", "p.yaml", "@p.json", "@p.yaml"):
        f = f"@{tmp_path / form[1:]}" if form.startswith("@") else str(tmp_path / form)
        assert parse_params_arg(f, "--params") == inline, form
    with pytest.raises(ConfigError, match=r"missing\.yaml: --body file not found"):
        parse_params_arg(str(tmp_path / "missing.yaml"), "--body")
    (tmp_path / "list.yaml").write_text("[1, 2]\n")
    with pytest.raises(ConfigError, match="must be a JSON object"):
        parse_params_arg(str(tmp_path / "list.yaml"))
    # through a command: the artifact records the same parameters either way
    src = write_video(tmp_path / "v.mp4", n=4)
    step = {"jpeg_quality": 80}
    (tmp_path / "frames.yaml").write_text(yaml.safe_dump(step))
    assert main(["frames", str(src), str(tmp_path / "a" / "frames.h5"), "--params", json.dumps(step)]) == 0
    assert main(["frames", str(src), str(tmp_path / "b" / "frames.h5"), "--params", str(tmp_path / "frames.yaml")]) == 0
    with h5py.File(tmp_path / "a" / "frames.h5") as a, h5py.File(tmp_path / "b" / "frames.h5") as b:
        assert a.attrs["params"] == b.attrs["params"]


def test_unknown_command_and_clean_error(tmp_path, capsys):
    assert main(["nope"]) == 2
    rc = main(["frames", str(tmp_path / "missing.mp4"), str(tmp_path / "f.h5")])
    err = capsys.readouterr().err
    assert rc == 1
    assert "slahmr frames: error:" in err and "missing.mp4" in err and "Traceback" not in err


def test_frames_command_and_inspect(tmp_path, capsys):
    src = write_video(tmp_path / "v.mp4", n=12)
    assert main(["frames", str(src), str(tmp_path / "o" / "frames.h5"), "--fps", "10", "--start", "2"]) == 0
    assert "4 frames" in capsys.readouterr().out  # source frames 2, 5, 8, 11
    assert main(["inspect", str(tmp_path / "o" / "frames.h5")]) == 0
    out = capsys.readouterr().out
    assert "[frames v1, valid]" in out and "N=4" in out
