import subprocess
import sys

from conftest import write_video
from slahmr.cli import COMMANDS, main


def test_top_help_lists_every_command(capsys):
    assert main(["--help"]) == 0
    out = capsys.readouterr().out
    for name in COMMANDS:
        assert name in out


def test_commands_are_listed_in_pipeline_order():
    steps = ["synth", "frames", "tracks", "keypoints", "cameras", "fit", "stitch", "evaluate", "export", "report"]
    assert list(COMMANDS)[: len(steps)] == steps
    assert COMMANDS["fit"][0] == "slahmr.optim.cli"  # (a second "fit" key once replaced the first silently)


def test_every_command_has_help():
    for name in COMMANDS:
        r = subprocess.run([sys.executable, "-m", "slahmr.cli", name, "--help"], capture_output=True, text=True)
        assert r.returncode == 0, r.stderr
        assert f"slahmr {name}" in r.stdout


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
