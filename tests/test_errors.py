"""One error root: every exception class ofsmc defines lives in ``ofsmc.errors``, derives from
``OfsmcError`` and from a built-in; the old homes still name them."""

from __future__ import annotations

import importlib
import inspect
import pkgutil

import ofsmc
import ofsmc.errors as errors


def test_every_exception_is_in_the_error_module_under_one_root():
    found = {}
    for info in pkgutil.walk_packages(ofsmc.__path__, "ofsmc."):
        if info.name.endswith("__main__"):
            continue
        module = importlib.import_module(info.name)
        for name, obj in vars(module).items():
            # warnings are not errors; a private KeyboardInterrupt carries an interrupt's
            # samples inside the loop and never reaches a caller
            if inspect.isclass(obj) and issubclass(obj, BaseException) and \
                    obj.__module__.startswith("ofsmc") and not issubclass(obj, Warning) \
                    and not name.startswith("_"):
                found[name] = obj
    assert {obj.__module__ for obj in found.values()} == {"ofsmc.errors"}, found
    for name, obj in found.items():
        assert issubclass(obj, errors.OfsmcError), name
        assert obj is errors.OfsmcError or any(
            not b.__module__.startswith("ofsmc") for b in obj.__mro__[1:-2]), name
    assert {"TreeUnsupported", "IdentificationError", "PlantMismatchError",
            "ReplayError"} <= set(found)


def test_the_old_homes_still_name_them():
    from ofsmc.dynamics import TreeUnsupported
    from ofsmc.ident import IdentificationError
    from ofsmc.sim import PlantMismatchError
    from ofsmc.viz.replay import ReplayError

    assert (TreeUnsupported, IdentificationError, PlantMismatchError, ReplayError) == (
        errors.TreeUnsupported, errors.IdentificationError, errors.PlantMismatchError,
        errors.ReplayError)
