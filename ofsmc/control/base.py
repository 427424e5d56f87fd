"""The controller interface: ``reset`` once, then ``update(t, period, q[, v]) -> τ`` (the shape
of a 1 kHz loop's callback, no allocation) or ``step(t, q_measured[, v_measured]) -> τ``."""

from __future__ import annotations

import math
from abc import ABC, abstractmethod

import numpy as np
from numpy.typing import ArrayLike

from ofsmc._validation import FloatArray, as_sample, as_vector, finite_sq
from ofsmc.control.shared import TorqueLimit
from ofsmc.errors import ConfigError, MeasurementError, NoCompiledForm
from ofsmc.observers.base import Observer, ReferenceSample
from ofsmc.reference import Reference

__all__ = ["Controller"]


class Controller(ABC):
    """A discrete-time joint-torque controller running at period ``dt``.

    Subclasses implement ``_control`` (the law) and may extend
    :meth:`~ofsmc.control.Controller.reset`. The base class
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
    #: how :meth:`~ofsmc.control.Controller.step` and :meth:`~ofsmc.control.Controller.update` run
    #: (set on the instance before :meth:`~ofsmc.control.Controller.reset`):
    #:
    #: - ``"compiled"`` (default): the one compiled control sample
    #:   (:mod:`ofsmc.control.sample`) when the controller and its velocity source hand over a
    #:   compiled form, else ``"kernels"``;
    #: - ``"kernels"``: the observer in Python and the law's compiled function called from
    #:   Python;
    #: - ``"pinocchio"``: the law on Pinocchio's calls (the regressor, ``rnea``): the
    #:   independent reference (``SimConfig.path="pinocchio"`` runs it).
    #:
    #: The compiled step keeps θ̂ and the observer's state in its own buffers;
    #: ``theta_hat``, :attr:`signals` and :attr:`observer` read them.
    STEP_MODES = ("compiled", "kernels", "pinocchio")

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
        self.signals = {}
        #: ``(max_position, max_velocity, max_period_error)``, read by the compiled sample
        self.limits = np.array([1e3, 1e4, 0.5])

    # ------------------------------------------------------------------ the sample's limits
    @property
    def max_position(self) -> float:
        """Plausible range of a measurement: a sample with any ``|q_i|`` above it [rad or m]
        is refused like a NaN (a finite but absurd encoder value would otherwise enter the
        observer and θ̂ and take many samples to wash out). Default 1e3."""
        return float(self.limits[0])

    @max_position.setter
    def max_position(self, value: float) -> None:
        self.limits[0] = _positive("max_position", value)

    @property
    def max_velocity(self) -> float:
        """The same for ``|q̇_i|`` [rad/s or m/s] when q̇ is measured. Default 1e4."""
        return float(self.limits[1])

    @max_velocity.setter
    def max_velocity(self, value: float) -> None:
        self.limits[1] = _positive("max_velocity", value)

    @property
    def max_period_error(self) -> float:
        """:meth:`~ofsmc.control.Controller.update` refuses a ``period`` off ``dt`` by more than
        this fraction of dt
        (default 0.5: a missed cycle, period = 2 dt, is refused; jitter passes). The law runs
        at its own ``dt`` — its observer and adaptation are discretized there."""
        return float(self.limits[2])

    @max_period_error.setter
    def max_period_error(self, value: float) -> None:
        self.limits[2] = _positive("max_period_error", value)

    # ------------------------------------------------------------------ the compiled form
    def compiled_form(self):
        """The law's compiled form (:class:`~ofsmc.control.law.LawForm`).

        Raises:
            NoCompiledForm: this controller steps in Python only (its runs take the
                Pinocchio path); the reason says why.
        """
        raise NoCompiledForm(f"{self.name} has no compiled form: it steps in Python on the "
                             "Pinocchio path")

    def _theta_start(self) -> FloatArray:
        """θ̂ at :meth:`~ofsmc.control.Controller.reset` for the compiled sample (none by
        default)."""
        return np.zeros(0)

    def _compiled(self):
        """The controller's :class:`~ofsmc.control.sample.CompiledSample` (built once), or
        ``None`` when a part has no compiled form."""
        cs = self.__dict__.get("_cs_built")
        if cs is None:
            from ofsmc.control.sample import CompiledSample

            try:
                cs = CompiledSample(self)
            except NoCompiledForm:
                cs = False
            self.__dict__["_cs_built"] = cs
        return cs or None

    @property
    def step_mode(self) -> str:
        return self.__dict__.get("_step_mode", "compiled")

    @step_mode.setter
    def step_mode(self, value: str) -> None:
        """Checked at once; a change after :meth:`~ofsmc.control.Controller.reset` ends the run in
        progress (its state
        lives in the old mode's buffers): the next :meth:`~ofsmc.control.Controller.step` asks for
        ``reset`` again."""
        if value not in self.STEP_MODES:
            raise ConfigError(f"step_mode={value!r} is unknown; expected one of "
                              f"{', '.join(self.STEP_MODES)}")
        if value != self.step_mode and "_t0" in self.__dict__:
            self._leave_compiled()
            del self.__dict__["_t0"]
        self.__dict__["_step_mode"] = value

    def _leave_compiled(self) -> None:
        """Drop the compiled run's buffers (subclasses keep what they need first)."""
        self.__dict__.pop("_rt", None)

    @property
    def observer(self):
        """The velocity source (after compiled steps, brought up to date when read)."""
        obs = self.__dict__["_observer"]
        rt = self.__dict__.get("_rt")
        if rt is not None and obs is not None:
            rt.sync_observer()
        return obs

    @observer.setter
    def observer(self, value) -> None:
        self.__dict__["_observer"] = value

    @property
    def signals(self):
        """The last step's signals (name → array): ``q_d, qd_d, qdd_d`` (the reference),
        ``q_hat, v_hat`` (with an observer), ``S, theta_hat`` (the sliding laws),
        ``tau_cmd`` (before saturation), ``tau``. After compiled steps, views of the last
        step's buffer (:meth:`~ofsmc.control.Controller.update` reuses two buffers: copy what you
        keep)."""
        rt = self.__dict__.get("_rt")
        return self.__dict__["_signals"] if rt is None else rt.signals(self._current_out)

    @signals.setter
    def signals(self, value) -> None:
        self.__dict__["_signals"] = value

    def _current_out(self) -> np.ndarray:
        return self._outs[self._cur]

    @property
    def needs_velocity(self) -> bool:
        """True when :meth:`~ofsmc.control.Controller.step` needs ``v_measured`` (no observer)."""
        return self.observer is None

    def reset(self, q0: FloatArray, v0: FloatArray | None = None, t0: float = 0.0) -> None:
        """Start at time ``t0`` [s] from the plant's state (observers start at ``q0`` and the
        reference velocity, i.e. ê(0) = e(0) with zero velocity error, unless ``v0`` is
        given). Must be called before the first :meth:`~ofsmc.control.Controller.step`."""
        nv = self.robot.nv
        t0 = _as_time(t0)
        q0 = as_vector("q0", q0, nv, error=MeasurementError)
        v0 = None if v0 is None else as_vector("v0", v0, nv, error=MeasurementError)
        self.__dict__.pop("_rt", None)
        qd, qd_d, qdd_d = self.reference(t0)
        ref = ReferenceSample(qd, qd_d, qdd_d)
        v_obs0 = qd_d.copy() if v0 is None else v0.copy()
        if self.observer is not None:
            self.observer.reset(q0.copy(), v_obs0.copy(), ref)
        self._t_last: float | None = None
        self._t0 = t0
        rt = self._compiled() if self.step_mode == "compiled" else None
        if rt is not None:
            rt.reset(q0.copy(), v_obs0, ref, t0, self._theta_start())
            # two output buffers, used in turn by update(): a refused sample leaves the last
            # torque intact; views made once, so a call allocates nothing
            self._outs = [np.zeros(rt.out_size), np.zeros(rt.out_size), np.zeros(rt.out_size)]
            self._taus = [o[:nv] for o in self._outs[:2]]
            self._cur = 0  # the buffer of the last sample: 0, 1 (update's, in turn), 2 (step's)
            self._none = np.zeros(0)
            from ofsmc.control.sample import step_kernel

            self._kernel = step_kernel
            self.__dict__["_rt"] = rt

    def update(self, t: float, period: float, q_measured: ArrayLike,
               v_measured: ArrayLike | None = None) -> FloatArray:
        """The torque [N·m] to hold over the coming period, in the shape of a 1 kHz loop's
        callback (ros2_control's ``update(time, period)``): ``t`` the sample's time [s],
        ``period`` the time since the last call [s] (checked against ``dt`` within
        :attr:`max_period_error`; the law runs at its own ``dt``), ``q_measured`` (and
        ``v_measured`` without an observer).

        On the compiled step with a compiled reference (:class:`~ofsmc.reference.Sinusoid`,
        :class:`~ofsmc.reference.FilteredSquareWave`; another reference is called from Python
        each sample) it allocates nothing: the result is a view of one of two buffers used in
        turn, valid until the call after next (copy it to keep it). ``period`` must be a real
        number. Every check of :meth:`~ofsmc.control.Controller.step` applies; a refused sample
        raises
        :class:`~ofsmc.errors.MeasurementError` with the state and the last torque intact.
        """
        rt = self.__dict__.get("_rt")
        if rt is None:
            self._check_period(period)
            return self.step(t, q_measured, v_measured)
        q = _as_sample_fast(q_measured, rt.n)
        v = self._none if v_measured is None else _as_sample_fast(v_measured, rt.n, "v")
        if type(t) is not float:
            t = _float_or_nan(t)
        p = period if type(period) is float else _number_or_nan(period)
        if not p == p:  # NaN is the kernel's "unchecked": a period that is no number fails
            p = math.inf
        nxt = _NEXT[self._cur]
        out = self._outs[nxt]
        if rt.ref_code == 0:
            self._reference_into(rt, t, out)
        code = self._kernel(t, p, q, v, self.limits, rt.F, rt.I, rt.X, rt.XI, rt.W, out)
        if code:
            self._refuse(rt, code, t, period, q_measured, v_measured)
        self._cur = nxt
        return self._taus[nxt]

    def _reference_into(self, rt, t: float, out: np.ndarray) -> None:
        """A reference without a compiled form, from Python, into the sample's buffer."""
        n = rt.n
        values = self.reference(t) if math.isfinite(t) else (np.zeros(n),) * 3
        for slot, x in zip(("q_d", "qd_d", "qdd_d"), values, strict=True):
            rt.signal(out, slot)[:] = x

    def _refuse(self, rt, code: int, t, period, q_measured, v_measured):
        """Raise what the compiled sample refused, with the messages of the Python checks."""
        from ofsmc.control.sample import BAD_PERIOD

        self._t_last = rt.t_last if rt.stepped else None
        if code == BAD_PERIOD:
            self._check_period(period)
        t, q, _ = self._check_sample(t, q_measured, v_measured)
        raise self._rejected(t, q)

    def _check_period(self, period) -> None:
        p = _number_or_nan(period)
        if not (math.isfinite(p) and abs(p - self.dt) <= self.max_period_error * self.dt):
            raise MeasurementError(
                f"{self.name}: period={period!r} s is off the control period dt={self.dt:g} s "
                f"by more than max_period_error={self.max_period_error:g} × dt (the law, its "
                "observer and its adaptation are discretized at dt); the sample was refused "
                "and the state kept")

    def step(self, t: float, q_measured: ArrayLike, v_measured: ArrayLike | None = None
             ) -> FloatArray:
        """The torque [N·m] to hold over ``[t, t + dt)`` given the samples at ``t``.

        Every input is checked before any state changes: ``q_measured`` (and ``v_measured``
        when given) must be finite vectors of length ``nv`` (``ShapeError`` for a wrong shape,
        :class:`~ofsmc.errors.MeasurementError` for NaN/inf), and ``t`` finite, ≥ the ``t0`` of
        :meth:`~ofsmc.control.Controller.reset` and later than the previous step's. A sample whose
        torque or new state
        comes out non-finite (e.g. a finite but absurd position) is rejected the same way, with
        the controller's state restored: one bad sample never poisons θ̂ or an observer, and
        the caller can hold the last torque or stop.
        """
        rt = self.__dict__.get("_rt")
        if rt is not None:  # the compiled sample, into a new buffer (the signals stay)
            n = rt.n
            q = _as_sample_fast(q_measured, n)
            v = self._none if v_measured is None else _as_sample_fast(v_measured, n, "v")
            tf = t if type(t) is float else _float_or_nan(t)
            out = np.empty(rt.out_size)
            if rt.ref_code == 0:
                self._reference_into(rt, tf, out)
            code = self._kernel(tf, math.nan, q, v, self.limits, rt.F, rt.I, rt.X, rt.XI, rt.W,
                                out)
            if code:
                self._refuse(rt, code, t, math.nan, q_measured, v_measured)
            self._outs[2] = out  # the signals' buffer; update() writes only into 0 and 1
            self._cur = 2
            return out[:n]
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
        """``(t, q, q̇)`` checked as :meth:`~ofsmc.control.Controller.step` says (float64 vectors),
        or the error."""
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
        self._applied(tau)
        if observer is not None:
            if observer.needs_torque:
                observer.input(tau)
            if observer.log_state:
                sig.update(observer.state())
        sig["tau_cmd"] = tau_cmd
        sig["tau"] = tau
        return tau

    def _applied(self, tau: FloatArray) -> None:  # noqa: B027 - most laws keep no torque
        """The Python paths' hook after the limit: ``tau`` is what the plant gets."""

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


_F64 = np.dtype(np.float64)
#: update()'s next buffer after the last sample's (step's buffer, 2, is never reused)
_NEXT = (1, 0, 0)


def _as_sample_fast(x, n: int, name: str = "q"):
    """``x`` itself when it is what the compiled sample takes (a C-contiguous float64 vector of
    ``n``: a few attribute reads), else converted or refused as :func:`as_vector` does (another
    type would make the compiled call compile a new specialization)."""
    if type(x) is np.ndarray and x.dtype is _F64 and x.shape == (n,) and x.flags.c_contiguous:
        return x
    return as_vector(f"{name}_measured", x, n, error=MeasurementError)


def _number_or_nan(x) -> float:
    """A real number as a float (NaN for anything else: text, None, complex)."""
    if isinstance(x, str | bytes) or x is None:
        return math.nan
    return _float_or_nan(x)


def _float_or_nan(x) -> float:
    try:
        return float(x)
    except (TypeError, ValueError):
        return math.nan


def _positive(name: str, value) -> float:
    x = _float_or_nan(value)
    if not x > 0:
        raise ConfigError(f"{name}={value!r} must be a number > 0")
    return x


def _as_time(t) -> float:
    try:
        t = float(t)
    except (TypeError, ValueError):
        raise MeasurementError(f"t={t!r}: expected a time in [s] (a finite number)") from None
    if not np.isfinite(t):
        raise MeasurementError(f"t={t!r}: expected a finite time in [s]")
    return t
