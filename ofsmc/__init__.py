"""ofsmc: output-feedback adaptive sliding-mode control for any URDF robot arm."""

from ofsmc.errors import (
    ConfigError,
    MeasurementError,
    OfsmcError,
    OutputError,
    ResultFileError,
    RobotLoadError,
    RobotModelError,
    ShapeError,
)
from ofsmc.robot import Robot, known_robots, load_robot

__version__ = "0.2.0"

__all__ = [
    "ConfigError",
    "MeasurementError",
    "OfsmcError",
    "OutputError",
    "ResultFileError",
    "Robot",
    "RobotLoadError",
    "RobotModelError",
    "ShapeError",
    "__version__",
    "known_robots",
    "load_robot",
]
