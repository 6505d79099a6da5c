"""A run killed mid-way resumes: no half-written artifact survives, the rerun completes."""

import os
import signal
import subprocess
import sys
import time

import yaml

from conftest import REPO, write_video
from slahmr import artifacts


def test_resume_killed_frames_job_without_unlock(tmp_path):
    vids = tmp_path / "videos"
    write_video(vids / "long.mp4", n=900, w=640, h=480)  # takes a few seconds to extract
    cfg = {"work_dir": str(tmp_path / "work"), "datasets": [{"name": "v", "type": "video", "root": str(vids)}]}
    cfgp = tmp_path / "config.yaml"
    cfgp.write_text(yaml.safe_dump(cfg))
    out = tmp_path / "work" / "v" / "long" / "frames.h5"
    # frames.h5 as the target: the default run would go on to the front end (no tracker output)
    cmd = [sys.executable, "-m", "snakemake", str(out), "--cores", "1", "--configfile", str(cfgp)]
    p = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    frames_dir = out.parent
    deadline = time.time() + 120
    while time.time() < deadline:  # wait until the job is writing frames
        tmp = [d for d in frames_dir.glob(".frames.tmp-*")] if frames_dir.is_dir() else []
        if tmp and any(tmp[0].iterdir()):
            break
        time.sleep(0.05)
    else:
        p.kill()
        raise AssertionError("the frames job did not start")
    os.killpg(p.pid, signal.SIGKILL)  # kill Snakemake and its job mid-write
    p.wait()
    assert not out.exists() and not (frames_dir / "frames").exists()  # nothing looks complete
    # a hard kill leaves Snakemake's lock behind; the same command again removes it (slahmr.runlock)
    # and the default profile reruns the incomplete job: no --unlock by hand
    assert list((REPO / ".snakemake" / "locks").glob("*.lock"))
    rerun = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True)
    assert rerun.returncode == 0, rerun.stderr[-2000:]
    assert "stale Snakemake lock" in rerun.stderr and "IncompleteFilesException" not in rerun.stderr
    art = artifacts.read(out, "frames")
    assert art.dims["N"] == 900 and len(list((frames_dir / "frames").glob("*.jpg"))) == 900
