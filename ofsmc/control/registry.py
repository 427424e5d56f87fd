"""The one registry of controllers (:data:`REGISTRY`: name, equations, whether it adapts or
needs only positions, the velocity sources it takes and the simulation paths that run it), as
plain data: the CLI reads it without loading any controller."""

from __future__ import annotations

from dataclasses import dataclass

from ofsmc.errors import ConfigError

__all__ = ["ADAPTATION_LAWS", "COMPOSITE_LAWS", "CONTROLLERS", "LOG_DET_LAWS", "REGISTRY",
           "STATE_FEEDBACK", "VELOCITY_SOURCES", "ControllerEntry", "controller_entry"]

VELOCITY_SOURCES = ("true", "difference", "levant", "linear")
#: the adaptation laws of asmc/aofbsmc (:class:`~ofsmc.control.smc.AdaptationConfig`): the
#: gradient law (16)–(17), the log-det law, and each with the prediction term
ADAPTATION_LAWS = ("gradient", "log-det", "composite", "composite-log-det")
#: the laws in the log-det geometry, and those with the prediction term
LOG_DET_LAWS = ("log-det", "composite-log-det")
COMPOSITE_LAWS = ("composite", "composite-log-det")


@dataclass(frozen=True)
class ControllerEntry:
    """One controller as the registry declares it.

    Attributes:
        name: the CLI name.
        equations: the paper's equation numbers (or the baseline's name).
        description: one line.
        family: ``sliding-mode`` (design check applies), ``smo`` or ``model-based``.
        adaptive: whether θ̂ adapts (the benchmark's mismatch starts it at f · θ).
        output_feedback: whether it needs only positions (its own observer).
        velocity_sources: what ``--velocity`` may choose (empty: it estimates its own).
        paths: simulation paths that run it (``compiled``: the fused loop).
    """

    name: str
    equations: str
    description: str
    family: str
    adaptive: bool
    output_feedback: bool
    velocity_sources: tuple[str, ...]
    paths: tuple[str, ...]

    @property
    def state_feedback(self) -> bool:
        return bool(self.velocity_sources)


_SF, _BOTH = VELOCITY_SOURCES, ("pinocchio", "compiled")
#: every controller ofsmc builds, declared once
REGISTRY: dict[str, ControllerEntry] = {e.name: e for e in (
    ControllerEntry("smc", "(3)", "sliding-mode control, fixed model", "sliding-mode", False,
                    False, _SF, _BOTH),
    ControllerEntry("ofbsmc", "(8), (9)", "output-feedback SMC with the linear observer",
                    "sliding-mode", False, True, (), _BOTH),
    ControllerEntry("asmc", "(15)–(17)", "adaptive SMC with smooth projection", "sliding-mode",
                    True, False, _SF, _BOTH),
    ControllerEntry("aofbsmc", "(21)–(22), (9)", "adaptive output-feedback SMC",
                    "sliding-mode", True, True, (), _BOTH),
    ControllerEntry("smo-asmc", "(27)–(28)", "adaptive control on the sliding-mode observer",
                    "smo", True, True, (), ("pinocchio",)),
    ControllerEntry("ct", "computed torque", "computed torque (feedback linearization)",
                    "model-based", False, False, _SF, _BOTH),
    ControllerEntry("pd+", "PD+", "PD+ (model feedforward and PD feedback)", "model-based",
                    False, False, _SF, _BOTH),
)}
CONTROLLERS = tuple(REGISTRY)
STATE_FEEDBACK = tuple(n for n, e in REGISTRY.items() if e.state_feedback)


def controller_entry(name: str) -> ControllerEntry:
    """The registry's entry for ``name``.

    Raises:
        ConfigError: an unknown name (the message lists the known ones).
    """
    try:
        return REGISTRY[name]
    except KeyError:
        raise ConfigError(
            f"controller {name!r} is unknown; expected one of {', '.join(CONTROLLERS)}"
        ) from None


