"""Optional joint terms of θ: viscous and Coulomb friction, rotor armature."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import ofsmc
from ofsmc.control import ControllerSpec, SMCGains, make_controller
from ofsmc.errors import ConfigError
from ofsmc.reference import FilteredSquareWave
from ofsmc.robot.chain import ChainLink, serial_chain_urdf
from ofsmc.robot.params import coulomb_sign
from ofsmc.sim import SimConfig, simulate
from ofsmc.sim.loop import Plant


@pytest.mark.parametrize("name", ["two_link_planar", "panda", "kinova"])
def test_identity_with_friction_and_armature(name: str, rng) -> None:
    """Y θ = M(q) a_r + C(q, v) v_r + g + F_v v + F_c tanh(v/0.01), M counting the armature."""
    base = ofsmc.load_robot(name, params="masses", friction=True, armature=True)
    nv, p_in = base.nv, base.parameterization.inertial_size
    assert base.theta.size == p_in + 3 * nv
    fv, fc, ia = rng.uniform(0.1, 2.0, (3, nv))
    robot = base.with_theta(np.concatenate([base.theta[:p_in], fv, fc, ia]))
    np.testing.assert_allclose(robot.model.armature, ia)
    for _ in range(20):
        q = robot.random_configuration(rng)
        v, vr, ar = rng.standard_normal((3, nv))
        M = robot.mass_matrix(q)
        rhs = M @ ar + robot.coriolis_matrix(q, v) @ vr + robot.gravity(q) + fv * v \
            + fc * np.tanh(v / 0.01)
        lhs = robot.regressor(q, v, vr, ar) @ robot.theta + robot.known_torque(q, v, vr, ar)
        np.testing.assert_allclose(lhs, rhs, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(robot.friction_torque(v), fv * v + fc * coulomb_sign(v))


def test_friction_read_from_urdf_dynamics(tmp_path: Path) -> None:
    text = serial_chain_urdf("c", [ChainLink(inertia=(0.1, 0, 0, 0.1, 0, 0.1))] * 2)
    text = text.replace("<limit", '<dynamics damping="0.7" friction="0.3" />\n    <limit')
    path = tmp_path / "c.urdf"
    path.write_text(text)
    robot = ofsmc.load_robot(path, params="masses", friction=True)
    assert robot.parameterization.names[-4:] == ("joint1.Fv", "joint2.Fv", "joint1.Fc",
                                                 "joint2.Fc")
    np.testing.assert_allclose(robot.theta[-4:], [0.7, 0.7, 0.3, 0.3])


def test_plant_friction_dissipates_energy() -> None:
    base = ofsmc.load_robot("three_link_planar_vertical", params="masses", friction=True)
    plant = Plant(base.with_theta(np.concatenate([base.theta[:3], [0.5] * 3, [0.2] * 3])))
    q, v, z = np.full(3, 0.8), np.zeros(3), np.zeros(3)
    energies = []
    for _ in range(3000):
        q, v = plant.rk4(q, v, z, 1e-3)
        energies.append(plant.energy(q, v))
    assert np.all(np.diff(energies) <= 1e-9)
    assert energies[-1] < energies[0] - 1.0


def test_known_friction_is_compensated() -> None:
    """With the plant's friction in the model, SMC tracks as well as on a frictionless plant
    (within 10 %); without it, clearly worse."""
    ref = FilteredSquareWave(2)
    gains = SMCGains(k_feedback=20.0, k_switch=2.0)
    truth = (10.0, 10.0, 8.0, 4.0, 3.0, 1.5)
    plant = ofsmc.load_robot("two_link_planar", params="masses", friction=True).with_theta(truth)
    frictionless = ofsmc.load_robot("two_link_planar", params="masses")

    def rms(plant_robot, model, theta_hat):
        ctl = make_controller(ControllerSpec(name="smc", theta_hat=theta_hat, gains=gains),
                              model, ref, 1e-3)
        return np.array(simulate(plant_robot, ctl, SimConfig(duration=8.0)).metrics()[
            "rms_error"])

    ideal = rms(frictionless, frictionless, (10.0, 10.0))
    with_terms = rms(plant, plant, truth)
    without = rms(plant, frictionless, (10.0, 10.0))
    assert np.all(with_terms < 1.1 * ideal)
    assert np.all(without > 1.4 * with_terms)


def test_unknown_joint_term() -> None:
    robot = ofsmc.load_robot("two_link_planar")
    with pytest.raises(ConfigError, match="joint terms \\['stiction'\\] are unknown"):
        robot.with_parameterization("masses", joint_terms=("stiction",))


def test_urdf_friction_applies_only_on_request() -> None:
    """Pinocchio ignores <dynamics>; so does the plant unless friction is modelled."""
    z1 = ofsmc.load_robot("z1")
    assert np.any(np.asarray(z1.model.damping) > 0)
    assert not Plant(z1)._friction
    assert Plant(z1, friction=True)._friction
    assert Plant(ofsmc.load_robot("z1", params="masses", friction=True))._friction
