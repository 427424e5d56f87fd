"""Visual replay of results in meshcat: live (a local meshcat server) or as a self-contained
HTML file with the animation (looping, meshcat's timeline controls), no server needed.

The robot is drawn with its visual meshes (simple shapes for the built-in planar robots); a
translucent "ghost" follows the desired trajectory and the end effector's actual and desired
paths are drawn as lines. Several results are drawn side by side, offset along y.
"""

from __future__ import annotations

import itertools
import logging
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ofsmc._files import atomic_write
from ofsmc.errors import OfsmcError, ReplayError, RobotLoadError

__all__ = [
    "RecordingViewer",
    "ReplayError",
    "frame_indices",
    "replay_live",
    "robot_of",
    "write_html",
]

log = logging.getLogger(__name__)

GHOST_COLOR = np.array([0.25, 0.55, 1.0, 0.3])
PATH_COLOR = 0xE8731A
GRID_COLOR = 0x9AA4B0
DESIRED_COLOR = 0x3A7BD5
LOOP = 1_000_000  # repetitions of the HTML animation: effectively forever


def _meshcat():
    try:
        import meshcat
        import meshcat.geometry
    except ImportError as err:  # pragma: no cover - meshcat is a dependency
        raise ReplayError("meshcat is not installed: `pip install meshcat`") from err
    import meshcat

    return meshcat


def robot_of(result):
    """Load the robot a result was computed on (its name, else its URDF path).

    Raises:
        RobotLoadError: the robot cannot be found (the message names what was tried).
    """
    from ofsmc.robot import load_robot
    from ofsmc.robot.sources import known_robots

    meta = result.meta
    name, source = meta.get("robot"), meta.get("robot_source")
    lock = meta.get("locked") or {}
    tried = []
    for candidate in ([name] if name in known_robots() else []) + ([source] if source else []):
        try:
            robot = load_robot(candidate, lock=lock)
        except OfsmcError as err:
            tried.append(f"{candidate}: {err}")
            continue
        if robot.nv != result.nv:
            tried.append(f"{candidate}: has {robot.nv} joints, the result {result.nv}")
            continue
        return robot
    raise RobotLoadError(
        f"the result's robot {name!r} cannot be found"
        + ("; tried " + "; ".join(tried) if tried else " (no robot name or URDF in the result)")
    )


def frame_indices(t: np.ndarray, fps: float, speed: float) -> np.ndarray:
    """Sample indices for display frames at ``fps`` [1/s] played at ``speed`` × real time."""
    if t.size == 0:
        return np.zeros(0, dtype=int)
    dt = float(t[1] - t[0]) if t.size > 1 else 1.0
    times = np.arange(0.0, float(t[-1]) + 1e-12, speed / fps)
    return np.minimum(np.round(times / dt).astype(int), t.size - 1)


@dataclass
class _Drawn:
    """One robot in the scene: its visualizers (actual and ghost) and its data."""

    robot: Any
    viz: Any
    ghost: Any | None
    root: str


class RecordingViewer:
    """A meshcat "window" that records commands instead of sending them to a server, so that
    a self-contained HTML can be written without starting one."""

    def __init__(self) -> None:
        from meshcat.servers.tree import SceneTree

        self.tree = SceneTree()

    def send(self, command) -> None:
        import umsgpack
        from meshcat.servers.tree import find_node

        data = command.lower()
        packed = umsgpack.packb(data)
        path = [p for p in data.get("path", "").split("/") if p]
        kind = data["type"]
        if kind == "set_object":
            node = find_node(self.tree, path)
            node.object = packed
            node.properties = []
        elif kind == "set_transform":
            find_node(self.tree, path).transform = packed
        elif kind == "set_property":
            find_node(self.tree, path).properties.append(packed)
        elif kind == "set_animation":
            find_node(self.tree, []).animation = packed
        elif kind == "delete":
            if path:
                parent = find_node(self.tree, path[:-1])
                parent.children.pop(path[-1], None)

    def get_image(self):  # pinocchio checks for it; a recording has no image
        raise ReplayError("a recording viewer cannot take images")

    def html(self) -> str:
        from meshcat.servers.tree import walk
        from meshcat.servers.zmqserver import VIEWER_ROOT, create_command

        commands = []
        for node in walk(self.tree):
            if node.object is not None:
                commands.append(create_command(node.object))
            commands.extend(create_command(p) for p in node.properties)
            if node.transform is not None:
                commands.append(create_command(node.transform))
            if node.animation is not None:
                commands.append(create_command(node.animation))
        js = Path(VIEWER_ROOT, "main.min.js").read_text()
        return (
            "<!DOCTYPE html>\n<html><head><meta charset=utf-8><title>ofsmc replay</title>"
            "<style>body{margin:0}#meshcat-pane{width:100vw;height:100vh;overflow:hidden}"
            "</style></head><body><div id=\"meshcat-pane\"></div>\n<script>" + js +
            "</script>\n<script>var viewer = new MeshCat.Viewer("
            "document.getElementById(\"meshcat-pane\"));\n" + "".join(commands) +
            "</script></body></html>\n"
        )


def _visualizer(window):
    meshcat = _meshcat()
    return meshcat.Visualizer.view_into(window, meshcat.path.Path())


def _build_scene(viewer, results: Sequence, *, ghost: bool, spacing: float | None) -> list[_Drawn]:
    import meshcat.geometry as mg
    import meshcat.transformations as tf
    import pinocchio as pin
    from pinocchio.visualize import MeshcatVisualizer

    drawn = []
    robots = [robot_of(r) for r in results]
    offsets = run_offsets([_reach(rb) for rb in robots], spacing)
    _frame_camera(viewer, results, robots, offsets)
    for i, (res, robot) in enumerate(zip(results, robots, strict=True)):
        root = f"ofsmc/run{i}"
        viewer[root].set_transform(tf.translation_matrix([0.0, offsets[i], 0.0]))
        if len(results) > 1:  # which run is which: a label on the ground in front of each
            _label(viewer, f"{root}/label", f"{i + 1}: {_run_title(res, robot)}",
                   _reach(robot))
        empty = pin.GeometryModel()
        visual = robot.visual_model
        if not visual.ngeoms:  # a URDF without meshes (a robot's served model): links drawn
            visual = stick_figure(robot)
            log.info("%s has no visual meshes: drawn as a stick figure", robot.name)
        viz = MeshcatVisualizer(robot.model, empty, visual)
        viz.initViewer(viewer=viewer)
        viz.loadViewerModel(rootNodeName=f"{root}/robot")
        shadow = None
        if ghost:
            # the collision shapes where the URDF has them: lighter meshes, same silhouette
            shapes = robot.collision_model
            shapes = shapes if shapes.ngeoms else visual
            shadow = MeshcatVisualizer(robot.model, empty, shapes.copy())
            shadow.initViewer(viewer=viewer)
            shadow.loadViewerModel(rootNodeName=f"{root}/ghost", visual_color=GHOST_COLOR)
        if shadow is not None and "q_d" not in res.signals:
            log.warning("%s has no desired trajectory (q_d): no ghost drawn", robot.name)
        paths = [(_ee_path(robot, res.signals["q"]), PATH_COLOR, "path")]
        if "q_d" in res.signals:
            paths.append((_ee_path(robot, res.signals["q_d"]), DESIRED_COLOR, "desired_path"))
        for points, color, name in paths:
            viewer[f"{root}/{name}"].set_object(
                mg.Line(mg.PointsGeometry(points.T.astype(np.float32)),
                        mg.LineBasicMaterial(color=color, linewidth=2)))
        drawn.append(_Drawn(robot, viz, shadow, root))
    return drawn


STICK_COLOR = np.array([0.85, 0.85, 0.88, 1.0])


def stick_figure(robot, radius: float | None = None):
    """A ``GeometryModel`` drawing the arm as capsules from each joint to the next (and from
    the last joint to the end-effector frame), for a URDF without visual meshes. ``radius``
    [m] defaults to 3 % of the arm's reach."""
    import pinocchio as pin

    try:
        import coal as fcl
    except ImportError:  # Pinocchio before 3.4
        import hppfcl as fcl

    model = robot.model
    r = 0.03 * _reach(robot) if radius is None else float(radius)
    geom = pin.GeometryModel()
    segments = [(model.parents[j], model.jointPlacements[j].translation, f"link{j}")
                for j in range(1, model.njoints)]
    ee = model.frames[model.getFrameId(robot.end_effector_frame())]
    segments.append((ee.parentJoint, ee.placement.translation, "end_effector"))
    for parent, p, name in segments:
        length = float(np.linalg.norm(p))
        if length < 1e-6:
            continue
        z = p / length
        axis = np.cross([0.0, 0.0, 1.0], z)
        angle = math.atan2(float(np.linalg.norm(axis)), float(z[2]))
        rot = (pin.AngleAxis(angle, axis / np.linalg.norm(axis)).matrix()
               if np.linalg.norm(axis) > 1e-9 else (np.eye(3) if z[2] > 0 else
                                                    np.diag([1.0, -1.0, -1.0])))
        obj = pin.GeometryObject(f"stick_{name}", int(parent), pin.SE3(rot, 0.5 * p),
                                 fcl.Capsule(r, 0.5 * length))
        obj.meshColor = STICK_COLOR
        geom.addGeometryObject(obj)
    return geom


#: vertical field of view of meshcat's default camera [deg]
CAMERA_FOV = 75.0


def swept_points(robot, q: np.ndarray, samples: int = 60) -> np.ndarray:
    """World positions [m] of every joint origin and the end effector over ``samples`` frames
    of the motion ``q`` (shape ``(k, 3)``): the volume the arm sweeps."""
    import pinocchio as pin

    model, data = robot.model, robot.model.createData()
    fid = model.getFrameId(robot.end_effector_frame())
    rows = q[:: max(1, q.shape[0] // samples)] if q.shape[0] else robot.posture()[None]
    pts = [np.zeros(3)]
    for row in rows:
        pin.framesForwardKinematics(model, data, robot.configuration(row))
        pts.extend(data.oMi[j].translation.copy() for j in range(model.njoints))
        pts.append(data.oMf[fid].translation.copy())
    return np.array(pts)


def camera_pose(points: np.ndarray, *, aspect: float = 4 / 3
                ) -> tuple[np.ndarray, np.ndarray]:
    """``(target, position)`` [m, world] of a camera that sees every point.

    The target is the centre of their bounding box; the camera looks at it from the front-right
    and above (direction (1, −0.8, 0.6), steeper (1, −0.8, 1.8) for a flat, planar motion) from
    the distance at which a sphere around the box fills the narrower field of view."""
    lo, hi = points.min(axis=0), points.max(axis=0)
    target = 0.5 * (lo + hi)
    radius = max(0.25, 0.5 * float(np.linalg.norm(hi - lo)))
    half = np.radians(CAMERA_FOV) / 2
    half = min(half, np.arctan(np.tan(half) * aspect))
    distance = 1.05 * radius / np.sin(half)
    flat = (hi[2] - lo[2]) < 0.2 * max(hi[0] - lo[0], hi[1] - lo[1])
    # a planar motion is seen best from higher above
    direction = np.array([1.0, -0.8, 1.8 if flat else 0.6])
    return target, target + distance * direction / np.linalg.norm(direction)


def ground_grid(lo: np.ndarray, hi: np.ndarray):
    """Grid lines in the plane z = 0 covering the footprint ``[lo, hi]`` of the motion with a
    margin, at a round spacing (0.05, 0.1, 0.25, 0.5 or 1 m: about 10–20 cells across)."""
    import meshcat.geometry as mg

    size = max(0.4, 1.4 * float(max(hi[0] - lo[0], hi[1] - lo[1])))
    step = next(s for s in (0.05, 0.1, 0.25, 0.5, 1.0, 2.0) if size / s <= 20)
    half = step * np.ceil(0.5 * size / step)
    cx = step * np.round(0.5 * (lo[0] + hi[0]) / step)
    cy = step * np.round(0.5 * (lo[1] + hi[1]) / step)
    ticks = np.arange(-half, half + 0.5 * step, step)
    segs = []
    for x in ticks:
        segs += [[cx + x, cy - half, 0.0], [cx + x, cy + half, 0.0]]
    for y in ticks:
        segs += [[cx - half, cy + y, 0.0], [cx + half, cy + y, 0.0]]
    pts = np.array(segs, dtype=np.float32).T
    return mg.LineSegments(mg.PointsGeometry(pts), mg.LineBasicMaterial(color=GRID_COLOR))


def run_offsets(reaches, spacing: float | None = None) -> list[float]:
    """The y [m] of each run's base: neighbours ``1.2 (reach_i + reach_j)`` apart, so that a
    small arm beside a large one is neither hidden nor overlapped (``spacing``: uniform)."""
    out = [0.0]
    for a, b in itertools.pairwise(reaches):
        out.append(out[-1] + (spacing if spacing is not None else 1.2 * (a + b)))
    return out


def _run_title(res, robot) -> str:
    meta = res.meta
    status = res.status if res.status != "ok" else f"{res.t_end:g} s"
    return f"{robot.name} · {meta.get('controller', '?')} · {status}"


def label_png(text: str) -> bytes:
    """``text`` drawn dark on white as a PNG (matplotlib; meshcat has no text geometry)."""
    import io

    from matplotlib.figure import Figure

    fig = Figure(figsize=(0.12 * max(8, len(text)), 0.5), dpi=100)
    fig.text(0.5, 0.5, text, ha="center", va="center", fontsize=16, color="#202020")
    buf = io.BytesIO()
    fig.savefig(buf, format="png", facecolor="white")
    return buf.getvalue()


def _label(viewer, path: str, text: str, reach: float) -> None:
    """A flat plate with ``text`` on the ground in front of a run (towards the camera)."""
    import meshcat.geometry as mg
    import meshcat.transformations as tf

    width = max(0.8, 1.2 * reach)
    height = width * 0.5 / (0.12 * max(8, len(text)))
    texture = mg.ImageTexture(image=mg.PngImage(label_png(text)))
    # the box's +z face carries the image with its width along the box's x: turned a
    # quarter about z, the text runs along +y (left to right from the camera at +x, −y)
    viewer[path].set_object(mg.Box([width, height, 1e-3]),
                            mg.MeshBasicMaterial(map=texture))
    # on the ground in front of the base
    viewer[path].set_transform(tf.translation_matrix([1.1 * reach, 0.0, 0.002])
                               @ tf.rotation_matrix(np.pi / 2, [0, 0, 1]))


def _frame_camera(viewer, results, robots, offsets) -> None:
    """Aim the camera at the volume the motion sweeps and put the grid under the bases."""
    import meshcat.transformations as tf

    pts = []
    for i, (res, robot) in enumerate(zip(results, robots, strict=True)):
        offset = np.array([0.0, offsets[i], 0.0])
        for key in ("q", "q_d"):
            if key in res.signals:
                pts.append(swept_points(robot, res.signals[key]) + offset)
        if len(results) > 1:  # its label, on the ground in front
            reach = _reach(robot)
            pts.append(offset + np.array([[1.3 * reach, -0.5 * reach, 0.0],
                                          [1.3 * reach, 0.5 * reach, 0.0]]))
    target, position = camera_pose(np.vstack(pts))
    # three.js aims the camera at the world origin whatever its parent frame: move the scene
    # (robots, grid, axes) so that the swept volume's centre sits there instead
    shift = tf.translation_matrix(-target)
    viewer["ofsmc"].set_transform(shift)
    viewer["/Axes"].set_transform(shift)
    # meshcat's own 20 m grid renders only far from the camera in software GL (headless
    # Chromium): draw a ground grid sized to the motion instead, in the bases' plane z = 0
    viewer["/Grid"].set_property("visible", False)
    lo, hi = np.vstack(pts).min(axis=0), np.vstack(pts).max(axis=0)
    viewer["ofsmc/ground"].set_object(ground_grid(lo, hi))
    rel = position - target
    # the camera's own frame is y-up: world [x, y, z] is [x, z, −y] there
    viewer["/Cameras/default/rotated/<object>"].set_property(
        "position", [float(rel[0]), float(rel[2]), float(-rel[1])])


def _reach(robot) -> float:
    import pinocchio as pin

    data = robot.model.createData()
    pin.forwardKinematics(robot.model, data, robot.configuration(robot.posture()))
    return max(0.5, max(float(np.linalg.norm(data.oMi[j].translation))
                        for j in range(robot.model.njoints)) + 0.3)


def _ee_path(robot, q: np.ndarray, max_points: int = 2000) -> np.ndarray:
    import pinocchio as pin

    model, data = robot.model, robot.model.createData()
    fid = model.getFrameId(robot.end_effector_frame())
    step = max(1, q.shape[0] // max_points)
    pts = []
    for row in q[::step]:
        pin.framesForwardKinematics(model, data, robot.configuration(row))
        pts.append(data.oMf[fid].translation.copy())
    return np.array(pts) if pts else np.zeros((1, 3))


def _placements(drawn: _Drawn, viz, q: np.ndarray) -> list[tuple[str, np.ndarray]]:
    """(node, 4×4 transform) of every visual geometry at joint angles ``q``."""
    import pinocchio as pin

    robot = drawn.robot
    pin.forwardKinematics(robot.model, viz.data, robot.configuration(q))
    pin.updateGeometryPlacements(robot.model, viz.data, viz.visual_model, viz.visual_data)
    out = []
    for k, obj in enumerate(viz.visual_model.geometryObjects):
        out.append((viz.getViewerNodeName(obj, pin.GeometryType.VISUAL),
                    viz.visual_data.oMg[k].homogeneous))
    return out


def _scale_meshes(viewer, drawn: list[_Drawn]) -> None:
    """Animation tracks carry position and orientation only: set mesh scales once."""
    import pinocchio as pin

    for d in drawn:
        for viz in (d.viz, d.ghost):
            if viz is None:
                continue
            for obj in viz.visual_model.geometryObjects:
                scale = np.asarray(obj.meshScale, dtype=float)
                if not np.allclose(scale, 1.0):
                    node = viz.getViewerNodeName(obj, pin.GeometryType.VISUAL)
                    viewer[node].set_property("scale", scale.tolist())


def _animate(viewer, drawn: list[_Drawn], results: Sequence, fps: float, speed: float):
    from meshcat.animation import Animation

    anim = Animation(default_framerate=fps)
    t_end = max(float(r.t[-1]) if r.t.size else 0.0 for r in results)
    n_frames = int(np.floor(t_end * fps / speed)) + 1
    for d, res in zip(drawn, results, strict=True):
        idx = frame_indices(res.t, fps, speed)
        idx = np.concatenate([idx, np.full(max(0, n_frames - idx.size), idx[-1])])
        for f, k in enumerate(idx[:n_frames]):
            with anim.at_frame(viewer, f) as frame:
                for node, T in _placements(d, d.viz, res.signals["q"][k]):
                    frame[node].set_transform(T)
                if d.ghost is not None and "q_d" in res.signals:
                    for node, T in _placements(d, d.ghost, res.signals["q_d"][k]):
                        frame[node].set_transform(T)
    return anim, n_frames


def write_html(results, path: str | Path, *, fps: float = 30.0, speed: float = 1.0,
               ghost: bool = True, spacing: float | None = None) -> Path:
    """Write a self-contained HTML replay of one result or several side by side.

    Args:
        results: a :class:`~ofsmc.sim.Result` or a sequence of them.
        path: the HTML file (written atomically).
        fps: display frame rate [1/s]; the run is downsampled to it.
        speed: playback speed (2 plays twice as fast as real time).
        ghost: draw the translucent robot following the desired trajectory.
        spacing: distance between robots [m] (default: each pair 1.2 × the sum of their
            reaches, ``run_offsets``; several runs are labelled on the ground).
    """
    results = _as_list(results)
    _check_rates(fps, speed)
    viewer = _visualizer(RecordingViewer())
    drawn = _build_scene(viewer, results, ghost=ghost, spacing=spacing)
    _scale_meshes(viewer, drawn)
    anim, n_frames = _animate(viewer, drawn, results, fps, speed)
    viewer.set_animation(anim, play=True, repetitions=LOOP)
    path = atomic_write(Path(path), viewer.window.html())
    log.info("wrote %s (%d frames, %.1f MB)", path, n_frames, path.stat().st_size / 1e6)
    return path


def replay_live(results, *, fps: float = 30.0, speed: float = 1.0, ghost: bool = True,
                spacing: float | None = None, zmq_url: str | None = None, loops: int = 1,
                on_url=None) -> Any:
    """Play results in a live meshcat viewer (starts a local server unless ``zmq_url``).

    ``on_url(url)`` is called with the viewer's URL before playing. Returns the viewer.
    """
    meshcat = _meshcat()
    results = _as_list(results)
    _check_rates(fps, speed)
    viewer = meshcat.Visualizer(zmq_url) if zmq_url else meshcat.Visualizer()
    if on_url is not None:
        on_url(viewer.url())
    drawn = _build_scene(viewer, results, ghost=ghost, spacing=spacing)
    _scale_meshes(viewer, drawn)
    idx = [frame_indices(r.t, fps, speed) for r in results]
    n_frames = max(i.size for i in idx)
    for _ in range(max(1, loops)):
        t0 = time.perf_counter()
        for f in range(n_frames):
            for d, res, ii in zip(drawn, results, idx, strict=True):
                k = ii[min(f, ii.size - 1)]
                for node, T in _placements(d, d.viz, res.signals["q"][k]):
                    viewer[node].set_transform(T)
                if d.ghost is not None and "q_d" in res.signals:
                    for node, T in _placements(d, d.ghost, res.signals["q_d"][k]):
                        viewer[node].set_transform(T)
            delay = t0 + (f + 1) / fps - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
    return viewer


def _as_list(results) -> list:
    from ofsmc.sim import Result

    out = [results] if isinstance(results, Result) else list(results)
    if not out:
        raise ReplayError("nothing to replay: no result given")
    for r in out:
        if r.t.size == 0:
            raise ReplayError("a result with no samples cannot be replayed")
    return out


def _check_rates(fps: float, speed: float) -> None:
    from ofsmc._validation import require_positive

    require_positive("fps", fps)
    require_positive("speed", speed)
