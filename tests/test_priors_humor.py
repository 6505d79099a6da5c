"""HuMoR: parity with the official code, strict loading, states and velocities, canonicalisation, rollout."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from conftest import REPO
from parity_weights import fill_module
from slahmr import InputError
from slahmr.geometry import rotvec_to_rotmat
from slahmr.priors.humor import (
    OFFICIAL_NUM_PARAMS,
    HumorModel,
    load_humor,
    motion_prior_nll,
    roll_out_reference,
    save_humor,
)
from slahmr.priors.state import (
    STATE_DIM,
    MotionState,
    angular_velocity,
    build_states,
    canonicalize,
    linear_velocity,
    pack_state,
    transform_state,
    unpack_state,
    world_to_aligned,
)

DATA = np.load(REPO / "tests" / "data" / "humor_parity.npz")


@pytest.fixture(scope="module")
def official64():
    return fill_module(HumorModel().double()).eval()


def ref(key, dtype=torch.float64):
    return torch.tensor(DATA[key], dtype=dtype)


def close(a, b, atol):
    np.testing.assert_allclose(np.asarray(a.detach(), dtype=np.float64), np.asarray(b, dtype=np.float64), rtol=0, atol=atol)


def random_state(B, gen, dtype=torch.float64):
    """A valid (non-canonical) state: random rotations, joints around trans, z-up."""
    g = lambda *s: torch.randn(*s, generator=gen, dtype=dtype)  # noqa: E731
    trans = g(B, 3)
    return MotionState(
        trans=trans,
        trans_vel=g(B, 3),
        root_orient=rotvec_to_rotmat(g(B, 3)),
        root_orient_vel=g(B, 3),
        pose_body=rotvec_to_rotmat(0.4 * g(B, 21, 3)),
        joints=trans[:, None] + 0.4 * g(B, 22, 3),
        joints_vel=g(B, 22, 3),
    )


# ----------------------------------------------------------------------------------- architecture


def test_official_size_and_key_names():
    m = HumorModel()
    assert sum(p.numel() for p in m.parameters()) == OFFICIAL_NUM_PARAMS == 9_725_976
    sd = m.state_dict()
    for net, linears, norms in (("encoder", (0, 3, 6, 9, 12), (1, 4, 7, 10)), ("prior_net", (0, 3, 6, 9, 12), (1, 4, 7, 10)), ("decoder", (0, 3, 6, 9), (1, 4, 7))):
        expect = {f"{net}.net.{i}.{p}" for i in linears + norms for p in ("weight", "bias")}
        assert {k for k in sd if k.startswith(net + ".")} == expect
    assert sd["encoder.net.0.weight"].shape == (1024, 678)
    assert sd["decoder.net.3.weight"].shape == (1024, 1072)
    assert sd["decoder.net.6.weight"].shape == (512, 1072)
    assert sd["decoder.net.9.weight"].shape == (216, 560)
    assert sd["prior_net.net.12.weight"].shape == (96, 1024)


def test_width_and_depth_are_configurable():
    m = HumorModel(width=256, depth=2, decoder_depth=2)
    sd = m.state_dict()
    assert sd["encoder.net.0.weight"].shape == (256, 678) and "encoder.net.6.weight" in sd and "encoder.net.9.weight" not in sd
    assert sd["decoder.net.3.weight"].shape == (128, 256 + 48) and sd["decoder.net.6.weight"].shape == (216, 128 + 48)
    with pytest.raises(ValueError, match="multiple"):
        HumorModel(width=100)


# ----------------------------------------------------------------------------------- parity


def test_parity_networks(official64):
    with torch.no_grad():
        qm, qv = official64.posterior(ref("net_x_prev"), ref("net_x_t"))
        pm, pv = official64.prior(ref("net_x_prev"))
        s, c = official64.decode(ref("net_x_prev"), ref("net_z"))
    close(qm, DATA["net_post_mean"], 1e-5)
    close(qv, DATA["net_post_var"], 1e-5)
    close(pm, DATA["net_prior_mean"], 1e-5)
    close(pv, DATA["net_prior_var"], 1e-5)
    close(torch.cat([pack_state(s), c], -1), DATA["net_decode"], 1e-5)


@pytest.mark.parametrize("prefix,canon", [("ro", False), ("roc", True)])
def test_parity_rollout(official64, prefix, canon):
    z = ref("ro_z")
    B, S = z.shape[:2]
    with torch.no_grad():
        r = official64.roll_out(unpack_state(ref(f"{prefix}_x0")), z, canonicalize_input=canon)
    for k in MotionState._fields:
        close(getattr(r.states, k).reshape(B, S, -1), DATA[f"{prefix}_{k}"], 1e-5)
    close(r.contact_logits, DATA[f"{prefix}_contacts"], 1e-5)
    close(r.prior_mean, DATA[f"{prefix}_prior_mean"], 1e-5)
    close(r.prior_var, DATA[f"{prefix}_prior_var"], 1e-5)


def test_parity_rollout_float32():
    m = fill_module(HumorModel()).eval()
    with torch.no_grad():
        r = m.roll_out(unpack_state(ref("ro_x0", torch.float32)), ref("ro_z", torch.float32))
    for k in ("trans", "root_orient", "joints"):
        close(getattr(r.states, k).reshape(*r.states.batch_shape, -1), DATA[f"ro_{k}"], 1e-4)


def test_parity_latent_inference(official64):
    with torch.no_grad():
        inf = official64.infer(unpack_state(ref("inf_seq")))
    for k in inf._fields:
        close(getattr(inf, k), DATA[f"inf_{k}"], 1e-5)


def test_parity_finite_differences():
    close(linear_velocity(ref("vel_trans"), 30.0, dim=1), DATA["vel_lin"], 1e-9)
    close(angular_velocity(ref("vel_R"), 30.0), DATA["vel_ang"], 1e-9)


# ----------------------------------------------------------------------------------- loading


@pytest.fixture(scope="module")
def official_ckpt(tmp_path_factory):
    """An official-format checkpoint (DataParallel prefix, optimiser entry) with parity weights."""
    m = fill_module(HumorModel())
    path = tmp_path_factory.mktemp("humor") / "best_model.pth"
    torch.save({"model": {f"module.{k}": v for k, v in m.state_dict().items()}, "epoch": 199, "min_val_loss": 0.1}, path)
    return path, m


def test_load_official_checkpoint(official_ckpt):
    path, m = official_ckpt
    loaded, info = load_humor(path)
    assert info["official"] and info["meta"]["skeleton"] == "smplh" and loaded.width == 1024
    assert not loaded.training and not any(p.requires_grad for p in loaded.parameters())
    for k, v in m.state_dict().items():
        assert torch.equal(loaded.state_dict()[k], v)


@pytest.mark.parametrize(
    "edit,msg",
    [
        (lambda sd: sd.pop("decoder.net.9.bias"), r"missing keys: decoder\.net\.9\.bias"),
        (lambda sd: sd.__setitem__("decoder.net.12.weight", torch.zeros(1)), r"unexpected keys: decoder\.net\.12\.weight"),
        (lambda sd: sd.__setitem__("prior_net.net.0.weight", torch.zeros(1024, 340)), r"shape mismatches: prior_net\.net\.0\.weight: file \(1024, 340\)"),
    ],
)
def test_strict_loading_names_the_keys(tmp_path, official_ckpt, edit, msg):
    sd = dict(official_ckpt[1].state_dict())
    edit(sd)
    path = tmp_path / "bad.pth"
    torch.save({"model": sd}, path)
    with pytest.raises(InputError, match=msg) as e:
        load_humor(path)
    assert str(path) in str(e.value)


def test_loading_errors(tmp_path):
    with pytest.raises(InputError, match="not found"):
        load_humor(tmp_path / "none.pth")
    (tmp_path / "junk.pth").write_text("not a checkpoint")
    with pytest.raises(InputError, match="junk.pth: not a readable PyTorch checkpoint"):
        load_humor(tmp_path / "junk.pth")
    torch.save({"weights": {}}, tmp_path / "nomodel.pth")
    with pytest.raises(InputError, match="'model'"):
        load_humor(tmp_path / "nomodel.pth")


def test_save_records_architecture(tmp_path):
    m = fill_module(HumorModel(width=64, depth=2, decoder_depth=2))
    path = save_humor(tmp_path / "p.pt", m, {"skeleton": "anny", "body_backends": ["anny"], "licence": "CC BY-NC 4.0"})
    loaded, info = load_humor(path)
    assert not info["official"] and info["arch"] == m.arch and info["meta"]["licence"] == "CC BY-NC 4.0"
    assert (loaded.width, loaded.depth, loaded.decoder_depth) == (64, 2, 2)


# ----------------------------------------------------------------------------------- states


def test_state_pack_roundtrip():
    s = random_state(3, torch.Generator().manual_seed(0))
    x = pack_state(s)
    assert x.shape == (3, STATE_DIM)
    assert torch.equal(x[:, 6:15], s.root_orient.reshape(3, 9))  # row-major matrix after trans, trans_vel
    for a, b in zip(unpack_state(x), s):
        assert torch.equal(a, b)


def test_linear_velocity_on_polynomials():
    fps, T = 30.0, 12
    t = torch.arange(T, dtype=torch.float64) / fps
    x = torch.stack([2 * t + 1, 3 * t * t, -t], -1)[None]  # (1, T, 3)
    v = linear_velocity(x, fps, dim=1)[0]
    h = 1 / fps
    close(v[:, 0], torch.full((T,), 2.0), 1e-9)  # linear: exact everywhere
    close(v[1:-1, 1], 6 * t[1:-1], 1e-9)  # quadratic: central differences exact inside
    close(v[0, 1], 3 * h, 1e-9)  # forward difference (x1 - x0)/h = 3h
    close(v[-1, 1], 3 * (t[-1] ** 2 - t[-2] ** 2) / h, 1e-9)


def test_angular_velocity_of_a_steady_spin():
    fps, T, w = 30.0, 10, 2.0
    axis = torch.tensor([1.0, 2.0, -2.0], dtype=torch.float64) / 3
    R0 = rotvec_to_rotmat(torch.tensor([0.3, -0.2, 0.5], dtype=torch.float64))
    t = torch.arange(T, dtype=torch.float64) / fps
    R = rotvec_to_rotmat(w * t[:, None] * axis) @ R0
    omega = angular_velocity(R[None], fps)[0]
    # central and one-sided differences of exp(t w K) both give sin(w h)/h * axis for the skew part
    expect = math.sin(w / fps) * fps * axis
    close(omega, expect.expand(T, 3), 1e-9)


def test_build_states_from_smpl_parameters():
    fps, T = 30.0, 8
    t = torch.arange(T, dtype=torch.float64) / fps
    trans = torch.stack([t, 0 * t, 0.9 + 0 * t], -1)
    root = torch.stack([0 * t, 0 * t, 0.5 * t], -1)  # spin about z at 0.5 rad/s
    pose = torch.zeros(T, 21, 3, dtype=torch.float64)
    joints = trans[:, None] + torch.linspace(-0.5, 0.5, 66, dtype=torch.float64).reshape(22, 3)
    s = build_states(trans, root, pose, joints, fps)
    assert s.batch_shape == (T,) and s.pose_body.shape == (T, 21, 3, 3)
    close(s.trans_vel, torch.tensor([1.0, 0, 0]).expand(T, 3), 1e-9)
    close(s.joints_vel, torch.tensor([1.0, 0, 0]).expand(T, 22, 3), 1e-9)
    close(s.root_orient_vel[:, 2], np.full(T, math.sin(0.5 / fps) * fps), 1e-9)
    close(s.pose_body, torch.eye(3).expand(T, 21, 3, 3), 0)
    # T = 3 frames of axis-angle (T, 3) are not mistaken for one rotation matrix; flat poses work
    s3 = build_states(trans[:3], root[:3], pose[:3].reshape(3, 63), joints[:3], fps)
    close(s3.root_orient, rotvec_to_rotmat(root[:3]), 1e-12)
    with pytest.raises(ValueError, match=r"joints: expected shape \(8, 22, 3\)"):
        build_states(trans, root, pose, joints[:, :21], fps)


# ----------------------------------------------------------------------------------- canonicalisation


@pytest.mark.parametrize("exact,heading_tol", [(True, 1e-12), (False, 1e-4)])
def test_canonical_state_faces_plus_x_at_the_origin(exact, heading_tol):
    s = random_state(4, torch.Generator().manual_seed(1))
    c, R, t, t2j = canonicalize(s, exact=exact)
    right = -c.root_orient[:, :, 0]
    # HuMoR's heading numerics leave ~1e-5 rad of heading (see world_to_aligned); exact: none
    assert right[:, 1].abs().max() < heading_tol and (right[:, 0] > 0).all()
    assert torch.allclose(c.trans[:, :2], torch.zeros(4, 2, dtype=torch.float64), atol=1e-12)
    assert torch.allclose(c.trans[:, 2], s.trans[:, 2]) and torch.allclose(c.joints[..., 2], s.joints[..., 2])
    assert torch.equal(c.pose_body, s.pose_body)
    # the root joint keeps its offset from trans (SMPL's pelvis = trans + J0)
    assert torch.allclose(c.joints[:, 0, :2] - c.trans[:, :2], s.joints[:, 0, :2] - s.trans[:, :2], atol=1e-12)
    back = transform_state(c, R, t, t2j, inverse=True)
    for a, b in zip(back, s):
        assert torch.allclose(a, b, atol=1e-12)


def test_humor_heading_numerics_near_alignment():
    """HuMoR's eps = 1e-6 aligns a body 1e-4 rad off +x by ~sqrt(1e-8 + 2e-6) rad (kept for parity)."""
    h = 1e-4
    R = rotvec_to_rotmat(torch.tensor([[0.0, 0.0, h + math.pi]], dtype=torch.float64))  # body right -R[:, 0] at heading h
    zero = torch.zeros(1, 3, dtype=torch.float64)
    angle = lambda A: torch.atan2(A[0, 0, 1], A[0, 0, 0]).item()  # noqa: E731
    assert angle(world_to_aligned(R, zero, exact=True)[0]) == pytest.approx(h, rel=1e-9)
    humor = math.acos(math.cos(h) / (1 + 1e-6)) * math.sin(h) / (math.sin(h) + 1e-6)
    assert angle(world_to_aligned(R, zero)[0]) == pytest.approx(humor, rel=1e-6)
    assert humor == pytest.approx(math.sqrt(h * h + 2e-6), rel=0.02)


def _world_move(s, angle, dxy):
    """Rotate a state about the vertical through its root joint's pivot and shift it on the floor."""
    c, sn = torch.cos(angle), torch.sin(angle)
    Q = torch.stack([torch.stack([c, -sn, 0 * c], -1), torch.stack([sn, c, 0 * c], -1), torch.tensor([0.0, 0.0, 1.0], dtype=c.dtype).expand(len(c), 3)], -2)
    d = torch.cat([dxy, torch.zeros_like(dxy[:, :1])], -1)
    t2j = torch.cat([s.trans[:, :2] - s.joints[:, 0, :2], torch.zeros_like(dxy[:, :1])], -1)
    return transform_state(s, Q, d, t2j), Q, d, t2j


# tolerance: exact geometry vs HuMoR's heading numerics (heading noise ~1e-5 rad, amplified by the net)
INVARIANCE = [(True, 1e-9), (False, 2e-3)]


@pytest.mark.parametrize("exact,tol", INVARIANCE)
def test_canonicalisation_invariance_of_the_decoder(exact, tol):
    gen = torch.Generator().manual_seed(2)
    m = fill_module(HumorModel(width=64, depth=2, decoder_depth=2).double()).eval()
    s = random_state(3, gen)
    moved, *_ = _world_move(s, torch.tensor([0.7, -2.0, 3.0], dtype=torch.float64), torch.tensor([[1.0, -2.0], [0.3, 0.1], [-5.0, 4.0]], dtype=torch.float64))
    z = torch.randn(3, 48, generator=gen, dtype=torch.float64)
    with torch.no_grad():
        a, ca = m.decode(pack_state(canonicalize(s, exact=exact)[0]), z)
        b, cb = m.decode(pack_state(canonicalize(moved, exact=exact)[0]), z)
    close(pack_state(a), pack_state(b), tol)
    close(ca, cb, tol)


@pytest.mark.parametrize("exact,tol", INVARIANCE)
def test_rollout_is_equivariant_under_floor_motions(exact, tol):
    gen = torch.Generator().manual_seed(3)
    m = fill_module(HumorModel(width=64, depth=2, decoder_depth=2, exact_heading=exact).double()).eval()
    s = random_state(2, gen)
    z = torch.randn(2, 6, 48, generator=gen, dtype=torch.float64)
    moved, Q, d, t2j = _world_move(s, torch.tensor([1.1, -0.4], dtype=torch.float64), torch.tensor([[2.0, 1.0], [-1.0, 0.5]], dtype=torch.float64))
    with torch.no_grad():
        r0 = m.roll_out(s, z, canonicalize_input=True)
        r1 = m.roll_out(moved, z, canonicalize_input=True)
    expect = transform_state(r0.states, Q[:, None], d[:, None], t2j[:, None])
    for k in MotionState._fields:
        close(getattr(r1.states, k), getattr(expect, k), tol)
    close(r1.prior_mean, r0.prior_mean, tol)


def test_aligned_frame_is_finite_at_degenerate_headings():
    R = torch.stack([torch.eye(3), torch.tensor([[0.0, 0, 1], [0, 1, 0], [-1, 0, 0]])])  # right = -x; right vertical
    R.requires_grad_(True)
    A, _ = world_to_aligned(R, torch.zeros(2, 3))
    A.sum().backward()
    assert torch.isfinite(A).all() and torch.isfinite(R.grad).all()


# ----------------------------------------------------------------------------------- rollout


def test_rollout_shapes_determinism_and_gradients():
    gen = torch.Generator().manual_seed(4)
    m = fill_module(HumorModel(width=64, depth=2, decoder_depth=2)).eval()
    x0 = canonicalize(random_state(2, gen, torch.float32))[0]
    x0 = x0.map(lambda v, _: v.clone().requires_grad_(True))
    z = torch.randn(2, 9, 48, generator=gen).requires_grad_(True)
    r = m.roll_out(x0, z)
    assert r.states.batch_shape == (2, 9) and r.states.joints.shape == (2, 9, 22, 3)
    assert r.contact_logits.shape == (2, 9, 9) and r.prior_mean.shape == r.prior_var.shape == (2, 9, 48)
    assert ((r.contacts > 0) & (r.contacts < 1)).all()
    r2 = m.roll_out(x0, z)
    for a, b in zip(r.states, r2.states):
        assert torch.equal(a, b)
    loss = motion_prior_nll(z, r.prior_mean, r.prior_var).sum() + r.states.joints.square().sum()
    loss.backward()
    assert torch.isfinite(z.grad).all() and z.grad[:, 0].abs().sum() > 0
    assert torch.isfinite(x0.trans.grad).all() and x0.joints.grad.abs().sum() > 0


def test_first_step_prior_is_the_prior_of_the_first_state():
    m = fill_module(HumorModel(width=64, depth=2, decoder_depth=2)).eval()
    x0 = canonicalize(random_state(2, torch.Generator().manual_seed(5), torch.float32))[0]
    z = torch.zeros(2, 3, 48)
    with torch.no_grad():
        r = m.roll_out(x0, z)
        pm, pv = m.prior(pack_state(x0))
        s1, _ = m.decode(pack_state(x0), z[:, 0])
    close(r.prior_mean[:, 0], pm, 1e-6)
    close(r.states.joints[:, 0], s1.joints, 1e-6)


def test_motion_prior_nll_is_the_gaussian_nll():
    gen = torch.Generator().manual_seed(6)
    z, m, v = torch.randn(5, 48, generator=gen), torch.randn(5, 48, generator=gen), torch.rand(5, 48, generator=gen) + 0.1
    expect = -torch.distributions.Normal(m, v.sqrt()).log_prob(z).sum(-1)
    close(motion_prior_nll(z, m, v), expect, 1e-4)


def test_inference_shapes():
    m = fill_module(HumorModel(width=64, depth=2, decoder_depth=2)).eval()
    gen = torch.Generator().manual_seed(7)
    seq = random_state(2 * 5, gen, torch.float32).map(lambda v, e: v.reshape(2, 5, *v.shape[1:]))
    inf = m.infer(seq)
    assert inf.post_mean.shape == inf.prior_var.shape == (2, 4, 48) and (inf.post_var > 0).all()
    with pytest.raises(ValueError, match="2 frames"):
        m.infer(seq.index(slice(None), slice(0, 1)))


@pytest.mark.parametrize("canon", [False, True])
def test_fast_rollout_matches_the_step_by_step_reference(canon):
    gen = torch.Generator().manual_seed(8)
    m = fill_module(HumorModel(width=64, depth=2, decoder_depth=2).double()).eval()
    s = random_state(3, gen)  # B = 3 on purpose (the official torch.cross bug does not apply here)
    x0 = s if canon else canonicalize(s)[0]
    z = torch.randn(3, 12, 48, generator=gen, dtype=torch.float64)
    with torch.no_grad():
        fast, slow = m.roll_out(x0, z, canonicalize_input=canon), roll_out_reference(m, x0, z, canonicalize_input=canon)
    for a, b in zip(fast.states, slow.states):
        close(a, b, 1e-9)
    close(fast.contact_logits, slow.contact_logits, 1e-9)
    close(fast.prior_var, slow.prior_var, 1e-9)


def test_fast_rodrigues_matches_geometry():
    from slahmr.geometry.rotations import rotvec_to_rotmat_flat

    v = torch.cat([torch.randn(50, 3, dtype=torch.float64) * 2, torch.tensor([[0.0, 0, 0], [1e-6, 0, 0], [0, 3e-5, 1e-5]], dtype=torch.float64)])
    close(rotvec_to_rotmat_flat(v).reshape(-1, 3, 3), rotvec_to_rotmat(v), 1e-12)
    v.requires_grad_(True)
    rotvec_to_rotmat_flat(v).sum().backward()
    assert torch.isfinite(v.grad).all()
