"""slahmr.optim.motion_solver: the variable scales (a diagonal preconditioner) change the unknowns
of L-BFGS, not the objective, its minimum or the unscaled path."""

import pytest
import torch

from slahmr.optim.motion_solver import optimise, scaled_leaves
from slahmr.optim.motion_states import MotionVars

F64 = torch.float64
LBFGS = {"lr": 1.0, "max_iter": 20, "history_size": 20, "tolerance_change": 1e-12}
WHOLE = {"chunk_size": None, "init_steps": 10, "chunk_steps": 10, "max_chunk_steps": 10, "min_chunk_steps": 10, "small_change": 0.0, "neg_change": 0.0}


def _vars(gen) -> MotionVars:
    B, S, L = 2, 5, 3
    r = lambda *s: torch.randn(*s, generator=gen, dtype=F64)  # noqa: E731
    return MotionVars(
        trans=r(B, 3), root_orient=r(B, 3), pose_z=r(B, 4), trans_vel=r(B, 3), root_orient_vel=r(B, 3), joints_vel=r(B, 22, 3),
        latents=r(B, S - 1, L), shape=r(B, 2), floors=r(1, 3), log_alpha=r(()),
    )


class Quadratic:
    """``sum_k c_k ||x_k - b_k||^2`` over a few variables, with curvatures ``c_k`` four orders of
    magnitude apart (as stage 3's velocities and positions); the others do not enter."""

    S = 5
    CURVATURE = {"trans": 100.0, "joints_vel": 0.01, "latents": 1.0, "log_alpha": 10.0}

    def __init__(self, v: MotionVars, gen):
        self.b = {k: torch.randn(getattr(v, k).shape, generator=gen, dtype=F64) for k in self.CURVATURE}

    def evaluate(self, v: MotionVars, H: int) -> dict:
        return {k: c * ((getattr(v, k) - self.b[k]) ** 2).sum() for k, c in self.CURVATURE.items()}


def test_no_scale_is_the_variables_themselves_and_scales_map_back_exactly():
    v0 = _vars(torch.Generator().manual_seed(0))
    variables, params = scaled_leaves(v0, True, {})
    v = variables()
    assert [id(p) for p in params] == [id(getattr(v, k)) for k in v.names()]
    assert variables() is v  # the same leaves at every evaluation: the official path is untouched
    _, no_alpha = scaled_leaves(v0, False, {})
    assert len(no_alpha) == len(params) - 1
    variables, params = scaled_leaves(v0, True, {"joints_vel": 30.0, "latents": 0.5, "trans": 1.0})
    v = variables()
    for k in v0.names():
        torch.testing.assert_close(getattr(v, k), getattr(v0, k), rtol=1e-15, atol=1e-15)
    names = v0.names()
    torch.testing.assert_close(params[names.index("joints_vel")], v0.joints_vel / 30.0, rtol=0, atol=0)
    # d f / d u = s d f / d x
    (v.joints_vel.sum() + v.latents.sum()).backward()
    assert torch.all(params[names.index("joints_vel")].grad == 30.0) and torch.all(params[names.index("latents")].grad == 0.5)


@pytest.mark.parametrize("scales", [{"frame_joints_vel": 30.0}, {"latents": 0.0}, {"latents": -1.0}])
def test_a_scale_of_an_absent_variable_or_not_positive_is_refused(scales):
    with pytest.raises(ValueError, match="variable_scale"):
        scaled_leaves(_vars(torch.Generator().manual_seed(0)), True, scales)


def test_scaled_and_unscaled_reach_the_same_minimum_the_scaled_one_sooner():
    gen = torch.Generator().manual_seed(1)
    v0 = _vars(gen)
    prob = Quadratic(v0, gen)
    w = {k: 1.0 for k in prob.CURVATURE}
    jacobi = {k: c**-0.5 for k, c in prob.CURVATURE.items()}  # the Hessian in the unknowns: 2 I
    runs = {name: optimise(prob, v0, w, WHOLE, None, LBFGS, True, variable_scale=s) for name, s in (("plain", None), ("jacobi", jacobi))}
    for name, r in runs.items():
        for k in v0.names():
            want = prob.b[k] if k in prob.b else getattr(v0, k)
            torch.testing.assert_close(getattr(r.vars, k), want, rtol=0, atol=1e-6, msg=lambda m, name=name, k=k: f"{name} {k}: {m}")
    assert runs["jacobi"].run.evaluations < runs["plain"].run.evaluations


def test_fixed_variables_keep_their_values_the_others_reach_the_minimum():
    gen = torch.Generator().manual_seed(2)
    v0 = _vars(gen)
    prob = Quadratic(v0, gen)
    w = {k: 1.0 for k in prob.CURVATURE}
    r = optimise(prob, v0, w, WHOLE, None, LBFGS, True, fixed=("trans", "shape"))
    assert torch.equal(r.vars.trans, v0.trans) and torch.equal(r.vars.shape, v0.shape)  # held, though trans enters the objective
    for k in ("joints_vel", "latents", "log_alpha"):
        torch.testing.assert_close(getattr(r.vars, k), prob.b[k], rtol=0, atol=1e-6)
    _, params = scaled_leaves(v0, True, {}, ("shape",))
    assert len(params) == len(v0.names()) - 1
    with pytest.raises(ValueError, match="fixed: unknown variable"):
        scaled_leaves(v0, True, {}, ("frame_shape",))
    with pytest.raises(ValueError, match="needs solver lbfgs"):
        optimise(prob, v0, w, WHOLE, None, LBFGS, True, fixed=("shape",), solver="lm")
