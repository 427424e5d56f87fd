"""The log-det regularized consistent solution: its derivatives, convexity, limits, that every
body stays physical, the weight's choice, and identify() with a wrong prior."""

from __future__ import annotations

import numpy as np
import pytest

import ofsmc
from ofsmc.ident import consistent as C
from ofsmc.ident.consistent import choose_weight, divergences, solve_regularized
from ofsmc.robot.pseudo_inertia import log_det_divergence, pseudo_inertia


@pytest.fixture(scope="module")
def arm():
    robot = ofsmc.load_robot("three_link_planar_vertical", params="full")
    return robot, robot.pi.size // 10


def _J(p):
    J = np.empty((4, 4))
    pseudo_inertia(np.ascontiguousarray(p), J)
    return J


def test_the_divergence_is_the_pseudo_inertias_and_its_derivatives_are_exact(arm):
    robot, nb = arm
    rng = np.random.default_rng(0)
    prior = robot.pi.copy()
    x = prior * (1 + 0.2 * rng.standard_normal(prior.size))
    for b in range(nb):  # keep x physical: mix towards the prior where needed
        while np.linalg.eigvalsh(_J(x[10 * b:10 * b + 10]))[0] <= 0:
            x[10 * b:10 * b + 10] = 0.5 * (x[10 * b:10 * b + 10] + prior[10 * b:10 * b + 10])
    d = divergences(x, prior, nb)
    for b in range(nb):
        s = slice(10 * b, 10 * b + 10)
        assert d[b] == pytest.approx(log_det_divergence(_J(x[s]), _J(prior[s])), rel=1e-10)
    inv0 = np.linalg.inv(C._J(prior, nb))
    _, g, H = C._regularizer(x, prior, nb, inv0, np.ones(0))
    h = 1e-6
    for k in range(x.size):
        e = np.zeros(x.size)
        e[k] = h * max(1.0, abs(x[k]))
        vp, gp, _ = C._regularizer(x + e, prior, nb, inv0, np.ones(0))
        vm, gm, _ = C._regularizer(x - e, prior, nb, inv0, np.ones(0))
        assert (vp - vm) / (2 * e[k]) == pytest.approx(g[k], rel=1e-5, abs=1e-6)
        np.testing.assert_allclose((gp - gm) / (2 * e[k]), H[:, k], rtol=1e-4, atol=1e-4)
    assert np.all(np.linalg.eigvalsh(H) > 0)  # strictly convex in π


def _data(robot, target, rank):
    """A data term ½‖A(x − target)‖² that sees only ``rank`` directions."""
    rng = np.random.default_rng(1)
    A = rng.standard_normal((rank, target.size)) * np.abs(target).max()
    H = A.T @ A
    return H, H @ target, float(target @ H @ target)


def test_a_large_weight_gives_the_prior_and_a_full_rank_fit_its_target(arm):
    robot, nb = arm
    prior = robot.pi * 1.3
    H, b, c = _data(robot, robot.pi, robot.pi.size)
    near_prior = solve_regularized(H, b, c, prior, nb, 1e12)
    np.testing.assert_allclose(near_prior.x, prior, rtol=1e-6, atol=1e-9)
    near_data = solve_regularized(H, b, c, prior, nb, 1e-10)
    # (to 1e-5: the planar links are thin rods, their J nearly singular, and even a weight of
    # 1e-10 keeps the barrier's push off the boundary)
    np.testing.assert_allclose(near_data.x, robot.pi, rtol=1e-4, atol=1e-5 * np.abs(robot.pi).max())


def test_one_minimum_from_any_start_and_every_body_physical(arm):
    """A target that is not physical (the first body's mass negative in the seen
    directions): the solution stays inside the cone, and two starts reach the same minimum
    (convexity)."""
    robot, nb = arm
    target = robot.pi.copy()
    target[:10] *= -0.2
    H, b, c = _data(robot, target, 12)
    a = solve_regularized(H, b, c, robot.pi, nb, 0.1)
    b2 = solve_regularized(H, b, c, robot.pi, nb, 0.1, start=a.x * 0.5 + robot.pi * 0.5)
    assert a.converged and b2.converged
    np.testing.assert_allclose(a.x, b2.x, rtol=1e-5, atol=1e-6 * np.abs(robot.pi).max())
    for k in range(nb):
        assert np.linalg.eigvalsh(_J(a.x[10 * k:10 * k + 10]))[0] > 0
    assert np.linalg.eigvalsh(_J(target[:10]))[0] < 0


def test_unseen_directions_take_the_point_nearest_the_prior(arm):
    """With no data at all, any weight gives the prior itself."""
    robot, nb = arm
    prior = robot.pi * 0.7
    n = prior.size
    sol = solve_regularized(np.zeros((n, n)), np.zeros(n), 0.0, prior, nb, 1e-6)
    np.testing.assert_allclose(sol.x, prior, rtol=1e-9, atol=1e-12)


def test_the_weight_is_the_largest_the_held_out_data_cannot_tell_from_the_best(arm):
    robot, nb = arm
    H, b, c = _data(robot, robot.pi, robot.pi.size)
    rng = np.random.default_rng(2)
    noise = rng.standard_normal(400)
    flat = lambda x: 1.0 + 0.01 * noise ** 2  # noqa: E731 — held-out data that see nothing
    sol, tried = choose_weight(H, b, c, robot.pi * 1.3, nb, flat)
    assert sol.weight == max(C.WEIGHT_GRID) and len(tried) == len(C.WEIGHT_GRID)
    truth = robot.pi

    def sharp(x):  # held-out data that see every direction
        return np.full(400, float(np.sum((x - truth) ** 2)) / float(np.sum(truth ** 2)))

    sol, _ = choose_weight(H, b, c, robot.pi * 1.3, nb, sharp)
    assert sol.weight < 1e-3


def test_a_prior_that_is_not_physical_is_refused(arm):
    from ofsmc.errors import IdentificationError

    robot, nb = arm
    bad = robot.pi.copy()
    bad[0] = -1.0
    n = bad.size
    with pytest.raises(IdentificationError, match="not physical"):
        solve_regularized(np.zeros((n, n)), np.zeros(n), 0.0, bad, nb, 1.0)
