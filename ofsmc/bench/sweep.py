"""The cross-robot benchmark: rows as data, one closed-loop run per row, a table of metrics.

A row is a robot, a controller (``name`` or ``name:velocity``), a seed, a noise level, a
parameter mismatch and a payload, all on the robot's defaults (the same reference and gain
scaling as ``ofsmc run``, :mod:`ofsmc.scenarios.defaults`).

- noise level L: σ_q = L · 1e-3 rad and σ_τ,i = L · 0.5 N·m · τ_max,i / 300 N·m, i.e. the paper's
  noise with the input noise scaled to each joint's effort limit (the paper's 300 N·m);
- mismatch f: the controller starts from θ̂(0) = f · θ (the fixed model of smc/ct is f · θ);
- payload m: m kg added at the centre of mass of the plant's last body (unknown to the model);
- adaptation: the law of the adaptive rows (asmc, aofbsmc; ``gradient``, ``log-det``,
  ``composite``, ``composite-log-det``) — one row per law for each adaptive controller, none
  for the others (their column shows ``—``).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from ofsmc._json import json_safe
from ofsmc.errors import ConfigError

__all__ = [
    "DEFAULT_CONTROLLERS",
    "DEFAULT_ROBOTS",
    "TABLE_COLUMNS",
    "TIMING_FIELDS",
    "BenchRow",
    "format_table",
    "make_rows",
    "parse_controller",
    "result_row",
    "robot_fingerprint",
    "robot_label",
    "run_batch",
    "run_row",
]

DEFAULT_ROBOTS = ("two_link_planar", "three_link_planar_vertical", "panda", "ur5", "ur10",
                  "kinova", "z1", "xarm7", "so101")
DEFAULT_CONTROLLERS = ("smc", "asmc", "asmc:difference", "aofbsmc", "ct")
TIMING_FIELDS = ("wall_time", "real_time_factor")


def parse_controller(text: str) -> tuple[str, str]:
    """``asmc:difference`` → ``("asmc", "difference")``; checks both names."""
    from ofsmc.control.factory import CONTROLLERS, REGISTRY, STATE_FEEDBACK, VELOCITY_SOURCES

    name, _, velocity = text.strip().partition(":")
    velocity = velocity or "true"
    if name not in REGISTRY:
        raise ConfigError(f"controller {name!r} is unknown; expected one of "
                          f"{', '.join(CONTROLLERS)} (optionally NAME:VELOCITY)")
    if velocity not in VELOCITY_SOURCES:
        raise ConfigError(f"velocity {velocity!r} in {text!r} is unknown; expected one of "
                          f"{', '.join(VELOCITY_SOURCES)}")
    if velocity != "true" and not REGISTRY[name].state_feedback:
        raise ConfigError(f"{name} estimates its own velocity; ':{velocity}' only applies to "
                          f"{', '.join(STATE_FEEDBACK)}")
    return name, velocity


@dataclass(frozen=True)
class BenchRow:
    """One run of the sweep (all plain values, so it hashes and pickles)."""

    robot: str
    controller: str
    seed: int = 0
    noise: float = 0.0
    mismatch: float = 1.0
    payload: float = 0.0
    duration: float = 8.0
    dt: float = 1e-3
    lock: tuple[str, ...] | None = None
    friction: bool = False
    armature: bool = False
    repair_inertia: bool = False
    path: str = "auto"
    plant: str = "pinocchio"
    adaptation: str | None = None
    integrator: str = "rk4"
    axis: str | None = None  # a robustness axis (:mod:`ofsmc.bench.robustness`) and its level
    level: float = 0.0

    def __post_init__(self) -> None:
        from ofsmc.control.registry import ADAPTATION_LAWS, REGISTRY
        from ofsmc.sim.loop import PATHS
        from ofsmc.sim.mujoco_plant import ENGINES

        name, _ = parse_controller(self.controller)
        entry = REGISTRY[name]
        if self.adaptation is not None:
            if not entry.adaptive or entry.family == "smo":
                raise ConfigError(f"adaptation={self.adaptation!r}: {name} does not adapt by "
                                  "(16); the laws apply to asmc and aofbsmc")
            if self.adaptation not in ADAPTATION_LAWS:
                raise ConfigError(f"adaptation law {self.adaptation!r} is unknown; expected one "
                                  f"of {', '.join(ADAPTATION_LAWS)}")
        if self.path not in PATHS:
            raise ConfigError(f"path={self.path!r} must be one of {', '.join(PATHS)}")
        if self.plant not in ENGINES:
            raise ConfigError(f"plant={self.plant!r} must be one of {', '.join(ENGINES)}")
        from ofsmc.sim.kernels import INTEGRATORS
        from ofsmc.sim.mujoco_plant import MUJOCO_INTEGRATORS

        if self.integrator not in INTEGRATORS:
            raise ConfigError(f"integrator={self.integrator!r} must be one of "
                              f"{', '.join(INTEGRATORS)}")
        if self.plant == "mujoco" and self.integrator not in MUJOCO_INTEGRATORS:
            raise ConfigError(f"integrator={self.integrator!r}: the MuJoCo plant integrates "
                              f"with {' or '.join(MUJOCO_INTEGRATORS)}")
        if self.axis is not None:
            from ofsmc.bench.robustness import AXES, MUJOCO_AXES

            if self.axis not in AXES:
                raise ConfigError(f"robustness axis {self.axis!r} is unknown; expected one of "
                                  f"{', '.join(AXES)}")
            if self.axis in MUJOCO_AXES and self.plant != "mujoco":
                raise ConfigError(f"robustness axis {self.axis!r} acts on the MuJoCo plant")
            if not (math.isfinite(self.level) and self.level >= 0):
                raise ConfigError(f"level={self.level} must be finite and ≥ 0")
        if self.lock is not None:
            object.__setattr__(self, "lock", tuple(self.lock))
        checks = ((self.duration > 0, "duration", "> 0"), (self.dt > 0, "dt", "> 0"),
                  (self.noise >= 0, "noise", "≥ 0"), (self.mismatch > 0, "mismatch", "> 0"),
                  (self.payload >= 0, "payload", "≥ 0"), (self.seed >= 0, "seed", "≥ 0"))
        for ok, name, rule in checks:
            value = getattr(self, name)
            if not ok or (isinstance(value, float) and not math.isfinite(value)):
                raise ConfigError(f"{name}={value} must be {rule}")

    def key(self) -> str:
        """The cache file name: a hash of what the row's numbers depend on — the row, the
        scenario it runs, the robot's files (URDF and SRDF bytes, each mesh's path, size and
        modification time) and the versions of ofsmc, pin and numpy. Editing a URDF behind a
        path robot, or upgrading, gives a new key."""
        import importlib.metadata as md

        versions = {}
        for pkg in ("ofsmc", "pin", "numpy") + (("mujoco",) if self.plant == "mujoco" else ()):
            try:
                versions[pkg] = md.version(pkg)
            except md.PackageNotFoundError:
                versions[pkg] = "unknown"
        text = json.dumps({"row": dataclasses.asdict(self), "versions": versions,
                           "scenario": _scenario(self, limits=False).to_dict(),
                           "files": robot_fingerprint(self.robot)}, sort_keys=True, default=str)
        return hashlib.sha256(text.encode()).hexdigest()[:24]

    @property
    def label(self) -> str:
        """The robot as the table shows it: its name, or a URDF path's file name."""
        return robot_label(self.robot)


def robot_label(robot: str) -> str:
    """``/a/b/arm.urdf`` → ``arm.urdf``; names stay."""
    from pathlib import Path

    return Path(robot).name if ("/" in robot or robot.endswith((".urdf", ".xml"))) else robot


def robot_fingerprint(robot: str) -> dict[str, Any]:
    """The identity of a robot's files: SHA-256 of the URDF and SRDF, and path, size and
    modification time of every mesh the URDF names (``filename=``)."""
    import re
    from pathlib import Path

    from ofsmc.robot.sources import resolve_source

    src = resolve_source(robot, ())
    out: dict[str, Any] = {}
    for label, path in (("urdf", src.urdf), ("srdf", src.srdf)):
        if path is not None and Path(path).is_file():
            out[label] = hashlib.sha256(Path(path).read_bytes()).hexdigest()
    meshes = []
    text = Path(src.urdf).read_text(errors="replace")
    for name in sorted(set(re.findall(r'filename\s*=\s*"([^"]+)"', text))):
        found = _mesh_path(name, Path(src.urdf).parent, src.package_dirs)
        if found is not None and found.is_file():
            st = found.stat()
            meshes.append([name, str(found), st.st_size, st.st_mtime_ns])
        else:
            meshes.append([name, None])
    out["meshes"] = meshes
    return out


def _mesh_path(name: str, base, package_dirs):
    from pathlib import Path

    if name.startswith("package://"):
        rel = name[len("package://"):]
        for d in package_dirs:
            cand = Path(d) / rel
            if cand.exists():
                return cand
        return None
    if name.startswith("file://"):
        return Path(name[len("file://"):])
    return Path(base) / name


def make_rows(robots, controllers, *, seeds: int = 1, noise=(0.0,), mismatch=(1.0,),
              payload=(0.0,), duration: float = 8.0, dt: float = 1e-3,
              lock: tuple[str, ...] | None = None, friction: bool = False,
              armature: bool = False, repair_inertia: bool = False,
              path: str = "auto", plants=("pinocchio",), adaptation=None,
              integrator: str = "rk4") -> list[BenchRow]:
    """The full product, robot-major, after checking every robot name (and that MuJoCo is
    installed when a row needs it). ``adaptation`` (laws) multiplies the adaptive
    controllers' rows; ``None`` leaves each its default law. Laws given with no adaptive
    controller to apply to are refused."""
    from ofsmc.control.registry import ADAPTATION_LAWS, REGISTRY
    from ofsmc.robot.sources import known_robots

    laws: dict[str, tuple] = {}
    for c in controllers:
        entry = REGISTRY[parse_controller(c)[0]]
        laws[c] = ((None,) if adaptation is None or not entry.adaptive
                   or entry.family == "smo" else tuple(adaptation))
    if adaptation is not None:
        for law in adaptation:
            if law not in ADAPTATION_LAWS:
                raise ConfigError(f"adaptation law {law!r} is unknown; expected one of "
                                  f"{', '.join(ADAPTATION_LAWS)}")
        if all(v == (None,) for v in laws.values()):
            raise ConfigError(f"adaptation {','.join(adaptation)}: none of the controllers "
                              f"{', '.join(controllers)} adapts by (16) (asmc, aofbsmc)")

    if "mujoco" in plants:
        from ofsmc.sim.mujoco_plant import _import_mujoco

        _import_mujoco()  # the install hint now, not after the first rows ran
    if seeds < 1:
        raise ConfigError(f"seeds={seeds} must be ≥ 1")
    for robot in robots:
        if robot not in known_robots() and not str(robot).endswith((".urdf", ".xml")):
            raise ConfigError(f"unknown robot {robot!r}; expected one of "
                              f"{', '.join(known_robots())} or a URDF path")
    return [BenchRow(r, c, s, float(n), float(m), float(p), duration, dt, lock, friction,
                     armature, repair_inertia, path, e, a, integrator)
            for r in robots for e in plants for c in controllers for a in laws[c]
            for n in noise for m in mismatch for p in payload for s in range(seeds)]


def _scenario(row: BenchRow, *, limits: bool = True):
    from ofsmc.scenarios import default_scenario
    from ofsmc.sim import NoiseConfig

    name, velocity = parse_controller(row.controller)
    scn = default_scenario(row.robot, name, velocity=velocity)
    scn = dataclasses.replace(scn, lock=row.lock, friction=row.friction, armature=row.armature,
                              repair_inertia=row.repair_inertia)
    spec = scn.controller
    if row.adaptation is not None:
        spec = dataclasses.replace(spec, adaptation=dataclasses.replace(spec.adaptation,
                                                                        law=row.adaptation))
        scn = dataclasses.replace(scn, fixed=(*scn.fixed, "controller.adaptation.law"))
    if row.mismatch != 1.0:
        scn = dataclasses.replace(scn, theta_hat_factor=row.mismatch)
    elif spec.entry.adaptive and row.robot == "two_link_planar":
        spec = dataclasses.replace(spec, theta_hat=None)  # same start as every other robot
    noise = NoiseConfig()
    if row.noise > 0 and limits:
        from ofsmc.scenarios.base import scenario_robot

        effort = scenario_robot(scn).effort_limit
        scale = np.where(np.isfinite(effort), effort / 300.0, 1.0)
        noise = NoiseConfig(sigma_q=row.noise * 1e-3,
                            sigma_tau=tuple(row.noise * 0.5 * scale))
    elif row.noise > 0:  # for the cache key: the level is in the row, the limits in the files
        noise = NoiseConfig(sigma_q=row.noise * 1e-3)
    sim = dataclasses.replace(scn.sim, duration=row.duration, dt=row.dt, seed=row.seed,
                              noise=noise, path=row.path, integrator=row.integrator)
    from ofsmc.sim import PlantConfig

    plant = PlantConfig(engine=row.plant)
    if row.axis is not None and row.level > 0:
        scn, sim, plant = _robustness_axis(row, scn, sim, plant, limits)
    return dataclasses.replace(scn, controller=spec, sim=sim, payload=row.payload,
                               plant=plant, name=f"{row.label}-{row.controller}")


def _robustness_axis(row: BenchRow, scn, sim, plant, limits: bool):
    """The scenario, SimConfig and PlantConfig of a robustness row at its level (the axes of
    :mod:`ofsmc.bench.robustness`; the torque scales per joint: its effort limit)."""
    from ofsmc.sim import ActuatorConfig, DisturbanceConfig, NoiseConfig, PlantConfig

    s = float(row.level)
    effort = np.ones(1)
    if limits:  # the cache key needs only the level (the limits are in the robot's files)
        from ofsmc.scenarios.base import scenario_robot

        lim = scenario_robot(scn).effort_limit
        effort = np.where(np.isfinite(lim), lim, 300.0)

    def scaled(x: float) -> tuple[float, ...]:
        return tuple(float(v) for v in x * effort)

    if row.axis == "model":
        scn = dataclasses.replace(scn, theta_hat_factor=1.0 - s)
    elif row.axis == "noise":
        sim = dataclasses.replace(sim, noise=NoiseConfig(sigma_q=s))
    elif row.axis == "torque_noise":
        sim = dataclasses.replace(sim, noise=NoiseConfig(sigma_tau=scaled(s)))
    elif row.axis == "torque_response":
        sim = dataclasses.replace(sim, actuator=ActuatorConfig(time_constant=s))
    elif row.axis == "delay":
        sim = dataclasses.replace(sim, noise=NoiseConfig(delay=round(s)))
    elif row.axis == "perturbation":
        sim = dataclasses.replace(sim, disturbance=DisturbanceConfig(
            impulses=3, impulse=scaled(0.02 * s), steps=1, step=scaled(s), step_duration=0.2,
            start=min(1.0, 0.5 * row.duration)))
    elif row.axis == "friction_loss":
        plant = PlantConfig(engine="mujoco", frictionloss=scaled(s))
    elif row.axis == "damping":
        plant = PlantConfig(engine="mujoco", damping=s)
    return scn, sim, plant


def run_batch(rows: list[BenchRow]) -> list[dict[str, Any]]:
    """Run rows of one robot in this process — the unit of work the executors send to a
    worker. The rows share the robot's load and compiled tree, and those on the compiled path
    run side by side in one compiled call per chunk (:func:`ofsmc.sim.simulate_many`); a row's
    wall time is its share of the batch's."""
    from ofsmc.scenarios.base import build
    from ofsmc.sim import simulate_many

    runs = []
    for row in rows:
        scn = _scenario(row)
        plant, controller, sim = build(scn)
        runs.append((plant, controller, sim, {"scenario": scn.to_dict(),
                                              "scenario_name": scn.name}, scn.plant))
    results = simulate_many(runs, threads=1)  # the executor's workers are the parallelism
    return [_table_row(row, result, result.meta["wall_time"])
            for row, result in zip(rows, results, strict=True)]


def run_row(row: BenchRow) -> dict[str, Any]:
    """Run one row; return its table row (JSON-ready)."""
    from ofsmc.scenarios import run_scenario

    t0 = time.perf_counter()
    result = run_scenario(_scenario(row), design=False)
    return _table_row(row, result, time.perf_counter() - t0)


def _table_row(row: BenchRow, result, wall: float) -> dict[str, Any]:
    out = dataclasses.asdict(row)
    if row.adaptation is None:  # the law the adaptive rows ran by default
        out["adaptation"] = _adaptation_law(result)
    out.update(_outcome_columns(result, wall))
    return json_safe(out)


def _adaptation_law(result) -> str | None:
    """The adaptation law a result's controller ran (``None``: it does not adapt by (16))."""
    from ofsmc.control.registry import REGISTRY

    spec = result.meta.get("scenario", {}).get("controller", {})
    entry = REGISTRY.get(spec.get("name"))
    if entry is not None and entry.adaptive and entry.family != "smo":
        return (spec.get("adaptation") or {}).get("law")
    return None


def result_row(result) -> dict[str, Any]:
    """The benchmark table's row of any result (``ofsmc run``, ``ofsmc franka``, a sweep's
    own): what ran, read from its metadata, and its outcome (:func:`format_table`)."""
    meta = result.meta
    plant = meta.get("plant") or {}
    engine = plant.get("engine", "pinocchio")
    out = {"robot": meta.get("robot"), "controller": meta.get("controller"),
           "plant": engine, "adaptation": _adaptation_law(result), "seed": meta.get("seed"),
           "noise": (meta.get("noise") or {}).get("sigma_q"), "mismatch": None,
           "payload": None, "duration": meta.get("duration")}
    wall = meta.get("wall_time")
    out.update(_outcome_columns(result, wall if isinstance(wall, int | float) else 0.0))
    return json_safe(out)


def _outcome_columns(result, wall: float) -> dict[str, Any]:
    m = result.metrics()

    def worst(key: str) -> float | None:
        vals = [v for v in m.get(key, []) if v is not None and math.isfinite(v)]
        return max(vals) if vals else None

    return {
        "status": result.status,
        "diverged": result.status == "diverged",
        "t_end": result.t_end,
        "rms_error": worst("rms_error"),
        "rms_error_after": worst("rms_error_after"),
        "max_error": worst("max_error"),
        "rms_torque": worst("rms_torque"),
        "chattering": worst("chattering"),
        "saturated": worst("saturated_fraction"),
        "rms_error_joints": m["rms_error"],
        "wall_time": wall,
        "real_time_factor": result.t_end / wall if wall > 0 else None,
    }


TABLE_COLUMNS = (
    ("robot", "robot", "{}"), ("plant", "plant", "{}"), ("controller", "controller", "{}"),
    ("adaptation", "adaptation", "{}"), ("seed", "seed", "{}"),
    ("noise", "noise", "{:g}"), ("θ̂/θ", "mismatch", "{:g}"), ("payload", "payload", "{:g}"),
    ("rms e [rad]", "rms_error", "{:.2e}"), ("max e [rad]", "max_error", "{:.2e}"),
    ("rms τ [N·m]", "rms_torque", "{:.3g}"), ("chatter [N·m/s]", "chattering", "{:.3g}"),
    ("sat", "saturated", "{:.1%}"), ("status", "status", "{}"), ("wall [s]", "wall_time",
                                                                  "{:.2f}"),
    ("RTF", "real_time_factor", "{:.1f}"),
)


def format_table(rows: list[dict[str, Any]]) -> str:
    """A plain-text table (worst joint per metric)."""
    cells = [[h for h, _, _ in TABLE_COLUMNS]]
    for r in rows:
        line = []
        for _, key, fmt in TABLE_COLUMNS:
            v = r.get(key)
            if key == "robot" and isinstance(v, str):
                v = robot_label(v)
            line.append("—" if v is None else fmt.format(v))
        cells.append(line)
    widths = [max(len(c[i]) for c in cells) for i in range(len(TABLE_COLUMNS))]
    out = []
    for k, c in enumerate(cells):
        out.append("  ".join(x.rjust(w) if k and i > 2 else x.ljust(w)
                             for i, (x, w) in enumerate(zip(c, widths, strict=True))))
        if k == 0:
            out.append("  ".join("-" * w for w in widths))
    return "\n".join(out)
