import subprocess
import sys

import h5py
import numpy as np
import pytest

from slahmr import ArtifactError, artifacts
from slahmr.artifacts import Attr, Field, Schema

TOY = artifacts.register(
    Schema(
        step="_toy",
        version=3,
        doc="test-only schema",
        dims={"T": "frames", "B": "people"},
        fields=(
            Field("joints", "float32", ("B", "T", 22, 3), "joints", unit="m", frame="world"),
            Field("mask", "bool", ("B", "T"), "valid"),
            Field("names", "str", ("B",), "track names"),
            Field("losses/*", "float64", (None,), "loss curve per term"),
            Field("extra", "int64", ("T",), "optional thing", optional=True),
            Field("conf", "float32", ("B", "T"), "may hold NaN", allow_nan=True, optional=True),
        ),
        attrs=(Attr("fps", "float", "rate", unit="1/s"), Attr("info", "json", "free-form"), Attr("note", "str", "opt", optional=True)),
    )
)


def _data(B=2, T=5):
    rng = np.random.default_rng(0)
    return {
        "joints": rng.normal(size=(B, T, 22, 3)).astype(np.float32),
        "mask": np.ones((B, T), bool),
        "names": ["a", "b"][:B],
        "losses/data": np.linspace(3, 1, 7),
        "losses/smooth": np.linspace(1, 0.5, 4),
    }


def test_round_trip_with_provenance(tmp_path):
    p = artifacts.write(tmp_path / "x.h5", "_toy", _data(), {"fps": 30, "info": {"a": [1, 2]}}, params={"w": 1.5}, inputs={"src": __file__})
    art = artifacts.read(p, "_toy")
    np.testing.assert_array_equal(art["joints"], _data()["joints"])
    assert art["names"].tolist() == ["a", "b"]
    assert art.dims == {"B": 2, "T": 5}
    assert set(art.group("losses")) == {"data", "smooth"}
    assert art.attrs == {"fps": 30.0, "info": {"a": [1, 2]}}
    prov = art.provenance
    assert prov["slahmr_step"] == "_toy" and prov["schema_version"] == 3
    assert prov["params"] == {"w": 1.5} and len(prov["config_digest"]) == 16
    assert set(prov["inputs"]) == {"src"}
    with h5py.File(p) as h:  # units and frames are stored on the datasets themselves
        assert h["joints"].attrs["unit"] == "m" and h["joints"].attrs["frame"] == "world"


def test_content_digest_is_deterministic_and_used_as_input_digest(tmp_path):
    a = artifacts.write(tmp_path / "a.h5", "_toy", _data(), {"fps": 30, "info": {}})
    b = artifacts.write(tmp_path / "b.h5", "_toy", _data(), {"fps": 30, "info": {}})
    da, db = artifacts.read(a, "_toy").content_digest, artifacts.read(b, "_toy").content_digest
    assert da == db  # same numbers -> same digest, whatever the write time
    assert artifacts.input_digest(a) == da
    c = artifacts.write(tmp_path / "c.h5", "_toy", _data(B=1), {"fps": 30, "info": {}})
    assert artifacts.read(c, "_toy").content_digest != da


def test_write_rejects_bad_data_and_leaves_nothing(tmp_path):
    bad = _data()
    bad["mask"] = np.ones((2, 6), bool)
    with pytest.raises(ArtifactError, match=r"dataset 'mask': expected shape \(B, T\) with T=5"):
        artifacts.write(tmp_path / "x.h5", "_toy", bad, {"fps": 30, "info": {}})
    nan = _data()
    nan["joints"][1, 2, 3, 0] = np.nan
    with pytest.raises(ArtifactError, match=r"'joints': non-finite value at index \(1, 2, 3, 0\)"):
        artifacts.write(tmp_path / "x.h5", "_toy", nan, {"fps": 30, "info": {}})
    with pytest.raises(ArtifactError, match="missing attribute 'fps'"):
        artifacts.write(tmp_path / "x.h5", "_toy", _data(), {"info": {}})
    with pytest.raises(ArtifactError, match="attribute 'fps' must be float"):
        artifacts.write(tmp_path / "x.h5", "_toy", _data(), {"fps": "30", "info": {}})
    with pytest.raises(ArtifactError, match="'bogus' is not part of the _toy schema"):
        artifacts.write(tmp_path / "x.h5", "_toy", {**_data(), "bogus": np.zeros(3)}, {"fps": 30, "info": {}})
    assert list(tmp_path.iterdir()) == []


def test_allow_nan_field(tmp_path):
    d = {**_data(), "conf": np.full((2, 5), np.nan, np.float32)}
    art = artifacts.read(artifacts.write(tmp_path / "x.h5", "_toy", d, {"fps": 30, "info": {}}), "_toy")
    assert np.isnan(art["conf"]).all()


def _written(tmp_path):
    return artifacts.write(tmp_path / "x.h5", "_toy", _data(), {"fps": 30, "info": {}})


def test_read_missing_dataset_names_file_and_dataset(tmp_path):
    p = _written(tmp_path)
    with h5py.File(p, "a") as h:
        del h["mask"]
    with pytest.raises(ArtifactError) as e:
        artifacts.read(p, "_toy")
    assert str(p) in str(e.value) and "missing dataset 'mask'" in str(e.value) and "bool (B, T)" in str(e.value)


def test_read_wrong_shape(tmp_path):
    p = _written(tmp_path)
    with h5py.File(p, "a") as h:
        del h["joints"]
        h["joints"] = np.zeros((2, 5, 24, 3), np.float32)
    with pytest.raises(ArtifactError, match=r"x\.h5: dataset 'joints': expected shape \(B, T, 22, 3\)"):
        artifacts.read(p, "_toy")


def test_read_truncated_file(tmp_path):
    p = _written(tmp_path)
    raw = p.read_bytes()
    p.write_bytes(raw[: len(raw) // 3])
    with pytest.raises(ArtifactError, match="x.h5"):
        artifacts.read(p, "_toy")


def test_read_wrong_step_version_and_missing_file(tmp_path):
    p = _written(tmp_path)
    with pytest.raises(ArtifactError, match="expected a 'frames' artifact"):
        artifacts.read(p, "frames")
    with h5py.File(p, "a") as h:
        h.attrs["schema_version"] = 2
    with pytest.raises(ArtifactError, match="schema version 2 found, this slahmr reads version 3"):
        artifacts.read(p, "_toy")
    with pytest.raises(ArtifactError, match="not found"):
        artifacts.read(tmp_path / "none.h5", "_toy")
    with pytest.raises(ArtifactError, match="no artifact schema named 'nope'"):
        artifacts.read(p, "nope")


def test_docs_are_generated_from_the_schemas():
    from conftest import REPO

    text = artifacts.markdown()
    assert "## `frames.h5`" in text and "world-to-camera" in text and "_toy" not in text
    for step in artifacts.schemas():
        if not step.startswith("_"):
            assert f"## `{step}.h5`" in text
    doc = (REPO / "docs" / "artifacts.md").read_text()
    assert doc == text, "docs/artifacts.md is stale: run `slahmr schema --markdown > docs/artifacts.md`"


GROUPS = artifacts.register(
    Schema(
        step="_groups",
        version=1,
        doc="test-only schema with one group per clip",
        dims={"N": "clips", "T": "frames of one clip"},
        fields=(
            Field("index/name", "str", ("N",), "clip names"),
            Field("clips/*/x", "float32", ("T", 3), "per-clip positions"),
            Field("clips/*/mask", "bool", ("T",), "per-clip mask"),
            Field("clips/*/note", "int64", ("T",), "optional member", optional=True),
        ),
    )
)


def _groups(**over):
    d = {
        "index/name": ["a", "b"],
        "clips/a/x": np.zeros((4, 3)),
        "clips/a/mask": np.ones(4, bool),
        "clips/b/x": np.zeros((7, 3)),
        "clips/b/mask": np.ones(7, bool),
    }
    d.update(over)
    return {k: v for k, v in d.items() if v is not None}


def test_group_patterns_have_per_group_dims(tmp_path):
    art = artifacts.read(artifacts.write(tmp_path / "g.h5", "_groups", _groups()), "_groups")
    assert art["clips/b/x"].shape == (7, 3) and art.dims == {"N": 2}  # T is per clip, not global
    assert set(art.group("clips/a")) == {"x", "mask"}
    with pytest.raises(ArtifactError, match=r"'clips/b/mask': expected shape \(T\) with T=7"):
        artifacts.write(tmp_path / "g.h5", "_groups", _groups(**{"clips/b/mask": np.ones(6, bool)}))
    with pytest.raises(ArtifactError, match=r"group 'clips/b' lacks dataset 'mask'"):
        artifacts.write(tmp_path / "g.h5", "_groups", _groups(**{"clips/b/mask": None}))
    with pytest.raises(ArtifactError, match=r"'clips/a/b/x' is not part of the _groups schema"):
        artifacts.write(tmp_path / "g.h5", "_groups", _groups(**{"clips/a/b/x": np.zeros((4, 3))}))  # * is one segment


def test_written_files_have_ordinary_permissions(tmp_path):
    import os
    import stat

    p = _written(tmp_path)
    mode = stat.S_IMODE(os.stat(p).st_mode)
    mask = os.umask(0)
    os.umask(mask)
    assert mode == 0o666 & ~mask


@pytest.mark.parametrize("first", ["slahmr.artifacts", "slahmr.schemas", "slahmr.schemas.tracks", "slahmr.schemas.fit"])
def test_schemas_register_in_docs_order_whichever_module_is_imported_first(first):
    """The declarations (slahmr.schemas) and the machinery (slahmr.artifacts) import each other; the
    registry and artifacts.CAMERA_STATUS must not depend on which one a program imports first."""
    code = (f"import {first}\nfrom slahmr import artifacts\n"
            "print(','.join(artifacts.schemas()), artifacts.CAMERA_STATUS[0], artifacts.get_schema('tracks').version)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert out == ["frames,detections,tracks,keypoints,cameras,evaluate,mocap,synth_skeletons,stage1,stage2,stage3,stitch", "registered", "2"]
