"""The compiled dynamics against Pinocchio, and the fused closed loop against the Pinocchio-path
loop (same seed, same scenario: the same run to rounding)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from conftest import BUILTIN, get_robot

from ofsmc.errors import ConfigError
from ofsmc.scenarios import PAPER_SCENARIOS, build, default_scenario
from ofsmc.sim import SimConfig, simulate
from ofsmc.sim.loop import choose_path

#: arms whose default AOFBSMC is bounded for 20 s with masses and full (xarm7 with every
#: inertial parameter adapted diverges near 15 s on both paths: gradient + box keeps no body
#: physical)
ARMS_20S = ("panda", "ur5", "kinova", "z1", "so101")


def test_what_stays_on_the_pinocchio_path() -> None:
    plant, ctl, _ = build(PAPER_SCENARIOS["fig7"])
    assert choose_path("auto", plant, ctl) == "pinocchio"
    with pytest.raises(ConfigError, match="no compiled form.*Pinocchio path"):
        choose_path("compiled", plant, ctl)


@pytest.mark.parametrize("name", ["fig6-model-4", "fig6-model-0"])
def test_the_model_based_observer_matches(name) -> None:
    """(26) on the fused loop: the observer's own model (θ̂_obs) compiled beside the plant's."""
    a, b = _both(PAPER_SCENARIOS[name], 8.0)
    assert b.meta["path"] == "compiled" and a.status == b.status == "ok"
    assert np.abs(a.signals["q"] - b.signals["q"]).max() <= 1e-9
    assert np.abs(a.signals["v_hat"] - b.signals["v_hat"]).max() <= 1e-7


def _both(scn, duration):
    scn = dataclasses.replace(scn, sim=dataclasses.replace(scn.sim, duration=duration))
    out = []
    for path in ("pinocchio", "compiled"):
        plant, ctl, sim = build(scn)
        out.append(simulate(plant, ctl, dataclasses.replace(sim, path=path)))
    return out


@pytest.mark.parametrize("robot", [*BUILTIN, *ARMS_20S])
@pytest.mark.parametrize("params", ["masses", "full"])
def test_fused_loop_matches_the_pinocchio_loop_over_20_s(robot, params) -> None:
    # θ̂(0) = θ: with every inertial parameter adapted from a wrong start (0.5 θ on z1, 0.8 θ on
    # xarm7) the gradient law diverges within 10 s on both paths (a property of the defaults
    # there, not of the path)
    scn = default_scenario(robot, "aofbsmc", params=params)
    a, b = _both(scn, 20.0)
    assert a.meta["path"] == "pinocchio" and b.meta["path"] == "compiled"
    assert a.status == b.status == "ok"
    assert sorted(a.signals) == sorted(b.signals)
    assert np.abs(a.signals["q"] - b.signals["q"]).max() <= 1e-9
    for key in ("theta_hat", "tau", "V"):
        ref = np.abs(a.signals[key]).max()
        assert np.abs(a.signals[key] - b.signals[key]).max() <= 1e-7 * max(1.0, ref), key


@pytest.mark.parametrize(("controller", "velocity", "noise"), [
    ("smc", "true", False), ("asmc", "true", False), ("asmc", "difference", True),
    ("asmc", "linear", True), ("ofbsmc", "true", True), ("aofbsmc", "true", True),
    ("ct", "true", False), ("ct", "difference", False), ("ct", "linear", True),
])
@pytest.mark.parametrize("robot", ["two_link_planar", "panda"])
def test_every_supported_controller_matches(robot, controller, velocity, noise) -> None:
    from ofsmc.scenarios import PAPER_NOISE

    scn = default_scenario(robot, controller, velocity=velocity)
    sim = dataclasses.replace(scn.sim, noise=PAPER_NOISE if noise else scn.sim.noise, seed=3)
    a, b = _both(dataclasses.replace(scn, sim=sim, theta_hat_factor=0.7), 4.0)
    assert a.status == b.status
    assert np.abs(a.signals["q"] - b.signals["q"]).max() <= 1e-9


def test_levant_matches_to_its_switching_sensitivity() -> None:
    """Levant's sgn and √|·| amplify rounding: the paths agree to ~1e-9 rad, not 1e-15."""
    a, b = _both(default_scenario("panda", "asmc", velocity="levant"), 4.0)
    assert np.abs(a.signals["q"] - b.signals["q"]).max() <= 1e-7


def test_friction_quantization_and_delay_match(tmp_path: Path) -> None:
    from ofsmc.sim import NoiseConfig

    scn = default_scenario("three_link_planar_vertical", "aofbsmc")
    scn = dataclasses.replace(scn, friction=True, sim=dataclasses.replace(
        scn.sim, noise=NoiseConfig(sigma_q=1e-4, sigma_tau=0.1, counts_per_rev=2**16, delay=2)))
    a, b = _both(scn, 3.0)
    assert np.abs(a.signals["q"] - b.signals["q"]).max() <= 1e-9
    np.testing.assert_array_equal(a.signals["q_meas"][:3], b.signals["q_meas"][:3])


def test_fused_runs_are_bit_identical_with_a_seed() -> None:
    from ofsmc.scenarios import PAPER_NOISE

    scn = dataclasses.replace(default_scenario("panda", "aofbsmc"),
                              sim=SimConfig(duration=2.0, noise=PAPER_NOISE, seed=5))
    runs = []
    for _ in range(2):
        plant, ctl, sim = build(scn)
        runs.append(simulate(plant, ctl, dataclasses.replace(sim, path="compiled")))
    for key in runs[0].signals:
        np.testing.assert_array_equal(runs[0].signals[key], runs[1].signals[key])


def test_fused_divergence_keeps_the_log() -> None:
    scn = PAPER_SCENARIOS["eps-0.05-nolimit"]
    a, b = _both(scn, 4.0)
    assert a.status == b.status == "diverged"
    assert b.signals["q"].shape[0] == round(b.t_end / 1e-3)
    # an unstable run's escape time moves with rounding (1.84 s vs 2.53 s here): not compared
    assert max(a.t_end, b.t_end) < 4.0


def test_the_registry_says_which_path_runs_each_controller(capsys) -> None:
    """Registry-wide invariant: an entry's declared paths are the ones the simulator picks."""
    from ofsmc.cli import main
    from ofsmc.control import REGISTRY

    for name, entry in REGISTRY.items():
        plant, ctl, _ = build(default_scenario("two_link_planar", name))
        expected = "compiled" if "compiled" in entry.paths else "pinocchio"
        assert choose_path("auto", plant, ctl) == expected, name
        assert ctl.name.split("[")[0] == name
    assert main(["controllers"]) == 0
    out = capsys.readouterr().out
    assert all(name in out for name in REGISTRY) and "pd+" in out


@pytest.mark.parametrize("controller", ["aofbsmc", "pd+"])
def test_joint_terms_in_theta_and_a_payload_match(controller) -> None:
    """Friction and armature columns in θ (and the plant applying its friction), and a payload
    on the plant only."""
    scn = dataclasses.replace(default_scenario("panda", controller), friction=True, armature=True,
                              payload=0.5, theta_hat_factor=0.8)
    a, b = _both(scn, 3.0)
    assert b.meta["path"] == "compiled" and a.status == b.status == "ok"
    assert np.abs(a.signals["q"] - b.signals["q"]).max() <= 1e-9


def test_a_batch_side_by_side_gives_each_run_alone(monkeypatch) -> None:
    """simulate_many: runs of different controllers, seeds, durations and robots, one that
    diverges and one on the Pinocchio path (the SMO) — each result bit-identical to the run
    alone, and the fused ones advanced side by side (chunk by chunk, interleaved)."""
    from ofsmc.scenarios import PAPER_NOISE
    from ofsmc.sim import fused, simulate_many

    specs = [("panda", "aofbsmc", 1.5, 1), ("panda", "smc", 1.0, 2), ("panda", "ct", 1.5, 3),
             ("ur5", "asmc", 1.2, 4), ("two_link_planar", "smo-asmc", 0.3, 5)]
    scns = [dataclasses.replace(default_scenario(r, c),
                                sim=SimConfig(duration=d, noise=PAPER_NOISE, seed=s))
            for r, c, d, s in specs]
    scns.append(dataclasses.replace(PAPER_SCENARIOS["eps-0.05-nolimit"],
                                    sim=dataclasses.replace(
                                        PAPER_SCENARIOS["eps-0.05-nolimit"].sim, duration=4.0)))
    alone = []
    for scn in scns:
        plant, ctl, sim = build(scn)
        alone.append(simulate(plant, ctl, sim))
    calls = []
    real = fused._chunk
    monkeypatch.setattr(fused, "_chunk", lambda *a: calls.append(a[1]) or real(*a))
    runs = [(*build(scn), None) for scn in scns]
    together = simulate_many(runs)
    assert [r.meta["path"] for r in together] == [r.meta["path"] for r in alone]
    assert together[4].meta["path"] == "pinocchio" and together[5].status == "diverged"
    # interleaved: the first chunk of every fused run before any second chunk
    firsts = [i for i, k1 in enumerate(calls) if k1 == 1]
    assert len(firsts) == 5 and max(firsts) < min(i for i, k1 in enumerate(calls) if k1 > 1)
    for a, b in zip(alone, together, strict=True):
        assert (a.status, a.t_end) == (b.status, b.t_end)
        assert a.signals.keys() == b.signals.keys()
        for key in a.signals:
            np.testing.assert_array_equal(a.signals[key], b.signals[key], err_msg=key)


def test_an_interrupt_after_a_run_ended_keeps_its_outcome() -> None:
    """A Ctrl-C (here from the progress callback) that comes once a fused run has finished
    leaves it ``ok`` — alone and in a batch — while the runs not started are ``interrupted``
    (and their empty logs' metrics raise no warning)."""
    import warnings

    from ofsmc.sim import simulate_many

    fired: list[int] = []

    def stop(k, n):  # one Ctrl-C, at the first report after a sample ran
        if k > 0 and not fired:
            fired.append(k)
            raise KeyboardInterrupt

    def panda():
        scn = default_scenario("panda", "aofbsmc")
        return build(dataclasses.replace(scn, sim=dataclasses.replace(scn.sim, duration=1.0)))

    alone = simulate(*panda(), progress=stop)  # 1000 samples: one chunk, then the interrupt
    assert (alone.status, alone.t_end) == ("ok", 1.0)
    smo = default_scenario("two_link_planar", "smo-asmc")
    smo = dataclasses.replace(smo, sim=dataclasses.replace(smo.sim, duration=0.5))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        fired.clear()
        res = simulate_many([(*panda(), None), (*build(smo), None)], progress=stop)
        assert [r.status for r in res] == ["ok", "interrupted"]
        assert res[1].message == "interrupted by the user before it started"
        res[1].metrics()


def test_a_batch_on_threads_is_the_batch_on_one_bit_for_bit(monkeypatch) -> None:
    """simulate_many(threads=…): the loops (and their finish) on several threads give every
    signal and metric of one thread bit for bit; the default follows OFSMC_THREADS; a count
    that is not a whole number ≥ 1 is refused by name."""
    from ofsmc.scenarios import PAPER_NOISE
    from ofsmc.sim import simulate_many

    def runs():
        out = []
        for seed, params in ((1, "full"), (2, "masses"), (3, "full"), (4, "masses"),
                             (5, "full")):
            scn = dataclasses.replace(default_scenario("panda", "aofbsmc", params=params),
                                      sim=SimConfig(duration=0.6 + 0.1 * seed,
                                                    noise=PAPER_NOISE, seed=seed))
            out.append((*build(scn), None))
        return out

    one = simulate_many(runs(), threads=1)
    three = simulate_many(runs(), threads=3)
    monkeypatch.setenv("OFSMC_THREADS", "2")
    env = simulate_many(runs())
    assert [r.meta["batch"]["threads"] for r in (one[0], three[0], env[0])] == [1, 3, 2]
    for a, b, c in zip(one, three, env, strict=True):
        assert a.signals.keys() == b.signals.keys() == c.signals.keys()
        for key in a.signals:
            np.testing.assert_array_equal(a.signals[key], b.signals[key], err_msg=key)
            np.testing.assert_array_equal(a.signals[key], c.signals[key], err_msg=key)
        assert repr(a.metrics()) == repr(b.metrics())  # (a NaN is not == itself)
    for bad in (0, 1.5, True):
        with pytest.raises(ConfigError, match=f"threads={bad!r} must be a whole number"):
            simulate_many(runs()[:1], threads=bad)
    monkeypatch.setenv("OFSMC_THREADS", "two")
    with pytest.raises(ConfigError, match="OFSMC_THREADS='two' must be a whole number"):
        simulate_many(runs()[:1])


@pytest.mark.parametrize("scenario", ["fig4", "fig6-model-4"])
def test_both_paths_start_every_observer_at_the_same_state(scenario) -> None:
    """q0 ≠ q_d(0): the linear observer (9) and the model-based one (26) start at ê(0) =
    q0 − q_d(0) on the fused loop as on the Pinocchio path (the fused loop once started (26)
    at ê = 0: torques hundreds of N·m apart)."""
    from ofsmc.scenarios import PAPER_SCENARIOS, override, run_scenario

    scn = override(override(PAPER_SCENARIOS[scenario], "sim.duration", "0.2"), "sim.q0",
                   "0.3,-0.2")
    fused = run_scenario(scn, design=False)
    ref = run_scenario(override(scn, "sim.path", "pinocchio"), design=False)
    assert (fused.meta["path"], ref.meta["path"]) == ("compiled", "pinocchio")
    np.testing.assert_allclose(fused.signals["q_hat"][0], ref.signals["q_hat"][0], atol=1e-12)
    np.testing.assert_allclose(fused.signals["q_hat"][0], [0.3, -0.2], atol=1e-12)
    for key in ("q", "tau_cmd"):
        np.testing.assert_allclose(fused.signals[key], ref.signals[key], rtol=1e-8, atol=1e-8)


def test_a_run_at_another_period_than_the_controllers_is_refused() -> None:
    from ofsmc.errors import ConfigError
    from ofsmc.scenarios import PAPER_SCENARIOS, build
    from ofsmc.sim import SimConfig, simulate

    plant, ctl, _ = build(PAPER_SCENARIOS["fig4"])
    with pytest.raises(ConfigError, match=r"built for dt=0.001 s but the run's SimConfig has "
                                          r"dt=0.002 s"):
        simulate(plant, ctl, SimConfig(duration=0.1, dt=2e-3))


@pytest.mark.parametrize(("name", "velocity"), [
    ("asmc", "true"), ("asmc", "difference"), ("asmc", "levant"), ("smc", "linear"),
    ("aofbsmc", "linear"), ("aofbsmc", "model"), ("ct", "levant")])
def test_every_velocity_source_starts_alike_on_both_paths(name, velocity) -> None:
    """q0 ≠ q_d(0) for every velocity source (the model-based observer (26) included): the
    fused loop's first torque is bit for bit the controller's own first step (one compiled
    sample), and over 0.1 s the fused loop follows the Pinocchio path to rounding."""
    from ofsmc.control import ControllerSpec, make_controller
    from ofsmc.reference import Sinusoid
    from ofsmc.sim import SimConfig, simulate

    robot = get_robot("two_link_planar", "masses")
    spec = (ControllerSpec(name=name, observer_model="model") if velocity == "model"
            else ControllerSpec(name=name, velocity=velocity))
    q0 = np.array([0.3, -0.2])

    def controller():
        return make_controller(spec, robot, Sinusoid(2, amplitude=0.5), 1e-3)

    cfg = SimConfig(duration=0.1, q0=tuple(q0))
    fused = simulate(robot, controller(), cfg)
    assert fused.meta["path"] == "compiled"
    ctl = controller()
    ctl.reset(q0)
    first = ctl.step(0.0, q0, np.zeros(2) if ctl.needs_velocity else None)
    np.testing.assert_array_equal(fused.signals["tau"][0], first)
    ref = simulate(robot, controller(), dataclasses.replace(cfg, path="pinocchio"))
    for key in ("q", "tau"):
        np.testing.assert_allclose(fused.signals[key], ref.signals[key], rtol=1e-7, atol=1e-7,
                                   err_msg=key)
