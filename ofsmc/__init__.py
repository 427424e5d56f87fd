"""ofsmc: output-feedback adaptive sliding-mode control for any URDF robot arm."""

from ofsmc._numba_cache import use_source_keyed_cache

use_source_keyed_cache()  # before any kernel is defined (see ofsmc/_numba_cache.py)

from ofsmc.errors import (  # noqa: E402
    ConfigError,
    MeasurementError,
    OfsmcError,
    OutputError,
    ResultFileError,
    RobotLoadError,
    RobotModelError,
    ShapeError,
)
from ofsmc.robot import Robot, known_robots, load_robot  # noqa: E402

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
