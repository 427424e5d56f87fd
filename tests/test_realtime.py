"""The compiled real-time step (one numba call per sample) against the same step in Python
(the same functions called one by one): identical torques, signals, θ̂ and observer state, and
the same refusals."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import get_robot

from ofsmc.control import ControllerSpec, make_controller
from ofsmc.errors import MeasurementError
from ofsmc.reference import FilteredSquareWave, MinimumJerk, Sinusoid

CASES = [("smc", "true"), ("smc", "difference"), ("smc", "levant"), ("smc", "linear"),
         ("asmc", "true"), ("asmc", "difference"), ("asmc", "levant"), ("ofbsmc", "true"),
         ("aofbsmc", "true")]


def _reference(kind: str, robot):
    q0 = robot.posture()
    if kind == "sinusoid":
        return Sinusoid(robot.nv, amplitude=0.2, frequency=0.5, offset=q0)
    if kind == "square":
        return FilteredSquareWave(robot.nv, amplitude=0.2, period=0.4, offset=q0)
    return MinimumJerk(q0, q0 + 0.3, duration=0.5)  # no compiled form: called from Python


def _run(robot, ref, name, velocity, compiled, samples):
    ctl = make_controller(ControllerSpec(name=name, velocity=velocity), robot, ref, 1e-3)
    ctl.step_mode = compiled if isinstance(compiled, str) else (
        "compiled" if compiled else "kernels")
    q0 = robot.posture()
    ctl.reset(q0)
    taus, sigs = [], []
    for k, (q, v) in enumerate(samples):
        taus.append(ctl.step(k * 1e-3, q, v if ctl.needs_velocity else None).copy())
        sigs.append({key: np.array(val) for key, val in ctl.signals.items()})
    return ctl, np.array(taus), sigs


def _samples(robot, ref, n, seed=0):
    """A measured motion near the reference, with noise (the law sees varied inputs)."""
    rng = np.random.default_rng(seed)
    Q = ref.sample(np.arange(n) * 1e-3)[0] + 0.02 * np.sin(np.arange(n)[:, None] * 0.01 + 1.0)
    Q += 1e-4 * rng.standard_normal(Q.shape)
    V = np.gradient(Q, 1e-3, axis=0)
    return list(zip(Q, V, strict=True))


@pytest.mark.parametrize(("name", "velocity"), CASES)
@pytest.mark.parametrize("reference", ["sinusoid", "square", "minimum-jerk"])
def test_the_compiled_step_is_the_python_step(name, velocity, reference) -> None:
    robot = get_robot("panda", "full")
    ref = _reference(reference, robot)
    samples = _samples(robot, ref, 300)
    fast, tau_f, sig_f = _run(robot, ref, name, velocity, True, samples)
    slow, tau_s, sig_s = _run(robot, ref, name, velocity, False, samples)
    assert fast.__dict__.get("_rt") is not None and slow.__dict__.get("_rt") is None
    np.testing.assert_array_equal(tau_f, tau_s)
    assert [sorted(s) for s in sig_f] == [sorted(s) for s in sig_s]
    for a, b in zip(sig_f, sig_s, strict=True):
        for key in b:
            np.testing.assert_array_equal(a[key], b[key], err_msg=key)
    np.testing.assert_array_equal(fast.theta_hat, slow.theta_hat)
    if name in ("asmc", "aofbsmc"):
        assert not np.array_equal(fast.theta_hat, fast.theta0)  # it did adapt
    for a, b in zip(fast.observer.state_arrays() if fast.observer else (),
                    slow.observer.state_arrays() if slow.observer else (), strict=True):
        np.testing.assert_array_equal(a, b)  # the observer, read after compiled steps, is true


@pytest.mark.parametrize("robot_name", ["panda", "ur5", "two_link_planar"])
@pytest.mark.parametrize("name", ["smc", "aofbsmc"])
def test_the_compiled_step_agrees_with_the_pinocchio_step(robot_name, name) -> None:
    """Against the independent form (Pinocchio's regressor, NumPy adaptation): rounding only."""
    robot = get_robot(robot_name, "full")
    ref = _reference("sinusoid", robot)
    samples = _samples(robot, ref, 300)
    fast, tau_f, _ = _run(robot, ref, name, "true", True, samples)
    slow, tau_s, _ = _run(robot, ref, name, "true", "pinocchio", samples)
    scale = np.abs(tau_s).max()
    assert np.abs(tau_f - tau_s).max() <= 1e-10 * scale
    np.testing.assert_allclose(fast.theta_hat, slow.theta_hat, rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize(("name", "velocity"), CASES)
def test_a_refused_sample_changes_nothing_in_the_compiled_step(name, velocity) -> None:
    """NaN, an implausible value and a late-time sample are refused with the Python step's
    messages; the torques after them equal a run that never saw them."""
    robot = get_robot("two_link_planar", "masses")
    ref = Sinusoid(2, amplitude=0.3)
    samples = _samples(robot, ref, 60, seed=3)
    clean = _run(robot, ref, name, velocity, True, samples)[1]
    ctl = make_controller(ControllerSpec(name=name, velocity=velocity), robot, ref, 1e-3)
    ctl.reset(robot.posture())
    out = []
    for k, (q, v) in enumerate(samples):
        vv = v if ctl.needs_velocity else None
        if k == 20:
            with pytest.raises(MeasurementError, match="q_measured: expected finite"):
                ctl.step(k * 1e-3, np.array([np.nan, 0.0]), vv)
            with pytest.raises(MeasurementError, match="beyond the plausible range"):
                ctl.step(k * 1e-3, np.array([2e3, 0.0]), vv)
            with pytest.raises(MeasurementError, match="must be later than the previous"):
                ctl.step((k - 1) * 1e-3, q, vv)
            if vv is not None:
                with pytest.raises(MeasurementError, match="v_measured: expected finite"):
                    ctl.step(k * 1e-3, q, np.array([np.inf, 0.0]))
        out.append(ctl.step(k * 1e-3, q, vv).copy())
    np.testing.assert_array_equal(np.array(out), clean)


def test_the_compiled_step_falls_back_when_it_cannot_run() -> None:
    """The model-based observer (it needs the torque fed back) and the sliding-mode observer
    step in Python."""
    robot = get_robot("two_link_planar", "masses")
    for spec in (ControllerSpec(name="aofbsmc", observer_model="model"),
                 ControllerSpec(name="smo-asmc")):
        ctl = make_controller(spec, robot, Sinusoid(2), 1e-3)
        ctl.reset(np.zeros(2))
        assert ctl.__dict__.get("_rt") is None
        assert np.all(np.isfinite(ctl.step(0.0, np.zeros(2))))
