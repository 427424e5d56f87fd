"""MuJoCo as a second plant: its reading of the URDFs against Pinocchio, its effects against
their closed forms on the Pinocchio plant, the closed loop on both engines, and the missing
extra."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys

import numpy as np
import pytest
from conftest import BUILTIN, get_robot

import ofsmc
from ofsmc.errors import ConfigError
from ofsmc.robot.model import Robot
from ofsmc.scenarios import build, default_scenario, run_scenario
from ofsmc.sim import (
    MujocoPlant,
    Plant,
    PlantConfig,
    PlantMismatchError,
    SimConfig,
    load_result,
    simulate,
)

pytest.importorskip("mujoco")

ARMS = ("panda", "ur5", "kinova", "z1")


def mujoco_plant(robot, **effects) -> MujocoPlant:
    return MujocoPlant(robot, PlantConfig(engine="mujoco", **effects), 1e-3)


@pytest.mark.parametrize("name", [*BUILTIN, *ARMS])
def test_the_build_check_agrees_with_pinocchio(name) -> None:
    plant = mujoco_plant(get_robot(name, "full"))
    # the two-link's point masses get a 1e-12 kg·m² floor in MuJoCo (it refuses zero inertia)
    tol = 1e-12 if name == "two_link_planar" else 1e-14
    assert plant.agreement["mass_matrix"] < tol and plant.agreement["bias"] < 1e-14
    assert (name == "two_link_planar") == bool(plant.inertia_floored)


def test_locks_payloads_and_other_parameters_reach_mujoco() -> None:
    """A joint locked mid-chain (and the fingers at other openings), a payload, θ ≠ the URDF's:
    MuJoCo gets the plant's arm, not the file's."""
    lock = {"panda_joint4": -1.2, "panda_finger_joint1": 0.02, "panda_finger_joint2": 0.03}
    robots = [ofsmc.load_robot("panda", lock=lock), get_robot("panda", "full").with_payload(2.0),
              get_robot("kinova", "masses").with_theta(1.3 * get_robot("kinova",
                                                                      "masses").theta),
              ofsmc.load_robot("ur5", lock={"elbow_joint": 0.7})]
    for robot in robots:
        agreement = mujoco_plant(robot).agreement
        assert max(agreement.values()) < 1e-13, robot.name


def test_a_different_reading_is_refused_naming_the_joint(monkeypatch) -> None:
    """MuJoCo given a URDF whose wrist axis differs from the one Pinocchio read: the check
    names that joint (the first, in chain order, whose world axis or anchor differs)."""
    from ofsmc.sim import mujoco_plant as mp

    strip = mp._strip

    def tilted(text: str) -> str:
        text = strip(text)
        i = text.index('<joint name="wrist_2_joint"')
        j = text.index("</joint>", i)
        block = text[i:j]
        return text[:i] + block.replace('<axis xyz="0 0 1"', '<axis xyz="0 1 0"') + text[j:]

    monkeypatch.setattr(mp, "_strip", tilted)
    with pytest.raises(PlantMismatchError, match=r"the first joint that differs is "
                                                 r"'wrist_2_joint': world axis"):
        mujoco_plant(get_robot("ur5", "full"))


ONE_LINK = """<?xml version="1.0"?>
<robot name="one">
  <link name="base"/>
  <link name="l1">
    <!-- <visual><geometry><box size="1 1 1"/></geometry> -->
    <inertial>
      <origin xyz="0.5 0.1 0" rpy="0.3 0.2 0.1"/>
      <mass value="2"/>
      <inertia ixx="0.1" ixy="0.01" ixz="0.02" iyy="0.2" iyz="0.03" izz="0.25"/>
    </inertial>
    <visual><geometry><box size="0.1 0.1 0.1"/></geometry></visual>
  </link>
  <joint name="j1" type="revolute">
    <parent link="base"/><child link="l1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="AXIS"/>
    <limit effort="100" velocity="10" lower="-3" upper="3"/>
    <dynamics damping="0.8" friction="0.3"/>
  </joint>
</robot>
"""


@pytest.mark.parametrize("axis", ["0 0 1", "0 1 0"])
def test_mujoco_reads_a_rotated_inertial_a_vanishing_bias_and_a_commented_visual(axis, tmp_path):
    """One joint (the mismatch report's 1-DoF case), an <inertial rpy> with a full tensor, an
    axis along gravity (the bias is rounding noise) and a commented-out <visual> before a real
    one: MuJoCo's M and bias are Pinocchio's."""
    path = tmp_path / "one.urdf"
    path.write_text(ONE_LINK.replace("AXIS", axis))
    robot = ofsmc.load_robot(str(path), params="full")
    plant = mujoco_plant(robot)
    assert plant.agreement["mass_matrix"] < 1e-13 and plant.agreement["bias"] < 1e-13


def test_a_mismatch_on_a_one_joint_robot_is_reported(tmp_path, monkeypatch) -> None:
    from ofsmc.sim import mujoco_plant as mp

    path = tmp_path / "one.urdf"
    path.write_text(ONE_LINK.replace("AXIS", "0 1 0"))
    strip = mp._strip
    monkeypatch.setattr(mp, "_strip", lambda text: strip(text).replace('"0 1 0"', '"1 0 0"'))
    with pytest.raises(PlantMismatchError, match="the first joint that differs is 'j1'"):
        mujoco_plant(ofsmc.load_robot(str(path), params="full"))


def test_the_robots_joint_friction_acts_on_the_mujoco_plant(tmp_path) -> None:
    """Loaded with friction=True, both plants apply the URDF's F_v q̇ + F_c tanh(q̇/0.01):
    the same motion on either engine (without it they part by a lot), and the result says
    what acted."""
    path = tmp_path / "one.urdf"
    path.write_text(ONE_LINK.replace("AXIS", "0 1 0"))
    robot = ofsmc.load_robot(str(path), params="full", friction=True)
    pin_q = _open_loop(Plant(robot), robot)
    mj = mujoco_plant(robot)
    np.testing.assert_allclose(_open_loop(mj, robot), pin_q, atol=1e-9)
    free = ofsmc.load_robot(str(path), params="full")
    assert np.abs(_open_loop(mujoco_plant(free), free) - pin_q).max() > 1e-2
    assert mj.describe()["effects"]["damping"] == [0.8]
    assert mj.describe()["effects"]["coulomb"] == [0.3]
    with pytest.raises(ConfigError, match="would both act on the MuJoCo plant"):
        mujoco_plant(robot, damping="urdf")


def _open_loop(plant, robot, seconds=1.0):
    rng = np.random.default_rng(1)
    q, v = robot.posture(), rng.standard_normal(robot.nv)
    tau = rng.standard_normal(robot.nv)
    for _ in range(round(seconds / 1e-3)):
        q, v = plant.advance(q, v, tau, 1e-3, 1)
    return q


def test_damping_and_armature_are_the_closed_forms_on_the_pinocchio_plant() -> None:
    """MuJoCo's joint damping d is the viscous friction d q̇ of the Pinocchio plant, and its
    armature the model's armature (a diagonal added to M): the same motion to rounding, and
    neither is the motion without them."""
    robot = get_robot("panda", "full")
    d = np.asarray(robot.model.damping)
    assert np.all(d == 0.003)  # Panda's URDF <dynamics damping>
    bare = _open_loop(mujoco_plant(robot), robot)
    damped = _open_loop(mujoco_plant(robot, damping="urdf"), robot)
    np.testing.assert_allclose(damped, _open_loop(Plant(robot, friction=True), robot),
                               atol=1e-11)
    model = robot.model.copy()
    model.armature = np.full(robot.nv, 0.01)
    heavy = Robot(model, robot.source, params=robot.parameterization, lock=robot.locked)
    rotor = _open_loop(mujoco_plant(robot, armature=0.01), robot)
    np.testing.assert_allclose(rotor, _open_loop(Plant(heavy), heavy), atol=1e-11)
    assert np.abs(damped - bare).max() > 1e-3 and np.abs(rotor - bare).max() > 1e-2


@pytest.mark.parametrize("name", ["panda", "ur5", "two_link_planar"])
def test_the_closed_loop_on_both_engines_agrees(name) -> None:
    """AOFBSMC under the paper's noise, 2 s: the fused loop on the Pinocchio model and the
    controller's step on MuJoCo give the same motion to 1e-9 rad (measured ~1e-15)."""
    from ofsmc.scenarios import PAPER_NOISE

    scn = dataclasses.replace(default_scenario(name, "aofbsmc"),
                              sim=SimConfig(duration=2.0, noise=PAPER_NOISE, seed=3))
    a = run_scenario(scn, design=False)
    b = run_scenario(dataclasses.replace(scn, plant=PlantConfig(engine="mujoco")), design=False)
    assert (a.meta["path"], b.meta["path"]) == ("compiled", "step")
    assert b.meta["plant"]["engine"] == "mujoco" and b.meta["plant"]["version"]
    assert a.status == b.status == "ok"
    assert np.abs(a.signals["q"] - b.signals["q"]).max() < 1e-9


def test_adapting_the_friction_columns_recovers_from_damping() -> None:
    """On MuJoCo with Panda's URDF damping, ASMC tracks worse than on the model it knows; with
    the joints' friction columns in θ (started at zero), adaptation brings the error down."""
    def rms(plant, columns=False):
        scn = default_scenario("panda", "asmc")
        scn = dataclasses.replace(scn, plant=plant,
                                  sim=dataclasses.replace(scn.sim, duration=3.0))
        if columns:
            scn = dataclasses.replace(scn, friction=True)
            _, ctl, _ = build(scn)
            theta = ctl.theta0.copy()
            theta[ctl.robot.parameterization.inertial_size:] = 0.0
            scn = dataclasses.replace(scn, controller=dataclasses.replace(
                scn.controller, theta_hat=tuple(theta)))
        res = run_scenario(scn, design=False)
        assert res.status == "ok"
        return float(np.max(res.metrics()["rms_error_after"]))

    damped = PlantConfig(engine="mujoco", damping="urdf")
    # with the friction columns (friction=True) the plant applies the URDF's friction itself
    known, unmodelled = rms(PlantConfig()), rms(damped)
    adapted = rms(PlantConfig(engine="mujoco"), columns=True)
    assert unmodelled > 2 * known
    assert adapted < 0.5 * unmodelled


def test_results_record_the_plant_and_load_back(tmp_path) -> None:
    plant_robot, ctl, _ = build(default_scenario("ur5", "smc"))
    res = simulate(plant_robot, ctl, SimConfig(duration=0.2),
                   plant=PlantConfig(engine="mujoco", armature=(0.01,) * 6, frictionloss=0.1))
    path = res.save(tmp_path / "run.npz")
    meta = load_result(path).meta["plant"]
    assert meta["engine"] == "mujoco" and meta["integrator"] == "RK4"
    assert meta["effects"]["armature"] == [0.01] * 6
    assert meta["effects"]["frictionloss"] == [0.1] * 6
    assert meta["config"]["engine"] == "mujoco"
    from ofsmc.viz.replay import write_html

    html = write_html(load_result(path), tmp_path / "replay.html", fps=10)
    assert html.stat().st_size > 100_000  # the replay works on a MuJoCo-plant result


def test_plant_options_are_checked() -> None:
    with pytest.raises(ConfigError, match="plant engine 'bullet' is unknown"):
        PlantConfig(engine="bullet")
    with pytest.raises(ConfigError, match="MuJoCo's effects: use engine='mujoco'"):
        PlantConfig(damping=0.1)
    with pytest.raises(ConfigError, match=r"plant.armature='urdf': expected a value ≥ 0"):
        PlantConfig(engine="mujoco", armature="urdf")
    with pytest.raises(ConfigError, match="expected finite values ≥ 0"):
        PlantConfig(engine="mujoco", damping=-1.0)
    plant_robot, ctl, sim = build(default_scenario("panda", "smc"))
    with pytest.raises(ConfigError, match="fused loop integrates the Pinocchio model"):
        simulate(plant_robot, ctl, dataclasses.replace(sim, duration=0.01, path="compiled"),
                 plant="mujoco")


def test_without_mujoco_the_message_says_how_to_install_it(tmp_path) -> None:
    """A process where ``import mujoco`` fails: run, bench and the API all say what to do."""
    code = (
        "import sys; sys.modules['mujoco'] = None\n"
        "from ofsmc.cli import main\n"
        "sys.exit(main(sys.argv[1:]))\n"
    )
    for args in (["run", "--robot", "panda", "--plant", "mujoco", "--duration", "0.01",
                  "--out", str(tmp_path / "r.npz")],
                 ["bench", "--robots", "ur5", "--controllers", "smc", "--plants",
                  "pinocchio,mujoco", "--duration", "0.01", "--cache", "none"]):
        out = subprocess.run([sys.executable, "-c", code, *args], capture_output=True,
                             text=True, timeout=120)
        assert out.returncode == 2, out.stderr
        assert "pip install 'ofsmc[mujoco]'" in out.stderr and "Traceback" not in out.stderr


def test_bench_has_a_row_per_plant(tmp_path) -> None:
    from ofsmc.cli import main

    out = subprocess.run(
        [sys.executable, "-m", "ofsmc", "bench", "--robots", "ur5", "--controllers", "smc,ct",
         "--plants", "pinocchio,mujoco", "--duration", "0.3", "--noise", "0", "--cache", "none",
         "--json"], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    rows = json.loads(out.stdout)
    assert [(r["plant"], r["controller"]) for r in rows] == [
        ("pinocchio", "smc"), ("pinocchio", "ct"), ("mujoco", "smc"), ("mujoco", "ct")]
    for a, b in zip(rows[:2], rows[2:], strict=True):
        assert a["rms_error"] == pytest.approx(b["rms_error"], rel=1e-9)
    assert main is not None
