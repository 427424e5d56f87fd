"""The robot's own model, as ofsmc loads it: the URDF the robot serves (or a file) with the
end-effector load the robot is configured with, and the gravity torque the robot adds itself.

A Franka arm compensates gravity inside its own controller: the torque it applies is the
command plus ``g(q)`` of *its* model — libfranka's ``Model::gravity``, which is Pinocchio's
generalized gravity on the served URDF with the total load (``m_total`` at ``F_x_Ctotal``
in the flange frame, link8) added to the last body, under the gravity vector the robot
reports (``O_ddP_O``). :func:`~ofsmc.franka.end_effector_urdf` writes that load into the URDF as a
fixed
link on link8, so that the controller's model, the dry run's plant and the gravity model are
one robot, loaded the one way every ofsmc robot is.
"""

from __future__ import annotations

import dataclasses
import hashlib
import os
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ofsmc.errors import RobotInterfaceError, RobotLoadError, RobotModelError

__all__ = ["EARTH_GRAVITY", "FLANGE_LINK", "EndEffector", "FrankaModel", "end_effector_urdf",
           "franka_model", "rotor_inertia_urdf", "written_load"]

#: the flange, libfranka's last link (``RobotModel::kLastLinkName``)
FLANGE_LINK = "link8"
EARTH_GRAVITY = (0.0, 0.0, -9.81)
_LOAD_LINK = "ofsmc_end_effector"


@dataclass(frozen=True)
class EndEffector:
    """The load the robot carries past its flange (the hand and any object), as the robot
    reports it: mass [kg], centre of mass in the flange frame [m], and the inertia about the
    centre of mass [kg·m²], 9 values column-major (libfranka's ``m_total``, ``F_x_Ctotal``,
    ``I_total``)."""

    mass: float = 0.0
    com: tuple[float, float, float] = (0.0, 0.0, 0.0)
    inertia: tuple[float, ...] = (0.0,) * 9

    def as_dict(self) -> dict:
        return {"mass": self.mass, "com": list(self.com), "inertia": list(self.inertia)}


def _parse(urdf: str, source: str):
    from lxml import etree

    try:
        root = etree.fromstring(urdf.encode())
    except etree.XMLSyntaxError as err:
        raise RobotLoadError(f"{source}: not a URDF (malformed XML: {err})") from err
    if root.tag != "robot":
        raise RobotLoadError(f"{source}: not a URDF (its root element is <{root.tag}>, "
                             "expected <robot>)")
    return root


def written_load(urdf: str, source: str = "the URDF") -> EndEffector | None:
    """The load ofsmc wrote into ``urdf`` (:func:`~ofsmc.franka.end_effector_urdf`), or ``None``.

    Raises:
        RobotLoadError: ``urdf`` is not a URDF (the message names ``source``).
    """
    root = _parse(urdf, source)
    link = root.find(f"link[@name='{_LOAD_LINK}']")
    inertial = None if link is None else link.find("inertial")
    if inertial is None:
        return None
    i = inertial.find("inertia").attrib
    xx, xy, xz, yy, yz, zz = (float(i[k]) for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz"))
    return EndEffector(mass=float(inertial.find("mass").get("value")),
                       com=tuple(float(x) for x in inertial.find("origin").get("xyz").split()),
                       inertia=(xx, xy, xz, xy, yy, yz, xz, yz, zz))


def _without_written_load(urdf: str) -> str:
    """``urdf`` without a load ofsmc wrote into it before (a model file given back)."""
    if _LOAD_LINK not in urdf:
        return urdf
    from lxml import etree

    root = _parse(urdf, "the URDF")
    for elem in list(root):
        if elem.get("name") in (_LOAD_LINK, f"{_LOAD_LINK}_joint"):
            root.remove(elem)
    return etree.tostring(root, encoding="unicode")


def end_effector_urdf(urdf: str, load: EndEffector, flange: str = FLANGE_LINK) -> str:
    """``urdf`` with ``load`` as a fixed link on ``flange`` (the text unchanged for no load),
    in place of a load ofsmc wrote into it before.

    Raises:
        RobotLoadError: the URDF has no link ``flange`` or no closing ``</robot>``.
    """
    if load.mass <= 0.0:
        return urdf
    urdf = _without_written_load(urdf)
    if not re.search(rf'<link\s+name\s*=\s*"{re.escape(flange)}"', urdf):
        raise RobotLoadError(f"the robot's URDF has no link {flange!r} to carry the "
                             f"end-effector load of {load.mass:g} kg")
    end = urdf.rfind("</robot>")
    if end < 0:
        raise RobotLoadError("the robot's URDF has no closing </robot>")
    inertia = np.asarray(load.inertia, dtype=float).reshape(3, 3, order="F")
    # a stored float32 tensor is symmetric to 1e-8 only; plain floats print as numbers
    I = (0.5 * (inertia + inertia.T)).tolist()
    c = [float(x) for x in load.com]
    block = (
        f'  <link name="{_LOAD_LINK}">\n'
        f'    <inertial>\n'
        f'      <origin xyz="{c[0]!r} {c[1]!r} {c[2]!r}" rpy="0 0 0"/>\n'
        f'      <mass value="{float(load.mass)!r}"/>\n'
        f'      <inertia ixx="{I[0][0]!r}" ixy="{I[0][1]!r}" ixz="{I[0][2]!r}" '
        f'iyy="{I[1][1]!r}" iyz="{I[1][2]!r}" izz="{I[2][2]!r}"/>\n'
        f'    </inertial>\n'
        f'  </link>\n'
        f'  <joint name="{_LOAD_LINK}_joint" type="fixed">\n'
        f'    <parent link="{flange}"/>\n'
        f'    <child link="{_LOAD_LINK}"/>\n'
        f'    <origin xyz="0 0 0" rpy="0 0 0"/>\n'
        f'  </joint>\n')
    return urdf[:end] + block + urdf[end:]


def rotor_inertia_urdf(urdf: str) -> tuple[str, dict[str, float]]:
    """``urdf`` with each joint's reflected rotor inertia :math:`J_m N^2` [kg·m²] — from
    Franka's ``<dynamics motor_inertia gear_ratio>`` — as ``<dynamics armature>`` (which
    ofsmc's loader reads into the model), and those values by joint.

    Raises:
        RobotLoadError: the URDF gives no joint's motor inertia and gear ratio.
    """
    from lxml import etree

    root = etree.fromstring(urdf.encode())
    values = {}
    for joint in root.iter("joint"):
        dyn = joint.find("dynamics")
        if dyn is None or dyn.get("motor_inertia") is None or dyn.get("gear_ratio") is None:
            continue
        a = float(dyn.get("motor_inertia")) * float(dyn.get("gear_ratio")) ** 2
        dyn.set("armature", repr(a))
        values[joint.get("name")] = a
    if not values:
        raise RobotLoadError("the robot's URDF gives no <dynamics motor_inertia gear_ratio>: "
                             "it has no rotor inertia to add")
    return etree.tostring(root, encoding="unicode"), values


@dataclass
class FrankaModel:
    """What ofsmc knows of the robot before it moves.

    Attributes:
        urdf: the URDF file ofsmc loads (the served or given model with the load written in).
        source: where the model came from (``"served by 192.168.1.10"`` or the file given).
        load: the end-effector load written into it.
        gravity: the gravity vector the robot reports [m/s²] (``O_ddP_O``).
        robot: that URDF loaded with all its parameters: the gravity model (the robot's own
            compensation, :meth:`gravity_torque`) and the dry run's plant.
        rotor: the rotor inertia written in as armature, by joint [kg·m²] (empty: none).
    """

    urdf: Path
    source: str
    load: EndEffector
    gravity: tuple[float, float, float]
    robot: object
    rotor: dict = dataclasses.field(default_factory=dict)

    def gravity_torque(self, q: np.ndarray) -> np.ndarray:
        """The torque the robot adds to every command [N·m], ``(7,)``."""
        return self.robot.gravity(q)

    def describe(self) -> dict:
        return {"urdf": str(self.urdf), "source": self.source, "load": self.load.as_dict(),
                "gravity": list(self.gravity), "rotor_inertia": dict(self.rotor)}


def _cache_dir() -> Path:
    root = os.environ.get("OFSMC_CACHE") or os.environ.get("XDG_CACHE_HOME")
    base = Path(root) if root else Path.home() / ".cache"
    return (base if os.environ.get("OFSMC_CACHE") else base / "ofsmc") / "franka"


def franka_model(urdf: str, load: EndEffector, source: str,
                 gravity: tuple[float, float, float] | None = None,
                 folder: Path | None = None, rotor: bool = False) -> FrankaModel:
    """Write the robot's model (``urdf`` text with ``load``) to a file named by its content
    under ``folder`` (default ``$OFSMC_CACHE/franka`` or ``~/.cache/ofsmc/franka``) and load
    it; with ``rotor``, each joint's reflected rotor inertia as its armature
    (:func:`~ofsmc.franka.model.rotor_inertia_urdf`).

    ``gravity`` is what the robot reports; a zero vector (a simulator that does not fill
    ``O_ddP_O``) means Earth's, (0, 0, −9.81). ofsmc's models take gravity along −z: a robot
    mounted at another angle is refused.

    Raises:
        RobotInterfaceError: the robot reports a gravity vector that is not (0, 0, −9.81).
        RobotLoadError: the URDF cannot be written or loaded.
    """
    from ofsmc._files import atomic_write
    from ofsmc.robot import load_robot

    g = np.asarray(EARTH_GRAVITY if gravity is None else gravity, dtype=float)
    if np.linalg.norm(g) < 1e-6:
        g = np.asarray(EARTH_GRAVITY)
    if np.linalg.norm(g - EARTH_GRAVITY) > 0.05:
        raise RobotInterfaceError(
            f"the robot reports gravity {np.round(g, 3).tolist()} m/s² in its base frame: ofsmc's "
            "models take (0, 0, −9.81) (a robot mounted upright); a tilted mount is not "
            "supported")
    _parse(urdf, source)  # nothing that is not a URDF reaches the cache
    text = end_effector_urdf(urdf, load)
    rotors: dict[str, float] = {}
    if rotor:
        text, rotors = rotor_inertia_urdf(text)
    name = re.search(r'<robot\s+name\s*=\s*"([^"]+)"', text)
    stem = re.sub(r"[^A-Za-z0-9_.-]", "_", name.group(1)) if name else "franka"
    digest = hashlib.sha256(text.encode()).hexdigest()[:16]
    path = (folder or _cache_dir()) / digest / f"{stem}.urdf"
    if not path.is_file() or path.read_text() != text:
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            atomic_write(path, text.encode())
        except OSError as err:
            raise RobotLoadError(f"cannot write the robot's model to {path}: {err} (set "
                                 "OFSMC_CACHE to a writable folder)") from err
    try:
        robot = load_robot(str(path), params="full", lock=())
    except (RobotLoadError, RobotModelError) as err:
        raise type(err)(f"the robot's model ({source}, written to {path}) does not load: "
                        f"{err}") from err
    return FrankaModel(urdf=path, source=source, load=load,
                       gravity=tuple(float(x) for x in g), robot=robot, rotor=rotors)
