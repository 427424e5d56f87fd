"""One rule for overrides: what the user sets wins over every default, on every robot, or is
refused naming it — never dropped.

Every settable leaf of :class:`~ofsmc.scenarios.Scenario` is set through ``override`` (what
``--set`` calls) on a per-robot scenario (the auto defaults in force) and must change the run;
a leaf that cannot apply is refused by name.
"""

from __future__ import annotations

import dataclasses
import re
import typing
from pathlib import Path

import numpy as np
import pytest

from ofsmc.errors import ConfigError
from ofsmc.scenarios import Scenario, build, default_scenario, override
from ofsmc.sim import simulate

ROOT = Path(__file__).resolve().parents[1]
ROBOT = "three_link_planar_vertical"  # a per-robot (auto) scenario, three joints


def leaves(cls, prefix: str = ""):
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        hint = hints[f.name]
        if dataclasses.is_dataclass(hint):
            yield from leaves(hint, f"{prefix}{f.name}.")
        else:
            yield prefix + f.name


def _base(controller: str = "asmc", **kw) -> Scenario:
    scn = default_scenario(ROBOT, controller, velocity=kw.pop("velocity", "true"))
    scn = override(scn, "sim.duration", kw.pop("duration", 0.1))
    for path, value in kw.items():
        if path.startswith("api:"):  # as a Python user builds it: not recorded in fixed
            scn = _replace(scn, path[4:].split("."), value)
        else:
            scn = override(scn, path.replace("__", "."), value)
    return scn


def _replace(obj, names, value):
    head, *rest = names
    return dataclasses.replace(obj, **{head: _replace(getattr(obj, head), rest, value)
                                       if rest else value})


def _triangle_urdf(tmp: Path) -> str:
    text = (ROOT / "models/urdf/three_link_planar_vertical.urdf").read_text()
    inertia = '<inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.227" />'
    text = re.sub(r"(<link name=\"link2\">.*?)<inertia [^>]*/>",
                  lambda m: m.group(1) + inertia, text, count=1, flags=re.S)
    path = tmp / "bad.urdf"
    path.write_text(text)
    return str(path)


#: leaf → (context: controller and settings applied first, the --set text)
#: disturbances inside the 0.1 s runs (the window's start set first: each setting is checked)
_EARLY = {"sim__disturbance__start": "0.02"}
_KICK = {"sim__disturbance__impulses": "1", "sim__disturbance__impulse": "0.01"}
CASES: dict[str, tuple[dict, str]] = {
    "name": ({}, "mine"),
    "description": ({}, "a test"),
    "robot": ({}, "two_link_planar"),
    "params": ({}, "full"),
    "reference.kind": ({}, "sine"),
    "reference.amplitude": ({}, "0.2"),
    "reference.offset": ({}, "0.1"),
    "reference.period": ({}, "0.05"),
    "reference.omega_n": ({}, "5"),
    "reference.frequency": ({"reference__kind": "sine"}, "1.5"),
    "reference.move_time": ({"reference__kind": "minjerk", "duration": 0.7}, "0.5"),
    "controller.name": ({}, "smc"),
    "controller.velocity": ({}, "difference"),
    "controller.gains.lam": ({}, "9"),
    "controller.gains.k_feedback": ({}, "3"),
    "controller.gains.k_switch": ({}, "4"),
    "controller.gains.phi": ({}, "0.1"),
    "controller.adaptation.gamma": ({}, "1000"),
    # θ = (4, 3, 2): θ̂ rises from 0.5 θ and falls from 2 θ; the projection acts outside the box
    "controller.adaptation.lower": ({"theta_hat_factor": "2"}, "8.1,6.1,4.1"),
    "controller.adaptation.upper": ({"theta_hat_factor": "0.5"}, "1.9,1.4,0.9"),
    "controller.adaptation.delta": ({"theta_hat_factor": "0.5",
                                     "controller__adaptation__upper": "1.9,1.4,0.9"}, "2"),
    # (a box set in Python, not by override: projection=false would refuse an upper it set)
    "controller.adaptation.projection": ({"theta_hat_factor": "0.5",
                                          "api:controller.adaptation.upper": (1.9, 1.4, 0.9)},
                                         "false"),
    "controller.adaptation.law": ({}, "log-det"),
    "controller.adaptation.log_det_gain": ({"controller__adaptation__law": "log-det"}, "30"),
    "controller.adaptation.prediction_bandwidth": ({"controller__adaptation__law": "composite"},
                                                   "3"),
    "controller.adaptation.prediction_weight": ({"controller__adaptation__law":
                                                 "composite-log-det"}, "5"),
    "controller.observer.H1": ({"controller": "aofbsmc"}, "3"),
    "controller.observer.H2": ({"controller": "aofbsmc"}, "3"),
    "controller.observer.epsilon": ({"controller": "aofbsmc"}, "0.02"),
    "controller.observer_model": ({"controller": "aofbsmc"}, "model"),
    "controller.theta_observer": ({"controller": "aofbsmc",
                                   "controller__observer_model": "model"}, "1,1,1"),
    "controller.theta_hat": ({}, "0.5,0.5,0.5"),
    "controller.tau_max": ({}, "1"),
    "controller.levant.L": ({"velocity": "levant"}, "5"),
    "controller.levant.lambda0": ({"velocity": "levant"}, "2"),
    "controller.levant.lambda1": ({"velocity": "levant"}, "2.5"),
    "controller.levant.substeps": ({"velocity": "levant"}, "3"),
    "controller.smo.gamma1o": ({"controller": "smo-asmc"}, "4"),
    "controller.smo.lambda1o": ({"controller": "smo-asmc"}, "0.3"),
    "controller.smo.lambda2o": ({"controller": "smo-asmc"}, "2"),
    "controller.smo.alpha1": ({"controller": "smo-asmc"}, "5"),
    "controller.smo.alpha2": ({"controller": "smo-asmc"}, "5"),
    "controller.smo.alpha3": ({"controller": "smo-asmc"}, "3"),
    "controller.smo.compensation": ({"controller": "smo-asmc"}, "off"),
    "controller.smo.model_sign": ({"controller": "smo-asmc"}, "-1"),
    "controller.smo_k_feedback": ({"controller": "smo-asmc"}, "3"),
    "controller.smo_lam": ({"controller": "smo-asmc"}, "2"),
    "controller.smo_eta": ({"controller": "smo-asmc"}, "9"),
    "controller.smo_switch": ({"controller": "smo-asmc"}, "2"),
    "controller.smo_reconstruct": ({"controller": "smo-asmc"}, "false"),
    "controller.ct_omega": ({"controller": "ct"}, "5"),
    "controller.pd_kp": ({"controller": "pd+"}, "30"),
    "controller.pd_kd": ({"controller": "pd+"}, "3"),
    "sim.duration": ({}, "0.05"),
    "sim.dt": ({}, "0.002"),
    "sim.substeps": ({}, "3"),
    "sim.seed": ({"sim__noise__sigma_q": "1e-3"}, "7"),
    "sim.noise.sigma_q": ({}, "1e-3"),
    "sim.noise.sigma_tau": ({}, "0.5"),
    "sim.noise.counts_per_rev": ({}, "4096"),
    "sim.noise.delay": ({}, "2"),
    "sim.q0": ({}, "0.1,0.1,0.1"),
    "sim.v0": ({}, "0.1,0.1,0.1"),
    "sim.max_position": ({}, "0.01"),
    "sim.max_velocity": ({"sim__v0": "0.1,0.1,0.1"}, "0.05"),
    "sim.max_log_bytes": ({}, "10"),
    "sim.path": ({}, "pinocchio"),
    "sim.integrator": ({}, "euler"),
    "sim.actuator.time_constant": ({}, "0.01"),
    "sim.actuator.rate_limit": ({}, "50"),
    "sim.disturbance.impulses": ({**_EARLY, "sim__disturbance__impulse": "0.01"}, "2"),
    "sim.disturbance.impulse": ({**_EARLY, "sim__disturbance__impulses": "1"}, "0.01"),
    "sim.disturbance.steps": ({**_EARLY, "sim__disturbance__step": "1"}, "1"),
    "sim.disturbance.step": ({**_EARLY, "sim__disturbance__steps": "1"}, "1"),
    "sim.disturbance.step_duration": ({**_EARLY, "sim__disturbance__steps": "1",
                                       "sim__disturbance__step": "1"}, "0.01"),
    "sim.disturbance.payload": ({"sim__disturbance__payload_time": "0.05"}, "1"),
    "sim.disturbance.payload_time": ({"sim__disturbance__payload": "1",
                                      "sim__disturbance__payload_time": "0.05"}, "0.02"),
    "sim.disturbance.start": ({**_EARLY, **_KICK}, "0.05"),
    "sim.disturbance.end": ({**_EARLY, **_KICK}, "0.04"),
    "theta_true": ({}, "2,2,2"),
    "theta_hat_factor": ({}, "0.5"),
    "theta_hat_guess": ({"params": "full"}, "box"),
    "payload": ({}, "1"),
    "auto": ({}, "false"),
    "lock": ({}, "joint3"),
    "friction": ({}, "true"),
    "armature": ({}, "true"),
    "repair_inertia": ({"robot": "<triangle>"}, "true"),
    "plant.engine": ({}, "mujoco"),
    "plant.damping": ({"plant__engine": "mujoco"}, "0.5"),
    "plant.armature": ({"plant__engine": "mujoco"}, "0.1"),
    "plant.frictionloss": ({"plant__engine": "mujoco"}, "0.5"),
}
#: leaves that are not settings
NOT_SETTABLE = {"fixed"}
#: leaves whose effect here is a refusal before the run (the log would not fit)
REFUSES = {"sim.max_log_bytes": "above max_log_bytes"}


def _outcome(scn: Scenario):
    """What a user sees of a run: its arrays, status and the names it carries — or the
    one-line refusal."""
    try:
        plant, controller, sim = build(scn)
        res = simulate(plant, controller, sim, plant=scn.plant,
                       meta={"scenario_name": scn.name, "scenario": scn.to_dict()})
    except ConfigError as err:
        return ("refused", str(err))
    except Exception as err:  # the repaired URDF's refusal is a RobotModelError
        return ("error", type(err).__name__)
    sig = {k: np.asarray(res.signals[k]) for k in ("q", "tau") if k in res.signals}
    return (res.status, res.t_end, sig, scn.name, scn.description)


def _same(a, b) -> bool:
    if a[0] != b[0] or len(a) != len(b):
        return False
    if a[0] in ("refused", "error"):
        return a[1] == b[1]
    if a[1] != b[1] or a[3:] != b[3:]:
        return False
    return all(x.shape == b[2][k].shape and np.array_equal(x, b[2][k]) for k, x in a[2].items())


def test_every_settable_field_is_covered():
    assert set(leaves(Scenario)) - NOT_SETTABLE == set(CASES)


@pytest.mark.parametrize("leaf", sorted(CASES))
def test_set_changes_the_run_on_a_per_robot_scenario(leaf, tmp_path):
    context, text = CASES[leaf]
    context = dict(context)
    controller = context.pop("controller", "asmc")
    if context.get("robot") == "<triangle>":
        context["robot"] = _triangle_urdf(tmp_path)
    base = _base(controller, **context)
    assert base.auto
    changed = override(base, leaf, text)
    assert leaf in changed.fixed
    before, after = _outcome(base), _outcome(changed)
    if leaf in REFUSES:
        assert after[0] == "refused" and REFUSES[leaf] in after[1], after
        return
    assert after[0] != "refused", after
    assert not _same(before, after), f"--set {leaf}={text} did not change the run"


def test_the_auto_defaults_keep_each_gain_the_user_set():
    """ofsmc run --robot ur5 --controller asmc --set controller.adaptation.gamma=1000: the
    controller gets Γ = 1000 and the robot's other defaults."""
    base = override(default_scenario("ur5", "asmc"), "sim.duration", 0.01)
    _, auto, _ = build(base)
    _, mine, _ = build(override(base, "controller.adaptation.gamma", "1000"))
    np.testing.assert_array_equal(mine.adaptation.gamma, np.full(6, 1000.0))
    assert not np.array_equal(auto.adaptation.gamma, mine.adaptation.gamma)
    _, lam, _ = build(override(base, "controller.gains.lam", "9"))
    np.testing.assert_array_equal(lam._lam, np.full(6, 9.0))
    np.testing.assert_array_equal(lam._kfb, auto._kfb)  # the robot's scaled 𝒦 kept


@pytest.mark.parametrize("controller,leaf,text,match", [
    ("asmc", "controller.smo_lam", "2", "asmc does not use it"),
    ("asmc", "controller.observer.epsilon", "0.02", "velocity=true does not use it"),
    ("asmc", "controller.levant.L", "5", "velocity=true does not use it"),
    ("asmc", "controller.adaptation.log_det_gain", "9", "gradient law does not use it"),
    ("asmc", "controller.adaptation.prediction_weight", "3", "gradient law does not use it"),
    ("asmc", "controller.adaptation.prediction_bandwidth", "3", "gradient law does not use it"),
    ("smc", "controller.adaptation.gamma", "9", "smc does not use it"),
    ("smo-asmc", "controller.adaptation.law", "log-det", "smo-asmc does not use it"),
    ("smo-asmc", "controller.gains.lam", "9", "smo-asmc does not use it"),
    ("aofbsmc", "controller.theta_observer", "1,1,1", "aofbsmc does not use it"),
    ("ct", "controller.pd_kp", "3", "ct does not use it"),
    ("asmc", "reference.frequency", "2", "square reference"),
])
def test_a_setting_that_cannot_apply_is_refused_by_name(controller, leaf, text, match):
    scn = override(_base(controller), leaf, text)
    with pytest.raises(ConfigError, match=re.escape(leaf) + ".*" + re.escape(match)):
        build(scn)


def test_the_log_det_law_has_no_box():
    scn = _base("asmc", controller__adaptation__law="log-det")
    with pytest.raises(ConfigError, match="adaptation.lower cannot apply: the log-det law"):
        build(override(scn, "controller.adaptation.lower", "0.1"))


def test_theta_hat_and_its_factor_are_not_both_taken():
    scn = override(_base(), "controller.theta_hat", "1,1,1")
    with pytest.raises(ConfigError, match="both set θ̂"):
        build(override(scn, "theta_hat_factor", "0.5"))


def test_fixed_is_a_record_not_a_setting():
    with pytest.raises(ConfigError, match="record of what was set"):
        override(_base(), "fixed", "x")


def test_the_cli_set_changes_a_ur5_run(tmp_path, capsys):
    """The reproduction: ofsmc run --robot ur5 --controller asmc --set
    controller.adaptation.gamma=1000 is no longer the run without it."""
    from conftest import cli

    from ofsmc.sim import load_result

    runs = {}
    for name, extra in (("auto", []), ("set", ["--set", "controller.adaptation.gamma=1000"])):
        code, _, err = cli(["run", "--robot", "ur5", "--controller", "asmc", "--duration",
                            "0.3", "--out", str(tmp_path / f"{name}.npz"), "--json", *extra],
                           capsys)
        assert code == 0, err
        runs[name] = load_result(tmp_path / f"{name}.npz")
    assert not np.array_equal(runs["auto"].signals["theta_hat"], runs["set"].signals["theta_hat"])
    header = runs["set"].meta["scenario"]
    assert header["controller"]["adaptation"]["gamma"] == 1000.0
    assert "controller.adaptation.gamma" in header["fixed"]
