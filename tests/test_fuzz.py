"""Property-based fuzzing (hypothesis, derandomized, bounded): hostile URDFs and measurement
streams never crash ofsmc, never return NaN, and never raise anything but an ``OfsmcError``."""

from __future__ import annotations

import copy
import functools
from pathlib import Path

import numpy as np
import pytest
from conftest import URDF_DIR, get_robot
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from lxml import etree
from test_scenarios_overrides import CASES as OVERRIDE_CASES

import ofsmc
from ofsmc.control import ControllerSpec, make_controller
from ofsmc.errors import OfsmcError
from ofsmc.reference import FilteredSquareWave

SOURCES = {name: (URDF_DIR / f"{name}.urdf").read_bytes()
           for name in ("two_link_planar", "three_link_planar_vertical")}
BAD_VALUES = ("nan", "inf", "-inf", "-1", "-1e-3", "1e300", "1e7", "", "abc", "0", "0 0",
              "1 2 3 4")
FUZZ = settings(max_examples=120, deadline=None, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])


def _targets(root) -> tuple[list, list]:
    """Every (element, attribute) with a value, and every element below the root."""
    attrs, elems = [], []
    for el in root.iter():
        if not isinstance(el.tag, str) or el is root:
            continue
        elems.append(el)
        attrs.extend((el, a) for a in el.attrib)
    return attrs, elems


@st.composite
def mutated_urdf(draw) -> bytes:
    name = draw(st.sampled_from(sorted(SOURCES)))
    root = etree.fromstring(SOURCES[name])
    for _ in range(draw(st.integers(1, 3))):
        attrs, elems = _targets(root)
        kind = draw(st.sampled_from(("value", "value", "value", "remove", "duplicate")))
        if kind == "value":
            el, attr = draw(st.sampled_from(attrs))
            old = el.get(attr).split()
            bad = draw(st.sampled_from(BAD_VALUES))
            if len(old) > 1 and draw(st.booleans()):  # one entry of a vector
                old[draw(st.integers(0, len(old) - 1))] = bad or "0"
                bad = " ".join(old)
            el.set(attr, bad)
        else:
            el = draw(st.sampled_from(elems))
            parent = el.getparent()
            if kind == "remove":
                parent.remove(el)
            else:
                parent.insert(parent.index(el), copy.deepcopy(el))
    return etree.tostring(root, xml_declaration=True, encoding="utf-8")


def _check_identities(robot: ofsmc.Robot, rng: np.random.Generator) -> None:
    q = robot.random_configuration(rng)
    v, vr, ar = rng.standard_normal((3, robot.nv))
    M = robot.mass_matrix(q)
    tau = M @ ar + robot.coriolis_matrix(q, v) @ vr + robot.gravity(q)
    Y = robot.regressor(q, v, vr, ar)
    assert np.all(np.isfinite(M)) and np.all(np.isfinite(tau)) and np.all(np.isfinite(Y))
    np.testing.assert_allclose(M, M.T, rtol=1e-12, atol=1e-12 * np.abs(M).max())
    assert np.linalg.eigvalsh(M).min() > 0
    scale = max(1.0, float(np.abs(tau).max()))
    np.testing.assert_allclose(Y @ robot.theta, tau, rtol=0, atol=1e-8 * scale)


@FUZZ
@given(text=mutated_urdf(), params=st.sampled_from(("full", "masses", "base")))
def test_a_mutated_urdf_loads_and_passes_the_identities_or_is_refused(
        text, params, tmp_path_factory):
    path = tmp_path_factory.mktemp("fuzz") / "robot.urdf"
    path.write_bytes(text)
    try:
        robot = ofsmc.load_robot(path, params=params)
    except OfsmcError:
        return
    _check_identities(robot, np.random.default_rng(0))


SAMPLE_VALUES = st.one_of(
    st.floats(-3.0, 3.0),
    st.sampled_from([np.nan, np.inf, -np.inf, 1e300, -1e300, 1e4, 0.0]),
)


@st.composite
def measurement_stream(draw):
    n = draw(st.integers(1, 25))
    out, t = [], 0.0
    for _ in range(n):
        dt = draw(st.sampled_from([1e-3, 1e-3, 1e-3, 0.0, -1e-3, 5e-3, np.nan]))
        t = t + dt
        q = [draw(SAMPLE_VALUES) for _ in range(2)]
        v = [draw(SAMPLE_VALUES) for _ in range(2)]
        shape = draw(st.sampled_from(["ok"] * 8 + ["short", "long", "matrix"]))
        if shape == "short":
            q = q[:1]
        elif shape == "long":
            q = [*q, 0.0]
        elif shape == "matrix":
            q = [q]
        out.append((t, q, v))
    return out


@FUZZ
@given(name=st.sampled_from(("smc", "asmc", "ofbsmc", "aofbsmc", "smo-asmc", "ct")),
       velocity=st.sampled_from(("true", "difference", "levant")),
       stream=measurement_stream())
def test_any_measurement_stream_gives_finite_torque_or_an_ofsmc_error(name, velocity, stream):
    if velocity != "true" and name not in ("smc", "asmc", "ct"):
        velocity = "true"
    robot = get_robot("two_link_planar", "masses")
    ctl = make_controller(ControllerSpec(name=name, velocity=velocity), robot,
                          FilteredSquareWave(2), 1e-3)
    ctl.reset(np.zeros(2))
    for t, q, v in stream:
        try:
            tau = ctl.step(t, q, v if ctl.needs_velocity else None)
        except OfsmcError:
            continue
        assert tau.shape == (2,) and np.all(np.isfinite(tau))
        assert np.all(np.abs(tau) <= ctl.limit.tau_max)
    # after whatever came, a good sample still gives a finite torque
    last = max([s[0] for s in stream if np.isfinite(s[0])] + [0.0])
    tau = ctl.step(last + 1.0, np.zeros(2), np.zeros(2) if ctl.needs_velocity else None)
    assert np.all(np.isfinite(tau))


@pytest.mark.parametrize("name", ["two_link_planar", "three_link_planar_vertical"])
def test_the_unmutated_sources_pass(name, tmp_path: Path) -> None:
    path = tmp_path / "robot.urdf"
    path.write_bytes(SOURCES[name])
    _check_identities(ofsmc.load_robot(path), np.random.default_rng(1))


# ---------------------------------------------------------------- the newer surfaces

CELLS = ("nan", "inf", "-inf", "", "abc", "1e300", "0", "-1", "1,2", '"', "\x00", " ")


@st.composite
def mutated_csv(draw) -> str:
    """A short two-link log, its cells, rows and header mutated."""
    lines = list(_clean_csv())
    for _ in range(draw(st.integers(1, 4))):
        kind = draw(st.sampled_from(("cell", "cell", "drop", "repeat", "header", "cut")))
        k = draw(st.integers(0, len(lines) - 1))
        if kind == "cell":
            cells = lines[k].split(",")
            cells[draw(st.integers(0, len(cells) - 1))] = draw(st.sampled_from(CELLS))
            lines[k] = ",".join(cells)
        elif kind == "drop" and len(lines) > 1:
            del lines[k]
        elif kind == "repeat":
            lines.insert(k, lines[k])
        elif kind == "header":
            lines[0] = draw(st.sampled_from(("", "t,q_a,q_b,tau_a,tau_b", lines[1])))
        else:
            lines[k] = lines[k][: draw(st.integers(0, len(lines[k])))]
    return "\n".join(lines) + "\n"


@functools.cache
def _clean_csv() -> tuple[str, ...]:
    from conftest import inverse_dynamics_csv

    robot = get_robot("two_link_planar", "base")
    import tempfile

    with tempfile.TemporaryDirectory() as folder:
        path = inverse_dynamics_csv(robot, Path(folder) / "c.csv", seconds=3.0)
        return tuple(path.read_text().splitlines())


@settings(FUZZ, max_examples=60)
@given(text=mutated_csv())
def test_a_mutated_log_is_identified_or_refused(text, tmp_path_factory):
    from ofsmc.ident import identify

    path = tmp_path_factory.mktemp("log") / "log.csv"
    path.write_text(text)
    try:
        ident = identify([path], get_robot("two_link_planar", "base"), held=False)
    except OfsmcError:
        return
    assert np.all(np.isfinite(ident.theta)) and np.all(np.isfinite(ident.std))


JSON_VALUES = (None, "x", [], [float("nan")], [1e300], {}, True, 99, -1, [1.0] * 3,
               [1.0] * 500, [[1.0]], "NaN")


@settings(FUZZ, max_examples=80)
@given(field=st.sampled_from(("format", "version", "robot", "theta", "pi", "names",
                              "joint_names", "kinematics", "joint_terms")),
       value=st.sampled_from(JSON_VALUES), drop=st.booleans())
def test_a_mutated_parameters_file_loads_or_is_refused(field, value, drop, tmp_path_factory):
    import json

    data = dict(_params())
    if drop:
        data.pop(field, None)
    else:
        data[field] = value
    path = tmp_path_factory.mktemp("p") / "p.json"
    path.write_text(json.dumps(data))
    try:
        robot = ofsmc.load_robot("two_link_planar", params="full", theta=path)
    except OfsmcError:
        return
    assert np.all(np.isfinite(robot.theta))


@functools.cache
def _params() -> dict:
    import tempfile

    from conftest import inverse_dynamics_csv

    from ofsmc.ident import identify

    robot = get_robot("two_link_planar", "base")
    with tempfile.TemporaryDirectory() as folder:
        path = inverse_dynamics_csv(robot, Path(folder) / "c.csv", seconds=20.0)
        return identify([path], robot, params="full", consistent=True, held=False).to_dict()


@settings(FUZZ, max_examples=40)
@given(text=mutated_urdf())
def test_a_urdf_that_loads_builds_a_mujoco_plant_that_agrees_or_is_refused(
        text, tmp_path_factory):
    pytest.importorskip("mujoco")
    from ofsmc.sim import MujocoPlant, PlantConfig

    path = tmp_path_factory.mktemp("mj") / "robot.urdf"
    path.write_bytes(text)
    try:
        robot = ofsmc.load_robot(path, params="full")
    except OfsmcError:
        return
    try:
        plant = MujocoPlant(robot, PlantConfig(engine="mujoco"), 1e-3)
    except OfsmcError:
        return
    assert max(plant.agreement.values()) < 1e-9


SET_VALUES = ("0", "-1", "1e300", "nan", "inf", "abc", "true", "none", "1,2", "1,2,3",
              "0.5", "square", "log-det", "mujoco", "pinocchio", "")


@settings(FUZZ, max_examples=150)
@given(scenario=st.sampled_from(("fig1", "fig3", "fig4", "fig6-model-4", "fig7", "eps-0.05",
                                 "ur5:asmc", "three_link_planar_vertical:aofbsmc",
                                 "two_link_planar:smc")),
       field=st.sampled_from(sorted(OVERRIDE_CASES)),
       value=st.sampled_from(SET_VALUES))
def test_set_on_any_scenario_builds_or_is_refused(scenario, field, value):
    from ofsmc.scenarios import build, default_scenario, get_scenario, override

    if ":" in scenario:
        robot, name = scenario.split(":")
        scn = default_scenario(robot, name)
    else:
        scn = get_scenario(scenario)
    try:
        scn = override(override(scn, "sim.duration", "0.01"), field, value)
        _, ctl, _ = build(scn)
    except OfsmcError:
        return
    assert field in scn.fixed and ctl is not None
