"""The controller interface (:mod:`ofsmc.control.base`): every sample checked before any state
changes — non-finite, absurd, late, wrong-length, complex — and refused with the state kept."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import two_link_controller

from ofsmc.errors import (
    ConfigError,
    MeasurementError,
    ShapeError,
)

CONTROLLERS = [("smc", "true"), ("smc", "difference"), ("smc", "levant"), ("smc", "linear"),
               ("asmc", "true"), ("asmc", "difference"), ("ofbsmc", "true"),
               ("aofbsmc", "true"), ("smo-asmc", "true"), ("ct", "true"), ("ct", "levant")]




def feed(ctl, samples):
    """Step through ``(t, q)`` samples with the true velocity 0 where one is needed."""
    out = []
    for t, q in samples:
        v = np.zeros(2) if ctl.needs_velocity else None
        out.append(ctl.step(t, q, v))
    return out


@pytest.mark.parametrize(("name", "velocity"), CONTROLLERS)
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_a_non_finite_sample_is_refused_and_does_not_poison_the_state(name, velocity, bad):
    ref = [(k * 1e-3, np.array([0.01 * k, -0.02 * k])) for k in range(6)]
    clean = two_link_controller(name, velocity)
    clean.reset(np.zeros(2))
    expected = feed(clean, ref)

    ctl = two_link_controller(name, velocity)
    ctl.reset(np.zeros(2))
    got = feed(ctl, ref[:3])
    with pytest.raises(MeasurementError, match="q_measured: expected finite values"):
        ctl.step(3e-3, np.array([bad, 0.0]), None if not ctl.needs_velocity else np.zeros(2))
    if ctl.needs_velocity:
        with pytest.raises(MeasurementError, match="v_measured: expected finite values"):
            ctl.step(3e-3, np.zeros(2), np.array([0.0, bad]))
    got += feed(ctl, ref[3:])  # as if the bad sample never came
    for a, b in zip(got, expected, strict=True):
        np.testing.assert_array_equal(a, b)
        assert np.all(np.isfinite(a))


@pytest.mark.parametrize("t", [np.nan, np.inf, -np.inf, "soon"])
def test_time_must_be_a_finite_number(t):
    ctl = two_link_controller("aofbsmc")
    ctl.reset(np.zeros(2))
    with pytest.raises(MeasurementError, match="t=.*finite|expected a time"):
        ctl.step(t, np.zeros(2))


def test_time_must_increase():
    ctl = two_link_controller("asmc")
    ctl.reset(np.zeros(2), t0=1.0)
    with pytest.raises(MeasurementError, match="before the reset time"):
        ctl.step(0.5, np.zeros(2), np.zeros(2))
    ctl.step(1.0, np.zeros(2), np.zeros(2))
    with pytest.raises(MeasurementError, match="went nowhere"):
        ctl.step(1.0, np.zeros(2), np.zeros(2))
    with pytest.raises(MeasurementError, match="went back"):
        ctl.step(0.999, np.zeros(2), np.zeros(2))
    ctl.step(1.001, np.zeros(2), np.zeros(2))


@pytest.mark.parametrize("compiled", [True, False], ids=["compiled-step", "python-step"])
def test_an_absurd_finite_sample_is_refused(compiled):
    """A finite position far outside any joint's range: refused, θ̂ and observer kept."""
    ctl = two_link_controller("aofbsmc")
    ctl.step_mode = "compiled" if compiled else "kernels"
    ctl.reset(np.zeros(2))
    ctl.step(0.0, np.zeros(2))
    assert (ctl.__dict__.get("_rt") is not None) == compiled
    theta = ctl.theta_hat.copy()
    e_hat = ctl.observer.e_hat
    with pytest.raises(MeasurementError, match=r"beyond the plausible range \|q\| ≤ 1000"):
        ctl.step(1e-3, np.array([1e306, 0.0]))
    np.testing.assert_array_equal(ctl.theta_hat, theta)
    np.testing.assert_array_equal(ctl.observer.e_hat[0], e_hat[0])
    assert np.all(np.isfinite(ctl.step(1e-3, np.zeros(2))))


@pytest.mark.parametrize("compiled", [True, False], ids=["compiled-step", "python-step"])
def test_a_sample_whose_torque_overflows_is_rolled_back(compiled):
    """Within the plausible range but overflowing the law (θ̂ huge): state restored, the
    time not advanced (the same t is accepted next)."""
    ctl = two_link_controller("asmc")
    ctl.step_mode = "compiled" if compiled else "kernels"
    ctl.reset(np.zeros(2))
    ctl.step(0.0, np.zeros(2), np.zeros(2))
    ctl.theta_hat = np.array([1e305, 1e305])
    with pytest.raises(MeasurementError, match="non-finite torque or state; it was rejected"):
        ctl.step(1e-3, np.array([1.0, 1.0]), np.array([1e3, 1e3]))
    np.testing.assert_array_equal(ctl.theta_hat, [1e305, 1e305])
    ctl.theta_hat = np.array([1.0, 2.0])
    assert np.all(np.isfinite(ctl.step(1e-3, np.zeros(2), np.zeros(2))))


@pytest.mark.parametrize(("name", "velocity"), CONTROLLERS)
def test_wrong_lengths_and_types_are_shape_errors(name, velocity):
    ctl = two_link_controller(name, velocity)
    ctl.reset(np.zeros(2))
    v = np.zeros(2) if ctl.needs_velocity else None
    with pytest.raises(ShapeError,
                       match=r"q_measured: expected shape \(2,\) but found \(1000000,\)"):
        ctl.step(0.0, np.zeros(10**6), np.zeros(10**6))
    with pytest.raises(ShapeError, match=r"q_measured: expected shape \(2,\) but found \(2, 1\)"):
        ctl.step(0.0, np.zeros((2, 1)), v)
    with pytest.raises(ShapeError, match="q_measured: expected 2 real numbers but found str"):
        ctl.step(0.0, "0 0", v)
    with pytest.raises(ShapeError, match=r"v_measured: expected shape \(2,\) but found \(3,\)"):
        ctl.step(0.0, np.zeros(2), np.zeros(3))
    tau = ctl.step(0.0, [0.0, 0.0], None if v is None else [0, 0])  # lists and ints are fine
    assert tau.shape == (2,) and np.all(np.isfinite(tau))


@pytest.mark.parametrize(("name", "velocity"), CONTROLLERS)
def test_step_before_reset_is_a_clear_error(name, velocity):
    ctl = two_link_controller(name, velocity)
    with pytest.raises(ConfigError, match=r"call reset\(q0\) .* before the first step"):
        ctl.step(0.0, np.zeros(2), np.zeros(2))


def test_step_mode_is_checked_and_a_change_ends_the_run():
    ctl = two_link_controller("asmc")
    with pytest.raises(ConfigError, match="step_mode='fast' is unknown"):
        ctl.step_mode = "fast"
    ctl.reset(np.zeros(2))
    ctl.step(0.0, np.zeros(2), np.zeros(2))
    ctl.step_mode = "pinocchio"
    with pytest.raises(ConfigError, match=r"call reset\(q0\)"):
        ctl.step(0.001, np.zeros(2), np.zeros(2))
    ctl.reset(np.zeros(2))
    assert np.all(np.isfinite(ctl.step(0.0, np.zeros(2), np.zeros(2))))


def test_complex_measurements_are_refused():
    ctl = two_link_controller("asmc")
    ctl.reset(np.zeros(2))
    with pytest.raises(ShapeError, match="expected 2 real numbers"):
        ctl.step(0.0, np.array([0.1 + 0.5j, 0.0]), np.zeros(2))
    assert np.all(np.isfinite(ctl.step(0.0, np.zeros(2), np.zeros(2))))

