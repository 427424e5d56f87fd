"""Build controllers by their CLI names, from the one registry of controllers
(:data:`~ofsmc.control.registry.REGISTRY`:
name, equations, whether it adapts or needs only positions, the velocity sources it takes and
the simulation paths that run it). The CLI, the scenarios and the benchmark read it."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ofsmc._validation import FloatArray
from ofsmc.control.base import Controller
from ofsmc.control.computed_torque import ComputedTorqueController
from ofsmc.control.registry import (
    COMPOSITE_LAWS,
    CONTROLLERS,
    LOG_DET_LAWS,
    REGISTRY,
    STATE_FEEDBACK,
    VELOCITY_SOURCES,
    ControllerEntry,
    controller_entry,
)
from ofsmc.control.smc import AdaptationConfig, SlidingModeController, SMCGains
from ofsmc.control.smo_asmc import SMOAdaptiveController
from ofsmc.errors import ConfigError
from ofsmc.observers import (
    BackwardDifference,
    LevantConfig,
    LevantDifferentiator,
    LinearObserver,
    LinearObserverConfig,
    ModelBasedObserver,
    Observer,
    SlidingModeObserverConfig,
)
from ofsmc.reference import Reference

__all__ = ["CONTROLLERS", "REGISTRY", "STATE_FEEDBACK", "VELOCITY_SOURCES", "ControllerEntry",
           "ControllerSpec", "controller_entry", "make_controller", "make_velocity_source",
           "spec_settings"]

@dataclass(frozen=True)
class ControllerSpec:
    """Everything needed to build a controller, as plain data (scenarios, CLI, benchmark).

    Attributes:
        name: one of ``CONTROLLERS`` (:mod:`ofsmc.control.registry`).
        velocity: velocity source of the state-feedback ones: ``true``, ``difference``,
            ``levant`` or ``linear`` (the linear observer's velocity with the measured position).
        gains: sliding-mode gains.
        adaptation: adaptation law of asmc/aofbsmc.
        observer: linear observer gains (ofbsmc, aofbsmc, velocity="linear").
        observer_model: ``linear`` (9) or ``model`` (26) for the output-feedback ones.
        theta_observer: θ̂_obs of the model-based observer (default the controller's robot θ).
        theta_hat: initial/fixed estimate (default the robot's θ).
        tau_max: torque limit [N·m] (default the robot's effort limits; ``inf`` none).
        levant: Levant differentiator gains.
        smo: sliding-mode observer gains (smo-asmc); smo_k_feedback, smo_lam, smo_eta its law;
            smo_switch the K of the extra −K sgn(ŝ) term (0: none); smo_reconstruct the paper's
            reconstructed s and q̈_r in the adaptation.
        ct_omega: computed-torque (and PD+) bandwidth [rad/s].
        pd_kp, pd_kd: PD+ gains [N·m/rad], [N·m·s/rad] (default ω² m_i, 2ω m_i with m_i the
            effective inertia at the reference's start).
    """

    name: str = "aofbsmc"
    velocity: str = "true"
    gains: SMCGains = field(default_factory=SMCGains)
    adaptation: AdaptationConfig = field(default_factory=AdaptationConfig)
    observer: LinearObserverConfig = field(default_factory=LinearObserverConfig)
    observer_model: str = "linear"
    theta_observer: tuple[float, ...] | None = None
    theta_hat: tuple[float, ...] | None = None
    tau_max: float | tuple[float, ...] | None = None
    levant: LevantConfig = field(default_factory=LevantConfig)
    smo: SlidingModeObserverConfig = field(default_factory=SlidingModeObserverConfig)
    smo_k_feedback: float | tuple[float, ...] = (25.0, 30.0)
    smo_lam: float = 0.5
    smo_eta: float = 3.0
    smo_switch: float = 0.0
    smo_reconstruct: bool = True
    ct_omega: float = 20.0
    pd_kp: float | tuple[float, ...] | None = None
    pd_kd: float | tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        controller_entry(self.name)
        if self.velocity not in VELOCITY_SOURCES:
            raise ConfigError(
                f"velocity={self.velocity!r} is unknown; expected one of "
                f"{', '.join(VELOCITY_SOURCES)}"
            )
        if self.observer_model not in ("linear", "model"):
            raise ConfigError(f"observer_model={self.observer_model!r} must be linear or model")

    @property
    def entry(self) -> ControllerEntry:
        return REGISTRY[self.name]

    @property
    def label(self) -> str:
        entry = self.entry
        if entry.state_feedback and self.velocity != "true":
            return f"{self.name}[{self.velocity}]"
        if entry.family == "sliding-mode" and entry.output_feedback \
                and self.observer_model == "model":
            return f"{self.name}[model]"
        return self.name


def spec_settings(spec: ControllerSpec) -> tuple[str, ...]:
    """The fields of ``spec`` (dotted, below the spec) that :func:`~ofsmc.control.make_controller`
    reads for
    this controller: a setting outside them cannot change the controller, so a scenario that
    names one is refused rather than run without it (:func:`ofsmc.scenarios.build`).

    A group (``"gains"``) stands for all its fields; the adaptation's fields depend on its law
    (the log-det laws have no box; the gradient laws have no ``log_det_gain``; only the
    composite laws read ``prediction_bandwidth`` and ``prediction_weight``).
    """
    entry = controller_entry(spec.name)
    out = ["name", "theta_hat", "tau_max"]

    def velocity_source(kind: str) -> None:
        out.append("velocity")
        if kind == "levant":
            out.append("levant")
        elif kind == "linear":
            out.append("observer")

    if entry.family == "smo":
        out += ["smo", "smo_k_feedback", "smo_lam", "smo_eta", "smo_switch", "smo_reconstruct"]
        return tuple(out)
    if entry.family == "model-based":
        velocity_source(spec.velocity)
        if spec.name == "ct" or spec.pd_kp is None or spec.pd_kd is None:
            out.append("ct_omega")
        if spec.name == "pd+":
            out += ["pd_kp", "pd_kd"]
        return tuple(out)
    out.append("gains")
    if entry.output_feedback:
        out += ["observer", "observer_model"]
        if spec.observer_model == "model":
            out.append("theta_observer")
    else:
        velocity_source(spec.velocity)
    if entry.adaptive:
        a = spec.adaptation
        out += ["adaptation.law", "adaptation.gamma"]
        if a.law in COMPOSITE_LAWS:
            out += ["adaptation.prediction_bandwidth", "adaptation.prediction_weight"]
        if a.law in LOG_DET_LAWS:
            out.append("adaptation.log_det_gain")
        else:
            out.append("adaptation.projection")
            if a.projection:
                out += ["adaptation.lower", "adaptation.upper", "adaptation.delta"]
    return tuple(out)


def make_velocity_source(kind: str, robot, dt: float, spec: ControllerSpec) -> Observer | None:
    """The observer giving the velocity of a state-feedback controller (``None`` = measured)."""
    if kind == "true":
        return None
    if kind == "difference":
        return BackwardDifference(robot.nv, dt)
    if kind == "levant":
        return LevantDifferentiator(robot.nv, dt, spec.levant)
    if kind == "linear":
        return LinearObserver(robot.nv, dt, spec.observer)
    raise ConfigError(
        f"velocity={kind!r} is unknown; expected one of {', '.join(VELOCITY_SOURCES)}"
    )


def make_controller(spec: ControllerSpec, robot, reference: Reference, dt: float) -> Controller:
    """Build the controller ``spec`` describes on the controller's model ``robot``."""
    theta_hat: FloatArray | None = None if spec.theta_hat is None else np.asarray(spec.theta_hat)
    name = spec.name
    entry = controller_entry(name)
    law = spec.adaptation.law if spec.adaptation is not None else "gradient"
    if law != "gradient" and (not entry.adaptive or entry.family == "smo"):
        why = "adapts by its own law (28), not (16)" if entry.adaptive else "does not adapt"
        raise ConfigError(f"adaptation law {law!r} cannot apply: {name} {why} (the laws are "
                          "for asmc and aofbsmc)")
    if name == "smo-asmc":
        return SMOAdaptiveController(robot, reference, dt, k_feedback=spec.smo_k_feedback,
                                     lam=spec.smo_lam, eta=spec.smo_eta, theta_hat=theta_hat,
                                     observer=spec.smo, tau_max=spec.tau_max,
                                     switching_gain=spec.smo_switch,
                                     reconstruct=spec.smo_reconstruct)
    if entry.family == "model-based":
        model = robot if theta_hat is None else robot.with_theta(theta_hat, check=False)
        observer = make_velocity_source(spec.velocity, robot, dt, spec)
        if name == "ct":
            return ComputedTorqueController(model, reference, dt, omega=spec.ct_omega,
                                            observer=observer, tau_max=spec.tau_max)
        # PD+: the same ω on the effective inertia at the reference's start, K_p = ω² m,
        # K_d = 2ω m (critically damped per joint), unless given
        m_eff = 1.0 / np.diag(np.linalg.inv(model.mass_matrix(reference(0.0)[0])))
        w = spec.ct_omega
        kp = w * w * m_eff if spec.pd_kp is None else spec.pd_kp
        kd = 2.0 * w * m_eff if spec.pd_kd is None else spec.pd_kd
        return ComputedTorqueController(model, reference, dt, kp=kp, kd=kd, variant="pd+",
                                        observer=observer, tau_max=spec.tau_max)
    adaptive, output_feedback = entry.adaptive, entry.output_feedback
    if output_feedback:
        if spec.observer_model == "model":
            theta_obs = robot.theta if spec.theta_observer is None else np.asarray(
                spec.theta_observer, dtype=float)
            observer: Observer | None = ModelBasedObserver(
                robot.with_theta(theta_obs), dt, spec.observer)
        else:
            observer = LinearObserver(robot.nv, dt, spec.observer)
    else:
        observer = make_velocity_source(spec.velocity, robot, dt, spec)
    return SlidingModeController(
        robot, reference, dt, spec.gains, theta_hat=theta_hat,
        adaptation=spec.adaptation if adaptive else None, observer=observer,
        output_feedback=output_feedback, tau_max=spec.tau_max, name=spec.label,
    )
