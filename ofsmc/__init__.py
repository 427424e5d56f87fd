"""ofsmc: output-feedback adaptive sliding-mode control for any URDF robot arm."""

from ofsmc.errors import (
    ConfigError,
    OfsmcError,
    ResultFileError,
    RobotLoadError,
    RobotModelError,
    ShapeError,
)
from ofsmc.robot import Robot, known_robots, load_robot

__version__ = "0.1.0"

__all__ = [
    "ConfigError",
    "OfsmcError",
    "ResultFileError",
    "Robot",
    "RobotLoadError",
    "RobotModelError",
    "ShapeError",
    "__version__",
    "known_robots",
    "load_robot",
]
