"""The controller interface: ``reset`` once, ``step(t, q_measured[, v_measured]) -> τ``."""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np
from numpy.typing import ArrayLike

from ofsmc._validation import FloatArray, as_sample, as_vector, finite_sq
from ofsmc.control.shared import TorqueLimit
from ofsmc.errors import ConfigError, MeasurementError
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
    #: plausible range of a measurement: a sample with any ``|q_i|`` above it [rad or m] (or
    #: ``|q̇_i|`` above ``max_velocity`` [rad/s or m/s]) is refused like a NaN. A finite but
    #: absurd encoder value would otherwise enter the observer and θ̂ and take many samples to
    #: wash out. Set them on the instance to change them.
    max_position: float = 1e3
    max_velocity: float = 1e4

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
        given). Must be called before the first :meth:`step`."""
        nv = self.robot.nv
        t0 = _as_time(t0)
        q0 = as_vector("q0", q0, nv, error=MeasurementError)
        v0 = None if v0 is None else as_vector("v0", v0, nv, error=MeasurementError)
        qd, qd_d, qdd_d = self.reference(t0)
        if self.observer is not None:
            ref = ReferenceSample(qd, qd_d, qdd_d)
            self.observer.reset(q0.copy(), qd_d.copy() if v0 is None else v0.copy(), ref)
        self._t_last: float | None = None
        self._t0 = t0

    def step(self, t: float, q_measured: ArrayLike, v_measured: ArrayLike | None = None
             ) -> FloatArray:
        """The torque [N·m] to hold over ``[t, t + dt)`` given the samples at ``t``.

        Every input is checked before any state changes: ``q_measured`` (and ``v_measured``
        when given) must be finite vectors of length ``nv`` (``ShapeError`` for a wrong shape,
        :class:`~ofsmc.errors.MeasurementError` for NaN/inf), and ``t`` finite, ≥ the ``t0`` of
        :meth:`reset` and later than the previous step's. A sample whose torque or new state
        comes out non-finite (e.g. a finite but absurd position) is rejected the same way, with
        the controller's state restored: one bad sample never poisons θ̂ or an observer, and
        the caller can hold the last torque or stop.
        """
        t, q_measured, v_measured = self._check_sample(t, q_measured, v_measured)
        saved = self._save()
        try:
            tau = self._step(t, q_measured, v_measured)
        except BaseException:
            self._restore(saved)
            raise
        if not (finite_sq(self.signals["tau_cmd"]) and self._state_is_finite()):
            self._restore(saved)
            raise self._rejected(t, q_measured)
        self._t_last = t
        return tau

    def _check_sample(self, t, q_measured, v_measured) -> tuple:
        """``(t, q, q̇)`` checked as :meth:`step` says (float64 vectors), or the error."""
        if not hasattr(self, "_t0"):
            raise ConfigError(
                f"{self.name}: call reset(q0) with the robot's current position before the first "
                "step() (the observers and the time check start there)"
            )
        t = _as_time(t)
        last = self._t_last
        if last is None:
            if t < self._t0:
                raise MeasurementError(f"t={t!r} is before the reset time t0={self._t0!r}")
        elif not t > last:
            raise MeasurementError(
                f"t={t!r} must be later than the previous step's t={last!r} (time went "
                f"{'back' if t < last else 'nowhere'})"
            )
        nv = self.robot.nv
        q_measured = as_sample("q_measured", q_measured, nv, self.max_position, symbol="q",
                               rule="max_position")
        if v_measured is not None:
            v_measured = as_sample("v_measured", v_measured, nv, self.max_velocity,
                                   symbol="q̇", rule="max_velocity")
        elif self.observer is None:
            raise ConfigError(f"{self.name} has no velocity observer, so step() needs v_measured")
        return t, q_measured, v_measured

    def _rejected(self, t: float, q_measured) -> MeasurementError:
        return MeasurementError(
            f"{self.name}: the sample at t={t:g} s (q_measured={q_measured}) gives a "
            "non-finite torque or state; it was rejected and the state kept"
        )

    def _save(self) -> tuple:
        # Every law here assigns new arrays to its state (never writes into them), so shallow
        # copies of the attribute dictionaries are a complete, cheap snapshot.
        obs = self.observer
        return (dict(self.__dict__), dict(self.signals),
                None if obs is None else dict(obs.__dict__))

    def _restore(self, saved: tuple) -> None:
        own, signals, obs = saved
        self.__dict__.clear()
        self.__dict__.update(own)
        self.signals.clear()
        self.signals.update(signals)
        if obs is not None and self.observer is not None:
            self.observer.__dict__.clear()
            self.observer.__dict__.update(obs)

    def _state_is_finite(self) -> bool:
        theta = getattr(self, "theta_hat", None)
        if theta is not None and not finite_sq(theta):
            return False
        return self.observer is None or self.observer.is_finite()

    def _step(self, t: float, q_measured: FloatArray, v_measured: FloatArray | None
              ) -> FloatArray:
        qd, qd_d, qdd_d = self.reference(t)
        sig = self.signals
        sig["q_d"], sig["qd_d"], sig["qdd_d"] = qd, qd_d, qdd_d
        observer = self.observer
        if observer is None:
            q_use, v_use = q_measured, v_measured
        else:
            q_hat, v_hat = observer.update_trusted(q_measured,
                                                   ReferenceSample(qd, qd_d, qdd_d))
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

    def lyapunov_spec(self):
        """``(λ, adaptation)`` of the Lyapunov function (20) this law decreases — the
        adaptation law gives V's parameter term (``adaptation.divergence``; ``None`` without
        adaptation) — or ``None`` when it defines none (the simulator then logs no V)."""
        return None

    @abstractmethod
    def _control(self, t: float, q_meas: FloatArray, q: FloatArray, v: FloatArray,
                 qd: FloatArray, qd_d: FloatArray, qdd_d: FloatArray) -> FloatArray:
        """The control law before saturation. ``q`` and ``v`` are the position and velocity the
        law uses (estimates for output feedback); ``q_meas`` is the measurement."""


def _as_time(t) -> float:
    try:
        t = float(t)
    except (TypeError, ValueError):
        raise MeasurementError(f"t={t!r}: expected a time in [s] (a finite number)") from None
    if not np.isfinite(t):
        raise MeasurementError(f"t={t!r}: expected a finite time in [s]")
    return t
