"""Property-based fuzzing (hypothesis, derandomized, bounded): hostile URDFs and measurement
streams never crash ofsmc, never return NaN, and never raise anything but an ``OfsmcError``."""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import pytest
from conftest import get_robot
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from lxml import etree

import ofsmc
from ofsmc.control import ControllerSpec, make_controller
from ofsmc.errors import OfsmcError
from ofsmc.reference import FilteredSquareWave

URDF_DIR = Path(__file__).resolve().parents[1] / "models" / "urdf"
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
