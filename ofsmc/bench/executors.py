"""Where the benchmark rows run: in this process, in local worker processes, or on Dask.

Each finished row is cached on disk (one JSON file per row, named by the row's hash, written
atomically), so an interrupted sweep resumes where it stopped: cached rows are not run again.
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import re
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from ofsmc._files import atomic_write
from ofsmc._pool import run_in_pool
from ofsmc._pool import worker_init as _worker_init
from ofsmc.bench.sweep import BenchRow, run_batch, run_row
from ofsmc.errors import ConfigError, OfsmcError

__all__ = ["EXECUTORS", "RowCache", "run_rows"]

log = logging.getLogger(__name__)

EXECUTORS = ("local", "dask")


class RowCache:
    """One JSON file per finished row under ``folder`` (``None``: no cache)."""

    def __init__(self, folder: str | Path | None) -> None:
        self.folder = None if folder is None else Path(folder)
        if self.folder is not None:
            try:
                self.folder.mkdir(parents=True, exist_ok=True)
            except OSError as err:
                from ofsmc.errors import OutputError

                raise OutputError(f"--cache {self.folder}: cannot make the cache folder "
                                  f"({err.strerror or err}); give a folder, or 'none'") from None

    def _path(self, row: BenchRow) -> Path | None:
        return None if self.folder is None else self.folder / f"{row.key()}.json"

    def get(self, row: BenchRow) -> dict[str, Any] | None:
        """The cached table row, or ``None`` (a file that is not a finished row of this very
        ``row`` is ignored with a warning, and the row runs again)."""
        path = self._path(row)
        if path is None or not path.is_file():
            return None
        try:
            stored = json.loads(path.read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
            log.warning("ignoring an unreadable cache file %s (%s); the row runs again", path, err)
            return None
        value = stored.get("row") if isinstance(stored, dict) else None
        if not isinstance(stored, dict) or stored.get("format") != CACHE_FORMAT:
            problem = "not a row this ofsmc cached (no 'format': 'ofsmc-bench-row')"
        elif stored.get("key") != row.key():
            problem = "it is the cache of another row"
        elif stored.get("sha256") != _digest(value):
            problem = "its content does not match its digest (edited by hand or damaged)"
        else:
            problem = _row_problem(row, value)
        if problem:
            log.warning("ignoring the cache file %s: %s; the row runs again", path, problem)
            return None
        return value

    def put(self, row: BenchRow, value: dict[str, Any]) -> None:
        path = self._path(row)
        if path is None:
            return
        atomic_write(path, json.dumps({"format": CACHE_FORMAT, "key": row.key(),
                                       "sha256": _digest(value), "row": value}))


#: a cache file: the row, its key and the digest of its content (a hand-edited row is no
#: result: it is refused and runs again)
CACHE_FORMAT = "ofsmc-bench-row"


def _digest(value: Any) -> str:
    import hashlib

    return hashlib.sha256(json.dumps(value, sort_keys=True).encode()).hexdigest()


#: what every cached row must hold
_ROW_KEYS = ("robot", "controller", "seed", "status", "diverged", "t_end", "rms_error",
             "rms_error_joints")


def _row_problem(row: BenchRow, value: Any) -> str:
    """Why ``value`` is not a finished result of ``row`` ('' if it is one)."""
    if not isinstance(value, dict):
        return f"expected a JSON object of a finished row, found {type(value).__name__}"
    missing = [k for k in _ROW_KEYS if k not in value]
    if missing:
        return f"it lacks {', '.join(missing)}"
    if value["status"] not in ("ok", "diverged"):
        return f"status {value['status']!r} is not a finished run"
    for k in ("robot", "controller", "seed"):
        if value[k] != getattr(row, k):
            return f"it holds {k}={value[k]!r}, not {getattr(row, k)!r}"
    return ""


def run_rows(rows: Sequence[BenchRow], *, executor: str = "local", workers: int = 1,
             scheduler: str | None = None, cache: RowCache | None = None,
             progress: Callable[[int, int, dict[str, Any]], None] | None = None,
             connect_timeout: float = 20.0) -> list[dict[str, Any]]:
    """Run every row not already cached; return the table rows in the order of ``rows``.

    Args:
        executor: ``local`` (``workers`` processes; 1 runs in this process) or ``dask``
            (a LocalCluster of ``workers`` processes, or the cluster at ``scheduler``).
        progress: called as ``progress(done, total, row_result)`` once as the sweep begins
            (``row_result`` empty; ``done`` counts the cached rows) and after each row.
        connect_timeout: seconds to wait for the Dask scheduler at ``scheduler``.
    """
    if executor not in EXECUTORS:
        raise ConfigError(f"executor {executor!r} is unknown; expected one of "
                          f"{', '.join(EXECUTORS)}")
    if workers < 1:
        raise ConfigError(f"workers={workers} must be ≥ 1")
    cache = cache or RowCache(None)
    results: dict[int, dict[str, Any]] = {}
    todo = []
    for i, row in enumerate(rows):
        hit = cache.get(row)
        if hit is not None:
            results[i] = hit
        else:
            todo.append(i)
    total, done = len(rows), len(results)
    if progress is not None:  # the sweep begins (with the cached rows done)
        progress(done, total, {})

    def finish(i: int, value: dict[str, Any]) -> None:
        nonlocal done
        if value.get("status") == "interrupted":  # never a result: stop the sweep
            raise KeyboardInterrupt(f"row {i} was interrupted")
        cache.put(rows[i], value)
        results[i] = value
        done += 1
        if progress is not None:
            progress(done, total, value)

    if todo:
        if executor == "dask":
            _run_dask(rows, todo, workers, scheduler, finish, connect_timeout)
        elif workers == 1:
            from threadpoolctl import threadpool_limits

            with threadpool_limits(1):
                for i in todo:
                    finish(i, run_row(rows[i]))
        else:
            _run_processes(rows, todo, workers, finish)
    return [results[i] for i in range(len(rows))]


#: the most rows one batch runs side by side in a worker
MAX_BATCH = 32


def batches(rows, todo, workers: int) -> list[list[int]]:
    """The rows to run, grouped by robot (each group shares the robot's load in its worker),
    large groups split so that every worker gets work and the progress moves: at most
    ``max(1, min(len(todo) // (2 workers), 32))`` rows per batch (32 runs' logs at once in a
    worker: a few hundred MB for 10 s of a 7-joint arm)."""
    size = max(1, min(len(todo) // (2 * workers), MAX_BATCH))
    groups: dict[str, list[int]] = {}
    for i in todo:
        groups.setdefault(rows[i].robot, []).append(i)
    out = []
    for group in groups.values():
        out.extend(group[k:k + size] for k in range(0, len(group), size))
    return out


def _run_processes(rows, todo, workers, finish) -> None:
    """A pool of ``workers`` processes fed batches of one robot's rows; on Ctrl-C (or any
    error) the workers are terminated at once: the rows they were running are not results and
    are not cached."""
    _preload(rows[todo[0]])
    work = [(b, [rows[i] for i in b]) for b in batches(rows, todo, workers)]

    def each(done) -> None:
        index, values = done
        for i, value in zip(index, values, strict=False):
            finish(i, value)

    run_in_pool(_indexed_batch, work, workers, each)


def _preload(row: BenchRow) -> None:
    """Load the compiled loop (from numba's cache, ~1–2 s) and the first robot in this process
    before the workers fork, so that they inherit them instead of each loading its own: a
    two-sample run of the first row."""
    import dataclasses

    short = dataclasses.replace(row, duration=2 * row.dt)
    with contextlib.suppress(OfsmcError):  # a row that cannot run reports itself later
        run_batch([short, short])  # two rows: the batch kernel and its typed list


def _indexed_batch(item: tuple[list[int], list[BenchRow]]) -> tuple[list[int], list[dict]]:
    index, batch = item
    return index, run_batch(batch)


def _run_dask(rows, todo, workers, scheduler, finish, connect_timeout) -> None:
    try:
        from dask.distributed import Client, LocalCluster, as_completed
    except ImportError as err:  # pragma: no cover - dask is a dependency
        raise OfsmcError("--executor dask needs dask.distributed: "
                         "`pip install 'dask[distributed]'`") from err
    os.environ["OPENBLAS_NUM_THREADS"] = "1"  # inherited by the LocalCluster's workers
    cluster = None
    try:
        if scheduler:
            client = _connect(Client, check_address(scheduler), connect_timeout)
        else:
            cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                   dashboard_address=None, silence_logs=logging.WARNING)
            client = Client(cluster)
    except (OSError, TimeoutError) as err:
        raise OfsmcError(f"cannot reach the Dask scheduler {scheduler!r}: {err}") from err
    try:
        client.run(_worker_init)
        groups = batches(rows, todo, workers)
        futures = client.map(run_batch, [[rows[i] for i in b] for b in groups], pure=False)
        index = {fut.key: b for fut, b in zip(futures, groups, strict=True)}
        for fut in as_completed(futures):
            for i, value in zip(index[fut.key], fut.result(), strict=False):
                finish(i, value)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


_ADDRESS = re.compile(r"^(?:(tcp|tls|ws|wss|ucx)://)?(\[[0-9a-fA-F:]+\]|[A-Za-z0-9_.-]+):(\d+)$")


def check_address(address: str) -> str:
    """A Dask scheduler address, ``[tcp://]HOST:PORT``.

    Raises:
        ConfigError: saying what an address looks like.
    """
    match = _ADDRESS.match(str(address).strip())
    if not match or not 0 < int(match.group(3)) < 65536:
        raise ConfigError(f"--scheduler {address!r} is not a scheduler address; expected "
                          "[tcp://]HOST:PORT, e.g. tcp://127.0.0.1:8786")
    return str(address).strip()


def _connect(client_cls, address: str, timeout: float):
    """Connect to the scheduler, the whole handshake bounded by ``timeout`` [s]: a port that
    accepts TCP but never answers would otherwise hang without limit."""
    import threading

    box: dict[str, Any] = {}

    def connect() -> None:
        try:
            box["client"] = client_cls(address, timeout=f"{timeout}s")
        except BaseException as err:
            box["error"] = err

    thread = threading.Thread(target=connect, daemon=True, name="ofsmc-dask-connect")
    thread.start()
    thread.join(timeout + 2.0)
    if thread.is_alive():
        raise OfsmcError(f"the Dask scheduler at {address} did not answer within {timeout:g} s "
                         "(is it a Dask scheduler?)")
    if "error" in box:
        err = box["error"]
        raise OfsmcError(f"cannot reach the Dask scheduler {address!r}: {err}") from err
    return box["client"]
