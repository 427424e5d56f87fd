r"""Small dense linear algebra, compiled (numba), for the 4×4 to 7×7 matrices of one sample:
the Cholesky factor, products, the congruence :math:`A X A^T`, and the exponential of a
symmetric matrix. Leaf module: it imports only NumPy and numba, so every layer may use it
(the compiled tree, the pseudo-inertias, the adaptation laws)."""

from __future__ import annotations

import math

from numba import njit

__all__ = ["cholesky_into", "congruence_into", "expm_sym_into", "matmul_into"]


@njit(cache=True)
def cholesky_into(M, L):
    """Lower-triangular ``L`` with ``L Lᵀ = M`` (NaN where M is not positive definite)."""
    n = M.shape[0]
    for i in range(n):
        for j in range(n):
            L[i, j] = 0.0
    for i in range(n):
        for j in range(i + 1):
            acc = M[i, j]
            for k in range(j):
                acc -= L[i, k] * L[j, k]
            if i == j:
                L[i, i] = math.sqrt(acc) if acc > 0.0 else math.nan
            else:
                L[i, j] = acc / L[j, j]


@njit(cache=True)
def matmul_into(X, Y, out):
    """``out = X Y`` (square)."""
    n = X.shape[0]
    for i in range(n):
        for j in range(n):
            acc = 0.0
            for k in range(n):
                acc += X[i, k] * Y[k, j]
            out[i, j] = acc


@njit(cache=True)
def congruence_into(L, X, tmp, out, inner):
    """``out = Lᵀ X L`` when ``inner``, else ``L X Lᵀ`` (``tmp`` a workspace of X's shape)."""
    n = L.shape[0]
    for i in range(n):
        for m in range(n):
            acc = 0.0
            for k in range(n):
                acc += (L[k, i] if inner else L[i, k]) * X[k, m]
            tmp[i, m] = acc
    for i in range(n):
        for j in range(n):
            acc = 0.0
            for m in range(n):
                acc += tmp[i, m] * (L[m, j] if inner else L[j, m])
            out[i, j] = acc


@njit(cache=True)
def expm_sym_into(A, E, term, tmp):
    """``E = exp(A)`` of a small symmetric A: scaling and squaring around an even-degree
    Taylor polynomial. An even Taylor polynomial of ``e^x`` is > 0 for every real x, so no
    rounding of the series makes an eigenvalue negative: E is positive definite in floating
    point wherever its condition number ``e^(λmax − λmin)`` stays well below 1/ε (entries of
    ±3 are tested; the log-det adaptation, :func:`ofsmc.control.adaptation.mirror_update`,
    takes steps ‖A‖ ≤ 0.01)."""
    n = A.shape[0]
    norm = 0.0
    for i in range(n):
        for j in range(n):
            norm += A[i, j] * A[i, j]
    norm = math.sqrt(norm)
    squarings = 0
    while norm > 0.125:  # then 12 terms at most reach 1e-19
        norm *= 0.5
        squarings += 1
    scale = 0.5 ** squarings
    for i in range(n):
        for j in range(n):
            E[i, j] = 1.0 if i == j else 0.0
            term[i, j] = E[i, j]
    k = 1
    while True:  # terms until they no longer count, ending on an even degree
        matmul_into(term, A, tmp)
        big = 0.0
        for i in range(n):
            for j in range(n):
                x = tmp[i, j] * (scale / k)
                term[i, j] = x
                E[i, j] += x
                big = max(big, abs(x))
        if k % 2 == 0 and (big < 1e-18 or k >= 16):
            break
        k += 1
    for _ in range(squarings):
        matmul_into(E, E, tmp)
        for i in range(n):
            for j in range(n):
                E[i, j] = tmp[i, j]
