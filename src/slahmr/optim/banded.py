"""Symmetric block-tridiagonal systems with an arrow of global variables, as pure tensor functions.

The Gauss-Newton matrix of stage 3's default objective (:mod:`~slahmr.optim.motion_lm`) has this
shape: the unknowns of ``B`` tracks, each ``N`` frame blocks of ``n`` unknowns coupled only to
their neighbours (every residual involves two consecutive frames), plus ``g`` global unknowns
(each track's first-frame values and shape, the floors, the scale) that any frame may touch::

        [ D_0  E_0^T                 C_0 ]
        [ E_0  D_1   E_1^T           C_1 ]
    A = [      E_1   D_2   ...       ... ]     one such band per track, the globals shared
        [             ...   D_{N-1}  C_{N-1}]
        [ C_0^T C_1^T ...   C_{N-1}^T  G ]

Shapes: ``D`` (B,N,n,n) diagonal blocks, ``E`` (B,N-1,n,n) sub-diagonal blocks (``E_k = A[k+1, k]``),
``C`` (B,N,n,q) the coupling of frame ``k`` of track ``b`` to the globals ``cols[b]`` (B,q) (a
track touches ``q <= g`` of them: its own first-frame values and the shared ones), ``G`` (g,g).
The dense layout (:func:`to_dense`) is track 0's frames, track 1's, ..., then the globals.

:func:`solve` factors each band by block Cholesky (batched over tracks, sequential over the ``N``
frames: ``O(B N n^3)``), eliminates the frames (the Schur complement of the bands, ``g x g``) and
solves for the globals densely, then back-substitutes.
"""

from __future__ import annotations

from typing import NamedTuple

import torch
from torch import Tensor


class Banded(NamedTuple):
    """A symmetric block-tridiagonal-plus-arrow matrix (module docstring)."""

    D: Tensor  # (B,N,n,n)
    E: Tensor  # (B,N-1,n,n)
    C: Tensor  # (B,N,n,q)
    cols: Tensor  # (B,q) long: the global each column of C is
    G: Tensor  # (g,g)

    @property
    def size(self) -> int:
        B, N, n, _ = self.D.shape
        return B * N * n + self.G.shape[0]


def _scatter_global(blocks: Tensor, cols: Tensor, g: int) -> Tensor:
    """``sum_b P_b^T blocks[b] P_b`` with ``P_b`` the selection of the globals ``cols[b]``.

    blocks (B,q,q) or (B,q) -> (g,g) or (g,)."""
    out = blocks.new_zeros((g, g) if blocks.dim() == 3 else (g,))
    for b in range(blocks.shape[0]):
        if blocks.dim() == 3:
            out.index_put_((cols[b][:, None], cols[b][None, :]), blocks[b], accumulate=True)
        else:
            out.index_put_((cols[b],), blocks[b], accumulate=True)
    return out


def gauss_newton(Jc: Tensor, Jp: Tensor, Jg: Tensor, cols: Tensor, g: int, Jg0: Tensor | None = None) -> Banded:
    """``J^T J`` of residuals grouped by frame, as a :class:`Banded` matrix.

    The ``m`` residuals of slot ``k`` of track ``b`` depend on frame block ``k`` (``Jc``), frame
    block ``k - 1`` (``Jp``; ``Jp[:, 0]`` is ignored) and the globals ``cols[b]`` (``Jg``); the
    optional ``m0`` residuals ``Jg0`` of each track depend on its globals only.

    Args:
        Jc, Jp (B,N,m,n); Jg (B,N,m,q); cols (B,q) long; g: number of globals; Jg0 (B,m0,q).
    """
    B, N, m, n = Jc.shape
    Jp = torch.cat([torch.zeros_like(Jp[:, :1]), Jp[:, 1:]], 1)  # slot 0 has no previous frame
    D = Jc.mT @ Jc
    D[:, :-1] += Jp[:, 1:].mT @ Jp[:, 1:]
    E = Jc[:, 1:].mT @ Jp[:, 1:]
    C = Jc.mT @ Jg
    C[:, :-1] += Jp[:, 1:].mT @ Jg[:, 1:]
    GG = torch.einsum("bkmi,bkmj->bij", Jg, Jg)
    if Jg0 is not None:
        GG = GG + Jg0.mT @ Jg0
    return Banded(D, E, C, cols, _scatter_global(GG, cols, g))


def to_dense(A: Banded) -> Tensor:
    """The full ``(B N n + g)`` square matrix (tests, small problems)."""
    B, N, n, _ = A.D.shape
    F = B * N * n
    M = A.D.new_zeros(A.size, A.size)
    for b in range(B):
        for k in range(N):
            i = (b * N + k) * n
            M[i : i + n, i : i + n] = A.D[b, k]
            if k + 1 < N:
                M[i + n : i + 2 * n, i : i + n] = A.E[b, k]
                M[i : i + n, i + n : i + 2 * n] = A.E[b, k].mT
            cg = F + A.cols[b]
            M[i : i + n, cg] += A.C[b, k]
            M[cg, i : i + n] += A.C[b, k].mT
    M[F:, F:] = A.G
    return M


def diagonal(A: Banded) -> tuple[Tensor, Tensor]:
    """The diagonal: frames (B,N,n), globals (g,)."""
    return torch.diagonal(A.D, dim1=-2, dim2=-1), torch.diagonal(A.G)


def add_diagonal(A: Banded, d_frames: Tensor, d_global: Tensor) -> Banded:
    """``A + diag(d)``: d_frames (B,N,n), d_global (g,) (Levenberg-Marquardt damping)."""
    return A._replace(D=A.D + torch.diag_embed(d_frames), G=A.G + torch.diag(d_global))


def band_cholesky(D: Tensor, E: Tensor) -> tuple[Tensor, Tensor]:
    """Block Cholesky of each band: ``A_b = L L^T`` with ``L`` block lower bidiagonal, ``L_k`` on
    the diagonal and ``M_k`` below it: ``M_k L_k^T = E_k``, ``L_k L_k^T = D_k - M_{k-1} M_{k-1}^T``.

    D (B,N,n,n), E (B,N-1,n,n) -> L (B,N,n,n) lower-triangular, M (B,N-1,n,n).
    Raises torch.linalg.LinAlgError when a band is not positive definite.
    """
    N = D.shape[1]
    Ls, Ms = [], []
    for k in range(N):
        Dk = D[:, k]
        if k:
            Mk = torch.linalg.solve_triangular(Ls[-1], E[:, k - 1].mT, upper=False).mT
            Ms.append(Mk)
            Dk = Dk - Mk @ Mk.mT
        Lk, info = torch.linalg.cholesky_ex(Dk)
        if bool((info > 0).any()):
            raise torch.linalg.LinAlgError(f"banded system: frame block {k} is not positive definite")
        Ls.append(Lk)
    M = torch.stack(Ms, 1) if Ms else D.new_zeros(D.shape[0], 0, *D.shape[2:])
    return torch.stack(Ls, 1), M


def band_solve(L: Tensor, M: Tensor, R: Tensor) -> Tensor:
    """``A_b^{-1} R_b`` for each band from :func:`band_cholesky`'s factors.

    L (B,N,n,n), M (B,N-1,n,n), R (B,N,n,k) -> (B,N,n,k)."""
    N = L.shape[1]
    y = []
    for k in range(N):
        rk = R[:, k] if not k else R[:, k] - M[:, k - 1] @ y[-1]
        y.append(torch.linalg.solve_triangular(L[:, k], rk, upper=False))
    x = [None] * N
    for k in reversed(range(N)):
        yk = y[k] if k == N - 1 else y[k] - M[:, k].mT @ x[k + 1]
        x[k] = torch.linalg.solve_triangular(L[:, k].mT, yk, upper=True)
    return torch.stack(x, 1)


def solve(A: Banded, b_frames: Tensor, b_global: Tensor) -> tuple[Tensor, Tensor]:
    """``A x = b`` for a positive definite :class:`Banded` ``A``.

    The frames are eliminated band by band (:func:`band_cholesky`, :func:`band_solve` on ``b`` and
    ``C`` together), the globals solved from the Schur complement ``G - sum_b C_b^T A_b^{-1} C_b``
    by a dense Cholesky, the frames back-substituted: ``x_b = A_b^{-1} (b_b - C_b x_g[cols_b])``.

    Args:
        b_frames (B,N,n), b_global (g,).
    Returns:
        ``(x_frames (B,N,n), x_global (g,))``.
    Raises:
        torch.linalg.LinAlgError when ``A`` is not positive definite.
    """
    g = A.G.shape[0]
    L, M = band_cholesky(A.D, A.E)
    Y = band_solve(L, M, torch.cat([b_frames[..., None], A.C], -1))  # (B,N,n,1+q)
    xb, Xc = Y[..., 0], Y[..., 1:]
    if g == 0:
        return xb, b_global.new_zeros(0)
    S = A.G - _scatter_global(torch.einsum("bkni,bknj->bij", A.C, Xc), A.cols, g)
    rg = b_global - _scatter_global(torch.einsum("bkni,bkn->bi", A.C, xb), A.cols, g)
    Ls, info = torch.linalg.cholesky_ex(0.5 * (S + S.mT))
    if int(info) > 0:
        raise torch.linalg.LinAlgError("banded system: the Schur complement of the globals is not positive definite")
    xg = torch.cholesky_solve(rg[:, None], Ls)[:, 0]
    x = xb - (Xc @ xg[A.cols][:, None, :, None])[..., 0]
    return x, xg
