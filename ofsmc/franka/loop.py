r"""ofsmc's controller as the 1 kHz torque loop of a Franka arm (libfranka), or of ofsmc's own
simulator of it (a dry run): one loop for both.

A run, in order:

1. the scenario is built as ``ofsmc run`` builds it (:func:`ofsmc.scenarios.build`), on the
   robot's own model (:mod:`ofsmc.franka.model`); its reference is checked over the whole run
   against the joint limits and velocity limits *before* anything moves;
2. **the start**: a minimum-jerk joint position motion to the reference's start pose,
   ``q(s) = q_0 + (q_d(0) - q_0)(10 s^3 - 15 s^4 + 6 s^5)``, ``s = t/T``, with ``T`` the
   shortest time that keeps the peak velocity ``1.875 Δ/T`` and acceleration
   ``5.77 Δ/T²`` within :attr:`~ofsmc.franka.FrankaConfig.start_velocity` and
   :attr:`~ofsmc.franka.FrankaConfig.start_acceleration`; then torque control;
3. **every cycle**: read the state (``q``, the robot's ``q̇``), run the controller's compiled
   ``update`` (its observer uses ``q`` only), and command

   .. math:: \tau_{sent} = \mathrm{rate}\big(\mathrm{clip}(\mathrm{lowpass}(\tau - g_r(q)))\big)

   where :math:`g_r` is the gravity torque the robot adds to every command itself (its own
   model, :meth:`~ofsmc.franka.FrankaModel.gravity_torque`): subtracting it makes the
   joints apply the law's :math:`\tau` — the paper's laws model the whole
   :math:`M\ddot q + C\dot q + g`, and their adaptation estimates gravity with the rest, so
   the robot's compensation is taken out rather than modelled as a known part (that would
   change the regressor of every law). ``lowpass`` is libfranka's first-order filter
   (``franka::lowpassFilter``, gain :math:`\Delta/(\Delta + 1/(2\pi f_c))`, default
   :math:`f_c` = 100 Hz as ``Robot::control``'s), ``clip`` keeps
   :math:`\tau_{sent} + g_r` inside the effort limits of the robot's model, and ``rate`` is
   ``franka::limitRate`` with 1000 N·m/s (``kMaxTorqueRate``) — libfranka applies both only
   in ``Robot::control``; the active-control interface ofsmc uses (``readOnce`` /
   ``writeOnce``) sends the torque as it is, so ofsmc applies them, and the dry run too;
4. **the end**: the last command carries ``motion_finished``. A robot error
   (``ControlException``, a reflex), a lost connection (``NetworkException``), Ctrl-C, a
   sample the controller refuses, or ofsmc's own checks (a joint within
   :attr:`~ofsmc.franka.FrankaConfig.position_margin` of its limit, faster than
   :attr:`~ofsmc.franka.FrankaConfig.velocity_fraction` of its limit, or farther than
   :attr:`~ofsmc.franka.FrankaConfig.max_error` from the reference) stop the robot
   (``Robot::stop``) and
   end the run with status ``error``, ``interrupted``, ``diverged`` or ``stopped`` and the
   message, keeping the log up to that sample — as a diverged simulation keeps its own.

The log is an ofsmc result (:class:`~ofsmc.sim.Result`), one row per 1 ms sample of the
robot's clock: a sample whose state never came (the previous command took too long, a packet
was lost) is a row with ``missed = 1``, the controller stepped on the newest measurement, the
robot holding the previous command.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from ofsmc._validation import require_positive
from ofsmc.errors import ConfigError, MeasurementError, RobotInterfaceError

__all__ = ["CYCLE", "FRANKA_SETTINGS", "FrankaConfig", "StartMotion", "TorqueShaper",
           "check_reference", "cycle_statistics", "run_franka"]

log = logging.getLogger(__name__)

#: the robot's control period [s]
CYCLE = 1e-3
#: libfranka's ``kMaxTorqueRate`` [N·m/s]
MAX_TORQUE_RATE = 1000.0
#: the scenario settings that apply to a robot (a simulation's plant, noise, integrator,
#: disturbances and period do not: refused by name)
FRANKA_SETTINGS = ("controller", "reference", "sim.duration", "params", "friction",
                   "armature", "repair_inertia", "theta_hat_factor", "theta_hat_guess")


@dataclass(frozen=True)
class FrankaConfig:
    """How ofsmc drives the robot (every field validated; units in brackets).

    Attributes:
        cutoff_frequency: [Hz] libfranka's low-pass on the torque command; ``None`` for
            none (libfranka's ``Robot::control`` default: 100).
        rate_limit: limit the command's rate to 1000 N·m/s per joint (libfranka's
            ``limitRate``; the robot stops with ``controller_torque_discontinuity`` beyond).
        start_velocity: [rad/s] peak joint velocity of the move to the start pose.
        start_acceleration: [rad/s²] its peak acceleration.
        start_tolerance: [rad] the largest distance from the start pose at which torque
            control may begin.
        position_margin: [rad] stop when a joint comes this close to its limit; the
            reference must stay twice as far.
        velocity_fraction: stop when a joint moves faster than this fraction of its limit.
        reference_velocity_fraction: the reference may not ask for more of a joint's
            velocity limit than this.
        max_error: [rad] stop when a joint is this far from its reference.
        max_missed: stop when more cycles than this pass in a row without a state (a real
            robot stops itself sooner, by its ``control_command_success_rate``).
    """

    cutoff_frequency: float | None = 100.0
    rate_limit: bool = True
    start_velocity: float = 0.3
    start_acceleration: float = 1.0
    start_tolerance: float = 0.02
    position_margin: float = 0.02
    velocity_fraction: float = 0.9
    reference_velocity_fraction: float = 0.5
    max_error: float = 0.3
    max_missed: int = 20

    def __post_init__(self) -> None:
        if self.cutoff_frequency is not None:
            require_positive("cutoff_frequency", self.cutoff_frequency)
            if self.cutoff_frequency >= 1000.0:
                raise ConfigError(f"cutoff_frequency={self.cutoff_frequency:g} Hz must be below "
                                  "1000 Hz (libfranka's kMaxCutoffFrequency: at or above it "
                                  "the filter is off; say None)")
        if not isinstance(self.rate_limit, bool):
            raise ConfigError(f"rate_limit={self.rate_limit!r} must be True or False")
        for name in ("start_velocity", "start_acceleration", "start_tolerance",
                     "position_margin", "max_error"):
            require_positive(name, getattr(self, name))
        if isinstance(self.max_missed, bool) or not isinstance(self.max_missed, int) \
                or self.max_missed < 0:
            raise ConfigError(f"max_missed={self.max_missed!r} must be a whole number ≥ 0")
        for name in ("velocity_fraction", "reference_velocity_fraction"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and 0 < value <= 1):
                raise ConfigError(f"{name}={value!r} must be in (0, 1]")

    def as_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


class TorqueShaper:
    """What stands between the law's torque and the robot (see the module docstring):
    libfranka's low-pass, the effort range, libfranka's rate limit.

    Args:
        tau_max: the joints' effort limits [N·m], ``(n,)``.
        config: :class:`FrankaConfig`.
        dt: the cycle [s].
    """

    def __init__(self, tau_max: np.ndarray, config: FrankaConfig, dt: float = CYCLE) -> None:
        self.tau_max = np.asarray(tau_max, dtype=float)
        fc = config.cutoff_frequency
        #: libfranka's ``lowpassFilter`` gain (1: no filter)
        self.gain = 1.0 if fc is None else dt / (dt + 1.0 / (2.0 * math.pi * fc))
        self.step = MAX_TORQUE_RATE * dt if config.rate_limit else math.inf
        self.last = np.zeros_like(self.tau_max)  # the robot's last command: 0 at the start
        self.clipped = 0  # samples where the effort range cut the command

    def __call__(self, tau: np.ndarray, gravity: np.ndarray) -> np.ndarray:
        """The command to send [N·m] for the law's torque ``tau`` with the robot adding
        ``gravity``."""
        last = self.last
        x = tau - gravity
        if self.gain < 1.0:
            x = self.gain * x + (1.0 - self.gain) * last
        lo, hi = -self.tau_max - gravity, self.tau_max - gravity
        y = np.minimum(np.maximum(x, lo), hi)
        if not np.array_equal(x, y):
            self.clipped += 1
        if self.step < math.inf:
            y = last + np.clip(y - last, -self.step, self.step)
        self.last = y
        return y


@dataclass(frozen=True)
class StartMotion:
    """The minimum-jerk move from ``start`` to ``goal`` [rad] in ``duration`` [s]."""

    start: np.ndarray
    goal: np.ndarray
    duration: float

    @classmethod
    def plan(cls, start, goal, config: FrankaConfig) -> StartMotion:
        start, goal = np.asarray(start, dtype=float), np.asarray(goal, dtype=float)
        d = float(np.max(np.abs(goal - start))) if start.size else 0.0
        T = max(0.5, 1.875 * d / config.start_velocity,
                math.sqrt(5.7735 * d / config.start_acceleration))
        return cls(start, goal, T)

    def __call__(self, t: float) -> np.ndarray:
        s = min(max(t / self.duration, 0.0), 1.0)
        return self.start + (self.goal - self.start) * (s ** 3 * (10.0 - 15.0 * s + 6.0 * s * s))


def check_reference(reference, robot, duration: float, config: FrankaConfig,
                    step: float = 0.005, remedy: str = "lower reference.amplitude") -> None:
    """Refuse a reference that would drive a joint near its limit or too fast, anywhere in
    ``[0, duration]`` (sampled every ``step`` [s]), before the robot moves.

    Raises:
        ConfigError: naming the joint, the time and the value, and what to change.
    """
    m = 2.0 * config.position_margin
    lo, hi = robot.position_lower + m, robot.position_upper - m
    vmax = config.reference_velocity_fraction * robot.velocity_limit
    for t in np.arange(0.0, duration + 0.5 * step, step):
        q, qd, _ = reference(min(float(t), duration))
        i = _first((q < lo) | (q > hi))
        if i is not None:
            raise ConfigError(
                f"the reference takes {robot.joint_names[i]} to {q[i]:.3f} rad at t = {t:.2f} s, "
                f"outside [{lo[i]:.3f}, {hi[i]:.3f}] (its limits less 2 × position_margin): "
                f"{remedy}, or move reference.offset")
        i = _first(np.abs(qd) > vmax)
        if i is not None:
            raise ConfigError(
                f"the reference moves {robot.joint_names[i]} at {qd[i]:.3f} rad/s at t = "
                f"{t:.2f} s, above {vmax[i]:.3f} rad/s ({config.reference_velocity_fraction:g} "
                f"of its velocity limit, reference_velocity_fraction): {remedy}")


def _first(mask: np.ndarray) -> int | None:
    """The first joint where ``mask`` holds (``None``: none)."""
    idx = np.flatnonzero(mask)
    return int(idx[0]) if idx.size else None


def check_franka_scenario(scn, dry_run: bool = False) -> None:
    """Refuse the settings of a scenario that only a simulation has (by name); a dry run
    also takes the plant's (``plant.engine``, its joint effects).

    Raises:
        ConfigError: a plant (on a real robot), noise, disturbance or period setting.
    """
    allowed = FRANKA_SETTINGS + (("plant",) if dry_run else ())
    for path in scn.fixed:
        if not any(path == s or path.startswith(s + ".") for s in allowed):
            what = "the robot is the plant" if path.startswith("plant") else (
                "the robot is the plant, its sensors the noise, its cycle the period")
            raise ConfigError(f"{path} is a setting of a simulation, not of a robot: {what} "
                              f"(a Franka run reads {', '.join(allowed)})")
    if not math.isclose(scn.sim.dt, CYCLE):
        raise ConfigError(f"sim.dt={scn.sim.dt:g} s: the Franka interface runs at 1 kHz "
                          f"(dt = {CYCLE:g} s)")


_STEPPED = ("q", "v", "q_meas", "tau", "tau_applied", "tau_sent", "tau_measured", "g_robot")
_SCALARS = ("period", "compute_time", "loop_time", "success_rate", "missed")


def run_franka(scn, robot, model, config: FrankaConfig | None = None, *,
               progress: Callable[[int, int], None] | None = None,
               meta: dict | None = None):
    """Run scenario ``scn`` on ``robot`` (:class:`~ofsmc.franka.LibfrankaRobot` or
    :class:`~ofsmc.franka.SimulatedFranka`) whose model is ``model``
    (:func:`~ofsmc.franka.franka_model`; ``scn.robot`` must be its URDF).

    Returns the run's :class:`~ofsmc.sim.Result`, whatever ended it once the torque loop
    began (see the module docstring for the statuses).

    Raises:
        ConfigError: a setting that does not apply to a robot, a reference outside the
            limits.
        RobotInterfaceError: the robot is not ready (errors, a reflex), the move to the
            start failed or ended too far from it, or torque control was refused — all
            before the torque loop, with nothing logged.
    """
    from ofsmc._signals import deferred_interrupts, raise_if_interrupted
    from ofsmc.scenarios import build

    config = FrankaConfig() if config is None else config
    dry_run = robot.kind == "dry-run"
    check_franka_scenario(scn, dry_run)
    plant_robot, controller, sim = build(scn)
    if dry_run:
        robot.set_plant(scn.plant)
    nv = controller.robot.nv
    if nv != model.robot.nv:
        raise ConfigError(f"the controller has {nv} joints, the robot {model.robot.nv}")
    dt, n = CYCLE, sim.samples
    remedy = ("the excitation reference is optimized up to 0.8 of the velocity limits: "
              "allow that (--reference-velocity 0.8) or use --reference exciting"
              if scn.reference.kind == "excitation" else
              "lower reference.amplitude, or slow it down (reference.period, frequency or "
              "move_time)")
    check_reference(controller.reference, model.robot, sim.duration, config, remedy=remedy)
    state = robot.read()
    if state.errors or state.mode == "Reflex":
        raise RobotInterfaceError(f"the robot is not ready: mode {state.mode}, errors "
                                  f"{state.errors or 'none'} (recover it in Desk or with "
                                  "automatic error recovery first)")
    needs_v = controller.needs_velocity
    # the first update compiles (or loads) the kernels: never inside the 1 ms cycle
    controller.reset(state.q, None, 0.0)
    _step_controller(controller, 0.0, dt, state.q, state.dq, needs_v)
    q_d0 = controller.reference(0.0)[0]
    motion = StartMotion.plan(state.q, q_d0, config)
    log.info("moving to the start pose (%.3f rad at most) in %.2f s", float(np.max(np.abs(
        q_d0 - state.q))), motion.duration)
    raise_if_interrupted("moving the robot")
    try:
        state = robot.move(motion, motion.duration)
        off = float(np.max(np.abs(state.q - q_d0)))
        if off > config.start_tolerance:
            raise RobotInterfaceError(f"the move to the start pose ended {off:.4f} rad from "
                                      f"it (start_tolerance {config.start_tolerance:g} rad)")
    except BaseException:  # a Ctrl-C too: the robot is stopped before anything else
        robot.stop()
        raise
    controller.reset(state.q, None, 0.0)
    shaper = TorqueShaper(model.robot.effort_limit, config, dt)
    gravity = model.gravity_torque
    lower = model.robot.position_lower + config.position_margin
    upper = model.robot.position_upper - config.position_margin
    vlim = config.velocity_fraction * model.robot.velocity_limit
    logs = {name: np.empty((n, nv)) for name in _STEPPED}
    scalars = {name: np.empty(n) for name in _SCALARS}
    extra: dict[str, np.ndarray] = {}
    signals = controller.signals
    L_period, L_compute, L_loop, L_rate, L_missed = (scalars[k] for k in _SCALARS)
    status, message, k = "ok", "", 0
    try:
        robot.start_torque_control()
    except BaseException:
        robot.stop()
        raise
    wall0 = time.perf_counter()
    t_prev = wall0
    time0 = None
    g = gravity(state.q)
    every = 250
    try:
        while k < n:
            st, period = robot.read_cycle()
            t_in = time.perf_counter()
            if time0 is None:
                time0 = st.time
            if st.errors:
                raise RobotInterfaceError(f"the robot reports errors: {st.errors}")
            q, v = st.q, st.dq
            k_robot = min(round((st.time - time0) / dt), n - 1)
            if k_robot - k > config.max_missed:
                raise RobotInterfaceError(
                    f"{k_robot - k} cycles passed without a state (the loop or the network "
                    f"stalled; max_missed {config.max_missed})")
            while k < k_robot:  # samples whose state never came: stepped on this one
                _step_controller(controller, k * dt, dt, q, v, needs_v)
                _log_row(k, extra, signals, logs, q, v, shaper.last + g, shaper.last, st, g)
                L_period[k], L_compute[k], L_loop[k] = math.nan, math.nan, math.nan
                L_rate[k], L_missed[k] = st.success_rate, 1.0
                k += 1
            i = _first((q < lower) | (q > upper))
            if i is not None:
                raise _SafetyStop(f"{model.robot.joint_names[i]} at {q[i]:.4f} rad came within "
                                  f"{config.position_margin:g} rad of its limit")
            i = _first(np.abs(v) > vlim)
            if i is not None:
                raise _SafetyStop(f"{model.robot.joint_names[i]} moved at {v[i]:.3f} rad/s, "
                                  f"above {config.velocity_fraction:g} of its limit")
            tau = _step_controller(controller, k * dt, dt, q, v, needs_v)
            err = float(np.max(np.abs(q - signals["q_d"])))
            if err > config.max_error:
                raise _SafetyStop(f"the tracking error reached {err:.4f} rad (max_error "
                                  f"{config.max_error:g} rad)")
            g = gravity(q)
            sent = shaper(tau, g)
            t_out = time.perf_counter()
            robot.write_cycle(sent, finished=k == n - 1)
            L_compute[k] = t_out - t_in
            L_loop[k] = t_in - t_prev
            t_prev = t_in
            L_period[k] = period
            L_rate[k] = st.success_rate
            L_missed[k] = 0.0
            _log_row(k, extra, signals, logs, q, v, sent + g, sent, st, g)
            k += 1
            if k % every == 0:
                if progress is not None:
                    progress(k, n)
                raise_if_interrupted("the next cycles")  # a Ctrl-C a library swallowed
    except _SafetyStop as err:
        status, message = "stopped", (f"the robot was stopped at t = {k * dt:.3f} s by "
                                      f"ofsmc's check: {err}")
    except MeasurementError as err:
        status, message = "diverged", (f"the controller refused the sample at t = {k * dt:.3f} "
                                       f"s: {err}")
    except KeyboardInterrupt:
        status, message = "interrupted", f"interrupted by the user at t = {k * dt:.3f} s"
    except RobotInterfaceError as err:
        status, message = "error", f"at t = {k * dt:.3f} s: {err}"
    except robot.errors as err:
        status, message = "error", f"at t = {k * dt:.3f} s: {type(err).__name__}: {err}"
    wall = time.perf_counter() - wall0
    with deferred_interrupts("stopping the robot and keeping the log"):
        if status != "ok":
            why = robot.stop()
            if why:
                message += f" (stopping the robot: {why})"
            log.warning("%s", message)
        elif progress is not None:
            progress(n, n)
        return _result(scn, robot, model, config, plant_robot, controller, sim, motion, off,
                       shaper, logs, scalars, extra, k, wall, status, message, meta)


def _result(scn, robot, model, config, plant_robot, controller, sim, motion, off, shaper,
            logs, scalars, extra, k, wall, status, message, meta):
    from ofsmc.sim.loop import describe_run, finish_signals
    from ofsmc.sim.result import Result

    dt, nv = CYCLE, controller.robot.nv
    signals_out = {"t": np.arange(k) * dt}
    signals_out.update({name: arr[:k] for name, arr in logs.items()})
    signals_out.update({name: arr[:k] for name, arr in scalars.items()})
    signals_out.update({name: arr[:k] for name, arr in extra.items()})
    for name in ("q_d", "qd_d", "qdd_d", "tau_cmd", "tau_law"):  # stopped before the 1st
        signals_out.setdefault(name, np.empty((0, nv)))
    finish_signals(plant_robot, controller, signals_out)
    info = describe_run(plant_robot, controller)
    info.update({
        "dt": dt, "duration": sim.duration, "wall_time": wall,
        "real_time_factor": (k - 1) * dt / wall if k > 1 and wall > 0 else None,
        "path": "franka", "plant": {"engine": robot.kind, **robot.describe()},
        "scenario": scn.to_dict(), "scenario_name": scn.name,
        "franka": {"model": model.describe(), "config": config.as_dict(),
                   "start": {"duration": motion.duration,
                             "from": motion.start.tolist(), "to": motion.goal.tolist(),
                             "distance": float(np.max(np.abs(motion.goal - motion.start))),
                             "residual": off},
                   "clipped_samples": shaper.clipped,
                   "timing": cycle_statistics(signals_out)},
    })
    info.update(meta or {})
    return Result(signals=signals_out, meta=info, status=status, t_end=k * dt, message=message)


class _SafetyStop(Exception):
    """ofsmc's own check stopped the robot."""


def _step_controller(controller, t: float, dt: float, q, v, needs_v: bool) -> np.ndarray:
    return controller.update(t, dt, q, v if needs_v else None)


def _log_row(k, extra, signals, logs, q, v, applied, sent, st, g) -> None:
    if not extra:
        n = logs["q"].shape[0]
        for name, value in signals.items():
            extra["tau_law" if name == "tau" else name] = np.empty((n, np.size(value)))
    for name, arr in extra.items():
        arr[k] = signals["tau" if name == "tau_law" else name]
    logs["q"][k] = q
    logs["q_meas"][k] = q
    logs["v"][k] = v
    logs["tau"][k] = applied
    logs["tau_applied"][k] = applied
    logs["tau_sent"][k] = sent
    logs["tau_measured"][k] = st.tau_J
    logs["g_robot"][k] = g


def cycle_statistics(signals: dict) -> dict[str, Any]:
    """The loop's timing from a run's log: the time from a state's arrival to the command
    (``compute_time``) as p50 / p99 / max [µs] against the 1000 µs cycle, the states that never
    came (``missed``), the loop's own period, and the robot's command success rate."""
    compute = np.asarray(signals.get("compute_time", np.empty(0)), dtype=float)
    compute = compute[np.isfinite(compute)]
    loop = np.asarray(signals.get("loop_time", np.empty(0)), dtype=float)[1:]
    loop = loop[np.isfinite(loop)]
    rate = np.asarray(signals.get("success_rate", np.empty(0)), dtype=float)
    missed = np.asarray(signals.get("missed", np.empty(0)), dtype=float)

    def us(x: np.ndarray, p: float) -> float | None:
        return float(np.percentile(x, p) * 1e6) if x.size else None

    return {
        "budget_us": CYCLE * 1e6,
        "compute_p50_us": us(compute, 50), "compute_p99_us": us(compute, 99),
        "compute_max_us": float(compute.max() * 1e6) if compute.size else None,
        "over_budget": int(np.sum(compute > CYCLE)),
        "samples": int(missed.size), "missed_cycles": int(np.sum(missed > 0)),
        "loop_p50_us": us(loop, 50), "loop_p99_us": us(loop, 99),
        "loop_max_us": float(loop.max() * 1e6) if loop.size else None,
        "success_rate_min": float(rate.min()) if rate.size else None,
        "success_rate_mean": float(rate.mean()) if rate.size else None,
    }
