"""The lazy facade (:mod:`ofsmc._lazy`, PEP 562): ``import ofsmc``, ``ofsmc.errors`` and
``ofsmc --help`` load neither numba nor Pinocchio; every name a package declares resolves."""

from __future__ import annotations

import importlib
import subprocess
import sys

import pytest

import ofsmc

HEAVY = "assert 'numba' not in sys.modules and 'pinocchio' not in sys.modules, " \
        "[m for m in ('numba', 'pinocchio') if m in sys.modules]"


@pytest.mark.parametrize("code", [
    "import sys, ofsmc, ofsmc.errors, ofsmc.control; " + HEAVY,
    "import sys, runpy\nsys.argv = ['ofsmc', '--help']\ntry:\n"
    "    runpy.run_module('ofsmc', run_name='__main__')\nexcept SystemExit:\n    pass\n" + HEAVY,
])
def test_the_house_opens_without_numba_or_pinocchio(code) -> None:
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr


@pytest.mark.parametrize("package", ["ofsmc", "ofsmc.control"])
def test_every_declared_name_resolves_and_an_unknown_one_is_named(package) -> None:
    mod = importlib.import_module(package)
    for name in mod.__all__:
        assert getattr(mod, name) is not None, name
    assert set(mod.__all__) <= set(dir(mod))
    with pytest.raises(AttributeError, match=f"module '{package}' has no attribute 'nope'"):
        mod.nope


def test_a_resolved_name_is_kept_in_the_package() -> None:
    ofsmc.load_robot
    assert "load_robot" in vars(ofsmc)
