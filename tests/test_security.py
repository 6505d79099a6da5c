"""Files we load must not run code: malicious pickles (a payload that writes a marker file) are
refused, naming the file, and nothing executes; validation and dry runs unpickle nothing."""

import pickle
import subprocess
import sys
from pathlib import Path

import joblib
import numpy as np
import pytest
import torch
import yaml
from numpy.testing._private.utils import runstring

from conftest import REPO, write_video
from slahmr import InputError
from slahmr.body.smpl_body import read_model_file
from slahmr.config import validate_config
from slahmr.datasets.threedpw import load_sequence_pkl
from slahmr.pipeline import Plan
from slahmr.priors._io import torch_load

TRUST_ENV = "SLAHMR_TRUST_PICKLES"


class Payload:
    """Unpickling this calls ``fn(*args)``: here, code that writes a marker file."""

    def __init__(self, fn, *args):
        self.fn, self.args = fn, args

    def __reduce__(self):
        return self.fn, self.args


def _code(marker: Path) -> str:
    return f"open({str(marker)!r}, 'w').write('ran')"


def test_security_smpl_pickle_refuses_numpy_runstring(tmp_path):
    marker = tmp_path / "ran"
    evil = tmp_path / "SMPL_MALE.pkl"
    arrays = {"v_template": np.zeros((3, 3)), "f": Payload(runstring, _code(marker), {})}
    evil.write_bytes(pickle.dumps(arrays, protocol=2))
    with pytest.raises(InputError, match=r"SMPL_MALE\.pkl: this body model file holds numpy\.testing\._private\.utils\.runstring"):
        read_model_file(evil)
    assert not marker.exists()


def _evil_checkpoint(tmp_path: Path, marker: Path) -> Path:
    path = tmp_path / "best_model.pth"
    torch.save({"model": {}, "extra": Payload(exec, _code(marker))}, path)
    return path


def test_security_torch_load_never_falls_back_without_opt_in(tmp_path, monkeypatch):
    marker = tmp_path / "ran"
    path = _evil_checkpoint(tmp_path, marker)
    monkeypatch.delenv(TRUST_ENV, raising=False)
    with pytest.raises(InputError, match=r"best_model\.pth: this checkpoint holds (builtins\.)?exec, .*trust_pickles: true"):
        torch_load(path)
    assert not marker.exists()
    monkeypatch.setenv(TRUST_ENV, "1")  # the explicit opt-in: full unpickling (a file you trust)
    torch_load(path)
    assert marker.read_text() == "ran"


def test_security_validation_and_dry_run_unpickle_nothing(tmp_path, monkeypatch):
    monkeypatch.delenv(TRUST_ENV, raising=False)
    marker = tmp_path / "ran"
    ckpt = _evil_checkpoint(tmp_path, marker)
    validate_config({"priors": {"motion": str(ckpt)}})
    assert not marker.exists()
    # a dataset with a PHALP pkl (full unpickling by format: read by the tracks step only) and the
    # checkpoint as the motion prior: the whole default run plans without reading either
    root = tmp_path / "custom"
    write_video(root / "videos" / "clip.mp4", n=5)
    pkl = root / "slahmr" / "phalp_out" / "clip" / "clip.pkl"
    pkl.parent.mkdir(parents=True)
    joblib.dump({"x": Payload(exec, _code(marker))}, pkl)
    cfg = tmp_path / "config.yaml"
    cfg.write_text(yaml.safe_dump({"work_dir": str(tmp_path / "work"), "results_dir": str(tmp_path / "results"),
                                   "priors": {"motion": str(ckpt)},
                                   "datasets": [{"name": "c", "type": "video", "root": str(root)}]}))
    plan = Plan(yaml.safe_load(cfg.read_text()))
    assert any("world_results" in t for t in plan.final_targets())
    dry = subprocess.run([sys.executable, "-m", "snakemake", "-n", "--cores", "1", "--configfile", str(cfg)],
                         cwd=REPO, capture_output=True, text=True)
    assert dry.returncode == 0, dry.stdout[-2000:] + dry.stderr[-2000:]
    assert "stage3" in dry.stdout and "tracks" in dry.stdout
    assert not marker.exists()


def test_security_dataset_pickles_build_arrays_only(tmp_path, monkeypatch):
    monkeypatch.setenv(TRUST_ENV, "1")  # 3DPW files are read at planning time: never trusted
    marker = tmp_path / "ran"
    seq = tmp_path / "sequenceFiles" / "test" / "s.pkl"
    seq.parent.mkdir(parents=True)
    seq.write_bytes(pickle.dumps({"poses": [np.zeros((2, 72))], "x": Payload(exec, _code(marker))}, protocol=2))
    with pytest.raises(InputError, match=r"s\.pkl: this 3DPW sequence file holds (__builtin__|builtins)\.exec.*never fully unpickled"):
        load_sequence_pkl(seq)
    assert not marker.exists()
    # the restricted unpickler builds arrays, scalars and containers of any protocol
    from slahmr import safe_pickle

    good = {"a": np.arange(6, dtype=np.float32).reshape(2, 3), "s": np.float64(2.5), "l": [1, "x", (2, 3)], "b": b"\x00"}
    for protocol in (2, 4, 5):
        f = tmp_path / f"good{protocol}.pkl"
        f.write_bytes(pickle.dumps(good, protocol=protocol))
        out = safe_pickle.load(f, "test file", trust=False)
        assert np.array_equal(out["a"], good["a"]) and out["s"] == 2.5 and out["l"] == [1, "x", (2, 3)]
