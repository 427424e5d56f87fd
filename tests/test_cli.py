"""The command line, called through main(argv) as a user would type it."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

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
