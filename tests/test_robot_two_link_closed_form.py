"""The paper's two-link robot (eq. 25) in closed form, with θ = (m1 l², m2 l²)."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import get_robot


@pytest.fixture(scope="module")
def robot():
    return get_robot("two_link_planar", "masses")


def states(rng, n=50):
    for _ in range(n):
        yield rng.uniform(-np.pi, np.pi, 2), rng.standard_normal(2), rng.standard_normal(2), \
            rng.standard_normal(2)


def paper_M(q, th):
    c2 = np.cos(q[1])
    m12 = th[1] + th[1] * c2
    return np.array([[th[0] + 2 * th[1] + 2 * th[1] * c2, m12], [m12, th[1]]])


def paper_C(q, v, th):
    """Eq. (25)'s C: right C q̇, but not the Christoffel factorization."""
    s2 = np.sin(q[1])
    return np.array([[-2 * v[1] * th[1] * s2, -v[1] * th[1] * s2], [v[0] * th[1] * s2, 0.0]])


def christoffel_C(q, v, th):
    s2 = np.sin(q[1])
    return th[1] * s2 * np.array([[-v[1], -(v[0] + v[1])], [v[0], 0.0]])


def hand_regressor(q, v, vr, ar):
    """Slotine–Li regressor of the two-link with the Christoffel C, derived by hand."""
    c2, s2 = np.cos(q[1]), np.sin(q[1])
    return np.array([
        [ar[0],
         (2 + 2 * c2) * ar[0] + (1 + c2) * ar[1] - s2 * (v[1] * vr[0] + (v[0] + v[1]) * vr[1])],
        [0.0, (1 + c2) * ar[0] + ar[1] + s2 * v[0] * vr[0]],
    ])


def test_theta_is_the_paper_theta(robot) -> None:
    np.testing.assert_allclose(robot.theta, [10.0, 10.0], rtol=1e-12)


def test_mass_matrix_equals_eq25(robot, rng) -> None:
    for q, *_ in states(rng):
        np.testing.assert_allclose(robot.mass_matrix(q), paper_M(q, robot.theta), atol=1e-12)


def test_coriolis_vector_equals_eq25(robot, rng) -> None:
    for q, v, *_ in states(rng):
        np.testing.assert_allclose(
            robot.coriolis_matrix(q, v) @ v, paper_C(q, v, robot.theta) @ v, atol=1e-12
        )


def test_coriolis_matrix_is_christoffel(robot, rng) -> None:
    for q, v, *_ in states(rng):
        np.testing.assert_allclose(
            robot.coriolis_matrix(q, v), christoffel_C(q, v, robot.theta), atol=1e-12
        )


def test_regressor_equals_hand_derived(robot, rng) -> None:
    for q, v, vr, ar in states(rng):
        np.testing.assert_allclose(robot.regressor(q, v, vr, ar), hand_regressor(q, v, vr, ar),
                                   atol=1e-12)


def test_paper_C_is_not_skew_but_christoffel_is(robot, rng) -> None:
    """SPEC §6: eq. (25)'s C breaks Ṁ − 2C skew; that is why the regressor uses Christoffel's."""
    th = robot.theta
    broken = 0
    for q, v, *_ in states(rng):
        s2 = np.sin(q[1])
        mdot = np.array([[-2 * th[1] * s2 * v[1], -th[1] * s2 * v[1]], [-th[1] * s2 * v[1], 0.0]])
        n_paper = mdot - 2 * paper_C(q, v, th)
        n_chr = mdot - 2 * christoffel_C(q, v, th)
        np.testing.assert_allclose(n_chr + n_chr.T, 0.0, atol=1e-12)
        # the diagonal of the paper's N is 2 θ2 sin q2 q̇2, not zero
        np.testing.assert_allclose(n_paper[0, 0], 2 * th[1] * s2 * v[1], atol=1e-12)
        broken += np.abs(n_paper + n_paper.T).max() > 1e-6
    assert broken == 50
