"""Named experiments as data: the paper's figures and the per-robot defaults."""

from __future__ import annotations

from ofsmc.errors import ConfigError
from ofsmc.scenarios.base import ReferenceSpec, Scenario, build, override, parse_value, run_scenario
from ofsmc.scenarios.defaults import auto_spec, default_amplitude_offset
from ofsmc.scenarios.instruments import closed_loop_instruments
from ofsmc.scenarios.paper import FIGURES, PAPER_NOISE, PAPER_SCENARIOS

__all__ = [
    "FIGURES",
    "PAPER_NOISE",
    "PAPER_SCENARIOS",
    "ReferenceSpec",
    "Scenario",
    "auto_spec",
    "build",
    "closed_loop_instruments",
    "default_amplitude_offset",
    "default_scenario",
    "get_scenario",
    "list_scenarios",
    "override",
    "parse_value",
    "run_scenario",
]


def list_scenarios() -> dict[str, str]:
    """Scenario name → description."""
    return {name: s.description for name, s in PAPER_SCENARIOS.items()}


def get_scenario(name: str) -> Scenario:
    try:
        return PAPER_SCENARIOS[name]
    except KeyError:
        raise ConfigError(
            f"unknown scenario {name!r}; expected one of {', '.join(PAPER_SCENARIOS)}"
        ) from None


def default_scenario(robot: str, controller: str = "aofbsmc", *, velocity: str = "true",
                     params: str | None = None) -> Scenario:
    """The default experiment on any robot: the paper's AOFBSMC scenario (fig5 without its
    noise: fig4; for ``smo-asmc`` the paper's fig7) on ``two_link_planar``, else the per-robot
    defaults of :mod:`ofsmc.scenarios.defaults` with the ``masses`` parameterization."""
    from dataclasses import replace

    from ofsmc.control import ControllerSpec

    short = _short_name(robot)
    if robot == "two_link_planar" and params in (None, "masses"):
        if controller == "smo-asmc":  # the paper's own SMO experiment (θ = (1, 2))
            return replace(PAPER_SCENARIOS["fig7"], name=f"{short}-smo-asmc",
                           description="paper settings (Figs 7–11), smo-asmc")
        base = PAPER_SCENARIOS["fig4"]
        spec = replace(base.controller, name=controller, velocity=velocity)
        if not spec.entry.adaptive:
            spec = replace(spec, theta_hat=None)  # a fixed model: the URDF's, not θ̂(0) = 0
        return replace(base, name=f"{short}-{spec.label}", controller=spec,
                       description=f"paper settings, {spec.label}")
    spec = ControllerSpec(name=controller, velocity=velocity)
    return Scenario(
        name=f"{short}-{spec.label}", description=f"per-robot defaults, {spec.label}",
        robot=robot, params=params or "masses", controller=spec,
        reference=ReferenceSpec(kind="square", amplitude=None, offset=None), auto=True)


def _short_name(robot: str) -> str:
    """A robot's name for a scenario and its default file name: a URDF path's stem (so that
    ``ofsmc run --robot /abs/arm.urdf`` writes ``out/arm-….npz``, not beside the URDF)."""
    from pathlib import Path

    text = str(robot)
    if "/" in text or "\\" in text or text.lower().endswith((".urdf", ".xml")):
        return Path(text).stem or "robot"
    return text
