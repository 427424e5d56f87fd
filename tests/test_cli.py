"""The command line, called through main(argv) as a user would type it."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import BUILTIN, TWO_LINK, assert_one_line_error, cli, get_robot, urdf_file

from ofsmc.cli import main
from ofsmc.sim import load_result


@pytest.mark.parametrize("robot", ["two_link_planar", "three_link_planar_vertical", "panda",
                                   "ur5", "kinova"])
def test_run_defaults_on_five_robots(robot: str, tmp_path: Path, capsys) -> None:
    out = tmp_path / f"{robot}.npz"
    code = main(["run", "--robot", robot, "--out", str(out), "--json"])
    payload = json.loads(capsys.readouterr().out)
    assert code == 0 and payload["status"] == "ok"
    for key in ("rms_error", "max_error", "rms_torque", "chattering"):
        assert len(payload[key]) == load_result(out).nv
        assert all(np.isfinite(payload[key]))
    assert max(payload["rms_error"]) < 0.05, payload["rms_error"]
    assert payload["design_warnings"] == []


def test_run_prints_metrics_and_writes_files(tmp_path: Path, capsys) -> None:
    out = tmp_path / "r.npz"
    code = main(["run", "--duration", "1", "--noise", "paper", "--out", str(out), "--plot"])
    text = capsys.readouterr().out
    assert code == 0
    assert "rms e1 [rad]" in text and "chattering" in text and "joint1" in text
    assert out.is_file() and out.with_suffix(".png").is_file()
    assert load_result(out).meta["noise"]["sigma_q"] == 1e-3


def test_run_scenario_with_override(tmp_path: Path, capsys) -> None:
    code = main(["run", "--scenario", "fig4", "--duration", "0.5", "--json",
                 "--set", "controller.observer.epsilon=0.02", "--out", str(tmp_path / "a")])
    payload = json.loads(capsys.readouterr().out)
    assert code == 0 and payload["scenario"] == "fig4"
    meta = load_result(tmp_path / "a.npz").meta
    assert meta["scenario"]["controller"]["observer"]["epsilon"] == 0.02


def test_diverged_run_exits_1_with_status(tmp_path: Path, capsys) -> None:
    code = main(["run", "--scenario", "eps-0.05-nolimit", "--json", "--out",
                 str(tmp_path / "d.npz")])
    payload = json.loads(capsys.readouterr().out)
    assert code == 1 and payload["status"] == "diverged" and payload["t_end"] < 20


@pytest.mark.parametrize("argv, match", [
    (["run", "--robot", "pandaa"], "unknown robot 'pandaa'"),
    (["run", "--controller", "pid"], "controller 'pid' is unknown"),
    (["run", "--scenario", "fig99"], "unknown scenario 'fig99'"),
    (["run", "--noise", "loud"], "expected 'paper', 'none' or SIGMA_Q,SIGMA_TAU"),
    (["run", "--set", "controller.gains.kk=1"], "no field 'kk' in SMCGains"),
    (["run", "--duration", "-2"], "duration=-2 must be > 0"),
])
def test_run_errors_are_clear(argv, match, capsys) -> None:
    assert main(argv) == 2
    assert match in capsys.readouterr().err


def test_list_scenarios(capsys) -> None:
    assert main(["run", "--list"]) == 0
    text = capsys.readouterr().out
    for name in ("fig1", "fig6-model-4", "fig11", "eps-0.05"):
        assert name in text


def test_robots_and_info(capsys) -> None:
    assert main(["robots"]) == 0
    text = capsys.readouterr().out
    assert "two_link_planar" in text and "panda" in text and "kinova" in text
    assert main(["info", "panda", "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["nv"] == 7 and info["theta_size"] == 70 and len(info["effort_limit"]) == 7
    assert main(["info", "kinova"]) == 0
    assert "j2s6s200_joint_1" in capsys.readouterr().out


def test_progress_bar_on_a_terminal() -> None:
    """The run's tqdm bar is drawn on a terminal (a pseudo-terminal of 100 columns here)."""
    import fcntl
    import os
    import pty
    import struct
    import sys
    import termios

    code = ("from ofsmc.cli import ProgressBar; b = ProgressBar('run', unit='s', scale=0.001); "
            "[b(k, 1000) for k in range(0, 1001, 250)]")
    pid, fd = pty.fork()
    if pid == 0:  # pragma: no cover - the child
        os.execv(sys.executable, [sys.executable, "-c", code])
    fcntl.ioctl(fd, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 100, 0, 0))
    out = b""
    while True:
        try:
            chunk = os.read(fd, 4096)
        except OSError:
            break
        if not chunk:
            break
        out += chunk
    os.waitpid(pid, 0)
    text = out.decode(errors="replace")
    assert "run: 100%" in text and "1.0/1.0" in text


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
    (["--dt", "0.001", "--set", "sim.dt=0.002"], r"sim.dt is already given by --dt"),
    (["--set", "sim.duration=0.6", "--set", "sim.duration=0.5"],
     r"sim.duration is already given by --set sim.duration=0.6"),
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


@pytest.mark.parametrize("robot", [*BUILTIN, "panda", "ur5", "kinova"])
@pytest.mark.parametrize("params", ["full", "masses", "payload", "base"])
def test_run_with_every_parameterization(robot, params, tmp_path: Path, capsys):
    code, out, err = cli(["run", "--robot", robot, "--params", params, "--duration", "0.05",
                          "--json", "--out", str(tmp_path / "x.npz")], capsys)
    assert code == 0, err
    payload = json.loads(out)
    assert payload["status"] == "ok" and len(payload["rms_error"]) == get_robot(robot).nv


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
    path = urdf_file(tmp_path, TWO_LINK, "my_arm.urdf")
    code, out, err = cli(["bench", "--robots", str(path), "--controllers", "smc", "--noise", "0",
                          "--duration", "0.05", "--cache", "none", "--lock", "none"], capsys)
    assert code == 0, err
    row = next(ln for ln in out.splitlines() if "smc" in ln)
    assert row.startswith("my_arm.urdf") and str(tmp_path) not in out


def test_an_observer_that_cannot_be_discretized_is_one_line(tmp_path: Path, capsys):
    code, _, err = cli(["run", "--set", "controller.observer.epsilon=1e-300", "--duration",
                        "0.01", "--out", str(tmp_path / "r.npz")], capsys)
    assert code == 2
    assert_one_line_error(err, "the observer cannot be discretized at dt=0.001 s")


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
    urdf = urdf_file(tmp_path / "models", TWO_LINK, "arm.urdf") if (tmp_path / "models").mkdir() \
        is None else None
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    code, _, err = cli(["run", "--robot", str(urdf.resolve()), "--controller", "smc",
                          "--duration", "0.05"], capsys)
    assert code == 0, err
    assert (work / "out" / "arm-smc.npz").is_file()
    assert list((tmp_path / "models").iterdir()) == [urdf]

