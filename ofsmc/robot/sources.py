"""Where robots come from: the built-in URDFs and the arms of example-robot-data.

The example-robot-data wheel (6.x) ships data only, under
``cmeel.prefix/share/example-robot-data/robots/``; its share folder is found through
``importlib.metadata`` and passed to Pinocchio as the package directory, so ``package://`` meshes
resolve.
"""

from __future__ import annotations

import importlib.metadata
import sys
from dataclasses import dataclass
from pathlib import Path

from ofsmc.errors import RobotLoadError

__all__ = ["BUILTIN_ROBOTS", "EXAMPLE_ROBOTS", "RobotSource", "known_robots", "resolve_source"]


@dataclass(frozen=True)
class RobotSource:
    """A resolved robot description.

    Attributes:
        name: short name (``panda``) or the file's stem for a path.
        urdf: path of the URDF file.
        package_dirs: folders searched for ``package://`` URIs.
        srdf: optional SRDF with reference postures used for locked joints.
        lock: joints locked by default (e.g. Panda's fingers), held at the SRDF posture.
        origin: ``builtin``, ``example-robot-data`` or ``path``.
    """

    name: str
    urdf: Path
    package_dirs: tuple[Path, ...] = ()
    srdf: Path | None = None
    lock: tuple[str, ...] = ()
    origin: str = "path"
    reference_posture: str = "default"


# name -> (urdf relative to robots/, srdf relative to robots/ or None, joints locked by default)
_EXAMPLE_ARMS: dict[str, tuple[str, str | None, tuple[str, ...]]] = {
    "panda": (
        "panda_description/urdf/panda.urdf",
        "panda_description/srdf/panda.srdf",
        ("panda_finger_joint1", "panda_finger_joint2"),
    ),
    "ur3": ("ur_description/urdf/ur3_robot.urdf", None, ()),
    "ur5": ("ur_description/urdf/ur5_robot.urdf", "ur_description/srdf/ur5.srdf", ()),
    "ur10": ("ur_description/urdf/ur10_robot.urdf", None, ()),
    "kinova": ("kinova_description/robots/kinova.urdf", "kinova_description/srdf/kinova.srdf", ()),
    "z1": ("z1_description/urdf/z1.urdf", "z1_description/srdf/z1.srdf", ()),
    "xarm7": ("xarm_description/urdf/xarm7.urdf", "xarm_description/srdf/xarm7.srdf", ()),
    "so100": ("so_arm_description/urdf/so100.urdf", None, ()),
    "so101": ("so_arm_description/urdf/so101.urdf", None, ()),
    "double_pendulum": ("double_pendulum_description/urdf/double_pendulum.urdf", None, ()),
}

EXAMPLE_ROBOTS: tuple[str, ...] = tuple(_EXAMPLE_ARMS)


def _builtin_dir() -> Path:
    """The folder holding the built-in URDFs: the source tree's, else the installed copy."""
    tree = Path(__file__).resolve().parents[2] / "models" / "urdf"
    if tree.is_dir():
        return tree
    return Path(sys.prefix) / "share" / "ofsmc" / "urdf"


def _builtin_names() -> tuple[str, ...]:
    folder = _builtin_dir()
    return tuple(sorted(p.stem for p in folder.glob("*.urdf"))) if folder.is_dir() else ()


BUILTIN_ROBOTS: tuple[str, ...] = _builtin_names()


def example_robot_data_share() -> Path:
    """The ``share`` folder of the installed example-robot-data wheel."""
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError as err:
        raise RobotLoadError(
            "example-robot-data is not installed: `pip install example-robot-data`"
        ) from err
    share = Path(str(dist.locate_file("cmeel.prefix/share")))
    if not (share / "example-robot-data" / "robots").is_dir():
        raise RobotLoadError(f"example-robot-data has no robots folder under {share}")
    return share


def known_robots() -> tuple[str, ...]:
    """Every robot name accepted by :func:`ofsmc.robot.load_robot`."""
    return BUILTIN_ROBOTS + EXAMPLE_ROBOTS


def resolve_source(
    source: str | Path, package_dirs: tuple[str | Path, ...] | list[str | Path] = ()
) -> RobotSource:
    """Turn a robot name or a URDF path into a :class:`RobotSource`.

    Raises:
        RobotLoadError: the name is unknown (the message lists the known ones) or the file is
            missing.
    """
    text = str(source)
    if text in BUILTIN_ROBOTS:
        return RobotSource(
            name=text, urdf=_builtin_dir() / f"{text}.urdf", origin="builtin",
            package_dirs=(_builtin_dir(),),
        )
    if text in _EXAMPLE_ARMS:
        share = example_robot_data_share()
        robots = share / "example-robot-data" / "robots"
        urdf, srdf, lock = _EXAMPLE_ARMS[text]
        return RobotSource(
            name=text,
            urdf=robots / urdf,
            package_dirs=(share, *map(Path, package_dirs)),
            srdf=robots / srdf if srdf else None,
            lock=lock,
            origin="example-robot-data",
        )
    path = Path(text).expanduser()
    looks_like_path = path.suffix.lower() in (".urdf", ".xml") or "/" in text or "\\" in text
    if not looks_like_path:
        raise RobotLoadError(
            f"unknown robot {text!r}: expected a URDF path or one of {', '.join(known_robots())}"
        )
    if not path.is_file():
        raise RobotLoadError(f"URDF file not found: {path}")
    dirs = tuple(Path(d) for d in package_dirs) or (path.parent,)
    return RobotSource(name=path.stem, urdf=path.resolve(), package_dirs=dirs, origin="path")
