"""The compiled tree (:mod:`ofsmc.dynamics.tree`) against Pinocchio: M, the bias, forward
dynamics, the Slotine–Li torque and Yᵀs on every known arm and on random chains."""

from __future__ import annotations

import logging

import numpy as np
import pinocchio as pin
import pytest
from conftest import BUILTIN, get_robot
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from test_robot_chain import random_chain

import ofsmc
from ofsmc.dynamics import TreeUnsupported, compile_tree
from ofsmc.errors import ConfigError
from ofsmc.robot.chain import serial_chain_urdf
from ofsmc.scenarios import PAPER_SCENARIOS, build
from ofsmc.sim.loop import choose_path

ARMS = ("panda", "ur5", "kinova", "z1", "xarm7")


def _state(robot, rng):
    q = robot.random_configuration(rng)
    return q, *rng.standard_normal((4, robot.nv))


def _compare(tree, robot, rng, rtol=1e-10) -> None:
    q, v, vr, ar, s = _state(robot, rng)
    qp = robot.configuration(q)
    data = robot.model.createData()
    scale = lambda x: max(1.0, float(np.abs(x).max()))  # noqa: E731
    M = robot.mass_matrix(q)
    assert np.abs(tree.mass_matrix(q) - M).max() <= rtol * scale(M)
    tau = rng.standard_normal(robot.nv) * 3
    a_pin = pin.aba(robot.model, data, qp, v, tau)
    for a in (tree.forward_dynamics(q, v, tau), tree.forward_dynamics_cholesky(q, v, tau)):
        assert np.abs(a - a_pin).max() <= rtol * scale(a_pin)
    Y = robot.full_regressor(q, v, vr, ar)
    assert np.abs(tree.slotine_li(q, v, vr, ar) - Y @ tree.pi).max() <= rtol * scale(Y @ tree.pi)
    assert np.abs(tree.regressor_transpose(q, v, vr, ar, s) - Y.T @ s).max() <= \
        rtol * scale(Y.T @ s)
    # with other parameters than the model's (an estimate): linear in π
    pi2 = tree.pi * rng.uniform(0.5, 1.5, tree.pi.size)
    assert np.abs(tree.slotine_li(q, v, vr, ar, pi2) - Y @ pi2).max() <= rtol * scale(Y @ pi2)


@pytest.mark.parametrize("name", [*BUILTIN, *ARMS, "so101", "ur10"])
def test_compiled_dynamics_match_pinocchio(name, rng) -> None:
    robot = get_robot(name, "full")
    tree = robot.compiled_tree()  # checked at first use too
    for _ in range(5):
        _compare(tree, robot, rng)


@settings(max_examples=60, derandomize=True, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(seed=st.integers(0, 2**32 - 1))
def test_compiled_dynamics_on_random_chains(seed, tmp_path_factory) -> None:
    """Revolute, continuous and prismatic joints about arbitrary axes and placements."""
    path = tmp_path_factory.mktemp("chain") / "chain.urdf"
    path.write_text(serial_chain_urdf("chain", random_chain(seed)))
    robot = ofsmc.load_robot(path)
    tree = compile_tree(robot)
    rng = np.random.default_rng(seed)
    for _ in range(2):
        _compare(tree, robot, rng, rtol=1e-9)


def test_an_unknown_joint_runs_on_the_pinocchio_path(monkeypatch, caplog) -> None:
    model = pin.Model()
    jid = model.addJoint(0, pin.JointModelSpherical(), pin.SE3.Identity(), "ball")
    model.appendBodyToJoint(jid, pin.Inertia.Random(), pin.SE3.Identity())

    class Fake:
        pass

    fake = Fake()
    fake.model = model
    with pytest.raises(TreeUnsupported, match="'ball' .*not a 1-DoF joint"):
        compile_tree(fake)
    robot = get_robot("two_link_planar", "masses")
    scn = PAPER_SCENARIOS["fig4"]
    plant, ctl, _ = build(scn)

    def unsupported():
        raise TreeUnsupported("joint 'x' is a JointModelSpherical")

    monkeypatch.setattr(plant, "compiled_tree", unsupported)
    with caplog.at_level(logging.INFO, logger="ofsmc"):
        assert choose_path("auto", plant, ctl) == "pinocchio"
    assert "runs on the Pinocchio path: the compiled dynamics: joint 'x'" in caplog.text
    with pytest.raises(ConfigError, match="path='compiled' cannot run this"):
        choose_path("compiled", plant, ctl)
    assert robot.compiled_tree() is robot.compiled_tree()  # cached

