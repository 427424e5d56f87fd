"""The exception hierarchy of ofsmc: one root, specific errors that also subclass a built-in."""

from __future__ import annotations

__all__ = [
    "ConfigError",
    "IdentificationError",
    "MeasurementError",
    "NoCompiledForm",
    "OfsmcError",
    "OutputError",
    "PlantMismatchError",
    "ReplayError",
    "ResultFileError",
    "RobotInterfaceError",
    "RobotLoadError",
    "RobotModelError",
    "ShapeError",
    "TreeUnsupported",
]


class OfsmcError(Exception):
    """Root of every error raised by ofsmc."""


class ShapeError(OfsmcError, ValueError):
    """An array argument has the wrong shape or holds non-finite values."""


class MeasurementError(OfsmcError, ValueError):
    """A sample given to a controller or observer is unusable (non-finite value, time not
    increasing). Raised before any state is touched: the caller can hold the last torque or
    stop, and the next good sample continues as if the bad one never came."""


class OutputError(OfsmcError, OSError):
    """An output file or folder cannot be written (checked before a long run starts)."""


class ConfigError(OfsmcError, ValueError):
    """A configuration value breaks its rule (e.g. a gain that must be positive)."""


class RobotLoadError(OfsmcError, ValueError):
    """A robot source cannot be found or parsed (missing file, bad XML, unknown name)."""


class RobotModelError(OfsmcError, ValueError):
    """A robot loads but is not a model ofsmc can control (floating base, bad inertia, ...)."""


class ResultFileError(OfsmcError, ValueError):
    """A result file is missing, truncated or not an ofsmc result."""


class IdentificationError(OfsmcError, ValueError):
    """The data cannot identify what was asked (wrong robot, too few samples, not excited,
    outliers, a log that diverged) or a parameters file is not of this robot."""


class PlantMismatchError(OfsmcError, ValueError):
    """MuJoCo's reading of the URDF does not give Pinocchio's dynamics."""


class RobotInterfaceError(OfsmcError, RuntimeError):
    """A real robot's interface (libfranka, its network protocol) cannot be used: no
    connection, a refused command, a robot that is not in a state to be controlled."""


class ReplayError(OfsmcError, RuntimeError):
    """The replay cannot be built (meshcat missing, robot not found, ...)."""


class NoCompiledForm(OfsmcError, NotImplementedError):
    """A part (controller, velocity source, model) has no compiled form (the reason says
    why): its controller steps in Python and its runs take the Pinocchio path."""


class TreeUnsupported(NoCompiledForm):
    """The model has a joint the compiled tree does not know (the reason says which): the
    Pinocchio path runs it instead."""
