"""Controllers of the paper (SMC, ASMC, their output-feedback forms, SMO-ASMC) and baselines,
built from shared pieces (sliding surface, projection, adaptation, saturation)."""

from ofsmc.control.base import Controller
from ofsmc.control.computed_torque import ComputedTorqueController
from ofsmc.control.design import DesignReport, DesignWarning, design_check
from ofsmc.control.factory import (
    CONTROLLERS,
    VELOCITY_SOURCES,
    ControllerSpec,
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
    "VELOCITY_SOURCES",
    "AdaptationConfig",
    "ComputedTorqueController",
    "Controller",
    "ControllerSpec",
    "DesignReport",
    "DesignWarning",
    "GradientAdaptation",
    "SMCGains",
    "SMOAdaptiveController",
    "SlidingModeController",
    "SmoothProjection",
    "TorqueLimit",
    "design_check",
    "make_controller",
    "make_velocity_source",
    "sat",
    "sliding_variables",
]
