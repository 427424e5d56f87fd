"""Small dense linear algebra (:mod:`ofsmc.dense`) against NumPy/SciPy and its one promise:
the exponential of a symmetric matrix is positive definite in floating point, wherever its
condition number e^(λmax − λmin) is representable (the log-det law's steps are ≤ 0.01)."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
from hypothesis import given, settings
from hypothesis import strategies as st

from ofsmc.dense import cholesky_into, congruence_into, expm_sym_into, matmul_into


def _spd(rng, n):
    A = rng.standard_normal((n, n))
    return A @ A.T + n * np.eye(n)


@pytest.mark.parametrize("n", [1, 4, 7])
def test_cholesky_is_numpys_and_nan_off_the_cone(n, rng) -> None:
    M = _spd(rng, n)
    L = np.empty((n, n))
    cholesky_into(M, L)
    np.testing.assert_allclose(L, np.linalg.cholesky(M), rtol=1e-13, atol=1e-14)
    np.testing.assert_allclose(L @ L.T, M, rtol=1e-13)
    bad = M.copy()
    bad[-1, -1] = -1.0
    cholesky_into(bad, L)
    assert np.isnan(L[-1, -1])


def test_products_and_congruences(rng) -> None:
    A, X = rng.standard_normal((2, 4, 4))
    out, tmp = np.empty((4, 4)), np.empty((4, 4))
    matmul_into(A, X, out)
    np.testing.assert_allclose(out, A @ X, rtol=1e-14)
    congruence_into(A, X, tmp, out, True)
    np.testing.assert_allclose(out, A.T @ X @ A, rtol=1e-13)
    congruence_into(A, X, tmp, out, False)
    np.testing.assert_allclose(out, A @ X @ A.T, rtol=1e-13)


@pytest.mark.parametrize("scale", [1e-6, 0.1, 1.0, 10.0])
def test_the_exponential_is_scipys(scale, rng) -> None:
    B = rng.standard_normal((4, 4))
    A = scale * (B + B.T)
    E, t1, t2 = np.empty((4, 4)), np.empty((4, 4)), np.empty((4, 4))
    expm_sym_into(A, E, t1, t2)
    ref = scipy.linalg.expm(A)
    np.testing.assert_allclose(E, ref, rtol=1e-12 * max(1.0, scale ** 2), atol=1e-15)


@settings(max_examples=60, deadline=None, derandomize=True)
@given(st.lists(st.floats(-3.0, 3.0), min_size=10, max_size=10))
def test_the_exponential_of_a_symmetric_matrix_is_positive_definite(x) -> None:
    """Entries within ±3: eigenvalues within ±12, cond(eᴬ) ≤ e²⁴ ≈ 3e10."""
    A = np.zeros((4, 4))
    A[np.triu_indices(4)] = x
    A = A + np.triu(A, 1).T
    E, t1, t2 = np.empty((4, 4)), np.empty((4, 4)), np.empty((4, 4))
    expm_sym_into(A, E, t1, t2)
    L = np.empty((4, 4))
    cholesky_into(0.5 * (E + E.T), L)
    assert np.all(np.isfinite(L)) and np.all(np.diag(L) > 0)
