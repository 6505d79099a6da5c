"""The solver of stage 3: L-BFGS steps over the chunked horizon (official ``MotionOptimizerChunks``;
reference §2.5-2.6).

One optimiser (:func:`~slahmr.optim.lbfgs.run_lbfgs`, lr 1, strong Wolfe) runs through the whole
schedule (:class:`~slahmr.optim.horizon.HorizonSchedule`): before every outer step the schedule
gives the horizon ``H``, after it the schedule's bookkeeping (the total minus the pose prior, as
the official code) decides to advance or stop.

The solver sees the problem only through :class:`Problem`: the track length, the terms of a set
of variables over a horizon, and the variables' own ``leaves`` / ``detached``. The other solver,
Levenberg-Marquardt on the terms' residuals (``solver: lm`` or ``lm+lbfgs``,
:mod:`~slahmr.optim.motion_lm`), also needs the residual form of the default objective
(``gn_constants``, ``residuals``, ``predict`` of :class:`~slahmr.optim.motion.MotionScene`).

**Variable scales** (``steps.fit.stage3.variable_scale``): L-BFGS starts every memory from a
multiple of the identity, so variables of very different curvature (with the default objective
the Hessian's diagonal spans five orders of magnitude, first-frame velocities ~10^6 to the
latents ~4: docs/optimisation.md, "Stage-3 solver") make it crawl. With a scale ``s`` for a
variable the optimiser's unknown is ``u = x / s`` (``x = s u`` at every evaluation): a diagonal
preconditioner, the same objective and minima, another path to them. No scale (the default)
leaves the variables themselves as the unknowns, on the same floating-point path as before.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any, NamedTuple, Protocol

import torch
from torch import Tensor

from .horizon import HorizonSchedule
from .lbfgs import RunLog, run_lbfgs
from .motion_lm import run_lm
from .motion_states import MotionVars

SOLVERS = ("lbfgs", "lm", "lm+lbfgs")


class Problem(Protocol):
    """What the solver needs from stage 3's problem (:class:`~slahmr.optim.motion.MotionScene`)."""

    @property
    def S(self) -> int:  # frames of the longest track: the full horizon
        ...

    def evaluate(self, v: MotionVars, H: int) -> dict[str, Tensor]:  # unweighted terms over the horizon H
        ...


class Solved(NamedTuple):
    """What :func:`optimise` returns."""

    vars: MotionVars  # detached
    run: RunLog
    horizons: list[int]  # horizon of each step (index 0: the initial state)
    schedule_log: list  # (step, horizon, event) of the schedule


def scaled_leaves(
    v0: MotionVars, opt_scale: bool, scales: Mapping[str, float], fixed: tuple[str, ...] = ()
) -> tuple[Callable[[], MotionVars], list[Tensor]]:
    """The optimiser's unknowns and the map back to the variables (module docstring, variable scales).

    Returns ``(variables, params)``: ``variables()`` is the :class:`MotionVars` at the current
    ``params`` (a variable with scale 1 or none is its own leaf, so unscaled runs are unchanged).
    Raises ValueError for a scale of an unknown variable or not > 0.
    """
    v, params = v0.leaves(opt_scale, fixed)
    names = v.names()
    bad = sorted(k for k, s in scales.items() if k not in names or not float(s) > 0)
    if bad:
        raise ValueError(f"variable_scale: unknown variable or scale not > 0: {bad} (variables: {names})")
    active = {k: float(s) for k, s in scales.items() if float(s) != 1.0}
    if not active:
        return (lambda: v), params
    leaf = {k: getattr(v, k) for k in names}
    with torch.no_grad():
        for k, s in active.items():
            leaf[k] = (leaf[k] / s).detach().requires_grad_(leaf[k].requires_grad)
    params = [leaf[k] for k in names if leaf[k].requires_grad]

    def variables() -> MotionVars:
        return MotionVars(**{k: leaf[k] * active[k] if k in active else leaf[k] for k in names})

    return variables, params


def optimise(
    problem: Problem,
    v0: MotionVars,
    weights: Mapping[str, float],
    schedule: Mapping[str, Any],
    max_steps: int | None,
    lbfgs: Mapping[str, Any],
    opt_scale: bool,
    desc: str = "stage 3 (motion prior)",
    variable_scale: Mapping[str, float] | None = None,
    fixed: tuple[str, ...] = (),
    solver: str = "lbfgs",
    lm: Mapping[str, Any] | None = None,
) -> Solved:
    """Minimise ``sum_k w_k term_k`` from ``v0`` over the horizon schedule.

    Args:
        schedule: ``steps.fit.stage3.schedule``; max_steps: cap on the outer steps (None: the
            schedule's own limit); lbfgs: ``lr``, ``max_iter``, ``history_size``,
            ``tolerance_change``; opt_scale: ``log_alpha`` is a variable; variable_scale:
            ``{variable: scale}`` (:func:`scaled_leaves`; None or empty: none); fixed: variables
            held at their values in ``v0`` (``steps.fit.stage3.fixed``; L-BFGS only); solver: ``lbfgs``
            (the schedule), ``lm`` (:func:`~slahmr.optim.motion_lm.run_lm` over the whole tracks,
            the schedule unused) or ``lm+lbfgs`` (``lm``, then the schedule from its result); lm:
            ``steps.fit.stage3.lm``.
    Raises:
        FloatingPointError when the initial loss is not finite; ValueError for another solver.
    """
    if solver not in SOLVERS:
        raise ValueError(f"stage-3 solver must be one of {SOLVERS}, got {solver!r}")
    if solver.startswith("lm"):
        if fixed:
            raise ValueError(f"stage-3 solver {solver!r} optimises every variable; `fixed` ({list(fixed)}) needs solver lbfgs")
        v_lm, run_1 = run_lm(problem, v0, weights, opt_scale, lm or {}, desc=f"{desc}, LM")
        if solver == "lm":
            return Solved(v_lm, run_1, [problem.S] * (run_1.steps + 1), [])
        out = _optimise_lbfgs(problem, v_lm, weights, schedule, max_steps, lbfgs, opt_scale, desc, variable_scale, fixed)
        run_2 = out.run
        merged = RunLog(
            steps=run_1.steps + run_2.steps, evaluations=run_1.evaluations + run_2.evaluations, diverged=run_2.diverged,
            diverged_step=run_2.diverged_step + run_1.steps if run_2.diverged else -1, converged=run_2.converged,
            wall_time_s=run_1.wall_time_s + run_2.wall_time_s, solver={**run_1.solver, "lbfgs_steps": run_2.steps, "lbfgs_evaluations": run_2.evaluations},
            history={k: run_1.history.get(k, []) + run_2.history.get(k, [])[1:] for k in run_2.history},
        )
        return Solved(out.vars, merged, [problem.S] * run_1.steps + out.horizons, out.schedule_log)
    return _optimise_lbfgs(problem, v0, weights, schedule, max_steps, lbfgs, opt_scale, desc, variable_scale, fixed)


def _optimise_lbfgs(
    problem: Problem, v0: MotionVars, weights: Mapping[str, float], schedule: Mapping[str, Any], max_steps: int | None,
    lbfgs: Mapping[str, Any], opt_scale: bool, desc: str, variable_scale: Mapping[str, float] | None, fixed: tuple[str, ...] = (),
) -> Solved:
    """L-BFGS over the horizon schedule (:func:`optimise` with ``solver = "lbfgs"``)."""
    variables, params = scaled_leaves(v0, opt_scale, variable_scale or {}, tuple(fixed))
    sched = HorizonSchedule.from_config(problem.S, schedule)
    n_steps = sched.num_steps if max_steps is None else min(sched.num_steps, int(max_steps))
    w_pose = float(weights.get("pose_prior", 0.0))
    horizon = {"H": sched.horizon(0)}
    horizons = [horizon["H"]]

    def before(step: int) -> bool:
        horizon["H"] = sched.horizon(step)
        return False  # the variables are not changed: the L-BFGS memory carries over, as the official code

    def after(step: int, terms: Mapping[str, float]) -> bool:
        horizons.append(horizon["H"])
        # the official bookkeeping loss leaves the pose prior out
        return sched.update(step, terms["total"] - w_pose * terms.get("pose_prior", 0.0))

    run = run_lbfgs(
        params, lambda: problem.evaluate(variables(), horizon["H"]), weights, n_steps, desc=desc,
        lr=lbfgs["lr"], max_iter=lbfgs["max_iter"], history_size=lbfgs["history_size"], tolerance_change=lbfgs["tolerance_change"],
        before_step=before, after_step=after,
    )
    with torch.no_grad():
        v = variables().detached()
    return Solved(v, run, horizons, list(sched.log))
