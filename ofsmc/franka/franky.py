"""franky-sim, the protocol-level simulator of an FR3 (MuJoCo behind Franka's own network
protocol), started in its own process for a test or a benchmark: ``with franky_sim() as host``.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from ofsmc.errors import RobotInterfaceError

__all__ = ["franky_sim", "franky_sim_command"]


def franky_sim_command() -> str | None:
    """The ``franky-sim`` command: on ``PATH``, or beside this Python (a virtual environment
    not activated); ``None`` when it is not installed."""
    found = shutil.which("franky-sim")
    if found:
        return found
    beside = Path(sys.executable).parent / "franky-sim"
    return str(beside) if beside.is_file() else None


@contextmanager
def franky_sim(simulator: str = "mujoco", *, timeout: float = 120.0,
               log: Path | None = None) -> Iterator[tuple[str, subprocess.Popen]]:
    """A franky-sim server for the duration of the block: ``(host, process)``, the host
    being the address it prints once it listens (127.0.0.1, or the next loopback address
    when another server holds that one). The process gets SIGINT at the end (then a kill).

    Raises:
        RobotInterfaceError: franky-sim is not installed or did not start in ``timeout`` [s].
    """
    command = franky_sim_command()
    if command is None:
        raise RobotInterfaceError("franky-sim is not installed: pip install 'ofsmc[franka-sim]'")
    env = dict(os.environ, PYTHONUNBUFFERED="1", OPENBLAS_NUM_THREADS="1")
    proc = subprocess.Popen([command, "-s", simulator], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, env=env)
    lines: list[str] = []
    found: list[str] = []
    ready = threading.Event()

    def read() -> None:  # the address comes in one line; the rest is kept for the error
        for line in proc.stdout:
            lines.append(line)
            if "Connect to the server using" in line and not found:
                found.append(line.split("'")[1])
                ready.set()
        ready.set()

    threading.Thread(target=read, daemon=True).start()
    try:
        if not ready.wait(timeout) or not found:
            raise RobotInterfaceError("franky-sim did not start:\n" + "".join(lines))
        if log is not None:
            log.write_text("".join(lines))
        yield found[0], proc
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
