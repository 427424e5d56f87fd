"""Careless and hostile input, and interruptions: every one gets a clear answer, nothing is lost.

One test (or a parametrized group) per item of the hardening issue; error paths check the
message, CLI paths the exit code and a one-line stderr without a traceback.
"""

from __future__ import annotations

import json
import os
import re
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import BUILTIN, assert_one_line_error, cli, get_robot

import ofsmc
from ofsmc.bench import RowCache, make_rows, run_rows
from ofsmc.bench.executors import check_address
from ofsmc.control import ControllerSpec, SMCGains, make_controller
from ofsmc.errors import (
    ConfigError,
    MeasurementError,
    OfsmcError,
    ResultFileError,
    RobotModelError,
    ShapeError,
)
from ofsmc.observers import BackwardDifference, LevantDifferentiator, LinearObserver
from ofsmc.reference import FilteredSquareWave
from ofsmc.scenarios import build as _build
from ofsmc.sim import NoiseConfig, Result, SimConfig, load_result, simulate

URDF_DIR = Path(__file__).resolve().parents[1] / "models" / "urdf"
TWO_LINK = (URDF_DIR / "two_link_planar.urdf").read_text()
THREE_LINK = (URDF_DIR / "three_link_planar_vertical.urdf").read_text()

#: every controller and velocity source the factory builds
CONTROLLERS = [("smc", "true"), ("smc", "difference"), ("smc", "levant"), ("smc", "linear"),
               ("asmc", "true"), ("asmc", "difference"), ("ofbsmc", "true"),
               ("aofbsmc", "true"), ("smo-asmc", "true"), ("ct", "true"), ("ct", "levant")]


def controller(name: str, velocity: str = "true"):
    robot = get_robot("two_link_planar", "masses")
    spec = ControllerSpec(name=name, velocity=velocity)
    ctl = make_controller(spec, robot, FilteredSquareWave(2), 1e-3)
    return ctl


def feed(ctl, samples):
    """Step through ``(t, q)`` samples with the true velocity 0 where one is needed."""
    out = []
    for t, q in samples:
        v = np.zeros(2) if ctl.needs_velocity else None
        out.append(ctl.step(t, q, v))
    return out


# ------------------------------------------------------------------ 1. non-finite measurement

@pytest.mark.parametrize(("name", "velocity"), CONTROLLERS)
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_a_non_finite_sample_is_refused_and_does_not_poison_the_state(name, velocity, bad):
    ref = [(k * 1e-3, np.array([0.01 * k, -0.02 * k])) for k in range(6)]
    clean = controller(name, velocity)
    clean.reset(np.zeros(2))
    expected = feed(clean, ref)

    ctl = controller(name, velocity)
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
    ctl = controller("aofbsmc")
    ctl.reset(np.zeros(2))
    with pytest.raises(MeasurementError, match="t=.*finite|expected a time"):
        ctl.step(t, np.zeros(2))


def test_time_must_increase():
    ctl = controller("asmc")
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
    ctl = controller("aofbsmc")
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
    ctl = controller("asmc")
    ctl.step_mode = "compiled" if compiled else "kernels"
    ctl.reset(np.zeros(2))
    ctl.step(0.0, np.zeros(2), np.zeros(2))
    ctl.theta_hat = np.array([1e305, 1e305])
    with pytest.raises(MeasurementError, match="non-finite torque or state; it was rejected"):
        ctl.step(1e-3, np.array([1.0, 1.0]), np.array([1e3, 1e3]))
    np.testing.assert_array_equal(ctl.theta_hat, [1e305, 1e305])
    ctl.theta_hat = np.array([1.0, 2.0])
    assert np.all(np.isfinite(ctl.step(1e-3, np.zeros(2), np.zeros(2))))


# ------------------------------------------------------------------ 2. wrong-length measurement

@pytest.mark.parametrize(("name", "velocity"), CONTROLLERS)
def test_wrong_lengths_and_types_are_shape_errors(name, velocity):
    ctl = controller(name, velocity)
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
    ctl = controller(name, velocity)
    with pytest.raises(ConfigError, match=r"call reset\(q0\) .* before the first step"):
        ctl.step(0.0, np.zeros(2), np.zeros(2))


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


# ------------------------------------------------------------------ 3. interruptions

@pytest.fixture(scope="module")
def warm_kernels(tmp_path_factory) -> None:
    """Compile (or load) the numba kernels once, so that a signal sent a few seconds after a
    command starts reaches its simulation loop, not the first compilation."""
    out = tmp_path_factory.mktemp("warm")
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
    for args in (["run", "--duration", "0.01"], ["run", "--controller", "asmc", "--duration",
                                                 "0.01"]):
        subprocess.run([sys.executable, "-m", "ofsmc", *args, "--out", str(out / "w.npz")],
                       check=True, capture_output=True, env=env, timeout=600)


def _spawn(args: list[str], cwd: Path) -> subprocess.Popen:
    """``ofsmc ARGS`` in its own session, progress as plain lines on stderr (the events the
    tests wait for)."""
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", PYTHONUNBUFFERED="1",
               OFSMC_PROGRESS="lines")
    return subprocess.Popen([sys.executable, "-m", "ofsmc", *args], cwd=cwd, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)


def _wait_for_line(proc: subprocess.Popen, pattern: str, *, stream: str = "stderr",
                   timeout: float = 300.0) -> list[str]:
    """Read the child's ``stream`` until a line matches ``pattern`` (an event: the work has
    begun), with a generous deadline for a loaded machine; the lines read so far."""
    import selectors

    pipe = getattr(proc, stream)
    sel = selectors.DefaultSelector()
    sel.register(pipe, selectors.EVENT_READ)
    seen: list[str] = []
    deadline = time.time() + timeout
    while time.time() < deadline:
        if not sel.select(timeout=1.0):
            assert proc.poll() is None, (seen, proc.communicate())
            continue
        line = pipe.readline()
        if not line:
            assert proc.poll() is None, (seen, proc.communicate())
            continue
        seen.append(line)
        if re.search(pattern, line):
            return seen
    raise AssertionError(f"no line matching {pattern!r} within {timeout} s: {seen}")


def _started(proc: subprocess.Popen) -> None:
    """Wait until the child's simulation (or sweep) reports its first progress."""
    _wait_for_line(proc, r"^ofsmc: \S+ [-+.\de]+/[-+.\de]+ \w+$")


@pytest.mark.parametrize(("signals", "code"), [((signal.SIGINT,), 130),
                                               ((signal.SIGINT, signal.SIGINT), 130),
                                               ((signal.SIGTERM,), 143)])
def test_interrupted_run_is_saved_as_interrupted(signals, code, tmp_path: Path, warm_kernels):
    out = tmp_path / "run.npz"
    proc = _spawn(["run", "--duration", "2000", "--out", str(out)], tmp_path)
    _started(proc)
    for sig in signals:  # a double tap: the second well within SETTLE of the first
        proc.send_signal(sig)
    printed, err = proc.communicate(timeout=60)
    assert proc.returncode == code, err
    assert "Traceback" not in err and "inf×" not in printed and "real-time factor" in printed
    res = load_result(out)
    assert res.status == "interrupted" and 0 < res.t_end < 2000
    assert res.signals["q"].shape[0] == res.t.size and "V" in res.signals


@pytest.mark.parametrize(("sig", "delay"), [(signal.SIGINT, 0.3), (signal.SIGTERM, 0.7),
                                            (signal.SIGINT, 1.2), (signal.SIGTERM, 2.0)])
def test_a_signal_at_any_moment_of_the_start_stops_the_run(sig, delay, tmp_path: Path):
    """During the imports (trimesh swallows a KeyboardInterrupt in its own), the robot's load
    or the kernels' — whatever the moment, the command stops with 128 + the signal and no
    traceback, and never runs on to completion."""
    proc = _spawn(["run", "--duration", "2000", "--out", str(tmp_path / "r.npz")], tmp_path)
    # not a wait for the child to get somewhere: the signal is meant to land wherever the
    # start happens to be at that moment, and the assertions hold for every moment
    time.sleep(delay)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 128 + int(sig), err
    assert "Traceback" not in err and "TypeError" not in err


def test_paper_interrupted_while_drawing_keeps_every_run(tmp_path: Path, monkeypatch, capsys):
    import ofsmc.viz.paper_figures as pf

    def stop(*args, **kwargs):
        raise KeyboardInterrupt("SIGINT")

    monkeypatch.setattr(pf, "tracking_figure", stop)
    code, _, err = cli(["paper", "--out", str(tmp_path), "--duration", "0.05"], capsys)
    assert code == 130
    assert "interrupted while drawing the figures: claims not written; all 17 runs" in err
    from ofsmc.scenarios.claims import CLAIM_RUNS

    saved = sorted(p.stem for p in (tmp_path / "runs").glob("*.npz"))
    assert saved == sorted(CLAIM_RUNS) and not (tmp_path / "claims.json").exists()


def test_bench_interrupted_in_one_worker_caches_no_truncated_row(tmp_path: Path, warm_kernels):
    cache = tmp_path / "cache"
    proc = _spawn(["bench", "--robots", "two_link_planar", "--controllers", "asmc",
                   "--noise", "0", "--duration", "2000", "--cache", str(cache)], tmp_path)
    _started(proc)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "bench interrupted after 0 of 1 rows" in err and "Traceback" not in err
    assert list(cache.glob("*.json")) == []


def _descendants(pid: int) -> list[int]:
    out = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            out.append(int(stat.parent.name))
    return out


def test_no_worker_outlives_a_killed_bench(tmp_path: Path, warm_kernels):
    proc = _spawn(["bench", "--robots", "two_link_planar", "--controllers", "asmc,smc",
                   "--noise", "0", "--duration", "2000", "--workers", "2", "--cache", "none"],
                  tmp_path)
    _started(proc)
    deadline = time.time() + 300
    workers = _descendants(proc.pid)
    while len(workers) < 2 and time.time() < deadline:  # the pool forks after the start
        time.sleep(0.1)
        workers = _descendants(proc.pid)
    assert len(workers) >= 2, "the pool's workers did not start"
    proc.kill()
    proc.communicate(timeout=30)
    deadline = time.time() + 10
    alive = workers
    while alive and time.time() < deadline:
        time.sleep(0.2)
        alive = [w for w in alive if Path(f"/proc/{w}").exists()
                 and "Z" not in Path(f"/proc/{w}/stat").read_text().rsplit(")", 1)[1][:3]]
    assert alive == [], f"orphan workers {alive}"


def test_paper_interrupted_writes_no_claims(tmp_path: Path, warm_kernels):
    """Signalled after its first run finished: that run is saved whole, the one it was in (if
    its loop had begun) as interrupted, and no figure or claim is drawn from a truncated
    run."""
    proc = _spawn(["paper", "--out", str(tmp_path / "paper")], tmp_path)
    line = _wait_for_line(proc, r"^\[ ?1/\d+\] ", stream="stdout")[-1]
    first = re.match(r"\[\s*1/\d+\]\s+(\S+)", line).group(1)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "no figures or claims written" in err and "Traceback" not in err
    assert not (tmp_path / "paper" / "claims.json").exists()
    runs = {r.stem: load_result(r).status for r in (tmp_path / "paper" / "runs").glob("*.npz")}
    # the first run to end was saved whole (ok, or an escape a claim measures)
    assert runs[first] in ("ok", "diverged"), runs
    assert set(runs.values()) <= {"ok", "diverged", "interrupted"}


def test_interrupted_rows_are_never_cached(tmp_path: Path, monkeypatch):
    import ofsmc.bench.executors as ex

    rows = make_rows(["two_link_planar"], ["smc", "asmc"], duration=0.05)
    cache = RowCache(tmp_path)

    def fake(row):
        return {"robot": row.robot, "controller": row.controller, "seed": 0,
                "status": "interrupted", "diverged": False, "t_end": 0.01,
                "rms_error": 0.0, "rms_error_joints": [0.0, 0.0]}

    monkeypatch.setattr(ex, "run_row", fake)
    with pytest.raises(KeyboardInterrupt):
        run_rows(rows, cache=cache)
    assert list(tmp_path.glob("*.json")) == []


# ------------------------------------------------------------------ 4. output checked first

def test_unwritable_out_is_found_before_simulating(tmp_path: Path, capsys):
    (tmp_path / "afile").write_text("x")
    t0 = time.perf_counter()
    for out, pattern in ((tmp_path, "is a directory"),
                         (tmp_path / "afile" / "run.npz", "is a file, so no folder")):
        code, _, err = cli(["run", "--duration", "5", "--out", str(out)], capsys)
        assert code == 2
        assert_one_line_error(err, pattern)
    code, _, err = cli(["paper", "--out", str(tmp_path / "afile")], capsys)
    assert code == 2
    assert_one_line_error(err, "is a file")
    assert time.perf_counter() - t0 < 30  # nothing was simulated


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_read_only_folder(tmp_path: Path, capsys):  # pragma: no cover - CI runs as root
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    code, _, err = cli(["run", "--out", str(ro / "x.npz")], capsys)
    assert code == 2
    assert_one_line_error(err, "cannot be written")


def test_a_write_killed_midway_leaves_no_tmp_after_the_next(tmp_path: Path):
    """SIGKILL cannot be caught: the writer's temporary file stays until the next write of the
    same file removes it (its name carries the dead writer's pid)."""
    target = tmp_path / "r.npz"
    code = ("import sys, time; from ofsmc._files import atomic_write\n"
            "def slow(fh):\n    fh.write(b'x'); print('writing', flush=True); time.sleep(600)\n"
            f"atomic_write({str(target)!r}, slow)")
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "writing"
    assert len(list(tmp_path.glob(".r.npz.*.tmp"))) == 1
    proc.kill()
    proc.wait(timeout=30)
    from ofsmc._files import atomic_write

    atomic_write(target, b"done")
    assert target.read_bytes() == b"done" and list(tmp_path.glob("*.tmp")) == []


def test_result_files_get_the_umask_mode_and_no_tmp_is_left(tmp_path: Path):
    from ofsmc._files import atomic_write
    from ofsmc.errors import OutputError

    old = os.umask(0o022)
    try:
        path = Result(signals={"t": np.zeros(1), "q": np.zeros((1, 2)),
                               "tau": np.zeros((1, 2))}).save(tmp_path / "r.npz")
        assert (path.stat().st_mode & 0o777) == 0o644

        def broken(fh):
            fh.write(b"half")
            raise OSError(28, "No space left on device")

        with pytest.raises(OutputError, match="No space left"):
            atomic_write(tmp_path / "x.bin", broken)
        assert sorted(p.name for p in tmp_path.iterdir()) == ["r.npz"]
    finally:
        os.umask(old)


# ------------------------------------------------------------------ 5. typed overrides

@pytest.mark.parametrize(("argv", "pattern"), [
    (["--set", "controller.observer.epsilon=abc"], r"epsilon='abc': expected a number"),
    (["--set", "sim.duration=abc"], r"duration='abc': expected a number"),
    (["--set", "controller.gains=1"], r"gains is a group of fields \(lam, k_feedback"),
    (["--set", "sim.noise=paper"], r"noise is a group of fields.*--noise paper"),
    (["--set", "payload=-5"], r"payload=-5.0 must be a mass ≥ 0"),
    (["--set", "auto=maybe"], r"auto='maybe': expected true or false"),
    (["--set", "sim.seed=1.5"], r"seed='1.5': expected a whole number"),
    (["--set", "nosuch=1"], r"no field 'nosuch' in Scenario"),
    (["--seed", "-1"], r"seed=-1 must be a whole number ≥ 0"),
    (["--duration", "1e9"], r"would take about .* GB of memory, above max_log_bytes"),
    (["--controller", "aofbsmc", "--velocity", "levant"], r"aofbsmc estimates its own velocity"),
    (["--noise", "loud"], r"expected 'paper', 'none' or SIGMA_Q,SIGMA_TAU"),
    (["--robot", "no_such_robot"], r"unknown robot"),
    (["--lock", "nosuch"], r"cannot lock 'nosuch'"),
    (["--lock", "joint1=abc"], r"position 'abc' is not a number"),
])
def test_run_refuses_bad_options_in_one_line(argv, pattern, tmp_path: Path, capsys):
    code, _, err = cli(["run", *argv, "--out", str(tmp_path / "x.npz")], capsys)
    assert code == 2
    assert_one_line_error(err, pattern)
    assert not (tmp_path / "x.npz").exists()


def test_typed_overrides_take_good_values(tmp_path: Path, capsys):
    code, _, _ = cli(["run", "--set", "sim.duration=0.05", "--set", "controller.gains.lam=4",
                        "--set", "auto=false", "--set", "controller.tau_max=inf",
                        "--set", "theta_true=10,8", "--json", "--out", str(tmp_path / "x.npz")],
                       capsys)
    assert code == 0
    meta = load_result(tmp_path / "x.npz").meta
    assert meta["scenario"]["controller"]["gains"]["lam"] == 4
    assert meta["theta_true"] == [10.0, 8.0]


# ------------------------------------------------------------------ 6. every parameterization

@pytest.mark.parametrize("robot", [*BUILTIN, "panda", "ur5", "kinova"])
@pytest.mark.parametrize("params", ["full", "masses", "payload", "base"])
def test_run_with_every_parameterization(robot, params, tmp_path: Path, capsys):
    code, out, err = cli(["run", "--robot", robot, "--params", params, "--duration", "0.05",
                          "--json", "--out", str(tmp_path / "x.npz")], capsys)
    assert code == 0, err
    payload = json.loads(out)
    assert payload["status"] == "ok" and len(payload["rms_error"]) == get_robot(robot).nv


# ------------------------------------------------------------------ 7. URDF values

def _urdf(tmp_path: Path, text: str, name: str = "r.urdf") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def _first(text: str, old: str, new: str) -> str:
    assert old in text
    return text.replace(old, new, 1)


INERTIA = '<inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0" />'


@pytest.mark.parametrize(("old", "new", "pattern"), [
    (INERTIA, INERTIA.replace('ixx="0"', 'ixx="nan"'),
     r"link 'link1': <inertia ixx=\"nan\"> must be a finite number"),
    (INERTIA, INERTIA.replace('izz="0"', 'izz="inf"'), r"<inertia izz=\"inf\">"),
    ('<origin xyz="1 0 0" rpy="0 0 0" />\n      <mass',
     '<origin xyz="nan 0 0" rpy="0 0 0" />\n      <mass', r"<origin xyz=\"nan 0 0\"> must be 3"),
    ('<mass value="10" />', '<mass value="" />', r"<mass value=\"\"> must be a finite number"),
    ('<axis xyz="0 0 1" />', '<axis xyz="0 0 0" />',
     r"joint 'joint1': <axis xyz=\"0 0 0\"> has no"),
    ('lower="-3.14159265359" upper="3.14159265359"', 'lower="1" upper="-1"',
     r"limit lower=1 > upper=-1"),
    ('lower="-3.14159265359" upper="3.14159265359"', 'lower="0.5" upper="0.5"',
     r"lower = upper = 0.5: the joint cannot move"),
    ('effort="300"', 'effort="-1"', r"limit effort=-1 .* must be ≥ 0"),
    ('<mass value="10" />', '<mass value="-10" />', r"mass -10 kg; expected ≥ 0"),
])
def test_bad_urdf_values_are_refused(old, new, pattern, tmp_path: Path):
    with pytest.raises(RobotModelError, match=pattern):
        ofsmc.load_robot(_urdf(tmp_path, _first(TWO_LINK, old, new)))


def test_zero_range_means_no_range_given(tmp_path: Path, caplog):
    """lower = upper = 0 is urdfdom's default, written by CAD exporters (example-robot-data's
    double pendulum): no range, not a joint that cannot move."""
    text = _first(TWO_LINK, 'lower="-3.14159265359" upper="3.14159265359"', 'lower="0" upper="0"')
    with caplog.at_level("INFO", logger="ofsmc"):
        robot = ofsmc.load_robot(_urdf(tmp_path, text))
    assert robot.position_lower[0] == -np.inf and robot.position_upper[0] == np.inf
    assert "lower = upper = 0 read as 'no range given'" in caplog.text
    assert ofsmc.load_robot("double_pendulum").nv == 2


def test_zero_effort_and_velocity_mean_no_limit(tmp_path: Path, caplog):
    text = _first(TWO_LINK, 'effort="300" velocity="20"', 'effort="0" velocity="0"')
    with caplog.at_level("INFO", logger="ofsmc"):
        robot = ofsmc.load_robot(_urdf(tmp_path, text))
    assert robot.effort_limit[0] == np.inf and robot.velocity_limit[0] == np.inf
    assert robot.effort_limit[1] == 300.0
    assert "effort limit 0 read as 'no limit'" in caplog.text


MIMIC = TWO_LINK.replace(
    '<joint name="joint2" type="revolute">',
    '<joint name="joint2" type="revolute">\n    <mimic joint="joint1" multiplier="2" offset="0"/>')


def test_mimic_joints_are_refused_unless_locked(tmp_path: Path):
    path = _urdf(tmp_path, MIMIC)
    with pytest.raises(RobotModelError,
                       match=r"joint 'joint2' mimics 'joint1'.*--lock joint1,joint2"):
        ofsmc.load_robot(path)
    with pytest.raises(RobotModelError, match="every joint is locked"):
        ofsmc.load_robot(path, lock=["joint1"])  # the follower is locked with its leader


# ------------------------------------------------------------------ 8. files other tools accept

def test_xml_version_zero_loads_but_broken_xml_does_not(tmp_path: Path):
    from ofsmc.errors import RobotLoadError

    zero = _urdf(tmp_path, TWO_LINK.replace('<?xml version="1.0"?>', '<?xml version="0.0"?>'),
                 "zero.urdf")
    robot = ofsmc.load_robot(zero, params="masses")
    np.testing.assert_allclose(robot.theta, [10.0, 10.0])
    broken = _urdf(tmp_path, TWO_LINK.replace("</robot>", ""), "broken.urdf")
    with pytest.raises(RobotLoadError, match="malformed XML"):
        ofsmc.load_robot(broken)


def _triangle_breaking(excess: float) -> str:
    """The three-link robot with link2's inertia breaking I1 + I2 ≥ I3 by ``excess``."""
    izz = 0.2 * (1 + excess)
    inertia = f'<inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="{izz:.6f}" />'
    return re.sub(r"(<link name=\"link2\">.*?)<inertia [^>]*/>",
                  lambda m: m.group(1) + inertia, THREE_LINK, count=1, flags=re.S)


def test_inertia_repair_is_an_explicit_opt_in(tmp_path: Path, capsys, rng):
    path = _urdf(tmp_path, _triangle_breaking(0.135))
    with pytest.raises(RobotModelError, match="break the triangle inequality"):
        ofsmc.load_robot(path)
    robot = ofsmc.load_robot(path, inertia="repair")
    assert [c["joint"] for c in robot.inertia_repairs] == ["joint2"]
    change = robot.inertia_repairs[0]
    lam = np.sort(change["moments_after"])
    assert lam[0] + lam[1] >= lam[2] - 1e-12 and lam.min() >= 0
    # the nearest point: the deficit d = 0.027 moved by d/3 on each moment
    np.testing.assert_allclose(np.sort(change["moments_after"]),
                               [0.1 + 0.009, 0.1 + 0.009, 0.227 - 0.009], atol=1e-12)
    assert 0.03 < change["relative_change"] < 0.1
    q = robot.random_configuration(rng)
    v, vr, ar = rng.standard_normal((3, robot.nv))
    tau = robot.mass_matrix(q) @ ar + robot.coriolis_matrix(q, v) @ vr + robot.gravity(q)
    np.testing.assert_allclose(robot.regressor(q, v, vr, ar) @ robot.theta, tau, atol=1e-9)
    code, _, err = cli(["run", "--robot", str(path), "--duration", "0.05", "--repair-inertia",
                        "--out", str(tmp_path / "x.npz")], capsys)
    assert code == 0 and "repaired the inertia of the body moved by joint 'joint2'" in err
    with pytest.raises(ConfigError, match="inertia='fix' must be 'check'"):
        ofsmc.load_robot(path, inertia="fix")


# ------------------------------------------------------------- 9. the CLI does what the API does

def test_cli_lock_friction_armature(tmp_path: Path, capsys):
    code, _, err = cli(["run", "--robot", "three_link_planar_vertical", "--lock", "joint3=0.3",
                          "--friction", "--armature", "--duration", "0.05", "--json",
                          "--out", str(tmp_path / "x.npz")], capsys)
    assert code == 0, err
    res = load_result(tmp_path / "x.npz")
    assert res.nv == 2 and res.meta["locked"] == {"joint3": 0.3}
    scn = res.meta["scenario"]
    assert scn["friction"] and scn["armature"] and scn["lock"] == ["joint3=0.3"]


def test_bench_shows_a_path_robot_by_its_file_name(tmp_path: Path, capsys):
    path = _urdf(tmp_path, TWO_LINK, "my_arm.urdf")
    code, out, err = cli(["bench", "--robots", str(path), "--controllers", "smc", "--noise", "0",
                          "--duration", "0.05", "--cache", "none", "--lock", "none"], capsys)
    assert code == 0, err
    row = next(ln for ln in out.splitlines() if "smc" in ln)
    assert row.startswith("my_arm.urdf") and str(tmp_path) not in out


# ------------------------------------------------------------------ 10. bench cache trust

def test_cache_key_follows_the_urdf_content(tmp_path: Path):
    path = _urdf(tmp_path, TWO_LINK)
    row = make_rows([str(path)], ["smc"], duration=0.05)[0]
    before = row.key()
    assert row.key() == before
    path.write_text(TWO_LINK.replace('<mass value="10" />', '<mass value="11" />', 1))
    assert row.key() != before


@pytest.mark.parametrize("content", ["[]", "{}", '"a string"', "{not json",
                                     '{"robot": "two_link_planar", "controller": "smc", '
                                     '"seed": 0, "status": "interrupted", "diverged": false, '
                                     '"t_end": 0.01, "rms_error": 0, "rms_error_joints": [0]}'])
def test_invalid_cache_files_are_run_again(content, tmp_path: Path, caplog):
    rows = make_rows(["two_link_planar"], ["smc"], duration=0.05)
    cache = RowCache(tmp_path)
    (tmp_path / f"{rows[0].key()}.json").write_text(content)
    with caplog.at_level("WARNING", logger="ofsmc"):
        table = run_rows(rows, cache=cache)
    assert "the row runs again" in caplog.text
    assert table[0]["status"] == "ok" and table[0]["t_end"] == pytest.approx(0.05)
    assert json.loads((tmp_path / f"{rows[0].key()}.json").read_text())["row"]["status"] == "ok"


def test_a_hand_edited_cache_row_is_no_result(tmp_path: Path, caplog):
    rows = make_rows(["two_link_planar"], ["smc"], duration=0.05)
    cache = RowCache(tmp_path)
    first = run_rows(rows, cache=cache)[0]
    path = tmp_path / f"{rows[0].key()}.json"
    stored = json.loads(path.read_text())
    stored["row"]["rms_error"] = 1e-9  # a better number, typed in
    path.write_text(json.dumps(stored))
    with caplog.at_level("WARNING", logger="ofsmc"):
        again = run_rows(rows, cache=cache)[0]
    assert "does not match its digest" in caplog.text
    assert again["rms_error"] == first["rms_error"] != 1e-9


def test_a_cache_folder_below_a_file_is_one_line(tmp_path: Path, capsys):
    (tmp_path / "f").write_text("x")
    code, _, err = cli(["bench", "--robots", "two_link_planar", "--controllers", "smc",
                        "--duration", "0.05", "--cache", str(tmp_path / "f" / "c")], capsys)
    assert code == 2
    assert_one_line_error(err, "cannot make the cache folder")


# ------------------------------------------------------------------ 11. Dask

@pytest.mark.parametrize("address", ["127.0.0.1", "not a url", "tcp://", "tcp://h:99999"])
def test_scheduler_address_is_checked(address, capsys):
    with pytest.raises(ConfigError, match=r"expected \[tcp://\]HOST:PORT"):
        check_address(address)
    code, _, err = cli(["bench", "--robots", "two_link_planar", "--controllers", "smc",
                        "--executor", "dask", "--scheduler", address, "--cache", "none"], capsys)
    assert code == 2
    assert_one_line_error(err, "is not a scheduler address")


def test_a_silent_scheduler_fails_within_the_timeout():
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(8)
    port = server.getsockname()[1]
    accepted = []

    def accept():  # accept TCP and never answer
        while True:
            try:
                accepted.append(server.accept()[0])
            except OSError:
                return

    threading.Thread(target=accept, daemon=True).start()
    t0 = time.perf_counter()
    try:
        with pytest.raises(OfsmcError, match="did not answer within 2 s|cannot reach"):
            run_rows(make_rows(["two_link_planar"], ["smc"], duration=0.05), executor="dask",
                     scheduler=f"tcp://127.0.0.1:{port}", connect_timeout=2.0)
    finally:
        server.close()
    assert time.perf_counter() - t0 < 10


# ------------------------------------------------------------------ 12. result files

def _good_result() -> Result:
    robot = get_robot("two_link_planar", "masses")
    ctl = make_controller(ControllerSpec(name="smc"), robot, FilteredSquareWave(2), 1e-3)
    return simulate(robot, ctl, SimConfig(duration=0.05))


def _rewrite(path: Path, header=None, drop=(), replace=None) -> None:
    arrays = dict(np.load(path))
    if header is not None:
        arrays["__ofsmc__"] = np.frombuffer(json.dumps(header).encode(), dtype=np.uint8)
    for k in drop:
        arrays.pop(k)
    arrays.update(replace or {})
    with open(path, "wb") as fh:
        np.savez(fh, **arrays)


def test_bad_result_files_are_clear_errors(tmp_path: Path):
    npy = tmp_path / "a.npz"
    with open(npy, "wb") as fh:
        np.save(fh, np.zeros(3))
    with pytest.raises(ResultFileError, match="a single NumPy array"):
        load_result(npy)
    path = _good_result().save(tmp_path / "r.npz")
    header = json.loads(bytes(np.load(path)["__ofsmc__"]).decode())
    cases = [
        ({**header, "version": "abc"}, (), None, r"header version 'abc'; expected a whole"),
        ([1, 2], (), None, r"header is a JSON list; expected a JSON object"),
        ({**header, "status": "great"}, (), None, r"status 'great'"),
        (None, (), {"q": np.zeros(50)}, r"signal 'q' has shape \(50,\); expected \(samples"),
        (None, (), {"tau": np.zeros((7, 2))}, r"signal 'tau' has shape \(7, 2\); expected 50"),
    ]
    for i, (hdr, drop, repl, pattern) in enumerate(cases):
        p = tmp_path / f"c{i}.npz"
        p.write_bytes(path.read_bytes())
        _rewrite(p, hdr, drop, repl)
        with pytest.raises(ResultFileError, match=pattern):
            load_result(p)


def test_replay_without_desired_trajectory(tmp_path: Path, capsys):
    path = _good_result().save(tmp_path / "r.npz")
    _rewrite(path, drop=("q_d",))
    code, _, err = cli(["replay", str(path), "--html", str(tmp_path / "r.html")], capsys)
    assert code == 0, err
    assert (tmp_path / "r.html").stat().st_size > 10_000


# ------------------------------------------------------------------ 13. replay framing

@pytest.mark.parametrize("name", ["two_link_planar", "panda"])
def test_camera_sees_the_whole_swept_volume(name):
    from ofsmc.viz.replay import CAMERA_FOV, camera_pose, swept_points

    robot = get_robot(name, "masses")
    rng = np.random.default_rng(0)
    q = np.array([robot.random_configuration(rng) for _ in range(30)])
    pts = swept_points(robot, q)
    target, position = camera_pose(pts)
    forward = (target - position) / np.linalg.norm(target - position)
    rel = pts - position
    depth = rel @ forward
    assert np.all(depth > 0), "a point is behind the camera"
    off_axis = np.degrees(np.arccos(np.clip(depth / np.linalg.norm(rel, axis=1), -1, 1)))
    assert off_axis.max() < CAMERA_FOV / 2  # inside the vertical field of view's cone
    # and the motion fills a good part of it (not a small corner)
    assert off_axis.max() > 0.5 * CAMERA_FOV / 2


def test_ground_grid_sits_under_the_base():
    from ofsmc.viz.replay import ground_grid

    grid = ground_grid(np.array([-0.2, -0.6, 0.0]), np.array([0.9, 0.6, 1.2]))
    pts = np.asarray(grid.geometry.position, dtype=float).T  # (3, n) → (n, 3)
    assert np.allclose(pts[:, 2], 0.0)
    assert pts[:, 0].min() < -0.2 and pts[:, 0].max() > 0.9
    assert pts[:, 1].min() < -0.6 and pts[:, 1].max() > 0.6


@pytest.mark.parametrize("name", ofsmc.known_robots())
def test_every_known_robot_loads_and_passes_the_identity(name, rng):
    """A registry-wide invariant: the checks refuse no robot that ofsmc ships or names."""
    robot = ofsmc.load_robot(name)
    q = robot.random_configuration(rng)
    v, vr, ar = rng.standard_normal((3, robot.nv))
    tau = robot.mass_matrix(q) @ ar + robot.coriolis_matrix(q, v) @ vr + robot.gravity(q)
    np.testing.assert_allclose(robot.regressor(q, v, vr, ar) @ robot.theta, tau,
                               atol=1e-9 * max(1.0, np.abs(tau).max()))


def test_the_kernel_cache_follows_every_source_file(tmp_path: Path) -> None:
    """numba checks only a function's own file; ofsmc keys its cache folder on all of them, so
    editing any module (size or time) moves the cache, and nothing else does."""
    from ofsmc._numba_cache import cache_dir

    pkg = tmp_path / "pkg"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "a.py").write_text("x = 1\n")
    (pkg / "sub" / "b.py").write_text("y = 2\n")
    first = cache_dir(pkg, tmp_path / "cache")
    assert cache_dir(pkg, tmp_path / "cache") == first
    os.utime(pkg / "sub" / "b.py", ns=(1, 10**9))
    second = cache_dir(pkg, tmp_path / "cache")
    assert second != first
    (pkg / "notes.txt").write_text("not a source")
    assert cache_dir(pkg, tmp_path / "cache") == second
    import numba

    assert os.environ.get("NUMBA_CACHE_DIR") and numba.config.CACHE_DIR == os.environ[
        "NUMBA_CACHE_DIR"]
    from ofsmc._numba_cache import STALE, _prune

    old, recent = tmp_path / "cache" / "old", tmp_path / "cache" / "recent"
    for d in (old, recent, second):
        d.mkdir(parents=True, exist_ok=True)
    os.utime(old, (1.0, 1.0))
    os.utime(second, (1.0, 1.0))  # the one in use is kept whatever its time
    _prune(tmp_path / "cache", keep=second)
    assert not old.exists() and recent.exists() and second.exists() and STALE > 86400


def test_a_double_tap_interrupts_once() -> None:
    """A second Ctrl-C right after the first is recorded, not raised (it could otherwise land
    between the shielded blocks that keep the log and save it); a later one raises again."""
    from ofsmc._signals import SETTLE, exit_code, terminate_as_interrupt

    caught = 0
    with terminate_as_interrupt():  # raise_signal: delivered before it returns, no waiting
        try:
            signal.raise_signal(signal.SIGINT)
        except KeyboardInterrupt:
            caught += 1
        signal.raise_signal(signal.SIGINT)  # within SETTLE of the first: recorded only
        assert caught == 1 and exit_code() == 130
        time.sleep(SETTLE + 0.1)  # the property itself is about time: past the window
        with pytest.raises(KeyboardInterrupt):
            signal.raise_signal(signal.SIGTERM)
    assert exit_code() == 143


# ----------------------------------------------------------- 14. every surface tells the truth

def test_the_excitation_follows_an_edited_urdf(tmp_path: Path):
    from ofsmc.scenarios import default_scenario, override

    path = _urdf(tmp_path, TWO_LINK)
    scn = override(override(default_scenario(str(path), "aofbsmc"), "reference.kind",
                            "excitation"), "sim.duration", 0.01)
    _, first, _ = _build(scn)
    path.write_text(TWO_LINK.replace('velocity="20"', 'velocity="2"'))
    _, edited, _ = _build(scn)
    t = np.linspace(0.0, 10.0, 2001)
    v = edited.reference.sample(t)[1]
    assert np.abs(v).max() <= 2.0 * (1 + 1e-6) < np.abs(first.reference.sample(t)[1]).max()


@pytest.mark.parametrize("name", ["panda", "ur5"])
def test_the_exciting_reference_keeps_half_the_velocity_limit(name):
    from ofsmc.scenarios import default_scenario, override

    scn = override(override(default_scenario(name, "aofbsmc"), "reference.kind", "exciting"),
                   "sim.duration", 0.01)
    plant, ctl, _ = _build(scn)
    v = ctl.reference.sample(np.linspace(0.0, 60.0, 60001))[1]
    assert np.all(np.abs(v).max(axis=0) <= 0.5 * plant.velocity_limit)


@pytest.mark.parametrize("argv,pattern", [
    (["--plants", "mujoco,mujoco"], "--plants 'mujoco,mujoco': mujoco given twice"),
    (["--plants", ","], "--plants ',': expected comma-separated names, none empty"),
    (["--robots", ""], "--robots '': expected comma-separated names"),
    (["--controllers", "smc,smc"], "smc given twice"),
    (["--noise", "0,0"], "--noise '0,0': 0 given twice"),
])
def test_bench_lists_are_not_empty_nor_repeated(argv, pattern, capsys):
    code, _, err = cli(["bench", "--cache", "none", "--duration", "0.05", *argv], capsys)
    assert code == 2
    assert_one_line_error(err, re.escape(pattern))


def test_step_mode_is_checked_and_a_change_ends_the_run():
    ctl = controller("asmc")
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
    ctl = controller("asmc")
    ctl.reset(np.zeros(2))
    with pytest.raises(ShapeError, match="expected 2 real numbers"):
        ctl.step(0.0, np.array([0.1 + 0.5j, 0.0]), np.zeros(2))
    assert np.all(np.isfinite(ctl.step(0.0, np.zeros(2), np.zeros(2))))


@pytest.mark.parametrize("make,match", [
    (lambda: ofsmc.load_robot("ur5", lock={"elbow_joint": float("nan")}),
     "lock 'elbow_joint'=nan: a locked joint's position must be a finite number"),
    (lambda: SimConfig(dt="0.001"), r"dt='0.001' must be a real number"),
    (lambda: SimConfig(duration="abc"), r"duration='abc' must be a real number"),
    (lambda: NoiseConfig(delay=float("nan")), "delay=nan must be a whole number"),
    (lambda: NoiseConfig(sigma_q="x"), "sigma_q='x' must be a real number"),
    (lambda: SMCGains(lam="5"), r"lam='5' must be a real number"),
])
def test_values_of_the_wrong_kind_are_config_errors(make, match):
    with pytest.raises(ConfigError, match=match):
        make()


def test_an_observer_that_cannot_be_discretized_is_one_line(tmp_path: Path, capsys):
    code, _, err = cli(["run", "--set", "controller.observer.epsilon=1e-300", "--duration",
                        "0.01", "--out", str(tmp_path / "r.npz")], capsys)
    assert code == 2
    assert_one_line_error(err, "the observer cannot be discretized at dt=0.001 s")


def test_simulate_many_says_what_a_run_must_be():
    from ofsmc.sim import simulate_many

    robot = get_robot("two_link_planar", "masses")
    with pytest.raises(ConfigError, match=r"run 0 is tuple of 2; expected a tuple \(plant_robot"):
        simulate_many([(robot, controller("asmc"))])


def test_a_closed_pipe_ends_quietly():
    """``ofsmc run --list | head -0``: the reader has gone; no BrokenPipeError traceback."""
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
    proc = subprocess.Popen([sys.executable, "-m", "ofsmc", "run", "--list"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env)
    proc.stdout.close()
    err = proc.stderr.read().decode()
    proc.wait(timeout=120)
    assert proc.returncode in (0, 141) and "Traceback" not in err, err


def test_default_output_goes_under_out_whatever_the_robot_path(tmp_path: Path, monkeypatch,
                                                               capsys):
    urdf = _urdf(tmp_path / "models", TWO_LINK, "arm.urdf") if (tmp_path / "models").mkdir() \
        is None else None
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    code, _, err = cli(["run", "--robot", str(urdf.resolve()), "--controller", "smc",
                          "--duration", "0.05"], capsys)
    assert code == 0, err
    assert (work / "out" / "arm-smc.npz").is_file()
    assert list((tmp_path / "models").iterdir()) == [urdf]
