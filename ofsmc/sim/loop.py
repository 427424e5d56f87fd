r"""The closed loop: a discrete controller at period dt (zero-order hold) on a continuous plant.

Between samples the plant :math:`M(q)\ddot q + C(q,\dot q)\dot q + g(q) = \tau` (its true
parameters, forward dynamics by ``pin.aba``) is integrated with ``substeps`` fixed steps per
sample of RK4 (the default), the explicit midpoint rule (``"rk2"``) or semi-implicit Euler
(``"euler"``, MuJoCo's default): :attr:`~ofsmc.sim.SimConfig.integrator`. Measurements are taken at
the
samples. A non-finite state or one beyond the bounds stops the run with status ``diverged``;
Ctrl-C stops it with ``interrupted``; in both cases the log up to that sample is kept.
"""

from __future__ import annotations

import dataclasses
import functools
import logging
import math
import time
from collections.abc import Callable
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pinocchio as pin

from ofsmc._signals import deferred_interrupts
from ofsmc._validation import FloatArray, as_vector, require_positive
from ofsmc.control.base import Controller
from ofsmc.errors import ConfigError, MeasurementError, ShapeError
from ofsmc.robot.params import COULOMB_VELOCITY
from ofsmc.sim.actuation import Actuation, ActuatorConfig, DisturbanceConfig
from ofsmc.sim.kernels import (
    INTEGRATORS,
    combine,
    euler_update,
    midpoint_update,
    minus_friction,
    stage,
)
from ofsmc.sim.mujoco_plant import as_plant_config
from ofsmc.sim.result import Result
from ofsmc.sim.sensors import NoiseConfig, Sensor

__all__ = ["PATHS", "Plant", "SimConfig", "choose_path", "simulate", "simulate_many"]

log = logging.getLogger(__name__)
#: the ``extra`` of a divergence's log record (a caller that expects some, ``ofsmc paper``,
#: filters them and says so in one line)
DIVERGED = {"divergence": True}


@dataclass(frozen=True)
class SimConfig:
    """How to run the loop.

    Attributes:
        duration: [s]. dt: control period [s] (paper: 1 ms). substeps: integrator steps per
            sample.
        integrator: the plant's, ``"rk4"`` (default; 4th order, four forward dynamics per
            step: a plant error of ~3e-11 rad at 1 ms on Panda), ``"rk2"`` (the explicit
            midpoint rule: 2nd order, two) or ``"euler"`` (semi-implicit Euler, MuJoCo's
            default: 1st order, one; ~1e-3 rad at 1 ms). The measured work-precision curves:
            ``benchmarks/work_precision.py``. The MuJoCo plant has RK4 and Euler.
        actuator: :class:`~ofsmc.sim.ActuatorConfig`, the motors' lag and rate limit.
        disturbance: :class:`~ofsmc.sim.DisturbanceConfig`, external torques (impulses,
            steps at seeded times) and a payload that arrives during the run.
        seed: seed of every random draw (noise).
        noise: :class:`~ofsmc.sim.NoiseConfig`.
        q0, v0: initial state [rad], [rad/s] (default: the reference at t = 0, at rest).
        max_position: ‖q‖ bound [rad]; max_velocity: ‖q̇‖ bound [rad/s]; beyond → diverged.
        max_log_bytes: the in-memory log a run may take [bytes] (default 4 GB); a longer run
            is refused before it starts, with the size it would need.
        path: ``"pinocchio"`` (the controller's ``step`` and ``pin.aba`` each sample),
            ``"compiled"`` (the fused loop of :mod:`ofsmc.sim.fused` on dynamics compiled from
            the model; an error if the controller or robot is not supported) or ``"auto"``
            (compiled where supported, else Pinocchio, with the reason logged).
    """

    duration: float = 20.0
    dt: float = 1e-3
    substeps: int = 1
    seed: int = 0
    noise: NoiseConfig = field(default_factory=NoiseConfig)
    q0: tuple[float, ...] | None = None
    v0: tuple[float, ...] | None = None
    max_position: float = 1e3
    max_velocity: float = 1e4
    max_log_bytes: float = 4e9
    path: str = "auto"
    integrator: str = "rk4"
    actuator: ActuatorConfig = field(default_factory=ActuatorConfig)
    disturbance: DisturbanceConfig = field(default_factory=DisturbanceConfig)

    def __post_init__(self) -> None:
        if self.path not in PATHS:
            raise ConfigError(f"path={self.path!r} must be one of {', '.join(PATHS)}")
        if self.integrator not in INTEGRATORS:
            raise ConfigError(f"integrator={self.integrator!r} must be one of "
                              f"{', '.join(INTEGRATORS)}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int | np.integer) \
                or self.seed < 0:
            raise ConfigError(f"seed={self.seed!r} must be a whole number ≥ 0")
        require_positive("duration", self.duration)
        require_positive("max_log_bytes", self.max_log_bytes)
        require_positive("dt", self.dt)
        if int(self.substeps) != self.substeps or self.substeps < 1:
            raise ConfigError(f"substeps={self.substeps} must be a whole number ≥ 1")
        if self.duration < self.dt:
            raise ConfigError(f"duration={self.duration} must be ≥ dt={self.dt}")
        require_positive("max_position", self.max_position)
        require_positive("max_velocity", self.max_velocity)
        d = self.disturbance
        if (d.impulses or d.steps) and d.start >= self.duration:
            raise ConfigError(f"disturbance.start={d.start:g} s is not inside the run's "
                              f"{self.duration:g} s: its impulses and steps would never come")
        if d.payload > 0 and d.payload_time >= self.duration:
            raise ConfigError(f"disturbance.payload_time={d.payload_time:g} s is not inside the "
                              f"run's {self.duration:g} s: the payload would never arrive")

    @property
    def samples(self) -> int:
        return round(self.duration / self.dt)


class Plant:
    """The robot with its true parameters, integrated under a held torque by RK4 (default), the
    explicit midpoint rule or semi-implicit Euler (``integrator``).

    Joint friction ``F_v q̇ + F_c tanh(q̇/0.01)`` (``model.damping``/``model.friction``, which
    ``pin.aba`` ignores) is applied when the robot was loaded with ``friction=True`` (its θ then
    carries the friction), or when ``friction=True`` is passed here. Otherwise the URDF's
    ``<dynamics>`` values are ignored, as Pinocchio does: z1's and xarm7's (up to 10 N·m·s/rad on
    wrists of 1e-4 kg·m²) make the plant far too stiff for RK4 at 1 ms.
    """

    def __init__(self, robot, friction: bool | None = None, integrator: str = "rk4") -> None:
        if integrator not in INTEGRATORS:
            raise ConfigError(f"integrator={integrator!r} must be one of {', '.join(INTEGRATORS)}")
        self.integrator = integrator
        self.robot = robot
        self.nv = robot.nv
        self._model, self._data = robot.model, robot.data
        self._angles = robot.config_is_angles
        # joint friction of the truth (URDF <dynamics> or set by with_theta); aba ignores it
        self._damping = np.asarray(robot.model.damping, dtype=float).copy()
        self._coulomb = np.asarray(robot.model.friction, dtype=float).copy()
        if friction is None:
            friction = robot.parameterization.has_friction
        self._friction = bool(friction) and bool(
            np.any(self._damping != 0) or np.any(self._coulomb != 0))

    @property
    def damping(self) -> FloatArray:
        """Viscous friction per joint [N·m·s/rad] (applied only when :attr:`friction`)."""
        return self._damping.copy()

    @property
    def coulomb(self) -> FloatArray:
        """Coulomb friction per joint [N·m] (applied only when :attr:`friction`)."""
        return self._coulomb.copy()

    @property
    def friction(self) -> bool:
        """Whether the plant applies its joint friction."""
        return self._friction

    def accel(self, q: FloatArray, v: FloatArray, tau: FloatArray) -> FloatArray:
        qp = q if self._angles else self.robot.configuration(q)
        if self._friction:
            net = np.empty(self.nv)
            minus_friction(tau, v, self._damping, self._coulomb, COULOMB_VELOCITY, net)
            tau = net
        return pin.aba(self._model, self._data, qp, v, tau)

    def _dynamics(self):
        """``f(q, v, τ)``: ``pin.aba`` directly where nothing is added to it."""
        if self._angles and not self._friction:
            model, data, aba = self._model, self._data, pin.aba

            def f(q_, v_, tau_):
                return aba(model, data, q_, v_, tau_)

            return f
        return self.accel

    def rk4(self, q: FloatArray, v: FloatArray, tau: FloatArray, h: float
            ) -> tuple[FloatArray, FloatArray]:
        """One RK4 step of length ``h`` [s] with ``tau`` held."""
        f = self._dynamics()
        h2 = 0.5 * h
        empty, n = np.empty, q.size
        q2, v2, q3, v3, q4, v4, qn, vn = (empty(n) for _ in range(8))
        a1 = f(q, v, tau)
        stage(q, v, v, a1, h2, q2, v2)
        a2 = f(q2, v2, tau)
        stage(q, v, v2, a2, h2, q3, v3)
        a3 = f(q3, v3, tau)
        stage(q, v, v3, a3, h, q4, v4)
        a4 = f(q4, v4, tau)
        combine(q, v, v2, v3, v4, a1, a2, a3, a4, h, qn, vn)
        return qn, vn

    def rk2(self, q: FloatArray, v: FloatArray, tau: FloatArray, h: float
            ) -> tuple[FloatArray, FloatArray]:
        """One step of the explicit midpoint rule of length ``h`` [s] with ``tau`` held."""
        f = self._dynamics()
        empty, n = np.empty, q.size
        q2, v2, qn, vn = (empty(n) for _ in range(4))
        a1 = f(q, v, tau)
        stage(q, v, v, a1, 0.5 * h, q2, v2)
        midpoint_update(q, v, v2, f(q2, v2, tau), h, qn, vn)
        return qn, vn

    def euler(self, q: FloatArray, v: FloatArray, tau: FloatArray, h: float
              ) -> tuple[FloatArray, FloatArray]:
        """One semi-implicit Euler step of length ``h`` [s] with ``tau`` held."""
        qn, vn = np.empty(q.size), np.empty(q.size)
        euler_update(q, v, self._dynamics()(q, v, tau), h, qn, vn)
        return qn, vn

    engine = "pinocchio"

    def switch(self, robot) -> None:
        """Integrate ``robot``'s dynamics from now on (a payload that arrived: the same
        joints, other inertias)."""
        self._model, self._data = robot.model, robot.data

    def advance(self, q: FloatArray, v: FloatArray, tau: FloatArray, dt: float,
                substeps: int) -> tuple[FloatArray, FloatArray]:
        """The state after one sample of ``dt`` with ``tau`` held (``substeps`` steps of the
        plant's integrator)."""
        h = dt / substeps
        step = getattr(self, self.integrator)
        for _ in range(substeps):
            q, v = step(q, v, tau, h)
        return q, v

    def describe(self) -> dict[str, Any]:
        """What the result files record of this plant."""
        import pinocchio

        return {"engine": "pinocchio", "version": pinocchio.__version__,
                "integrator": INTEGRATOR_NAMES[self.integrator],
                "friction": self._friction,
                "effects": {"damping": self._damping.tolist() if self._friction else None,
                            "coulomb": self._coulomb.tolist() if self._friction else None}}

    def energy(self, q: FloatArray, v: FloatArray) -> float:
        """Kinetic plus potential energy [J]."""
        qp = self.robot.configuration(q)
        return float(pin.computeKineticEnergy(self._model, self._data, qp, v)
                     + pin.computePotentialEnergy(self._model, self._data, qp))


def _versions() -> dict[str, str]:
    return dict(_installed_versions())


@functools.cache
def _installed_versions() -> tuple[tuple[str, str], ...]:
    import importlib.metadata as md

    out = {}
    for pkg in ("ofsmc", "pin", "numpy", "scipy", "example-robot-data"):
        try:
            out[pkg] = md.version(pkg)
        except md.PackageNotFoundError:
            out[pkg] = "unknown"
    return tuple(out.items())


def simulate(plant_robot, controller: Controller, config: SimConfig | None = None, *,
             meta: dict | None = None,
             progress: Callable[[int, int], None] | None = None, plant=None) -> Result:
    """Run the closed loop and return its :class:`~ofsmc.sim.Result` (status ``ok``, ``diverged`` or
    ``interrupted``; the log up to the last sample is kept in every case).

    Args:
        plant_robot: the plant (a :class:`~ofsmc.robot.Robot` with the true parameters).
        controller: any :class:`~ofsmc.control.Controller` on a model of the same arm.
        config: :class:`SimConfig`.
        meta: extra metadata stored in the result.
        progress: called as ``progress(k, n)`` after each chunk of the fused loop (1 % of the
            run or 1000 samples, whichever is more) or every 1 % of the Pinocchio path's.
        plant: the engine that integrates ``plant_robot``: ``"pinocchio"`` (default),
            ``"mujoco"`` or a :class:`~ofsmc.sim.PlantConfig` (MuJoCo with damping,
            armature, friction loss); recorded in the result's ``meta["plant"]``.
    """
    cfg = config or SimConfig()
    prep = _prepare(plant_robot, controller, cfg, meta, plant)
    run = _run_compiled if prep.path == "compiled" else _run_stepwise
    with _quiet_overflow():
        try:
            outcome = run(prep.plant, controller, cfg, prep.sensor, prep.q, prep.v, prep.logs,
                          prep.extra, progress, prep.actuation)
        except KeyboardInterrupt as err:
            outcome = _interrupted(err, cfg.dt)
    return _finish(prep, *outcome, progress=progress)


def simulate_many(runs: list[tuple], *, progress: Callable[[int, int], None] | None = None,
                  threads: int | None = None) -> list[Result]:
    """Run several closed loops ``(plant_robot, controller, config, meta[, plant])``; those on the
    compiled path advance side by side, chunk by chunk (
    :func:`ofsmc.sim.fused.timed_chunks_many`), the others one after the other. The results are
    those :func:`simulate` gives each run alone (the same arithmetic, sample by sample).
    ``progress(k, n)`` follows the compiled batch. An interrupt marks every unfinished run
    ``interrupted`` (logs kept).

    ``threads``: the compiled loops run on this many threads (they release the GIL), so a
    batch uses the cores of one process; default: the ``OFSMC_THREADS`` environment variable,
    else every core this process may run on (ofsmc's own worker processes set it to 1: their
    pool is the parallelism). The results do not depend on it, bit for bit."""
    for k, run in enumerate(runs):
        if not isinstance(run, tuple | list) or len(run) not in (4, 5):
            raise ConfigError(f"simulate_many: run {k} is {type(run).__name__}"
                              + (f" of {len(run)}" if isinstance(run, tuple | list) else "")
                              + "; expected a tuple (plant_robot, controller, config, meta"
                              "[, plant])")
    threads = default_threads() if threads is None else threads
    if isinstance(threads, bool) or not isinstance(threads, int | np.integer) or threads < 1:
        raise ConfigError(f"threads={threads!r} must be a whole number ≥ 1")
    preps = [_prepare(run[0], run[1], run[2] or SimConfig(), run[3],
                      run[4] if len(run) > 4 else None) for run in runs]
    outcomes: list = [None] * len(preps)
    fused = [i for i, p in enumerate(preps) if p.path == "compiled"]
    stopped = False  # an interrupt came (even if every fused run had ended by then)
    with _quiet_overflow():
        if fused:
            outcomes_f, stopped = _run_compiled_many([preps[i] for i in fused], progress,
                                                     int(threads))
            for i, o in zip(fused, outcomes_f, strict=True):
                outcomes[i] = o
        for i, p in enumerate(preps):
            if outcomes[i] is not None:
                continue
            if stopped or any(o is not None and o[0] == "interrupted" for o in outcomes):
                outcomes[i] = ("interrupted", "interrupted by the user before it started", 0,
                               0.0)
                continue
            try:
                outcomes[i] = _run_stepwise(p.plant, p.controller, p.cfg, p.sensor, p.q, p.v,
                                             p.logs, p.extra, None, p.actuation)
            except KeyboardInterrupt as err:
                outcomes[i] = _interrupted(err, p.cfg.dt)
    if threads > 1 and len(preps) > 1:  # the finish's kernels release the GIL too
        from concurrent.futures import ThreadPoolExecutor

        with ThreadPoolExecutor(min(int(threads), len(preps))) as pool:
            return list(pool.map(lambda po: _finish(po[0], *po[1]),
                                 zip(preps, outcomes, strict=True)))
    return [_finish(p, *o) for p, o in zip(preps, outcomes, strict=True)]


def default_threads() -> int:
    """``OFSMC_THREADS`` if set, else the cores this process may run on."""
    import os

    text = os.environ.get("OFSMC_THREADS", "").strip()
    if text:
        try:
            value = int(text)
        except ValueError:
            raise ConfigError(f"OFSMC_THREADS={text!r} must be a whole number ≥ 1") from None
        if value < 1:
            raise ConfigError(f"OFSMC_THREADS={text!r} must be a whole number ≥ 1")
        return value
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return max(1, os.cpu_count() or 1)


@dataclass
class _Prepared:
    """A run set up and not yet started: its plant, sensor, initial state and log buffers."""

    plant_robot: Any
    controller: Controller
    cfg: SimConfig
    meta: dict | None
    plant: Any  # Plant or MujocoPlant
    sensor: Sensor
    q: FloatArray
    v: FloatArray
    logs: dict
    extra: dict
    path: str
    step_mode: str | None  # the controller's own, restored at the end
    actuation: Actuation


def _prepare(plant_robot, controller: Controller, cfg: SimConfig, meta: dict | None,
             plant_config=None) -> _Prepared:
    from ofsmc._signals import raise_if_interrupted

    raise_if_interrupted("the simulation")  # a Ctrl-C swallowed by a library stops here
    if not math.isclose(float(controller.dt), float(cfg.dt), rel_tol=1e-12, abs_tol=0.0):
        # the period is the controller's (its observer and adaptation are discretized at
        # it): a loop at another period would run a different controller silently
        raise ConfigError(f"the controller was built for dt={controller.dt!r} s but the run's "
                          f"SimConfig has dt={cfg.dt!r} s: build it with the run's period (or "
                          "run at its own)")
    nv = plant_robot.nv
    if controller.robot.nv != nv:
        raise ShapeError(f"controller has {controller.robot.nv} joints, plant has {nv}")
    n = cfg.samples
    need = log_bytes(n, nv, controller.robot.parameterization.size)
    if need > cfg.max_log_bytes:
        raise ConfigError(
            f"duration={cfg.duration:g} s at dt={cfg.dt:g} s is {n:,} samples; their log would "
            f"take about {need / 1e9:.3g} GB of memory, above max_log_bytes="
            f"{cfg.max_log_bytes / 1e9:.3g} GB: shorten the run, raise the control period, or "
            "raise sim.max_log_bytes"
        )
    plant_cfg = as_plant_config(plant_config)
    if plant_cfg.engine == "mujoco":
        from ofsmc.sim.mujoco_plant import MujocoPlant

        plant = MujocoPlant(plant_robot, plant_cfg, cfg.dt, cfg.substeps, cfg.integrator)
    else:
        plant = Plant(plant_robot, integrator=cfg.integrator)
    qd0, _, _ = controller.reference(0.0)
    q = qd0.copy() if cfg.q0 is None else as_vector("q0", cfg.q0, nv).copy()
    v = np.zeros(nv) if cfg.v0 is None else as_vector("v0", cfg.v0, nv).copy()
    sensor = Sensor(cfg.noise, nv, n, cfg.seed)
    actuation = Actuation(cfg.actuator, cfg.disturbance, nv, n, cfg.dt, cfg.seed)
    if cfg.disturbance.payload > 0 and plant_cfg.engine == "mujoco":
        raise ConfigError("disturbance.payload: the MuJoCo plant does not change its bodies "
                          "during a run; use the Pinocchio plant for a payload that arrives")
    path = choose_path(cfg.path, plant_robot, controller, plant_cfg.engine)
    mode = getattr(controller, "step_mode", None)
    if path == "pinocchio" and mode is not None:
        # the Pinocchio path is the independent reference: the law on Pinocchio's regressor
        # too (the fused loop shares the compiled law with the compiled step); the
        # controller's own mode is given back when the run ends
        controller.step_mode = "pinocchio"
    controller.reset(q, None if cfg.v0 is None else v, 0.0)
    logs: dict[str, FloatArray] = {
        name: np.empty((n, nv))
        for name in ("q", "v", "q_meas", "tau_applied")
    }
    if actuation.w_ext.shape[0]:  # the external torques the plant also got
        logs["tau_ext"] = np.empty((n, nv))
    return _Prepared(plant_robot, controller, cfg, meta, plant, sensor, q, v, logs, {}, path,
                     mode, actuation)


@contextmanager
def _quiet_overflow():
    """Divergence is a status, not noise: NumPy's overflow warnings are silenced."""
    with np.errstate(over="ignore", invalid="ignore"):
        yield


def _interrupted(err: BaseException, dt: float) -> tuple:
    k_done = getattr(err, "k_done", 0)
    message = f"interrupted by the user at t = {k_done * dt:.4f} s"
    log.warning(message)
    return "interrupted", message, k_done, float(getattr(err, "wall", 0.0))


def _finish(prep: _Prepared, status: str, message: str, k_done: int, wall: float, *,
            progress: Callable[[int, int], None] | None = None) -> Result:
    """The run's :class:`~ofsmc.sim.Result` from its buffers (shielded from a second interrupt)."""
    plant_robot, controller, cfg = prep.plant_robot, prep.controller, prep.cfg
    n, nv, dt = cfg.samples, plant_robot.nv, cfg.dt
    logs, extra = prep.logs, prep.extra
    path, meta = prep.path, prep.meta
    if prep.step_mode is not None:
        controller.step_mode = prep.step_mode
    t_log = np.arange(n) * dt
    # a second Ctrl-C (or SIGTERM) must not lose the log: finish it first
    with deferred_interrupts("finishing the run's log"):
        if progress is not None and status != "interrupted":
            progress(n, n)

        signals_out = {"t": t_log[:k_done]}
        signals_out.update({name: arr[:k_done] for name, arr in logs.items()})
        signals_out.update({name: arr[:k_done] for name, arr in extra.items()})
        for name in ("q_d", "qd_d", "qdd_d", "tau_cmd", "tau"):  # stopped before the 1st step
            signals_out.setdefault(name, np.empty((0, nv)))
        finish_signals(plant_robot, controller, signals_out)
        info = describe_run(plant_robot, controller)
        info.update({
            "dt": dt,
            "duration": cfg.duration,
            "substeps": cfg.substeps,
            "integrator": cfg.integrator,
            "seed": cfg.seed,
            "noise": cfg.noise.as_dict(),
            "wall_time": wall,
            # None when too little ran to time (an interrupt before the first samples)
            "real_time_factor": ((max(k_done - 1, 0) * dt) / wall
                                 if wall > 0 and k_done > 1 else None),
            "path": path,
            "plant": prep.plant.describe(),
            "actuation": prep.actuation.describe(),
        })
        info.update(meta or {})
        t_end = float(k_done * dt)
        result = Result(signals=signals_out, meta=info, status=status, t_end=t_end,
                        message=message)
    return result


def finish_signals(plant_robot, controller: Controller, signals: dict) -> None:
    """Add to a run's logged ``signals`` what is computed from them: the Lyapunov function
    ``V`` and, for an adapting law, θ̂'s physical consistency (its pseudo-inertias)."""
    V = lyapunov(plant_robot, controller, signals)
    if V is not None:
        signals["V"] = V
    if "theta_hat" in signals:
        from ofsmc.sim.consistency import consistency_signals

        signals.update(consistency_signals(plant_robot, controller, signals["theta_hat"]))


def describe_run(plant_robot, controller: Controller) -> dict[str, Any]:
    """The metadata every result file carries about its robot and controller (what replay,
    identification and the metrics read back)."""
    return {
        "robot": plant_robot.name,
        "robot_source": str(plant_robot.source.urdf),
        "robot_origin": plant_robot.source.origin,
        "locked": plant_robot.locked,
        "joint_names": list(plant_robot.joint_names),
        "kinematics": plant_robot.kinematic_signature(),
        "params": plant_robot.parameterization.kind,
        "theta_true": plant_robot.theta.tolist(),
        "controller": controller.name,
        # the gains that ran (the per-robot defaults fill them in: the scenario keeps what was
        # asked, which may be the dataclass's default)
        "gains": (None if getattr(controller, "gains", None) is None else
                  {k: np.asarray(v, dtype=float).tolist()
                   for k, v in dataclasses.asdict(controller.gains).items()}),
        "tau_max": [float(x) for x in controller.limit.tau_max],  # inf: no limit
        "versions": _versions(),
    }


PATHS = ("auto", "pinocchio", "compiled")
#: how result files name the integrators (``meta["plant"]["integrator"]``)
INTEGRATOR_NAMES = {"rk4": "RK4", "rk2": "RK2 (explicit midpoint)",
                    "euler": "semi-implicit Euler"}


def choose_path(path: str, plant_robot, controller, engine: str = "pinocchio") -> str:
    """``"compiled"``, ``"pinocchio"`` or ``"step"`` for a run (see
    :attr:`~ofsmc.sim.SimConfig.path`):
    ``"step"`` is the loop of ``pinocchio`` with the controller's own (compiled) step, for a
    plant the fused loop does not integrate (MuJoCo).

    Raises:
        ConfigError: ``path="compiled"`` for a controller, robot or plant the fused loop
            cannot run.
    """
    if path == "pinocchio":
        return path
    if engine != "pinocchio":
        if path == "compiled":
            raise ConfigError(f"path='compiled' cannot run this: the fused loop integrates the "
                              f"Pinocchio model, not a {engine} plant (use path='auto')")
        return "step"
    from ofsmc.dynamics import TreeUnsupported
    from ofsmc.sim.fused import fused_support

    reason = fused_support(controller)
    if not reason:
        try:
            plant_robot.compiled_tree()
            controller.robot.compiled_tree()
        except TreeUnsupported as err:
            reason = f"the compiled dynamics: {err}"
    if not reason:
        return "compiled"
    if path == "compiled":
        raise ConfigError(f"path='compiled' cannot run this: {reason}")
    log.info("%s runs on the Pinocchio path: %s", controller.name, reason)
    return "pinocchio"


def _run_stepwise(plant, controller, cfg, sensor, q, v, logs, extra, progress, actuation):
    """The loop on the controller's ``step`` and the plant's ``advance`` (Pinocchio's ``aba`` in
    RK4, or MuJoCo) every sample; fills
    ``logs`` and ``extra`` (the controller's signals). Returns ``(status, message, k_done,
    wall)`` — the wall time from the second sample (the first may compile or load kernels) —
    or raises ``KeyboardInterrupt`` with ``k_done`` set."""
    n, dt = cfg.samples, cfg.dt
    status, message, k_done = "ok", "", n
    needs_v = controller.needs_velocity
    step, measure, actuate, advance = (controller.step, sensor.measure, sensor.actuate,
                                       plant.advance)
    substeps = cfg.substeps
    qmax, vmax = cfg.max_position, cfg.max_velocity
    every = max(1, n // 100)
    L_q, L_v, L_qm, L_ta = logs["q"], logs["v"], logs["q_meas"], logs["tau_applied"]
    qmax2, vmax2 = qmax * qmax, vmax * vmax
    signals = controller.signals
    act = actuation
    L_ext = logs.get("tau_ext")
    payload_robot = (plant.robot.with_payload(cfg.disturbance.payload)
                     if act.k_payload < n else None)
    wall0 = time.perf_counter()
    k = 0
    try:
        from ofsmc._signals import raise_if_interrupted

        for k in range(n):
            if not k & 1023:
                raise_if_interrupted("the next samples")  # one a library swallowed
            t = k * dt
            q_meas = measure(k, q)
            tau = step(t, q_meas, v if needs_v else None)
            tau_applied = act.apply(k, actuate(k, tau))
            tau_plant = tau_applied
            if L_ext is not None:
                L_ext[k] = act.w_ext[k]
                tau_plant = tau_applied + act.w_ext[k]
            if k == act.k_payload:
                plant.switch(payload_robot)
            L_q[k] = q
            L_v[k] = v
            L_qm[k] = q_meas
            L_ta[k] = tau_applied
            if k == 0:  # the controller's signals (reference, τ, S, θ̂, estimates...)
                for name, value in signals.items():
                    extra[name] = np.empty((n, np.size(value)))
                wall0 = time.perf_counter()
            for name, arr in extra.items():
                arr[k] = signals[name]
            q, v = advance(q, v, tau_plant, dt, substeps)
            if not (q @ q <= qmax2 and v @ v <= vmax2):  # also catches NaN
                status = "diverged"
                k_done = k + 1
                message = (f"state left the bounds (‖q‖ ≤ {qmax:g} rad, ‖q̇‖ ≤ {vmax:g} rad/s) "
                           f"or became non-finite after t = {t + dt:.4f} s")
                log.warning("%s: %s", controller.name, message, extra=DIVERGED)
                break
            if progress is not None and k % every == 0:
                progress(k, n)
    except MeasurementError as err:  # the controller refused the sample: the loop diverged
        status, k_done = "diverged", k
        message = f"the controller rejected the sample at t = {k * dt:.4f} s: {err}"
        log.warning("%s: %s", controller.name, message, extra=DIVERGED)
    except KeyboardInterrupt:
        raise _Interrupted(k, time.perf_counter() - wall0) from None
    return status, message, k_done, time.perf_counter() - wall0


def _run_compiled(plant, controller, cfg, sensor, q, v, logs, extra, progress, actuation):
    """The fused loop, with :func:`_run_stepwise`'s contract."""
    from ofsmc.sim.fused import timed_chunks

    plan, all_logs = _compiled_setup(plant, controller, cfg, sensor, q, v, logs, extra,
                                     actuation)
    try:
        code, k_done, wall = timed_chunks(plan, all_logs, cfg.samples, progress)
    except KeyboardInterrupt as err:
        k_done, code = getattr(err, "k_done", 0), (getattr(err, "codes", None) or [0])[0]
        if not _ended(code, k_done, cfg):
            raise _Interrupted(k_done, getattr(err, "wall", 0.0)) from None
        wall = getattr(err, "wall", 0.0)  # it had ended when the interrupt came: its outcome
    return _compiled_outcome(plan, controller, cfg, code, k_done, wall)


def _ended(code: int, k_done: int, cfg: SimConfig) -> bool:
    """Whether a fused loop had ended (finished or diverged) by itself."""
    return code != 0 or k_done >= cfg.samples


def _run_compiled_many(preps: list, progress, threads: int = 1) -> tuple[list[tuple], bool]:
    """The fused loops of several prepared runs side by side: their outcomes
    (:func:`_run_stepwise`'s tuples) and whether an interrupt stopped the batch (a run that
    had ended by then keeps its own outcome). The batch's wall time is shared among the runs
    by their samples, and kept whole in each run's metadata (``batch``)."""
    from ofsmc.sim.fused import timed_chunks_many

    setups = [_compiled_setup(p.plant, p.controller, p.cfg, p.sensor, p.q, p.v, p.logs,
                              p.extra, p.actuation) for p in preps]
    ns = [p.cfg.samples for p in preps]
    try:
        codes, k_done, wall = timed_chunks_many([s[0] for s in setups], [s[1] for s in setups],
                                                ns, progress, threads)
    except KeyboardInterrupt as err:  # the runs that had ended keep their own outcome
        k_all = getattr(err, "k_done", [0] * len(preps))
        k_all = k_all if isinstance(k_all, list) else [k_all]
        c_all = getattr(err, "codes", None) or [0] * len(preps)
        wall = getattr(err, "wall", 0.0) / max(len(preps), 1)
        return [_compiled_outcome(s[0], p.controller, p.cfg, c, k, wall)
                if _ended(c, k, p.cfg) else _interrupted(_Interrupted(k, wall), p.cfg.dt)
                for s, p, c, k in zip(setups, preps, c_all, k_all, strict=True)], True
    total = max(sum(ns), 1)
    out = []
    for p, (plan, _), code, k in zip(preps, setups, codes, k_done, strict=True):
        p.meta = dict(p.meta or {}, batch={"runs": len(preps), "wall_time": wall,
                                           "threads": min(threads, len(preps))})
        out.append(_compiled_outcome(plan, p.controller, p.cfg, code, k,
                                     wall * p.cfg.samples / total))
    return out, False


def _compiled_setup(plant, controller, cfg, sensor, q, v, logs, extra, actuation):
    """The fused plan of a run and its log buffers (the controller's go into ``extra``)."""
    from ofsmc.sim.fused import plan_fused

    n, nv = cfg.samples, plant.nv
    plan = plan_fused(plant, controller, cfg, sensor, q, v, actuation)
    extra["q_d"], extra["qd_d"], extra["qdd_d"] = plan.run.QD, plan.run.QDD, plan.run.QDDD
    keys = plan.sample.keys  # the signals the controller's sample has
    rows = {k: n if k in keys else 0 for k in ("S", "theta_hat", "q_hat", "v_hat")}
    buffers = {"tau_cmd": np.empty((n, nv)), "tau": np.empty((n, nv)),
               "S": np.empty((rows["S"], nv)), "theta_hat": np.empty((rows["theta_hat"], plan.p)),
               "q_hat": np.empty((rows["q_hat"], nv)), "v_hat": np.empty((rows["v_hat"], nv))}
    for k in ("q_hat", "v_hat", "S", "theta_hat", "tau_cmd", "tau"):
        if k in keys:
            extra[k] = buffers[k]
    all_logs = dict(logs)
    all_logs.update(buffers)
    all_logs.setdefault("tau_ext", np.empty((0, nv)))
    return plan, all_logs


def _compiled_outcome(plan, controller, cfg, code: int, k_done: int, wall: float) -> tuple:
    """``(status, message, k_done, wall)`` of a fused run from its kernel's code."""
    status, message, dt = "ok", "", cfg.dt
    if code == 1:
        status = "diverged"
        message = (f"state left the bounds (‖q‖ ≤ {cfg.max_position:g} rad, ‖q̇‖ ≤ "
                   f"{cfg.max_velocity:g} rad/s) or became non-finite after t = "
                   f"{k_done * dt:.4f} s")
        log.warning("%s: %s", controller.name, message, extra=DIVERGED)
    elif code == 2:
        status = "diverged"
        message = (f"the controller rejected the sample at t = {k_done * dt:.4f} s: the "
                   "measurement is beyond the plausible range or the torque or θ̂ is not finite")
        log.warning("%s: %s", controller.name, message, extra=DIVERGED)
    if plan.p:  # the run's last θ̂ becomes the controller's
        controller.theta_hat = plan.sample.theta.copy()
    return status, message, k_done, wall


class _Interrupted(KeyboardInterrupt):
    """An interrupted loop: the samples done and the wall time they took [s]."""

    def __init__(self, k_done: int, wall: float = 0.0) -> None:
        super().__init__(k_done)
        self.k_done, self.wall = k_done, wall


def log_bytes(samples: int, nv: int, p: int) -> int:
    """Memory [bytes] the log of a run takes, at most: 4 plant signals and up to ~10 controller
    signals of ``nv`` per sample, θ̂ (``p``), t and V."""
    return int(samples) * 8 * (14 * nv + p + 2)


def lyapunov(plant_robot, controller: Controller, s: dict[str, FloatArray]) -> FloatArray | None:
    r""":math:`V = \tfrac12 S^T M(q) S + \tfrac12 \tilde\theta^T \Gamma^{-1} \tilde\theta` (eq. 20)
    with the true S and M of the plant and :math:`\tilde\theta = \theta - \hat\theta`, for the
    controllers that define it (:meth:`~ofsmc.control.Controller.lyapunov_spec`; the θ̃ term only
    when adaptive
    and on the same parameterization)."""
    spec = controller.lyapunov_spec()
    if spec is None or s["t"].size == 0:
        return None
    lam, adaptation = spec
    S = np.ascontiguousarray((s["v"] - s["qd_d"]) + lam * (s["q"] - s["q_d"]))
    V = 0.5 * kinetic_form(plant_robot, np.ascontiguousarray(s["q"]), S)
    same = plant_robot.parameterization is controller.robot.parameterization
    if adaptation is not None and same and "theta_hat" in s:
        # the law's own metric: ½ θ̃ᵀΓ⁻¹θ̃ (gradient), Σ d_ψ(J‖Ĵ)/γ (log-det)
        V = V + adaptation.divergence(plant_robot.theta, s["theta_hat"])
    return V


def kinetic_form(robot, Q: FloatArray, S: FloatArray) -> FloatArray:
    """``S_kᵀ M(q_k) S_k`` for every row k (compiled when the robot's tree compiles)."""
    from ofsmc.dynamics import TreeUnsupported
    from ofsmc.dynamics.tree import quadratic_mass_form

    try:
        tree = robot.compiled_tree()
    except TreeUnsupported:
        return np.array([S[i] @ robot.mass_matrix(Q[i]) @ S[i] for i in range(S.shape[0])])
    out = np.empty(S.shape[0])
    quadratic_mass_form(tree.parent, tree.kind, tree.axis, tree.rot, tree.pos, tree.pi,
                        tree.armature, Q, S, out)
    return out
