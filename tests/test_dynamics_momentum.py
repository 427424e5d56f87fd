"""The momentum form's regressors on the compiled tree against Pinocchio's (the reference of
:mod:`ofsmc.robot.momentum`), and the kinetic-energy identity they rest on."""

from __future__ import annotations

import numpy as np
import pytest

import ofsmc
from ofsmc.dynamics.momentum import momentum_regressors
from ofsmc.robot.momentum import bias_regressor, momentum_regressor


@pytest.mark.parametrize("name", ["two_link_planar", "three_link_planar_vertical", "panda",
                                  "ur5", "kinova"])
def test_the_compiled_momentum_regressors_are_pinocchios(name):
    robot = ofsmc.load_robot(name, params="full")
    tree = robot.compiled_tree()
    rng = np.random.default_rng(0)
    for _ in range(4):
        q = robot.random_configuration(rng)
        v = rng.standard_normal(robot.nv)
        Yp, Yh = momentum_regressors(tree, q, v)
        ref_p, ref_h = momentum_regressor(robot, q, v), bias_regressor(robot, q, v)
        scale = 1.0 + np.abs(ref_h).max()
        np.testing.assert_allclose(Yp, ref_p, atol=1e-11 * (1.0 + np.abs(ref_p).max()))
        np.testing.assert_allclose(Yh, ref_h, atol=1e-10 * scale)
        # and through the model's own parameters: M q̇ and −Cᵀq̇ + g
        np.testing.assert_allclose(Yp @ robot.pi, robot.mass_matrix(q) @ v, atol=1e-10)
        h = -robot.coriolis_matrix(q, v).T @ v + robot.gravity(q)
        np.testing.assert_allclose(Yh @ robot.pi, h, atol=1e-9 * (1.0 + np.abs(h).max()))


def test_a_prismatic_joint_moves_the_momentum_too(tmp_path):
    """A cart (prismatic) carrying a pendulum (revolute): M, C, g in closed form."""
    urdf = tmp_path / "cart.urdf"
    urdf.write_text("""<robot name="cart">
  <link name="base"/>
  <link name="cart"><inertial><origin xyz="0 0 0"/><mass value="2.0"/>
    <inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="pole"><inertial><origin xyz="0 0 -0.5"/><mass value="0.5"/>
    <inertia ixx="0.02" iyy="0.02" izz="0.001" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="slide" type="prismatic"><parent link="base"/><child link="cart"/>
    <axis xyz="1 0 0"/><limit lower="-5" upper="5" effort="100" velocity="10"/></joint>
  <joint name="hinge" type="revolute"><parent link="cart"/><child link="pole"/>
    <axis xyz="0 1 0"/><limit lower="-3" upper="3" effort="100" velocity="10"/></joint>
</robot>""")
    robot = ofsmc.load_robot(str(urdf), params="full")
    tree = robot.compiled_tree()
    rng = np.random.default_rng(1)
    for _ in range(3):
        q, v = rng.uniform(-1, 1, 2), rng.standard_normal(2)
        Yp, Yh = momentum_regressors(tree, q, v)
        np.testing.assert_allclose(Yp, momentum_regressor(robot, q, v), atol=1e-11)
        np.testing.assert_allclose(Yh, bias_regressor(robot, q, v), atol=1e-10)
