"""The momentum form of the dynamics and the filtered torque model (composite adaptation's
prediction): against the closed forms, finite differences of the momentum, and a simulated
run."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from conftest import rk4_held

import ofsmc
from ofsmc.errors import ConfigError
from ofsmc.robot.momentum import PredictionFilter, bias_regressor, momentum_regressor


def _states(robot, n=5, seed=0):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        yield robot.random_configuration(rng), rng.standard_normal(robot.nv)


@pytest.mark.parametrize(("name", "params"), [("two_link_planar", "masses"),
                                              ("three_link_planar_vertical", "full"),
                                              ("panda", "base"), ("ur5", "full")])
def test_the_momentum_and_bias_regressors_give_m_qdot_and_minus_ct_qdot_plus_g(name, params):
    robot = ofsmc.load_robot(name, params=params)
    for q, v in _states(robot):
        p = robot.mass_matrix(q) @ v
        h = -robot.coriolis_matrix(q, v).T @ v + robot.gravity(q)
        scale = 1.0 + np.abs(p).max() + np.abs(h).max()
        np.testing.assert_allclose(momentum_regressor(robot, q, v) @ robot.theta, p,
                                   atol=1e-10 * scale)
        np.testing.assert_allclose(bias_regressor(robot, q, v) @ robot.theta, h,
                                   atol=1e-9 * scale)


def test_the_two_links_regressors_in_closed_form():
    """The paper's two-link (eq. 25, horizontal, θ = (m1 l², m2 l²)): p = M q̇ gives
    Y_p = [[q̇1, (2 + 2c2) q̇1 + (1 + c2) q̇2], [0, (1 + c2) q̇1 + q̇2]], and the Christoffel C
    gives −Cᵀq̇ = θ2 s2 (0, q̇1 (q̇1 + q̇2)): Y_h = [[0, 0], [0, s2 q̇1 (q̇1 + q̇2)]] — by the
    compiled tree and by Pinocchio."""
    from ofsmc.robot.momentum import regressors

    robot = ofsmc.load_robot("two_link_planar", params="masses")
    tree = robot.compiled_tree()
    for q, v in _states(robot, 5, seed=7):
        c2, s2 = np.cos(q[1]), np.sin(q[1])
        yp = np.array([[v[0], (2 + 2 * c2) * v[0] + (1 + c2) * v[1]],
                       [0.0, (1 + c2) * v[0] + v[1]]])
        yh = np.array([[0.0, 0.0], [0.0, s2 * v[0] * (v[0] + v[1])]])
        for mine in (regressors(robot, q, v, tree), regressors(robot, q, v)):
            np.testing.assert_allclose(mine[0], yp, atol=1e-12)
            np.testing.assert_allclose(mine[1], yh, atol=1e-10)


def test_ct_qdot_is_the_gradient_of_the_kinetic_energy():
    """(Cᵀq̇)_i = ½ q̇ᵀ (∂M/∂q_i) q̇ (the Christoffel symbols' first and third terms cancel):
    the bias regressor against central differences of M."""
    robot = ofsmc.load_robot("ur5", params="full")
    for q, v in _states(robot, 3, seed=1):
        grad = np.empty(robot.nv)
        for i in range(robot.nv):
            e = np.zeros(robot.nv)
            e[i] = 1e-6
            dM = (robot.mass_matrix(q + e) - robot.mass_matrix(q - e)) / 2e-6
            grad[i] = 0.5 * v @ dM @ v
        ct_v = -(bias_regressor(robot, q, v) @ robot.theta - robot.gravity(q))
        np.testing.assert_allclose(ct_v, grad, rtol=1e-6, atol=1e-8)


def test_the_momentum_changes_by_the_torque_and_the_bias():
    """ṗ = τ + Cᵀq̇ − g along a motion: the derivative of M(q(t)) q̇(t) by central differences
    of the exact forward dynamics."""
    robot = ofsmc.load_robot("panda", params="full")
    rng = np.random.default_rng(2)
    q0, v0 = robot.random_configuration(rng), rng.standard_normal(robot.nv)
    tau = rng.standard_normal(robot.nv) * 5.0

    def state(t):  # a second-order Taylor step of the exact dynamics (t tiny)
        a = robot.forward_dynamics(q0, v0, tau)
        return q0 + v0 * t + 0.5 * a * t * t, v0 + a * t

    h = 1e-6
    p = [robot.mass_matrix(q) @ v for q, v in (state(h), state(-h))]
    p_dot = (p[0] - p[1]) / (2 * h)
    expected = tau - bias_regressor(robot, q0, v0) @ robot.theta
    np.testing.assert_allclose(p_dot, expected, rtol=1e-5, atol=1e-6)


def test_armature_is_momentum_and_friction_is_bias():
    robot = ofsmc.load_robot("ur5", params="full", friction=True, armature=True)
    par = robot.parameterization
    theta = robot.theta.copy()
    n = robot.nv
    ia, fv, fc = 0.1 * np.arange(1, n + 1), np.full(n, 0.5), np.full(n, 0.2)
    theta[par.inertial_size:] = np.concatenate([fv, fc, ia])
    assert np.all(robot.model.armature == 0)  # the URDF's: M below has none
    for q, v in _states(robot, 2, seed=3):
        M = robot.mass_matrix(q)
        np.testing.assert_allclose(momentum_regressor(robot, q, v) @ theta, M @ v + ia * v,
                                   rtol=1e-10, atol=1e-10)
        h = (-robot.coriolis_matrix(q, v).T @ v + robot.gravity(q) + fv * v
             + fc * np.tanh(v / 0.01))
        np.testing.assert_allclose(bias_regressor(robot, q, v) @ theta, h, rtol=1e-9,
                                   atol=1e-9)


def _run(robot, dt, seconds=1.0, substeps=20):
    """A held-torque run integrated finely (RK4 substeps): (q, q̇, τ) at the samples."""
    q, v = robot.posture(), np.zeros(robot.nv)
    out = []
    for k in range(round(seconds / dt)):
        tau = robot.gravity(q) + 3.0 * np.sin(2 * np.pi * (k * dt) * np.array(
            [0.7, 1.1, 1.3, 0.9, 1.7, 0.5, 2.1][: robot.nv]))
        out.append((q.copy(), v.copy(), tau))
        q, v = rk4_held(robot, q, v, tau, dt, substeps)
    return out


def test_the_filtered_model_predicts_the_filtered_torque_without_acceleration():
    """Along a held-torque run, the true θ predicts τ_f to O(dt²) (τ is held exactly, p and h
    are linear between samples in the filter's hold): the error quarters with the period."""
    robot = ofsmc.load_robot("two_link_planar", params="masses")
    errors = []
    for dt in (2e-3, 1e-3):
        filt = PredictionFilter(robot, bandwidth=10.0, dt=dt)
        worst, size = 0.0, 0.0
        for k, (q, v, tau) in enumerate(_run(robot, dt)):
            w_f, tau_f = filt.update(q, v, tau)
            if k * dt > 0.2:
                worst = max(worst, float(np.abs(filt.prediction_error(robot.theta, w_f,
                                                                      tau_f)).max()))
                size = max(size, float(np.abs(tau_f).max()))
        errors.append(worst / size)
    assert errors[1] < 1e-6
    assert 0.15 < errors[1] / errors[0] < 0.35  # second order in dt
    # a wrong θ predicts worse, by far
    filt = PredictionFilter(robot, bandwidth=10.0, dt=1e-3)
    eps = [filt.prediction_error(0.5 * robot.theta, *filt.update(q, v, tau))
           for q, v, tau in _run(robot, 1e-3, 0.5)]
    assert np.abs(eps[-1]).max() > 10 * errors[1] * size


def test_the_filter_refuses_a_bandwidth_or_period_that_is_no_number():
    robot = ofsmc.load_robot("two_link_planar")
    for bw, dt in ((0.0, 1e-3), (float("nan"), 1e-3), (10.0, -1.0), ("10", 1e-3)):
        with pytest.raises(ConfigError, match="expected > 0"):
            PredictionFilter(robot, bw, dt)


def test_pinocchio_reference_agrees_with_the_rnea_derivatives():
    """Ṁq̇ = (C + Cᵀ)q̇ from Pinocchio's RNEA derivatives (∂τ/∂q along q̇ at v = 0, a = q̇ —
    minus gravity's): so Y_h θ = C q̇ + g − Ṁ q̇ by a second route."""
    robot = ofsmc.load_robot("panda", params="full")
    model, data = robot.model, robot.model.createData()
    for q, v in _states(robot, 2, seed=5):
        qp = robot.configuration(q)
        dtau_dq, _, _ = pin.computeRNEADerivatives(model, data, qp, np.zeros(robot.nv), v)
        dg_dq = pin.computeGeneralizedGravityDerivatives(model, data, qp)
        m_dot_v = (dtau_dq - dg_dq) @ v
        C = robot.coriolis_matrix(q, v)
        expected = C @ v + robot.gravity(q) - m_dot_v
        np.testing.assert_allclose(bias_regressor(robot, q, v) @ robot.theta, expected,
                                   rtol=1e-8, atol=1e-8)


@pytest.mark.parametrize("params", ["base", "masses", "full"])
def test_the_compiled_and_pinocchio_paths_agree_with_joint_terms(params):
    from ofsmc.robot.momentum import regressors

    robot = ofsmc.load_robot("ur5", params=params, friction=True, armature=True)
    tree = robot.compiled_tree()
    for q, v in _states(robot, 3, seed=6):
        for mine, ref in zip(regressors(robot, q, v, tree), regressors(robot, q, v),
                             strict=True):
            np.testing.assert_allclose(mine, ref, atol=1e-9 * (1.0 + np.abs(ref).max()))
