"""Actuators and disturbances (:mod:`ofsmc.sim.actuation`): the lag's and the rate limit's
closed forms, an impulse's momentum, a payload that arrives, both paths alike, seeded."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ofsmc.errors import ConfigError
from ofsmc.scenarios import default_scenario, run_scenario
from ofsmc.sim import ActuatorConfig, DisturbanceConfig, SimConfig
from ofsmc.sim.actuation import Actuation


def _actuation(actuator=None, disturbance=None, nv=2, n=200, dt=1e-3, seed=0):
    return Actuation(actuator or ActuatorConfig(), disturbance or DisturbanceConfig(), nv, n, dt,
                     seed)


def test_a_held_step_through_the_lag_is_its_closed_form() -> None:
    """τ_a[k] = τ_c (1 − e^{−(k+1)Δ/T}) for a command held from sample 0 (the lag's exact
    solution at the samples), per joint with its own T; T = 0 passes the command through."""
    act = _actuation(ActuatorConfig(time_constant=(0.02, 0.0)))
    cmd = np.array([3.0, -2.0])
    out = np.array([act.apply(k, cmd) for k in range(100)])
    k = np.arange(1, 101)
    np.testing.assert_allclose(out[:, 0], 3.0 * (1.0 - np.exp(-k * 1e-3 / 0.02)), rtol=1e-12)
    assert np.all(out[:, 1] == -2.0)


def test_a_rate_limit_ramps_at_its_rate_and_then_follows() -> None:
    act = _actuation(ActuatorConfig(rate_limit=(100.0, 1e9)))
    out = np.array([act.apply(k, np.array([1.0, 1.0])) for k in range(20)])
    np.testing.assert_allclose(out[:10, 0], 0.1 * np.arange(1, 11), rtol=1e-12)
    assert np.all(out[10:, 0] == 1.0) and np.all(out[:, 1] == 1.0)
    both = _actuation(ActuatorConfig(time_constant=0.05, rate_limit=10.0))  # αΔτ 0.02 > RΔ
    steps = np.diff(np.array([both.apply(k, np.array([1.0, -1.0])) for k in range(300)]),
                    axis=0, prepend=0.0)
    assert np.all(np.abs(steps) <= 0.01 * (1 + 1e-12))
    np.testing.assert_allclose(np.abs(steps[:5]), 0.01, rtol=1e-12)  # the limit binds first
    assert np.abs(steps[-1]).max() < 0.01  # then the lag


def test_no_actuator_is_the_command_bit_for_bit() -> None:
    act = _actuation()
    tau = np.array([0.1234567, -9.87654321])
    assert not act.active and act.apply(0, tau) is tau


def _panda(duration=1.0, **sim):
    scn = default_scenario("panda", "aofbsmc")
    return dataclasses.replace(scn, sim=dataclasses.replace(scn.sim, duration=duration, **sim))


def test_both_paths_run_the_actuators_and_disturbances_alike() -> None:
    sim = {"actuator": ActuatorConfig(time_constant=0.005, rate_limit=400.0),
           "disturbance": DisturbanceConfig(impulses=2, impulse=0.002, steps=1, step=0.5,
                                            payload=0.5, payload_time=0.6, start=0.3)}
    fused = run_scenario(_panda(**sim), design=False)
    ref = run_scenario(_panda(path="pinocchio", **sim), design=False)
    assert (fused.meta["path"], ref.meta["path"]) == ("compiled", "pinocchio")
    assert fused.status == ref.status == "ok"
    for key in ("q", "tau_applied", "tau_ext"):
        np.testing.assert_allclose(fused.signals[key], ref.signals[key], rtol=0, atol=1e-10,
                                   err_msg=key)
    meta = fused.meta["actuation"]
    assert meta == ref.meta["actuation"]
    assert [e["kind"] for e in meta["events"]].count("impulse") == 2
    assert meta["payload_sample"] == 600 and meta["actuator"]["time_constant"] == 0.005
    plain = run_scenario(_panda(), design=False)
    assert np.abs(plain.signals["q"] - fused.signals["q"]).max() > 1e-4
    assert "tau_ext" not in plain.signals and plain.meta["actuation"]["events"] == []


def test_an_impulse_adds_its_momentum() -> None:
    """The two-link, one impulse J at t = 0.3 s: one sample later the generalized momentum
    M(q)q̇ differs from the run without it by J (the controller has not reacted yet; the other
    terms change by O(Δ²))."""
    from ofsmc.robot import load_robot

    scn = default_scenario("two_link_planar", "asmc")
    J = np.array([0.8, 0.5])
    base = dataclasses.replace(scn.sim, duration=0.5)
    kick = dataclasses.replace(base, disturbance=DisturbanceConfig(
        impulses=1, impulse=tuple(J), start=0.3, end=0.3 + 1e-7))
    a = run_scenario(dataclasses.replace(scn, sim=base), design=False)
    b = run_scenario(dataclasses.replace(scn, sim=kick), design=False)
    (event,) = b.meta["actuation"]["events"]
    k = round(event["t"] / 1e-3)
    assert k == 300
    np.testing.assert_array_equal(a.signals["q"][: k + 1], b.signals["q"][: k + 1])
    robot = load_robot("two_link_planar")
    p = [robot.mass_matrix(r.signals["q"][k + 1]) @ r.signals["v"][k + 1] for r in (a, b)]
    np.testing.assert_allclose(p[1] - p[0], event["value"], rtol=2e-3)
    np.testing.assert_allclose(b.signals["tau_ext"][k] * 1e-3, event["value"], rtol=1e-12)


def test_a_payload_changes_the_truth_from_its_sample_on() -> None:
    plain = run_scenario(_panda(), design=False)
    held = run_scenario(_panda(disturbance=DisturbanceConfig(payload=2.0, payload_time=0.5)),
                        design=False)
    k = held.meta["actuation"]["payload_sample"]
    assert k == 500
    np.testing.assert_array_equal(plain.signals["q"][: k + 1], held.signals["q"][: k + 1])
    assert np.abs(plain.signals["q"][k + 1] - held.signals["q"][k + 1]).max() > 0
    assert held.metrics()["rms_error_after"][1] > plain.metrics()["rms_error_after"][1]


def test_the_draws_are_seeded_and_leave_the_noise_as_it_was() -> None:
    from ofsmc.scenarios import PAPER_NOISE

    d = DisturbanceConfig(impulses=3, impulse=0.001, steps=2, step=0.2, start=0.2)
    runs = [run_scenario(_panda(0.6, noise=PAPER_NOISE, seed=s, disturbance=dd), design=False)
            for s, dd in ((4, d), (4, d), (5, d), (4, DisturbanceConfig()))]
    assert runs[0].meta["actuation"]["events"] == runs[1].meta["actuation"]["events"]
    assert runs[0].meta["actuation"]["events"] != runs[2].meta["actuation"]["events"]
    np.testing.assert_array_equal(runs[0].signals["q"], runs[1].signals["q"])
    noise = [r.signals["q_meas"][:100] - r.signals["q"][:100] for r in (runs[0], runs[3])]
    np.testing.assert_array_equal(noise[0], noise[1])


@pytest.mark.parametrize("kwargs,match", [
    ({"actuator": {"time_constant": -0.1}}, "actuator.time_constant=-0.1"),
    ({"actuator": {"rate_limit": 0.0}}, "rate limit of 0 applies no torque"),
    ({"actuator": {"rate_limit": float("inf")}}, "actuator.rate_limit=inf"),
    ({"actuator": {"time_constant": float("inf")}}, "actuator.time_constant=inf"),
    ({"disturbance": {"impulses": -1}}, "disturbance.impulses=-1"),
    ({"disturbance": {"impulses": 1.5}}, "disturbance.impulses=1.5"),
    ({"disturbance": {"step_duration": float("nan")}}, "disturbance.step_duration=nan"),
    ({"disturbance": {"start": 2.0, "end": 1.0}}, "disturbance.end=1.0"),
    ({"disturbance": {"impulses": 1, "impulse": 0.1, "start": 5.0}}, "would never come"),
    ({"disturbance": {"payload": 1.0, "payload_time": 9.0}}, "would never arrive"),
])
def test_bad_settings_are_refused_by_name(kwargs, match) -> None:
    with pytest.raises(ConfigError, match=match):
        parts = {k: (ActuatorConfig if k == "actuator" else DisturbanceConfig)(**v)
                 for k, v in kwargs.items()}
        SimConfig(duration=2.0, **parts)


def test_a_payload_on_the_mujoco_plant_is_refused() -> None:
    pytest.importorskip("mujoco")
    from ofsmc.sim import PlantConfig

    scn = dataclasses.replace(_panda(0.2, disturbance=DisturbanceConfig(payload=1.0,
                                                                        payload_time=0.1)),
                              plant=PlantConfig(engine="mujoco"))
    with pytest.raises(ConfigError, match="MuJoCo plant does not change its bodies"):
        run_scenario(scn, design=False)
