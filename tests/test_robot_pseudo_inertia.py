"""The compiled 4×4 kernels of :mod:`ofsmc.robot.pseudo_inertia` against LAPACK (NumPy) and
the definitions: Cholesky, the smallest eigenvalue by warm-started Jacobi rotations, the
log-det divergence row by row."""

from __future__ import annotations

import numpy as np
import pytest

from ofsmc.robot import pseudo_inertia as P


def _pi_of(J: np.ndarray) -> np.ndarray:
    p = np.empty(10)
    P.pi_from_pseudo(np.ascontiguousarray(J), p)
    return p


def _random_symmetric(rng, n: int, shift: float) -> np.ndarray:
    A = rng.standard_normal((n, 4, 4))
    return A @ A.transpose(0, 2, 1) + shift * np.eye(4)


def test_cholesky4_is_lapacks_and_refuses_what_is_not_positive_definite() -> None:
    rng = np.random.default_rng(1)
    L = np.empty((4, 4))
    for A in _random_symmetric(rng, 50, 1e-3):
        assert P.cholesky4(A, L)
        np.testing.assert_allclose(L, np.linalg.cholesky(A), rtol=1e-12, atol=1e-14)
        assert np.all(np.triu(L, 1) == 0.0)
    indefinite = np.diag([1.0, 2.0, -1e-9, 3.0])
    assert not P.cholesky4(indefinite, L)
    assert not P.cholesky4(np.full((4, 4), np.nan), L)


@pytest.mark.parametrize("kind", ["definite", "indefinite", "singular", "repeated"])
def test_min_eigenvalues_are_lapacks_along_a_drifting_log(kind: str) -> None:
    """A log of 7 bodies whose pseudo-inertias drift sample by sample (the warm start's case),
    positive definite or not, a point mass (singular J, the paper's bodies) and a sphere
    (repeated eigenvalues): every sample's smallest eigenvalue within 1e-14 ‖J‖ of eigvalsh."""
    rng = np.random.default_rng(2)
    nb, n = 7, 400
    base = _random_symmetric(rng, nb, 0.01)
    if kind == "indefinite":
        base -= 2.0 * np.eye(4)
    elif kind == "singular":  # point masses m at c: J = m [c; 1][c; 1]ᵀ, rank 1
        c = rng.standard_normal((nb, 3))
        x = np.concatenate([c, np.ones((nb, 1))], axis=1)
        base = rng.uniform(0.5, 2.0, (nb, 1, 1)) * x[:, :, None] * x[:, None, :]
    elif kind == "repeated":
        base = np.tile(np.diag([0.1, 0.1, 0.1, 1.0]), (nb, 1, 1))
    step = 0.0 if kind in ("singular", "repeated") else 1e-4
    drift = np.cumsum(rng.standard_normal((n, nb, 4, 4)) * step, axis=0)
    Js = base[None] + drift + drift.transpose(0, 1, 3, 2)
    PI = np.array([[_pi_of(J) for J in row] for row in Js])
    out = np.empty((n, nb))
    P.min_eigenvalues(PI, out)
    ref = np.linalg.eigvalsh(Js)[..., 0]
    scale = np.linalg.norm(Js, axis=(2, 3))
    assert np.all(np.abs(out - ref) <= 1e-14 * scale + 1e-300)
    if kind == "indefinite":
        assert np.any(out < 0) and np.all(np.sign(out) == np.sign(ref))


def test_jacobi_from_any_orthonormal_start_and_its_basis_stays_orthonormal() -> None:
    rng = np.random.default_rng(3)
    A, T = np.empty((4, 4)), np.empty((4, 4))
    Q = np.linalg.qr(rng.standard_normal((4, 4)))[0]
    for J in _random_symmetric(rng, 30, 0.0):
        low = P.min_eigenvalue_jacobi(J, Q, A, T)
        assert abs(low - np.linalg.eigvalsh(J)[0]) <= 1e-14 * np.linalg.norm(J)
        np.testing.assert_allclose(Q.T @ Q, np.eye(4), atol=1e-13)
        np.testing.assert_allclose(Q.T @ J @ Q, A, atol=1e-12 * np.linalg.norm(J))


def test_log_det_divergence_rows_are_the_definition() -> None:
    """d(J‖Ĵ) = log det Ĵ − log det J + tr(Ĵ⁻¹J) − 4 by NumPy; zero at Ĵ = J, inf where Ĵ is not
    positive definite, NaN when the truth is not."""
    rng = np.random.default_rng(4)
    J = _random_symmetric(rng, 1, 0.1)[0]
    Jh = _random_symmetric(rng, 20, 0.05)
    Jh[5] = J
    Jh[7] = J - 3.0 * np.eye(4) * np.linalg.eigvalsh(J)[-1]
    rows = np.array([_pi_of(x) for x in Jh])
    out = np.empty(20)
    P.divergence_rows(_pi_of(J), rows, out)
    for k, x in enumerate(Jh):
        if k == 7:
            assert out[k] == np.inf
            continue
        ref = (np.linalg.slogdet(x)[1] - np.linalg.slogdet(J)[1]
               + np.trace(np.linalg.solve(x, J)) - 4.0)
        assert out[k] == pytest.approx(ref, rel=1e-10, abs=1e-12)
        assert out[k] == pytest.approx(P.log_det_divergence(J, x), rel=1e-13, abs=1e-15)
    assert abs(out[5]) <= 1e-12 and np.all(out[np.arange(20) != 7] >= -1e-12)
    P.divergence_rows(_pi_of(-J), rows[:3], out[:3])
    assert np.all(np.isnan(out[:3]))
