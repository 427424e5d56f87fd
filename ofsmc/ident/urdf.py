"""The identified parameters written back into a copy of the robot's URDF."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ofsmc._validation import FloatArray
from ofsmc.errors import IdentificationError

__all__ = ["write_urdf"]


def write_urdf(robot, pi: FloatArray, out: str | Path) -> Path:
    """A copy of ``robot``'s URDF with every moving body's ``<inertial>`` set from ``pi`` (the
    links Pinocchio merged into a body get zero mass, their share being in the body's).

    The copy keeps the original's comments and XML namespaces, and its mesh files are
    rewritten as absolute paths (``package://`` resolved through the robot's package folders,
    relative ones through the original's folder), so that the copy loads and replays from
    any folder.

    Raises:
        IdentificationError: ``pi`` is not 10 finite numbers per body of ``robot``, or a
            body of it is not physical (a URDF cannot hold it).
    """
    import xml.etree.ElementTree as ET

    from ofsmc._files import atomic_write
    from ofsmc.robot.pseudo_inertia import NONPHYSICAL, min_eigenvalues

    nb = robot.pi.size // 10
    try:
        pi = np.asarray(pi, dtype=float)
    except (TypeError, ValueError):
        raise IdentificationError("pi must be numbers (10 per body)") from None
    if pi.shape != (10 * nb,) or not np.all(np.isfinite(pi)):
        raise IdentificationError(f"pi must be {10 * nb} finite numbers ({nb} bodies of "
                                  f"{robot.name}, 10 each); got shape {pi.shape}"
                                  + ("" if pi.shape != (10 * nb,) else " with non-finite "
                                     "values"))
    eig = np.empty((1, nb))
    min_eigenvalues(np.ascontiguousarray(pi.reshape(1, nb, 10)), eig)
    if np.any(eig < NONPHYSICAL):
        bad = [robot.joint_names[b] for b in range(nb) if eig[0, b] < NONPHYSICAL]
        raise IdentificationError(f"bodies of {', '.join(bad)} are not physical: identify "
                                  "with --consistent to write a URDF")
    source = robot.source
    for _, (prefix, uri) in ET.iterparse(source.urdf, events=("start-ns",)):
        ET.register_namespace(prefix, uri)  # written back with the file's own prefixes
    parser = ET.XMLParser(target=ET.TreeBuilder(insert_comments=True))
    root = ET.parse(source.urdf, parser=parser).getroot()
    for mesh in root.iter("mesh"):
        found = _mesh_file(mesh.get("filename") or "", source)
        if found is not None:
            mesh.set("filename", str(found))
    joints = root.findall("joint")  # not a <transmission>'s
    child_of = {j.get("name"): j.find("child").get("link") for j in joints}
    parent_of = {j.find("child").get("link"): j.find("parent").get("link") for j in joints}
    moving = {child_of[name]: b for b, name in enumerate(robot.joint_names)}
    fixed_to = {}
    for link in root.findall("link"):  # links fixed to a moving body's link
        name, cur = link.get("name"), link.get("name")
        while cur not in moving and cur in parent_of:
            joint = next(j for j in joints if j.find("child").get("link") == cur)
            if joint.get("type") != "fixed" and joint.get("name") not in robot.locked:
                break
            cur = parent_of[cur]
        if cur in moving and name != cur:
            fixed_to[name] = cur
    for link in root.findall("link"):
        name = link.get("name")
        if name not in moving and name not in fixed_to:
            continue
        inertial = link.find("inertial")
        if inertial is None:
            inertial = ET.SubElement(link, "inertial")
        for child in list(inertial):
            inertial.remove(child)
        if name in fixed_to:
            m, c, ic = 0.0, np.zeros(3), np.zeros((3, 3))
        else:
            p = pi[10 * moving[name]:10 * moving[name] + 10]
            m, c = float(p[0]), p[1:4] / p[0]
            io = np.array([[p[4], p[5], p[7]], [p[5], p[6], p[8]], [p[7], p[8], p[9]]])
            ic = io - m * (c @ c * np.eye(3) - np.outer(c, c))
        def num(x) -> str:
            return repr(float(x))

        ET.SubElement(inertial, "origin", xyz=" ".join(num(x) for x in c), rpy="0 0 0")
        ET.SubElement(inertial, "mass", value=num(m))
        ET.SubElement(inertial, "inertia", ixx=num(ic[0, 0]), ixy=num(ic[0, 1]),
                      ixz=num(ic[0, 2]), iyy=num(ic[1, 1]), iyz=num(ic[1, 2]),
                      izz=num(ic[2, 2]))
    text = '<?xml version="1.0"?>\n' + ET.tostring(root, encoding="unicode")
    return atomic_write(Path(out), lambda fh: fh.write(text.encode()))


def _mesh_file(filename: str, source) -> Path | None:
    """The file a URDF's mesh ``filename`` names (``package://``, ``file://``, absolute or
    relative to the URDF), or ``None`` if it is not found."""
    if filename.startswith("package://"):
        rest = filename[len("package://"):]
        pkg, _, sub = rest.partition("/")
        for folder in map(Path, source.package_dirs):
            for cand in (folder / rest, folder / sub if folder.name == pkg else None):
                if cand is not None and cand.is_file():
                    return cand.resolve()
        return None
    path = Path(filename[len("file://"):] if filename.startswith("file://") else filename)
    if not path.is_absolute():
        path = Path(source.urdf).parent / path
    return path.resolve() if path.is_file() else None
