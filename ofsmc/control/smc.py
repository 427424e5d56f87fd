r"""The sliding-mode family of the paper, one class (its arithmetic in
:mod:`ofsmc.control.kernels`, the same as ``ofsmc.control.shared.sliding_variables``):

- SMC (3): fixed θ̂, ``τ = Y θ̂ + known − 𝒦 S − K sat(S/φ)``;
- ASMC (15)–(17): the same with :math:`\dot{\hat\theta} = \mathrm{Proj}(\hat\theta, -\Gamma Y^T S)`;
- OFBSMC (8) and AOFBSMC (21)–(22): the same laws with the linear observer's ê1, ê2 in place of
  e1, e2 (in S, q̇_r and q̈_r) and the regressor at the measured q and q̇ = ê2 + q̇_d.

Any observer can supply the velocity of the state-feedback forms (backward difference, Levant,
the linear observer itself).
"""

from __future__ import annotations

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
from ofsmc.control.adaptation import (
    AdaptationLaw,
    GradientAdaptation,
    LogDetAdaptation,
    SmoothProjection,
)
from ofsmc.control.base import Controller
from ofsmc.control.registry import ADAPTATION_LAWS, COMPOSITE_LAWS, LOG_DET_LAWS
from ofsmc.errors import ConfigError
from ofsmc.observers.base import Observer
from ofsmc.reference import Reference

#: the composite laws' default filter λ_f [rad/s] and weight ρ (measured: see
#: docs/composite.md)
PREDICTION_BANDWIDTH, PREDICTION_WEIGHT = 10.0, 1.0

__all__ = ["AdaptationConfig", "SMCGains", "SlidingModeController",
           "log_det_blocks"]



def log_det_blocks(parameterization, p: int, law: str = "log-det") -> np.ndarray:
    """The log-det law's blocks of θ: ``(start, 10)`` per body for ``full`` and ``payload``,
    ``(i, 1)`` per mass scale for ``masses``, then ``(j, 1)`` per joint term.

    Raises:
        ConfigError: another parameterization (``base`` mixes bodies: no cone per block).
    """
    par = parameterization
    kind = getattr(par, "kind", None)
    if kind not in ("full", "payload", "masses"):
        raise ConfigError(f"adaptation law {law!r} needs params full, payload or masses (a "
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
            physically consistent law, :class:`~ofsmc.control.adaptation.LogDetAdaptation`: every
            body's pseudo-inertia stays positive definite, every mass scale, friction and
            armature positive; no box) — for ``params="full"``, ``"payload"`` and
            ``"masses"``.
            ``"composite"`` and ``"composite-log-det"`` add the prediction term of the filtered
            torque model to either (:mod:`ofsmc.control.composite`; Slotine & Li 1989).
        log_det_gain: the log-det laws' rate relative to the gradient law's on each body's
            mass at θ̂(0) (:class:`~ofsmc.control.adaptation.LogDetAdaptation`).
        prediction_bandwidth: the composite laws' filter λ_f [rad/s] of ``W(s) = λ_f/(s +
            λ_f)``.
        prediction_weight: the composite laws' ρ (scalar or per joint, > 0): ``R = ρ 𝒦⁻¹``,
            the prediction error weighed as the velocity error the feedback gain 𝒦 would
            leave.
    """

    gamma: float | tuple[float, ...] = 10.0
    lower: float | tuple[float, ...] = -10.0
    upper: float | tuple[float, ...] = 10.0
    delta: float | tuple[float, ...] = 0.5
    projection: bool = True
    law: str = "gradient"
    log_det_gain: float = 3.0
    prediction_bandwidth: float = PREDICTION_BANDWIDTH
    prediction_weight: float | tuple[float, ...] = PREDICTION_WEIGHT

    def __post_init__(self) -> None:
        if self.law not in ADAPTATION_LAWS:
            raise ConfigError(f"adaptation law {self.law!r} is unknown; expected one of "
                              f"{', '.join(ADAPTATION_LAWS)}")
        require_positive("gamma", self.gamma)
        require_positive("delta", self.delta)
        require_positive("log_det_gain", self.log_det_gain)
        require_positive("prediction_bandwidth", self.prediction_bandwidth)
        require_positive("prediction_weight", self.prediction_weight)
        lo, hi = as_numbers("lower", self.lower), as_numbers("upper", self.upper)
        if lo.ndim > 1 or hi.ndim > 1 or (lo.size > 1 and hi.size > 1 and lo.size != hi.size):
            raise ConfigError(f"projection bounds lower={self.lower} and upper={self.upper}: "
                              "give a scalar or one value per parameter for each (of one size)")
        if self.projection and not np.all(lo < hi):
            raise ConfigError(
                f"projection bounds lower={self.lower} and upper={self.upper} must satisfy a < b"
            )

    def unread(self) -> list[str]:
        """The fields set away from their defaults that this law does not read."""
        out = []
        if self.law not in COMPOSITE_LAWS:
            out += [k for k, d in (("prediction_bandwidth", PREDICTION_BANDWIDTH),
                                   ("prediction_weight", PREDICTION_WEIGHT))
                    if not np.array_equal(np.asarray(getattr(self, k), dtype=float),
                                          np.broadcast_to(d, np.shape(getattr(self, k))))]
        if self.law not in LOG_DET_LAWS and self.log_det_gain != 3.0:
            out.append("log_det_gain")
        return out

    def build(self, p: int, parameterization=None, k_feedback=None) -> AdaptationLaw:
        """The law on ``p`` parameters; the composite laws need the feedback gain 𝒦 (per
        joint) for their weight ``R = ρ 𝒦⁻¹``.

        Raises:
            ConfigError: a field set away from its default that the law does not read
                (``prediction_*`` outside the composite laws, ``log_det_gain`` outside the
                log-det laws): refused, never dropped.
        """
        unread = self.unread()
        if unread:
            raise ConfigError(f"{', '.join(unread)} cannot apply: the {self.law} law does not "
                              "read it (prediction_*: the composite laws; log_det_gain: the "
                              "log-det laws)")
        gamma = broadcast_vector("gamma", self.gamma, p)
        prediction = None
        if self.law in COMPOSITE_LAWS:
            from ofsmc.control.composite import PredictionTerm

            if k_feedback is None:
                raise ConfigError(f"adaptation law {self.law!r} weighs its prediction error by "
                                  "the feedback gain: build it with k_feedback")
            kfb = np.asarray(k_feedback, dtype=float)
            rho = broadcast_vector("prediction_weight", self.prediction_weight, kfb.size)
            prediction = PredictionTerm(self.prediction_bandwidth, rho / kfb)
        if self.law in LOG_DET_LAWS:
            return LogDetAdaptation(gamma, log_det_blocks(parameterization, p, self.law),
                                    self.log_det_gain, prediction)
        proj = None
        if self.projection:
            proj = SmoothProjection(
                broadcast_vector("lower", self.lower, p),
                broadcast_vector("upper", self.upper, p),
                broadcast_vector("delta", self.delta, p),
            )
        return GradientAdaptation(gamma, proj, prediction)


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
        self._vr, self._ar = np.empty(n), np.empty(n)
        p = robot.parameterization.size
        self.theta0 = (
            robot.theta.copy() if theta_hat is None else as_vector("theta_hat", theta_hat, p)
        )
        self.adaptation_config = adaptation
        self.adaptation = (adaptation.build(p, robot.parameterization, self._kfb)
                           if adaptation is not None else None)
        if self.adaptation is not None:
            self.adaptation.start(self.theta0)
        self.theta_hat = self.theta0.copy()
        adaptive, of = self.adaptation is not None, self.output_feedback
        self.name = name or {(False, False): "smc", (False, True): "ofbsmc",
                             (True, False): "asmc", (True, True): "aofbsmc"}[(adaptive, of)]

    def reset(self, q0: FloatArray, v0: FloatArray | None = None, t0: float = 0.0) -> None:
        self.__dict__.pop("_rt", None)
        self.theta_hat = self.theta0.copy()
        self._prediction_state = None  # the Python paths' filter (the compiled one: its own)
        super().reset(q0, v0, t0)

    def _theta_start(self) -> FloatArray:
        return self.theta_hat

    def _leave_compiled(self) -> None:
        theta = self.theta_hat  # read from the compiled buffers before they go
        super()._leave_compiled()
        self.__dict__["_theta_hat"] = theta

    def compiled_form(self):
        """(3), (15)–(17), (8), (21)–(22) on the compiled tree (raises
        :class:`~ofsmc.errors.TreeUnsupported` when the robot's tree does not compile)."""
        from ofsmc.control.adaptation import no_adaptation
        from ofsmc.control.law import SLIDING, LawForm, parameter_arrays

        gains = {"lam": self._lam, "kfb": self._kfb, "ksw": self._ksw,
                 "inv_phi": self._inv_phi}
        adapt = (no_adaptation(self.theta0.size) if self.adaptation is None
                 else self.adaptation.compiled())
        from ofsmc.control.composite import NO_PREDICTION

        param = parameter_arrays(self.robot)
        m = param["pi0"].size
        identity = (param["p_in"] == m and np.array_equal(param["ptr"], np.arange(m + 1))
                    and np.array_equal(param["row"], np.arange(m))
                    and np.array_equal(param["val"], np.ones(m)))
        pred = (NO_PREDICTION if self.adaptation is None
                else self.adaptation.prediction_form(self.dt, identity))
        return LawForm(SLIDING, gains, param, adapt, self.theta0, pred)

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

    def lyapunov_spec(self):
        return self._lam.copy(), self.adaptation

    @property
    def gamma(self) -> FloatArray | None:
        """Γ as a vector, or ``None`` without adaptation."""
        return None if self.adaptation is None else self.adaptation.gamma

    def _law(self):
        """The law's compiled sample (:mod:`ofsmc.control.sample`, the law only) when the
        robot's tree compiles, built once; ``False`` for the Pinocchio form below."""
        law = self.__dict__.get("_law_sample")
        if law is None:
            from ofsmc.control.sample import CompiledSample
            from ofsmc.errors import NoCompiledForm

            try:
                law = CompiledSample(self, law_only=True)
            except NoCompiledForm:
                law = False
            self.__dict__["_law_sample"] = law
        return law

    def _control(self, t: float, q_meas: FloatArray, q: FloatArray, v: FloatArray,
                 qd: FloatArray, qd_d: FloatArray, qdd_d: FloatArray) -> FloatArray:
        law = self._law() if self.step_mode != "pinocchio" else False
        if law:  # the compiled sample's own law function
            from ofsmc.control.sample import law_kernel

            out = np.zeros(law.out_size)
            law.signal(out, "q_d")[:], law.signal(out, "qd_d")[:] = qd, qd_d
            law.signal(out, "qdd_d")[:] = qdd_d
            composite = self._composite()
            if composite:  # its filter's state into the scratch state the law works on
                law.load_prediction(self._prediction_state)
            law_kernel(law.F, law.I, law.X, law.XI, law.W, out, q_meas, q, v,
                       np.ascontiguousarray(self.theta_hat, dtype=float))
            if composite:
                self._prediction_state = law.saved_prediction()
            sig = self.signals
            sig["S"] = law.signal(out, "S").copy()
            sig["theta_hat"] = self.theta_hat
            if self.adaptation is not None:
                self.theta_hat = law.work_view("new_theta").copy()
            return law.signal(out, "tau_cmd").copy()
        S = np.empty(q.size)
        kernels.sliding_pre(q, v, qd, qd_d, qdd_d, self._lam, S, self._vr, self._ar)
        robot = self.robot
        Y, known = robot.regressor_and_known(q_meas, v, self._vr, self._ar)
        theta = self.theta_hat
        tau = np.empty(q.size)
        kernels.smc_torque(Y, theta, known, S, self._kfb, self._ksw, self._inv_phi, tau)
        sig = self.signals
        sig["S"] = S
        sig["theta_hat"] = theta
        if self._composite():  # the reference: Pinocchio's regressors, the NumPy filter
            from ofsmc.robot.momentum import filter_sample, regressors

            pred = self.adaptation.prediction
            coef = self._prediction_coef()[:4]
            yp, yh = regressors(robot, q_meas, v, known=True)
            w_f, tau_f, st = filter_sample(self._prediction_state, yp, yh, coef)
            eps = tau_f - w_f @ np.append(theta, 1.0)
            self._prediction_state = st
            wt = w_f[:, :-1]
            z = pred.weight * eps
            if self.adaptation.geometry == "gradient":  # the normalized step
                z = z / (1.0 + self.dt * np.sum(pred.weight[:, None] * wt * wt
                                                * self.adaptation.gamma))
            g = Y.T @ S - wt.T @ z
            self.theta_hat = self.adaptation.step_g(theta, g, self.dt)
        elif self.adaptation is not None:
            self.theta_hat = self.adaptation.step(theta, Y, S, self.dt)
        return tau

    def _prediction_coef(self) -> np.ndarray:
        """The prediction filter's coefficients at ``dt``, made once (the Python paths)."""
        coef = self.__dict__.get("_pred_coef")
        if coef is None:
            coef = self.__dict__["_pred_coef"] = self.adaptation.prediction.compiled(self.dt).coef
        return coef

    def _composite(self) -> bool:
        return self.adaptation is not None and self.adaptation.prediction is not None

    def _applied(self, tau: FloatArray) -> None:
        """The Python paths' torque filter: the applied (clipped) torque, held."""
        if self._composite() and self._prediction_state is not None:
            from ofsmc.robot.momentum import filter_torque

            a = self._prediction_coef()[0]
            self._prediction_state = filter_torque(self._prediction_state, tau, a)
