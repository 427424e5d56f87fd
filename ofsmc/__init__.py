"""ofsmc: output-feedback adaptive sliding-mode control for any URDF robot arm.

The errors are imported at once (light); the robot layer (Pinocchio, numba) on first use of
``ofsmc.load_robot``, ``ofsmc.Robot`` or ``ofsmc.known_robots``.
"""

from ofsmc._numba_cache import use_source_keyed_cache

use_source_keyed_cache()  # before any kernel is defined (see ofsmc/_numba_cache.py)

from ofsmc._lazy import lazy_attributes  # noqa: E402
from ofsmc.errors import (  # noqa: E402
    ConfigError,
    IdentificationError,
    MeasurementError,
    OfsmcError,
    OutputError,
    ResultFileError,
    RobotLoadError,
    RobotModelError,
    ShapeError,
)

__version__ = "0.2.0"

__getattr__, _lazy_dir = lazy_attributes(__name__, {
    "Robot": "ofsmc.robot.model", "known_robots": "ofsmc.robot.sources",
    "load_robot": "ofsmc.robot.loading"})


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_lazy_dir()))


__all__ = [
    "ConfigError",
    "IdentificationError",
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
