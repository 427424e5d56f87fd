"""Controllers of the paper (SMC, ASMC, their output-feedback forms, SMO-ASMC) and baselines,
built from shared pieces (sliding surface, projection, adaptation, saturation)."""

from ofsmc.control.base import Controller
from ofsmc.control.computed_torque import ComputedTorqueController
from ofsmc.control.design import DesignReport, DesignWarning, design_check
from ofsmc.control.factory import (
    CONTROLLERS,
    REGISTRY,
    STATE_FEEDBACK,
    VELOCITY_SOURCES,
    ControllerEntry,
    ControllerSpec,
    controller_entry,
    make_controller,
    make_velocity_source,
)
from ofsmc.control.shared import (
    GradientAdaptation,
    SmoothProjection,
    TorqueLimit,
    sat,
    sliding_variables,
)
from ofsmc.control.smc import AdaptationConfig, SlidingModeController, SMCGains
from ofsmc.control.smo_asmc import SMOAdaptiveController

__all__ = [
    "CONTROLLERS",
    "REGISTRY",
    "STATE_FEEDBACK",
    "VELOCITY_SOURCES",
    "AdaptationConfig",
    "ComputedTorqueController",
    "Controller",
    "ControllerEntry",
    "ControllerSpec",
    "DesignReport",
    "DesignWarning",
    "GradientAdaptation",
    "SMCGains",
    "SMOAdaptiveController",
    "SlidingModeController",
    "SmoothProjection",
    "TorqueLimit",
    "controller_entry",
    "design_check",
    "make_controller",
    "make_velocity_source",
    "sat",
    "sliding_variables",
]
