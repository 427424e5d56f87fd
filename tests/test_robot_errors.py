"""Bad robot input gets an error that says what was wrong and what was expected."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from conftest import get_robot

import ofsmc
from ofsmc.errors import ConfigError, RobotLoadError, RobotModelError, ShapeError
from ofsmc.robot.chain import ChainLink, serial_chain_urdf

LINK = """<link name="{name}"><inertial><origin xyz="0 0 0"/><mass value="{mass}"/>
<inertia ixx="{ixx}" ixy="0" ixz="0" iyy="{iyy}" iyz="0" izz="{izz}"/></inertial></link>"""


def write(tmp_path: Path, body: str) -> Path:
    path = tmp_path / "robot.urdf"
    path.write_text(f'<?xml version="1.0"?>\n<robot name="r">{body}</robot>\n')
    return path


def one_joint(joint_type="revolute", mass=1.0, ixx=0.1, iyy=0.1, izz=0.1) -> str:
    return (
        LINK.format(name="base", mass=1, ixx=0.1, iyy=0.1, izz=0.1)
        + LINK.format(name="l1", mass=mass, ixx=ixx, iyy=iyy, izz=izz)
        + f'<joint name="j1" type="{joint_type}"><parent link="base"/><child link="l1"/>'
        + '<axis xyz="0 0 1"/><limit effort="10" velocity="1" lower="-1" upper="1"/></joint>'
    )


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(RobotLoadError, match="URDF file not found: .*nothere.urdf"):
        ofsmc.load_robot(tmp_path / "nothere.urdf")


def test_malformed_xml(tmp_path: Path) -> None:
    path = tmp_path / "bad.urdf"
    path.write_text('<robot name="r"><link name="a"></robot>')
    with pytest.raises(RobotLoadError, match="malformed XML"):
        ofsmc.load_robot(path)


def test_unknown_name_lists_known() -> None:
    with pytest.raises(RobotLoadError, match="unknown robot 'pandaa'.*two_link_planar.*panda"):
        ofsmc.load_robot("pandaa")


def test_floating_base(tmp_path: Path) -> None:
    path = write(tmp_path, one_joint("floating"))
    with pytest.raises(RobotModelError, match="'j1' is floating.*fixed-base"):
        ofsmc.load_robot(path)


def test_no_actuated_joint(tmp_path: Path) -> None:
    path = write(tmp_path, one_joint("fixed"))
    with pytest.raises(RobotModelError, match="no actuated joint"):
        ofsmc.load_robot(path)


def test_zero_mass_moving_link(tmp_path: Path) -> None:
    path = write(tmp_path, one_joint(mass=0.0))
    with pytest.raises(RobotModelError, match="joint 'j1' has mass 0 kg; expected a mass > 0"):
        ofsmc.load_robot(path)


def test_negative_mass(tmp_path: Path) -> None:
    path = write(tmp_path, one_joint(mass=-2.0))
    with pytest.raises(RobotModelError, match="link 'l1' has mass -2 kg"):
        ofsmc.load_robot(path)


def test_triangle_inequality(tmp_path: Path) -> None:
    path = write(tmp_path, one_joint(ixx=0.1, iyy=0.1, izz=0.5))
    with pytest.raises(RobotModelError, match="triangle inequality"):
        ofsmc.load_robot(path)


def test_lock_unknown_joint() -> None:
    with pytest.raises(RobotModelError, match="cannot lock 'elbow'.*expected one of"):
        ofsmc.load_robot("ur5", lock=["elbow"])


def test_lock_everything(tmp_path: Path) -> None:
    path = tmp_path / "c.urdf"
    path.write_text(serial_chain_urdf("c", [ChainLink(inertia=(0.1, 0, 0, 0.1, 0, 0.1))]))
    with pytest.raises(RobotModelError, match="every joint is locked"):
        ofsmc.load_robot(path, lock=["joint1"])


def test_lock_with_values() -> None:
    robot = ofsmc.load_robot("ur5", lock={"wrist_3_joint": 0.5})
    assert robot.nv == 5 and robot.locked == {"wrist_3_joint": 0.5}


def test_unknown_parameterization() -> None:
    with pytest.raises(ConfigError, match="params='mass' is not a parameterization"):
        ofsmc.load_robot("two_link_planar", params="mass")


def test_unknown_payload_body() -> None:
    with pytest.raises(ConfigError, match="payload body 'hand' is not a moving body"):
        ofsmc.load_robot("two_link_planar", params="payload", payload_body="hand")


def test_shapes_checked_on_every_call() -> None:
    robot = get_robot("two_link_planar", "masses")
    with pytest.raises(ShapeError, match=r"q: expected shape \(2,\) but found \(3,\)"):
        robot.mass_matrix(np.zeros(3))
    with pytest.raises(ShapeError, match=r"v_r: expected shape \(2,\)"):
        robot.regressor(np.zeros(2), np.zeros(2), np.zeros(1), np.zeros(2))
    with pytest.raises(ShapeError, match="expected finite values"):
        robot.gravity(np.array([np.nan, 0.0]))
    with pytest.raises(ShapeError, match=r"theta: expected shape \(2,\)"):
        robot.with_theta(np.ones(3))


def test_with_theta_rejects_negative_mass() -> None:
    robot = get_robot("two_link_planar", "masses")
    with pytest.raises(RobotModelError, match="mass -1 kg"):
        robot.with_theta(np.array([-1.0, 10.0]))


def test_errors_share_one_root() -> None:
    for err in (ConfigError, RobotLoadError, RobotModelError, ShapeError):
        assert issubclass(err, ofsmc.OfsmcError) and issubclass(err, ValueError)
