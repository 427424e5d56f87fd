"""Regenerate the built-in URDFs in models/urdf/ (run from the repository root)."""

from __future__ import annotations

import math
from pathlib import Path

from ofsmc.robot.chain import ChainLink, serial_chain_urdf

OUT = Path(__file__).resolve().parents[1] / "models" / "urdf"


def two_link_planar() -> str:
    """The paper's robot, eq. (25): l = 1 m, point masses of 10 kg at the link tips, g = 0.

    Joints turn about z, so gravity (along −z) does no work: the arm is horizontal.
    """
    link = dict(joint_type="revolute", axis=(0.0, 0.0, 1.0), mass=10.0, com=(1.0, 0.0, 0.0),
                effort=300.0, velocity=20.0, lower=-math.pi, upper=math.pi,
                visual_tip=(1.0, 0.0, 0.0), radius=0.04)
    return serial_chain_urdf("two_link_planar", [
        ChainLink(origin_xyz=(0.0, 0.0, 0.0), **link),
        ChainLink(origin_xyz=(1.0, 0.0, 0.0), **link),
    ])


def rod(mass: float, length: float, radius: float) -> tuple[float, ...]:
    """Inertia of a solid cylinder along x about its centre: (ixx, ixy, ixz, iyy, iyz, izz)."""
    axial = 0.5 * mass * radius**2
    transverse = mass * (3 * radius**2 + length**2) / 12.0
    return (axial, 0.0, 0.0, transverse, 0.0, transverse)


def three_link_planar_vertical() -> str:
    """A vertical 3-link arm (joints about y, gravity in the plane) with distributed inertias."""
    lengths, masses, efforts = (0.6, 0.5, 0.4), (4.0, 3.0, 2.0), (150.0, 80.0, 40.0)
    radius = 0.04
    links = []
    for i, (length, mass, effort) in enumerate(zip(lengths, masses, efforts, strict=True)):
        links.append(ChainLink(
            joint_type="revolute",
            origin_xyz=(lengths[i - 1], 0.0, 0.0) if i else (0.0, 0.0, 0.0),
            axis=(0.0, 1.0, 0.0), mass=mass, com=(length / 2, 0.0, 0.0),
            inertia=rod(mass, length, radius), effort=effort, velocity=6.0,
            lower=-math.pi, upper=math.pi, visual_tip=(length, 0.0, 0.0), radius=radius,
        ))
    return serial_chain_urdf("three_link_planar_vertical", links)


def main() -> None:
    OUT.mkdir(parents=True, exist_ok=True)
    for name, text in (("two_link_planar", two_link_planar()),
                       ("three_link_planar_vertical", three_link_planar_vertical())):
        (OUT / f"{name}.urdf").write_text(text)
        print(f"wrote {OUT / name}.urdf")


if __name__ == "__main__":
    main()
