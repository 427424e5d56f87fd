"""The one compiled control sample (:mod:`ofsmc.control.sample`): the real-time step against the
same step in Python (the observer in Python, the law's compiled function called from Python):
identical torques, signals, θ̂ and observer state, and the same refusals; ``update(t, period,
q)``; the named layout."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import get_robot

from ofsmc.control import AdaptationConfig, ControllerSpec, make_controller
from ofsmc.errors import MeasurementError
from ofsmc.reference import FilteredSquareWave, MinimumJerk, Sinusoid

CASES = [("smc", "true"), ("smc", "difference"), ("smc", "levant"), ("smc", "linear"),
         ("asmc", "true"), ("asmc", "difference"), ("asmc", "levant"), ("ofbsmc", "true"),
         ("aofbsmc", "true"), ("aofbsmc", "model")]  # "model": the model-based observer (26)


def _spec(name, velocity):
    if velocity == "model":
        return ControllerSpec(name=name, observer_model="model")
    return ControllerSpec(name=name, velocity=velocity)


def _reference(kind: str, robot):
    q0 = robot.posture()
    if kind == "sinusoid":
        return Sinusoid(robot.nv, amplitude=0.2, frequency=0.5, offset=q0)
    if kind == "square":
        return FilteredSquareWave(robot.nv, amplitude=0.2, period=0.4, offset=q0)
    return MinimumJerk(q0, q0 + 0.3, duration=0.5)  # no compiled form: called from Python


def _run(robot, ref, name, velocity, compiled, samples):
    ctl = make_controller(_spec(name, velocity), robot, ref, 1e-3)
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


@pytest.mark.parametrize(("name", "velocity"), [c for c in CASES if c[1] != "model"])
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
    ctl = make_controller(_spec(name, velocity), robot, ref, 1e-3)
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


def test_the_model_based_observer_compiled_is_its_python_form() -> None:
    """(26) compiled (its model's acceleration by the compiled ABA) against the Python observer
    (Pinocchio's aba): rounding only, over the first samples (a sliding law's switching then
    amplifies the last digits), and the observer read after compiled steps is its state."""
    robot = get_robot("panda", "full")
    ref = _reference("sinusoid", robot)
    samples = _samples(robot, ref, 40)
    fast, tau_f, sig_f = _run(robot, ref, "aofbsmc", "model", True, samples)
    slow, tau_s, sig_s = _run(robot, ref, "aofbsmc", "model", False, samples)
    assert fast.__dict__.get("_rt") is not None
    assert np.abs(tau_f - tau_s).max() <= 1e-9 * np.abs(tau_s).max()
    np.testing.assert_allclose(sig_f[-1]["v_hat"], sig_s[-1]["v_hat"], rtol=1e-9, atol=1e-9)
    for a, b in zip(fast.observer.state_arrays(), slow.observer.state_arrays(), strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-9)


def test_the_compiled_step_falls_back_when_a_part_has_no_compiled_form() -> None:
    """The sliding-mode observer's controller steps in Python, and says why."""
    from ofsmc.control.sample import compiled_support

    robot = get_robot("two_link_planar", "masses")
    ctl = make_controller(ControllerSpec(name="smo-asmc"), robot, Sinusoid(2), 1e-3)
    ctl.reset(np.zeros(2))
    assert ctl.__dict__.get("_rt") is None
    assert "no compiled form" in compiled_support(ctl)
    assert np.all(np.isfinite(ctl.step(0.0, np.zeros(2))))


@pytest.mark.parametrize("name", ["ct", "pd+"])
@pytest.mark.parametrize("velocity", ["true", "linear"])
def test_computed_torque_and_pd_plus_compiled_agree_with_pinocchio(name, velocity) -> None:
    """The model-based laws on the compiled tree against Pinocchio's rnea (rounding only)."""
    robot = get_robot("panda", "full")
    ref = _reference("sinusoid", robot)
    samples = _samples(robot, ref, 200)
    spec = ControllerSpec(name=name, velocity=velocity,
                          **({"pd_kp": 400.0, "pd_kd": 40.0} if name == "pd+" else {}))
    out = {}
    for mode in ("compiled", "pinocchio"):
        ctl = make_controller(spec, robot, ref, 1e-3)
        ctl.step_mode = mode
        ctl.reset(robot.posture())
        out[mode] = np.array([ctl.step(k * 1e-3, q, v if ctl.needs_velocity else None).copy()
                              for k, (q, v) in enumerate(samples)])
        assert (ctl.__dict__.get("_rt") is not None) == (mode == "compiled")
    scale = np.abs(out["pinocchio"]).max()
    assert np.abs(out["compiled"] - out["pinocchio"]).max() <= 1e-10 * scale


@pytest.mark.parametrize(("name", "velocity"), [("aofbsmc", "true"), ("asmc", "true"),
                                                 ("aofbsmc", "model"), ("ct", "true")])
def test_update_is_step_and_allocates_nothing(name, velocity) -> None:
    """``update(t, period, q[, v])`` gives step's torques, returns views of two buffers used in
    turn (so a refused sample leaves the last torque intact), and allocates no Python object
    per call (tracemalloc, gc on)."""
    import tracemalloc

    robot = get_robot("panda", "full")
    ref = _reference("sinusoid", robot)
    samples = _samples(robot, ref, 400)
    a = make_controller(_spec(name, velocity), robot, ref, 1e-3)
    b = make_controller(_spec(name, velocity), robot, ref, 1e-3)
    a.reset(robot.posture())
    b.reset(robot.posture())
    needs_v = a.needs_velocity
    for k, (q, v) in enumerate(samples[:50]):
        np.testing.assert_array_equal(a.update(k * 1e-3, 1e-3, q, v if needs_v else None),
                                      b.step(k * 1e-3, q, v if needs_v else None))
    last = a.update(50e-3, 1e-3, *samples[50][:1 + needs_v])
    kept = last.copy()
    with pytest.raises(MeasurementError, match="period"):
        a.update(51e-3, 2e-3, *samples[51][:1 + needs_v])  # a missed cycle
    with pytest.raises(MeasurementError, match="beyond the plausible range"):
        a.update(51e-3, 1e-3, np.full(robot.nv, 5e3), *samples[51][1:1 + needs_v])
    np.testing.assert_array_equal(last, kept)  # the last torque is intact
    a.update(51e-3, 1.3e-3, *samples[51][:1 + needs_v])  # jitter within max_period_error
    rows = [(k * 1e-3, *samples[k][:1 + needs_v]) for k in range(52, 400)]
    for t, *qv in rows[:20]:
        a.update(t, 1e-3, *qv)  # warm
    tracemalloc.start()
    before = tracemalloc.take_snapshot()
    for t, *qv in rows[20:]:
        a.update(t, 1e-3, *qv)
    after = tracemalloc.take_snapshot()
    tracemalloc.stop()
    grown = [s for s in after.compare_to(before, "filename")
             if "ofsmc" in str(s.traceback) and s.count_diff > 0]
    assert grown == []
    # nothing transient either, beyond what entering any compiled function takes: the traced
    # peak of a call is that of an empty function of as many arguments (the computed torque's
    # RNEA once made three arrays per sample)
    from numba import njit

    @njit
    def empty(t, p, q, v, lim, F, I, X, XI, W, out):
        return 0

    rt, buf = a.__dict__["_rt"], np.zeros(a.__dict__["_rt"].out_size)
    empty(0.0, 1e-3, rows[0][1], np.zeros(0), a.limits, rt.F, rt.I, rt.X, rt.XI, rt.W, buf)

    def peak(call) -> int:
        """The largest traced memory one call needs beyond what was held before it [B]."""
        most = 0
        tracemalloc.start()
        for t, *qv in rows[:50]:
            tracemalloc.reset_peak()
            base = tracemalloc.get_traced_memory()[0]
            call(t, *qv)
            most = max(most, tracemalloc.get_traced_memory()[1] - base)
        tracemalloc.stop()
        return most

    a.reset(robot.posture())
    none = np.zeros(0)
    mine = peak(lambda t, q, v=None: a.update(t, 1e-3, q, v))
    floor = peak(lambda t, q, v=none: empty(t, 1e-3, q, v, a.limits, rt.F, rt.I, rt.X, rt.XI,
                                             rt.W, buf))
    assert mine <= floor + 64, (mine, floor)


def test_a_period_is_refused_by_name_and_max_period_error_is_the_users() -> None:
    robot = get_robot("two_link_planar", "masses")
    ctl = make_controller(ControllerSpec(name="aofbsmc"), robot, Sinusoid(2), 1e-3)
    ctl.reset(np.zeros(2))
    with pytest.raises(MeasurementError, match=r"period=0.0025 s .* dt=0.001 s"):
        ctl.update(0.0, 2.5e-3, np.zeros(2))
    ctl.max_period_error = 2.0  # the user's setting wins
    assert np.all(np.isfinite(ctl.update(0.0, 2.5e-3, np.zeros(2))))
    from ofsmc.errors import ConfigError

    with pytest.raises(ConfigError, match="max_period_error"):
        ctl.max_period_error = -1.0


def test_the_layout_names_every_slot_and_sizes_the_buffers() -> None:
    """Every slot of the tables has its number, the offset table tiles each buffer exactly,
    and the views the compiled unpack makes have the tables' shapes."""
    from ofsmc.control import sample as S

    robot = get_robot("panda", "full")
    ctl = make_controller(ControllerSpec(name="aofbsmc"), robot, Sinusoid(7), 1e-3)
    cs = S.CompiledSample(ctl)
    n, p = 7, robot.parameterization.size
    assert len(set(S.SLOT)) == len(S.SLOT._fields)
    table = cs.I[:2 * len(S.SLOT)].reshape(-1, 2)
    ends = {}
    for (buf, _name), (at, size) in zip(S._ALL, table, strict=True):
        assert at == ends.get(buf, S._HEAD if buf == "I" else 0)  # end to end, no gap
        ends[buf] = at + size
    assert ends["F"] == cs.F.size and ends["I"] == cs.I.size
    assert ends["X"] == cs.X.size and ends["W"] == cs.W.size and ends["out"] == cs.out_size
    dims = {"n": n, "p": p, "m": 10 * n, "c": 0, "mc": 0, "pw": 0, "X": cs.X.size}
    for buf, tab in (("X", S.X_SLOTS), ("W", S.W_SLOTS), ("out", S.OUT_SLOTS)):
        for name, shape in tab.items():
            k = getattr(S.SLOT, f"{buf}_{name}")
            assert table[k, 1] == S._size(shape, dims), (buf, name)
    c, st, w, o = S.unpack(cs.F, cs.I, cs.X, cs.XI, cs.W, np.zeros(cs.out_size))
    assert c.law.tree.rot.shape == (n, 3, 3) and c.vel.Ad.shape == (2 * n, 2 * n)
    assert st.theta.shape == (p,) and o.theta.shape == (p,) and w.law.R.shape == (n, 3, 3)
    assert c.law.adapt.gamma.shape == (p,) and c.law.param.pi0.shape == (10 * n,)
    assert c.law.pred.coef.size == 0 and w.law.pw.wf.shape == (n, 0)  # no prediction term
    spec = ControllerSpec(name="aofbsmc", adaptation=AdaptationConfig(law="composite"))
    cs = S.CompiledSample(make_controller(spec, robot, Sinusoid(7), 1e-3))
    c, st, w, o = S.unpack(cs.F, cs.I, cs.X, cs.XI, cs.W, np.zeros(cs.out_size))
    assert c.law.pred.coef.shape == (6,) and c.law.pred.weight.shape == (n,)
    assert c.law.pred.coef[4] == 1.0  # params=full: θ is π, no compression
    assert w.law.pst.gp.shape == (n, p + 1) and w.law.pw.yfp.shape == (n, 0)
    assert w.law.pw.mw.shape == (7, n, 6)
    masses = get_robot("panda", "masses")
    cs = S.CompiledSample(make_controller(spec, masses, Sinusoid(7), 1e-3))
    c, st, w, o = S.unpack(cs.F, cs.I, cs.X, cs.XI, cs.W, np.zeros(cs.out_size))
    assert c.law.pred.coef[4] == 0.0 and w.law.pw.yfp.shape == (n, 10 * n)
    assert w.law.pw.yp.shape == (n, masses.parameterization.size + 1)


def test_a_signals_mapping_kept_over_a_run_reads_each_step() -> None:
    """A loop that takes ``controller.signals`` once and reads it after every step (the
    simulator's stepwise loop does) reads each step's values, not the first one's."""
    robot = get_robot("two_link_planar", "masses")
    ctl = make_controller(ControllerSpec(name="asmc"), robot, Sinusoid(2), 1e-3)
    ctl.reset(np.zeros(2))
    sig = ctl.signals
    seen = []
    for k in range(3):
        tau = ctl.step(k * 1e-3, np.full(2, 0.01 * k), np.zeros(2))
        np.testing.assert_array_equal(sig["tau"], tau)
        seen.append(sig["q_d"].copy())
    assert not np.array_equal(seen[0], seen[2])
