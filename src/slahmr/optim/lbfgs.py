"""The outer loop of a stage: L-BFGS steps with loss logging, divergence guard and early stop.

One *step* is one :meth:`LBFGS.step` (official: lr 1, max_iter 20, strong-Wolfe line search, so
up to 25 loss evaluations per step). After every step the loss and parameters are checked: a
non-finite value restores the last good parameters, stops the stage and records the flag -- NaNs
never reach an artifact.

:class:`LBFGS` is ``torch.optim.LBFGS`` (the official optimiser: same iterations, stopping tests,
first step and torch's own strong-Wolfe line search) with the inverse-Hessian product in the
compact matrix form of Byrd, Nocedal & Schnabel (1994) instead of the two-loop recursion: the
history lives in one ``(2m, n)`` matrix, and each iteration reads it twice (one product with the
new pair and the gradient together, one for the direction) instead of ``4m`` vector operations
(with m = 100 the two-loop recursion was a fifth of stage 2's time). The two are equal in exact
arithmetic.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import torch
from torch import Tensor
from torch.optim.lbfgs import _strong_wolfe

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
    opt_scale: bool = False  # whether alpha was a variable (set by the stage)
    ground: dict[str, Any] = field(default_factory=dict)  # the stage's use of the ground (set by the stage; optim.ground.ground_summary)
    history: dict[str, list[float]] = field(default_factory=dict)  # term -> value after each step (weighted)
    solver: dict[str, Any] = field(default_factory=dict)  # a solver's own figures (stage 3's LM: motion_lm.run_lm)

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


class LBFGS:
    """L-BFGS over a list of tensors, ``torch.optim.LBFGS``'s algorithm with ``line_search_fn =
    "strong_wolfe"`` (see the module docstring); the memory persists across :meth:`step` calls
    until :meth:`reset`.

    The product ``H g`` with ``H`` the L-BFGS inverse Hessian of the ``k <= m`` pairs
    ``S = [s_1..s_k]``, ``Y = [y_1..y_k]`` and ``H_0 = gamma I`` (``gamma = s_k.y_k / y_k.y_k``):
    with ``a = S^T g``, ``b = Y^T g``, ``R = triu(S^T Y)``, ``D = diag(S^T Y)``,
    ``u = R^-1 a`` and ``p = R^-T ((D + gamma Y^T Y) u - gamma b)``: ``H g = gamma g + S p - gamma Y u``.
    The small matrices are kept (float64) and updated by one product with the history per new pair.
    """

    def __init__(self, params: list[Tensor], lr: float = 1.0, max_iter: int = 20, max_eval: int | None = None,
                 tolerance_grad: float = 1e-7, tolerance_change: float = 1e-9, history_size: int = 100):
        self.params = list(params)
        self.lr, self.max_iter = float(lr), int(max_iter)
        self.max_eval = int(max_eval) if max_eval is not None else self.max_iter * 5 // 4
        self.tolerance_grad, self.tolerance_change, self.m = float(tolerance_grad), float(tolerance_change), int(history_size)
        self.numel = sum(p.numel() for p in self.params)
        ref = self.params[0]
        self.W = torch.zeros(2 * self.m, self.numel, dtype=ref.dtype, device=ref.device)  # the pairs (see _push)
        self.reset()

    def reset(self) -> None:
        """Forget the memory (the objective changed)."""
        self.W.zero_()
        self.slots: list[int] = []  # history slots, oldest first
        self.SY = torch.zeros(0, 0, dtype=torch.float64)  # s_i . y_j, chronological (upper triangle used)
        self.YY = torch.zeros(0, 0, dtype=torch.float64)
        self.gamma = 1.0
        self.n_iter = 0
        self.d: Tensor | None = None
        self.t = 0.0
        self.prev_grad: Tensor | None = None

    # -- flat views of the parameters
    def _grad(self) -> Tensor:
        return torch.cat([(p.grad if p.grad is not None else torch.zeros_like(p)).reshape(-1) for p in self.params])

    def _x(self) -> Tensor:
        return torch.cat([p.detach().reshape(-1) for p in self.params])

    @torch.no_grad()
    def _set(self, x: Tensor) -> None:
        off = 0
        for p in self.params:
            n = p.numel()
            p.copy_(x[off : off + n].view_as(p))
            off += n

    # -- memory: pair i in slot k is rows 2k (s) and 2k + 1 (y) of W; slots fill 0, 1, ... and are
    # then reused oldest first, so before the memory wraps only its first rows are read
    def _rows(self) -> Tensor:
        return self.W[: 2 * (max(self.slots) + 1)]

    def _push(self, s: Tensor, y: Tensor, ys: float, g: Tensor | None = None) -> Tensor | None:
        """Store the pair ``(s, y)`` (``ys = s.y``); with ``g`` also return the products of every
        stored vector with ``g`` (one pass over the memory gives both)."""
        if len(self.slots) == self.m:  # drop the oldest pair
            free = self.slots.pop(0)
            self.SY, self.YY = self.SY[1:, 1:], self.YY[1:, 1:]
        else:
            free = len(self.slots)
        self.W[2 * free] = s
        self.W[2 * free + 1] = y
        self.slots.append(free)
        rows = self._rows()
        if g is None:
            wy, wg = rows @ y, None
        else:
            wy, wg = torch.stack([y, g]) @ rows.T  # (2, n) @ (n, rows): one pass (BLAS reads rows once)
        wy64 = wy.to(torch.float64).view(-1, 2)[self.slots]  # (k, 2): s_i . y_new, y_i . y_new
        k = len(self.slots)
        SY = torch.zeros(k, k, dtype=torch.float64)
        SY[:-1, :-1] = self.SY
        SY[:, -1] = wy64[:, 0]
        SY[-1, -1] = ys
        YY = torch.zeros(k, k, dtype=torch.float64)
        YY[:-1, :-1] = self.YY
        YY[:, -1] = wy64[:, 1]
        YY[-1, :] = wy64[:, 1]
        self.SY, self.YY = SY, YY
        self.gamma = ys / float(wy64[-1, 1])
        return wg

    def _direction(self, g: Tensor, wg: Tensor | None = None) -> Tensor:
        """``-H g``; ``wg``: the memory's products with ``g`` if already made (:meth:`_push`)."""
        if not self.slots:
            return -g
        rows = self._rows()
        if wg is None:
            wg = rows @ g
        ab = wg.to(torch.float64).view(-1, 2)[self.slots]
        a, b = ab[:, 0], ab[:, 1]
        R = torch.triu(self.SY)
        u = torch.linalg.solve_triangular(R, a[:, None], upper=True)[:, 0]
        rhs = torch.diagonal(self.SY) * u + self.gamma * (self.YY @ u) - self.gamma * b
        p = torch.linalg.solve_triangular(R.T, rhs[:, None], upper=False)[:, 0]
        c = torch.zeros(rows.shape[0] // 2, 2, dtype=torch.float64)
        c[self.slots, 0] = p
        c[self.slots, 1] = -self.gamma * u
        return -(self.gamma * g + c.view(-1).to(g.dtype) @ rows)

    @torch.no_grad()
    def step(self, closure: Callable[[], Tensor]) -> float:
        """Up to ``max_iter`` iterations (``max_eval`` evaluations); returns the first loss."""
        with torch.enable_grad():
            loss = float(closure().detach())
        evals = 1
        g = self._grad()
        first_loss = loss
        if g.abs().max() <= self.tolerance_grad:
            return first_loss
        it = 0
        while it < self.max_iter:
            it += 1
            self.n_iter += 1
            if self.n_iter == 1:
                d = -g
            else:
                y = g - self.prev_grad
                s = self.d * self.t
                ys = float(y @ s)
                wg = self._push(s, y, ys, g) if ys > 1e-10 else None
                d = self._direction(g, wg)
            self.prev_grad = g.clone()
            prev_loss = loss
            t = min(1.0, 1.0 / float(g.abs().sum())) * self.lr if self.n_iter == 1 else self.lr
            gtd = float(g @ d)
            if gtd > -self.tolerance_change:
                break
            x0 = self._x()

            def obj(x: Tensor, step: float, direction: Tensor) -> tuple[float, Tensor]:
                self._set(x + step * direction)
                with torch.enable_grad():
                    value = float(closure().detach())
                grad = self._grad()
                self._set(x)
                return value, grad

            loss, g, t, ls_evals = _strong_wolfe(obj, x0, t, d, loss, g, gtd)
            self._set(x0 + t * d)
            self.d, self.t = d, float(t)
            evals += ls_evals
            if it == self.max_iter or evals >= self.max_eval:
                break
            if g.abs().max() <= self.tolerance_grad:
                break
            if (d * t).abs().max() <= self.tolerance_change:
                break
            if abs(loss - prev_loss) < self.tolerance_change:
                break
        return first_loss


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
    opt = LBFGS(params, lr=lr, max_iter=max_iter, history_size=history_size, tolerance_change=tolerance_change)
    last_terms: dict[str, Tensor] = {}

    bad = {"seen": False}

    def closure():
        for p in params:
            p.grad = None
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
            opt.reset()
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
