"""Controllers: projection, Lyapunov decrease, signals, pairing, configuration errors."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from conftest import get_robot
from hypothesis import given, settings
from hypothesis import strategies as st

from ofsmc.control import (
    AdaptationConfig,
    ComputedTorqueController,
    ControllerSpec,
    DesignWarning,
    SlidingModeController,
    SMCGains,
    SmoothProjection,
    TorqueLimit,
    design_check,
    make_controller,
)
from ofsmc.errors import ConfigError, ShapeError
from ofsmc.observers import (
    BackwardDifference,
    LevantDifferentiator,
    LinearObserver,
    LinearObserverConfig,
)
from ofsmc.reference import FilteredSquareWave, Sinusoid
from ofsmc.sim import SimConfig, simulate

BOX = SmoothProjection(np.array([-10.0, 0.0]), np.array([10.0, 1.0]), 0.5)


@settings(max_examples=200, derandomize=True, deadline=None)
@given(st.lists(st.floats(-1e6, 1e6, allow_nan=False), min_size=2, max_size=2),
       st.lists(st.lists(st.floats(-1e4, 1e4, allow_nan=False), min_size=2, max_size=2),
                min_size=1, max_size=50),
       st.floats(1e-4, 1.0))
def test_projection_keeps_estimates_in_the_enlarged_box(start, rates, dt) -> None:
    """Adversarial rates cannot push θ̂ out of [a − δ, b + δ] (starting inside it)."""
    theta = np.clip(np.array(start), BOX.lower - BOX.delta, BOX.upper + BOX.delta)
    for psi in rates:
        theta = BOX.step(theta, np.array(psi), dt)
        assert np.all(theta >= BOX.lower - BOX.delta) and np.all(theta <= BOX.upper + BOX.delta)


def test_projection_is_the_gradient_law_inside_the_box(rng) -> None:
    for _ in range(100):
        theta = rng.uniform(BOX.lower, BOX.upper)
        psi = rng.standard_normal(2) * 100
        np.testing.assert_array_equal(BOX.rate(theta, psi), psi)


def test_projection_formula_outside_the_box() -> None:
    theta = np.array([10.25, -0.25])
    psi = np.array([2.0, -4.0])
    np.testing.assert_allclose(BOX.rate(theta, psi), [2.0 * (1 - 0.25 / 0.5), -4.0 * 0.5])
    # moving back inside is never slowed
    np.testing.assert_array_equal(BOX.rate(theta, -psi), -psi)


def _lyapunov_run(robot, ref, theta0, gains, gamma, duration, dt=1e-3):
    spec = ControllerSpec(name="asmc", theta_hat=tuple(theta0), tau_max=np.inf, gains=gains,
                          adaptation=AdaptationConfig(gamma=gamma, lower=-1e3, upper=1e3))
    ctl = make_controller(spec, robot, ref, dt)
    res = simulate(robot, ctl, SimConfig(duration=duration, dt=dt))
    assert res.status == "ok"
    return res


def test_lyapunov_non_increasing_two_link() -> None:
    """V = ½SᵀMS + ½θ̃ᵀΓ⁻¹θ̃ never grows by more than the O(dt²) of the sampled loop; the
    increments shrink ~4× when dt halves (a property of sampling, not of the law)."""
    robot = get_robot("two_link_planar", "masses")
    ref = FilteredSquareWave(2)
    worst = []
    for dt in (1e-3, 5e-4):
        res = _lyapunov_run(robot, ref, (0.0, 0.0), SMCGains(), 10.0, 8.0, dt)
        dV = np.diff(res.V)
        worst.append(dV.max())
        assert dV.max() <= 1e-4 * res.V[0]
        assert res.V[-1] < 0.5 * res.V[0]
    assert worst[1] < worst[0] / 3.0


def test_lyapunov_non_increasing_panda_full() -> None:
    robot = get_robot("panda", "full")
    q0 = robot.posture()
    mii = np.diag(robot.mass_matrix(q0))
    ref = Sinusoid(7, amplitude=0.3, frequency=0.25, offset=q0)
    gains = SMCGains(lam=5.0, k_feedback=tuple(12.5 * mii), k_switch=tuple(1.5 * mii), phi=0.7)
    res = _lyapunov_run(robot, ref, 0.8 * robot.theta, gains, 1.0, 3.0)
    dV = np.diff(res.V)
    assert dV.max() <= 1e-4 * res.V[0]
    assert res.V[-1] < res.V[0]


def test_controller_exposes_signals_and_saturates() -> None:
    robot = get_robot("two_link_planar", "masses")
    ref = FilteredSquareWave(2)
    ctl = make_controller(ControllerSpec(name="aofbsmc", theta_hat=(0.0, 0.0)), robot, ref, 1e-3)
    ctl.reset(np.zeros(2))
    tau = ctl.step(0.0, np.array([0.5, -0.5]))  # output feedback: position only
    for key in ("S", "theta_hat", "tau_cmd", "tau", "q_hat", "v_hat", "q_d"):
        assert key in ctl.signals
    assert np.all(np.abs(tau) <= 300.0)
    big = ctl.signals["tau_cmd"]
    np.testing.assert_allclose(tau, np.clip(big, -300, 300))


def test_state_feedback_without_velocity_is_an_error() -> None:
    robot = get_robot("two_link_planar", "masses")
    ctl = make_controller(ControllerSpec(name="asmc"), robot, FilteredSquareWave(2), 1e-3)
    ctl.reset(np.zeros(2))
    with pytest.raises(ConfigError, match="needs v_measured"):
        ctl.step(0.0, np.zeros(2))


@pytest.mark.parametrize("observer_cls", [BackwardDifference, LevantDifferentiator,
                                          LinearObserver])
def test_any_observer_pairs_with_a_velocity_controller(observer_cls) -> None:
    robot = get_robot("two_link_planar", "masses")
    ref = FilteredSquareWave(2)
    for ctl in (
        SlidingModeController(robot, ref, 1e-3, adaptation=AdaptationConfig(),
                              observer=observer_cls(2, 1e-3)),
        ComputedTorqueController(robot, ref, 1e-3, omega=10.0, observer=observer_cls(2, 1e-3)),
    ):
        res = simulate(robot, ctl, SimConfig(duration=2.0))
        assert res.status == "ok"
        assert max(res.metrics()["rms_error"]) < 0.05


def test_smc_with_exact_model_equals_regressor_torque() -> None:
    """SMC (3) with θ̂ = θ: τ = M q̈r + C q̇r + g − 𝒦S − K sat(S/φ)."""
    robot = get_robot("three_link_planar_vertical", "masses")
    ref = Sinusoid(3, amplitude=0.2, frequency=0.5)
    ctl = SlidingModeController(robot, ref, 1e-3, SMCGains(), tau_max=np.inf)
    ctl.reset(np.zeros(3))
    q, v, t = np.array([0.1, -0.2, 0.3]), np.array([0.5, 0.1, -0.4]), 0.3
    tau = ctl.step(t, q, v)
    qd, qd_d, qdd_d = ref(t)
    e1, e2 = q - qd, v - qd_d
    S = e2 + 5 * e1
    expected = (robot.mass_matrix(q) @ (qdd_d - 5 * e2) + robot.coriolis_matrix(q, v)
                @ (qd_d - 5 * e1) + robot.gravity(q) - 125 * S - 15 * np.clip(S / 0.7, -1, 1))
    np.testing.assert_allclose(tau, expected, rtol=1e-10, atol=1e-9)


def test_design_check_warns_for_eps_005_not_001() -> None:
    robot = get_robot("two_link_planar", "masses")
    ref = FilteredSquareWave(2)
    with pytest.warns(DesignWarning, match="observer too slow: .* 20.0 rad/s"):
        rep = design_check(robot, SMCGains(), ref, 1e-3, LinearObserverConfig(epsilon=0.05))
    assert not rep.ok and rep.observer_bandwidth == pytest.approx(20.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        rep = design_check(robot, SMCGains(), ref, 1e-3, LinearObserverConfig(epsilon=0.01))
    assert rep.ok, rep.warnings
    assert rep.observer_bandwidth > rep.velocity_bandwidth
    assert rep.observer_spectral_radius < 1.0


@pytest.mark.parametrize("make, match", [
    (lambda: SMCGains(k_feedback=0.0), "k_feedback=0 must be > 0"),
    (lambda: SMCGains(phi=-0.7), "phi=-0.7 must be > 0"),
    (lambda: SMCGains(lam=(1.0, -1.0)), r"lam=\[ 1. -1.\] must be > 0"),
    (lambda: SMCGains(k_switch=float("nan")), "k_switch=nan must be > 0"),
    (lambda: AdaptationConfig(gamma=0.0), "gamma=0 must be > 0"),
    (lambda: AdaptationConfig(lower=5.0, upper=1.0), "must satisfy a < b"),
    (lambda: AdaptationConfig(delta=0.0), "delta=0 must be > 0"),
    (lambda: SmoothProjection(np.zeros(2), np.ones(3), 0.5), "differ in shape"),
    (lambda: TorqueLimit(-1.0, 2), "tau_max=.* must be > 0"),
    (lambda: ControllerSpec(name="pid"), "controller 'pid' is unknown; expected one of smc"),
    (lambda: ControllerSpec(velocity="gps"), "velocity='gps' is unknown"),
])
def test_configuration_errors(make, match) -> None:
    with pytest.raises(ConfigError, match=match):
        make()


def test_shape_errors_against_the_robot() -> None:
    robot = get_robot("two_link_planar", "masses")
    ref = FilteredSquareWave(2)
    with pytest.raises(ShapeError, match=r"k_feedback: expected shape \(2,\) but found \(3,\)"):
        SlidingModeController(robot, ref, 1e-3, SMCGains(k_feedback=(1.0, 2.0, 3.0)))
    with pytest.raises(ShapeError, match=r"theta_hat: expected shape \(2,\)"):
        SlidingModeController(robot, ref, 1e-3, theta_hat=np.zeros(3))
    with pytest.raises(ShapeError, match=r"gamma: expected shape \(2,\)"):
        SlidingModeController(robot, ref, 1e-3, adaptation=AdaptationConfig(gamma=(1.0, 2.0, 3.0)))
    with pytest.raises(ShapeError, match="reference has 3 joints"):
        SlidingModeController(robot, FilteredSquareWave(3), 1e-3)


def test_sliding_variables_closed_form(rng) -> None:
    from ofsmc.control import sliding_variables

    e1, e2, qd_d, qdd_d = rng.standard_normal((4, 3))
    lam = np.array([1.0, 5.0, 2.0])
    S, vr, ar = sliding_variables(e1, e2, lam, qd_d, qdd_d)
    np.testing.assert_allclose(S, e2 + lam * e1, atol=1e-15)
    np.testing.assert_allclose(vr, qd_d - lam * e1, atol=1e-15)
    np.testing.assert_allclose(ar, qdd_d - lam * e2, atol=1e-15)
