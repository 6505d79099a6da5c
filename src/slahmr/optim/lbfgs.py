"""The outer loop of a stage: L-BFGS steps with loss logging, divergence guard and early stop.

One *step* is one ``torch.optim.LBFGS.step(closure)`` (official: lr 1, max_iter 20, strong-Wolfe
line search, so up to ~25 loss evaluations per step). After every step the loss and parameters
are checked: a non-finite value restores the last good parameters, stops the stage and records the
flag -- NaNs never reach an artifact.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

import torch
from torch import Tensor

from .._util import progress

log = logging.getLogger(__name__)


@dataclass
class RunLog:
    """What a stage's optimisation did."""

    steps: int = 0
    evaluations: int = 0
    diverged: bool = False
    diverged_step: int = -1
    converged: bool = False
    wall_time_s: float = 0.0
    history: dict[str, list[float]] = field(default_factory=dict)  # term -> value after each step (weighted)

    def record(self, terms: Mapping[str, float]) -> None:
        for k, v in terms.items():
            self.history.setdefault(k, []).append(float(v))


def weighted_total(terms: Mapping[str, Tensor], weights: Mapping[str, float]) -> Tensor:
    """``sum_k w_k term_k`` over the terms with a non-zero weight."""
    total = None
    for k, v in terms.items():
        w = weights.get(k, 0.0)
        if w:
            total = w * v if total is None else total + w * v
    if total is None:
        raise ValueError("no loss term has a non-zero weight")
    return total


def _finite(params: list[Tensor]) -> bool:
    return all(torch.isfinite(p).all() for p in params)


def run_lbfgs(
    params: list[Tensor],
    terms_fn: Callable[[], dict[str, Tensor]],
    weights: Mapping[str, float],
    n_steps: int,
    *,
    lr: float = 1.0,
    max_iter: int = 20,
    history_size: int = 100,
    tolerance_change: float = 1e-9,
    desc: str = "fit",
    before_step: Callable[[int], bool | None] | None = None,
    after_step: Callable[[int, Mapping[str, float]], bool] | None = None,
) -> RunLog:
    """Minimise ``sum_k w_k terms_fn()[k]`` over ``params`` for ``n_steps`` L-BFGS steps.

    ``terms_fn`` returns the unweighted terms (scalars). The log records the weighted terms and the
    total after every step. Stops early when a step changes the loss by less than
    ``tolerance_change`` (relative), flagged ``converged``.

    A schedule (stage 3's horizon) plugs in through the hooks: ``before_step(step)`` runs before
    each step (the objective may change between steps: one optimiser, as the official code; if it
    returns True it has changed the parameters in place, and the L-BFGS memory is reset), and
    ``after_step(step, unweighted terms and "total")`` after each good step; when it is given it
    replaces the tolerance test, and returning True stops the loop (flagged ``converged``).
    """
    run = RunLog()
    t0 = time.perf_counter()
    opt = torch.optim.LBFGS(
        params, lr=lr, max_iter=max_iter, history_size=history_size, line_search_fn="strong_wolfe",
        tolerance_change=tolerance_change,
    )
    last_terms: dict[str, Tensor] = {}

    bad = {"seen": False}

    def closure():
        opt.zero_grad(set_to_none=True)
        terms = terms_fn()
        total = weighted_total(terms, weights)
        if torch.isfinite(total):
            total.backward()
        else:
            bad["seen"] = True
        run.evaluations += 1
        last_terms.clear()
        last_terms.update({k: v.detach() for k, v in terms.items()})
        last_terms["total"] = total.detach()
        return total

    with torch.no_grad():
        init_terms = terms_fn()
        init_total = weighted_total(init_terms, weights)
    if not torch.isfinite(init_total):
        raise FloatingPointError(f"{desc}: the initial loss is not finite ({float(init_total)})")
    run.record({**{k: weights.get(k, 0.0) * float(v) for k, v in init_terms.items()}, "total": float(init_total)})
    prev = float(init_total)
    saved = [p.detach().clone() for p in params]
    for step in progress(range(n_steps), desc=desc, total=n_steps, unit="step"):
        if before_step is not None and before_step(step):
            opt.state.clear()
            saved = [p.detach().clone() for p in params]
        bad["seen"] = False
        try:
            opt.step(closure)
        except (IndexError, RuntimeError):
            # torch's strong-Wolfe line search can fail on non-finite trial points: a divergence
            if not bad["seen"]:
                raise
            last_terms["total"] = torch.tensor(float("nan"))
        loss = float(last_terms.get("total", float("nan")))
        if not math.isfinite(loss) or not _finite(params):
            with torch.no_grad():
                for p, s in zip(params, saved):
                    p.copy_(s)
            run.diverged, run.diverged_step = True, step
            log.warning("%s: non-finite loss or parameters at step %d; restored the last good step and stopped", desc, step)
            break
        run.steps = step + 1
        run.record({**{k: weights.get(k, 0.0) * float(v) for k, v in last_terms.items() if k != "total"}, "total": loss})
        saved = [p.detach().clone() for p in params]
        if after_step is not None:
            if after_step(step, {**{k: float(v) for k, v in last_terms.items() if k != "total"}, "total": loss}):
                run.converged = True
                break
        elif abs(prev - loss) <= tolerance_change * max(1.0, abs(prev)):
            run.converged = True
            break
        prev = loss
    run.wall_time_s = time.perf_counter() - t0
    return run
