"""Value checks (:mod:`ofsmc._validation`): a value of the wrong kind is a ConfigError that
names it."""

from __future__ import annotations

import pytest

import ofsmc
from ofsmc.control import SMCGains
from ofsmc.errors import (
    ConfigError,
)
from ofsmc.sim import NoiseConfig, SimConfig


@pytest.mark.parametrize("make,match", [
    (lambda: ofsmc.load_robot("ur5", lock={"elbow_joint": float("nan")}),
     "lock 'elbow_joint'=nan: a locked joint's position must be a finite number"),
    (lambda: SimConfig(dt="0.001"), r"dt='0.001' must be a real number"),
    (lambda: SimConfig(duration="abc"), r"duration='abc' must be a real number"),
    (lambda: NoiseConfig(delay=float("nan")), "delay=nan must be a whole number"),
    (lambda: NoiseConfig(sigma_q="x"), "sigma_q='x' must be a real number"),
    (lambda: SMCGains(lam="5"), r"lam='5' must be a real number"),
])
def test_values_of_the_wrong_kind_are_config_errors(make, match):
    with pytest.raises(ConfigError, match=match):
        make()

