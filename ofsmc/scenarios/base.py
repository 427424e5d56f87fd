"""Experiments as data: a :class:`Scenario` names a robot, a reference, a controller, the plant's
true parameters and the simulation settings; :func:`~ofsmc.scenarios.run_scenario` turns it into a
result.

Any field can be overridden by a dotted path (``controller.observer.epsilon=0.05``), which is
how the CLI's ``--set`` works.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import types
import typing
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ofsmc.control import ControllerSpec, make_controller
from ofsmc.errors import ConfigError
from ofsmc.reference import FilteredSquareWave, MinimumJerk, Reference, Sinusoid, SumOfSines
from ofsmc.sim import PlantConfig, Result, SimConfig, simulate

__all__ = ["ReferenceSpec", "Scenario", "build", "override", "run_scenario", "scenario_robot"]

log = logging.getLogger(__name__)


REFERENCE_KINDS = ("square", "sine", "minjerk", "exciting", "excitation")


@dataclass(frozen=True)
class ReferenceSpec:
    """A reference as data.

    Attributes:
        kind: ``square`` (filtered square wave), ``sine``, ``minjerk``, ``exciting`` (a sum
            of sines per joint, :class:`~ofsmc.reference.SumOfSines`, base ``frequency``) or
            ``excitation`` (the Fourier series optimized for identification on the robot,
            :func:`ofsmc.ident.excitation_trajectory`; amplitude and offset unused);
            ``auto`` lets the robot's defaults choose amplitude and offset (see
            :mod:`ofsmc.scenarios.defaults`).
        amplitude, offset: [rad] scalar or per joint (``None``: robot default).
        period, omega_n: of the square wave [s], [rad/s].
        frequency: of the sine [Hz]. move_time: of the minimum-jerk move [s].
    """

    kind: str = "square"
    amplitude: float | tuple[float, ...] | None = 1.0
    offset: float | tuple[float, ...] | None = 0.0
    period: float = 8.0
    omega_n: float = 2.0
    frequency: float = 0.25
    move_time: float = 2.0

    def __post_init__(self) -> None:
        if self.kind not in REFERENCE_KINDS:
            raise ConfigError(f"reference kind {self.kind!r} must be one of "
                              f"{', '.join(REFERENCE_KINDS)}")

    def build(self, nv: int, amplitude: Any, offset: Any) -> Reference:
        amp = amplitude if self.amplitude is None else self.amplitude
        off = offset if self.offset is None else self.offset
        if self.kind == "square":
            return FilteredSquareWave(nv, amplitude=amp, period=self.period,
                                      omega_n=self.omega_n, offset=off)
        if self.kind == "sine":
            return Sinusoid(nv, amplitude=amp, frequency=self.frequency, offset=off)
        if self.kind == "exciting":
            return SumOfSines(nv, amplitude=amp, frequency=self.frequency, offset=off)
        if self.kind == "excitation":
            raise ConfigError("the excitation reference is built on a robot: "
                              "ofsmc.ident.excitation_trajectory(robot)")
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
        theta_hat_guess: ``"box"`` starts from a wrong but physical guess: half of every
            body's mass as a uniform cube at its centre of mass
            (:func:`~ofsmc.robot.pseudo_inertia.box_guess`).
        payload: extra mass [kg] on the last body of the plant only (unknown to the model).
        auto: ``True`` scales gains, adaptation and reference to the robot (the per-robot
            defaults); the paper's scenarios pin everything instead.
        lock: joints to lock, each ``"name"`` (at the SRDF posture or 0) or ``"name=value"``
            [rad or m]; ``None`` takes the robot's default (Panda's fingers), ``()`` none.
        friction, armature: add the joints' friction / armature columns to θ (the plant then
            applies its joint friction, see :class:`~ofsmc.sim.Plant`).
        repair_inertia: load bodies with non-physical inertia by moving each to the nearest
            physical one (reported), instead of refusing the URDF.
        plant: the engine integrating the plant and the effects it adds
            (:class:`~ofsmc.sim.PlantConfig`: ``plant.engine=mujoco``, ``plant.damping=urdf``).
        fixed: the dotted paths the user set (:func:`override` records them): the per-robot
            defaults never replace them, and one that cannot apply to this scenario (a gain
            the controller does not have, the period of a sine) is refused by :func:`build`.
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
    theta_hat_guess: str | None = None
    payload: float = 0.0
    auto: bool = False
    lock: tuple[str, ...] | None = None
    friction: bool = False
    armature: bool = False
    repair_inertia: bool = False
    plant: PlantConfig = field(default_factory=PlantConfig)
    fixed: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        from ofsmc.robot.params import PARAMETERIZATIONS

        if isinstance(self.fixed, str) or not all(isinstance(x, str) for x in self.fixed):
            raise ConfigError(f"fixed={self.fixed!r} must be a tuple of dotted field paths")
        object.__setattr__(self, "fixed", tuple(self.fixed))

        for name in ("name", "robot", "params"):
            if not isinstance(getattr(self, name), str) or not getattr(self, name):
                raise ConfigError(f"{name}={getattr(self, name)!r} must be a non-empty text")
        if self.params not in PARAMETERIZATIONS:
            raise ConfigError(f"params={self.params!r} is unknown; expected one of "
                              f"{', '.join(PARAMETERIZATIONS)}")
        for name in ("auto", "friction", "armature", "repair_inertia"):
            if not isinstance(getattr(self, name), bool):
                raise ConfigError(f"{name}={getattr(self, name)!r} must be true or false")
        if not (isinstance(self.payload, int | float) and math.isfinite(self.payload)
                and self.payload >= 0):
            raise ConfigError(f"payload={self.payload!r} must be a mass ≥ 0 [kg]")
        if self.theta_hat_guess not in (None, "box"):
            raise ConfigError(f"theta_hat_guess={self.theta_hat_guess!r}: expected 'box' or "
                              "none")
        if self.theta_hat_guess is not None and self.theta_hat_factor is not None:
            raise ConfigError("theta_hat_guess and theta_hat_factor both set θ̂(0): give one")
        f = self.theta_hat_factor
        if f is not None and not (isinstance(f, int | float) and math.isfinite(f) and f > 0):
            raise ConfigError(f"theta_hat_factor={f!r} must be > 0 (θ̂(0) = factor · θ)")
        if self.lock is not None:
            if isinstance(self.lock, str):
                object.__setattr__(self, "lock", tuple(
                    x.strip() for x in self.lock.split(",") if x.strip()))
            lock_map(self.lock)  # checks the syntax

    def lock_argument(self) -> list[str] | dict[str, float] | None:
        """The ``lock`` argument of :func:`~ofsmc.robot.load_robot` this scenario describes."""
        return None if self.lock is None else lock_map(self.lock)

    def to_dict(self) -> dict[str, Any]:
        from ofsmc._json import json_plain

        return json_plain(dataclasses.asdict(self))

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Scenario:
        """The scenario :meth:`~ofsmc.scenarios.Scenario.to_dict` wrote (a result's
        ``meta["scenario"]``): every nested
        settings object rebuilt and validated, lists back to tuples.

        Raises:
            ConfigError: a field this ofsmc does not have, or a value its rule refuses.
        """
        return _from_dict(cls, data, "scenario")


def _from_dict(cls, data: Any, where: str) -> Any:
    if not isinstance(data, dict):
        raise ConfigError(f"{where}: expected a mapping of {cls.__name__}'s fields, got "
                          f"{type(data).__name__}")
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - names)
    if unknown:
        raise ConfigError(f"{where}: {cls.__name__} has no field {', '.join(unknown)} (a "
                          "scenario written by another ofsmc version?)")
    kwargs = {}
    for name, value in data.items():
        inner = [t for t in (typing.get_args(hints[name]) or (hints[name],))
                 if dataclasses.is_dataclass(t)]
        if isinstance(value, dict) and inner:
            kwargs[name] = _from_dict(inner[0], value, f"{where}.{name}")
        else:
            kwargs[name] = _tuples(value)
    return cls(**kwargs)


def _tuples(value: Any) -> Any:
    return tuple(_tuples(v) for v in value) if isinstance(value, list) else value


def lock_map(items) -> list[str] | dict[str, float]:
    """``("j1", "j2=0.3")`` → the ``lock`` argument of :func:`~ofsmc.robot.load_robot` (a list of
    names
    when no position is given, else a mapping with 0 for the names without one... the SRDF
    posture is used for bare names only when no item gives a value).

    Raises:
        ConfigError: an item is not ``name`` or ``name=number``.
    """
    names, values = [], {}
    for item in items:
        if not isinstance(item, str):
            raise ConfigError(f"lock item {item!r}: expected 'joint' or 'joint=position'")
        name, sep, value = item.partition("=")
        name = name.strip()
        if not name:
            raise ConfigError(f"lock item {item!r}: expected 'joint' or 'joint=position'")
        if sep:
            try:
                x = float(value)
            except ValueError:
                raise ConfigError(f"lock item {item!r}: position {value!r} is not a number "
                                  "[rad or m]") from None
            if not math.isfinite(x):
                raise ConfigError(f"lock item {item!r}: position must be finite")
            values[name] = x
        else:
            names.append(name)
    if not values:
        return names
    return {**dict.fromkeys(names, None), **values}  # type: ignore[dict-item]


def override(obj: Any, path: str, value: Any) -> Any:
    """A copy of the (nested, frozen) dataclass ``obj`` with the field at dotted ``path`` set.

    On a :class:`Scenario` the path is recorded in its ``fixed`` fields: what the user sets
    wins over the per-robot defaults, and is refused by :func:`build` if it cannot apply.
    A ``str`` value is parsed against the field's declared type (``parse_field``), so
    ``sim.duration=abc`` or ``auto=maybe`` are refused with the field, the value and what was
    expected; the new object is validated by its own ``__post_init__``.

    Raises:
        ConfigError: the path names no field (the message lists the fields there), the value
            does not parse as the field's type, or it breaks the field's rule.
    """
    if isinstance(obj, Scenario):
        if path.partition(".")[0] == "fixed":
            raise ConfigError("fixed is the record of what was set; set the fields themselves")
        out = _override(obj, path, value)
        return dataclasses.replace(out, fixed=tuple(dict.fromkeys((*obj.fixed, path))))
    return _override(obj, path, value)


def _override(obj: Any, path: str, value: Any) -> Any:
    head, _, rest = path.partition(".")
    if not dataclasses.is_dataclass(obj):
        raise ConfigError(f"cannot set {path!r}: {type(obj).__name__} has no fields")
    names = [f.name for f in dataclasses.fields(obj) if not f.name.startswith("_")]
    if head not in names:
        raise ConfigError(f"no field {head!r} in {type(obj).__name__}; expected one of "
                          f"{', '.join(names)}")
    if rest:
        return dataclasses.replace(obj, **{head: _override(getattr(obj, head), rest, value)})
    hint = typing.get_type_hints(type(obj))[head]
    if isinstance(value, str):
        value = parse_field(head, value, hint)
    try:
        return dataclasses.replace(obj, **{head: value})
    except ConfigError:
        raise
    except (TypeError, ValueError) as err:
        raise ConfigError(f"{head}={value!r} is not accepted: {err}") from None


def _type_name(hint: Any) -> str:
    if hint is type(None):
        return "none"
    if hint is bool:
        return "true or false"
    if hint is int:
        return "a whole number"
    if hint is float:
        return "a number"
    if hint is str:
        return "text"
    origin = typing.get_origin(hint)
    if origin is tuple:
        return "comma-separated numbers"
    if origin in (typing.Union, types.UnionType):
        return " or ".join(_type_name(a) for a in typing.get_args(hint))
    return getattr(hint, "__name__", str(hint))


def _parse_as(text: str, hint: Any) -> Any:
    """Parse ``text`` as ``hint``; raise ``ValueError`` if it is not one."""
    low = text.strip().lower()
    if hint is type(None):
        if low in ("none", "null"):
            return None
        raise ValueError
    if hint is bool:
        if low in ("true", "yes", "on", "1"):
            return True
        if low in ("false", "no", "off", "0"):
            return False
        raise ValueError
    if hint is int:
        return int(low)
    if hint is float:
        return float(low)
    if hint is str:
        return text
    origin = typing.get_origin(hint)
    if origin is tuple:
        args = typing.get_args(hint)
        item = args[0] if args else float
        parts = [p for p in low.split(",") if p.strip()]
        if not parts:
            raise ValueError
        return tuple(_parse_as(p, item) for p in parts)
    if origin in (typing.Union, types.UnionType):
        # none first, then scalars before lists, text last
        args = sorted(typing.get_args(hint), key=lambda a: (
            0 if a is type(None) else 1 if a in (bool, int, float) else
            2 if typing.get_origin(a) is tuple else 3))
        for arg in args:
            try:
                return _parse_as(text, arg)
            except ValueError:
                continue
        raise ValueError
    raise ValueError


def parse_field(name: str, text: str, hint: Any) -> Any:
    """Parse the ``--set`` text of field ``name`` against its type ``hint``.

    Raises:
        ConfigError: naming the field, the value and what was expected.
    """
    if dataclasses.is_dataclass(hint):
        fields = ", ".join(f.name for f in dataclasses.fields(hint) if not f.name.startswith("_"))
        extra = " (or use --noise paper|none|SIGMA_Q,SIGMA_TAU)" if name == "noise" else ""
        raise ConfigError(f"{name}={text!r}: {name} is a group of fields ({fields}); set one "
                          f"of them, e.g. {name}.{fields.split(', ')[0]}=...{extra}")
    try:
        return _parse_as(text, hint)
    except ValueError:
        raise ConfigError(f"{name}={text!r}: expected {_type_name(hint)}") from None


def parse_value(text: str) -> Any:
    """A ``--set`` value without a known field type: numbers, lists (``1,2``), booleans,
    ``none``, ``inf``, text."""
    return _parse_as(text, int | float | bool | tuple[float, ...] | None | str)


_ROBOTS: dict[tuple, Any] = {}


def scenario_robot(scn: Scenario):
    """The scenario's robot (its parameterization, locks and joint terms), loaded once per
    process: a sweep runs many rows on one robot, and the load (with the compiled tree's check
    against Pinocchio) costs tens of milliseconds. Keyed on the URDF's path, size and
    modification time, so an edited file is loaded again; robots are never mutated (the plant's
    truth and the estimates are copies, :meth:`~ofsmc.robot.Robot.with_theta`)."""
    from ofsmc.robot import load_robot
    from ofsmc.robot.sources import resolve_source

    src = resolve_source(scn.robot, ())
    try:
        st = src.urdf.stat()
        ident = (str(src.urdf), st.st_size, st.st_mtime_ns)
    except OSError:
        ident = (str(src.urdf), None, None)
    lock = scn.lock_argument()
    key = (ident, scn.params, None if lock is None else repr(lock), scn.friction, scn.armature,
           scn.repair_inertia)
    robot = _ROBOTS.get(key)
    if robot is None:
        robot = load_robot(scn.robot, params=scn.params, lock=lock, friction=scn.friction,
                           armature=scn.armature,
                           inertia="repair" if scn.repair_inertia else "check")
        if len(_ROBOTS) >= 32:
            _ROBOTS.clear()
        _ROBOTS[key] = robot
    return robot


#: the reference fields each kind reads (besides ``kind``)
REFERENCE_FIELDS = {"square": ("amplitude", "offset", "period", "omega_n"),
                    "sine": ("amplitude", "offset", "frequency"),
                    "exciting": ("amplitude", "offset", "frequency"),
                    "minjerk": ("amplitude", "offset", "move_time"),
                    "excitation": ()}


def _covers(path: str, settings) -> bool:
    return any(path == s or path.startswith(s + ".") or s.startswith(path + ".")
               for s in settings)


def check_settings(scn: Scenario) -> None:
    """Refuse every path in ``scn.fixed`` that cannot change this scenario's run.

    Raises:
        ConfigError: naming the setting and why it does not apply.
    """
    from ofsmc.control.factory import spec_settings

    spec = scn.controller
    for path in scn.fixed:
        group, _, rest = path.partition(".")
        if group == "controller" and rest:
            settings = spec_settings(spec)
            if not _covers(rest, settings):
                a = spec.adaptation
                if rest.startswith("adaptation.") and _covers("adaptation", settings):
                    box = rest in ("adaptation.lower", "adaptation.upper", "adaptation.delta")
                    why = f"the {a.law} law" + (" without projection" if box and a.law in (
                        "gradient", "composite") else "") + " does not use it"
                elif spec.entry.state_feedback and rest.split(".")[0] in ("levant", "observer"):
                    why = f"{spec.name} with velocity={spec.velocity} does not use it"
                else:
                    why = f"{spec.label} does not use it"
                raise ConfigError(f"{path} cannot apply: {why} (it reads "
                                  f"{', '.join(settings)})")
        elif group == "reference" and rest and rest != "kind":
            kind = scn.reference.kind
            # the per-robot default amplitude reads omega_n, when it is used
            auto_amplitude = scn.auto and kind != "excitation" and scn.reference.amplitude is None
            used = tuple(dict.fromkeys(REFERENCE_FIELDS[kind] + (("omega_n",) if auto_amplitude
                                                                 else ())))
            if rest not in used:
                raise ConfigError(f"{path} cannot apply to the {kind} reference (it reads "
                                  f"{', '.join(used) or 'nothing: it is built on the robot'})")
    if "controller.theta_hat" in scn.fixed and (scn.theta_hat_factor is not None
                                                or scn.theta_hat_guess is not None):
        other = "theta_hat_factor" if scn.theta_hat_factor is not None else "theta_hat_guess"
        raise ConfigError(f"controller.theta_hat (--theta-hat) and {other} both set θ̂(0): "
                          "give one")


def build(scn: Scenario):
    """Load the robots and build ``(plant, controller, sim_config)`` for a scenario.

    Raises:
        ConfigError: a setting the user fixed cannot apply (``check_settings``).
    """
    from ofsmc.scenarios.defaults import auto_spec

    check_settings(scn)
    model = scenario_robot(scn)
    theta_true = model.theta if scn.theta_true is None else _with_joint_terms(
        model, scn.theta_true)
    plant = model.with_theta(theta_true) if scn.theta_true is not None else model
    if scn.payload:
        plant = plant.with_payload(scn.payload)
    spec, amplitude, offset = (scn.controller, 1.0, 0.0)
    if scn.auto:
        keep = [p.partition(".")[2] for p in scn.fixed if p.startswith("controller.")]
        spec, amplitude, offset = auto_spec(model, scn.controller, scn.reference, keep=keep)
    if spec.theta_hat is not None:
        spec = dataclasses.replace(spec, theta_hat=tuple(_with_joint_terms(model,
                                                                           spec.theta_hat)))
    if scn.theta_hat_factor is not None:
        spec = dataclasses.replace(spec, theta_hat=tuple(scn.theta_hat_factor * theta_true))
    if scn.theta_hat_guess == "box":
        from ofsmc.robot.pseudo_inertia import box_guess

        spec = dataclasses.replace(spec, theta_hat=tuple(box_guess(plant)))
    if scn.reference.kind == "excitation":
        reference = _excitation(model)
    else:
        if scn.reference.kind == "exciting" and scn.reference.amplitude is None:
            # the per-robot amplitude keeps the sum of sines at half the velocity limit too
            # (the square wave's rule; its sines can peak together)
            vmax = np.where(np.isfinite(model.velocity_limit), model.velocity_limit, np.inf)
            amplitude = np.minimum(amplitude, 0.5 * vmax / SumOfSines.speed_per_amplitude(
                model.nv, scn.reference.frequency))
        reference = scn.reference.build(model.nv, amplitude, offset)
    # the controller's model carries the structure; θ̂ comes from the spec (default: the URDF's)
    controller = make_controller(spec, model, reference, scn.sim.dt)
    return plant, controller, scn.sim


def _with_joint_terms(model, values) -> np.ndarray:
    """A θ given for the inertial parameters only (the paper's scenarios give masses) on a
    robot whose θ also has joint terms (``friction``, ``armature``): those terms get the
    robot's own values (the URDF's). A θ of the full size is taken as it is."""
    theta = np.asarray(values, dtype=float)
    par = model.parameterization
    if theta.ndim == 1 and theta.size == par.inertial_size < par.size:
        theta = np.concatenate([theta, model.theta[par.inertial_size:]])
    return theta


_EXCITATIONS: dict[tuple, Any] = {}


def _excitation(model):
    """The robot's optimized excitation trajectory, computed once per process (~1–2 s) for
    each robot as it is now: keyed on what the trajectory depends on (the limits, the locks,
    the kinematics and the parameterization's θ), so an edited URDF gets a new one."""
    from ofsmc.ident import excitation_trajectory

    key = (str(model.source.urdf), repr(sorted(model.locked.items())),
           tuple(np.concatenate([model.position_lower, model.position_upper,
                                 model.velocity_limit, model.effort_limit,
                                 model.kinematic_signature(), model.theta]).tolist()))
    if key not in _EXCITATIONS:
        ex = excitation_trajectory(model)
        log.info("%s: excitation trajectory, condition number %.3g (random start %.3g)",
                 model.name, ex.condition_number, ex.random_condition_number)
        _EXCITATIONS[key] = ex.reference
    return _EXCITATIONS[key]


def run_scenario(scn: Scenario, *, progress: Callable[[int, int], None] | None = None,
                 design: bool = True) -> Result:
    """Run a scenario; the result's metadata holds the scenario and the design check."""
    plant, controller, sim = build(scn)
    meta: dict[str, Any] = {"scenario": scn.to_dict(), "scenario_name": scn.name}
    entry = scn.controller.entry
    if design and entry.family == "sliding-mode":
        import warnings

        from ofsmc.control import design_check

        obs = scn.controller.observer if entry.output_feedback else None
        gains = getattr(controller, "gains", scn.controller.gains)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            report = design_check(plant, gains, controller.reference, sim.dt, obs,
                                  duration=min(sim.duration, 20.0), samples=200, warn=False)
        meta["design"] = report.as_dict()
    return simulate(plant, controller, sim, meta=meta, progress=progress, plant=scn.plant)
