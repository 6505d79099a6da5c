"""slahmr.optim.motion_lm and the residual form of stage 3's default objective: the residuals are
the terms' own, the coloured forward-mode Jacobian is the dense one, and Levenberg-Marquardt
and L-BFGS agree on the minimum of the squares (toy body, tiny HuMoR, float64)."""

import pytest
import torch

from parity_weights import fill_module
from slahmr.config import step_params
from slahmr.optim import banded, motion_lm
from slahmr.optim.lbfgs import weighted_total
from slahmr.optim.motion import GN_TERMS, MotionScene
from slahmr.optim.motion_solver import optimise
from slahmr.optim.stage3 import stage3_floors
from slahmr.optim.stages import StageGround, world_joints
from slahmr.priors.humor import HumorModel
from stage3_models import stage2_start, tiny_init_gmm
from test_optim_stage3 import one_thread  # noqa: F401  (autouse: one torch thread, as the fit runs)

F64 = torch.float64
LM = step_params("fit", {})["stage3"]["lm"]


def small_motion() -> HumorModel:
    """A narrow HuMoR with a small latent (fewer unknowns per frame: a faster Jacobian)."""
    m = fill_module(HumorModel(latent_size=6, width=32, depth=2, decoder_depth=2).double()).eval()
    with torch.no_grad():
        for name, p in m.named_parameters():
            if "decoder" in name and p.dim() == 2:
                p.mul_(0.2)
            p.requires_grad_(False)
    return m


def whole_track(steps: int) -> dict:
    """A schedule of ``steps`` L-BFGS steps over the whole tracks that never stops early."""
    return {"chunk_size": None, "init_steps": steps, "chunk_steps": steps, "max_chunk_steps": steps, "min_chunk_steps": steps,
            "small_change": 0.0, "neg_change": -1e30}


@pytest.fixture(scope="module")
def problem():
    chunk, _, body, prior, s2, p = stage2_start(B=2, T=6)
    cfg = p["stage3"]
    floors, index, _ = stage3_floors(chunk, world_joints(body, s2), s2, cfg["floor"], StageGround())
    scene = MotionScene(chunk, body, prior, small_motion(), tiny_init_gmm(), index, objective="default")
    v0 = scene.init_vars(s2.trans, s2.root_orient, s2.pose_z, s2.pose_body, s2.shape, s2.log_alpha, floors)
    return scene, v0, {k: float(w) for k, w in cfg["weights"].items()}


def test_half_squared_residuals_are_the_terms(problem):
    scene, v0, _ = problem
    v = v0.detached()
    gen = torch.Generator().manual_seed(0)
    v.frame_trans += 0.02 * torch.randn(v.frame_trans.shape, generator=gen, dtype=F64)  # non-zero defects
    v.latents += 0.1 * torch.randn(v.latents.shape, generator=gen, dtype=F64)
    with torch.no_grad():
        p = scene.predict(v, scene.S)
        terms = scene.terms(v, p)
        const = scene.gn_constants(v, p)
        for name in ("joint_consistency", "bone_length", "contact_vel", "continuity"):
            r, first = scene.residuals(v, {name: 1.0}, const)
            assert first.numel() == 0
            torch.testing.assert_close(0.5 * (r * r).sum(), terms[name], rtol=1e-10, atol=1e-12)
        r, _ = scene.residuals(v, {"motion_prior": 1.0}, const)
        m = p.mask[:, 1:, None].to(F64)
        log_part = 0.5 * ((torch.log(2 * torch.pi * p.prior_var)) * m).sum()
        torch.testing.assert_close(0.5 * (r * r).sum() + log_part, terms["motion_prior"], rtol=1e-10, atol=1e-10)
        assert scene.residuals(v, {"motion_prior": 4.0}, const)[0].abs().sum() == pytest.approx(2 * r.abs().sum().item(), rel=1e-12)
    # the 2D term's IRLS model and the GMM's EM bound have their term's gradient at the point
    for name, wrt in (("joints2d", "frame_trans"), ("init_motion_prior", "joints_vel")):
        leaves, _ = v.leaves(True)
        g_term = torch.autograd.grad(scene.evaluate(leaves, scene.S)[name], getattr(leaves, wrt))[0]
        r, first = scene.residuals(leaves, {name: 1.0}, const)
        g_model = torch.autograd.grad(0.5 * (r * r).sum() + 0.5 * (first * first).sum(), getattr(leaves, wrt))[0]
        torch.testing.assert_close(g_model, g_term, rtol=1e-9, atol=1e-9 * float(g_term.abs().max()))
    assert set(GN_TERMS) <= set(scene.evaluate(v, scene.S))


def test_a_gmm_pose_prior_enters_through_its_em_model(problem):
    """The pose residual's gradient and Gauss-Newton matrix are the EM bound's: at the point,
    ``J^T r`` is the pose-prior term's gradient."""
    import numpy as np

    from slahmr.priors.gmm import GaussianMixture
    from slahmr.priors.pose import GMMPosePrior

    scene0, v0, _ = problem
    g = np.random.default_rng(1)
    gmm = GaussianMixture([0.3, 0.7], 0.2 * g.normal(size=(2, 63)), np.stack([np.eye(63) * s for s in (0.5, 2.0)]))
    prior = GMMPosePrior(gmm, np.zeros(63), np.eye(63))
    c = scene0.chunk
    scene = MotionScene(c, scene0.body, prior, scene0.motion, scene0.init_gmm, scene0.states.floor_index, objective="default")
    scene.states.log_alpha_ref = scene0.states.log_alpha_ref
    w = {"pose_prior": 0.3}
    with torch.no_grad():
        const = scene.gn_constants(v0, scene.predict(v0, scene.S), w)
    assert const.pose is not None and scene.gn_constants(v0, scene.predict(v0, scene.S)).pose is None
    leaves, _ = v0.leaves(True)
    g_term = torch.autograd.grad(0.3 * scene.evaluate(leaves, scene.S)["pose_prior"], leaves.frame_pose_z)[0]
    r, _ = scene.residuals(leaves, w, const)
    g_model = torch.autograd.grad(0.5 * (r * r).sum(), leaves.frame_pose_z)[0]
    torch.testing.assert_close(g_model, g_term, rtol=1e-8, atol=1e-8 * float(g_term.abs().max()))


def test_layout_round_trip_and_the_coloured_jacobian_is_the_dense_one(problem):
    scene, v0, w = problem
    lay = motion_lm.Layout.of(v0, True)
    xf, xg = lay.split(v0)
    back = lay.join(xf, xg, v0)
    for k in v0.names():
        assert torch.equal(getattr(back, k), getattr(v0, k)), k
    with torch.no_grad():
        const = scene.gn_constants(v0, scene.predict(v0, scene.S))

    def fn(f, g):
        return scene.residuals(lay.join(f, g, v0), w, const)

    Jc, Jp, Jg, Jg0 = motion_lm.jacobian_blocks(fn, xf, xg, lay, 200)
    A = banded.to_dense(banded.gauss_newton(Jc, Jp, Jg, lay.cols(), lay.g, Jg0))
    # against J^T (J u) for random u: J u by one forward-mode product, J^T by one backward pass
    # (the dense layout of banded.to_dense: track 0's frames, track 1's, then the globals)
    gen = torch.Generator().manual_seed(3)
    for _ in range(3):
        uf, ug = torch.randn(xf.shape, generator=gen, dtype=F64), torch.randn(xg.shape, generator=gen, dtype=F64)
        _, Ju = torch.func.jvp(fn, (xf, xg), (uf, ug))
        _, pull = torch.func.vjp(fn, xf, xg)
        JtJu = torch.cat([x.reshape(-1) for x in pull(Ju)])
        assert Ju[1].abs().max() > 0  # the first state's residuals are in
        torch.testing.assert_close(A @ torch.cat([uf.reshape(-1), ug]), JtJu, rtol=1e-9, atol=1e-9 * float(JtJu.abs().max()))


def test_lm_goes_below_lbfgs_with_its_budget_deterministically(problem):
    """The squares and the initial-state GMM only (the terms the Gauss-Newton model holds), from
    stage 2's trajectory: 12 LM iterations (12 Jacobians, ~40 evaluations) end below 12 whole-track
    L-BFGS steps of 50 iterations (~650 evaluations), and repeat exactly.

    (Not the same minimum: on this toy neither solver converges in a test's time -- the shape and
    the floor are weakly determined without their priors; docs/benchmarks.md, "Stage 3: the
    banded LM solver".)"""
    scene, v0, w = problem
    w = {**w, "pose_prior": 0.0, "shape_prior": 0.0, "motion_prior": 0.0, "contact_height": 0.0}
    ref = optimise(scene, v0, w, whole_track(12), 12, {"lr": 1.0, "max_iter": 50, "history_size": 100, "tolerance_change": 1e-14}, True)
    opts = {**LM, "max_iter": 12, "tolerance": 1e-12, "probes": 1000}
    lm = optimise(scene, v0, w, {}, None, {}, True, solver="lm", lm=opts)
    with torch.no_grad():
        f_ref = float(weighted_total(scene.evaluate(ref.vars, scene.S), w))
        f_lm = float(weighted_total(scene.evaluate(lm.vars, scene.S), w))
    h = lm.run.history["total"]
    assert all(b < a for a, b in zip(h, h[1:]))  # every accepted step descends
    assert f_lm == pytest.approx(h[-1], rel=1e-12) and f_lm < f_ref < h[0], (h[0], f_lm, f_ref)
    assert lm.run.evaluations < ref.run.evaluations / 10
    assert lm.run.steps <= lm.run.solver["jacobians"] <= lm.run.steps + 1  # one per iteration (the last may accept no step)
    assert lm.horizons == [scene.S] * (lm.run.steps + 1)
    again = [optimise(scene, v0, w, {}, None, {}, True, solver="lm", lm={**opts, "max_iter": 2}).vars for _ in range(2)]
    for k in v0.names():
        assert torch.equal(getattr(again[0], k), getattr(again[1], k)), k


SQUARES = {"pose_prior": 0.0, "shape_prior": 0.0, "motion_prior": 0.0, "contact_height": 0.0, "init_motion_prior": 0.0}


def test_lm_and_lbfgs_agree_on_the_minimum_of_the_squares():
    """The same minimum within tolerance, on a sum of squares (every term with a residual form and
    no prior: the Gauss-Newton model is the objective's own), one track of 4 frames.

    LM runs until no damped step lowers the objective; L-BFGS started there finds no lower value
    (the point is a minimum of the objective L-BFGS minimises, not only a fixed point of LM's
    model), and the two solvers' world joints there are one and the same. From stage 2's
    trajectory, L-BFGS with 5x LM's evaluations is still above it (the toy has several minima:
    LM started from where L-BFGS stops goes down into another one, so the comparison is at LM's
    point; docs/benchmarks.md, "Stage 3: the banded LM solver")."""
    chunk, _, body, prior, s2, p = stage2_start(B=1, T=4)
    cfg = p["stage3"]
    floors, index, _ = stage3_floors(chunk, world_joints(body, s2), s2, cfg["floor"], StageGround())
    scene = MotionScene(chunk, body, prior, small_motion(), tiny_init_gmm(), index, objective="default")
    v0 = scene.init_vars(s2.trans, s2.root_orient, s2.pose_z, s2.pose_body, s2.shape, s2.log_alpha, floors)
    w = {**{k: float(x) for k, x in cfg["weights"].items()}, **SQUARES}

    def total(v):
        with torch.no_grad():
            return float(weighted_total(scene.evaluate(v, scene.S), w))

    lm = optimise(scene, v0, w, {}, None, {}, True, solver="lm", lm={**LM, "max_iter": 100, "tolerance": 0.0, "probes": 1000})
    assert lm.run.solver["lambda"] > LM["max_lambda"]  # it stopped because no damped step descends
    f_lm = total(lm.vars)
    assert f_lm < 0.1 * lm.run.history["total"][0]

    lb = {"lr": 1.0, "max_iter": 100, "history_size": 100, "tolerance_change": 1e-15}
    polish = optimise(scene, lm.vars, w, whole_track(10), 10, lb, True)
    f_polish = total(polish.vars)
    assert f_polish == pytest.approx(f_lm, rel=1e-9, abs=0.0), (f_lm, f_polish)
    with torch.no_grad():
        j_lm = scene.predict(lm.vars, scene.S).joints_w
        j_polish = scene.predict(polish.vars, scene.S).joints_w
    torch.testing.assert_close(j_polish, j_lm, rtol=0.0, atol=1e-6)  # metres

    budget = 5 * lm.run.evaluations
    ref = optimise(scene, v0, w, whole_track(budget // 100), budget // 100, lb, True)
    assert ref.run.evaluations <= budget + 100
    assert total(ref.vars) > f_lm


def test_lm_then_lbfgs_and_the_solver_key(problem):
    scene, v0, w = problem
    whole = {"chunk_size": None, "init_steps": 5, "chunk_steps": 5, "max_chunk_steps": 5, "min_chunk_steps": 5}
    lb = {"lr": 1.0, "max_iter": 20, "history_size": 20, "tolerance_change": 1e-12}
    both = optimise(scene, v0, w, whole, 5, lb, True, solver="lm+lbfgs", lm={**LM, "max_iter": 3})
    lm = both.run.solver
    assert lm["jacobians"] == 3 and lm["lbfgs_steps"] >= 1 and both.run.steps == 3 + lm["lbfgs_steps"]
    h = both.run.history["total"]
    assert len(h) == both.run.steps + 1 and h[-1] <= h[3] <= h[0]
    with pytest.raises(ValueError, match="solver"):
        optimise(scene, v0, w, whole, 5, lb, True, solver="newton")
    assert step_params("fit", {})["stage3"]["solver"] == "lbfgs"
