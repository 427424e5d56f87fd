"""Reference trajectories: exact derivatives, the paper's filtered square wave, limits."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import get_robot
from scipy.integrate import solve_ivp

from ofsmc.errors import ConfigError
from ofsmc.reference import FilteredSquareWave, MinimumJerk, SampledTrajectory, Sinusoid


def numeric_derivative(ref, t, h=1e-5):
    qp, vp, _ = ref(t + h)
    qm, vm, _ = ref(t - h)
    return (qp - qm) / (2 * h), (vp - vm) / (2 * h)


@pytest.mark.parametrize("ref", [
    FilteredSquareWave(2),
    Sinusoid(3, amplitude=(0.2, 0.5, 1.0), frequency=(0.1, 0.5, 1.0), phase=0.3, offset=0.1),
    MinimumJerk(np.zeros(2), np.array([1.0, -0.5]), duration=2.0, t0=0.5),
])
def test_derivatives_are_consistent(ref) -> None:
    for t in np.linspace(0.1, 7.9, 37):
        if isinstance(ref, FilteredSquareWave) and abs(t % 4.0) < 1e-3:
            continue
        _, v, a = ref(t)
        dq, dv = numeric_derivative(ref, t)
        np.testing.assert_allclose(v, dq, atol=1e-6)
        np.testing.assert_allclose(a, dv, atol=1e-5)


def test_square_wave_is_the_filtered_square_wave() -> None:
    """Compare with integrating ω²/(s+ω)² driven by the ±1 square wave (paper §4)."""
    w = 2.0
    ref = FilteredSquareWave(1, amplitude=1.0, period=8.0, omega_n=w)

    def u(t):
        return 1.0 if (t % 8.0) < 4.0 else -1.0

    def rhs(t, x):
        return [x[1], w * w * (u(t) - x[0]) - 2 * w * x[1]]

    ts = np.linspace(0, 20, 201)
    sol = solve_ivp(rhs, (0, 20), [0.0, 0.0], t_eval=ts, rtol=1e-10, atol=1e-12, max_step=0.01)
    q = np.array([ref(t)[0][0] for t in ts])
    v = np.array([ref(t)[1][0] for t in ts])
    np.testing.assert_allclose(q, sol.y[0], atol=1e-6)
    np.testing.assert_allclose(v, sol.y[1], atol=1e-6)
    assert ref(0.0)[0][0] == 0.0 and ref(3.99)[0][0] > 0.99 and ref(7.99)[0][0] < -0.99


def test_square_wave_far_in_time_stays_exact() -> None:
    ref = FilteredSquareWave(1)
    a = ref(2000.0 + 1.3)[0]
    b = ref(1000.0 + 1.3)[0]  # same phase, both long after the start
    np.testing.assert_allclose(a, b, atol=1e-12)


def test_minimum_jerk_endpoints() -> None:
    ref = MinimumJerk(np.array([0.0, 1.0]), np.array([1.0, -1.0]), duration=2.0)
    q, v, a = ref(0.0)
    np.testing.assert_allclose(q, [0, 1]) and np.testing.assert_allclose(v, 0)
    q, v, a = ref(2.0)
    np.testing.assert_allclose(q, [1, -1])
    np.testing.assert_allclose(v, 0)
    np.testing.assert_allclose(a, 0)


def test_sampled_trajectory_reproduces_a_cubic() -> None:
    t = np.linspace(0, 2, 21)
    q = (t**3 - t)[:, None]
    ref = SampledTrajectory(t, q, bc_type="not-a-knot")
    for tt in (0.35, 1.0, 1.77):
        qq, vv, aa = ref(tt)
        np.testing.assert_allclose(qq, tt**3 - tt, atol=1e-12)
        np.testing.assert_allclose(vv, 3 * tt**2 - 1, atol=1e-10)
        np.testing.assert_allclose(aa, 6 * tt, atol=1e-9)


def test_check_limits_names_joint_and_time() -> None:
    robot = get_robot("panda")
    ok = Sinusoid(7, amplitude=0.1, frequency=0.2, offset=robot.posture())
    ok.check_limits(robot, 5.0)
    bad = Sinusoid(7, amplitude=2.0, frequency=0.2, offset=robot.posture())
    with pytest.raises(ConfigError, match="leaves the position limits of joint 'panda_joint"):
        bad.check_limits(robot, 5.0)


def test_bad_reference_config() -> None:
    with pytest.raises(ConfigError, match="omega_n=0 must be > 0"):
        FilteredSquareWave(2, omega_n=0.0)
    with pytest.raises(ConfigError, match="strictly increasing"):
        SampledTrajectory([0.0, 0.0, 1.0], [0.0, 1.0, 2.0])


def test_the_compiled_exciting_references_are_their_formulas() -> None:
    """SumOfSines and FourierSeries have compiled forms (the real-time step evaluates them in
    compiled code, not ~40 µs of NumPy a sample): sample() equals each class's formula in
    NumPy, their derivatives are consistent, and the compiled sample of a controller on them
    gives the reference at t."""
    from ofsmc.reference import NOT_COMPILED, FourierSeries, SumOfSines

    rng = np.random.default_rng(5)
    sines = SumOfSines(4, amplitude=(0.1, 0.2, 0.3, 0.4), offset=0.2, frequency=0.15)
    fourier = FourierSeries(center=rng.standard_normal(3), a=rng.standard_normal((3, 5)),
                            b=rng.standard_normal((3, 5)), frequency=0.1)
    t = np.linspace(0.0, 20.0, 801)
    tt = t[:, None, None]
    arg = sines._w[None] * tt + sines._phase[None]
    a, w = sines._a[None], sines._w[None]
    formula = (sines.offset + np.sum(a * np.sin(arg), axis=2),
               np.sum(a * w * np.cos(arg), axis=2), -np.sum(a * w * w * np.sin(arg), axis=2))
    for got, want in zip(sines.sample(t), formula, strict=True):
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-14)
    W = fourier._w[None]
    s, c = np.sin(W * tt), np.cos(W * tt)
    fa, fb = fourier.a[None], fourier.b[None]
    formula = (fourier.center + np.sum(fa / W * s - fb / W * c, axis=2),
               np.sum(fa * c + fb * s, axis=2), np.sum(-fa * W * s + fb * W * c, axis=2))
    for got, want in zip(fourier.sample(t), formula, strict=True):
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)
    for ref in (sines, fourier):
        assert ref.compiled()[0] != NOT_COMPILED
        for tk in (0.3, 4.1, 11.7):
            _, v, acc = ref(tk)
            dq, dv = numeric_derivative(ref, tk)
            np.testing.assert_allclose(dq, v, atol=1e-8)
            np.testing.assert_allclose(dv, acc, atol=1e-7)


def test_a_controller_on_an_exciting_reference_reads_it_compiled() -> None:
    from ofsmc.control import make_controller
    from ofsmc.control.factory import ControllerSpec
    from ofsmc.reference import SumOfSines

    robot = get_robot("panda")
    ref = SumOfSines(robot.nv, amplitude=0.2, frequency=0.2)
    ctl = make_controller(ControllerSpec("aofbsmc"), robot, ref, 1e-3)
    calls = []
    original = SumOfSines.__call__
    SumOfSines.__call__ = lambda self, t: calls.append(t) or original(self, t)
    try:
        q = ref(0.0)[0]
        ctl.reset(q, None, 0.0)
        calls.clear()  # the start reads it once; the samples must not
        for k in range(1, 5):
            ctl.update(k * 1e-3, 1e-3, q)
            np.testing.assert_array_equal(ctl.signals["q_d"], original(ref, k * 1e-3)[0])
    finally:
        SumOfSines.__call__ = original
    assert calls == []  # never called from Python in a sample
