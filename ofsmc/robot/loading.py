"""``load_robot``: a URDF (built-in, example-robot-data or a path) into a :class:`Robot`.

yourdfpy checks the description (XML, joint types, masses, joint names) and reports problems in
the URDF's own terms; Pinocchio builds the dynamics model, locks joints and loads visual meshes.
"""

from __future__ import annotations

import logging
from collections.abc import Iterable, Mapping
from pathlib import Path

import numpy as np
import pinocchio as pin

from ofsmc.errors import RobotLoadError, RobotModelError
from ofsmc.robot.model import Robot, check_physical
from ofsmc.robot.sources import RobotSource, resolve_source

__all__ = ["load_robot"]

log = logging.getLogger(__name__)

_MOVABLE = ("revolute", "continuous", "prismatic")


def load_robot(
    source: str | Path,
    *,
    params: str = "full",
    lock: Iterable[str] | Mapping[str, float] | None = None,
    package_dirs: Iterable[str | Path] = (),
    payload_body: str | None = None,
    base_seed: int = 0,
    friction: bool = False,
    armature: bool = False,
) -> Robot:
    """Load a fixed-base arm.

    Args:
        source: a built-in name (``two_link_planar``), an example-robot-data name (``panda``,
            ``ur5``, ...; see :func:`ofsmc.known_robots`) or a path to a URDF file.
        params: parameterization of θ: ``full``, ``masses``, ``payload`` or ``base``.
        lock: joints to lock: names (held at the SRDF reference posture where there is one,
            else at 0) or a mapping name → position [rad or m]. ``None`` takes the robot's default
            (Panda's two finger joints); an empty list locks nothing.
        package_dirs: extra folders for ``package://`` URIs.
        payload_body: for ``params="payload"``, the joint whose body carries the payload
            (default: the last).
        base_seed: seed of the random states used to find the ``base`` parameters.
        friction: append per-joint viscous F_v and Coulomb F_c friction to θ (columns
            ``diag(v)`` and ``diag(tanh(v / 0.01 rad/s))``; initial values from the URDF's
            ``<dynamics damping friction>``).
        armature: append per-joint rotor armature I_a to θ (column ``diag(a_r)``).

    Raises:
        RobotLoadError: unknown name, missing file, malformed XML.
        RobotModelError: floating base, no actuated joint, unknown locked joint, non-physical
            body.
    """
    src = resolve_source(source, tuple(package_dirs))
    movable = _check_urdf(src)
    lock_map = _lock_positions(src, lock, movable)
    full_model = _build_model(src)
    model, locked_ids, q_ref = _reduce(full_model, lock_map)
    if model.nv == 0:
        raise RobotModelError(f"{src.urdf}: every joint is locked; nothing is left to control")
    check_physical(model, what=str(src.urdf))

    def visual_factory(kind: pin.GeometryType = pin.GeometryType.VISUAL) -> pin.GeometryModel:
        dirs = [str(d) for d in src.package_dirs]
        try:
            geom = pin.buildGeomFromUrdf(full_model, str(src.urdf), kind, package_dirs=dirs)
        except Exception as err:  # Pinocchio raises plain ValueError/RuntimeError
            raise RobotLoadError(
                f"{src.urdf}: visual meshes could not be loaded ({err}); pass the folder holding "
                "the package:// meshes with package_dirs"
            ) from err
        if locked_ids:
            _, geom = pin.buildReducedModel(full_model, geom, locked_ids, q_ref)
        return geom

    terms = (("viscous", "coulomb") if friction else ()) + (("armature",) if armature else ())
    return Robot(
        model, src, params=params, payload_body=payload_body, lock=lock_map,
        base_seed=base_seed, visual_factory=visual_factory, joint_terms=terms,
    )


def _check_urdf(src: RobotSource) -> dict[str, tuple[str, float, float] | None]:
    """Validate the URDF with yourdfpy; return the movable joints with their mimic rule.

    The value is ``None`` for an independent joint, else ``(mimicked joint, multiplier, offset)``.
    """
    import yourdfpy
    from lxml import etree

    try:  # strict parse first: yourdfpy silently recovers from broken XML
        etree.parse(str(src.urdf), etree.XMLParser(recover=False))
    except etree.XMLSyntaxError as err:
        raise RobotLoadError(f"{src.urdf}: malformed XML ({err})") from err
    try:
        urdf = yourdfpy.URDF.load(
            str(src.urdf), build_scene_graph=False, load_meshes=False,
            build_collision_scene_graph=False, load_collision_meshes=False,
        )
    except etree.XMLSyntaxError as err:
        raise RobotLoadError(f"{src.urdf}: malformed XML ({err})") from err
    except Exception as err:
        raise RobotLoadError(
            f"{src.urdf}: not a readable URDF ({type(err).__name__}: {err})"
        ) from err
    if urdf.robot is None or not urdf.robot.links:
        raise RobotLoadError(f"{src.urdf}: no <robot> with links found")
    for joint in urdf.robot.joints:
        if joint.type in ("floating", "planar"):
            raise RobotModelError(
                f"{src.urdf}: joint {joint.name!r} is {joint.type}: ofsmc controls fixed-base arms "
                "only; expected revolute, continuous, prismatic or fixed joints"
            )
    for link in urdf.robot.links:
        if link.inertial is not None and link.inertial.mass is not None and link.inertial.mass < 0:
            raise RobotModelError(
                f"{src.urdf}: link {link.name!r} has mass {link.inertial.mass:g} kg; expected ≥ 0"
            )
    movable = {
        j.name: (
            None if j.mimic is None
            else (j.mimic.joint, float(j.mimic.multiplier or 1.0), float(j.mimic.offset or 0.0))
        )
        for j in urdf.robot.joints
        if j.type in _MOVABLE
    }
    if not movable:
        raise RobotModelError(
            f"{src.urdf}: no actuated joint (every joint is fixed); expected at least one "
            "revolute, continuous or prismatic joint"
        )
    return movable


def _lock_positions(
    src: RobotSource,
    lock: Iterable[str] | Mapping[str, float] | None,
    movable: dict[str, tuple[str, float, float] | None],
) -> dict[str, float]:
    names: list[str]
    given: dict[str, float] = {}
    if lock is None:
        names = list(src.lock)
    elif isinstance(lock, Mapping):
        given = {str(k): float(v) for k, v in lock.items()}
        names = list(given)
    elif isinstance(lock, str):
        names = [lock]
    else:
        names = [str(n) for n in lock]
    unknown = [n for n in names if n not in movable]
    if unknown:
        raise RobotModelError(
            f"cannot lock {', '.join(map(repr, unknown))}: no such movable joint in {src.urdf}; "
            f"expected one of {', '.join(movable)}"
        )
    posture = _srdf_posture(src)
    out = {}
    for n in names:
        mimic = movable[n]
        if n in given:
            out[n] = given[n]
        elif n in posture:
            out[n] = posture[n]
        elif mimic is not None:  # a mimic joint follows its leader's posture
            leader, multiplier, offset = mimic
            out[n] = multiplier * given.get(leader, posture.get(leader, 0.0)) + offset
        else:
            out[n] = 0.0
    return out


def _srdf_posture(src: RobotSource) -> dict[str, float]:
    if src.srdf is None or not src.srdf.is_file():
        return {}
    from lxml import etree

    root = etree.parse(str(src.srdf)).getroot()
    out: dict[str, float] = {}
    for state in root.iter("group_state"):
        if state.get("name") == src.reference_posture:
            for joint in state.iter("joint"):
                out[joint.get("name")] = float(joint.get("value"))
    return out


def _build_model(src: RobotSource) -> pin.Model:
    try:
        return pin.buildModelFromUrdf(str(src.urdf))
    except Exception as err:
        raise RobotLoadError(f"{src.urdf}: Pinocchio could not build a model ({err})") from err


def _reduce(
    model: pin.Model, lock_map: dict[str, float]
) -> tuple[pin.Model, list[int], np.ndarray]:
    q_ref = pin.neutral(model)
    ids: list[int] = []
    for name, value in lock_map.items():
        jid = model.getJointId(name)
        joint = model.joints[jid]
        if joint.nq == 2:  # continuous: (cos, sin)
            q_ref[joint.idx_q : joint.idx_q + 2] = (np.cos(value), np.sin(value))
        else:
            q_ref[joint.idx_q] = value
        ids.append(jid)
    if not ids:
        return model, [], q_ref
    return pin.buildReducedModel(model, ids, q_ref), ids, q_ref
