"""The calibrated σ (the HAC sandwich) and the Durbin–Wu–Hausman test, on regressions whose
answer is known in closed form."""

from __future__ import annotations

import math

import numpy as np

from ofsmc.ident.uncertainty import andrews_bandwidth, hac_covariance, hausman_test, scores


def _ar1(rng, n, rho, size=1):
    e = np.empty((n, size))
    e[0] = rng.standard_normal(size) / math.sqrt(1 - rho * rho)
    for k in range(1, n):
        e[k] = rho * e[k - 1] + rng.standard_normal(size)
    return e


def _ls_and_hac(A, y, nv=1, floor=0.0):
    x = np.linalg.lstsq(A, y, rcond=None)[0]
    w2 = np.ones(y.size)
    g = scores(A, w2, y - A @ x, nv)
    cov, L = hac_covariance(A.T @ A, [g], floor)
    e = y - A @ x
    classical = math.sqrt(float(e @ e) / (y.size - A.shape[1])) * np.sqrt(
        np.diag(np.linalg.inv(A.T @ A)))
    return x, np.sqrt(np.diag(cov)), classical, L


def test_the_mean_of_an_ar1_series_gets_its_long_run_variance():
    """For y = θ + e with AR(1) e, Var(θ̂) → σ²(1+ρ)/((1−ρ) n): the HAC σ is
    sqrt((1+ρ)/(1−ρ)) = 3 times the classical one at ρ = 0.8 (Bartlett's bias a few %),
    and σ of 400 replicates' estimates agrees with it."""
    rng = np.random.default_rng(0)
    n, rho = 4000, 0.8
    est, hac, cls = [], [], []
    for _ in range(400):
        y = 2.0 + _ar1(rng, n, rho)[:, 0]
        x, s, c, _ = _ls_and_hac(np.ones((n, 1)), y)
        est.append(x[0])
        hac.append(s[0])
        cls.append(c[0])
    ratio = np.median(hac) / np.median(cls)
    assert 0.85 * 3.0 < ratio < 1.05 * 3.0
    empirical = np.std(est)
    assert abs(np.median(hac) / empirical - 1) < 0.15
    assert np.median(cls) / empirical < 0.4  # the classical σ: 3× too small


def test_with_independent_residuals_the_sandwich_is_the_classical_sigma():
    rng = np.random.default_rng(1)
    A = rng.standard_normal((3000, 3))
    y = A @ np.array([1.0, -2.0, 0.5]) + rng.standard_normal(3000)
    _, s, c, L = _ls_and_hac(A, y)
    np.testing.assert_allclose(s, c, rtol=0.15)
    assert L <= 5  # Andrews's rule sees no correlation


def test_coverage_of_the_sandwich_on_correlated_rows_and_joints():
    """Two 'joints' per sample, correlated in time and with each other: 95 % intervals of the
    sandwich cover the truth in about 95 % of 300 replicates; the classical ones far less."""
    rng = np.random.default_rng(2)
    n, p = 1500, 3
    theta = np.array([1.0, 0.3, -0.7])
    hit_hac = hit_cls = 0
    reps = 300
    for _ in range(reps):
        A = np.repeat(_ar1(rng, n, 0.7, p), 2, axis=0) * np.tile([[1.0], [0.5]], (n, 1))
        e = _ar1(rng, n, 0.7, 1)[:, 0]
        noise = np.column_stack([e, 0.5 * e + 0.3 * rng.standard_normal(n)]).ravel()
        y = A @ theta + noise
        x, s, c, _ = _ls_and_hac(A, y, nv=2)
        hit_hac += np.sum(np.abs(x - theta) <= 1.96 * s)
        hit_cls += np.sum(np.abs(x - theta) <= 1.96 * c)
    assert 0.90 < hit_hac / (reps * p) < 0.98
    assert hit_cls / (reps * p) < 0.85


def test_the_bandwidth_grows_with_the_correlation():
    rng = np.random.default_rng(3)
    bw = [andrews_bandwidth(_ar1(rng, 5000, rho, 2)) for rho in (0.0, 0.5, 0.9)]
    assert bw[0] < bw[1] < bw[2]


def test_a_floor_and_the_block_bound_the_bandwidth():
    rng = np.random.default_rng(4)
    g = rng.standard_normal((100, 2))
    _, L = hac_covariance(np.eye(2), [g], floor=7.0)
    assert L == 7
    _, L = hac_covariance(np.eye(2), [g[:20], g[20:]], floor=50.0)
    assert L == 5  # a quarter of the shortest block


def _iv_problem(rng, n, endogenous: bool):
    """y = θ x* + e observed through x = x* + u; u correlated with e when endogenous (errors
    in variables); the instrument z = x* + independent noise."""
    xs = rng.standard_normal(n)
    u = 0.5 * rng.standard_normal(n)
    e = rng.standard_normal(n) + (1.5 * u if endogenous else 0.0)
    x = xs + (u if endogenous else 0.0)
    z = xs + 0.5 * rng.standard_normal(n)
    y = 2.0 * xs + e
    A, Z = x[:, None], z[:, None]
    x_ls = np.linalg.lstsq(A, y, rcond=None)[0]
    cov_ls, _ = hac_covariance(A.T @ A, [scores(A, np.ones(n), y - A @ x_ls, 1)], 0.0)
    B = Z.T @ A
    x_iv = np.linalg.solve(B, Z.T @ y)
    cov_iv, _ = hac_covariance(B, [scores(Z, np.ones(n), y - A @ x_iv, 1)], 0.0)
    return x_ls, cov_ls, x_iv, cov_iv


def test_hausman_rejects_least_squares_where_it_is_biased_and_not_elsewhere():
    rng = np.random.default_rng(5)
    rejected_exo = sum(hausman_test(*_swap(_iv_problem(rng, 2000, False))).biased
                       for _ in range(200))
    rejected_endo = sum(hausman_test(*_swap(_iv_problem(rng, 2000, True))).biased
                        for _ in range(50))
    assert rejected_exo / 200 < 0.12  # its level is 5 %
    assert rejected_endo == 50
    test = hausman_test(*_swap(_iv_problem(rng, 2000, True)))
    assert "least squares is biased here" in test.verdict and test.dof == 1


def _swap(problem):
    x_ls, cov_ls, x_iv, cov_iv = problem
    return x_iv, cov_iv, x_ls, cov_ls


def test_iv_is_consistent_where_least_squares_is_not():
    rng = np.random.default_rng(6)
    x_ls, _, x_iv, cov_iv = _iv_problem(rng, 20000, True)
    assert abs(x_ls[0] - 2.0) > 0.1  # attenuated and pulled by the correlation
    assert abs(x_iv[0] - 2.0) < 4 * math.sqrt(cov_iv[0, 0])


def test_hausman_where_iv_comes_out_the_more_certain_uses_its_conservative_form():
    """A sample where Cov_IV < Cov_LS in every direction (no positive difference to test): the
    conservative form dᵀCov_IV⁻¹d tests instead — a difference of many σ is still found — and
    a test without any direction says it is inconclusive, never "not biased"."""
    cov_ls = np.eye(3)
    cov_iv = 0.25 * np.eye(3)
    test = hausman_test(np.array([3.0, 0.0, 0.0]), cov_iv, np.zeros(3), cov_ls)
    assert test.conservative and test.dof == 3 and test.biased
    assert "conservative form" in test.verdict
    none = hausman_test(np.zeros(3), np.zeros((3, 3)), np.zeros(3), np.zeros((3, 3)))
    assert none.dof == 0 and not none.biased and "inconclusive" in none.verdict
