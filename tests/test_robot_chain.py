"""Property test over random serial chains written as URDF and loaded through load_robot."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

import ofsmc
from ofsmc.robot.chain import ChainLink, serial_chain_urdf


def random_inertia(rng: np.random.Generator, mass: float) -> tuple[float, ...]:
    """A rotated solid box: a physically valid inertia about the centre of mass."""
    a, b, c = rng.uniform(0.02, 0.4, 3)
    principal = mass / 12.0 * np.array([b * b + c * c, a * a + c * c, a * a + b * b])
    R = Rotation.random(random_state=rng).as_matrix()
    I = R @ np.diag(principal) @ R.T
    return (I[0, 0], I[0, 1], I[0, 2], I[1, 1], I[1, 2], I[2, 2])


def random_chain(seed: int) -> list[ChainLink]:
    rng = np.random.default_rng(seed)
    links = []
    for _ in range(int(rng.integers(1, 8))):
        axis = rng.standard_normal(3)
        mass = float(rng.uniform(0.1, 5.0))
        links.append(ChainLink(
            joint_type=str(
                rng.choice(["revolute", "prismatic", "continuous"], p=[0.6, 0.25, 0.15])
            ),
            origin_xyz=tuple(rng.uniform(-0.5, 0.5, 3)),
            origin_rpy=tuple(rng.uniform(-np.pi, np.pi, 3)),
            axis=tuple(axis / np.linalg.norm(axis)),
            mass=mass,
            com=tuple(rng.uniform(-0.3, 0.3, 3)),
            inertia=random_inertia(rng, mass),
            lower=-1.5, upper=1.5,
        ))
    return links


@settings(max_examples=200, derandomize=True, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(seed=st.integers(0, 2**32 - 1))
def test_identity_and_skew_on_random_chains(seed: int, tmp_path: Path) -> None:
    path = tmp_path / f"chain_{seed}.urdf"
    path.write_text(serial_chain_urdf(f"chain_{seed}", random_chain(seed)))
    robot = ofsmc.load_robot(path)
    rng = np.random.default_rng(seed)
    h = 1e-6
    for _ in range(3):
        q = robot.random_configuration(rng)
        v, vr, ar = rng.standard_normal((3, robot.nv))
        rhs = robot.mass_matrix(q) @ ar + robot.coriolis_matrix(q, v) @ vr + robot.gravity(q)
        lhs = robot.regressor(q, v, vr, ar) @ robot.theta
        assert np.linalg.norm(lhs - rhs) <= 1e-9 * max(np.linalg.norm(rhs), 1.0)
        mdot = (robot.mass_matrix(q + h * v) - robot.mass_matrix(q - h * v)) / (2 * h)
        n = mdot - 2 * robot.coriolis_matrix(q, v)
        assert np.abs(n + n.T).max() <= 1e-6 * max(np.abs(mdot).max(), 1.0)
