"""The compiled kernels' cache (:mod:`ofsmc._numba_cache`) follows every source file."""

from __future__ import annotations

import os
from pathlib import Path


def test_the_kernel_cache_follows_every_source_file(tmp_path: Path) -> None:
    """numba checks only a function's own file; ofsmc keys its cache folder on all of them, so
    editing any module (size or time) moves the cache, and nothing else does."""
    from ofsmc._numba_cache import cache_dir

    pkg = tmp_path / "pkg"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "a.py").write_text("x = 1\n")
    (pkg / "sub" / "b.py").write_text("y = 2\n")
    first = cache_dir(pkg, tmp_path / "cache")
    assert cache_dir(pkg, tmp_path / "cache") == first
    os.utime(pkg / "sub" / "b.py", ns=(1, 10**9))
    second = cache_dir(pkg, tmp_path / "cache")
    assert second != first
    (pkg / "notes.txt").write_text("not a source")
    assert cache_dir(pkg, tmp_path / "cache") == second
    import numba

    assert os.environ.get("NUMBA_CACHE_DIR") and numba.config.CACHE_DIR == os.environ[
        "NUMBA_CACHE_DIR"]
    from ofsmc._numba_cache import STALE, _prune

    old, recent = tmp_path / "cache" / "old", tmp_path / "cache" / "recent"
    for d in (old, recent, second):
        d.mkdir(parents=True, exist_ok=True)
    os.utime(old, (1.0, 1.0))
    os.utime(second, (1.0, 1.0))  # the one in use is kept whatever its time
    _prune(tmp_path / "cache", keep=second)
    assert not old.exists() and recent.exists() and second.exists() and STALE > 86400

