"""Closed-loop simulation: determinism, RK4 accuracy, failures, noise, files, metrics."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from conftest import get_robot, two_link_controller

from ofsmc.control import ControllerSpec, make_controller
from ofsmc.errors import ConfigError, ResultFileError
from ofsmc.reference import FilteredSquareWave
from ofsmc.scenarios import PAPER_SCENARIOS, run_scenario
from ofsmc.sim import NoiseConfig, Result, Sensor, SimConfig, load_result, simulate
from ofsmc.sim.loop import Plant


def short(name: str, duration: float = 2.0, **sim):
    scn = PAPER_SCENARIOS[name]
    return dataclasses.replace(scn, sim=dataclasses.replace(scn.sim, duration=duration, **sim))


def test_same_seed_is_bit_identical_and_seeds_differ() -> None:
    a = run_scenario(short("fig5"))
    b = run_scenario(short("fig5"))
    c = run_scenario(short("fig5", seed=1))
    assert a.signals.keys() == b.signals.keys()
    for key in a.signals:
        np.testing.assert_array_equal(a.signals[key], b.signals[key], err_msg=key)
    assert not np.array_equal(a.signals["q_meas"], c.signals["q_meas"])
    assert not np.array_equal(a.signals["tau"], c.signals["tau"])


def test_rk4_energy_drift_is_fourth_order() -> None:
    """τ = 0 on the vertical 3-link from q = 0.8 rad: energy drift over 10 s is below 1e-6 J at
    h = 1 ms (|E| ≈ 49 J) and shrinks ≥ 12× (about 16×–30×) when h halves."""
    robot = get_robot("three_link_planar_vertical")
    plant = Plant(robot)
    drifts = []
    for h in (2e-3, 1e-3):
        q, v, z = np.full(3, 0.8), np.zeros(3), np.zeros(3)
        e0 = plant.energy(q, v)
        drift = 0.0
        for _ in range(round(10.0 / h)):
            q, v = plant.rk4(q, v, z, h)
            drift = max(drift, abs(plant.energy(q, v) - e0))
        drifts.append(drift)
    assert drifts[1] < 1e-6
    assert 12.0 < drifts[0] / drifts[1] < 64.0


def test_unstable_design_diverges_with_time_and_keeps_its_log(tmp_path: Path) -> None:
    """The paper's ε = 0.05 without a torque limit: diverged, its time, a loadable log."""
    res = run_scenario(PAPER_SCENARIOS["eps-0.05-nolimit"])
    assert res.status == "diverged"
    assert 0.0 < res.t_end < 20.0
    assert res.t.size == round(res.t_end / 1e-3)
    assert "diverged" not in res.message and "after t =" in res.message
    assert res.meta["design"]["warnings"], "the design check must have warned"
    path = res.save(tmp_path / "diverged.npz")
    back = load_result(path)
    assert back.status == "diverged" and back.t_end == res.t_end
    np.testing.assert_array_equal(back.q, res.q)


def test_interrupt_keeps_what_was_computed() -> None:
    robot = get_robot("two_link_planar", "masses")
    ctl = make_controller(ControllerSpec(name="aofbsmc"), robot, FilteredSquareWave(2), 1e-3)

    def stop(k: int, n: int) -> None:
        if k >= 500:
            raise KeyboardInterrupt

    res = simulate(robot, ctl, SimConfig(duration=5.0), progress=stop)
    assert res.status == "interrupted"
    assert 500 <= res.t.size < 5000
    assert all(arr.shape[0] == res.t.size for arr in res.signals.values())


def test_save_load_round_trip_is_exact(tmp_path: Path) -> None:
    res = run_scenario(short("fig5", 0.5))
    path = res.save(tmp_path / "r")  # .npz is added
    assert path.name == "r.npz" and not list(tmp_path.glob("*.tmp"))
    back = load_result(path)
    assert back.meta == res.meta and back.status == res.status
    for key, arr in res.signals.items():
        np.testing.assert_array_equal(back.signals[key], arr)
        assert back.signals[key].dtype == arr.dtype
    assert back.metrics() == res.metrics()


def test_truncated_or_foreign_files(tmp_path: Path) -> None:
    res = run_scenario(short("fig1", 0.2))
    good = res.save(tmp_path / "good.npz").read_bytes()
    cut = tmp_path / "cut.npz"
    cut.write_bytes(good[: len(good) // 2])
    with pytest.raises(ResultFileError, match="truncated"):
        load_result(cut)
    foreign = tmp_path / "foreign.npz"
    np.savez(foreign, x=np.zeros(3))
    with pytest.raises(ResultFileError, match="not an ofsmc result"):
        load_result(foreign)
    text = tmp_path / "notes.npz"
    text.write_text("hello")
    with pytest.raises(ResultFileError, match="not an ofsmc result file"):
        load_result(text)
    with pytest.raises(ResultFileError, match="result file not found"):
        load_result(tmp_path / "missing.npz")


def test_noise_is_held_per_sample_with_the_right_sigma() -> None:
    sensor = Sensor(NoiseConfig(sigma_q=(1e-3, 2e-3), sigma_tau=0.5), 2, 20000, seed=3)
    assert sensor.w_q.shape == (20000, 2)
    np.testing.assert_allclose(sensor.w_q.std(axis=0), [1e-3, 2e-3], rtol=0.03)
    np.testing.assert_allclose(sensor.w_tau.std(axis=0), [0.5, 0.5], rtol=0.03)
    q = np.zeros(2)
    np.testing.assert_array_equal(sensor.measure(7, q), sensor.w_q[7])


def test_quantization_and_delay() -> None:
    sensor = Sensor(NoiseConfig(counts_per_rev=4096, delay=2), 1, 10, seed=0)
    res = 2 * np.pi / 4096
    outs = [sensor.measure(k, np.array([0.1 * k])) for k in range(5)]
    expect = [0.0, 0.0, 0.0, 0.1, 0.2]
    for y, e in zip(outs, expect, strict=True):
        np.testing.assert_allclose(y, np.round(e / res) * res, atol=1e-15)


def test_metrics_on_a_closed_form_run() -> None:
    t = np.arange(1000) * 1e-3
    q = np.stack([0.1 * np.ones(1000), np.zeros(1000)], axis=1)
    tau = np.stack([np.where(np.arange(1000) % 2 == 0, 1.0, -1.0), 3 * np.ones(1000)], axis=1)
    res = Result(signals={"t": t, "q": q, "q_d": np.zeros((1000, 2)), "tau": tau,
                          "tau_cmd": 2 * tau, "v": np.zeros((1000, 2))},
                 meta={"dt": 1e-3, "tau_max": [1.5, None]})
    m = res.metrics(transient=0.5)
    np.testing.assert_allclose(m["rms_error"], [0.1, 0.0])
    np.testing.assert_allclose(m["max_error"], [0.1, 0.0])
    np.testing.assert_allclose(m["rms_torque"], [1.0, 3.0])
    np.testing.assert_allclose(m["chattering"], [999 * 2.0 / 1.0, 0.0])
    np.testing.assert_allclose(m["saturated_fraction"], [1.0, 0.0])


@pytest.mark.parametrize("kwargs, match", [
    ({"duration": -1.0}, "duration=-1 must be > 0"),
    ({"dt": 0.0}, "dt=0 must be > 0"),
    ({"substeps": 0}, "substeps=0 must be a whole number"),
])
def test_sim_config_errors(kwargs, match) -> None:
    with pytest.raises(ConfigError, match=match):
        SimConfig(**kwargs)


@pytest.mark.parametrize("kwargs, match", [
    ({"sigma_q": -1e-3}, "sigma_q=-0.001 must be ≥ 0"),
    ({"counts_per_rev": 0}, "counts_per_rev=0 must be > 0"),
    ({"delay": 1.5}, "delay=1.5 must be a whole number"),
])
def test_noise_config_errors(kwargs, match) -> None:
    with pytest.raises(ConfigError, match=match):
        NoiseConfig(**kwargs)


def test_simulate_many_says_what_a_run_must_be():
    from ofsmc.sim import simulate_many

    robot = get_robot("two_link_planar", "masses")
    with pytest.raises(ConfigError, match=r"run 0 is tuple of 2; expected a tuple \(plant_robot"):
        simulate_many([(robot, two_link_controller("asmc"))])

