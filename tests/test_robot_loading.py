"""Loading a URDF (:mod:`ofsmc.robot.loading`): bad values refused by name, what other tools
accept accepted, the inertia repair an explicit opt-in, every known robot loads."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from conftest import THREE_LINK, TWO_LINK, cli, urdf_file

import ofsmc
from ofsmc.errors import (
    ConfigError,
    RobotModelError,
)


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
        ofsmc.load_robot(urdf_file(tmp_path, _first(TWO_LINK, old, new)))


def test_zero_range_means_no_range_given(tmp_path: Path, caplog):
    """lower = upper = 0 is urdfdom's default, written by CAD exporters (example-robot-data's
    double pendulum): no range, not a joint that cannot move."""
    text = _first(TWO_LINK, 'lower="-3.14159265359" upper="3.14159265359"', 'lower="0" upper="0"')
    with caplog.at_level("INFO", logger="ofsmc"):
        robot = ofsmc.load_robot(urdf_file(tmp_path, text))
    assert robot.position_lower[0] == -np.inf and robot.position_upper[0] == np.inf
    assert "lower = upper = 0 read as 'no range given'" in caplog.text
    assert ofsmc.load_robot("double_pendulum").nv == 2


def test_zero_effort_and_velocity_mean_no_limit(tmp_path: Path, caplog):
    text = _first(TWO_LINK, 'effort="300" velocity="20"', 'effort="0" velocity="0"')
    with caplog.at_level("INFO", logger="ofsmc"):
        robot = ofsmc.load_robot(urdf_file(tmp_path, text))
    assert robot.effort_limit[0] == np.inf and robot.velocity_limit[0] == np.inf
    assert robot.effort_limit[1] == 300.0
    assert "effort limit 0 read as 'no limit'" in caplog.text


MIMIC = TWO_LINK.replace(
    '<joint name="joint2" type="revolute">',
    '<joint name="joint2" type="revolute">\n    <mimic joint="joint1" multiplier="2" offset="0"/>')


def test_mimic_joints_are_refused_unless_locked(tmp_path: Path):
    path = urdf_file(tmp_path, MIMIC)
    with pytest.raises(RobotModelError,
                       match=r"joint 'joint2' mimics 'joint1'.*--lock joint1,joint2"):
        ofsmc.load_robot(path)
    with pytest.raises(RobotModelError, match="every joint is locked"):
        ofsmc.load_robot(path, lock=["joint1"])  # the follower is locked with its leader


def test_xml_version_zero_loads_but_broken_xml_does_not(tmp_path: Path):
    from ofsmc.errors import RobotLoadError

    zero = urdf_file(tmp_path, TWO_LINK.replace('<?xml version="1.0"?>', '<?xml version="0.0"?>'),
                 "zero.urdf")
    robot = ofsmc.load_robot(zero, params="masses")
    np.testing.assert_allclose(robot.theta, [10.0, 10.0])
    broken = urdf_file(tmp_path, TWO_LINK.replace("</robot>", ""), "broken.urdf")
    with pytest.raises(RobotLoadError, match="malformed XML"):
        ofsmc.load_robot(broken)


def _triangle_breaking(excess: float) -> str:
    """The three-link robot with link2's inertia breaking I1 + I2 ≥ I3 by ``excess``."""
    izz = 0.2 * (1 + excess)
    inertia = f'<inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="{izz:.6f}" />'
    return re.sub(r"(<link name=\"link2\">.*?)<inertia [^>]*/>",
                  lambda m: m.group(1) + inertia, THREE_LINK, count=1, flags=re.S)


def test_inertia_repair_is_an_explicit_opt_in(tmp_path: Path, capsys, rng):
    path = urdf_file(tmp_path, _triangle_breaking(0.135))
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


@pytest.mark.parametrize("name", ofsmc.known_robots())
def test_every_known_robot_loads_and_passes_the_identity(name, rng):
    """A registry-wide invariant: the checks refuse no robot that ofsmc ships or names."""
    robot = ofsmc.load_robot(name)
    q = robot.random_configuration(rng)
    v, vr, ar = rng.standard_normal((3, robot.nv))
    tau = robot.mass_matrix(q) @ ar + robot.coriolis_matrix(q, v) @ vr + robot.gravity(q)
    np.testing.assert_allclose(robot.regressor(q, v, vr, ar) @ robot.theta, tau,
                               atol=1e-9 * max(1.0, np.abs(tau).max()))

