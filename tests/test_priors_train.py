"""slahmr train-prior: data and split, the HuMoR loss and schedule, a tiny training run, the GMMs, the shipped priors."""

from __future__ import annotations

import fnmatch
import json
import math

import numpy as np
import pytest
import torch

from conftest import REPO
from slahmr import ConfigError, InputError
from slahmr.body import load_body_model
from slahmr.cli import main
from slahmr.config import step_params
from slahmr.mocap.retarget import Retargeted
from slahmr.mocap.store import ClipRecord, write_store
from slahmr.priors import resolve
from slahmr.priors.data import DEFAULT_VALIDATION, build_transitions, canonical_windows, load_clip_sets, split_clips
from slahmr.priors.gmm import load_init_gmm
from slahmr.priors.humor import HumorModel, load_humor, transition_pairs
from slahmr.priors.pose import load_pose_gmm
from slahmr.priors.state import canonicalize, pack_state
from slahmr.priors.train import body_joints, evaluate_motion_prior, schedule, train_motion_prior, window_loss

TINY = {
    "width": 64, "depth": 1, "decoder_depth": 1, "epochs": 8, "batch_size": 8, "window": 4, "lr": 3e-3,
    "sched_sampling": [0.25, 0.5], "kl_anneal": [0.0, 0.5], "validation": ["walk_b*"],
    "init_gmm_components": 2, "init_gmm_reg_covar": 1e-4, "pose_gmm_components": 2,
}  # fmt: skip


def walk(model, T, seed, heading):
    """A walk-like clip of the body model: a root path along ``heading`` and swinging legs and arms (z-up)."""
    g = torch.Generator().manual_seed(seed)
    t = torch.arange(T, dtype=torch.float64) / 30.0
    w = 2 * math.pi * (0.9 + 0.2 * torch.rand(1, generator=g, dtype=torch.float64))
    pose = torch.zeros(T, 21, 3, dtype=torch.float64)
    for j, sign in ((0, 1), (1, -1), (15, -1), (16, 1)):  # hips and shoulders (SMPL joints 1, 2, 16, 17)
        pose[:, j, 0] = 0.5 * sign * torch.sin(w * t)
    for j in (3, 4):  # knees
        pose[:, j, 0] = 0.4 * (1 + torch.sin(w * t + (j - 3) * math.pi))
    yaw = heading + 0.3 * t
    # y-up model -> z-up world (x by +90 deg), then the heading about z
    Rz = torch.stack([torch.cos(yaw), -torch.sin(yaw), 0 * yaw, torch.sin(yaw), torch.cos(yaw), 0 * yaw, 0 * yaw, 0 * yaw, 1 + 0 * yaw], -1).reshape(T, 3, 3)
    Rx = torch.tensor([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]], dtype=torch.float64)
    from roma import rotmat_to_rotvec

    root = rotmat_to_rotvec(Rz @ Rx)
    speed = 1.2 * torch.stack([-torch.sin(yaw), torch.cos(yaw)], -1)
    xy = torch.cumsum(speed / 30.0, 0)
    trans = torch.cat([xy, torch.full((T, 1), 0.9, dtype=torch.float64)], -1)
    shape = model.mean_shape().double() + 0.3 * torch.randn(model.num_shape, generator=g, dtype=torch.float64)
    with torch.no_grad():
        joints = model.joints(root, pose, trans, shape)
    joints[..., 2] -= joints[..., 2].min()
    trans[:, 2] -= 0  # (floor at the lowest joint: the states only need a consistent z)
    contacts = np.zeros((T, 22), bool)
    contacts[:, [7, 10]] = (torch.sin(w * t) > 0).numpy()[:, None]
    contacts[:, [8, 11]] = (torch.sin(w * t) <= 0).numpy()[:, None]
    J = model.joints(root, pose, trans, shape).numpy()
    return Retargeted(
        root_orient=root.numpy(), pose_body=pose.numpy(), trans=trans.numpy(), shape=shape.numpy(), joints=J, targets=J,
        kinds=np.ones(22, np.int8), err_mm=np.zeros((T, 22)), contacts=contacts, fps=30.0, floor_shift=0.0,
        stats={"mean_err_mm": 0.0, "max_err_mm": 0.0, "spine_err_mm": 0.0},
    )  # fmt: skip


@pytest.fixture(autouse=True, scope="module")
def one_thread():
    """Small batched ops: 1 torch thread is many times faster than 2 on a busy 2-core machine."""
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


@pytest.fixture(scope="module")
def model():
    return load_body_model({"backend": "anny", "dtype": "float64"})


@pytest.fixture(scope="module")
def store(tmp_path_factory, model):
    recs = []
    for i, (name, T) in enumerate((("walk_a1", 48), ("walk_a2", 40), ("walk_a3", 44), ("walk_b1", 36))):
        recs.append(ClipRecord(name=name, source=f"{name}.bvh", source_set="toy", licence="CC BY-NC 4.0", attribution="toy walks", result=walk(model, T, i, heading=0.7 * i), content="walk", style=name[5]))
    return write_store(tmp_path_factory.mktemp("store") / "toy.h5", recs, body_model="anny", body={}, fps=30.0, params={"fps": 30})


@pytest.fixture(scope="module")
def clips(store):
    return load_clip_sets([store])


def test_split_rule_holds_out_whole_clips():
    names = ["dataset-1_walk_happy_001", "dataset-1_walk_sad_001", "dataset-1_run_happy_001", "dataset-2_walk-turn-left_normal_006",
             "dataset-2_walk-turn-left_normal_005", "dataset-2_run_elderly_006", "dataset-2_run_elderly_016",
             "dataset-2_wave-left-hand_normal_006", "dataset-2_wave-left-hand_normal_060", "01_01", "131_01"]  # fmt: skip
    train, val = split_clips(names, DEFAULT_VALIDATION)
    assert val == ["dataset-1_walk_happy_001", "dataset-1_run_happy_001", "dataset-2_walk-turn-left_normal_006", "dataset-2_run_elderly_006",
                   "dataset-2_wave-left-hand_normal_006", "131_01"]  # fmt: skip
    assert train == ["dataset-1_walk_sad_001", "dataset-2_walk-turn-left_normal_005", "dataset-2_run_elderly_016",
                     "dataset-2_wave-left-hand_normal_060", "01_01"]  # fmt: skip
    assert list(step_params("train_prior")["validation"]) == list(DEFAULT_VALIDATION)
    with pytest.raises(InputError, match="leaves 0 training"):
        split_clips(["a", "b"], ["*"])
    with pytest.raises(InputError, match="and 0 validation"):
        split_clips(["a", "b"], ["c*"])


def test_schedule_is_humors_at_200_epochs():
    p = {**step_params("train_prior"), "epochs": 200}
    s = {e: schedule(e, p) for e in (0, 10, 15, 20, 25, 49, 50, 80, 140, 199)}
    assert s[0] == {"kl": 0.0, "p_gt": 1.0, "lr": 1.0}
    assert s[25]["kl"] == 0.5 and s[50]["kl"] == 1.0
    assert s[10]["p_gt"] == 1.0 and s[15]["p_gt"] == 0.5 and s[20]["p_gt"] == 0.0
    assert (s[49]["lr"], s[50]["lr"], s[80]["lr"], s[140]["lr"], s[199]["lr"]) == (1.0, 0.5, 0.25, 0.125, 0.125)


def test_states_transitions_and_body_joints(clips, model):
    c = clips.clips[0]
    assert clips.body_model == "anny" and clips.fps == 30.0 and c.contacts.shape == (48, 9)
    tr = build_transitions(clips.clips, dtype=torch.float64)
    assert len(tr) == sum(x.frames - 1 for x in clips.clips) and list(tr.count) == [47, 39, 43, 35]
    # every pair is in the aligned frame of its first state: trans_xy = 0, body right = +x
    assert tr.prev[:, :2].abs().max() < 1e-9
    R = tr.prev[:, 6:15].reshape(-1, 3, 3)
    assert (R[:, 1, 0].abs().max() < 1e-9) and (R[:, 0, 0] < 0).all()
    # the body model posed by a canonical state's rotations gives its joints (SMPL's root relation holds there)
    bj = body_joints(tr.next, tr.rest)
    np.testing.assert_allclose(bj.numpy(), tr.next[:, 207:273].reshape(-1, 22, 3).numpy(), atol=1e-6)
    # windows are disjoint, stay inside their clip and cover every clip from an offset
    w = tr.windows(10, np.random.default_rng(3))
    clip_of = np.searchsorted(tr.start, w, side="right") - 1
    assert (w + 10 <= tr.start[clip_of] + tr.count[clip_of]).all() and len(set(w)) == len(w) and len(w) >= 12
    seq, con = canonical_windows(c, 10, 5)
    assert seq.batch_shape == (8, 11) and con.shape == (8, 11, 9)
    np.testing.assert_allclose(pack_state(seq.index(slice(None), 0)).numpy(), pack_state(canonicalize(seq.index(slice(None), 0), exact=True)[0]).numpy(), atol=1e-9)


def test_window_loss_is_the_same_objective_batched_or_stepped(clips):
    """With true inputs at every step, scheduled sampling's step-by-step path equals the batched one."""
    tr = build_transitions(clips.clips)
    p = step_params("train_prior", TINY)
    torch.manual_seed(0)
    m = HumorModel(width=64, depth=1, decoder_depth=1, exact_heading=True).eval()
    idx = torch.as_tensor(tr.windows(4))[:5, None] + torch.arange(4)
    _, terms = window_loss(m, tr, idx, 1.0, p["loss_weights"], 0.5, torch.Generator().manual_seed(1))
    assert set(terms) == {"trans", "trans_vel", "root_orient", "root_orient_vel", "pose_body", "joints", "joints_vel", "contacts", "contacts_vel", "body_joints", "body_consistency", "kl"}
    det = {**p["loss_weights"], "kl": 0.0}  # no noise (below), no KL: a deterministic function of the inputs
    with torch.no_grad():
        batched, stepped = _deterministic_loss(m, tr, idx, 1.0, det), _deterministic_loss(m, tr, idx, 1.0 - 1e-12, det)
        own = _deterministic_loss(m, tr, idx, 0.0, det)
    assert batched == pytest.approx(stepped, rel=1e-5) and own != pytest.approx(batched, rel=1e-3)


def _deterministic_loss(m, tr, idx, p_gt, w):
    """window_loss with zero posterior noise (variance scaled to 0 by a hook)."""
    orig = m.posterior

    def post(xp, xn):
        mean, var = orig(xp, xn)
        return mean, var * 0 + 1e-30

    m.posterior = post
    try:
        return float(window_loss(m, tr, idx, p_gt, w, 1.0, torch.Generator().manual_seed(0))[0])
    finally:
        del m.posterior


def test_tiny_training_decreases_the_loss_and_is_deterministic(clips):
    names = clips.names()
    train, val = split_clips(names, TINY["validation"])
    by = {c.name: c for c in clips.clips}
    tr, va = build_transitions([by[n] for n in train]), build_transitions([by[n] for n in val])
    p = step_params("train_prior", TINY)
    m1, h1, c1 = train_motion_prior(tr, va, p, seed=5)
    m2, h2, c2 = train_motion_prior(tr, va, p, seed=5)
    for k, v in m1.state_dict().items():
        assert torch.equal(v, m2.state_dict()[k]), k
    assert [h["train"]["loss"] for h in h1] == [h["train"]["loss"] for h in h2] and c1 == c2
    assert h1[-1]["val_tf"]["loss"] < 0.7 * h1[0]["val_tf"]["loss"] and h1[2]["train"]["loss"] < 0.7 * h1[0]["train"]["loss"]
    assert [h["p_gt"] for h in h1][:5] == [1.0, 1.0, 1.0, 0.5, 0.0] and c1["epoch"] >= 3
    m3, _, _ = train_motion_prior(tr, va, p, seed=6)
    assert not torch.equal(m3.encoder.net[0].weight, m1.encoder.net[0].weight)
    ev = evaluate_motion_prior(m1, [by[n] for n in val], horizons=(5, 10), stride=5)
    assert ev["rollout_windows"] == 6 and all(math.isfinite(v) for v in ev.values())
    assert 0 < ev["one_step_joints_mm"] < ev["rollout_prior_10_mm"]


def test_train_prior_command_writes_the_priors_with_their_records(store, tmp_path, capsys):
    out = tmp_path / "priors"
    rc = main(["train-prior", str(store), str(out), "--params", json.dumps(TINY), "--seed", "3"])
    text = capsys.readouterr().out
    assert rc == 0, text
    assert "one_step_joints_mm=" in text and "pose_energy_val_median=" in text
    model, info = load_humor(out / "motion_prior.pt")
    meta = info["meta"]
    assert not info["official"] and model.arch == {"latent_size": 48, "width": 64, "depth": 1, "decoder_depth": 1, "groups": 16, "exact_heading": True}
    assert meta["seed"] == 3 and meta["body_backends"] == ["anny"] and meta["fps"] == 30.0 and meta["non_commercial"]
    assert meta["split"]["validation"] == ["walk_b1"] and meta["split"]["train"] == ["walk_a1", "walk_a2", "walk_a3"]
    assert meta["training_command"].startswith("slahmr train-prior ") and "--seed 3" in meta["training_command"]
    assert meta["licence"] == "toy: CC BY-NC 4.0" and len(meta["data_digest"]) == 16 and meta["recipe"]["epochs"] == 8
    gmm, gmeta = load_init_gmm(out / "init_state_gmm.npz")
    assert gmm.n_components == 2 and gmeta["data_digest"] == meta["data_digest"] and gmeta["split"] == meta["split"]
    pose = load_pose_gmm(out / "pose_gmm.npz")
    assert pose.meta["format"] == "slahmr-pose-gmm" and pose.meta["val_energy"]["n"] == 36 and pose.meta["licence"] == meta["licence"]
    rec = json.loads((out / "training.json").read_text())
    assert len(rec["history"]) == 8 and rec["validation_metrics"] == meta["validation_metrics"]
    assert (out / "training_curve.png").stat().st_size > 5_000
    # the checkpoint round trip: the loaded model is the trained one
    x = torch.randn(3, 339)
    torch.manual_seed(0)
    ref = HumorModel(**model.arch)
    ref.load_state_dict(torch.load(out / "motion_prior.pt", weights_only=True)["model"])
    torch.testing.assert_close(model.prior(x)[0], ref.prior(x)[0], rtol=0, atol=0)
    # loadable through the priors configuration, and fit for anny only
    resolve.check_priors({"motion": str(out / "motion_prior.pt"), "init_gmm": str(out / "init_state_gmm.npz"), "pose": str(out / "pose_gmm.npz")}, "anny")


def test_stores_of_different_bodies_are_refused(store, tmp_path, model):
    rec = ClipRecord(name="other", source="o.bvh", source_set="toy", licence="x", attribution="", result=walk(model, 20, 9, 0.0))
    other = write_store(tmp_path / "o.h5", [rec], body_model="anny", body={"gender": "female"}, fps=30.0)
    with pytest.raises(InputError, match="a prior is trained for one body model"):
        load_clip_sets([store, other])
    with pytest.raises(InputError, match="needs at least one clip store"):
        load_clip_sets([])


def test_prior_mean_rollout_is_the_rollout_of_its_latents(clips):
    torch.manual_seed(1)
    m = HumorModel(width=64, depth=1, decoder_depth=1, exact_heading=True).double().eval()
    seq, _ = canonical_windows(clips.clips[1], 6, 10)
    x0 = seq.index(slice(None), 0)
    r, z = m.roll_out_prior(x0, 6)
    again = m.roll_out(x0, z)
    np.testing.assert_allclose(pack_state(r.states).detach().numpy(), pack_state(again.states).detach().numpy(), atol=1e-12)
    torch.testing.assert_close(r.prior_mean, again.prior_mean)
    torch.testing.assert_close(z, r.prior_mean)
    s1 = m.roll_out_prior(x0, 6, sample=True, generator=torch.Generator().manual_seed(0))[1]
    s2 = m.roll_out_prior(x0, 6, sample=True, generator=torch.Generator().manual_seed(0))[1]
    assert torch.equal(s1, s2) and not torch.allclose(s1, z)
    # transition_pairs is what infer encodes
    xp, xn = transition_pairs(seq, exact=True)
    torch.testing.assert_close(m.infer(seq).post_mean, m.posterior(xp, xn)[0])


# ---- the shipped open priors ---------------------------------------------------------------


SHIPPED = REPO / "src" / "slahmr" / "assets" / "priors"


@pytest.mark.skipif(not (SHIPPED / "motion_prior.pt").exists(), reason="open priors not trained yet")
def test_shipped_priors_load_with_their_records():
    rec = json.loads((SHIPPED / "training.json").read_text())
    model, info = resolve.load_motion_prior("open")
    init, imeta = resolve.load_init_prior("open")
    pose = resolve.load_pose_prior("gmm")
    meta = info["meta"]
    assert model.arch == rec["architecture"] and model.exact_heading and model.latent_size == 48
    assert init.n_components == 12 and init.dim == 138 and pose.kind == "gmm"
    for m in (meta, imeta, pose.meta):
        assert m["body_backends"] == ["anny"] and m["data_digest"] == rec["data_digest"] and m["seed"] == rec["seed"]
        assert m["split"] == rec["split"] and m["training_command"] == rec["training_command"]
        assert m["non_commercial"] and "bandai-namco: CC BY-NC 4.0" in m["licence"] and "cmu: " in m["licence"]
        assert "Kobayashi" in m["attribution"] and "NSF EIA-0196217" in m["attribution"]
    val = rec["split"]["validation"]
    assert any("_walk_" in n for n in val) and any("_run_" in n for n in val) and any("turn" in n for n in val)
    assert set(val).isdisjoint(rec["split"]["train"]) and "131_01" in val
    assert resolve.prior_backends("motion", "open")[0] == ("anny",)
    with pytest.raises(ConfigError, match="valid only with body.backend in \\['anny'\\]"):
        resolve.check_prior_body({}, "smplh")
    total = sum(p.stat().st_size for p in SHIPPED.iterdir())
    assert total < 8_000_000, total
    text = (REPO / "LICENSE-DATA").read_text()
    for f in ("motion_prior.pt", "init_state_gmm.npz", "pose_gmm.npz"):
        assert f"src/slahmr/assets/priors/{f}" in text
    assert "CC BY-NC 4.0" in text and "mocap.cs.cmu.edu" in text
    readme = (SHIPPED / "README.md").read_text()
    assert all(n in readme for n in val) and rec["training_command"] in readme


@pytest.mark.skipif(not (SHIPPED / "training.json").exists(), reason="open priors not trained yet")
def test_the_synthetic_truth_animates_clips_the_shipped_prior_never_trained_on():
    from slahmr.synth.people import load_clips
    from slahmr.synth.skeleton import load_skeletons

    split = json.loads((SHIPPED / "training.json").read_text())["split"]
    used = set(load_clips()) | set(load_skeletons().clips)  # the demo's clips and the independent truth's skeletons
    assert len(used) == 17 and used.isdisjoint(split["train"])
    assert all(any(fnmatch.fnmatchcase(n, p) for p in split["rule"]) for n in used)


def test_standardized_training_folds_into_the_plain_model(clips):
    from slahmr.priors.humor import apply_delta
    from slahmr.priors.train import StandardizedHumor, delta_targets

    tr = build_transitions(clips.clips, dtype=torch.float64)
    # the decoder output that maps x_prev onto x_next really does
    y, _ = apply_delta(tr.prev, delta_targets(tr.prev, tr.next))
    np.testing.assert_allclose(y.numpy(), tr.next.numpy(), atol=1e-6)
    torch.manual_seed(2)
    m = StandardizedHumor.from_transitions(build_transitions(clips.clips), width=64, depth=2, decoder_depth=2, exact_heading=True).eval()
    for prm in m.parameters():  # non-trivial weights everywhere
        prm.data.add_(0.05 * torch.randn_like(prm))
    assert type(m.fold()) is HumorModel and set(m.fold().state_dict()) == set(HumorModel(**m.arch).state_dict())
    z = torch.randn(50, 48, dtype=torch.float64)
    for dtype, tol in ((torch.float64, 1e-10), (torch.float32, 2e-4)):  # exact, and float32 rounding
        xp, xn, zz = tr.prev[:50].to(dtype), tr.next[:50].to(dtype), z.to(dtype)
        a_m = m.to(dtype)
        a_p = a_m.fold().eval()
        with torch.no_grad():
            for a, b in ((a_m.posterior(xp, xn), a_p.posterior(xp, xn)), (a_m.prior(xp), a_p.prior(xp)), (a_m.decode_packed(xp, zz), a_p.decode_packed(xp, zz))):
                for u, v in zip(a, b):
                    torch.testing.assert_close(u, v, rtol=tol, atol=tol)
