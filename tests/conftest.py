"""Shared fixtures: robots (loaded once per session) and random states."""

from __future__ import annotations

import os
import re
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MPLBACKEND", "Agg")

import numpy as np
import pytest

import ofsmc

BUILTIN = ("two_link_planar", "three_link_planar_vertical")
EXAMPLE_ARMS = ("panda", "ur3", "ur5", "ur10", "kinova", "z1", "xarm7", "so101")
PARAMS = ("full", "masses", "payload", "base")

_cache: dict[tuple[str, str], ofsmc.Robot] = {}


def get_robot(name: str, params: str = "full") -> ofsmc.Robot:
    """A robot loaded once per test session (robots are not mutated by the tests)."""
    key = (name, params)
    if key not in _cache:
        _cache[key] = ofsmc.load_robot(name, params=params)
    return _cache[key]


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)


@pytest.fixture(scope="session")
def two_link() -> ofsmc.Robot:
    return get_robot("two_link_planar", "masses")


@pytest.fixture(scope="session")
def panda() -> ofsmc.Robot:
    return get_robot("panda", "full")


def random_state(robot: ofsmc.Robot, rng: np.random.Generator):
    """(q, v, v_r, a_r): q within limits, the rest standard normal."""
    q = robot.random_configuration(rng)
    v, vr, ar = rng.standard_normal((3, robot.nv))
    return q, v, vr, ar


def cli(argv, capsys) -> tuple[int, str, str]:
    """``ofsmc ARGV`` in this process: (exit code, stdout, stderr)."""
    from ofsmc.cli import main

    code = main(argv)
    cap = capsys.readouterr()
    return code, cap.out, cap.err


def assert_one_line_error(err: str, pattern: str) -> None:
    """One line of error on stderr (the first-use notice of a cold kernel cache aside: it is
    information, printed before the command runs, and a test run alone may meet it)."""
    assert "Traceback" not in err
    lines = [ln for ln in err.strip().splitlines()
             if ln.strip() and not ln.startswith("ofsmc: first use:")]
    assert len(lines) == 1, err
    assert re.search(pattern, lines[0]), lines[0]


def inverse_dynamics_csv(robot, path: Path, seconds: float = 20.0, reference=None,
                         joint_torque=None) -> Path:
    """Noise-free data: q along a smooth reference, τ = RNEA(q, q̇, q̈) at the samples (plus
    ``joint_torque(q̇, q̈)`` per sample: friction, armature)."""
    import pinocchio as pin

    from ofsmc.reference import SumOfSines
    from ofsmc.scenarios.defaults import default_amplitude_offset

    amp, off = default_amplitude_offset(robot)
    ref = reference or SumOfSines(robot.nv, amplitude=amp, offset=off, frequency=0.25)
    t = np.arange(round(seconds / 1e-3)) * 1e-3
    Q, V, A = ref.sample(t)
    T = np.array([pin.rnea(robot.model, robot.data, robot.configuration(Q[k]), V[k], A[k])
                  + (0.0 if joint_torque is None else joint_torque(V[k], A[k]))
                  for k in range(t.size)])
    header = ",".join(["t", *(f"q_{j}" for j in robot.joint_names),
                       *(f"tau_{j}" for j in robot.joint_names)])
    np.savetxt(path, np.column_stack([t, Q, T]), delimiter=",", fmt="%.17g", header=header,
               comments="")
    return path


URDF_DIR = Path(__file__).resolve().parents[1] / "models" / "urdf"
TWO_LINK = (URDF_DIR / "two_link_planar.urdf").read_text()
THREE_LINK = (URDF_DIR / "three_link_planar_vertical.urdf").read_text()


def urdf_file(folder: Path, text: str, name: str = "r.urdf") -> Path:
    """``text`` written as ``folder/name``."""
    path = folder / name
    path.write_text(text)
    return path


def two_link_controller(name: str, velocity: str = "true"):
    """A controller of the registry on the two-link (masses), for the square-wave reference."""
    from ofsmc.control import ControllerSpec, make_controller
    from ofsmc.reference import FilteredSquareWave

    robot = get_robot("two_link_planar", "masses")
    return make_controller(ControllerSpec(name=name, velocity=velocity), robot,
                           FilteredSquareWave(2), 1e-3)


def rk4_held(robot, q, v, tau, dt: float, substeps: int = 4):
    """``(q, q̇)`` after ``dt`` of the true arm with the torque ``tau`` held (RK4 substeps)."""
    h = dt / substeps
    for _ in range(substeps):
        def f(x, y):
            return y, robot.forward_dynamics(x, y, tau)
        k1 = f(q, v)
        k2 = f(q + 0.5 * h * k1[0], v + 0.5 * h * k1[1])
        k3 = f(q + 0.5 * h * k2[0], v + 0.5 * h * k2[1])
        k4 = f(q + h * k3[0], v + h * k3[1])
        q = q + h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        v = v + h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
    return q, v
