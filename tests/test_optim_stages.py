import math

import numpy as np
import pytest
import torch

from optim_problem import make_problem
from slahmr.geometry import rotvec_to_rotmat
from slahmr.optim import losses
from slahmr.optim.lbfgs import run_lbfgs
from slahmr.optim.scene import tracker_params, world_init
from slahmr.optim.stages import fit_stage1, fit_stage2, initial_state, world_joints
from toy_body import IdentityPosePrior

LBFGS = {"lr": 1.0, "max_iter": 20, "history_size": 100}


def test_gmof_and_reprojection_values():
    r = torch.tensor([0.0, 100.0, 1e6], dtype=torch.float64)
    np.testing.assert_allclose(losses.gmof(r, 100.0).numpy(), [0.0, 5000.0, 1e4], rtol=1e-6)
    pts = torch.tensor([[[[0.0, 0.0, 2.0]]]])  # (1,1,1,3)
    obs = torch.tensor([[[[330.0, 240.0, 0.5]]]])
    R, t = torch.eye(3)[None], torch.zeros(1, 3)
    K = torch.tensor([[500.0, 500.0, 320.0, 240.0]])
    # residual 10 px in x: 0.5^2 * gmof(10) = 0.25 * 1e4*100/(1e4+100)
    assert float(losses.reprojection(pts, obs, R, t, K)) == pytest.approx(0.25 * 1e6 / 10100)
    assert float(losses.reprojection(pts, obs, R, t, K, mask=torch.zeros(1, 1, dtype=torch.bool))) == 0.0


def test_joint_smoothness_respects_the_mask():
    J = torch.zeros(1, 4, 22, 3)
    J[0, 2:] = 1.0
    m = torch.tensor([[True, True, True, True]])
    assert float(losses.joint_smoothness(J, m)) == pytest.approx(0.5 * 22 * 3)
    m2 = torch.tensor([[True, True, False, True]])
    assert float(losses.joint_smoothness(J, m2)) == 0.0


def test_world_init_reproduces_the_camera_frame_body():
    chunk, truth, body = make_problem(sfm_scale=1.0)
    J0 = body.rest_joints(truth["shape"])[:, 0]
    root_c, _, pelvis_c = tracker_params(chunk, body)
    root, trans = world_init(chunk, root_c, pelvis_c, J0)
    np.testing.assert_allclose(trans.numpy(), truth["trans"].numpy(), atol=1e-9)
    R_got, R_want = rotvec_to_rotmat(root), rotvec_to_rotmat(truth["root"])
    np.testing.assert_allclose(R_got.numpy(), R_want.numpy(), atol=1e-9)


def test_stage1_recovers_a_known_root_trajectory_from_noiseless_keypoints():
    chunk, truth, body = make_problem()
    prior = IdentityPosePrior()
    state, base = initial_state(chunk, body, prior)
    # perturb the initialisation
    g = torch.Generator().manual_seed(3)
    state.trans = state.trans + 0.1 * torch.randn(state.trans.shape, generator=g)
    state.root_orient = state.root_orient + 0.05 * torch.randn(state.root_orient.shape, generator=g)
    cfg = {"steps": 30, "weights": {"joints2d": 1.0, "joints3d_smooth": 0.0}}
    out = fit_stage1(chunk, body, state, cfg, LBFGS, sigma=100.0)
    err = (world_joints(body, out) - truth["joints"]).norm(dim=-1).mean()
    assert float(err) < 1e-4, float(err)
    assert out.run.steps >= 1 and not out.run.diverged
    assert out.run.history["total"][-1] < out.run.history["total"][0] * 1e-6


def test_stage2_recovers_the_camera_scale():
    # people standing (swaying) while the camera walks past: smoothness and reprojection agree only
    # at the true scale. (For walking people stage 2 is biased toward static people; stage 3's
    # motion prior and contacts resolve that, as in the paper.)
    chunk, truth, body = make_problem(B=2, T=40, sfm_scale=2.5, speed=0.0)  # SfM units = metres / 2.5
    prior = IdentityPosePrior(sigma=10.0)
    state, base = initial_state(chunk, body, prior)
    s1 = fit_stage1(chunk, body, state, {"steps": 10, "weights": {"joints2d": 0.001, "joints3d_smooth": 1.0}}, LBFGS, 100.0)
    cfg2 = {"steps": 40, "opt_scale": True, "weights": {"joints2d": 0.001, "joints3d_smooth": 10.0, "pose_prior": 0.001, "shape_prior": 0.05}}
    s2 = fit_stage2(chunk, body, prior, s1, cfg2, LBFGS, 100.0, objective="official")
    assert s2.alpha == pytest.approx(2.5, rel=0.05)
    e_init = (base["init_joints"] - truth["joints"]).norm(dim=-1).mean()
    e2 = (world_joints(body, s2) - truth["joints"]).norm(dim=-1).mean()
    assert e2 < 0.25 * e_init


def test_scale_is_fixed_for_static_or_metric_cameras():
    chunk, truth, body = make_problem(T=25, sfm_scale=2.0)
    chunk.opt_scale = False
    prior = IdentityPosePrior(sigma=10.0)
    state, _ = initial_state(chunk, body, prior)
    cfg2 = {"steps": 3, "opt_scale": True, "weights": {"joints2d": 0.001, "joints3d_smooth": 10.0, "pose_prior": 0.001, "shape_prior": 0.05}}
    s2 = fit_stage2(chunk, body, prior, state, cfg2, LBFGS, 100.0, objective="official")
    assert s2.alpha == 1.0 and not s2.run.opt_scale  # the cameras forbid it, whatever the setting; recorded
    chunk.opt_scale = True
    assert fit_stage2(chunk, body, prior, state, {**cfg2, "opt_scale": False}, LBFGS, 100.0, objective="official").alpha == 1.0


def test_divergence_restores_the_last_good_state_and_flags_it():
    x = torch.tensor([-1.5, 2.0], dtype=torch.float64, requires_grad=True)
    calls = {"n": 0}

    def terms():  # Rosenbrock: slow enough that the NaN arrives before convergence
        calls["n"] += 1
        v = (1 - x[0]) ** 2 + 100 * (x[1] - x[0] ** 2) ** 2
        if calls["n"] > 12:
            v = v * float("nan")
        return {"a": v}

    run = run_lbfgs([x], terms, {"a": 1.0}, n_steps=50, max_iter=2)
    assert run.diverged and run.diverged_step >= 0
    assert torch.isfinite(x).all()
    assert all(math.isfinite(v) for v in run.history["total"])


def test_initial_nonfinite_loss_is_an_error():
    x = torch.tensor([1.0], requires_grad=True)
    with pytest.raises(FloatingPointError):
        run_lbfgs([x], lambda: {"a": (x * float("inf")).sum()}, {"a": 1.0}, n_steps=2)


def test_stages_are_deterministic():
    chunk, _, body = make_problem(T=20)
    prior = IdentityPosePrior()
    outs = []
    for _ in range(2):
        state, _ = initial_state(chunk, body, prior)
        s1 = fit_stage1(chunk, body, state, {"steps": 5, "weights": {"joints2d": 0.001, "joints3d_smooth": 1.0}}, LBFGS, 100.0)
        outs.append(world_joints(body, s1))
    assert torch.equal(outs[0], outs[1])
