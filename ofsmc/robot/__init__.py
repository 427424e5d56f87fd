"""The robot model layer: loading URDFs, M, C, g, the Slotine–Li regressor, parameterizations."""

from ofsmc.robot.chain import ChainLink, serial_chain_urdf
from ofsmc.robot.loading import load_robot
from ofsmc.robot.model import Robot
from ofsmc.robot.params import PARAMETERIZATIONS, Parameterization
from ofsmc.robot.sources import BUILTIN_ROBOTS, EXAMPLE_ROBOTS, known_robots

__all__ = [
    "BUILTIN_ROBOTS",
    "EXAMPLE_ROBOTS",
    "PARAMETERIZATIONS",
    "ChainLink",
    "Parameterization",
    "Robot",
    "known_robots",
    "load_robot",
    "serial_chain_urdf",
]
