"""The parameters file (``ofsmc identify --out``): its format, version and reader, and the
robot's θ and π from it. In the robot layer: loading a robot with a parameters file
(``load_robot(..., theta=path)``) reads it without identification."""

from __future__ import annotations

import json
import logging
import math
from pathlib import Path
from typing import Any

import numpy as np

from ofsmc._validation import FloatArray
from ofsmc.errors import IdentificationError

logger = logging.getLogger(__name__)

__all__ = ["PARAMETERS_FORMAT", "PARAMETERS_VERSION", "check_kinematics", "parameters_pi",
           "parameters_theta", "read_parameters"]

#: the parameters file's format name
PARAMETERS_FORMAT = "ofsmc-parameters"
#: the parameters-file version this ofsmc writes (1: 0.2's, without the kinematics)
PARAMETERS_VERSION = 2


def check_kinematics(path: Path, signature, robot, what: str) -> None:
    """Refuse a file whose recorded kinematic signature (
    :meth:`~ofsmc.robot.Robot.kinematic_signature`) is not ``robot``'s (a file without one, from an
    older ofsmc, is
    checked by its joint names only, with a warning)."""
    from ofsmc.robot.model import same_kinematics

    if signature is None:
        logger.warning("%s: records no kinematics (written by an older ofsmc): checked against "
                    "%s by its joint names only", path, robot.name)
        return
    if not same_kinematics(signature, robot):
        raise IdentificationError(
            f"{path}: {what} moves unlike {robot.name} ({robot.source.urdf}): the joints share "
            f"names but not their placements or axes (e.g. ur3 and ur5); give the robot it "
            "was made with (--robot)")


def read_parameters(path: str | Path) -> dict[str, Any]:
    """A parameters file written by ``Identification.save`` (:class:`ofsmc.ident.Identification`),
    checked: its format and
    version, and that ``theta``, ``pi`` (or null), ``names`` and ``joint_names`` have the
    types and lengths they must (the robot is checked by :func:`parameters_pi`).

    Raises:
        IdentificationError: naming the file and the field.
    """
    path = Path(path)
    try:
        data = json.loads(path.read_bytes().decode("utf-8"))
    except (OSError, ValueError) as err:
        raise IdentificationError(f"{path}: not a parameters file ({err})") from None
    if not isinstance(data, dict) or data.get("format") != PARAMETERS_FORMAT:
        raise IdentificationError(f"{path}: not an ofsmc parameters file (format "
                                  "'ofsmc-parameters', from ofsmc identify --out)")
    version = data.get("version")
    if isinstance(version, bool) or version not in range(1, PARAMETERS_VERSION + 1):
        raise IdentificationError(f"{path}: parameters version {version!r}; this ofsmc reads "
                                  f"versions 1 to {PARAMETERS_VERSION}")

    def numbers(name: str, *, optional: bool = False) -> None:
        value = data.get(name)
        if value is None and optional:
            return
        if not isinstance(value, list) or not value or not all(
                isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)
                for x in value):
            raise IdentificationError(f"{path}: {name} must be a list of finite numbers"
                                      + (" or null" if optional else ""))

    numbers("theta")
    numbers("pi", optional=True)
    if version >= 2:
        numbers("kinematics")
    for name in ("names", "joint_names"):
        value = data.get(name)
        if not isinstance(value, list) or not all(isinstance(x, str) for x in value):
            raise IdentificationError(f"{path}: {name} must be a list of names")
    if len(data["names"]) != len(data["theta"]):
        raise IdentificationError(f"{path}: {len(data['theta'])} values in theta for "
                                  f"{len(data['names'])} names")
    data["_path"] = str(path)
    return data


def parameters_pi(data: dict, robot) -> FloatArray:
    """The full π of a parameters file for ``robot`` (its kinematics must match; a version-1
    file, which has none, by its joint names): the identified full parameters, or the base
    ones mapped through the base parameterization (a representative π, physical or not).

    Raises:
        IdentificationError: the file is of another robot, or its π or θ is of another size.
    """
    where = data.get("_path", "the parameters")
    if list(data.get("joint_names") or []) != list(robot.joint_names):
        raise IdentificationError(
            f"{where}: the parameters are of {data.get('robot')!r} (joints "
            f"{data.get('joint_names')}), not of {robot.name} ({list(robot.joint_names)})")
    check_kinematics(Path(where), data.get("kinematics"), robot,
                      f"the robot the parameters were identified on ({data.get('robot')!r})")
    nb = robot.pi.size // 10
    if data.get("pi") is not None:
        pi = np.asarray(data["pi"], dtype=float)
        if pi.shape != (10 * nb,):
            raise IdentificationError(f"{where}: pi has {pi.size} values; {robot.name} has "
                                      f"{nb} bodies (10 each: {10 * nb})")
        return pi
    base = robot.with_parameterization("base")
    theta = np.asarray(data["theta"], dtype=float)
    size = base.parameterization.inertial_size
    if theta.size < size:
        raise IdentificationError(f"{where}: theta has {theta.size} values; {robot.name}'s "
                                  f"base parameters are {size}")
    return base.parameterization.pi(np.concatenate(
        [theta[:size], np.zeros(base.parameterization.size - size)]))


def parameters_theta(data: dict, robot) -> FloatArray:
    """``robot``'s θ from a parameters file: the inertial part from the file's π in
    ``robot``'s parameterization, and each joint term (friction, armature) of ``robot`` that
    the file identified; the others keep ``robot``'s values."""
    par = robot.parameterization
    theta = np.array(robot.theta, dtype=float)
    theta[: par.inertial_size] = par.theta_of(parameters_pi(data, robot))
    found = dict(zip(data.get("names") or [], data.get("theta") or [], strict=False))
    for i in range(par.inertial_size, par.size):
        if par.names[i] in found:
            theta[i] = float(found[par.names[i]])
    return theta


