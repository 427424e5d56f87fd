"""Where numba caches ofsmc's compiled kernels: a folder per state of the package's sources.

numba's on-disk cache (``cache=True``) checks only the file that defines a function: a kernel
that inlines one from another module keeps running the old code after that module is edited
(an editable install, a user trying a change). Keying the cache folder on every source file's
size and modification time makes any edit start from a clean cache (the first process then
compiles again, ~15 s), and an unchanged install reuses its kernels. ``NUMBA_CACHE_DIR`` set by
the user wins.

**Internal kernels are not cached** (``cache=False``): a cached kernel's machine code is fixed
when it is compiled, and a callee that was loaded from the cache (compiled by an earlier
process) can only be called, not inlined. Measured on the fused loop (two-link, 1 kHz): 6.1
µs per sample when ``_chunk`` was compiled with its callees, 10.5 µs when the tree's passes had
been cached first by another process — for every later run of that cache. The tree's passes
(``_forward``, ``_backward``, the Slotine–Li and articulated-body workspaces' functions) and the
plant's ``_accel`` are therefore compiled with whichever cached entry point calls them, so the
entry's cached code is the same whatever ran first.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

__all__ = ["cache_dir", "is_cold", "use_source_keyed_cache"]


def cache_dir(package: Path, root: Path) -> Path:
    """``root/<hash of package's .py files: path, size, mtime>``."""
    digest = hashlib.sha256()
    for path in sorted(package.rglob("*.py")):
        st = path.stat()
        digest.update(f"{path.relative_to(package)}:{st.st_size}:{st.st_mtime_ns};".encode())
    return root / digest.hexdigest()[:16]


#: a cache folder of another source state unused this long [s] is removed
STALE = 30 * 24 * 3600.0


def _prune(base: Path, keep: Path) -> None:
    import shutil
    import time

    now = time.time()
    for other in base.iterdir():
        if other != keep and other.is_dir() and now - other.stat().st_mtime > STALE:
            shutil.rmtree(other, ignore_errors=True)


def use_source_keyed_cache() -> None:
    """Point numba's cache at :func:`cache_dir` (before any ofsmc kernel is defined)."""
    if os.environ.get("NUMBA_CACHE_DIR"):
        return
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "ofsmc" / "numba"
    try:
        folder = cache_dir(Path(__file__).resolve().parent, base)
        folder.mkdir(parents=True, exist_ok=True)
        os.utime(folder)  # "last used": folders of other source states unused for long go
        _prune(base, keep=folder)
    except OSError:  # an unwritable home: numba's default (beside the sources)
        return
    os.environ["NUMBA_CACHE_DIR"] = str(folder)
    import sys

    if "numba" in sys.modules:  # already imported: its config was read; set it too
        import numba

        numba.config.CACHE_DIR = str(folder)


#: a kernel cache holding fewer index files than this is compiling from nothing
WARM_INDEXES = 20


def is_cold() -> bool:
    """Whether the kernels will compile now (first use, or the first after an edit of the
    sources): numba's cache folder holds (almost) no index files yet."""
    folder = os.environ.get("NUMBA_CACHE_DIR")
    if not folder:
        return False
    try:
        return sum(1 for _ in Path(folder).rglob("*.nbi")) < WARM_INDEXES
    except OSError:
        return False
