"""Levenberg-Marquardt for stage 3's default objective on its banded structure (issue 20).

With the default objective every frame's state is a variable and each residual involves two
consecutive frames (:meth:`~slahmr.optim.motion.MotionScene.residuals`), so the Gauss-Newton
matrix ``J^T J`` is block-tridiagonal per track with an arrow of global variables
(:mod:`~slahmr.optim.banded`). One iteration:

1. the exact gradient ``g`` of the evaluated objective (one backward pass of
   :meth:`~slahmr.optim.motion.MotionScene.evaluate` over the whole tracks: every term, the
   non-squares included, so the fixed points are those of the objective L-BFGS minimises);
2. the per-frame Jacobians of the residuals by forward-mode products (``torch.func.jvp`` under
   ``vmap``) with the frames coloured by parity: one tangent perturbs one unknown of every other
   frame of every track at once, since a residual slot sees frames ``t-1`` and ``t`` only (``2 n``
   tangents for the ``n`` unknowns of a frame); one tangent per global unknown of a track (all
   tracks together: their residuals are disjoint) and per shared one (floors, log alpha);
3. ``(J^T J + lambda D) dx = -g`` with Marquardt's ``D = diag(J^T J)`` (floored), solved by
   :func:`~slahmr.optim.banded.solve` in float64; the step is kept if the objective decreases, and
   ``lambda`` follows Nielsen's rule on the ratio of the actual to the predicted decrease.

It stops when an accepted step lowers the objective by less than ``tolerance`` (relative), when
``lambda`` exceeds ``max_lambda`` or after ``max_iter`` iterations. Layout of the unknowns
(:class:`Layout`): frame block ``k`` of a track is frame ``k + 1`` (its state and the latent of the
transition into it); the first frame's values and the shape are the track's globals.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import torch
from torch import Tensor
from torch.func import jvp, vmap

from . import banded
from .lbfgs import RunLog, weighted_total
from .motion_states import MotionVars

log = logging.getLogger(__name__)

FRAME_VARS = ("frame_trans", "frame_root_orient", "frame_pose_z", "frame_trans_vel", "frame_root_orient_vel", "frame_joints_vel", "frame_joints", "latents")
TRACK_VARS = ("trans", "root_orient", "pose_z", "trans_vel", "root_orient_vel", "joints_vel", "shape")


@dataclass
class Layout:
    """The unknowns of :class:`MotionVars` as frame blocks (B,N,n) and globals (g,)."""

    B: int
    N: int
    frame_sizes: dict[str, int]  # per frame
    track_sizes: dict[str, int]  # per track
    shared: dict[str, tuple[int, ...]]  # floors (F,3), log_alpha ()

    @classmethod
    def of(cls, v: MotionVars, opt_scale: bool) -> Layout:
        if v.frame_trans is None:
            raise ValueError("Levenberg-Marquardt needs the default objective's per-frame states")
        B, N = v.latents.shape[:2]
        shared = {"floors": tuple(v.floors.shape)}
        if opt_scale:
            shared["log_alpha"] = ()
        return cls(
            B, N, {k: getattr(v, k)[0, 0].numel() for k in FRAME_VARS}, {k: getattr(v, k)[0].numel() for k in TRACK_VARS}, shared
        )

    @property
    def n(self) -> int:
        return sum(self.frame_sizes.values())

    @property
    def p(self) -> int:
        return sum(self.track_sizes.values())

    @property
    def s(self) -> int:
        return sum(math.prod(sh) for sh in self.shared.values())

    @property
    def g(self) -> int:
        return self.B * self.p + self.s

    def cols(self) -> Tensor:
        """(B, p + s) the globals of each track: its own, then the shared ones."""
        own = torch.arange(self.B * self.p).reshape(self.B, self.p)
        return torch.cat([own, torch.arange(self.B * self.p, self.g).expand(self.B, self.s)], 1)

    def split(self, v: MotionVars) -> tuple[Tensor, Tensor]:
        """``v`` (or a gradient shaped like it) -> (frames (B,N,n), globals (g,))."""
        B, N = self.B, self.N
        frames = torch.cat([getattr(v, k).reshape(B, N, -1) for k in FRAME_VARS], -1)
        own = torch.cat([getattr(v, k).reshape(B, -1) for k in TRACK_VARS], -1).reshape(-1)
        return frames, torch.cat([own] + [getattr(v, k).reshape(-1) for k in self.shared])

    def join(self, frames: Tensor, glob: Tensor, like: MotionVars) -> MotionVars:
        """The inverse of :meth:`split` (a leading batch dimension allowed); the variables outside
        the layout (log alpha when fixed) from ``like``."""
        lead = frames.shape[:-3]
        out = {k: getattr(like, k) for k in like.names()}
        off = 0
        for k, size in self.frame_sizes.items():
            out[k] = frames[..., off : off + size].reshape(*lead, *getattr(like, k).shape)
            off += size
        own = glob[..., : self.B * self.p].reshape(*lead, self.B, self.p)
        off = 0
        for k, size in self.track_sizes.items():
            out[k] = own[..., off : off + size].reshape(*lead, *getattr(like, k).shape)
            off += size
        off = self.B * self.p
        for k, sh in self.shared.items():
            size = math.prod(sh)
            out[k] = glob[..., off : off + size].reshape(tuple(lead) + tuple(sh))
            off += size
        return MotionVars(**out)

    def probes(self) -> tuple[Tensor, Tensor]:
        """The tangents of the coloured Jacobian (module docstring), (P, B, N, n) and (P, g) with
        ``P = 2 n + p + s``: frame unknown ``j`` of the even frame blocks, of the odd ones, then
        each track unknown of every track, each shared unknown."""
        B, N, n, p, s = self.B, self.N, self.n, self.p, self.s
        P = 2 * n + p + s
        tf = torch.zeros(P, B, N, n)
        tg = torch.zeros(P, self.g)
        j = torch.arange(n)
        for c in (0, 1):
            tf[c * n + j, :, c::2, j] = 1.0
        jp = torch.arange(p)
        tg[2 * n + jp[:, None], (torch.arange(B) * p)[None, :] + jp[:, None]] = 1.0
        js = torch.arange(s)
        tg[2 * n + p + js, B * p + js] = 1.0
        return tf, tg


def jacobian_blocks(residual_fn, x_frames: Tensor, x_glob: Tensor, lay: Layout, chunk: int) -> tuple[Tensor, Tensor, Tensor, Tensor]:
    """The per-slot Jacobians of ``residual_fn(frames, globals) -> ((B, N + 1, m), (B, m0))`` for
    :func:`~slahmr.optim.banded.gauss_newton`: Jc, Jp (B,N,m,n), Jg (B,N,m,q), Jg0 (B,m+m0,q)
    (slot ``k + 1`` of the residuals is banded slot ``k``; slot 0, the first frame, and the
    ``m0`` residuals of the first state see the globals only), in the residuals' dtype. ``chunk`` tangents per ``vmap`` call; each chunk's
    products are sorted into the blocks as they come (the probes of :meth:`Layout.probes`)."""
    B, N, n = lay.B, lay.N, lay.n
    tf, tg = lay.probes()
    tf, tg = tf.to(x_frames.dtype), tg.to(x_glob.dtype)

    def one(df, dg):
        return jvp(residual_fn, (x_frames, x_glob), (df, dg))[1]

    Jc = Jp = Jg = Jg0 = None
    for i in range(0, tf.shape[0], chunk):
        out, first = vmap(one)(tf[i : i + chunk], tg[i : i + chunk])  # (K, B, N+1, m), (K, B, m0)
        if Jc is None:
            m, q = out.shape[-1], lay.p + lay.s
            Jc, Jp = out.new_zeros(B, N, m, n), out.new_zeros(B, N, m, n)
            Jg, Jg0 = out.new_zeros(B, N, m, q), out.new_zeros(B, m + first.shape[-1], q)
        for a, probe in enumerate(range(i, i + out.shape[0])):
            if probe < 2 * n:  # frame unknown j of the blocks of colour c: slot k sees block k (Jc) and k - 1 (Jp)
                c, j = divmod(probe, n)
                Jc[:, c::2, :, j] = out[a, :, 1 + c :: 2]
                Jp[:, 1 - c :: 2, :, j] = out[a, :, 2 - c :: 2]
            else:  # the first state's residuals see the globals only
                Jg[..., probe - 2 * n] = out[a, :, 1:]
                Jg0[..., probe - 2 * n] = torch.cat([out[a, :, 0], first[a]], -1)
    return Jc, Jp, Jg, Jg0


def run_lm(problem: Any, v0: MotionVars, weights: Mapping[str, float], opt_scale: bool, options: Mapping[str, Any],
           desc: str = "stage 3 (LM)") -> tuple[MotionVars, RunLog]:
    """Minimise ``sum_k w_k term_k`` over the whole tracks from ``v0`` (module docstring).

    Args:
        problem: a :class:`~slahmr.optim.motion.MotionScene` with the default objective (``S``,
            ``evaluate``, ``gn_constants``, ``predict``, ``residuals``); opt_scale: ``log_alpha``
            is a variable; options: ``steps.fit.stage3.lm`` (``max_iter``, ``lambda``, ``max_lambda``,
            ``tolerance``, ``probes``, ``damping_floor``: the schema's descriptions).
    Returns:
        ``(variables (detached), log)``; the log's ``history`` has the weighted terms after each
        accepted iteration, ``steps`` the iterations, ``evaluations`` the objective evaluations
        (gradients included), ``solver`` the Jacobians, rejected steps, final lambda and the
        seconds in Jacobians, solves and evaluations (``jacobian_s``, ``solve_s``, ``eval_s``).
    Raises:
        FloatingPointError when the initial objective is not finite.
    """
    o = options
    t_start = time.perf_counter()
    S = problem.S
    lay = Layout.of(v0, opt_scale)
    cols = lay.cols()
    run = RunLog()
    timing = {"jacobians": 0, "jacobian_s": 0.0, "solve_s": 0.0, "eval_s": 0.0, "rejected": 0}

    def objective(v: MotionVars, grad: bool) -> tuple[float, dict[str, Tensor], tuple[Tensor, Tensor] | None]:
        t = time.perf_counter()
        run.evaluations += 1
        if not grad:
            with torch.no_grad():
                terms = problem.evaluate(v, S)
                total = weighted_total(terms, weights)
            timing["eval_s"] += time.perf_counter() - t
            return float(total), terms, None
        leaves, _ = v.leaves(opt_scale)
        terms = problem.evaluate(leaves, S)
        total = weighted_total(terms, weights)
        total.backward()
        gv = MotionVars(**{k: (getattr(leaves, k).grad if getattr(leaves, k).grad is not None else torch.zeros_like(getattr(leaves, k)))
                           for k in leaves.names()})
        timing["eval_s"] += time.perf_counter() - t
        return float(total.detach()), {k: x.detach() for k, x in terms.items()}, lay.split(gv)

    v = v0.detached()
    f, terms, grad = objective(v, True)
    if not math.isfinite(f):
        raise FloatingPointError(f"{desc}: the initial loss is not finite ({f})")
    run.record({**{k: weights.get(k, 0.0) * float(x) for k, x in terms.items()}, "total": f})
    lam, nu = float(o["lambda"]), 2.0
    x_f, x_g = lay.split(v)
    for it in range(int(o["max_iter"])):
        t = time.perf_counter()
        with torch.no_grad():
            const = problem.gn_constants(v, problem.predict(v, S), weights)

        def residual_fn(frames: Tensor, glob: Tensor, like=v, const=const) -> tuple[Tensor, Tensor]:
            return problem.residuals(lay.join(frames, glob, like), weights, const)

        Jc, Jp, Jg, Jg0 = jacobian_blocks(residual_fn, x_f, x_g, lay, int(o["probes"]))
        A = banded.gauss_newton(Jc, Jp, Jg, cols, lay.g, Jg0)  # in the problem's dtype (memory), then float64
        A = banded.Banded(*(x.to(torch.float64) if x.is_floating_point() else x for x in A))
        del Jc, Jp, Jg, Jg0
        timing["jacobians"] += 1
        timing["jacobian_s"] += time.perf_counter() - t
        d_f, d_g = banded.diagonal(A)
        floor = float(o["damping_floor"]) * max(float(d_f.max()) if d_f.numel() else 0.0, float(d_g.max()) if d_g.numel() else 0.0, 1.0)
        d_f, d_g = d_f.clamp_min(floor), d_g.clamp_min(floor)
        g_f, g_g = (x.to(torch.float64) for x in grad)
        accepted = False
        while lam <= float(o["max_lambda"]):
            t = time.perf_counter()
            try:
                h_f, h_g = banded.solve(banded.add_diagonal(A, lam * d_f, lam * d_g), -g_f, -g_g)
            except torch.linalg.LinAlgError:
                lam, nu = lam * nu, nu * 2.0
                continue
            finally:
                timing["solve_s"] += time.perf_counter() - t
            # the model's decrease: 0.5 h^T (lambda D h - g)
            predicted = 0.5 * float((h_f * (lam * d_f * h_f - g_f)).sum() + (h_g * (lam * d_g * h_g - g_g)).sum())
            v_new = lay.join(x_f + h_f.to(x_f.dtype), x_g + h_g.to(x_g.dtype), v)
            f_new, _, _ = objective(v_new, False)
            if math.isfinite(f_new) and f_new < f:
                rho = (f - f_new) / predicted if predicted > 0 else 0.0
                lam, nu = lam * max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3), 2.0
                accepted = True
                break
            timing["rejected"] += 1
            lam, nu = lam * nu, nu * 2.0
        if not accepted:
            run.converged = True
            log.info("%s: no decrease at lambda <= %g after %d iterations", desc, o["max_lambda"], it)
            break
        f_old = f
        v = v_new
        x_f, x_g = lay.split(v)
        f, terms, grad = objective(v, True)
        run.steps = it + 1
        run.record({**{k: weights.get(k, 0.0) * float(x) for k, x in terms.items()}, "total": f})
        log.info("%s: iteration %d, loss %.6g, lambda %.3g, %.1f s (Jacobians %.1f s)", desc, it, f, lam, time.perf_counter() - t_start, timing["jacobian_s"])
        if f_old - f <= float(o["tolerance"]) * max(1.0, abs(f_old)):
            run.converged = True
            break
    run.wall_time_s = time.perf_counter() - t_start
    run.solver = {**timing, "lambda": lam}
    return v.detached(), run
