"""The plant's integrators (``SimConfig.integrator``): RK4, the explicit midpoint rule and
semi-implicit Euler — their closed forms, their orders, the same arithmetic on the fused loop as
on the Pinocchio path, and MuJoCo's."""

from __future__ import annotations

import dataclasses
import itertools
import json
from pathlib import Path

import numpy as np
import pytest
from conftest import assert_one_line_error, cli

from ofsmc.errors import ConfigError
from ofsmc.robot import load_robot
from ofsmc.scenarios import default_scenario, run_scenario
from ofsmc.sim import SimConfig
from ofsmc.sim.loop import Plant

SLIDER = """<robot name="slider">
  <link name="base"/>
  <link name="cart"><inertial><origin xyz="0 0 0"/><mass value="2.0"/>
    <inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial></link>
  <joint name="x" type="prismatic"><parent link="base"/><child link="cart"/>
    <axis xyz="1 0 0"/><limit lower="-100" upper="100" effort="100" velocity="100"/></joint>
</robot>
"""


@pytest.mark.parametrize("integrator", ["rk4", "rk2", "euler"])
def test_a_constant_force_on_a_cart_in_closed_form(integrator: str, tmp_path: Path) -> None:
    """A 2 kg cart on a horizontal rail under a held 3 N: a = 1.5 m/s² exactly. RK4 and the
    midpoint rule are exact on q = q0 + v0 t + a t²/2; semi-implicit Euler is exact in v and
    leads in q by a·h·t/2 (q_N = q0 + N h v0 + a h² N(N+1)/2)."""
    path = tmp_path / "slider.urdf"
    path.write_text(SLIDER)
    plant = Plant(load_robot(str(path), params="masses"), integrator=integrator)
    q, v = np.array([0.2]), np.array([-0.4])
    h, steps, a = 1e-2, 50, 1.5
    qn, vn = q, v
    for _ in range(steps // 5):
        qn, vn = plant.advance(qn, vn, np.array([3.0]), 5 * h, 5)
    t = steps * h
    exact_q = q + v * t + 0.5 * a * t * t
    np.testing.assert_allclose(vn, v + a * t, rtol=0, atol=1e-13)
    lead = 0.5 * a * h * t if integrator == "euler" else 0.0
    np.testing.assert_allclose(qn, exact_q + lead, rtol=0, atol=1e-13)


@pytest.mark.parametrize("integrator,order", [("rk4", 4), ("rk2", 2), ("euler", 1)])
def test_each_integrator_converges_at_its_order_on_panda(integrator: str, order: int) -> None:
    """Panda from a moving state under a held torque for 0.2 s: the error against a fine RK4
    solution falls by 2^order when the step halves (the measured ratio within a factor 1.25 of
    it, at steps where rounding is far below the error)."""
    robot = load_robot("panda")
    rng = np.random.default_rng(0)
    q0 = robot.random_configuration(rng)
    v0 = rng.uniform(-1.0, 1.0, robot.nv)
    tau = rng.uniform(-5.0, 5.0, robot.nv)
    fine = Plant(robot)
    ref = fine.advance(q0, v0, tau, 0.2, 1600)[0]
    plant = Plant(robot, integrator=integrator)
    steps = (25, 50, 100) if integrator == "rk4" else (200, 400, 800)
    errors = [np.abs(plant.advance(q0, v0, tau, 0.2, n)[0] - ref).max() for n in steps]
    for e1, e2 in itertools.pairwise(errors):
        assert 2 ** order / 1.25 <= e1 / e2 <= 2 ** order * 1.25, errors


@pytest.mark.parametrize("integrator", ["rk2", "euler"])
def test_the_fused_loop_integrates_as_the_pinocchio_path(integrator: str) -> None:
    """AOFBSMC on Panda with the paper's noise, 0.5 s: the two paths' states agree to rounding
    with each integrator, and the result says which it ran."""
    from ofsmc.scenarios import PAPER_NOISE

    scn = default_scenario("panda", "aofbsmc")
    scn = dataclasses.replace(scn, sim=dataclasses.replace(
        scn.sim, duration=0.5, integrator=integrator, noise=PAPER_NOISE, seed=3))
    fused = run_scenario(scn, design=False)
    ref = run_scenario(dataclasses.replace(scn, sim=dataclasses.replace(scn.sim,
                                                                        path="pinocchio")),
                       design=False)
    assert (fused.meta["path"], ref.meta["path"]) == ("compiled", "pinocchio")
    assert fused.meta["integrator"] == ref.meta["integrator"] == integrator
    assert fused.meta["plant"]["integrator"] == ref.meta["plant"]["integrator"] != "RK4"
    np.testing.assert_allclose(fused.signals["q"], ref.signals["q"], rtol=0, atol=1e-12)
    rk4 = run_scenario(dataclasses.replace(scn, sim=dataclasses.replace(scn.sim,
                                                                        integrator="rk4")),
                       design=False)
    assert not np.array_equal(rk4.signals["q"], fused.signals["q"])


def test_an_unknown_integrator_is_refused_by_name() -> None:
    with pytest.raises(ConfigError, match="integrator='rk45' must be one of rk4, rk2, euler"):
        SimConfig(integrator="rk45")
    with pytest.raises(ConfigError, match="integrator='leapfrog'"):
        Plant(load_robot("two_link_planar"), integrator="leapfrog")


def test_mujoco_integrates_with_its_euler_and_has_no_midpoint_rule() -> None:
    pytest.importorskip("mujoco")
    from ofsmc.sim import PlantConfig

    scn = default_scenario("panda", "pd+")
    scn = dataclasses.replace(scn, plant=PlantConfig(engine="mujoco"), sim=dataclasses.replace(
        scn.sim, duration=0.3))
    runs = {i: run_scenario(dataclasses.replace(scn, sim=dataclasses.replace(
        scn.sim, integrator=i)), design=False) for i in ("rk4", "euler")}
    assert runs["euler"].meta["plant"]["integrator"] == "semi-implicit Euler"
    assert runs["rk4"].meta["plant"]["integrator"] == "RK4"
    gap = np.abs(runs["euler"].signals["q"] - runs["rk4"].signals["q"]).max()
    assert 0 < gap < 1e-2
    with pytest.raises(ConfigError, match="MuJoCo plant integrates with rk4 or euler"):
        run_scenario(dataclasses.replace(scn, sim=dataclasses.replace(scn.sim,
                                                                      integrator="rk2")),
                     design=False)


def test_the_cli_runs_and_benches_with_an_integrator(tmp_path: Path, capsys) -> None:
    from ofsmc.bench import BenchRow
    from ofsmc.cli import main
    from ofsmc.sim import load_result

    out = tmp_path / "e.npz"
    code = main(["run", "--robot", "panda", "--duration", "0.2", "--integrator", "euler",
                 "--out", str(out), "--json"])
    capsys.readouterr()
    assert code == 0 and load_result(out).meta["integrator"] == "euler"
    code = main(["bench", "--robots", "two_link_planar", "--controllers", "smc",
                 "--duration", "0.2", "--integrator", "rk2", "--cache", "none", "--json"])
    rows = json.loads(capsys.readouterr().out)
    assert code == 0 and rows and all(r["integrator"] == "rk2" for r in rows)
    with pytest.raises(ConfigError, match="MuJoCo plant integrates with rk4 or euler"):
        BenchRow("panda", "smc", plant="mujoco", integrator="rk2")
    code, _, err = cli(["run", "--integrator", "rk2", "--plant", "mujoco", "--duration", "0.1"],
                       capsys)
    assert code != 0
    assert_one_line_error(err, "MuJoCo plant integrates with rk4 or euler")
