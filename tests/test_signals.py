"""Interruptions (:mod:`ofsmc._signals`): a Ctrl-C or SIGTERM at any moment stops a run, a
sweep or the paper with its status and log kept, and leaves no worker behind; waits are for
events, never fixed sleeps."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import cli

from ofsmc.bench import RowCache, make_rows, run_rows
from ofsmc.sim import load_result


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


def _catches(pid: int, sig: int) -> bool:
    """Whether process ``pid`` has a handler for ``sig`` (its ``SigCgt`` mask in /proc)."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("SigCgt:"):
                return bool(int(line.split()[1], 16) >> (int(sig) - 1) & 1)
    except OSError:
        pass
    return False


def _wait_until(event, what: str, timeout: float, poll: float = 0.005, alive=None) -> None:
    """Poll ``event()`` until it holds, failing with ``what`` after ``timeout`` seconds (a
    deadline for a loaded machine, never a guessed time: it returns as soon as the event
    comes) or when the process ``alive`` ends first."""
    deadline = time.monotonic() + timeout
    while not event():
        assert alive is None or alive.poll() is None, f"the child ended before {what}"
        assert time.monotonic() < deadline, f"no {what} within {timeout} s"
        time.sleep(poll)


def _wait_until_caught(proc: subprocess.Popen, sig: int, timeout: float = 120.0) -> None:
    """Wait until the child handles ``sig``: an event, not a time."""
    _wait_until(lambda: _catches(proc.pid, sig), f"handler for signal {sig}", timeout,
                alive=proc)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_at_any_moment_of_the_start_stops_the_run(sig, tmp_path: Path):
    """During the imports (trimesh swallows a KeyboardInterrupt in its own), the robot's load
    or the kernels' — the command stops with 128 + the signal and no traceback, and never runs
    on to completion. The signal is sent at an event of the child's start — the moment ofsmc's
    main installs its handlers, before the heavy imports it defers — never after a guessed
    time. (Earlier than that the interpreter itself is starting: not ofsmc's to handle.)"""
    proc = _spawn(["run", "--duration", "2000", "--out", str(tmp_path / "r.npz")], tmp_path)
    _wait_until_caught(proc, signal.SIGTERM)  # ofsmc's own handler: its main has begun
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
    _wait_until(lambda: len(_descendants(proc.pid)) >= 2, "start of the pool's two workers",
                300.0, poll=0.1, alive=proc)  # the pool forks after the start
    workers = _descendants(proc.pid)
    proc.kill()
    proc.communicate(timeout=30)

    def running(w: int) -> bool:
        try:
            return "Z" not in Path(f"/proc/{w}/stat").read_text().rsplit(")", 1)[1][:3]
        except OSError:
            return False

    # they die with their parent (PDEATHSIG at once; the watchdog within 0.5 s)
    _wait_until(lambda: not any(running(w) for w in workers), "end of the orphaned workers",
                60.0, poll=0.1)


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


def test_a_double_tap_interrupts_once(monkeypatch) -> None:
    """A second Ctrl-C right after the first is recorded, not raised (it could otherwise land
    between the shielded blocks that keep the log and save it); a later one raises again. The
    module's clock is the test's: "later" is set, not slept."""
    import types

    import ofsmc._signals as sg
    from ofsmc._signals import SETTLE, exit_code, terminate_as_interrupt

    now = [1000.0]
    monkeypatch.setattr(sg, "time", types.SimpleNamespace(monotonic=lambda: now[0]))

    caught = 0
    with terminate_as_interrupt():  # raise_signal: delivered before it returns, no waiting
        try:
            signal.raise_signal(signal.SIGINT)
        except KeyboardInterrupt:
            caught += 1
        signal.raise_signal(signal.SIGINT)  # within SETTLE of the first: recorded only
        assert caught == 1 and exit_code() == 130
        now[0] += SETTLE + 0.1  # past the window
        with pytest.raises(KeyboardInterrupt):
            signal.raise_signal(signal.SIGTERM)
    assert exit_code() == 143



def test_a_signal_held_while_saving_stops_the_next_work_of_a_command_only() -> None:
    """A Ctrl-C that lands in a deferred block (a run being saved) is not dropped: inside a
    command the next checkpoint raises it (``ofsmc paper`` with workers once went on to the
    end and exited 0); ofsmc as a library records it for the caller only."""
    from ofsmc._signals import (
        deferred_interrupts,
        pending_interrupt,
        raise_if_interrupted,
        terminate_as_interrupt,
    )

    with terminate_as_interrupt():
        with deferred_interrupts("saving") as got:
            os.kill(os.getpid(), signal.SIGINT)
        assert got == [signal.SIGINT] and pending_interrupt()
        with pytest.raises(KeyboardInterrupt):
            raise_if_interrupted("the next run")
    with deferred_interrupts("saving") as got:  # a library call: nothing kept beyond `got`
        os.kill(os.getpid(), signal.SIGINT)
    assert got == [signal.SIGINT] and not pending_interrupt()
    raise_if_interrupted("the next run")
