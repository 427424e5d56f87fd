"""The model layer's mathematics on the built-in robots and example-robot-data arms."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import BUILTIN, EXAMPLE_ARMS, PARAMS, get_robot, random_state

ROBOTS = BUILTIN + EXAMPLE_ARMS
N_STATES = 50


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.linalg.norm(a - b) / max(np.linalg.norm(b), 1e-12))


@pytest.mark.parametrize("params", PARAMS)
@pytest.mark.parametrize("name", ROBOTS)
def test_regressor_identity(name: str, params: str, rng: np.random.Generator) -> None:
    """Y(q, v, vr, ar) θ + known = M ar + C(q, v) vr + g, to 1e-9 relative."""
    robot = get_robot(name, params)
    worst = 0.0
    for _ in range(N_STATES):
        q, v, vr, ar = random_state(robot, rng)
        rhs = robot.mass_matrix(q) @ ar + robot.coriolis_matrix(q, v) @ vr + robot.gravity(q)
        lhs = robot.regressor(q, v, vr, ar) @ robot.theta + robot.known_torque(q, v, vr, ar)
        worst = max(worst, _rel(lhs, rhs))
    assert worst < 1e-9, f"{name}/{params}: identity error {worst:.2e}"
    if params in ("full", "masses", "base"):
        assert not robot.parameterization.has_known_part


@pytest.mark.parametrize("name", ROBOTS)
def test_mdot_minus_2c_is_skew(name: str, rng: np.random.Generator) -> None:
    """Ṁ − 2C(q, q̇) is skew-symmetric, with Ṁ by central differences along q + t q̇."""
    robot = get_robot(name)
    h = 1e-6
    for _ in range(N_STATES):
        q = robot.random_configuration(rng)
        v = rng.standard_normal(robot.nv)
        mdot = (robot.mass_matrix(q + h * v) - robot.mass_matrix(q - h * v)) / (2 * h)
        n = mdot - 2 * robot.coriolis_matrix(q, v)
        scale = max(np.abs(mdot).max(), np.abs(robot.coriolis_matrix(q, v)).max(), 1e-9)
        assert np.abs(n + n.T).max() / scale < 1e-6


@pytest.mark.parametrize("name", ROBOTS)
def test_base_regressor_reproduces_full_torque(name: str, rng: np.random.Generator) -> None:
    full, base = get_robot(name, "full"), get_robot(name, "base")
    assert base.parameterization.size < full.parameterization.size
    for _ in range(N_STATES):
        q, v, vr, ar = random_state(full, rng)
        tau_full = full.full_regressor(q, v, vr, ar) @ full.pi
        assert _rel(base.regressor(q, v, vr, ar) @ base.theta, tau_full) < 1e-9


def test_base_is_deterministic_and_seeded() -> None:
    import ofsmc

    a = ofsmc.load_robot("ur5", params="base", base_seed=3)
    b = ofsmc.load_robot("ur5", params="base", base_seed=3)
    np.testing.assert_array_equal(a.parameterization.P, b.parameterization.P)
    np.testing.assert_array_equal(a.theta, b.theta)


@pytest.mark.parametrize("name", ("panda", "ur5", "three_link_planar_vertical"))
def test_slotine_li_torque_and_forward_dynamics(name: str, rng: np.random.Generator) -> None:
    """The 2-call rnea form equals M ar + C vr + g; aba inverts rnea."""
    robot = get_robot(name)
    for _ in range(10):
        q, v, vr, ar = random_state(robot, rng)
        rhs = robot.mass_matrix(q) @ ar + robot.coriolis_matrix(q, v) @ vr + robot.gravity(q)
        assert _rel(robot.slotine_li_torque(q, v, vr, ar), rhs) < 1e-10
        tau = robot.inverse_dynamics(q, v, ar)
        np.testing.assert_allclose(robot.forward_dynamics(q, v, tau), ar, atol=1e-8)


def test_with_theta_changes_the_plant(rng: np.random.Generator) -> None:
    robot = get_robot("three_link_planar_vertical", "masses")
    heavier = robot.with_theta(2 * robot.theta)
    q = robot.random_configuration(rng)
    np.testing.assert_allclose(heavier.mass_matrix(q), 2 * robot.mass_matrix(q), rtol=1e-12)
    np.testing.assert_allclose(heavier.gravity(q), 2 * robot.gravity(q), rtol=1e-12)
    np.testing.assert_allclose(heavier.theta, 2 * robot.theta)
    assert heavier.parameterization is robot.parameterization


def test_with_theta_base_keeps_meaning(rng: np.random.Generator) -> None:
    """On the base parameterization, the regressor of the truth times θ' equals its torque."""
    robot = get_robot("ur5", "base")
    theta = robot.theta * (1 + 0.05 * rng.standard_normal(robot.theta.size))
    other = robot.with_theta(theta, check=False)
    q, v, vr, ar = random_state(robot, rng)
    assert _rel(robot.regressor(q, v, vr, ar) @ theta, other.slotine_li_torque(q, v, vr, ar)) < 1e-9


def test_panda_is_the_seven_joint_arm() -> None:
    panda = get_robot("panda")
    assert panda.nv == 7
    assert panda.joint_names == tuple(f"panda_joint{i}" for i in range(1, 8))
    assert panda.locked == {"panda_finger_joint1": 0.001, "panda_finger_joint2": 0.001}
    assert panda.theta.size == 70


def test_kinova_continuous_joints_use_angles(rng: np.random.Generator) -> None:
    kinova = get_robot("kinova")
    assert (kinova.nq, kinova.nv) == (9, 6)
    q = rng.uniform(-3, 3, kinova.nv)
    np.testing.assert_allclose(kinova.angles(kinova.configuration(q)), q, atol=1e-12)
    assert np.isinf(kinova.position_lower[0]) and np.isinf(kinova.position_upper[0])


@pytest.mark.parametrize("name", ROBOTS)
def test_limits_are_read(name: str) -> None:
    robot = get_robot(name)
    for arr in (robot.position_lower, robot.position_upper, robot.velocity_limit,
                robot.effort_limit):
        assert arr.shape == (robot.nv,)
    assert np.all(robot.position_lower < robot.position_upper)
    assert np.all(robot.effort_limit > 0) and np.all(robot.velocity_limit > 0)


def test_two_link_limits() -> None:
    robot = get_robot("two_link_planar", "masses")
    np.testing.assert_array_equal(robot.effort_limit, [300.0, 300.0])
    np.testing.assert_allclose(robot.theta, [10.0, 10.0])
    np.testing.assert_allclose(robot.gravity(np.array([0.3, -1.1])), 0.0, atol=1e-12)


def test_three_link_feels_gravity() -> None:
    robot = get_robot("three_link_planar_vertical")
    assert np.linalg.norm(robot.gravity(np.zeros(3))) > 10.0
