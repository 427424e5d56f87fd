"""Observers: exact discretization, convergence, finite-time differentiation, model-based."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
from conftest import get_robot

from ofsmc.control import ControllerSpec, make_controller
from ofsmc.errors import (
    ConfigError,
    MeasurementError,
    ShapeError,
)
from ofsmc.observers import (
    BackwardDifference,
    LevantConfig,
    LevantDifferentiator,
    LinearObserver,
    LinearObserverConfig,
    ModelBasedObserver,
    ReferenceSample,
)
from ofsmc.reference import Sinusoid
from ofsmc.sim import SimConfig, simulate


def test_discrete_observer_equals_matrix_exponential(rng) -> None:
    """x(t_{k+1}) = e^{A dt} x(t_k) + ∫ e^{A s} ds B y_k, for a held input, per joint."""
    cfg = LinearObserverConfig(H1=(1.0, 2.0), H2=(1.0, 3.0), epsilon=0.02)
    dt = 1e-3
    obs = LinearObserver(2, dt, cfg)
    obs.reset(np.zeros(2))
    ys = rng.standard_normal((50, 2))
    x = np.zeros(4)  # interleaved [e1_1, e2_1, e1_2, e2_2]
    A, B, _ = cfg.continuous_matrices(2)
    Ad = scipy.linalg.expm(A * dt)
    Bd = np.linalg.solve(A, (Ad - np.eye(4)) @ B)  # A invertible here
    for y in ys:
        q_hat, v_hat = obs.update(y)
        np.testing.assert_allclose(q_hat, x[0::2], atol=1e-12)
        np.testing.assert_allclose(v_hat, x[1::2], atol=1e-9)
        x = Ad @ x + Bd @ y


def test_linear_observer_converges_on_a_known_signal() -> None:
    dt, w = 1e-3, 2.0
    obs = LinearObserver(1, dt, LinearObserverConfig(epsilon=0.01))
    obs.reset(np.zeros(1))
    errors = []
    for k in range(3000):
        t = k * dt
        _, v_hat = obs.update(np.array([np.sin(w * t)]))
        errors.append(abs(v_hat[0] - w * np.cos(w * t)))
    # after the transient the error is the observer's lag on a 2 rad/s sine at 100 rad/s
    assert max(errors[1000:]) < 0.05 and errors[0] > 1.0


def test_observer_in_error_coordinates_adds_the_reference() -> None:
    obs = LinearObserver(1, 1e-3)
    ref = ReferenceSample(np.array([0.5]), np.array([1.5]), np.array([0.0]))
    obs.reset(np.array([0.5]), np.array([1.5]), ref)
    q_hat, v_hat = obs.update(np.array([0.5]), ref)
    np.testing.assert_allclose([q_hat[0], v_hat[0]], [0.5, 1.5])


def test_levant_converges_in_finite_time_on_a_polynomial() -> None:
    """f = t²/2 + t (|f̈| = 1): exact velocity t + 1 reached after a finite time, to O(L dt)."""
    dt = 1e-3
    lev = LevantDifferentiator(1, dt, LevantConfig(L=5.0))
    lev.reset(np.zeros(1))
    err = []
    for k in range(4000):
        t = k * dt
        _, v = lev.update(np.array([0.5 * t * t + t]))
        err.append(abs(v[0] - (t + 1.0)))
    err = np.array(err)
    settled = int(np.nonzero(err >= 2e-2)[0][-1]) + 1  # from here on inside the band
    assert 0 < settled < 1500              # reached in finite time, and kept since
    assert err[-500:].max() < 1.5e-2       # a constant O(L·dt) band, no drift
    assert err[0] > 0.9


def test_backward_difference() -> None:
    bd = BackwardDifference(2, 0.01)
    bd.reset(np.zeros(2))
    bd.update(np.array([0.0, 1.0]))
    _, v = bd.update(np.array([0.1, 0.9]))
    np.testing.assert_allclose(v, [10.0, -10.0])


def test_model_based_observer_tracks_true_velocity() -> None:
    """With an exact model, observer (26) follows the velocity of a simulated motion."""
    robot = get_robot("two_link_planar", "masses")
    ref = Sinusoid(2, amplitude=0.5, frequency=0.3)
    spec = ControllerSpec(name="aofbsmc", observer_model="model",
                          observer=LinearObserverConfig(H1=20, H2=20, epsilon=0.1))
    ctl = make_controller(spec, robot, ref, 1e-3)
    assert isinstance(ctl.observer, ModelBasedObserver)
    res = simulate(robot, ctl, SimConfig(duration=4.0))
    assert res.status == "ok"
    err = np.abs(res.v_hat - res.v)[2000:]
    assert err.max() < 0.02 * np.abs(res.v).max() + 1e-3


@pytest.mark.parametrize("kwargs, match", [
    ({"epsilon": 0.0}, "epsilon=0 must be > 0"),
    ({"epsilon": -0.1}, "epsilon=-0.1 must be > 0"),
    ({"H1": -1.0}, "H1=-1.0 must be > 0 so that A_o"),
    ({"H2": 0.0}, "H2=0.0 must be > 0 so that A_o"),
])
def test_observer_config_errors(kwargs, match) -> None:
    with pytest.raises(ConfigError, match=match):
        LinearObserverConfig(**kwargs)


def test_levant_config_errors() -> None:
    with pytest.raises(ConfigError, match="L=-1 must be > 0"):
        LevantConfig(L=-1.0)


@pytest.mark.parametrize("cls", [BackwardDifference, LevantDifferentiator, LinearObserver])
def test_observer_update_before_reset_and_bad_samples(cls):
    obs = cls(2, 1e-3)
    with pytest.raises(ConfigError, match=r"call reset\(q0\) before the first update"):
        obs.update(np.zeros(2))
    obs.reset(np.zeros(2))
    with pytest.raises(ShapeError, match=r"q_meas: expected shape \(2,\)"):
        obs.update(np.zeros(5))
    with pytest.raises(MeasurementError, match="q_meas: expected finite values"):
        obs.update(np.array([np.nan, 0.0]))
    q_hat, v_hat = obs.update([0.1, 0.2])
    assert np.all(np.isfinite(q_hat)) and np.all(np.isfinite(v_hat))

