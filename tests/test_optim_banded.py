"""slahmr.optim.banded: the block-tridiagonal-plus-arrow Gauss-Newton matrix and its solve,
against the dense J^T J and torch.linalg.solve on random systems (float64)."""

import pytest
import torch

from slahmr.optim import banded

F64 = torch.float64


def _random_jacobians(B, N, n, m, q_own, q_shared, m0, gen):
    """Residual Jacobians grouped by frame slot, and the dense J they stand for (rows: slots of
    each track, then its global-only residuals; columns: the dense layout of banded.to_dense)."""
    r = lambda *s: torch.randn(*s, generator=gen, dtype=F64)  # noqa: E731
    g = B * q_own + q_shared
    q = q_own + q_shared
    cols = torch.stack([torch.cat([torch.arange(b * q_own, (b + 1) * q_own), torch.arange(B * q_own, g)]) for b in range(B)]).long()
    cols = cols.reshape(B, q)
    Jc, Jp, Jg, Jg0 = r(B, N, m, n), r(B, N, m, n), r(B, N, m, q), r(B, m0, q)
    F = B * N * n
    rows = []
    for b in range(B):
        for k in range(N):
            J = torch.zeros(m, F + g, dtype=F64)
            i = (b * N + k) * n
            J[:, i : i + n] = Jc[b, k]
            if k:
                J[:, i - n : i] = Jp[b, k]
            J[:, F + cols[b]] = Jg[b, k]
            rows.append(J)
        J0 = torch.zeros(m0, F + g, dtype=F64)
        J0[:, F + cols[b]] = Jg0[b]
        rows.append(J0)
    return (Jc, Jp, Jg, cols, g, Jg0), torch.cat(rows)


SIZES = [  # B, N, n, m, q_own, q_shared, m0
    (1, 1, 3, 4, 0, 0, 0),
    (1, 5, 4, 6, 0, 0, 0),
    (3, 7, 5, 4, 0, 0, 0),
    (2, 6, 4, 5, 3, 2, 2),
    (4, 10, 6, 3, 5, 1, 3),  # m < n: each block singular alone, the system only with damping
    (2, 3, 2, 7, 0, 3, 0),  # shared globals only
]


@pytest.mark.parametrize("size", SIZES)
def test_gauss_newton_blocks_are_the_dense_jtj(size):
    args, J = _random_jacobians(*size, torch.Generator().manual_seed(sum(size)))
    A = banded.gauss_newton(*args)
    torch.testing.assert_close(banded.to_dense(A), J.T @ J, rtol=1e-12, atol=1e-12)
    d_f, d_g = banded.diagonal(A)
    torch.testing.assert_close(torch.cat([d_f.reshape(-1), d_g]), torch.diagonal(J.T @ J), rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("size", SIZES)
@pytest.mark.parametrize("lam", [1e-3, 1.0])
def test_damped_banded_solve_matches_the_dense_solve(size, lam):
    gen = torch.Generator().manual_seed(100 + sum(size))
    args, J = _random_jacobians(*size, gen)
    A = banded.gauss_newton(*args)
    d_f, d_g = banded.diagonal(A)
    # Marquardt damping with a floor (the dense diagonal may be tiny)
    Ad = banded.add_diagonal(A, lam * (d_f + 1.0), lam * (d_g + 1.0))
    B, N, n, _ = A.D.shape
    rhs_f, rhs_g = torch.randn(B, N, n, generator=gen, dtype=F64), torch.randn(A.G.shape[0], generator=gen, dtype=F64)
    x_f, x_g = banded.solve(Ad, rhs_f, rhs_g)
    dense = J.T @ J + lam * torch.diag(torch.diagonal(J.T @ J) + 1.0)
    want = torch.linalg.solve(dense, torch.cat([rhs_f.reshape(-1), rhs_g]))
    got = torch.cat([x_f.reshape(-1), x_g])
    assert float((got - want).abs().max() / want.abs().max()) < 1e-9
    assert float((dense @ got - torch.cat([rhs_f.reshape(-1), rhs_g])).abs().max()) < 1e-9 * float(dense.abs().max())


def test_an_indefinite_system_is_refused():
    args, _ = _random_jacobians(2, 4, 3, 4, 1, 1, 0, torch.Generator().manual_seed(7))
    A = banded.gauss_newton(*args)
    bad = A._replace(D=A.D.clone())
    bad.D[1, 2] = -torch.eye(3, dtype=F64)
    with pytest.raises(torch.linalg.LinAlgError, match="frame block 2"):
        banded.solve(bad, torch.zeros(2, 4, 3, dtype=F64), torch.zeros(3, dtype=F64))
    Ag = A._replace(G=A.G - 1e6 * torch.eye(3, dtype=F64))
    with pytest.raises(torch.linalg.LinAlgError, match="Schur complement"):
        banded.solve(banded.add_diagonal(Ag, torch.ones(2, 4, 3, dtype=F64), torch.zeros(3, dtype=F64)), torch.zeros(2, 4, 3, dtype=F64), torch.zeros(3, dtype=F64))
