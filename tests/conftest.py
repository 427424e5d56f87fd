"""Shared fixtures: robots (loaded once per session) and random states."""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MPLBACKEND", "Agg")

import numpy as np
import pytest

import ofsmc

BUILTIN = ("two_link_planar", "three_link_planar_vertical")
EXAMPLE_ARMS = ("panda", "ur3", "ur5", "ur10", "kinova", "z1", "xarm7", "so101")
PARAMS = ("full", "masses", "payload", "base")

_cache: dict[tuple[str, str], ofsmc.Robot] = {}


def get_robot(name: str, params: str = "full") -> ofsmc.Robot:
    """A robot loaded once per test session (robots are not mutated by the tests)."""
    key = (name, params)
    if key not in _cache:
        _cache[key] = ofsmc.load_robot(name, params=params)
    return _cache[key]


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)


@pytest.fixture(scope="session")
def two_link() -> ofsmc.Robot:
    return get_robot("two_link_planar", "masses")


@pytest.fixture(scope="session")
def panda() -> ofsmc.Robot:
    return get_robot("panda", "full")


def random_state(robot: ofsmc.Robot, rng: np.random.Generator):
    """(q, v, v_r, a_r): q within limits, the rest standard normal."""
    q = robot.random_configuration(rng)
    v, vr, ar = rng.standard_normal((3, robot.nv))
    return q, v, vr, ar
