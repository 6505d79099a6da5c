"""The scene's ground: the closed-form camera scale, the ground term, the floors on the ground, and
the stages' use of it (slahmr.optim.ground, docs/optimisation.md "The ground and the scale")."""

import math

import numpy as np
import pytest
import torch

from optim_problem import cameras, make_problem
from slahmr.geometry import camera_centers
from slahmr.optim import losses
from slahmr.optim.floor import ground_floors
from slahmr.optim.ground import (
    SOLE_M,
    Ground,
    alpha_per_frame,
    foot_heights,
    ground_alpha,
    ground_contact,
    ground_from_cameras,
    ground_status,
    rescale_world,
    stance_frames,
)
from slahmr.optim.stages import StageGround, fit_stage1, fit_stage2, initial_state, stage2_terms
from toy_body import IdentityPosePrior

LBFGS = {"lr": 1.0, "max_iter": 20, "history_size": 100}
GROUND_CFG = {"sigma_m": 0.1, "stance_speed": 0.3, "min_frames": 10}
UP = torch.tensor([0.0, -1.0, 0.0], dtype=torch.float64)  # up in the y-down world


def _walkers(T: int, B: int = 2, floor_y: float = 1.5, seed: int = 0) -> torch.Tensor:
    """(B,T,22,3) metric world joints of people walking on the floor y = floor_y (y down): in
    every frame one toe joint (10/11) on the floor (its sole there), still, while the other swings
    forward in the air; the other joints above them (random, irrelevant here). Float64."""
    g = torch.Generator().manual_seed(seed)
    J = torch.randn(B, T, 22, 3, generator=g, dtype=torch.float64) * 0.2
    J[..., 1] = floor_y - 1.0 + 0.1 * J[..., 1]  # the body a metre above the floor
    J[..., 2] += 5.0
    step = 0.6  # metres per stride; a foot is planted for 15 frames, then swings
    for b in range(B):
        x0 = -1.0 + 1.2 * b
        for t in range(T):
            k, phase = divmod(t, 15)
            planted, swinging = (10, 11) if k % 2 == 0 else (11, 10)
            J[b, t, planted] = torch.tensor([x0 + step * k, floor_y - SOLE_M, 5.0 + 0.3 * b], dtype=torch.float64)
            J[b, t, swinging] = torch.tensor([x0 + step * (k - 1 + 2 * phase / 15), floor_y - SOLE_M - 0.05 - 0.1 * math.sin(math.pi * phase / 15), 5.2], dtype=torch.float64)
    return J


def _sfm_world(J_metric, R, t_metric, alpha_true):
    """Joints in the SfM world at alpha = 1 (what a stage at alpha = 1 holds): the same camera-frame
    positions, cameras ``t_metric / alpha_true``."""
    t_sfm = t_metric / alpha_true
    x_c = torch.einsum("tij,btkj->btki", R, J_metric) + t_metric[None, :, None]
    return torch.einsum("tji,btkj->btki", R, x_c - t_sfm[None, :, None]), t_sfm


def test_closed_form_alpha_on_a_scene_of_known_scale():
    T, alpha_true, floor_y = 60, 2.7, 1.5
    R, t = (x.double() for x in cameras(T))  # metric cameras, the first at the origin
    J = _walkers(T, floor_y=floor_y)
    J = J + 0.01 * torch.randn(J.shape, generator=torch.Generator().manual_seed(1), dtype=torch.float64)  # 1 cm noise
    J1, t_sfm = _sfm_world(J, R, t, alpha_true)
    ground = Ground((0.0, -1.0, 0.0), -floor_y / alpha_true)  # the floor in SfM units: n.X = d
    mask = torch.ones(J.shape[:2], dtype=torch.bool)
    est = ground_alpha(J1, 1.0, R, t_sfm, mask, ground, fps=30.0)
    assert est.alpha == pytest.approx(alpha_true, rel=0.01)
    assert est.stance >= 0.5 * est.frames  # the planted feet are found
    assert all(a == pytest.approx(alpha_true, rel=0.02) for a in est.per_track)
    # a stage at another scale holds the same camera-frame positions: the same answer
    c = camera_centers(R, t_sfm)
    J3 = J1 + (3.0 - 1.0) * c[None, :, None]
    assert ground_alpha(J3, 3.0, R, t_sfm, mask, ground, fps=30.0).alpha == pytest.approx(est.alpha, rel=1e-9)
    # too few usable frames: no estimate
    few = torch.zeros_like(mask)
    few[0, :5] = True
    assert math.isnan(ground_alpha(J1, 1.0, R, t_sfm, few, ground, fps=30.0).alpha)


def test_alpha_per_frame_and_stance_by_hand():
    # a camera 1.5 SfM units above the floor y = 1.5 (n = -y, d = -1.5); a sole 3 m below it
    rel = torch.tensor([[[0.0, 3.0 - SOLE_M, 4.0]]], dtype=torch.float64)
    a = alpha_per_frame(rel, torch.zeros(1, 3, dtype=torch.float64), UP, torch.tensor(-1.5, dtype=torch.float64))
    assert float(a) == pytest.approx(2.0)
    # a camera below the ground gives no value
    below = alpha_per_frame(rel, torch.tensor([[0.0, 2.0, 0.0]], dtype=torch.float64), UP, torch.tensor(-1.5, dtype=torch.float64))
    assert torch.isnan(below).all()
    feet = torch.zeros(1, 5, 3, dtype=torch.float64)
    feet[0, 3:, 0] = torch.tensor([1.0, 2.0])  # still, still, still, then 30 m/s
    st = stance_frames(feet, torch.ones(1, 5, dtype=torch.bool), 30.0, 0.3, half_window=1)
    assert st.tolist() == [[True, True, False, False, False]]  # frame 2's window reaches frame 3
    assert stance_frames(feet, torch.tensor([[True, True, False, False, True]]), 30.0, 0.3, half_window=1).tolist() == [[True, True, False, False, False]]


def test_ground_term_values_by_hand():
    J = torch.zeros(1, 2, 22, 3, dtype=torch.float64)
    J[0, 0, 10, 1], J[0, 0, 11, 1] = 1.5 - SOLE_M, 1.2  # frame 0: left sole on y = 1.5
    J[0, 1, 10, 1], J[0, 1, 11, 1] = 1.0, 1.5 - SOLE_M - 0.1  # frame 1: right sole 10 cm above it
    h = foot_heights(J, UP, torch.tensor(-1.5, dtype=torch.float64))
    np.testing.assert_allclose(h.numpy(), [[0.0, 0.1]], atol=1e-12)
    m = torch.ones(1, 2, dtype=torch.bool)
    assert float(ground_contact(h, m, 0.1)) == pytest.approx(0.01 * 0.01 / 0.02)  # gmof(0.1, 0.1) = sigma^2 / 2
    m[0, 1] = False
    assert float(ground_contact(h, m, 0.1)) == pytest.approx(0.0, abs=1e-20)
    # the second-difference smoothness leaves constant velocity free
    line = torch.arange(5, dtype=torch.float64)[None, :, None, None].expand(1, 5, 22, 3)
    mask = torch.ones(1, 5, dtype=torch.bool)
    assert float(losses.joint_acceleration(line, mask)) == 0.0
    bump = line.clone()
    bump[0, 2] += 1.0
    assert float(losses.joint_acceleration(bump, mask)) == pytest.approx(0.5 * 22 * 3 * (1 + 4 + 1))
    mask[0, 2] = False
    assert float(losses.joint_acceleration(bump, mask)) == 0.0


def test_rescale_world_keeps_the_camera_frame():
    R, t = (x.double() for x in cameras(10, scale=2.0))
    trans = torch.randn(2, 10, 3, dtype=torch.float64)
    c = camera_centers(R, t)
    moved = rescale_world(trans, c, 1.0, 3.5)
    before = torch.einsum("tij,btj->bti", R, trans) + 1.0 * t
    after = torch.einsum("tij,btj->bti", R, moved) + 3.5 * t
    torch.testing.assert_close(after, before)


def test_floors_on_the_ground_keep_the_cluster_rule():
    J = _walkers(30, B=3)
    J[2] -= torch.tensor([0.0, 1.0, 0.0], dtype=torch.float64)  # the third person on a level 1 m higher
    n, d, idx, on = ground_floors(J, torch.ones(3, 30, dtype=torch.bool), UP, torch.tensor(-1.5, dtype=torch.float64))
    assert idx.tolist() == [0, 0, 1] and on.tolist() == [True, False]
    assert float(d[0]) == -1.5  # exactly the ground
    assert float(d[1]) == pytest.approx(-(1.5 - SOLE_M - 1.0), abs=1e-9)  # the upper level at its people's feet


def test_ground_from_cameras_says_why_there_is_none():
    class Art:
        def __init__(self, attrs):
            self.attrs = attrs

    g, why = ground_from_cameras(Art({}))
    assert g is None and "no ground" in why
    g, why = ground_from_cameras(Art({"ground": {"status": "none", "reason": "static camera"}}))
    assert g is None and "static camera" in why
    g, why = ground_from_cameras(Art({"ground": {"status": "found", "normal": [0.0, -1.0, 0.0], "offset": -0.5}}))
    assert g == Ground((0.0, -1.0, 0.0), -0.5, "found") and why == ""


def _problem(alpha_true=2.0, floor_y=None):
    """make_problem's scene (metric, SfM units = metres / alpha_true) with its floor: the plane
    through the lowest sole of the people, y = floor_y (world, metres)."""
    chunk, truth, body = make_problem(B=2, T=40, sfm_scale=alpha_true, speed=0.02)
    feet = truth["joints"][..., [10, 11], 1]
    y = float(feet.max()) + SOLE_M if floor_y is None else floor_y
    return chunk, truth, body, Ground((0.0, -1.0, 0.0), -y / alpha_true), y


def test_stage2_default_objective_starts_at_the_closed_form_and_flags_no_ground():
    chunk, truth, body, ground, _ = _problem()
    prior = IdentityPosePrior(sigma=10.0)
    s0, _ = initial_state(chunk, body, prior)
    s1 = fit_stage1(chunk, body, s0, {"steps": 3, "weights": {"joints2d": 0.001, "joints3d_smooth": 1.0}}, LBFGS, 100.0)
    cfg = {"steps": 2, "opt_scale": True, "weights": {"joints2d": 0.001, "joints3d_accel": 10.0, "pose_prior": 0.001, "shape_prior": 0.05, "ground": 1000.0}}
    s2 = fit_stage2(chunk, body, prior, s1, cfg, LBFGS, 100.0, objective="default", ground=StageGround(ground, "", GROUND_CFG))
    g = s2.run.ground
    assert g["status"] == "found" and g["applies"] and g["used"] and g["alpha_input"] == pytest.approx(1.0)
    assert g["closed_form"]["alpha"] == pytest.approx(2.0, rel=0.05)  # the toy people stand on the plane
    assert g["alpha_start"] == g["closed_form"]["alpha"]
    assert s2.run.history["ground"][0] > 0 and "joints3d_smooth" not in s2.run.history
    assert ground_status(g) == "found"
    # no ground: the default objective runs without it (second differences only), recorded
    s2n = fit_stage2(chunk, body, prior, s1, cfg, LBFGS, 100.0, objective="default", ground=StageGround(None, "static camera", GROUND_CFG))
    assert s2n.run.ground == {"status": "none", "reason": "static camera", "applies": True, "used": False, "alpha_input": 1.0, "alpha_start": 1.0}
    assert "ground" not in s2n.run.history and ground_status(s2n.run.ground) == "none"
    # the official objective never uses one
    off = {**cfg, "weights": {**cfg["weights"], "joints3d_smooth": 10.0}}
    s2o = fit_stage2(chunk, body, prior, s1, off, LBFGS, 100.0, objective="official", ground=StageGround(ground, "", GROUND_CFG))
    assert not s2o.run.ground["used"] and not s2o.run.ground["applies"] and ground_status(s2o.run.ground) == ""
    assert set(s2o.run.history) == {"joints2d", "joints3d_smooth", "pose_prior", "shape_prior", "total"}


def test_stage2_ground_term_follows_alpha():
    chunk, truth, body, ground, y = _problem()
    prior = IdentityPosePrior(sigma=10.0)
    z = prior.encode(truth["pose"])
    shape = truth["shape"]
    n, d = ground.tensors(torch.float64)
    for alpha, want_zero in ((2.0, True), (2.4, False)):
        # the truth at the true scale is on the floor (its lowest sole on it, the others above)
        terms = stage2_terms(chunk, body, prior, truth["root"], truth["trans"], z, shape, torch.log(torch.tensor(alpha, dtype=torch.float64)), 100.0,
                             objective="default", ground=(n, d), ground_sigma=0.1)
        h = foot_heights(truth["joints"], n, alpha * d)
        assert float(terms["ground"]) == pytest.approx(float(ground_contact(h, chunk.vis == 1, 0.1)))
        assert (float(h.min()) == pytest.approx(0.0, abs=1e-9)) == want_zero


def test_official_stage2_reproduces_main():
    """stage3_models.stage2_start's stage 2 (official objective, float64) gives main's numbers at
    6539a70 (before the default objective changed stage 2)."""
    from stage3_models import stage2_start

    n = torch.get_num_threads()
    torch.set_num_threads(2)  # the numbers were recorded with 2 torch threads (float64 reductions' order; 1 thread ends elsewhere)
    try:
        _chunk, _truth, _body, _prior, s2, _p = stage2_start()
    finally:
        torch.set_num_threads(n)
    got = (s2.run.history["total"][-1], s2.alpha, float(s2.trans.sum()), float(s2.shape.sum()), float(s2.pose_z.abs().sum()))
    want = (0.7362058578777784, 0.9134590355608694, 266.2689465702531, 0.049502524803880836, 602.8257772321901)
    assert got == pytest.approx(want, rel=1e-9, abs=1e-12)
    assert s2.run.evaluations == 172
