r"""The sliding-mode family of the paper, one class (its arithmetic in
:mod:`ofsmc.control.kernels`, the same as :func:`~ofsmc.control.shared.sliding_variables`):

- SMC (3): fixed θ̂, ``τ = Y θ̂ + known − 𝒦 S − K sat(S/φ)``;
- ASMC (15)–(17): the same with :math:`\dot{\hat\theta} = \mathrm{Proj}(\hat\theta, -\Gamma Y^T S)`;
- OFBSMC (8) and AOFBSMC (21)–(22): the same laws with the linear observer's ê1, ê2 in place of
  e1, e2 (in S, q̇_r and q̈_r) and the regressor at the measured q and q̇ = ê2 + q̇_d.

Any observer can supply the velocity of the state-feedback forms (backward difference, Levant,
the linear observer itself).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ofsmc._validation import (
    FloatArray,
    as_numbers,
    as_vector,
    broadcast_vector,
    require_positive,
)
from ofsmc.control import kernels
from ofsmc.control.base import Controller
from ofsmc.control.shared import GradientAdaptation, LogDetAdaptation, SmoothProjection
from ofsmc.errors import ConfigError, MeasurementError
from ofsmc.observers.base import Observer
from ofsmc.reference import Reference

__all__ = ["ADAPTATION_LAWS", "AdaptationConfig", "SMCGains", "SlidingModeController",
           "log_det_blocks"]

ADAPTATION_LAWS = ("gradient", "log-det")


def log_det_blocks(parameterization, p: int) -> np.ndarray:
    """The log-det law's blocks of θ: ``(start, 10)`` per body for ``full`` and ``payload``,
    ``(i, 1)`` per mass scale for ``masses``, then ``(j, 1)`` per joint term.

    Raises:
        ConfigError: another parameterization (``base`` mixes bodies: no cone per block).
    """
    par = parameterization
    kind = getattr(par, "kind", None)
    if kind not in ("full", "payload", "masses"):
        raise ConfigError(f"adaptation law 'log-det' needs params full, payload or masses (a "
                          f"body's parameters, or its mass scale); {kind!r} mixes bodies")
    size = 10 if kind in ("full", "payload") else 1
    blocks = [(s0, size) for s0 in range(0, par.inertial_size, size)]
    blocks += [(j, 1) for j in range(par.inertial_size, p)]
    return np.array(blocks, dtype=np.int64).reshape(-1, 2)


@dataclass(frozen=True)
class SMCGains:
    """Gains of the sliding-mode laws (paper §4: λ = 5, 𝒦 = 125, K = 15, φ = 0.7).

    Each is a scalar (same for every joint) or one value per joint; all must be > 0.

    Attributes:
        lam: sliding-surface slope λ [1/s].
        k_feedback: feedback gain 𝒦 [N·m·s/rad].
        k_switch: switching gain K [N·m].
        phi: boundary-layer width φ [rad/s].
    """

    lam: float | tuple[float, ...] = 5.0
    k_feedback: float | tuple[float, ...] = 125.0
    k_switch: float | tuple[float, ...] = 15.0
    phi: float | tuple[float, ...] = 0.7

    def __post_init__(self) -> None:
        for name in ("lam", "k_feedback", "k_switch", "phi"):
            require_positive(name, getattr(self, name))

    def vectors(self, nv: int) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """``(λ, 𝒦, K, φ)`` as vectors of length ``nv`` (shape errors name the field)."""
        return tuple(  # type: ignore[return-value]
            broadcast_vector(name, getattr(self, name), nv)
            for name in ("lam", "k_feedback", "k_switch", "phi")
        )

    def scaled(self, factor: FloatArray | float) -> SMCGains:
        """𝒦 and K multiplied by ``factor`` (per joint), λ and φ kept."""
        f = np.asarray(factor, dtype=float)
        k = np.asarray(self.k_feedback, dtype=float) * f
        s = np.asarray(self.k_switch, dtype=float) * f
        return SMCGains(self.lam, tuple(np.atleast_1d(k)), tuple(np.atleast_1d(s)), self.phi)


@dataclass(frozen=True)
class AdaptationConfig:
    """Adaptation law (16) with the smooth projection (17).

    Attributes:
        gamma: Γ, scalar or per parameter, > 0.
        lower, upper: projection box ``a < b`` (scalar or per parameter); ignored without
            projection.
        delta: projection margin δ > 0.
        projection: apply (17); ``False`` gives the plain gradient law.
        law: ``"gradient"`` ((16) with the box projection (17)) or ``"log-det"`` (the
            physically consistent law, :class:`~ofsmc.control.shared.LogDetAdaptation`: every
            body's pseudo-inertia stays positive definite, every mass scale, friction and
            armature positive; no box) — for ``params="full"``, ``"payload"`` and
            ``"masses"``.
        log_det_gain: the log-det law's rate relative to the gradient law's on each body's
            mass at θ̂(0) (:class:`~ofsmc.control.shared.LogDetAdaptation`).
    """

    gamma: float | tuple[float, ...] = 10.0
    lower: float | tuple[float, ...] = -10.0
    upper: float | tuple[float, ...] = 10.0
    delta: float | tuple[float, ...] = 0.5
    projection: bool = True
    law: str = "gradient"
    log_det_gain: float = 3.0

    def __post_init__(self) -> None:
        if self.law not in ADAPTATION_LAWS:
            raise ConfigError(f"adaptation law {self.law!r} is unknown; expected one of "
                              f"{', '.join(ADAPTATION_LAWS)}")
        require_positive("gamma", self.gamma)
        require_positive("delta", self.delta)
        require_positive("log_det_gain", self.log_det_gain)
        lo, hi = as_numbers("lower", self.lower), as_numbers("upper", self.upper)
        if lo.ndim > 1 or hi.ndim > 1 or (lo.size > 1 and hi.size > 1 and lo.size != hi.size):
            raise ConfigError(f"projection bounds lower={self.lower} and upper={self.upper}: "
                              "give a scalar or one value per parameter for each (of one size)")
        if self.projection and not np.all(lo < hi):
            raise ConfigError(
                f"projection bounds lower={self.lower} and upper={self.upper} must satisfy a < b"
            )

    def build(self, p: int, parameterization=None) -> GradientAdaptation:
        gamma = broadcast_vector("gamma", self.gamma, p)
        if self.law == "log-det":
            return LogDetAdaptation(gamma, log_det_blocks(parameterization, p), self.log_det_gain)
        proj = None
        if self.projection:
            proj = SmoothProjection(
                broadcast_vector("lower", self.lower, p),
                broadcast_vector("upper", self.upper, p),
                broadcast_vector("delta", self.delta, p),
            )
        return GradientAdaptation(gamma, proj)


class SlidingModeController(Controller):
    """SMC (3), ASMC (15)–(17), OFBSMC (8) and AOFBSMC (21)–(22).

    Args:
        robot: the controller's model; its parameterization defines θ̂.
        reference: desired trajectory.
        dt: control period [s].
        gains: :class:`SMCGains`.
        theta_hat: initial (or, without adaptation, fixed) estimate, shape ``(p,)``; default the
            robot's own θ.
        adaptation: :class:`AdaptationConfig`, or ``None`` for the non-adaptive SMC.
        observer: velocity source; ``None`` means measured velocity.
        output_feedback: use the observer's position estimate in the errors too.
        tau_max: torque limit per joint [N·m]; default the robot's effort limits; ``inf`` none.
    """

    def __init__(self, robot, reference: Reference, dt: float, gains: SMCGains | None = None, *,
                 theta_hat: FloatArray | None = None,
                 adaptation: AdaptationConfig | None = None,
                 observer: Observer | None = None, output_feedback: bool = False,
                 tau_max=None, name: str | None = None) -> None:
        super().__init__(robot, reference, dt, observer=observer,
                         output_feedback=output_feedback, tau_max=tau_max)
        self.gains = gains or SMCGains()
        self._lam, self._kfb, self._ksw, self._phi = self.gains.vectors(robot.nv)
        self._inv_phi = 1.0 / self._phi
        n = robot.nv
        self._vr, self._ar, self._w1, self._w2 = (np.empty(n) for _ in range(4))
        p = robot.parameterization.size
        self.theta0 = (
            robot.theta.copy() if theta_hat is None else as_vector("theta_hat", theta_hat, p)
        )
        self.adaptation_config = adaptation
        self.adaptation = (adaptation.build(p, robot.parameterization)
                           if adaptation is not None else None)
        if self.adaptation is not None:
            self.adaptation.start(self.theta0)
        self.theta_hat = self.theta0.copy()
        adaptive, of = self.adaptation is not None, self.output_feedback
        self.name = name or {(False, False): "smc", (False, True): "ofbsmc",
                             (True, False): "asmc", (True, True): "aofbsmc"}[(adaptive, of)]

    #: how :meth:`step` runs (set on the instance before :meth:`reset`):
    #:
    #: - ``"compiled"`` (default): one compiled call (:mod:`ofsmc.control.realtime`) when the
    #:   robot's tree compiles and the velocity source has a compiled form, else ``"kernels"``;
    #: - ``"kernels"``: the same compiled functions called one by one from Python;
    #: - ``"pinocchio"``: the law on Pinocchio's regressor (``computeJointTorqueRegressor``),
    #:   the independent reference (``SimConfig.path="pinocchio"`` runs it).
    #:
    #: The compiled step keeps θ̂ and the observer's state in its own buffers; :attr:`theta_hat`,
    #: :attr:`signals` and :attr:`observer` read them.
    STEP_MODES = ("compiled", "kernels", "pinocchio")

    @property
    def step_mode(self) -> str:
        return self.__dict__.get("_step_mode", "compiled")

    @step_mode.setter
    def step_mode(self, value: str) -> None:
        """Checked at once; a change after :meth:`reset` ends the run in progress (its state
        lives in the old mode's buffers): the next :meth:`step` asks for ``reset`` again."""
        if value not in self.STEP_MODES:
            raise ConfigError(f"step_mode={value!r} is unknown; expected one of "
                              f"{', '.join(self.STEP_MODES)}")
        if value != self.step_mode and "_t0" in self.__dict__:
            theta = self.theta_hat  # read from the old mode's buffers before they go
            del self.__dict__["_t0"]
            self.__dict__.pop("_rt", None)
            self.__dict__["_theta_hat"] = theta
        self.__dict__["_step_mode"] = value

    def reset(self, q0: FloatArray, v0: FloatArray | None = None, t0: float = 0.0) -> None:
        self.__dict__.pop("_rt", None)
        super().reset(q0, v0, t0)
        self.theta_hat = self.theta0.copy()
        if self.step_mode not in self.STEP_MODES:
            raise ConfigError(f"step_mode={self.step_mode!r} is unknown; expected one of "
                              f"{', '.join(self.STEP_MODES)}")
        rt = self._realtime() if self.step_mode == "compiled" else None
        if rt is not None:
            q0v = np.ascontiguousarray(q0, dtype=float)
            ref0 = self.reference(self._t0)
            v_obs0 = ref0[1].copy() if v0 is None else np.asarray(v0, dtype=float).copy()
            rt.reset(q0v, v_obs0, ref0, self._t0, self.theta_hat)
            self.__dict__["_rt"] = rt

    def _realtime(self):
        rt = self.__dict__.get("_rt_built")
        if rt is None:
            from ofsmc.control.realtime import realtime_step_for

            rt = realtime_step_for(self) or False
            self.__dict__["_rt_built"] = rt
        return rt or None

    @property
    def theta_hat(self) -> FloatArray:
        """The current estimate θ̂ (a copy when the step is compiled)."""
        rt = self.__dict__.get("_rt")
        return self.__dict__["_theta_hat"] if rt is None else rt.theta.copy()

    @theta_hat.setter
    def theta_hat(self, value: FloatArray) -> None:
        rt = self.__dict__.get("_rt")
        if rt is None:
            self.__dict__["_theta_hat"] = value
        else:
            rt.theta[:] = as_vector("theta_hat", value, rt.p)

    @property
    def observer(self):
        """The velocity source (after compiled steps, brought up to date when read)."""
        obs = self.__dict__["_observer"]
        rt = self.__dict__.get("_rt")
        if rt is not None and obs is not None:
            rt.sync_observer(obs)
        return obs

    @observer.setter
    def observer(self, value) -> None:
        self.__dict__["_observer"] = value

    @property
    def signals(self):
        """The last step's signals (name → array); see :class:`Controller`."""
        rt = self.__dict__.get("_rt")
        return self.__dict__["_signals"] if rt is None else rt.signals

    @signals.setter
    def signals(self, value) -> None:
        self.__dict__["_signals"] = value

    def step(self, t: float, q_measured, v_measured=None) -> FloatArray:
        rt = self.__dict__.get("_rt")
        if rt is None:
            return super().step(t, q_measured, v_measured)
        n = rt.n
        q = q_measured
        if not (type(q) is np.ndarray and q.dtype == np.float64 and q.shape == (n,)
                and q.flags.c_contiguous):
            q = as_vector("q_measured", q, n, error=MeasurementError)
        v = rt.empty
        if v_measured is not None:
            v = v_measured
            if not (type(v) is np.ndarray and v.dtype == np.float64 and v.shape == (n,)
                    and v.flags.c_contiguous):
                v = as_vector("v_measured", v, n, error=MeasurementError)
        try:
            tf = float(t)
        except (TypeError, ValueError):
            tf = math.nan
        out = np.empty(rt.out.size)
        if rt.ref_code == 0:
            out[3 * n:4 * n], out[4 * n:5 * n], out[5 * n:6 * n] = self.reference(tf)
        code = rt.kernel(tf, q, v, self.max_position, self.max_velocity, rt.F, rt.I, rt.X,
                             rt.XI, rt.W, out)
        if code:  # the Python checks say what was wrong (the same messages as the slow path)
            self._t_last = None if rt.XI[3] == 0 else float(rt.X[1])
            t, q, _ = self._check_sample(t, q_measured, v_measured)
            raise self._rejected(t, q)
        rt.out = out
        return out[:n]

    def lyapunov_spec(self):
        return self._lam.copy(), self.adaptation

    @property
    def gamma(self) -> FloatArray | None:
        """Γ as a vector, or ``None`` without adaptation."""
        return None if self.adaptation is None else self.adaptation.gamma

    def _law(self):
        """The compiled law (:mod:`ofsmc.control.law`) when the robot's tree compiles, built
        once; ``False`` for the Pinocchio form below."""
        law = self.__dict__.get("_compiled_law")
        if law is None:
            from ofsmc.control.law import compiled_law

            law = compiled_law(self.robot, self.adaptation) or False
            self.__dict__["_compiled_law"] = law
        return law

    def _control(self, t: float, q_meas: FloatArray, q: FloatArray, v: FloatArray,
                 qd: FloatArray, qd_d: FloatArray, qdd_d: FloatArray) -> FloatArray:
        law = self._law() if self.step_mode != "pinocchio" else False
        if law:  # the same compiled function the fused loop runs
            from ofsmc.control.law import sliding_law_at

            n = q.size
            S, tau, new = np.empty(n), np.empty(n), np.empty(self.theta_hat.size)
            sliding_law_at(*law.tree, q_meas, q, v, qd, qd_d, qdd_d, self._lam, self._kfb,
                           self._ksw, self._inv_phi, *law.param, self.theta_hat, law.adaptive,
                           *law.box, self.dt, S, tau, new)
            sig = self.signals
            sig["S"] = S
            sig["theta_hat"] = self.theta_hat
            if law.adaptive:
                self.theta_hat = new
            return tau
        S = np.empty(q.size)
        kernels.sliding_pre(q, v, qd, qd_d, qdd_d, self._lam, S, self._vr, self._ar, self._w1,
                            self._w2)
        robot = self.robot
        Y, known = robot.regressor_and_known(q_meas, v, self._vr, self._ar)
        theta = self.theta_hat
        tau = np.empty(q.size)
        kernels.smc_torque(Y, theta, known, S, self._kfb, self._ksw, self._inv_phi, tau)
        sig = self.signals
        sig["S"] = S
        sig["theta_hat"] = theta
        if self.adaptation is not None:
            self.theta_hat = self.adaptation.step(theta, Y, S, self.dt)
        return tau
