"""Experiments as data: a :class:`Scenario` names a robot, a reference, a controller, the plant's
true parameters and the simulation settings; :func:`run_scenario` turns it into a result.

Any field can be overridden by a dotted path (``controller.observer.epsilon=0.05``), which is
how the CLI's ``--set`` works.
"""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ofsmc.control import ControllerSpec, make_controller
from ofsmc.errors import ConfigError
from ofsmc.reference import FilteredSquareWave, MinimumJerk, Reference, Sinusoid
from ofsmc.sim import Result, SimConfig, simulate

__all__ = ["ReferenceSpec", "Scenario", "build", "override", "run_scenario"]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class ReferenceSpec:
    """A reference as data.

    Attributes:
        kind: ``square`` (filtered square wave), ``sine`` or ``minjerk``; ``auto`` lets the
            robot's defaults choose amplitude and offset (see :mod:`ofsmc.scenarios.defaults`).
        amplitude, offset: [rad] scalar or per joint (``None``: robot default).
        period [s], omega_n [rad/s]: of the square wave; frequency [Hz] of the sine.
    """

    kind: str = "square"
    amplitude: float | tuple[float, ...] | None = 1.0
    offset: float | tuple[float, ...] | None = 0.0
    period: float = 8.0
    omega_n: float = 2.0
    frequency: float = 0.25
    move_time: float = 2.0

    def __post_init__(self) -> None:
        if self.kind not in ("square", "sine", "minjerk"):
            raise ConfigError(f"reference kind {self.kind!r} must be square, sine or minjerk")

    def build(self, nv: int, amplitude: Any, offset: Any) -> Reference:
        amp = amplitude if self.amplitude is None else self.amplitude
        off = offset if self.offset is None else self.offset
        if self.kind == "square":
            return FilteredSquareWave(nv, amplitude=amp, period=self.period,
                                      omega_n=self.omega_n, offset=off)
        if self.kind == "sine":
            return Sinusoid(nv, amplitude=amp, frequency=self.frequency, offset=off)
        start = np.broadcast_to(np.asarray(off, dtype=float), (nv,)).copy()
        return MinimumJerk(start, start + amp, duration=self.move_time, t0=0.5)


@dataclass(frozen=True)
class Scenario:
    """One experiment.

    Attributes:
        name, description: for listings and figures.
        robot: robot name or URDF path; params: parameterization of θ.
        reference: :class:`ReferenceSpec`.
        controller: :class:`~ofsmc.control.ControllerSpec`.
        sim: :class:`~ofsmc.sim.SimConfig`.
        theta_true: the plant's θ (default: the URDF's).
        theta_hat_factor: if set, the controller starts from θ̂(0) = factor · θ_true.
        payload: extra mass [kg] on the last body of the plant only (unknown to the model).
        auto: ``True`` scales gains, adaptation and reference to the robot (the per-robot
            defaults); the paper's scenarios pin everything instead.
    """

    name: str = "custom"
    description: str = ""
    robot: str = "two_link_planar"
    params: str = "masses"
    reference: ReferenceSpec = field(default_factory=ReferenceSpec)
    controller: ControllerSpec = field(default_factory=ControllerSpec)
    sim: SimConfig = field(default_factory=SimConfig)
    theta_true: tuple[float, ...] | None = None
    theta_hat_factor: float | None = None
    payload: float = 0.0
    auto: bool = False

    def to_dict(self) -> dict[str, Any]:
        return _plain(dataclasses.asdict(self))


def _plain(x: Any) -> Any:
    if isinstance(x, dict):
        return {k: _plain(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_plain(v) for v in x]
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, float) and not np.isfinite(x):
        return str(x)
    return x


def override(obj: Any, path: str, value: Any) -> Any:
    """A copy of the (nested, frozen) dataclass ``obj`` with the field at dotted ``path`` set.

    Raises:
        ConfigError: the path names no field (the message lists the fields there).
    """
    head, _, rest = path.partition(".")
    if not dataclasses.is_dataclass(obj):
        raise ConfigError(f"cannot set {path!r}: {type(obj).__name__} has no fields")
    names = [f.name for f in dataclasses.fields(obj) if not f.name.startswith("_")]
    if head not in names:
        raise ConfigError(f"no field {head!r} in {type(obj).__name__}; expected one of "
                          f"{', '.join(names)}")
    if rest:
        return dataclasses.replace(obj, **{head: override(getattr(obj, head), rest, value)})
    return dataclasses.replace(obj, **{head: value})


def parse_value(text: str) -> Any:
    """``--set`` values: JSON-ish numbers, lists (``1,2``), booleans, ``none``, ``inf``, text."""
    low = text.strip().lower()
    if low in ("none", "null"):
        return None
    if low in ("true", "false"):
        return low == "true"
    parts = [p.strip() for p in text.split(",")]
    try:
        nums = [float(p) for p in parts]
    except ValueError:
        return text
    if len(nums) > 1:
        return tuple(nums)
    x = nums[0]
    return int(x) if x.is_integer() and "." not in text and "e" not in low and "inf" not in low \
        else x


def build(scn: Scenario):
    """Load the robots and build ``(plant, controller, sim_config)`` for a scenario."""
    from ofsmc.robot import load_robot
    from ofsmc.scenarios.defaults import auto_spec

    model = load_robot(scn.robot, params=scn.params)
    theta_true = model.theta if scn.theta_true is None else np.asarray(scn.theta_true, float)
    plant = model.with_theta(theta_true) if scn.theta_true is not None else model
    if scn.payload:
        plant = _with_payload(plant, scn.payload)
    spec, amplitude, offset = (scn.controller, 1.0, 0.0)
    if scn.auto:
        spec, amplitude, offset = auto_spec(model, scn.controller, scn.reference)
    if scn.theta_hat_factor is not None:
        spec = dataclasses.replace(spec, theta_hat=tuple(scn.theta_hat_factor * theta_true))
    reference = scn.reference.build(model.nv, amplitude, offset)
    # the controller's model carries the structure; θ̂ comes from the spec (default: the URDF's)
    controller = make_controller(spec, model, reference, scn.sim.dt)
    return plant, controller, scn.sim


def _with_payload(robot, mass: float):
    """The plant with ``mass`` [kg] added at the last body's centre of mass."""
    import pinocchio as pin

    from ofsmc.robot.model import Robot

    model = robot.model.copy()
    j = model.njoints - 1
    inertia = model.inertias[j]
    model.inertias[j] = inertia + pin.Inertia(mass, inertia.lever, np.zeros((3, 3)))
    out = Robot(model, robot.source, params=robot.parameterization, lock=robot.locked,
                visual_factory=robot._visual_factory)
    return out


def run_scenario(scn: Scenario, *, progress: Callable[[int, int], None] | None = None,
                 design: bool = True) -> Result:
    """Run a scenario; the result's metadata holds the scenario and the design check."""
    plant, controller, sim = build(scn)
    meta: dict[str, Any] = {"scenario": scn.to_dict(), "scenario_name": scn.name}
    if design and scn.controller.name in ("ofbsmc", "aofbsmc", "smc", "asmc"):
        import warnings

        from ofsmc.control import design_check

        obs = scn.controller.observer if scn.controller.name in ("ofbsmc", "aofbsmc") else None
        gains = getattr(controller, "gains", scn.controller.gains)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            report = design_check(plant, gains, controller.reference, sim.dt, obs,
                                  duration=min(sim.duration, 20.0), samples=200, warn=False)
        meta["design"] = report.as_dict()
    return simulate(plant, controller, sim, meta=meta, progress=progress)
