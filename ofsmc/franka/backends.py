"""The two robots the Franka loop drives: a real one through libfranka (``pylibfranka``), and
ofsmc's own simulator of it for a dry run. Both answer the same few calls — a state, a joint
position motion, then the torque cycle ``read_cycle`` / ``write_cycle`` — so the loop of
:mod:`ofsmc.franka.loop` is one piece of code for both."""

from __future__ import annotations

import ipaddress
import math
import socket
from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from ofsmc.errors import ConfigError, RobotInterfaceError

__all__ = ["REALTIME", "FrankaState", "LibfrankaRobot", "SimulatedFranka", "is_loopback",
           "pylibfranka_module"]

REALTIME = ("auto", "enforce", "ignore")


class FrankaState(NamedTuple):
    """One state of the robot (libfranka's ``RobotState``, the fields ofsmc reads).

    Attributes:
        time: the robot's clock [s]. q, dq: measured joint positions [rad] and velocities
            [rad/s] (the robot's own filtered derivative), ``(7,)``.
        tau_J: the measured link-side joint torques [N·m]. tau_J_d: the last commanded
            torques the robot received, without its gravity compensation [N·m].
        success_rate: ``control_command_success_rate``, the fraction of the last 100
            commands that arrived in time.
        mode: the robot mode (``"Idle"``, ``"Move"``, ``"Reflex"``, ...). errors: the robot's
            current errors as text (empty: none).
        m_total, F_x_Ctotal, I_total: the end-effector load. gravity: ``O_ddP_O`` [m/s²].
    """

    time: float
    q: np.ndarray
    dq: np.ndarray
    tau_J: np.ndarray
    tau_J_d: np.ndarray
    success_rate: float
    mode: str
    errors: str
    m_total: float
    F_x_Ctotal: tuple
    I_total: tuple
    gravity: tuple


def is_loopback(host: str) -> bool:
    """Whether ``host`` is this machine (a simulator, not a robot on the network)."""
    try:
        return ipaddress.ip_address(socket.gethostbyname(host)).is_loopback
    except (OSError, ValueError):
        return False


def pylibfranka_module():
    """``pylibfranka``, or an error saying how to install it."""
    try:
        import pylibfranka
    except ImportError as err:
        raise RobotInterfaceError(
            "ofsmc franka needs Franka's Python bindings: pip install 'ofsmc[franka]' "
            f"(pylibfranka ≥ 0.21; {err})") from err
    return pylibfranka


def _errors_text(errors) -> str:
    text = str(errors).strip()
    return "" if text in ("", "[]", "{}") or not bool(errors) else text


class LibfrankaRobot:
    """A Franka arm (or a protocol-level simulator such as franky-sim) through libfranka.

    Args:
        host: the robot's IP address.
        realtime: ``"enforce"`` (libfranka's default: the loop must run with a real-time
            scheduler, else libfranka refuses to start it), ``"ignore"``, or ``"auto"``
            (ignore for a loopback address — a simulator on this machine — else enforce).
    """

    kind = "libfranka"

    def __init__(self, host: str, realtime: str = "auto") -> None:
        if realtime not in REALTIME:
            raise ConfigError(f"realtime={realtime!r} must be one of {', '.join(REALTIME)}")
        pf = pylibfranka_module()
        self.host = host
        self.realtime = ("ignore" if is_loopback(host) else "enforce") if realtime == "auto" \
            else realtime
        self._pf = pf
        cfg = pf.RealtimeConfig.kIgnore if self.realtime == "ignore" else \
            pf.RealtimeConfig.kEnforce
        try:
            self._robot = pf.Robot(host, cfg)
        except pf.RealtimeException as err:
            raise RobotInterfaceError(
                f"libfranka refused to connect to {host} with realtime={self.realtime}: {err} "
                "(run on a real-time kernel with SCHED_FIFO allowed; --realtime ignore runs "
                "without one, for a simulator or a dry run only)") from err
        except Exception as err:
            raise RobotInterfaceError(f"libfranka cannot connect to {host}: "
                                      f"{type(err).__name__}: {err}") from err
        self._control = None
        #: the exceptions that end a running loop with status ``error``
        self.errors = (pf.ControlException, pf.NetworkException, pf.CommandException,
                       pf.RealtimeException, pf.InvalidOperationException, pf.FrankaException)

    def describe(self) -> dict:
        return {"kind": self.kind, "host": self.host, "realtime": self.realtime,
                "pylibfranka": getattr(self._pf, "__version__", "?")}

    @staticmethod
    def _state(s) -> FrankaState:
        return FrankaState(
            time=s.time.to_sec(), q=np.array(s.q), dq=np.array(s.dq), tau_J=np.array(s.tau_J),
            tau_J_d=np.array(s.tau_J_d), success_rate=float(s.control_command_success_rate),
            mode=str(s.robot_mode).rpartition(".")[2].lstrip("k"),
            errors=_errors_text(s.current_errors), m_total=float(s.m_total),
            F_x_Ctotal=tuple(s.F_x_Ctotal), I_total=tuple(s.I_total),
            gravity=tuple(s.O_ddP_O))

    def read(self) -> FrankaState:
        try:
            return self._state(self._robot.read_once())
        except Exception as err:
            raise RobotInterfaceError(f"cannot read the state of the robot at {self.host}: "
                                      f"{type(err).__name__}: {err}") from err

    def move(self, path: Callable[[float], np.ndarray], duration: float) -> FrankaState:
        """Follow ``path(t)`` [rad] for ``duration`` [s] in joint position control (the robot's
        joint impedance controller), ending with ``motion_finished``; the state after it."""
        pf = self._pf
        try:
            ctl = self._robot.start_joint_position_control(pf.ControllerMode.JointImpedance)
            t = 0.0
            while True:
                _, period = ctl.readOnce()
                t += period.to_sec()
                cmd = pf.JointPositions(list(path(min(t, duration))))
                cmd.motion_finished = t >= duration
                ctl.writeOnce(cmd)
                if cmd.motion_finished:
                    break
        except self.errors as err:
            self.stop()
            raise RobotInterfaceError(f"the move to the start pose failed: "
                                      f"{type(err).__name__}: {err}") from err
        except BaseException:  # Ctrl-C: the motion is stopped, not left running
            self.stop()
            raise
        return self.read()

    def start_torque_control(self) -> None:
        try:
            self._control = self._robot.start_torque_control()
        except Exception as err:
            hint = (" (no real-time kernel here? --realtime ignore runs without one, for a "
                    "simulator only)" if isinstance(err, self._pf.RealtimeException) else "")
            raise RobotInterfaceError(f"the robot at {self.host} refused torque control: "
                                      f"{type(err).__name__}: {err}{hint}") from err

    def read_cycle(self) -> tuple[FrankaState, float]:
        """The next state and the robot time since the previous one [s] (0 the first)."""
        s, period = self._control.readOnce()
        return self._state(s), period.to_sec()

    def write_cycle(self, tau: np.ndarray, finished: bool = False) -> None:
        cmd = self._pf.Torques(tau.tolist())
        if finished:
            cmd.motion_finished = True
        self._control.writeOnce(cmd)

    def stop(self) -> str:
        """Stop every motion (the robot holds its pose, brakes if it must); what went wrong
        doing so, or an empty string."""
        self._control = None
        try:
            self._robot.stop()
        except Exception as err:  # a lost connection: the robot stops itself
            return f"{type(err).__name__}: {err}"
        return ""

    def close(self) -> None:
        self._control = None
        self._robot = None


class SimulatedFranka:
    """ofsmc's own simulator of the robot, for a dry run: the robot's model (``model.robot``,
    the served URDF with its load) integrated by :class:`~ofsmc.sim.Plant` (RK4) one
    millisecond per cycle, adding the robot's gravity compensation to every command as the
    robot does (and clipping the command to the joints' effort limits first, as franky-sim
    and the robot's torque range do). A motion in joint position control follows its path
    exactly.

    Args:
        model: :class:`~ofsmc.franka.model.FrankaModel`.
        q0: the starting position [rad] (default: the middle of the joint range).
        plant: the engine and the joint effects it adds (:class:`~ofsmc.sim.PlantConfig`;
            default: Pinocchio, the rigid bodies of the URDF — what libfranka's model of the
            arm is). :meth:`set_plant` changes it.
    """

    kind = "dry-run"
    errors: tuple = ()

    def __init__(self, model, q0=None, dt: float = 1e-3, plant=None) -> None:
        self.model = model
        robot = model.robot
        self.dt = float(dt)
        self.set_plant(plant)
        self._q = (robot.posture() if q0 is None else np.asarray(q0, dtype=float)).copy()
        self._v = np.zeros(robot.nv)
        self._tau = np.zeros(robot.nv)
        self._lim = np.asarray(robot.effort_limit, dtype=float)
        self._time = 0.0
        self._first = True

    def set_plant(self, plant) -> None:
        """Integrate with ``plant`` (``None``, an engine name or a
        :class:`~ofsmc.sim.PlantConfig`) from now on."""
        from ofsmc.sim.loop import Plant
        from ofsmc.sim.mujoco_plant import MujocoPlant, as_plant_config

        cfg = as_plant_config(plant)
        self._plant = (MujocoPlant(self.model.robot, cfg, self.dt, 1, "rk4")
                       if cfg.engine == "mujoco" else Plant(self.model.robot))

    def describe(self) -> dict:
        return {"kind": self.kind, "plant": self._plant.describe()}

    def _state(self) -> FrankaState:
        load = self.model.load
        return FrankaState(time=self._time, q=self._q.copy(), dq=self._v.copy(),
                           tau_J=self._tau.copy(), tau_J_d=self._tau.copy(), success_rate=1.0,
                           mode="Move" if not self._first else "Idle", errors="",
                           m_total=load.mass, F_x_Ctotal=load.com, I_total=load.inertia,
                           gravity=self.model.gravity)

    def read(self) -> FrankaState:
        return self._state()

    def move(self, path: Callable[[float], np.ndarray], duration: float) -> FrankaState:
        steps = max(1, math.ceil(duration / self.dt - 1e-9))
        for k in range(1, steps + 1):
            self._q = np.asarray(path(min(k * self.dt, duration)), dtype=float).copy()
            self._time += self.dt
        self._v = np.zeros_like(self._q)
        return self._state()

    def start_torque_control(self) -> None:
        self._first = True

    def read_cycle(self) -> tuple[FrankaState, float]:
        period = 0.0 if self._first else self.dt
        self._first = False
        return self._state(), period

    def write_cycle(self, tau: np.ndarray, finished: bool = False) -> None:
        self._tau = np.clip(tau, -self._lim, self._lim)
        applied = self._tau + self.model.gravity_torque(self._q)
        self._q, self._v = self._plant.advance(self._q, self._v, applied, self.dt, 1)
        self._time += self.dt

    def stop(self) -> str:
        return ""

    def close(self) -> None:
        pass
