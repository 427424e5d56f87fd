"""``load_robot``: a URDF (built-in, example-robot-data or a path) into a
:class:`~ofsmc.robot.Robot`.

yourdfpy checks the description (XML, joint types, masses, joint names) and reports problems in
the URDF's own terms; Pinocchio builds the dynamics model, locks joints and loads visual meshes.
"""

from __future__ import annotations

import io
import logging
import math
import numbers
import re
from collections.abc import Iterable, Mapping
from pathlib import Path

import numpy as np
import pinocchio as pin

from ofsmc.errors import ConfigError, RobotLoadError, RobotModelError
from ofsmc.robot.model import Robot, check_physical, repair_inertias, set_inertial_parameters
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
    inertia: str = "check",
    theta: str | Path | None = None,
) -> Robot:
    """Load a fixed-base arm.

    Args:
        source: a built-in name (``two_link_planar``), an example-robot-data name (``panda``,
            ``ur5``, ...; see :func:`ofsmc.robot.known_robots`) or a path to a URDF file.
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
        inertia: ``"check"`` (default) refuses a body whose rotational inertia is not physical;
            ``"repair"`` moves each such body to the nearest physical inertia (principal moments
            projected onto ``I1 + I2 ≥ I3``, ``I ≥ 0``, axes and mass kept, see
            ``ofsmc.robot.model.repair_inertias``), logs every change and keeps the list in
            ``robot.inertia_repairs``.
        theta: a parameters file (``ofsmc identify --out``): the bodies take the identified
            inertial parameters (the full ones, or the base ones mapped to a representative
            model) instead of the URDF's; the parameterization is then built on them.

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
    if inertia not in ("check", "repair"):
        from ofsmc.errors import ConfigError

        raise ConfigError(f"inertia={inertia!r} must be 'check' (refuse non-physical bodies) or "
                          "'repair' (move them to the nearest physical inertia)")
    repairs = repair_inertias(model, what=str(src.urdf)) if inertia == "repair" else []
    if theta is not None:
        from ofsmc.robot.params_file import parameters_pi, read_parameters

        data = read_parameters(theta)
        probe = Robot(model, src, params="full", lock=lock_map)
        set_inertial_parameters(model, parameters_pi(data, probe))
    check_physical(model, what=str(src.urdf) if theta is None else f"{theta} on {src.urdf}")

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
    robot = Robot(
        model, src, params=params, payload_body=payload_body, lock=lock_map,
        base_seed=base_seed, visual_factory=visual_factory, joint_terms=terms,
    )
    robot.inertia_repairs = repairs
    return robot


def _check_urdf(src: RobotSource) -> dict[str, tuple[str, float, float] | None]:
    """Validate the URDF with yourdfpy; return the movable joints with their mimic rule.

    The value is ``None`` for an independent joint, else ``(mimicked joint, multiplier, offset)``.
    """
    import yourdfpy
    from lxml import etree

    text = _read_xml(src.urdf)
    try:  # strict parse first: yourdfpy silently recovers from broken XML
        root = etree.fromstring(text, etree.XMLParser(recover=False))
    except etree.XMLSyntaxError as err:
        raise RobotLoadError(f"{src.urdf}: malformed XML ({err})") from err
    _check_values(root, src.urdf)
    try:
        urdf = yourdfpy.URDF.load(
            io.BytesIO(text), build_scene_graph=False, load_meshes=False,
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


_XML_DECL = re.compile(rb"^(\s*<\?xml[^>]*?version\s*=\s*)(['\"])([^'\"]*)\2")


def _read_xml(path: Path) -> bytes:
    """The file's bytes, with an XML declaration of a version other than 1.x read as 1.0:
    urdfdom (TinyXML) ignores the version, and 26 of pybullet_data's URDFs say "0.0"."""
    try:
        raw = Path(path).read_bytes()
    except OSError as err:
        raise RobotLoadError(f"{path}: cannot read the file ({err.strerror or err})") from None
    match = _XML_DECL.match(raw)
    if match and not match.group(3).startswith(b"1."):
        raw = raw[: match.start(3)] + b"1.0" + raw[match.end(3):]
    return raw


#: numeric attributes of the URDF that ofsmc reads: element path → attribute → count
_NUMERIC = {
    ("inertial", "mass"): {"value": 1},
    ("inertial", "inertia"): {k: 1 for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")},
    ("inertial", "origin"): {"xyz": 3, "rpy": 3},
    ("joint", "origin"): {"xyz": 3, "rpy": 3},
    ("joint", "axis"): {"xyz": 3},
    ("joint", "limit"): {"lower": 1, "upper": 1, "effort": 1, "velocity": 1},
    ("joint", "dynamics"): {"damping": 1, "friction": 1, "armature": 1},
    ("joint", "mimic"): {"multiplier": 1, "offset": 1},
}


def _numbers(owner: str, tag: str, attr: str, text: str, count: int, path) -> np.ndarray:
    try:
        values = np.array([float(x) for x in text.split()], dtype=float)
    except ValueError:
        values = np.array([])
    if values.size != count or not np.all(np.isfinite(values)):
        what = "a finite number" if count == 1 else f"{count} finite numbers"
        raise RobotModelError(f"{path}: {owner}: <{tag} {attr}=\"{text}\"> must be {what}")
    return values


def _check_values(root, path) -> None:
    """Refuse the values urdfdom would silently drop or misread, naming the link or joint.

    - every number ofsmc reads (inertia, mass, origins, axis, limits, dynamics) must be finite:
      urdfdom drops a link's inertia with NaN in it and the model would be another robot;
    - a joint axis must not be ``0 0 0`` (no direction: M becomes singular);
    - a moving joint's ``lower`` must be below its ``upper`` (both given and equal: a joint that
      cannot move; make it fixed), except ``lower = upper = 0``, urdfdom's default, which CAD
      exporters write for "no range given" and which is read so (unlimited, logged);
    - ``effort`` and ``velocity`` must be ≥ 0. By URDF convention 0 means "not given" (urdfdom's
      default); ofsmc reads it as *no limit* and logs which joints have none.
    """
    for elem in root:
        kind = elem.tag if isinstance(elem.tag, str) else ""
        if kind not in ("link", "joint"):
            continue
        owner = f"{kind} {elem.get('name')!r}"
        children = elem.findall("inertial/*") if kind == "link" else list(elem)
        for child in children:
            if not isinstance(child.tag, str):
                continue
            spec = _NUMERIC.get(("inertial" if kind == "link" else "joint", child.tag))
            for attr, count in (spec or {}).items():
                text = child.get(attr)
                if text is None:
                    continue
                values = _numbers(owner, child.tag, attr, text, count, path)
                if child.tag == "axis" and elem.get("type") in _MOVABLE \
                        and not np.any(values != 0.0):
                    raise RobotModelError(f"{path}: {owner}: <axis xyz=\"{text}\"> has no "
                                          "direction; expected a non-zero vector")
        if kind != "joint" or elem.get("type") not in _MOVABLE:
            continue
        limit = elem.find("limit")
        if limit is None:
            continue
        lo, hi = limit.get("lower"), limit.get("upper")
        if elem.get("type") != "continuous" and lo is not None and hi is not None:
            lo_v, hi_v = float(lo), float(hi)
            if lo_v > hi_v:
                raise RobotModelError(f"{path}: {owner}: limit lower={lo} > upper={hi}; expected "
                                      "lower < upper")
            if lo_v == hi_v == 0.0:  # urdfdom's default, what exporters write for "not given"
                log.info("%s: %s: limit lower = upper = 0 read as 'no range given' (unlimited)",
                         path, owner)
            elif lo_v == hi_v:
                raise RobotModelError(
                    f"{path}: {owner}: limit lower = upper = {lo}: the joint cannot move; make "
                    "it a fixed joint, lock it (--lock), or give its range")
        for attr, unit in (("effort", "N·m or N"), ("velocity", "rad/s or m/s")):
            text = limit.get(attr)
            if text is not None and float(text) < 0:
                raise RobotModelError(f"{path}: {owner}: limit {attr}={text} [{unit}] must be ≥ 0 "
                                      "(0 means no limit)")
            if text is not None and float(text) == 0:
                log.info("%s: %s: %s limit 0 read as 'no limit' (the URDF convention)", path,
                         owner, attr)


def _lock_positions(
    src: RobotSource,
    lock: Iterable[str] | Mapping[str, float] | None,
    movable: dict[str, tuple[str, float, float] | None],
) -> dict[str, float]:
    names: list[str]
    given: dict[str, float] = {}
    if lock is None:
        names = list(src.lock)
    elif isinstance(lock, Mapping):  # a value None: the default posture of that joint
        for k, v in lock.items():
            if v is not None and (isinstance(v, bool) or not isinstance(v, numbers.Real)
                                  or not math.isfinite(v)):
                raise ConfigError(f"lock {k!r}={v!r}: a locked joint's position must be a "
                                  "finite number [rad or m] (or None for its default posture)")
        given = {str(k): float(v) for k, v in lock.items() if v is not None}
        names = [str(k) for k in lock]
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
    # a mimic joint follows its leader: locking the leader locks it too
    names += [j for j, rule in movable.items()
              if rule is not None and rule[0] in names and j not in names]
    free_mimic = [(j, rule[0]) for j, rule in movable.items()
                  if rule is not None and j not in names]
    if free_mimic:
        j, leader = free_mimic[0]
        raise RobotModelError(
            f"{src.urdf}: joint {j!r} mimics {leader!r}; ofsmc controls independent joints "
            f"only, so lock both (lock=[{leader!r}, {j!r}], CLI --lock {leader},{j})"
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
        model = pin.buildModelFromUrdf(str(src.urdf))
    except Exception as err:
        raise RobotLoadError(f"{src.urdf}: Pinocchio could not build a model ({err})") from err
    _read_armature(src, model)
    return model


def _read_armature(src: RobotSource, model: pin.Model) -> None:
    """A joint's rotor inertia from ``<dynamics armature="I_a">`` [kg·m²] into
    ``model.armature`` (Pinocchio's URDF parser reads damping and friction only; the
    attribute is not standard URDF, but MuJoCo's and ofsmc's own :mod:`ofsmc.franka` write
    it)."""
    from lxml import etree

    text = _read_xml(src.urdf)
    if b"armature" not in text:
        return
    root = etree.fromstring(text)
    for joint in root.iter("joint"):
        dyn = joint.find("dynamics")
        value = None if dyn is None else dyn.get("armature")
        if value is None or not model.existJointName(joint.get("name")):
            continue
        a = float(value)
        if a < 0:
            raise RobotModelError(f"{src.urdf}: joint {joint.get('name')!r}: <dynamics "
                                  f"armature=\"{value}\"> must be ≥ 0 [kg·m²]")
        j = model.joints[model.getJointId(joint.get("name"))]
        model.armature[j.idx_v: j.idx_v + j.nv] = a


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
