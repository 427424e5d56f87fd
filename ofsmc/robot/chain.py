"""Write serial chains as URDF: the built-in planar robots and random test chains come from here."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass

from ofsmc.errors import ConfigError

__all__ = ["ChainLink", "serial_chain_urdf"]

Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class ChainLink:
    """One joint and the link it moves.

    Attributes:
        joint_type: ``revolute``, ``continuous`` or ``prismatic``.
        origin_xyz: joint frame in the parent link's frame [m].
        origin_rpy: joint frame orientation (roll, pitch, yaw) [rad].
        axis: joint axis in the joint frame (unit vector).
        mass: link mass [kg].
        com: centre of mass in the link frame [m].
        inertia: ``(ixx, ixy, ixz, iyy, iyz, izz)`` about the centre of mass [kg·m²].
        effort: effort limit [N·m or N]; velocity: velocity limit [rad/s or m/s].
        lower, upper: position limits [rad or m] (ignored for continuous joints).
        visual_tip: if given, a cylinder is drawn from the link origin to this point and a sphere
            at the centre of mass.
        radius: visual radius [m].
    """

    joint_type: str = "revolute"
    origin_xyz: Vec3 = (0.0, 0.0, 0.0)
    origin_rpy: Vec3 = (0.0, 0.0, 0.0)
    axis: Vec3 = (0.0, 0.0, 1.0)
    mass: float = 1.0
    com: Vec3 = (0.0, 0.0, 0.0)
    inertia: tuple[float, float, float, float, float, float] = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    effort: float = 100.0
    velocity: float = 10.0
    lower: float = -math.pi
    upper: float = math.pi
    visual_tip: Vec3 | None = None
    radius: float = 0.03

    def __post_init__(self) -> None:
        if self.joint_type not in ("revolute", "continuous", "prismatic"):
            raise ConfigError(
                f"joint_type={self.joint_type!r} must be revolute, continuous or prismatic"
            )
        if not self.mass > 0:
            raise ConfigError(f"mass={self.mass!r} must be > 0")


def _fmt(values: Sequence[float]) -> str:
    return " ".join(f"{float(v):.12g}" for v in values)


def serial_chain_urdf(name: str, links: Sequence[ChainLink], *, base_radius: float = 0.05) -> str:
    """The URDF text of a fixed-base serial chain ``base_link → link1 → … → linkN → tip``.

    Joints are named ``joint1`` … ``jointN``; a massless ``tip`` link is fixed at the last link's
    ``visual_tip`` (or its origin) so an end-effector frame exists.
    """
    if not links:
        raise ConfigError("links must hold at least one ChainLink")
    robot = ET.Element("robot", name=name)
    mat = ET.SubElement(robot, "material", name="grey")
    ET.SubElement(mat, "color", rgba="0.6 0.6 0.65 1")
    mat = ET.SubElement(robot, "material", name="orange")
    ET.SubElement(mat, "color", rgba="0.95 0.5 0.1 1")
    base = ET.SubElement(robot, "link", name="base_link")
    vis = ET.SubElement(base, "visual")
    geom = ET.SubElement(vis, "geometry")
    ET.SubElement(geom, "cylinder", radius=f"{base_radius:g}", length=f"{2 * base_radius:g}")
    ET.SubElement(vis, "material", name="grey")
    parent = "base_link"
    for i, spec in enumerate(links, start=1):
        child = f"link{i}"
        link = ET.SubElement(robot, "link", name=child)
        inertial = ET.SubElement(link, "inertial")
        ET.SubElement(inertial, "origin", xyz=_fmt(spec.com), rpy="0 0 0")
        ET.SubElement(inertial, "mass", value=f"{spec.mass:.12g}")
        ixx, ixy, ixz, iyy, iyz, izz = spec.inertia
        ET.SubElement(
            inertial, "inertia", ixx=f"{ixx:.12g}", ixy=f"{ixy:.12g}", ixz=f"{ixz:.12g}",
            iyy=f"{iyy:.12g}", iyz=f"{iyz:.12g}", izz=f"{izz:.12g}",
        )
        if spec.visual_tip is not None:
            _add_rod_visual(link, spec.visual_tip, spec.radius)
            vis = ET.SubElement(link, "visual")
            ET.SubElement(vis, "origin", xyz=_fmt(spec.com), rpy="0 0 0")
            geom = ET.SubElement(vis, "geometry")
            ET.SubElement(geom, "sphere", radius=f"{2 * spec.radius:g}")
            ET.SubElement(vis, "material", name="orange")
        joint = ET.SubElement(robot, "joint", name=f"joint{i}", type=spec.joint_type)
        ET.SubElement(joint, "parent", link=parent)
        ET.SubElement(joint, "child", link=child)
        ET.SubElement(joint, "origin", xyz=_fmt(spec.origin_xyz), rpy=_fmt(spec.origin_rpy))
        ET.SubElement(joint, "axis", xyz=_fmt(spec.axis))
        limit = {"effort": f"{spec.effort:g}", "velocity": f"{spec.velocity:g}"}
        if spec.joint_type != "continuous":
            limit.update(lower=f"{spec.lower:.12g}", upper=f"{spec.upper:.12g}")
        ET.SubElement(joint, "limit", **limit)
        parent = child
    tip = ET.SubElement(robot, "link", name="tip")
    del tip
    joint = ET.SubElement(robot, "joint", name="tip_joint", type="fixed")
    ET.SubElement(joint, "parent", link=parent)
    ET.SubElement(joint, "child", link="tip")
    last = links[-1]
    ET.SubElement(joint, "origin", xyz=_fmt(last.visual_tip or (0.0, 0.0, 0.0)), rpy="0 0 0")
    ET.indent(robot)
    return '<?xml version="1.0"?>\n' + ET.tostring(robot, encoding="unicode") + "\n"


def _add_rod_visual(link: ET.Element, tip: Vec3, radius: float) -> None:
    """A cylinder from the link origin to ``tip`` (URDF cylinders lie along their z axis)."""
    x, y, z = tip
    length = math.sqrt(x * x + y * y + z * z)
    if length == 0:
        return
    pitch = math.acos(max(-1.0, min(1.0, z / length)))
    yaw = math.atan2(y, x)
    vis = ET.SubElement(link, "visual")
    ET.SubElement(vis, "origin", xyz=_fmt((x / 2, y / 2, z / 2)), rpy=_fmt((0.0, pitch, yaw)))
    geom = ET.SubElement(vis, "geometry")
    ET.SubElement(geom, "cylinder", radius=f"{radius:g}", length=f"{length:.12g}")
    ET.SubElement(vis, "material", name="grey")
