"""ofsmc as a Franka's torque loop: the interface's pieces by their definitions (libfranka's
filter and rate limit, the start motion, the robot's gravity with its load), the one loop on
ofsmc's own simulator (equal to ``ofsmc run`` of the same scenario; missed cycles, errors,
safety stops and Ctrl-C each end with the log kept), and — where pylibfranka and franky-sim
are installed (``.ci/run`` installs them) — end to end against franky-sim, the
protocol-level simulator of an FR3."""

from __future__ import annotations

import importlib.util
import json
import math
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import assert_one_line_error, cli

from ofsmc.errors import ConfigError, RobotInterfaceError, RobotLoadError, RobotModelError
from ofsmc.franka import (
    EndEffector,
    FrankaConfig,
    SimulatedFranka,
    StartMotion,
    TorqueShaper,
    check_reference,
    connect,
    end_effector_urdf,
    franka_model,
    franka_scenario,
    run_franka,
)
from ofsmc.franka.franky import franky_sim, franky_sim_command
from ofsmc.franka.model import rotor_inertia_urdf
from ofsmc.scenarios import override
from ofsmc.sim import load_result

ROOT = Path(__file__).resolve().parents[1]
TWO_LINK = ROOT / "models" / "urdf" / "two_link_planar.urdf"

HAVE_FRANKA = (importlib.util.find_spec("pylibfranka") is not None
               and importlib.util.find_spec("franky_sim") is not None
               and franky_sim_command() is not None)
needs_franky_sim = pytest.mark.skipif(
    not HAVE_FRANKA, reason="pylibfranka and franky-sim are not installed (pip install "
    "'ofsmc[franka]' franky-sim; .ci/run installs them)")

#: franky-sim's MuJoCo joint effects (its assets/fr3.xml): damping, armature, frictionloss
FRANKY_EFFECTS = {"plant.engine": "mujoco", "plant.damping": 0.21,
                  "plant.armature": (0.195,) * 4 + (0.074,) * 3,
                  "plant.frictionloss": (1.137,) * 4 + (0.763, 0.44, 0.248)}


# ------------------------------------------------------------------------ the pieces

def test_the_shaper_is_libfrankas_lowpass_then_the_range_then_its_rate_limit() -> None:
    tau_max = np.array([10.0, 2.0])
    g = np.array([1.0, -0.5])
    # no filter, no limit: the robot adds g back, the joints get the law's torque
    plain = TorqueShaper(tau_max, FrankaConfig(cutoff_frequency=None, rate_limit=False))
    tau = np.array([3.0, 1.0])
    np.testing.assert_array_equal(plain(tau, g) + g, tau)
    # libfranka's lowpassFilter: y = a x + (1 − a) y_last, a = Δ / (Δ + 1/(2π f_c))
    lp = TorqueShaper(tau_max, FrankaConfig(cutoff_frequency=100.0, rate_limit=False))
    a = 1e-3 / (1e-3 + 1.0 / (2 * math.pi * 100.0))
    assert lp.gain == pytest.approx(a, rel=1e-15)
    y1 = lp(tau, g)
    np.testing.assert_allclose(y1, a * (tau - g), rtol=1e-15)
    y2 = lp(tau, g)
    np.testing.assert_allclose(y2, a * (tau - g) + (1 - a) * y1, rtol=1e-15)
    # limitRate at 1000 N·m/s: a 5 N·m step arrives in 5 samples of 1 N·m
    rl = TorqueShaper(np.array([87.0]), FrankaConfig(cutoff_frequency=None))
    steps = [float(rl(np.array([5.0]), np.zeros(1))[0]) for _ in range(7)]
    np.testing.assert_allclose(steps, [1, 2, 3, 4, 5, 5, 5], atol=1e-12)
    # the range is the motor's: τ_sent + g within ±τ_max, whatever the law asks
    clip = TorqueShaper(tau_max, FrankaConfig(cutoff_frequency=None, rate_limit=False))
    sent = clip(np.array([50.0, -50.0]), g)
    np.testing.assert_allclose(sent + g, [10.0, -2.0])
    assert clip.clipped == 1


def test_the_start_motion_is_minimum_jerk_within_its_velocity_and_acceleration() -> None:
    cfg = FrankaConfig(start_velocity=0.3, start_acceleration=1.0)
    start, goal = np.array([0.0, 1.0, -0.5]), np.array([0.6, 1.0, -0.2])
    m = StartMotion.plan(start, goal, cfg)
    assert m.duration == pytest.approx(1.875 * 0.6 / 0.3)  # the velocity bound decides
    t = np.linspace(0.0, m.duration, 4001)
    q = np.array([m(x) for x in t])
    np.testing.assert_array_equal(q[0], start)
    np.testing.assert_allclose(q[-1], goal, atol=1e-15)
    h = t[1] - t[0]
    v = np.gradient(q, h, axis=0)
    acc = np.gradient(v, h, axis=0)
    assert np.abs(v).max() <= 0.3 * (1 + 1e-4)
    assert np.abs(acc).max() <= 1.0 * (1 + 1e-2)
    np.testing.assert_allclose(v[[0, -1]], 0.0, atol=1e-6)
    assert StartMotion.plan(start, start, cfg).duration == 0.5  # at the pose: a short hold


def test_the_load_written_into_the_urdf_gives_libfrankas_gravity(tmp_path: Path) -> None:
    """libfranka's Model adds the total load to link8's joint: I_joint += placement · I_load.
    The URDF ofsmc writes must give that gravity torque (an independent computation)."""
    import pinocchio as pin

    text = TWO_LINK.read_text().replace('<link name="link2"', '<link name="link8"', 1)
    text = text.replace('link="link2"', 'link="link8"')
    load = EndEffector(mass=0.73, com=(-0.01, 0.0, 0.03),
                       inertia=(0.001, 0.0, 0.0, 0.0, 0.0025, 0.0, 0.0, 0.0, 0.0017))
    model = franka_model(text, load, "test", folder=tmp_path)
    ref = pin.buildModelFromXML(text)
    frame = ref.frames[ref.getFrameId("link8")]
    I_load = pin.Inertia(load.mass, np.array(load.com),
                         np.array(load.inertia).reshape(3, 3, order="F"))
    ref.inertias[frame.parentJoint] += frame.placement.act(I_load)
    data = ref.createData()
    rng = np.random.default_rng(0)
    for _ in range(5):
        q = rng.uniform(-2, 2, 2)
        np.testing.assert_allclose(model.gravity_torque(q),
                                   pin.computeGeneralizedGravity(ref, data, q), atol=1e-12)
    assert model.urdf.is_file() and model.urdf.parent.parent == tmp_path
    assert end_effector_urdf(text, EndEffector()) == text  # no load: the text unchanged
    with pytest.raises(RobotLoadError, match="no link 'link8'"):
        end_effector_urdf(TWO_LINK.read_text(), load)


def test_a_tilted_mount_is_refused_and_a_missing_gravity_vector_is_earths(tmp_path) -> None:
    text = TWO_LINK.read_text()
    m = franka_model(text, EndEffector(), "t", gravity=(0.0, 0.0, 0.0), folder=tmp_path)
    assert m.gravity == (0.0, 0.0, -9.81)
    with pytest.raises(RobotInterfaceError, match="tilted mount"):
        franka_model(text, EndEffector(), "t", gravity=(0.0, 9.81, 0.0), folder=tmp_path)


def _with_dynamics(attributes: str) -> str:
    """The two-link's URDF with ``<dynamics ATTRIBUTES/>`` on its first joint."""
    tag = '<joint name="joint1" type="revolute">'
    return TWO_LINK.read_text().replace(
        tag, f"{tag}\n    <dynamics damping=\"0\" friction=\"0\" {attributes}/>", 1)


def test_rotor_inertia_is_motor_inertia_times_the_gear_ratio_squared(tmp_path) -> None:
    text = _with_dynamics('motor_inertia="4e-5" gear_ratio="120"')
    _, values = rotor_inertia_urdf(text)
    assert list(values.values()) == [pytest.approx(4e-5 * 120 ** 2)]
    with_rotor = franka_model(text, EndEffector(), "t", folder=tmp_path, rotor=True)
    rigid = franka_model(text, EndEffector(), "t", folder=tmp_path)
    q = np.array([0.3, -0.7])
    np.testing.assert_allclose(with_rotor.robot.mass_matrix(q) - rigid.robot.mass_matrix(q),
                               np.diag([0.576, 0.0]), atol=1e-12)
    with pytest.raises(RobotLoadError, match="no <dynamics motor_inertia gear_ratio>"):
        rotor_inertia_urdf(TWO_LINK.read_text())


def test_a_negative_armature_in_the_urdf_is_refused(tmp_path: Path) -> None:
    from ofsmc import load_robot

    bad = tmp_path / "bad.urdf"
    bad.write_text(_with_dynamics('armature="-1"'))
    with pytest.raises(RobotModelError, match=r"armature=\"-1\"> must be ≥ 0"):
        load_robot(str(bad))


def test_the_config_refuses_values_by_name() -> None:
    for kwargs, pattern in (({"cutoff_frequency": 1000.0}, "below 1000 Hz"),
                            ({"cutoff_frequency": -1.0}, "cutoff_frequency"),
                            ({"rate_limit": 1}, "rate_limit"),
                            ({"velocity_fraction": 1.5}, r"velocity_fraction=1.5 must be in"),
                            ({"max_missed": -1}, "max_missed"),
                            ({"start_velocity": 0.0}, "start_velocity")):
        with pytest.raises(ConfigError, match=pattern):
            FrankaConfig(**kwargs)


# ------------------------------------------------------------------ the loop, dry run

@pytest.fixture(scope="module")
def two_link_franka(tmp_path_factory):
    """The two-link as a 'robot' ofsmc's simulator drives (the loop is the same for any
    arm; the Franka's 7 joints come in the franky-sim tests)."""
    _, model = connect(urdf=TWO_LINK, dry_run=True,
                       folder=tmp_path_factory.mktemp("franka-model"))
    return model


def _scenario(model, q0, duration: float = 2.0, **settings):
    scn = franka_scenario(model, q0, duration=duration)
    for path, value in settings.items():
        scn = override(scn, path.replace("__", "."), value)
    return scn


def test_the_dry_run_without_the_interface_is_ofsmc_run_of_the_same_scenario(
        two_link_franka) -> None:
    """With the filter and the rate limit off, the dry run's joints get exactly the law's
    torque (τ − g sent, g added back): the run is ``ofsmc run``'s simulation of the same
    scenario on the same model, to rounding."""
    from ofsmc.scenarios import run_scenario

    model = two_link_franka
    q0 = model.robot.posture() + np.array([0.1, -0.2])
    scn = _scenario(model, q0)
    sim = SimulatedFranka(model, q0=q0)
    res = run_franka(scn, sim, model, FrankaConfig(cutoff_frequency=None, rate_limit=False))
    assert res.status == "ok" and res.signals["t"].size == scn.sim.samples
    ref = run_scenario(override(override(scn, "sim.q0", tuple(q0)), "sim.path", "pinocchio"),
                       design=False)
    np.testing.assert_allclose(res.signals["q"], ref.signals["q"], atol=1e-10)
    np.testing.assert_allclose(res.signals["tau"], ref.signals["tau"], atol=1e-8)
    assert res.meta["franka"]["timing"]["missed_cycles"] == 0
    assert res.meta["path"] == "franka" and res.meta["plant"]["kind"] == "dry-run"
    # the interface on: the same loop, the torque filtered and rate-limited, still tracking
    shaped = run_franka(scn, SimulatedFranka(model, q0=q0), model)
    dtau = np.diff(shaped.signals["tau_sent"], axis=0)
    assert np.abs(dtau).max() <= 1.0 + 1e-9  # 1000 N·m/s at 1 ms
    assert max(shaped.metrics()["rms_error"]) < 5e-3  # 30× the unfiltered: the filter's lag


class _Scripted(SimulatedFranka):
    """The dry run with events at chosen cycles: lost states, a robot error, a Ctrl-C."""

    class Fault(RuntimeError):
        pass

    errors = (Fault,)

    def __init__(self, model, q0, *, skip_at=None, fail_at=None, interrupt_at=None):
        super().__init__(model, q0=q0)
        self.cycle, self.stopped = 0, 0
        self.skip_at, self.fail_at, self.interrupt_at = skip_at, fail_at, interrupt_at

    def read_cycle(self):
        self.cycle += 1
        if self.cycle == self.fail_at:
            raise self.Fault("communication_constraints_violation")
        if self.cycle == self.interrupt_at:
            raise KeyboardInterrupt
        if self.cycle == self.skip_at:  # three states lost: the robot ran on
            for _ in range(3):
                self.write_cycle(self._tau)
        return super().read_cycle()

    def stop(self) -> str:
        self.stopped += 1
        return ""


def test_missed_cycles_are_rows_of_the_log_and_counted(two_link_franka) -> None:
    model = two_link_franka
    q0 = model.robot.posture()
    robot = _Scripted(model, q0, skip_at=300)
    res = run_franka(_scenario(model, q0, 1.0), robot, model)
    assert res.status == "ok" and res.signals["t"].size == 1000
    missed = np.flatnonzero(res.signals["missed"])
    np.testing.assert_array_equal(missed, [299, 300, 301])
    assert res.meta["franka"]["timing"]["missed_cycles"] == 3
    assert np.all(np.isnan(res.signals["compute_time"][missed]))
    # a longer stall than max_missed ends the run as an error, the log kept
    stall = _Scripted(model, q0, skip_at=300)
    res = run_franka(_scenario(model, q0, 1.0), stall, model, FrankaConfig(max_missed=2))
    assert res.status == "error" and "3 cycles passed without a state" in res.message
    assert res.signals["t"].size == 299 and stall.stopped == 1


def test_a_robot_error_or_a_ctrl_c_stops_the_robot_and_keeps_the_log(
        two_link_franka, tmp_path: Path) -> None:
    model = two_link_franka
    q0 = model.robot.posture()
    for kwargs, status, text in (({"fail_at": 500}, "error", "Fault: communication"),
                                 ({"interrupt_at": 400}, "interrupted", "interrupted by")):
        robot = _Scripted(model, q0, **kwargs)
        res = run_franka(_scenario(model, q0, 1.0), robot, model)
        assert res.status == status and text in res.message, res.message
        assert robot.stopped == 1
        k = next(iter(kwargs.values())) - 1
        assert res.signals["t"].size == k and res.t_end == pytest.approx(k * 1e-3)
        saved = load_result(res.save(tmp_path / f"{status}.npz"))
        assert saved.status == status and saved.signals["q"].shape == (k, 2)
        assert saved.metrics()["rms_error"][0] >= 0.0


def test_ofsmcs_own_checks_stop_the_robot(two_link_franka) -> None:
    model = two_link_franka
    q0 = model.robot.posture()
    robot = _Scripted(model, q0)
    tight = FrankaConfig(max_error=1e-4)
    res = run_franka(_scenario(model, q0, 2.0), robot, model, tight)
    assert res.status == "stopped" and "tracking error reached" in res.message
    assert robot.stopped == 1 and 0 < res.signals["t"].size < 2000


def test_a_reference_beyond_the_limits_or_too_fast_is_refused_before_moving(
        two_link_franka) -> None:
    model = two_link_franka
    q0 = model.robot.posture()
    robot = _Scripted(model, q0)
    far = _scenario(model, q0, 2.0, reference__offset=(3.0, 0.0))
    with pytest.raises(ConfigError, match=r"outside .* lower reference.amplitude"):
        run_franka(far, robot, model)
    assert robot.cycle == 0  # nothing moved
    from ofsmc.reference import Sinusoid

    fast = Sinusoid(2, amplitude=0.1, frequency=20.0, offset=q0)
    with pytest.raises(ConfigError, match=r"rad/s .* of its velocity limit"):
        check_reference(fast, model.robot, 1.0, FrankaConfig())


def test_simulation_settings_are_refused_by_name_and_plant_only_in_a_dry_run(
        two_link_franka) -> None:
    model = two_link_franka
    q0 = model.robot.posture()
    for path, value in (("sim.noise.sigma_q", 1e-3), ("sim.integrator", "euler"),
                        ("sim.disturbance.impulses", 2), ("sim.dt", 0.002)):
        with pytest.raises(ConfigError, match=rf"{re_escape(path)} is a setting of a "
                           "simulation"):
            run_franka(_scenario(model, q0, 2.0, **{path.replace(".", "__"): value}),
                       _Scripted(model, q0), model)

    class Real(_Scripted):
        kind = "libfranka"

    scn = _scenario(model, q0, 0.5, plant__engine="mujoco")
    with pytest.raises(ConfigError, match="plant.engine is a setting of a simulation, not of "
                       "a robot: the robot is the plant"):
        run_franka(scn, Real(model, q0), model)
    assert run_franka(scn, _Scripted(model, q0), model).meta["plant"]["plant"]["engine"] == \
        "mujoco"


def re_escape(text: str) -> str:
    import re

    return re.escape(text)


def test_the_cli_refuses_what_it_cannot_do(capsys, tmp_path: Path) -> None:
    code, _, err = cli(["franka", "--dry-run", "--out", str(tmp_path / "x.npz")], capsys)
    assert code == 2
    assert_one_line_error(err, r"give the robot's address \(--host IP\), or --dry-run with "
                          "--urdf")
    code, _, err = cli(["franka", "--dry-run", "--urdf", str(TWO_LINK), "--cutoff", "fast"],
                       capsys)
    assert code == 2
    assert_one_line_error(err, r"--cutoff 'fast': expected a frequency")
    code, _, err = cli(["franka", "--dry-run", "--urdf", str(TWO_LINK), "--set",
                        "sim.noise.sigma_q=0.001", "--out", str(tmp_path / "y.npz")], capsys)
    assert code == 2
    assert_one_line_error(err, r"sim.noise.sigma_q is a setting of a simulation")
    with pytest.raises(SystemExit):  # a simulation's option is not an option of franka
        cli(["franka", "--dry-run", "--urdf", str(TWO_LINK), "--noise", "paper"], capsys)
    capsys.readouterr()


def test_the_cli_dry_run_writes_a_result_that_replays_and_identifies(
        capsys, tmp_path: Path) -> None:
    out = tmp_path / "dry.npz"
    code, stdout, _ = cli(["franka", "--dry-run", "--urdf", str(TWO_LINK), "--duration", "3",
                           "--reference", "exciting", "--out", str(out), "--json"], capsys)
    assert code == 0, stdout
    d = json.loads(stdout)
    assert d["status"] == "ok" and d["samples"] == 3000 and d["dry_run"] is True
    assert set(d["timing"]) >= {"compute_p50_us", "compute_p99_us", "compute_max_us",
                                "missed_cycles", "budget_us"}
    assert max(d["rms_error"]) < 0.05
    res = load_result(out)
    for name in ("q", "tau", "tau_sent", "tau_measured", "g_robot", "theta_hat", "period",
                 "compute_time", "success_rate", "missed", "q_hat"):
        assert name in res.signals, name
    code, stdout, err = cli(["replay", str(out), "--html", str(tmp_path / "dry.html")], capsys)
    assert code == 0 and (tmp_path / "dry.html").stat().st_size > 10_000, err
    code, stdout, err = cli(["identify", str(out), "--out", str(tmp_path / "p.json")], capsys)
    assert code == 0, err
    # the benchmark's table reads it (beside a simulation's result)
    sim = tmp_path / "sim.npz"
    assert cli(["run", "--duration", "0.5", "--out", str(sim), "--json"], capsys)[0] == 0
    code, stdout, err = cli(["table", str(out), str(sim), "--json"], capsys)
    assert code == 0, err
    rows = json.loads(stdout)
    assert [r["plant"] for r in rows] == ["dry-run", "pinocchio"]
    assert rows[0]["status"] == "ok" and rows[0]["rms_error"] == pytest.approx(max(
        d["rms_error"]))
    code, stdout, _ = cli(["table", str(out)], capsys)
    assert "dry-run" in stdout.splitlines()[2] and " ok " in stdout.splitlines()[2]


# ------------------------------------------------------------- against franky-sim

@pytest.fixture(scope="module")
def franky(tmp_path_factory):
    if not HAVE_FRANKA:
        pytest.skip("pylibfranka and franky-sim are not installed")
    with franky_sim(log=tmp_path_factory.mktemp("franky") / "server.log") as (host, _):
        yield host


@needs_franky_sim
def test_the_robot_serves_its_urdf_and_ofsmc_loads_it(franky, tmp_path: Path) -> None:
    from ofsmc.franka import fetch_robot_urdf

    text = fetch_robot_urdf(franky)
    assert "<robot" in text and 'name="joint7"' in text
    robot, model = connect(franky, folder=tmp_path)
    try:
        state = robot.read()
        assert model.robot.nv == 7 and model.load.mass == pytest.approx(0.73, rel=1e-6)
        assert model.source == f"served by {franky}"
        assert robot.realtime == "ignore"  # a loopback address: a simulator
        # the robot compensates gravity with this model: holding still takes ~0 command
        np.testing.assert_allclose(state.dq, 0.0, atol=0.05)
    finally:
        robot.close()
    with pytest.raises(RobotInterfaceError, match="cannot connect to a Franka robot at "
                       "127.0.0.1:1"):
        fetch_robot_urdf("127.0.0.1", port=1, timeout=1.0)


@needs_franky_sim
def test_aofbsmc_on_franky_sim_tracks_and_its_dry_run_agrees(franky, capsys,
                                                             tmp_path: Path) -> None:
    """The issue's command (with the rotor inertia franky-sim simulates and friction
    adapted): status ok, ≥ 4500 samples, the RMS and the cycle statistics in the JSON. The
    dry run on ofsmc's MuJoCo plant with franky-sim's joint effects tracks within a factor
    2 of it on every joint (not closer: franky-sim's hand has two finger bodies the load
    model lumps, it integrates implicitly, clips before adding gravity, and its clock runs
    at the server's pace)."""
    common = ["--controller", "aofbsmc", "--duration", "5", "--rotor-inertia", "--friction",
              "--json"]
    out = tmp_path / "f.npz"
    code, stdout, err = cli(["franka", "--host", franky, "--out", str(out), *common], capsys)
    assert code == 0, err
    d = json.loads(stdout)
    assert d["status"] == "ok" and d["samples"] >= 4500, d["message"]
    assert max(d["rms_error"]) < 0.05, d["rms_error"]
    t = d["timing"]
    assert t["compute_p50_us"] < t["budget_us"] and t["compute_p99_us"] is not None
    assert t["success_rate_min"] is not None
    sets = [x for k, v in FRANKY_EFFECTS.items()
            for x in ("--set", f"{k}={','.join(map(str, v)) if isinstance(v, tuple) else v}")]
    dry = tmp_path / "dry.npz"
    code, stdout, err = cli(["franka", "--host", franky, "--dry-run", "--out", str(dry),
                             *common, *sets], capsys)
    assert code == 0, err
    e = json.loads(stdout)
    ratio = np.array(e["rms_error"]) / np.array(d["rms_error"])
    assert np.all((ratio > 0.5) & (ratio < 2.0)), ratio
    # its log is an ofsmc result: it replays
    code, _, err = cli(["replay", str(out), "--html", str(tmp_path / "f.html")], capsys)
    assert code == 0, err
    res = load_result(out)
    assert res.meta["franka"]["model"]["source"] == f"served by {franky}"
    np.testing.assert_allclose(res.signals["tau"], res.signals["tau_sent"]
                               + res.signals["g_robot"], atol=1e-12)


@needs_franky_sim
def test_the_server_killed_mid_run_ends_in_an_error_with_the_log_saved(tmp_path: Path) -> None:
    with franky_sim(log=tmp_path / "server.log") as (host, proc):
        robot, model = connect(host, folder=tmp_path)
        scn = franka_scenario(model, robot.read().q, duration=5.0)
        killed = []

        def progress(done: int, total: int) -> None:  # the event: 1000 cycles ran
            if done >= 1000 and not killed:
                proc.kill()
                killed.append(done)

        t0 = time.perf_counter()
        res = run_franka(scn, robot, model, progress=progress)
        robot.close()
    assert killed and res.status == "error", res.message
    assert "NetworkException" in res.message
    assert 1000 <= res.signals["t"].size < 5000
    assert time.perf_counter() - t0 < 30
    saved = load_result(res.save(tmp_path / "killed.npz"))
    assert saved.status == "error" and saved.message == res.message
    assert saved.signals["q"].shape[0] == res.signals["t"].size


@needs_franky_sim
def test_the_docs_python_example_runs(franky, tmp_path: Path, monkeypatch, capsys) -> None:
    import re

    text = (ROOT / "docs" / "franka.md").read_text()
    (code,) = re.findall(r"```python\n(.*?)```", text, re.S)
    monkeypatch.chdir(tmp_path)
    exec(compile(code.replace('"127.0.0.1"', repr(franky)), "docs/franka.md", "exec"), {})
    out = capsys.readouterr().out
    assert out.startswith("ok ") and "compute_p50_us" in out
    assert load_result(tmp_path / "f.npz").status == "ok"


def test_a_model_file_ofsmc_wrote_can_be_given_back(two_link_franka, tmp_path: Path) -> None:
    """``--urdf`` with the file a run recorded: its load is read back (meta tells the truth),
    and a robot's load replaces it instead of being added twice."""
    from ofsmc.franka import written_load

    text = TWO_LINK.read_text().replace('<link name="link2"', '<link name="link8"', 1)
    text = text.replace('link="link2"', 'link="link8"')
    load = EndEffector(mass=0.5, com=(0.0, 0.0, 0.05), inertia=(1e-3, 0, 0, 0, 1e-3, 0, 0, 0,
                                                                 1e-3))
    first = franka_model(text, load, "t", folder=tmp_path)
    again = first.urdf.read_text()
    assert written_load(again).mass == pytest.approx(0.5)
    twice = franka_model(again, load, "t", folder=tmp_path)  # not a duplicate link
    q = np.array([0.4, -0.3])
    np.testing.assert_allclose(twice.gravity_torque(q), first.gravity_torque(q), atol=1e-12)
    _, model = connect(urdf=first.urdf, dry_run=True, folder=tmp_path)
    assert model.load.mass == pytest.approx(0.5)
    # not a URDF: refused naming the file, nothing written to the cache
    junk = tmp_path / "junk.urdf"
    junk.write_text("root:x:0:0:root:/root:/bin/bash\n")
    before = set(tmp_path.rglob("*.urdf"))
    with pytest.raises(RobotLoadError, match=r"junk.urdf: not a URDF"):
        connect(urdf=junk, dry_run=True, folder=tmp_path)
    assert set(tmp_path.rglob("*.urdf")) == before


def test_the_logged_gains_are_the_ones_that_ran(two_link_franka) -> None:
    from ofsmc.scenarios import build

    model = two_link_franka
    q0 = model.robot.posture()
    scn = _scenario(model, q0, 0.2)
    res = run_franka(scn, _Scripted(model, q0), model)
    _, controller, _ = build(scn)
    np.testing.assert_allclose(res.meta["gains"]["k_feedback"], controller.gains.k_feedback)
    assert res.meta["gains"]["k_feedback"] != scn.controller.gains.k_feedback  # the defaults'


def test_a_reference_setting_that_would_do_nothing_is_refused(two_link_franka) -> None:
    """omega_n sets the per-robot default amplitude only: with the robot's amplitude (or on
    the excitation reference) it cannot apply."""
    model = two_link_franka
    q0 = model.robot.posture()
    scn = _scenario(model, q0, 0.5, reference__kind="sine", reference__omega_n=0.5)
    with pytest.raises(ConfigError, match="reference.omega_n cannot apply to the sine"):
        run_franka(scn, _Scripted(model, q0), model)


def test_the_excitation_reference_says_how_to_allow_it(two_link_franka) -> None:
    model = two_link_franka
    q0 = model.robot.posture()
    scn = _scenario(model, q0, 2.0, reference__kind="excitation")
    try:
        res = run_franka(scn, _Scripted(model, q0), model)
    except ConfigError as err:
        assert "--reference-velocity 0.8" in str(err)
        res = run_franka(scn, _Scripted(model, q0), model,
                         FrankaConfig(reference_velocity_fraction=0.8))
    assert res.status == "ok"
