"""The controller interface: ``reset`` once, ``step(t, q_measured[, v_measured]) -> τ``."""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np

from ofsmc._validation import FloatArray
from ofsmc.control.shared import TorqueLimit
from ofsmc.observers.base import Observer, ReferenceSample
from ofsmc.reference import Reference

__all__ = ["Controller"]


class Controller(ABC):
    """A discrete-time joint-torque controller running at period ``dt``.

    Subclasses implement :meth:`_control` (the law) and may extend :meth:`reset`. The base class
    evaluates the reference, runs the velocity observer when there is one, saturates the torque
    and keeps the internal signals in :attr:`signals` (arrays of the last step, for logging).

    Attributes:
        robot: the controller's model (its structure and parameterization; the plant may differ).
        reference: the desired trajectory.
        dt: control period [s].
        observer: velocity source, or ``None`` when the velocity is measured.
        output_feedback: whether the observer's position estimate replaces the measurement in
            the errors (eq. 8, 21–22); such a controller needs only ``q_measured``.
        limit: the torque saturation.
    """

    name: str = "controller"

    def __init__(self, robot, reference: Reference, dt: float, *, observer: Observer | None,
                 output_feedback: bool, tau_max) -> None:
        from ofsmc._validation import require_positive
        from ofsmc.errors import ShapeError

        require_positive("dt", dt)
        if reference.nv != robot.nv:
            raise ShapeError(
                f"reference has {reference.nv} joints but the robot {robot.name} has {robot.nv}"
            )
        if observer is not None and observer.nv != robot.nv:
            raise ShapeError(f"observer has {observer.nv} joints but the robot has {robot.nv}")
        self.robot = robot
        self.reference = reference
        self.dt = float(dt)
        self.observer = observer
        self.output_feedback = bool(output_feedback) and observer is not None
        self.limit = TorqueLimit(robot.effort_limit if tau_max is None else tau_max, robot.nv)
        self.signals: dict[str, FloatArray] = {}

    @property
    def needs_velocity(self) -> bool:
        """True when :meth:`step` needs ``v_measured`` (no observer)."""
        return self.observer is None

    def reset(self, q0: FloatArray, v0: FloatArray | None = None, t0: float = 0.0) -> None:
        """Start at time ``t0`` [s] from the plant's state (observers start at ``q0`` and the
        reference velocity, i.e. ê(0) = e(0) with zero velocity error, unless ``v0`` is
        given)."""
        qd, qd_d, qdd_d = self.reference(t0)
        if self.observer is not None:
            ref = ReferenceSample(qd, qd_d, qdd_d)
            self.observer.reset(np.asarray(q0, dtype=float),
                                qd_d.copy() if v0 is None else np.asarray(v0, dtype=float), ref)

    def step(self, t: float, q_measured: FloatArray, v_measured: FloatArray | None = None
             ) -> FloatArray:
        """The torque [N·m] to hold over ``[t, t + dt)`` given the samples at ``t``."""
        qd, qd_d, qdd_d = self.reference(t)
        sig = self.signals
        sig["q_d"], sig["qd_d"], sig["qdd_d"] = qd, qd_d, qdd_d
        observer = self.observer
        if observer is None:
            if v_measured is None:
                from ofsmc.errors import ConfigError

                raise ConfigError(
                    f"{self.name} has no velocity observer, so step() needs v_measured"
                )
            q_use, v_use = q_measured, v_measured
        else:
            q_hat, v_hat = observer.update(q_measured, ReferenceSample(qd, qd_d, qdd_d))
            q_use = q_hat if self.output_feedback else q_measured
            v_use = v_hat
            sig["q_hat"] = q_hat
            sig["v_hat"] = v_hat
        tau_cmd = self._control(t, q_measured, q_use, v_use, qd, qd_d, qdd_d)
        tau = self.limit.apply(tau_cmd)
        if observer is not None:
            if observer.needs_torque:
                observer.input(tau)
            if observer.log_state:
                sig.update(observer.state())
        sig["tau_cmd"] = tau_cmd
        sig["tau"] = tau
        return tau

    @abstractmethod
    def _control(self, t: float, q_meas: FloatArray, q: FloatArray, v: FloatArray,
                 qd: FloatArray, qd_d: FloatArray, qdd_d: FloatArray) -> FloatArray:
        """The control law before saturation. ``q`` and ``v`` are the position and velocity the
        law uses (estimates for output feedback); ``q_meas`` is the measurement."""
