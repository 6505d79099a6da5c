"""Stage 3 (motion prior): frames, tracks in their own time, floors, terms, schedule, fallback, end to end."""

import math

import pytest
import torch

from slahmr.config import step_params
from slahmr.geometry import rotmat_to_rotvec, rotvec_to_rotmat
from slahmr.optim import losses
from slahmr.optim.floor import cluster_heights, estimate_floors, floor_from_vector, height_above, initial_floors
from slahmr.optim.horizon import HorizonSchedule
from slahmr.optim.motion import TERMS, MotionScene
from slahmr.optim.motion_states import OBJECTIVES
from slahmr.optim.prior_frame import canonical_prior_frames, params_from_frame, params_to_frame, points_from_frame, points_to_frame
from slahmr.optim.stage3 import fit_stage3, stage3_config
from slahmr.optim.track_time import TrackSync
from slahmr.priors.humor import motion_prior_nll, roll_out_reference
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


def _feet_joints(B, T, heights, g):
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
    assert cfg["schedule"]["chunk_size"] is None and cfg["max_steps"] == 10 and cfg["schedule"]["init_steps"] == 10
    # the fast block holds only what differs: the rest is the full mode's (max_iter: steps.fit.lbfgs's)
    assert cfg["max_iter"] is None and cfg["schedule"]["small_change"] == 20.0
    # fast weights merge over the full mode's: the given one changes, the rest stay
    assert cfg["weights"]["motion_prior"] == 0.1 and cfg["weights"]["continuity"] == 1000.0 and cfg["weights"]["bone_length"] == 2000.0
    user = stage3_config(step_params("fit", {"stage3": {"mode": "fast", "weights": {"bone_length": 5.0}, "schedule": {"small_change": 3.0}}})["stage3"])
    assert user["weights"]["bone_length"] == 5.0 and user["schedule"]["small_change"] == 3.0  # a full-mode setting carries into fast
    full = stage3_config(step_params("fit", {"stage3": {}})["stage3"])
    assert full["weights"]["motion_prior"] == 0.075 and full["schedule"]["chunk_size"] == 10 and full["max_iter"] is None


# the measured option of docs/optimisation.md, "Stage-3 solver" (its scales abridged)
SCALED_WHOLE = {
    "max_steps": 40,
    "schedule": {"chunk_size": None, "init_steps": 40, "chunk_steps": 40, "max_chunk_steps": 40, "min_chunk_steps": 40},
    "variable_scale": {"trans": 0.37, "latents": 36.0, "frame_pose_z": 3.1, "frame_trans_vel": 36.0, "frame_joints_vel": 35.0},
}


def test_the_default_objective_may_have_its_own_solver_settings_the_official_one_never():
    st3 = step_params("fit", {})["stage3"]
    assert st3["default_objective"] == {} and stage3_config(st3, "default") == stage3_config(st3, "official") == stage3_config(st3)
    st3 = step_params("fit", {"stage3": {"default_objective": SCALED_WHOLE}})["stage3"]
    official = stage3_config(st3, "official")
    assert official["schedule"]["chunk_size"] == 10 and official["variable_scale"] == {} and official["max_steps"] is None
    assert "default_objective" not in official
    default = stage3_config(st3, "default")
    assert default["schedule"]["chunk_size"] is None and default["max_steps"] == 40 and default["schedule"]["init_steps"] == 40
    assert default["variable_scale"] == SCALED_WHOLE["variable_scale"] and default["schedule"]["small_change"] == 20.0  # key by key
    fast = stage3_config({**st3, "mode": "fast"}, "default")  # fast merges last: 10 steps, still the scaled variables
    assert fast["max_steps"] == 10 and fast["schedule"]["init_steps"] == 10 and fast["variable_scale"] == default["variable_scale"]
    # a setting changed from its default wins over the block; the rest of the block still applies
    over = {"default_objective": SCALED_WHOLE, "max_steps": 3, "schedule": {"init_steps": 7}, "variable_scale": {"latents": 2.0}}
    user = stage3_config(step_params("fit", {"stage3": over})["stage3"], "default")
    assert user["max_steps"] == 3 and user["schedule"]["init_steps"] == 7 and user["schedule"]["chunk_size"] is None
    assert user["variable_scale"] == {**SCALED_WHOLE["variable_scale"], "latents": 2.0}


def test_the_schema_knows_the_terms_and_the_objectives():
    from slahmr import ConfigError
    from slahmr.config import schema

    fit = schema()["$defs"]["fit"]["properties"]
    st3 = fit["stage3"]["properties"]
    assert tuple(st3["weights"]["properties"]) == TERMS
    assert tuple(st3["fast"]["properties"]["weights"]["propertyNames"]["enum"]) == TERMS
    assert tuple(fit["objective"]["enum"]) == OBJECTIVES and step_params("fit", {})["objective"] == "default"
    with pytest.raises(ConfigError, match="bone_lenght"):
        step_params("fit", {"stage3": {"fast": {"weights": {"bone_lenght": 1.0}}}})
    with pytest.raises(ConfigError, match="segment_frames"):  # the removed formulation switches
        step_params("fit", {"stage3": {"segment_frames": 0}})


# ---- the scene: one evaluation and its terms ----------------------------------------------


@pytest.fixture(scope="module")
def start():
    return stage2_start(B=2, T=24)


def _scene(start, mask_second=True, objective="official"):
    chunk, truth, body, prior, s2, p = start
    if mask_second:  # make the second track start late: tracks in their own time
        chunk.vis[1, :6] = -1
        chunk.keypoints[1, :6] = 0.0
    cfg = stage3_config(p["stage3"])
    from slahmr.optim.stages import world_joints

    floors, idx = initial_floors(chunk, world_joints(body, s2), s2.root_orient, cfg["floor"])
    scene = MotionScene(chunk, body, prior, tiny_motion(), tiny_init_gmm(), idx, objective=objective)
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
    """A short run of the chunked horizon with either objective (``default_objective: {}``, the
    default: the official solver, so the default objective's numbers below are those of its formulation)."""
    fb = {**p["stage3"]["fallback"], **over.pop("fallback", {})}
    cfg = {**p["stage3"], "max_steps": 4, "max_iter": 3, "fallback": fb, "default_objective": {}, **over}
    cfg["schedule"] = {**p["stage3"]["schedule"], "chunk_size": 8, "init_steps": 2, "chunk_steps": 1}
    return cfg


def _fit(start, cfg, objective="default", motion=None):
    chunk, _truth, body, prior, s2, p = start
    return fit_stage3(chunk, body, prior, motion or tiny_motion(), tiny_init_gmm(), s2, cfg, p["lbfgs"], p["sigma_px"], objective=objective)


@pytest.mark.parametrize("objective", OBJECTIVES)
def test_stage3_runs_grows_the_horizon_and_is_deterministic(start, objective):
    chunk, _truth, _body, _prior, _s2, p = start
    cfg = _cfg(p, fallback={"data_ratio": 1e6, "slack_px": 1e3})
    r1 = _fit(start, cfg, objective)
    assert not r1.fallback and r1.state.run.steps == 4 and r1.state.run.opt_scale == chunk.opt_scale
    assert r1.horizons == [8, 8, 8, 16, 24]
    assert r1.state.trans.shape == (2, 24, 3) and r1.contacts.shape == (2, 24, 22)
    assert torch.isfinite(r1.joints).all() and r1.track_mask.all()
    assert ((r1.contacts >= 0) & (r1.contacts <= 1)).all()
    # the loss history starts at the initial state and falls at the first horizon
    tot = r1.state.run.history["total"]
    assert len(tot) == 5 and tot[1] < tot[0]
    # stage 2's trajectory has a stage-3 loss only where the variables represent it
    assert math.isnan(r1.stage2_loss) == (objective == "official") and (r1.max_defect_m > 0) == (objective == "default")
    r2 = _fit(start, cfg, objective)
    assert torch.equal(r1.state.trans, r2.state.trans) and torch.equal(r1.latents, r2.latents)


def test_the_scaled_whole_track_solver_runs_the_whole_track_on_scaled_variables(start):
    chunk, _truth, _body, _prior, _s2, p = start
    solver = {**SCALED_WHOLE, "max_steps": 3, "max_iter": 3}
    fb = {**p["stage3"]["fallback"], "data_ratio": 1e6, "slack_px": 1e3}
    cfg = {**p["stage3"], "fallback": fb, "default_objective": solver}  # the schedule at its default: the block's applies
    r1 = _fit(start, cfg, "default")
    assert not r1.fallback and r1.state.run.steps == 3 and r1.horizons == [24] * 4
    tot = r1.state.run.history["total"]
    assert tot[-1] < tot[0] and r1.loss < r1.stage2_loss
    r2 = _fit(start, cfg, "default")
    assert torch.equal(r1.state.trans, r2.state.trans) and r1.state.alpha == r2.state.alpha
    # the scales change the path, not the problem: unscaled, the same whole-track run ends elsewhere
    plain = _fit(start, {**cfg, "default_objective": {**solver, "variable_scale": {}}}, "default")
    assert plain.horizons == r1.horizons and not torch.equal(plain.state.trans, r1.state.trans)


# (loss, alpha, sum of trans, sum of |latents|, evaluations) of the fit below, computed with main at 62d3d2f
REFERENCE = {
    "default": (21571.132727765267, 1.094686651183451, 213.46865370771113, 612.171097804432, 12),
    "official": (38265.62671298656, 1.1503906752627482, 234.25704024521895, 661.3734249290445, 12),
}


def test_both_objectives_reproduce_the_fits_they_replace(start):
    """The numbers of this tiny problem (float64) with main at 62d3d2f, before the objective became
    one setting: ``default`` = the defaults then (``segment_frames: 1``, ``segment_init:
    trajectory``, ``anchor_scale`` and ``amortise_latents`` true); ``official`` =
    ``segment_frames: 0, anchor_scale: false`` (one rollout per track, no anchor)."""
    p = start[-1]
    cfg = _cfg(p, fallback={"data_ratio": 1e6, "slack_px": 1e3})
    for objective, want in REFERENCE.items():
        r = _fit(start, cfg, objective)
        got = (r.loss, r.state.alpha, float(r.state.trans.sum()), float(r.latents.abs().sum()), r.state.run.evaluations)
        assert got[:4] == pytest.approx(want[:4], rel=1e-9, abs=1e-9), objective
        assert got[4] == want[4], objective


def test_a_forced_failure_falls_back_to_stage2(start, monkeypatch):
    _chunk, _truth, _body, _prior, s2, p = start
    # a 2D error limit no result can meet
    res = _fit(start, _cfg(p, fallback={"data_ratio": 0.0, "slack_px": 0.0}))
    assert res.fallback and "2D error" in res.fallback_reason and res.flags[-1].startswith("fallback_to_stage2")
    torch.testing.assert_close(res.state.trans, s2.trans)
    assert res.data_error_px2 > 0 and res.stage2_data_error_px2 >= 0
    assert ((res.contacts >= 0) & (res.contacts <= 1)).all() and res.contacts.abs().sum() > 0
    # the saved latents are stage 2's posterior means, amortised (default: variables 0) or not (official: variables = the means)
    plain = _fit(start, _cfg(p, fallback={"data_ratio": 0.0, "slack_px": 0.0}), "official")
    assert plain.fallback and res.latents.abs().max() > 0
    torch.testing.assert_close(res.latents, plain.latents, atol=1e-9, rtol=0)
    torch.testing.assert_close(res.contacts, plain.contacts, atol=0, rtol=0)  # HuMoR's along stage 2's trajectory
    # the loss rule: an optimiser that returns a worse point (every frame moved 0.3 m) is rejected
    import slahmr.optim.stage3 as st3

    real = st3.optimise

    def worse(scene, v0, *a, **k):
        v, run, horizons, slog = real(scene, v0, *a, **k)
        v = v0.detached()
        v.trans += 0.3
        v.frame_trans += 0.3
        v.frame_joints += 0.3
        return v, run, horizons, slog

    monkeypatch.setattr(st3, "optimise", worse)
    res = _fit(start, _cfg(p, fallback={"data_ratio": None}))
    assert res.fallback and "ends above its value at stage 2's trajectory" in res.fallback_reason
    assert res.loss > res.stage2_loss > 0
    torch.testing.assert_close(res.state.trans, s2.trans)
    monkeypatch.undo()
    res = _fit(start, _cfg(p, fallback={"data_ratio": None}))
    assert not res.fallback and res.loss < res.stage2_loss
    # a motion prior that produces NaN: numerical failure, same fallback
    bad = tiny_motion()
    with torch.no_grad():
        bad.decoder.net[0].bias.fill_(float("nan"))
    res = _fit(start, _cfg(p), motion=bad)
    assert res.fallback and "numerical failure" in res.fallback_reason
    assert torch.isfinite(res.state.trans).all() and torch.equal(res.state.trans, s2.trans)


def test_the_official_objective_is_one_rollout_from_the_first_state(start):
    """``objective: official``: every step is HuMoR's rollout from the first state (checked against
    the step-by-step reference loop), the prior's terms are those of that rollout, no continuity."""
    ch = start[0].__class__(**{**start[0].__dict__, "vis": start[0].vis.clone(), "keypoints": start[0].keypoints.clone()})
    scene, v, _ = _scene((ch, *start[1:]), mask_second=False)
    S = scene.S
    pr = scene.predict(v, S)
    first = scene.states.first_state(v)
    ref = roll_out_reference(scene.motion, first.x0, v.latents)
    torch.testing.assert_close(pr.joints_reg[:, 1:], ref.states.joints, atol=1e-8, rtol=0)
    _, want_trans = params_from_frame(pr.R_w2p, pr.t_w2p, ref.states.root_orient, ref.states.trans, first.J0)
    torch.testing.assert_close(pr.trans_w[:, 1:], want_trans, atol=1e-8, rtol=0)
    torch.testing.assert_close(pr.prior_mean, ref.prior_mean, atol=1e-8, rtol=0)
    torch.testing.assert_close(pr.contacts[:, 1:], torch.sigmoid(ref.contact_logits), atol=1e-8, rtol=0)
    assert pr.decoded is None and float(scene.terms(v, pr)["continuity"]) == 0.0
    # alpha is not anchored: changing it alone leaves the world trajectory where it was
    with torch.no_grad():
        v.log_alpha.add_(0.3)
    torch.testing.assert_close(scene.predict(v, S).trans_w, pr.trans_w, atol=0, rtol=0)


def test_default_starts_at_stage2_and_the_anchored_scale_keeps_the_cameras_view(start):
    """Default objective: every frame's state is stage 2's exactly; with the scale anchored to the
    camera centres, changing alpha alone moves every frame by ``(alpha - alpha_ref) c_t`` and
    leaves the 2D term unchanged (a change of variables)."""
    chunk, _truth, body, _prior, s2, _p = start
    ch = chunk.__class__(**{**chunk.__dict__, "vis": chunk.vis.clone(), "keypoints": chunk.keypoints.clone()})
    scene, v, _ = _scene((ch, *start[1:]), mask_second=False, objective="default")
    S = scene.S
    pr = scene.predict(v, S)
    torch.testing.assert_close(pr.trans_w, s2.trans, atol=1e-8, rtol=0)
    torch.testing.assert_close(pr.joints_w, body.joints(s2.root_orient, s2.pose_body, s2.trans, s2.shape[:, None]), atol=1e-8, rtol=0)
    e = float(scene.terms(v, pr)["joints2d"])
    x_before = scene.states.first_state(v).x0
    # change the scale only
    d_alpha = 0.7
    with torch.no_grad():
        v.log_alpha.copy_(torch.log(v.log_alpha.exp() + d_alpha))
    moved = scene.predict(v, S)
    c = scene.states.cam_centre
    assert (c[:, 1:] - c[:, :1]).norm(dim=-1).max() > 0.1  # the camera translates
    torch.testing.assert_close(moved.trans_w, s2.trans + d_alpha * c, atol=1e-8, rtol=0)
    torch.testing.assert_close(moved.joints_w, pr.joints_w + d_alpha * c[:, :, None], atol=1e-8, rtol=0)
    assert float(scene.terms(v, moved)["joints2d"]) == pytest.approx(e, rel=1e-9)
    # the world velocities of the states move with the camera centre's velocity
    x = scene.states.first_state(v).x0
    want_v = torch.einsum("bij,bj->bi", moved.R_w2p, d_alpha * scene.states.cam_centre_vel[:, 0])
    torch.testing.assert_close(x.trans_vel - x_before.trans_vel, want_v, atol=1e-8, rtol=0)


def test_default_latents_are_the_posterior_means_plus_the_variable(start):
    """Default objective: the latent variables start at 0 and the transitions' latents are the
    encoder's posterior means of the current states: at the start those of stage 2's states; when
    a state moves, the latents of its two transitions follow."""
    chunk, _truth, _body, _prior, s2, _p = start
    ch = chunk.__class__(**{**chunk.__dict__, "vis": chunk.vis.clone(), "keypoints": chunk.keypoints.clone()})
    scene, v, _ = _scene((ch, *start[1:]), mask_second=False, objective="default")
    assert v.latents.abs().max() == 0
    S = scene.S
    b = scene.predict(v, S)
    states, _, _ = scene.states.trajectory_states(s2.trans, s2.root_orient, s2.pose_body, s2.shape, v.floors)
    torch.testing.assert_close(b.latents, scene.motion.infer(states).post_mean, atol=1e-9, rtol=0)
    # move the state of frame 5 of track 0: only transitions 4 -> 5 and 5 -> 6 change their latents
    with torch.no_grad():
        v.frame_trans[0, 4] += 0.05
    z = scene.predict(v, S).latents
    changed = (z - b.latents).abs().amax(-1) > 1e-9
    assert changed[0].nonzero().flatten().tolist() == [4, 5] and not changed[1].any()


def test_an_unknown_objective_is_refused(start):
    scene, _, _ = _scene(start, mask_second=False)
    with pytest.raises(ValueError, match="objective must be one of"):
        MotionScene(scene.chunk, scene.body, scene.pose_prior, scene.motion, scene.init_gmm, scene.states.floor_index, objective="segmented")


def test_the_floor_is_alpha_times_the_ground(start):
    """Default objective with a ground: the people's floor is alpha x the SfM ground at every
    evaluation (not a variable), saved as such; the official objective ignores the ground."""
    from slahmr.optim.ground import Ground
    from slahmr.optim.stages import StageGround, world_joints

    chunk, _truth, body, prior, s2, p = start
    feet = world_joints(body, s2)[..., [10, 11], 1]  # y down: the lowest foot has the largest y
    ground = StageGround(Ground((0.0, -1.0, 0.0), -float(feet.max()) / s2.alpha), "", p["ground"])
    cfg = _cfg(p, fallback={"data_ratio": 1e6, "slack_px": 1e3, "loss": False})
    r = fit_stage3(chunk, body, prior, tiny_motion(), tiny_init_gmm(), s2, cfg, p["lbfgs"], p["sigma_px"], objective="default", ground=ground)
    assert r.floor_ground.tolist() == [True] and r.state.run.ground["used"]
    n, d = floor_from_vector(r.floors[0])
    torch.testing.assert_close(n, torch.tensor([0.0, -1.0, 0.0], dtype=n.dtype))
    assert float(d) == pytest.approx(r.state.alpha * ground.ground.offset, rel=1e-6)
    off = fit_stage3(chunk, body, prior, tiny_motion(), tiny_init_gmm(), s2, cfg, p["lbfgs"], p["sigma_px"], objective="official", ground=ground)
    assert off.floor_ground.tolist() == [False] and not off.state.run.ground["used"]
