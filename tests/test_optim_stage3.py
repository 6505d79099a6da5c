"""Stage 3 (motion prior): frames, tracks in their own time, floors, terms, schedule, fallback, end to end."""

import math

import numpy as np
import pytest
import torch

from slahmr.config import step_params
from slahmr.geometry import rotmat_to_rotvec, rotvec_to_rotmat
from slahmr.optim import losses
from slahmr.optim.floor import (
    canonical_prior_frames,
    cluster_heights,
    estimate_floors,
    floor_from_vector,
    height_above,
    params_from_frame,
    params_to_frame,
    points_from_frame,
    points_to_frame,
)
from slahmr.optim.horizon import HorizonSchedule
from slahmr.optim.motion import MotionScene, TrackSync
from slahmr.optim.stage3 import fit_stage3, initial_floors, stage3_config
from slahmr.priors.humor import motion_prior_nll
from slahmr.priors.state import init_state_features
from stage3_models import stage2_start, tiny_init_gmm, tiny_motion
from toy_body import ToyBody

D = torch.float64


@pytest.fixture(scope="module", autouse=True)
def one_thread():
    """One torch thread, as the fit runs (two are many times slower on these small operations)."""
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


def random_rigid(B, g):
    R = rotvec_to_rotmat(torch.randn(B, 3, generator=g, dtype=D))
    return R, torch.randn(B, 3, generator=g, dtype=D)


# ---- frames ---------------------------------------------------------------------------------


def test_change_of_frame_moves_the_pelvis_not_trans():
    """Body joints of the transformed parameters are the transformed joints (the J0 subtlety)."""
    g = torch.Generator().manual_seed(0)
    body = ToyBody(D)
    B, T = 2, 3
    shape = torch.randn(B, 2, generator=g, dtype=D)
    J0 = body.rest_joints(shape)[:, 0]
    root = torch.randn(B, T, 3, generator=g, dtype=D)
    pose = 0.3 * torch.randn(B, T, 21, 3, generator=g, dtype=D)
    trans = torch.randn(B, T, 3, generator=g, dtype=D)
    R, t = random_rigid(B, g)
    joints = body.joints(root, pose, trans, shape[:, None])
    Rp, tp = params_to_frame(R, t, rotvec_to_rotmat(root), trans, J0)
    joints_p = body.joints(rotmat_to_rotvec(Rp), pose, tp, shape[:, None])
    torch.testing.assert_close(joints_p, points_to_frame(R, t, joints), atol=1e-10, rtol=0)
    # naive R trans + t is wrong whenever J0 is not 0
    assert (R[:, None] @ trans[..., None])[..., 0].add(t[:, None]).sub(tp).abs().max() > 1e-3
    # round trips
    Rb, tb = params_from_frame(R, t, Rp, tp, J0)
    torch.testing.assert_close(Rb, rotvec_to_rotmat(root), atol=1e-12, rtol=0)
    torch.testing.assert_close(tb, trans, atol=1e-12, rtol=0)
    torch.testing.assert_close(points_from_frame(R, t, points_to_frame(R, t, joints)), joints, atol=1e-12, rtol=0)


def test_canonical_prior_frame_puts_the_first_state_where_humor_wants_it():
    g = torch.Generator().manual_seed(1)
    body = ToyBody(D)
    shape = torch.randn(2, 2, generator=g, dtype=D)
    J0 = body.rest_joints(shape)[:, 0]
    n, d = floor_from_vector(torch.tensor([[0.05, 1.3, -0.1]], dtype=D))
    n, d = n.expand(2, 3), d.expand(2)
    # upright people in the y-down world (SMPL y-up -> rotate pi about x), turned about the up axis
    R0 = rotvec_to_rotmat(torch.tensor([[0.0, 0.7, 0.0], [0.0, -2.0, 0.0]], dtype=D)) @ rotvec_to_rotmat(torch.tensor([math.pi, 0.0, 0.0], dtype=D))
    trans0 = torch.tensor([[0.3, 0.2, 4.0], [-1.0, 0.4, 6.0]], dtype=D)
    R, t = canonical_prior_frames(R0, trans0, J0, n, d)
    Rp, tp = params_to_frame(R, t, R0, trans0, J0)
    torch.testing.assert_close(tp[:, :2], torch.zeros(2, 2, dtype=D), atol=1e-12, rtol=0)  # trans_xy = 0
    assert torch.allclose(R[:, 2], n)  # z = floor normal
    right = -Rp[:, :, 0]  # the body's right is +x (no y component)
    assert (right[:, 1].abs() < 1e-12).all() and (right[:, 0] > 0).all()
    # heights are preserved: the pelvis z in the prior frame is its height above the floor
    pelvis_w = trans0 + J0
    torch.testing.assert_close((tp + J0)[:, 2], height_above(pelvis_w, n[0], d[0]), atol=1e-12, rtol=0)


# ---- tracks in their own time -------------------------------------------------------------


def test_track_sync_gathers_pads_and_scatters():
    mask = torch.zeros(3, 8, dtype=torch.bool)
    mask[0, 0:8] = True
    mask[1, 2:6] = True
    mask[2, 5:8] = True
    sync = TrackSync.from_mask(mask)
    assert sync.S == 8 and sync.start.tolist() == [0, 2, 5] and sync.length.tolist() == [8, 4, 3]
    x = torch.arange(24, dtype=D).reshape(3, 8)[..., None].expand(3, 8, 2)
    y = sync.gather(x)
    assert y[1, :, 0].tolist() == [10, 11, 12, 13, 13, 13, 13, 13]  # padded by repeating the last frame
    assert y[2, :3, 0].tolist() == [21, 22, 23]
    back, m = sync.scatter(y)
    assert torch.equal(m, mask)
    assert torch.equal(back[mask], x[mask]) and (back[~mask] == 0).all()
    # a horizon of 2 covers each track's first two frames
    _, m2 = sync.scatter(y, H=2)
    assert m2.sum(1).tolist() == [2, 2, 2] and m2[1, 2:4].all() and m2[2, 5:7].all()
    cams = torch.arange(8, dtype=D)[:, None]
    assert sync.gather_frames(cams)[2, :, 0].tolist() == [5, 6, 7, 7, 7, 7, 7, 7]
    with pytest.raises(ValueError, match="contiguous"):
        TrackSync.from_mask(torch.tensor([[True, False, True]]))


# ---- floors ----------------------------------------------------------------------------------


def _feet_joints(B, T, heights, g, up=torch.tensor([0.0, -1.0, 0.0], dtype=D)):
    """Joints whose feet (10, 11) lie on planes y = -h_b (y-down world) with 1 cm noise, spread on the floor."""
    J = torch.zeros(B, T, 22, 3, dtype=D)
    xz = torch.rand(B, T, 2, generator=g, dtype=D) * 6 - 3
    for b in range(B):
        for j in (10, 11):
            J[b, :, j, 0], J[b, :, j, 2] = xz[b, :, 0], xz[b, :, 1] + 5
            J[b, :, j, 1] = -heights[b] + 0.01 * torch.randn(T, generator=g, dtype=D) + (-0.1 if j == 11 else 0.0)  # foot 11 10 cm higher
    return J


def test_floor_clusters_people_on_different_levels():
    g = torch.Generator().manual_seed(0)
    up = torch.tensor([0.0, -1.0, 0.0], dtype=D)
    J = _feet_joints(4, 30, [-1.6, -1.55, -0.6, -1.62], g)  # person 2 stands 1 m higher
    mask = torch.ones(4, 30, dtype=torch.bool)
    n, d, idx = estimate_floors(J, mask, up, cluster_gap=0.5)
    assert idx.tolist() == [0, 0, 1, 0] and n.shape == (2, 3)
    torch.testing.assert_close(n[0], up, atol=0.01, rtol=0)
    # the lower foot (10) is on the plane; heights are the offsets along the up normal
    assert float(d[0]) == pytest.approx(-1.6, abs=0.05) and float(d[1]) == pytest.approx(-0.6, abs=0.02)
    n1, d1, idx1 = estimate_floors(J, mask, up, cluster_gap=0.0)  # clustering off: one floor
    assert idx1.tolist() == [0, 0, 0, 0] and n1.shape == (1, 3)
    assert cluster_heights(torch.tensor([0.0, 2.0, 0.1, 2.05, 5.0]), 0.5).tolist() == [0, 1, 0, 1, 2]


def test_floor_normal_of_one_straight_walk_comes_from_the_bodies():
    g = torch.Generator().manual_seed(0)
    T = 40
    J = torch.zeros(1, T, 22, 3, dtype=D)
    tilt = torch.tensor([0.0, -1.0, 0.2], dtype=D)
    tilt = tilt / tilt.norm()
    along = torch.linspace(0, 3, T, dtype=D)
    for j in (10, 11):  # feet on a line along x, 1.5 m below the camera
        J[0, :, j, 0] = along
        J[0, :, j, 1] = 1.5 + 0.001 * torch.randn(T, generator=g, dtype=D)
        J[0, :, j, 2] = 5.0
    n, d, _ = estimate_floors(J, torch.ones(1, T, dtype=torch.bool), tilt)
    torch.testing.assert_close(n[0], tilt, atol=1e-3, rtol=0)  # the line leaves the tilt about it open


# ---- the horizon schedule -------------------------------------------------------------------


def test_schedule_follows_the_official_bookkeeping():
    s = HorizonSchedule(100)
    assert s.num_steps == 240 and s.n_chunks == 10
    assert [s.horizon(i) for i in (0, 19, 20, 39, 40, 219)] == [10, 10, 20, 20, 30, 100]
    # a loss that keeps falling fast: the horizon grows by time only, every 20 steps
    s = HorizonSchedule(100)
    loss, hs = 1e6, []
    for i in range(240):
        hs.append(s.horizon(i))
        loss -= 1000.0
        if s.update(i, loss):
            break
    assert hs[:21] == [10] * 20 + [20] and hs[39:42] == [20, 30, 30]
    # i - last_updated >= 20 forces an advance at step 20 as well: add_chunk keeps pace with time
    assert s.add_chunk >= 10 and hs[-1] == 100 and i == 219 + 1  # 20 more steps at the full horizon
    # a stalled loss advances after more than 5 steps at a horizon
    s = HorizonSchedule(100)
    loss = 1000.0
    hs = []
    for i in range(240):
        hs.append(s.horizon(i))
        loss -= 1.0
        if s.update(i, loss):
            break
    assert hs[:8] == [10] * 7 + [20]  # steps 0..6 at 10 (advance decided at step 6)
    assert hs[-1] == 100 and i < 100
    # no change right after an advance stops the loop
    s = HorizonSchedule(30)
    stops = [s.update(i, l) for i, l in enumerate([10.0, 9.0, 8.0, 7.0, 6.0, 5.0, 4.0, 4.0])]
    assert stops == [False] * 7 + [True]


def test_whole_track_schedule_and_the_fast_mode_settings():
    s = HorizonSchedule.from_config(57, {"chunk_size": None, "init_steps": 10, "chunk_steps": 10, "max_chunk_steps": 10})
    assert s.n_chunks == 1 and all(s.horizon(i) == 57 for i in range(30))
    cfg = stage3_config(step_params("fit", {"stage3": {"mode": "fast", "fast": {"weights": {"motion_prior": 0.1}}}})["stage3"])
    assert cfg["schedule"]["chunk_size"] is None and cfg["max_iter"] == 20 and cfg["max_steps"] == 10
    # fast weights merge over the full mode's: the given one changes, the rest stay
    assert cfg["weights"]["motion_prior"] == 0.1 and cfg["weights"]["continuity"] == 1000.0 and cfg["weights"]["bone_length"] == 2000.0
    full = stage3_config(step_params("fit", {"stage3": {}})["stage3"])
    assert full["weights"]["motion_prior"] == 0.075 and full["schedule"]["chunk_size"] == 10 and full["max_iter"] is None


# ---- the scene: one evaluation and its terms ----------------------------------------------


@pytest.fixture(scope="module")
def start():
    return stage2_start(B=2, T=24)


def _scene(start, mask_second=True):
    chunk, truth, body, prior, s2, p = start
    if mask_second:  # make the second track start late: tracks in their own time
        chunk.vis[1, :6] = -1
        chunk.keypoints[1, :6] = 0.0
    cfg = stage3_config(p["stage3"])
    from slahmr.optim.stages import world_joints

    floors, idx = initial_floors(chunk, world_joints(body, s2), s2.root_orient, cfg["floor"])
    scene = MotionScene(chunk, body, prior, tiny_motion(), tiny_init_gmm(), idx)
    v = scene.init_vars(s2.trans, s2.root_orient, s2.pose_z, s2.pose_body, s2.shape, s2.log_alpha, floors)
    return scene, v, cfg


def test_prediction_starts_at_the_variables_and_terms_match_their_definitions(start):
    chunk, truth, body, prior, s2, p = start
    scene, v, cfg = _scene((chunk.__class__(**{**chunk.__dict__, "vis": chunk.vis.clone(), "keypoints": chunk.keypoints.clone()}), *start[1:]))
    H = 12
    pr = scene.predict(v, H)
    torch.testing.assert_close(pr.trans_w[:, 0], v.trans, atol=1e-9, rtol=0)
    torch.testing.assert_close(rotmat_to_rotvec(pr.root_R_w[:, 0]), v.root_orient, atol=1e-9, rtol=0)
    torch.testing.assert_close(pr.joints_w, body.joints(rotmat_to_rotvec(pr.root_R_w), pr.pose_body, pr.trans_w, v.shape[:, None]), atol=1e-9, rtol=0)
    terms = scene.terms(v, pr)
    m = pr.mask
    assert m.sum(1).tolist() == [12, 12] and scene.sync.start.tolist() == [0, 6]
    # the 2D term in track time equals the official one on rollouts scattered into the timeline
    kp_t, tm = scene.sync.scatter(pr.keypoints_w, H)
    sc = scene.chunk
    official = losses.reprojection(kp_t, sc.keypoints, sc.cam_R, sc.cam_t, sc.intrins, v.log_alpha.exp(), 100.0, tm)
    assert float(terms["joints2d"]) == pytest.approx(float(official), rel=1e-10)
    nll = motion_prior_nll(v.latents[:, : H - 1], pr.prior_mean, pr.prior_var)
    assert float(terms["motion_prior"]) == pytest.approx(float(nll.sum()), rel=1e-10)
    gmm = scene.init_gmm.neg_log_prob(init_state_features(pr.x0)).sum()
    assert float(terms["init_motion_prior"]) == pytest.approx(float(gmm) * scene.S / H, rel=1e-10)
    c22 = pr.contacts @ scene.contact_expand
    assert c22[..., [1, 2, 3]].abs().max() == 0 and torch.equal(c22[:, 0], c22[:, 1])
    want_h = (c22 * torch.relu(pr.joints_p[..., 2].abs() - 0.08)).sum()
    assert float(terms["contact_height"]) == pytest.approx(float(want_h), rel=1e-10)
    d = (pr.joints_p - pr.joints_reg) ** 2
    assert float(terms["joint_consistency"]) == pytest.approx(0.5 * float(d.sum()), rel=1e-10)
    assert float(terms["shape_prior"]) == pytest.approx(float((v.shape**2).sum()) * chunk.T, rel=1e-10)


def test_a_shorter_track_counts_only_its_own_frames(start):
    chunk = start[0]
    ch = chunk.__class__(**{**chunk.__dict__, "vis": chunk.vis.clone(), "keypoints": chunk.keypoints.clone()})
    scene, v, _ = _scene((ch, *start[1:]))
    pr = scene.predict(v, scene.S)
    assert pr.mask.sum(1).tolist() == [24, 18]
    nll = motion_prior_nll(v.latents, pr.prior_mean, pr.prior_var)
    want = nll[0].sum() + nll[1, :17].sum()  # 17 transitions into the 18 frames of track 1
    assert float(scene.terms(v, pr)["motion_prior"]) == pytest.approx(float(want), rel=1e-10)


# ---- the whole stage ------------------------------------------------------------------------


def _cfg(p, **over):
    fb = {**p["stage3"]["fallback"], **over.pop("fallback", {})}
    cfg = {**p["stage3"], "max_steps": 4, "max_iter": 3, "fallback": fb, **over}
    cfg["schedule"] = {**p["stage3"]["schedule"], "chunk_size": 8, "init_steps": 2, "chunk_steps": 1}
    return cfg


def test_stage3_runs_grows_the_horizon_and_is_deterministic(start):
    chunk, truth, body, prior, s2, p = start
    motion, gmm = tiny_motion(), tiny_init_gmm()
    cfg = _cfg(p, fallback={"data_ratio": 1e6, "slack_px": 1e3})
    r1 = fit_stage3(chunk, body, prior, motion, gmm, s2, cfg, p["lbfgs"], p["sigma_px"])
    assert not r1.fallback and r1.state.run.steps == 4
    assert r1.horizons == [8, 8, 8, 16, 24]
    assert r1.state.trans.shape == (2, 24, 3) and r1.contacts.shape == (2, 24, 22)
    assert torch.isfinite(r1.joints).all() and r1.track_mask.all()
    assert ((r1.contacts >= 0) & (r1.contacts <= 1)).all()
    # the loss history starts at the initial state and falls at the first horizon
    tot = r1.state.run.history["total"]
    assert len(tot) == 5 and tot[1] < tot[0]
    r2 = fit_stage3(chunk, body, prior, motion, gmm, s2, cfg, p["lbfgs"], p["sigma_px"])
    assert torch.equal(r1.state.trans, r2.state.trans) and torch.equal(r1.latents, r2.latents)


def test_a_forced_failure_falls_back_to_stage2(start, monkeypatch):
    chunk, truth, body, prior, s2, p = start
    gmm = tiny_init_gmm()
    # a 2D error limit no result can meet
    res = fit_stage3(chunk, body, prior, tiny_motion(), gmm, s2, _cfg(p, fallback={"data_ratio": 0.0, "slack_px": 0.0}), p["lbfgs"], p["sigma_px"])
    assert res.fallback and "2D error" in res.fallback_reason and res.flags[-1].startswith("fallback_to_stage2")
    torch.testing.assert_close(res.state.trans, s2.trans)
    assert res.data_error_px2 > 0 and res.stage2_data_error_px2 >= 0
    assert ((res.contacts >= 0) & (res.contacts <= 1)).all() and res.contacts.abs().sum() > 0
    # the saved latents are stage 2's posterior means, amortised (variables 0) or not (variables = the means)
    plain = fit_stage3(chunk, body, prior, tiny_motion(), gmm, s2, _cfg(p, amortise_latents=False, fallback={"data_ratio": 0.0, "slack_px": 0.0}),
                       p["lbfgs"], p["sigma_px"])
    assert plain.fallback and res.latents.abs().max() > 0
    torch.testing.assert_close(res.latents, plain.latents, atol=1e-9, rtol=0)
    # the loss rule: an optimiser that returns a worse point (every frame moved 0.3 m) is rejected
    import slahmr.optim.stage3 as st3

    real = st3.optimise

    def worse(scene, v0, *a, **k):
        v, run, horizons, slog = real(scene, v0, *a, **k)
        v = v0.detached()
        v.trans += 0.3
        v.seg_trans += 0.3
        v.seg_joints += 0.3
        return v, run, horizons, slog

    monkeypatch.setattr(st3, "optimise", worse)
    res = fit_stage3(chunk, body, prior, tiny_motion(), gmm, s2, _cfg(p, fallback={"data_ratio": None}), p["lbfgs"], p["sigma_px"])
    assert res.fallback and "ends above its value at stage 2's trajectory" in res.fallback_reason
    assert res.loss > res.stage2_loss > 0
    torch.testing.assert_close(res.state.trans, s2.trans)
    monkeypatch.undo()
    res = fit_stage3(chunk, body, prior, tiny_motion(), gmm, s2, _cfg(p, fallback={"data_ratio": None}), p["lbfgs"], p["sigma_px"])
    assert not res.fallback and res.loss < res.stage2_loss
    # a motion prior that produces NaN: numerical failure, same fallback
    bad = tiny_motion()
    with torch.no_grad():
        bad.decoder.net[0].bias.fill_(float("nan"))
    res = fit_stage3(chunk, body, prior, bad, gmm, s2, _cfg(p), p["lbfgs"], p["sigma_px"])
    assert res.fallback and "numerical failure" in res.fallback_reason
    torch.testing.assert_close(res.joints, torch.as_tensor(res.joints))  # finite stage-2 joints
    assert torch.isfinite(res.state.trans).all() and torch.equal(res.state.trans, s2.trans)


def test_segments_reproduce_the_single_rollout_when_activated(start):
    """Multiple shooting, activated from the rollout, is the official rollout (and the continuity term 0)."""
    chunk, truth, body, prior, s2, p = start
    ch = chunk.__class__(**{**chunk.__dict__, "vis": chunk.vis.clone(), "keypoints": chunk.keypoints.clone()})
    scene1, v1, _ = _scene((ch, *start[1:]), mask_second=False)
    scene1.motion = tiny_motion(exact_heading=True)  # (HuMoR's heading numerics differ by ~1e-6 m between the two)
    scene5 = MotionScene(scene1.chunk, body, prior, scene1.motion, scene1.init_gmm, scene1.floor_index, segment_frames=5)
    v1 = scene1.init_vars(s2.trans, s2.root_orient, s2.pose_z, s2.pose_body, s2.shape, s2.log_alpha, v1.floors)
    v5 = scene5.init_vars(s2.trans, s2.root_orient, s2.pose_z, s2.pose_body, s2.shape, s2.log_alpha, v1.floors)
    assert v5.segments == 5 and v5.seg_trans.shape == (2, 4, 3)
    assert scene5.activate_segments(v5, 0, 24) and not scene5.activate_segments(v5, 24, 24)
    a, b = scene1.predict(v1, 24), scene5.predict(v5, 24)
    for x, y in ((a.trans_w, b.trans_w), (a.joints_w, b.joints_w), (a.joints_reg, b.joints_reg), (a.contacts, b.contacts), (a.prior_mean, b.prior_mean)):
        torch.testing.assert_close(x, y, atol=1e-8, rtol=0)
    t = scene5.terms(v5, b)
    assert float(t["continuity"]) < 1e-12 and b.seg_mask.all()
    assert float(scene1.terms(v1, a)["continuity"]) == 0.0
    # moving a start 10 cm breaks continuity there and, as the rollout moves along (translation
    # equivariance), at the next start: 2 tracks x 2 defects of 0.1 m
    v5.seg_trans[:, 1, 0] += 0.1
    assert float(scene5.terms(v5, scene5.predict(v5, 24))["continuity"]) == pytest.approx(0.5 * 2 * 2 * 0.01, rel=1e-6)


def test_trajectory_starts_keep_stage2_and_the_anchored_scale_keeps_the_cameras_view(start):
    """Per-frame starts from stage 2 (``segment_init: trajectory``) are stage 2 exactly; with the
    scale anchored to the camera centres, changing alpha alone moves every frame by
    ``(alpha - alpha_ref) c_t`` and leaves the 2D term unchanged (a change of variables)."""
    chunk, truth, body, prior, s2, p = start
    ch = chunk.__class__(**{**chunk.__dict__, "vis": chunk.vis.clone(), "keypoints": chunk.keypoints.clone()})
    base, v0, _ = _scene((ch, *start[1:]), mask_second=False)
    scenes = {
        a: MotionScene(base.chunk, body, prior, base.motion, base.init_gmm, base.floor_index, segment_frames=1, segment_init="trajectory", anchor_scale=a)
        for a in (False, True)
    }
    vs = {a: sc.init_vars(s2.trans, s2.root_orient, s2.pose_z, s2.pose_body, s2.shape, s2.log_alpha, v0.floors) for a, sc in scenes.items()}
    S = base.S
    preds = {a: scenes[a].predict(vs[a], S) for a in scenes}
    # trajectory starts: every frame is stage 2's state, with or without the anchor (alpha = alpha_ref)
    assert not scenes[True].activate_segments(vs[True], 0, S)
    for a in scenes:
        torch.testing.assert_close(preds[a].trans_w, s2.trans, atol=1e-8, rtol=0)
        torch.testing.assert_close(preds[a].joints_w, body.joints(s2.root_orient, s2.pose_body, s2.trans, s2.shape[:, None]), atol=1e-8, rtol=0)
    e = {a: float(scenes[a].terms(vs[a], preds[a])["joints2d"]) for a in scenes}
    assert e[True] == pytest.approx(e[False], rel=1e-12)
    # change the scale only
    d_alpha = 0.7
    for a in scenes:
        with torch.no_grad():
            vs[a].log_alpha.copy_(torch.log(vs[a].log_alpha.exp() + d_alpha))
    moved = {a: scenes[a].predict(vs[a], S) for a in scenes}
    c = scenes[True].cam_centre
    assert (c[:, 1:] - c[:, :1]).norm(dim=-1).max() > 0.1  # the camera translates
    torch.testing.assert_close(moved[True].trans_w, s2.trans + d_alpha * c, atol=1e-8, rtol=0)
    torch.testing.assert_close(moved[True].joints_w, preds[True].joints_w + d_alpha * c[:, :, None], atol=1e-8, rtol=0)
    torch.testing.assert_close(moved[False].trans_w, preds[False].trans_w, atol=1e-8, rtol=0)  # plain: people stay put in the world
    e2 = {a: float(scenes[a].terms(vs[a], moved[a])["joints2d"]) for a in scenes}
    assert e2[True] == pytest.approx(e[True], rel=1e-9)
    assert e2[False] > 1.5 * e[False]
    # the world velocities of the states move with the camera centre's velocity
    x = scenes[True].first_state(vs[True])[0]
    R_w2p = moved[True].R_w2p
    want_v = torch.einsum("bij,bj->bi", R_w2p, d_alpha * scenes[True].cam_centre_vel[:, 0])
    x_plain = scenes[False].first_state(vs[False])[0]
    torch.testing.assert_close(x.trans_vel - x_plain.trans_vel, want_v, atol=1e-8, rtol=0)


def test_amortised_latents_are_the_posterior_means_plus_the_variable(start):
    """With ``amortise_latents`` the variables start at 0 and the transitions' latents are the
    encoder's posterior means of the current states: at the start the prediction is the plain
    one; when a state moves, the latents of its two transitions follow."""
    chunk, truth, body, prior, s2, p = start
    ch = chunk.__class__(**{**chunk.__dict__, "vis": chunk.vis.clone(), "keypoints": chunk.keypoints.clone()})
    base, v0, _ = _scene((ch, *start[1:]), mask_second=False)
    kw = dict(segment_frames=1, segment_init="trajectory", anchor_scale=True)
    plain = MotionScene(base.chunk, body, prior, base.motion, base.init_gmm, base.floor_index, **kw)
    amort = MotionScene(base.chunk, body, prior, base.motion, base.init_gmm, base.floor_index, amortise_latents=True, **kw)
    assert amort.amortise_latents and not plain.amortise_latents
    args = (s2.trans, s2.root_orient, s2.pose_z, s2.pose_body, s2.shape, s2.log_alpha, v0.floors)
    vp, va = plain.init_vars(*args), amort.init_vars(*args)
    assert va.latents.abs().max() == 0 and vp.latents.abs().max() > 0
    S = base.S
    a, b = plain.predict(vp, S), amort.predict(va, S)
    torch.testing.assert_close(b.latents, vp.latents, atol=1e-9, rtol=0)
    for k in ("trans_w", "joints_w", "joints_reg", "contacts", "prior_mean"):
        torch.testing.assert_close(getattr(b, k), getattr(a, k), atol=1e-9, rtol=0)
    ta, tb = plain.terms(vp, a), amort.terms(va, b)
    for k in ta:
        assert float(tb[k]) == pytest.approx(float(ta[k]), rel=1e-9, abs=1e-9), k
    # move the start of frame 5 of track 0: only transitions 4 -> 5 and 5 -> 6 change their latents
    with torch.no_grad():
        va.seg_trans[0, 4] += 0.05
    z = amort.predict(va, S).latents
    changed = (z - b.latents).abs().amax(-1) > 1e-9
    assert changed[0].nonzero().flatten().tolist() == [4, 5] and not changed[1].any()
    # other formulations refuse it (the latents there are not between two state variables)
    for over in ({"segment_frames": 2}, {"segment_init": "rollout"}):
        with pytest.raises(ValueError, match="amortise_latents needs"):
            MotionScene(base.chunk, body, prior, base.motion, base.init_gmm, base.floor_index, **{**kw, **over}, amortise_latents=True)
