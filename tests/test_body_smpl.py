"""SMPL-H / SMPL backend: parity with smplx on generated model files, fast path, keypoints, errors."""

from __future__ import annotations

import pickle
import sys
import types

import numpy as np
import pytest
import torch

from slahmr import ConfigError, InputError
from slahmr.body import load_body_model
from slahmr.body.lbs import resynthesise_hips
from slahmr.body.skeleton import COCO17, OPENPOSE25, SMPL_JOINTS
from slahmr.body.smpl_body import FACE_VERTEX_IDS, H36M_TO_EVAL14, SMPLBody, read_model_file
from smpl_files import check_interface, random_model_arrays, smplx_model, write_smpl_pkl, write_smplh_npz

F64 = torch.float64


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    root = tmp_path_factory.mktemp("bodymodels")
    smplh = random_model_arrays("smplh", seed=1)
    smpl = random_model_arrays("smpl", seed=2)
    return {
        "smplh": (write_smplh_npz(root / "smplh" / "neutral" / "model.npz", smplh), smplh),
        "smpl": (write_smpl_pkl(root / "smpl" / "SMPL_FEMALE.pkl", smpl), smpl),
        "root": root,
    }


def params(B, T, S, seed=0, dtype=F64, scale=0.6):
    g = torch.Generator().manual_seed(seed)
    r = lambda *s: torch.randn(*s, generator=g, dtype=dtype)  # noqa: E731
    return scale * r(B, T, 3), scale * r(B, T, 21, 3), r(B, T, 3), r(B, 1, S)


def smplx_joints_vertices(kind, ref, root, pose, trans, betas):
    """smplx on flattened (B*T) inputs with zero hands; returns (joints (N,J',3), vertices)."""
    N = root.reshape(-1, 3).shape[0]
    body = pose.reshape(N, 63)
    if kind == "smpl":
        body = torch.cat([body, torch.zeros(N, 6, dtype=body.dtype)], 1)  # SMPL hand joints 22, 23
        kw = {}
    else:
        kw = dict(left_hand_pose=torch.zeros(N, 45, dtype=body.dtype), right_hand_pose=torch.zeros(N, 45, dtype=body.dtype))
    betas = betas.expand(*root.shape[:-1], betas.shape[-1]).reshape(N, -1)
    o = ref(betas=betas, global_orient=root.reshape(N, 3), body_pose=body, transl=trans.reshape(N, 3), **kw)
    return o.joints, o.vertices


@pytest.mark.parametrize("kind,gender", [("smplh", "neutral"), ("smpl", "female")])
def test_parity_with_smplx(files, kind, gender):
    pytest.importorskip("smplx")
    path, arrays = files[kind]
    model = SMPLBody.from_files(path.parent if kind == "smplh" else path.parent, kind, gender=gender, dtype=F64)
    S = model.num_shape
    assert S == (16 if kind == "smplh" else 10)
    ref = smplx_model(kind, path, arrays, S)
    root, pose, trans, betas = params(2, 3, S)
    out = model(root, pose, trans, betas, vertices=True)
    J, V = smplx_joints_vertices(kind, ref, root, pose, trans, betas)
    # float64 on both sides; smplx's Rodrigues uses |rotvec + 1e-8| (differences ~1e-8)
    assert torch.allclose(out.joints.reshape(-1, 22, 3), J[:, :22], atol=1e-6)
    assert torch.allclose(out.vertices.reshape(V.shape), V, atol=1e-6)
    # smplx appends the selected face vertices after the model joints: nose, reye, leye, rear, lear
    nj = 52 if kind == "smplh" else 24
    face = J[:, nj : nj + 5][:, [0, 2, 1, 4, 3]]
    assert torch.allclose(out.keypoints.reshape(-1, 17, 3)[:, :5], face, atol=1e-6)
    assert torch.equal(model.faces, torch.as_tensor(arrays["f"].astype(np.int64)))


@pytest.mark.parametrize("kind", ["smplh", "smpl"])
def test_fast_path_equals_full_path_float32(files, kind):
    path, _ = files[kind]
    model = SMPLBody.from_files(path, kind)
    root, pose, trans, betas = params(3, 5, model.num_shape, seed=3, dtype=torch.float32)
    full = model(root, pose, trans, betas, vertices=True)
    assert (model.joints(root, pose, trans, betas) - full.joints).abs().max() < 1e-5
    assert (model.keypoints(root, pose, trans, betas) - full.keypoints).abs().max() < 1e-5
    without_vertices = model(root, pose, trans, betas, vertices=False)
    assert (without_vertices.keypoints - full.keypoints).abs().max() < 1e-5


def test_keypoints_layout_and_hip_resynthesis(files):
    path, _ = files["smplh"]
    model = SMPLBody.from_files(path, "smplh", dtype=F64)
    root, pose, trans, betas = params(2, 2, 16, seed=4)
    out = model(root, pose, trans, betas, vertices=True)
    kp, J, V = out.keypoints, out.joints, out.vertices
    ids = list(FACE_VERTEX_IDS)
    assert torch.allclose(kp[..., :5, :], V[..., ids, :])
    named = {n: i for i, n in enumerate(SMPL_JOINTS)}
    for c, name in enumerate(COCO17[5:], start=5):
        if "hip" in name:
            continue
        assert torch.allclose(kp[..., c, :], J[..., named[name], :]), name
    lh, rh = resynthesise_hips(J[..., 1, :], J[..., 2, :], J[..., 0, :])
    assert torch.allclose(kp[..., 11, :], lh) and torch.allclose(kp[..., 12, :], rh)
    op = model.keypoints(root, pose, trans, betas, layout="openpose25")
    assert op.shape[-2:] == (25, 3)
    for i, name in enumerate(COCO17):
        assert torch.allclose(op[..., OPENPOSE25.index(name), :], kp[..., i, :])
    assert op[..., [1, 8, 19, 20, 21, 22, 23, 24], :].abs().max() == 0
    with pytest.raises(ValueError, match="layout"):
        model.keypoints(root, pose, trans, betas, layout="coco133")


def test_hip_resynthesis_known_answer():
    lh, rh, m = torch.tensor([0.1, 0.0, 0.0]), torch.tensor([-0.1, 0.0, 0.0]), torch.tensor([0.0, 0.1, 0.0])
    a, b = resynthesise_hips(lh, rh, m)
    assert torch.allclose(a, torch.tensor([0.15, 0.05, 0.0])) and torch.allclose(b, torch.tensor([-0.15, 0.05, 0.0]))


def test_h36m_joints(files, tmp_path):
    path, _ = files["smplh"]
    rng = np.random.default_rng(5)
    reg = np.zeros((17, 6890))
    for k in range(17):
        cols = rng.choice(6890, 30, replace=False)
        reg[k, cols] = rng.random(30)
        reg[k] /= reg[k].sum()
    np.save(tmp_path / "J_regressor_h36m.npy", reg)
    model = load_body_model(
        {"backend": "smplh", "model_path": str(path), "h36m_regressor": str(tmp_path / "J_regressor_h36m.npy"), "dtype": "float64"}
    )
    root, pose, trans, betas = params(2, 3, 16, seed=6)
    V = model(root, pose, trans, betas, vertices=True).vertices
    expected = torch.einsum("kv,...vd->...kd", torch.as_tensor(reg[list(H36M_TO_EVAL14)]), V)
    got = model.h36m_joints(root, pose, trans, betas)
    assert got.shape == (2, 3, 14, 3) and torch.allclose(got, expected, atol=1e-10)
    plain = SMPLBody.from_files(path, "smplh")
    with pytest.raises(ConfigError, match="h36m_regressor"):
        plain.h36m_joints(root.float(), pose.float(), trans.float(), betas.float())
    np.save(tmp_path / "bad.npy", reg[:16])
    with pytest.raises(InputError, match=r"bad\.npy.*\(17, 6890\)"):
        SMPLBody.from_files(path, "smplh", h36m_regressor=tmp_path / "bad.npy")


def test_gradients_and_broadcasting(files):
    path, _ = files["smpl"]
    model = SMPLBody.from_files(path, "smpl")
    root, pose, trans, betas = [x.float().requires_grad_() for x in params(2, 4, 10, seed=7)]
    j = model.joints(root, pose, trans, betas)
    assert j.shape == (2, 4, 22, 3)
    gs = torch.autograd.grad(j.sum() + model.keypoints(root, pose, trans, betas).sum(), (root, pose, trans, betas))
    assert all(torch.isfinite(g).all() and g.abs().sum() > 0 for g in gs)
    zero = torch.zeros(3, requires_grad=True)
    v = model(zero, torch.zeros(63), torch.zeros(3), torch.zeros(10), vertices=True).vertices
    (g,) = torch.autograd.grad(v.sum(), zero)
    assert torch.isfinite(g).all()
    # one shape per person broadcast over frames == the shape repeated per frame
    rep = model.joints(root, pose, trans, betas.expand(2, 4, 10))
    assert torch.allclose(j, rep, atol=1e-6)
    with pytest.raises(ValueError, match=r"\(\.\.\., 10\)"):
        model.joints(root, pose, trans, torch.zeros(2, 1, 16))


def test_model_file_errors(files, tmp_path):
    path, arrays = files["smplh"]
    with pytest.raises(InputError, match="not found"):
        SMPLBody.from_files(tmp_path / "nope.npz", "smplh")
    with pytest.raises(ConfigError, match="model_path"):
        load_body_model({"backend": "smplh"})
    with pytest.raises(InputError, match=r"no smplh model for gender 'male'"):
        SMPLBody.from_files(path.parent.parent, "smplh", gender="male")
    bad = dict(arrays)
    del bad["weights"]
    write_smplh_npz(tmp_path / "a" / "model.npz", bad)
    with pytest.raises(InputError, match=r"a/model\.npz: missing key\(s\) weights"):
        SMPLBody.from_files(tmp_path / "a" / "model.npz", "smplh")
    bad = dict(arrays, v_template=arrays["v_template"][:-1])
    write_smplh_npz(tmp_path / "b" / "model.npz", bad)
    with pytest.raises(InputError, match=r"b/model\.npz: key 'v_template' has shape \(6889, 3\)"):
        SMPLBody.from_files(tmp_path / "b" / "model.npz", "smplh")
    kt = arrays["kintree_table"].copy()
    kt[0, 13] = 12
    write_smplh_npz(tmp_path / "c" / "model.npz", dict(arrays, kintree_table=kt))
    with pytest.raises(InputError, match="kintree_table"):
        SMPLBody.from_files(tmp_path / "c" / "model.npz", "smplh")
    (tmp_path / "d.npz").write_bytes(b"not a zip file at all")
    with pytest.raises(InputError, match=r"d\.npz: not a readable body model file"):
        SMPLBody.from_files(tmp_path / "d.npz", "smplh")
    # an SMPL-H file given as SMPL: shapes do not fit
    with pytest.raises(InputError, match="posedirs"):
        SMPLBody.from_files(path, "smpl")
    with pytest.raises(ConfigError, match="num_betas=20"):
        SMPLBody.from_files(path, "smplh", num_betas=20)


class _Evil:
    def __reduce__(self):
        return (print, ("pwned",))


def test_pickles_without_chumpy_and_nothing_else(tmp_path, files):
    _, arrays = files["smpl"]
    # a stand-in 'chumpy' module only while writing: loading must not need it
    mod, sub = types.ModuleType("chumpy"), types.ModuleType("chumpy.ch")

    class Ch:
        pass

    Ch.__module__, Ch.__qualname__ = "chumpy.ch", "Ch"
    sub.Ch = Ch
    sys.modules["chumpy"], sys.modules["chumpy.ch"] = mod, sub
    try:
        ch = Ch()
        ch.__dict__.update(x=arrays["shapedirs"], _dirty_vars=set())
        with open(tmp_path / "SMPL_MALE.pkl", "wb") as fh:
            pickle.dump(dict(arrays, shapedirs=ch), fh, protocol=2)
    finally:
        del sys.modules["chumpy"], sys.modules["chumpy.ch"]
    loaded = read_model_file(tmp_path / "SMPL_MALE.pkl")
    assert np.array_equal(loaded["shapedirs"], arrays["shapedirs"])
    assert SMPLBody.from_files(tmp_path, "smpl", gender="male").num_shape == 10
    with open(tmp_path / "evil.pkl", "wb") as fh:
        pickle.dump(dict(arrays, f=_Evil()), fh, protocol=2)
    with pytest.raises(InputError, match=r"holds (__builtin__|builtins)\.print, which slahmr does not unpickle"):
        read_model_file(tmp_path / "evil.pkl")


def test_factory_caches_per_config(files):
    path, _ = files["smplh"]
    a = load_body_model({"body": {"backend": "smplh", "model_path": str(path)}})
    b = load_body_model({"backend": "smplh", "model_path": str(path)})
    c = load_body_model({"backend": "smplh", "model_path": str(path), "dtype": "float64"})
    assert a.J_template.data_ptr() == b.J_template.data_ptr()  # built once, tensors shared
    assert c.J_template.dtype == F64 and a.J_template.dtype == torch.float32
    b.to(F64)  # Module.to works in place: only on the caller's copy
    assert b.J_template.dtype == F64 and load_body_model({"backend": "smplh", "model_path": str(path)}).J_template.dtype == torch.float32


def test_interface_conformance_smplh(files):
    check_interface(SMPLBody.from_files(files["smplh"][0], "smplh"))
