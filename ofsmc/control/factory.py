"""Build controllers by their CLI names: smc, ofbsmc, asmc, aofbsmc, smo-asmc, ct."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ofsmc._validation import FloatArray
from ofsmc.control.base import Controller
from ofsmc.control.computed_torque import ComputedTorqueController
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

__all__ = ["CONTROLLERS", "VELOCITY_SOURCES", "ControllerSpec", "make_controller",
           "make_velocity_source"]

CONTROLLERS = ("smc", "ofbsmc", "asmc", "aofbsmc", "smo-asmc", "ct")
VELOCITY_SOURCES = ("true", "difference", "levant", "linear")
STATE_FEEDBACK = ("smc", "asmc", "ct")


@dataclass(frozen=True)
class ControllerSpec:
    """Everything needed to build a controller, as plain data (scenarios, CLI, benchmark).

    Attributes:
        name: one of :data:`CONTROLLERS`.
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
        ct_omega: computed-torque bandwidth [rad/s].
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

    def __post_init__(self) -> None:
        if self.name not in CONTROLLERS:
            raise ConfigError(
                f"controller {self.name!r} is unknown; expected one of {', '.join(CONTROLLERS)}"
            )
        if self.velocity not in VELOCITY_SOURCES:
            raise ConfigError(
                f"velocity={self.velocity!r} is unknown; expected one of "
                f"{', '.join(VELOCITY_SOURCES)}"
            )
        if self.observer_model not in ("linear", "model"):
            raise ConfigError(f"observer_model={self.observer_model!r} must be linear or model")

    @property
    def label(self) -> str:
        if self.name in STATE_FEEDBACK and self.velocity != "true":
            return f"{self.name}[{self.velocity}]"
        if self.name in ("ofbsmc", "aofbsmc") and self.observer_model == "model":
            return f"{self.name}[model]"
        return self.name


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
    if name == "smo-asmc":
        return SMOAdaptiveController(robot, reference, dt, k_feedback=spec.smo_k_feedback,
                                     lam=spec.smo_lam, eta=spec.smo_eta, theta_hat=theta_hat,
                                     observer=spec.smo, tau_max=spec.tau_max,
                                     switching_gain=spec.smo_switch,
                                     reconstruct=spec.smo_reconstruct)
    if name == "ct":
        model = robot if theta_hat is None else robot.with_theta(theta_hat, check=False)
        return ComputedTorqueController(
            model, reference, dt, omega=spec.ct_omega,
            observer=make_velocity_source(spec.velocity, robot, dt, spec), tau_max=spec.tau_max)
    adaptive = name in ("asmc", "aofbsmc")
    output_feedback = name in ("ofbsmc", "aofbsmc")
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
