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
from ofsmc.errors import ConfigError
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
            physically consistent law, :class:`~ofsmc.control.adaptation.LogDetAdaptation`: every
            body's pseudo-inertia stays positive definite, every mass scale, friction and
            armature positive; no box) — for ``params="full"``, ``"payload"`` and
            ``"masses"``.
        log_det_gain: the log-det law's rate relative to the gradient law's on each body's
            mass at θ̂(0) (:class:`~ofsmc.control.adaptation.LogDetAdaptation`).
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

    def build(self, p: int, parameterization=None) -> AdaptationLaw:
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
        self._vr, self._ar = np.empty(n), np.empty(n)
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

    def reset(self, q0: FloatArray, v0: FloatArray | None = None, t0: float = 0.0) -> None:
        self.__dict__.pop("_rt", None)
        self.theta_hat = self.theta0.copy()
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
        return LawForm(SLIDING, gains, parameter_arrays(self.robot), adapt, self.theta0)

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
            law_kernel(law.F, law.I, law.X, law.XI, law.W, out, q_meas, q, v,
                       np.ascontiguousarray(self.theta_hat, dtype=float))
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
        if self.adaptation is not None:
            self.theta_hat = self.adaptation.step(theta, Y, S, self.dt)
        return tau
