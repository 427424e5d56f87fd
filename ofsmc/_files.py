"""Writing files safely, once for the whole package.

- :func:`atomic_write`: write to a temporary file beside the target, ``fsync``, then rename over
  it, so a crash or Ctrl-C never leaves half a file under the final name, and no ``*.tmp`` is
  left behind after a failed write. The file gets the mode an ordinary ``open()`` would give
  (``0666 & ~umask``, usually 0644), not ``mkstemp``'s 0600.
- :func:`check_writable`: find out *before* a long run that its output cannot be written.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import IO

from ofsmc.errors import OutputError

__all__ = ["atomic_write", "check_writable"]


def _umask_mode() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


def check_writable(path: str | Path, *, what: str = "output file") -> Path:
    """Raise :class:`~ofsmc.errors.OutputError` unless a file can be created at ``path``.

    Checks that ``path`` is not a directory, that its nearest existing parent is a directory
    (not a file) and that a file can be created there (by creating and removing one).
    """
    path = Path(path)
    if path.is_dir():
        raise OutputError(f"{what} {path} is a directory; expected a file path")
    parent = path.parent
    probe = parent
    while not probe.exists():
        if probe == probe.parent:
            break
        probe = probe.parent
    if probe.exists() and not probe.is_dir():
        raise OutputError(f"{what} {path}: {probe} is a file, so no folder can be made there")
    try:
        parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=".ofsmc-probe.", dir=parent)
        os.close(fd)
        os.unlink(tmp)
    except OSError as err:
        raise OutputError(f"{what} {path} cannot be written: {err.strerror or err}") from None
    return path


def _remove_orphans(path: Path) -> None:
    """Remove the temporary files an earlier write of ``path`` left when its process was
    killed (SIGKILL, a power cut): their names carry the writer's pid, and that process is
    gone."""
    import glob

    for tmp in path.parent.glob(f".{glob.escape(path.name)}.*.tmp"):
        pid = tmp.name[len(path.name) + 2:].split(".", 1)[0]
        if not pid.isdigit() or int(pid) == os.getpid():
            continue
        try:
            os.kill(int(pid), 0)
        except ProcessLookupError:
            tmp.unlink(missing_ok=True)
        except OSError:  # alive under another user: not ours to remove
            continue


def atomic_write(path: str | Path, write: Callable[[IO], None] | bytes | str, *,
                 binary: bool | None = None) -> Path:
    """Write ``path`` atomically.

    Args:
        path: the target file; missing parent folders are made.
        write: the content (``bytes`` or ``str``), or a function that writes to the open file.
        binary: open the temporary file in binary mode (default: ``True`` unless ``write`` is a
            ``str``).

    Raises:
        OutputError: the file cannot be written (the temporary file is removed; one left
            by a writer that was killed is removed by the next write of ``path``).
    """
    path = Path(path)
    if binary is None:
        binary = not isinstance(write, str)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        _remove_orphans(path)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.{os.getpid()}.", suffix=".tmp",
                                   dir=path.parent)
    except OSError as err:
        raise OutputError(f"cannot write {path}: {err.strerror or err}") from None
    try:
        with os.fdopen(fd, "wb" if binary else "w", encoding=None if binary else "utf-8") as fh:
            if callable(write):
                write(fh)
            else:
                fh.write(write)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, _umask_mode())
        os.replace(tmp, path)
    except OSError as err:
        Path(tmp).unlink(missing_ok=True)
        raise OutputError(f"cannot write {path}: {err.strerror or err}") from None
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path
