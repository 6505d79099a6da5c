"""slahmr.optim.lbfgs.LBFGS: the compact-form inverse-Hessian product equals the two-loop
recursion, and the optimiser follows torch.optim.LBFGS (strong Wolfe) on a smooth problem."""

import torch

from slahmr.optim.lbfgs import LBFGS

F64 = torch.float64


def two_loop(g, pairs):
    """Nocedal & Wright, Algorithm 7.4, with H_0 = gamma I from the newest pair."""
    q = g.clone()
    alphas = []
    for s, y in reversed(pairs):
        a = (s @ q) / (y @ s)
        q -= a * y
        alphas.append(a)
    s, y = pairs[-1]
    r = (s @ y) / (y @ y) * q
    for (s, y), a in zip(pairs, reversed(alphas)):
        b = (y @ r) / (y @ s)
        r += s * (a - b)
    return -r


def random_pairs(n, k, gen):
    """Curvature pairs of a random SPD quadratic: y = A s, so s.y > 0."""
    M = torch.randn(n, n, generator=gen, dtype=F64)
    A = M @ M.T / n + torch.eye(n, dtype=F64)
    pairs = []
    for _ in range(k):
        s = torch.randn(n, generator=gen, dtype=F64)
        pairs.append((s, A @ s))
    return pairs


def test_direction_equals_two_loop_recursion_also_when_the_memory_wraps():
    gen = torch.Generator().manual_seed(0)
    n = 30
    for m, k in ((10, 4), (10, 10), (5, 12)):  # part-filled, full, wrapped around (oldest dropped)
        opt = LBFGS([torch.zeros(n, dtype=F64)], history_size=m)
        pairs = random_pairs(n, k, gen)
        for s, y in pairs:
            opt._push(s, y, float(s @ y))
        g = torch.randn(n, generator=gen, dtype=F64)
        ref = two_loop(g, pairs[-m:])
        assert len(opt.slots) == min(m, k)
        assert torch.allclose(opt._direction(g), ref, rtol=1e-10, atol=1e-12)
        # the step's fused path: the new pair stored and the gradient's products made in one pass
        s, y = random_pairs(n, 1, gen)[0]
        wg = opt._push(s, y, float(s @ y), g)
        assert torch.allclose(opt._direction(g, wg), two_loop(g, (pairs + [(s, y)])[-m:]), rtol=1e-10, atol=1e-12)
    opt.reset()
    assert torch.equal(opt._direction(g), -g)  # no memory: steepest descent


def test_follows_torch_lbfgs_on_a_smooth_convex_problem():
    gen = torch.Generator().manual_seed(1)
    n = 40
    M = torch.randn(n, n, generator=gen, dtype=F64)
    A = M @ M.T / n + 0.1 * torch.eye(n, dtype=F64)
    c = torch.randn(n, generator=gen, dtype=F64)

    def f(x):
        return 0.5 * x @ A @ x - c @ x + 0.01 * (x**4).sum()

    x0 = torch.randn(n, generator=gen, dtype=F64)
    a, b = x0.clone().requires_grad_(), x0.clone().requires_grad_()
    ta = torch.optim.LBFGS([a], lr=1, max_iter=5, history_size=8, line_search_fn="strong_wolfe")
    ob = LBFGS([b], lr=1, max_iter=5, history_size=8)

    def ca():
        ta.zero_grad()
        v = f(a)
        v.backward()
        return v

    def cb():
        b.grad = None
        v = f(b)
        v.backward()
        return v

    for _ in range(3):  # memory carried across steps, wrapping after 8 pairs
        ta.step(ca)
        ob.step(cb)
        assert torch.allclose(a, b, rtol=1e-8, atol=1e-9)
    for _ in range(20):
        ta.step(ca)
        ob.step(cb)
    # both at the minimum (to torch's default tolerance_change on the loss), the same point
    xs = b.detach().clone().requires_grad_()
    f(xs).backward()
    assert xs.grad.abs().max() < 1e-4
    assert torch.allclose(a, b, atol=1e-5)
