"""Tests a newcomer can find: every module of ofsmc has its test module, named after it —
``ofsmc/x.py`` → ``tests/test_x.py`` (a leading ``_`` dropped), a package ``ofsmc/p/`` →
``tests/test_p.py`` or ``tests/test_p_<module>.py``."""

from __future__ import annotations

from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_every_module_and_package_has_a_test_module_named_after_it() -> None:
    tests = {p.stem for p in (ROOT / "tests").glob("test_*.py")}
    missing = []
    for path in sorted((ROOT / "ofsmc").iterdir()):
        if path.name.startswith("__"):
            continue
        if path.is_dir() and (path / "__init__.py").exists():
            pkg = path.name
            if not any(t == f"test_{pkg}" or t.startswith(f"test_{pkg}_") for t in tests):
                missing.append(f"ofsmc/{pkg}/ (tests/test_{pkg}*.py)")
        elif path.suffix == ".py":
            name = path.stem.lstrip("_")
            if f"test_{name}" not in tests:
                missing.append(f"ofsmc/{path.name} (tests/test_{name}.py)")
    assert missing == []


def test_no_compiled_function_takes_more_than_15_arguments() -> None:
    """Compiled code takes named tuples inside and a few flat buffers where Python calls in
    (issue 21: signatures of 86 and 53 positional arguments were where the two paths
    drifted apart)."""
    import importlib
    import pkgutil

    from numba.core.registry import CPUDispatcher

    import ofsmc

    wide = []
    for info in pkgutil.walk_packages(ofsmc.__path__, "ofsmc."):
        if info.name.endswith("__main__"):
            continue
        mod = importlib.import_module(info.name)
        for name, obj in vars(mod).items():
            if isinstance(obj, CPUDispatcher) and obj.py_func.__module__ == mod.__name__:
                n = obj.py_func.__code__.co_argcount
                if n > 15:
                    wide.append(f"{info.name}.{name}: {n}")
    assert wide == []
