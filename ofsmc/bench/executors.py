"""Where the benchmark rows run: in this process, in local worker processes, or on Dask.

Each finished row is cached on disk (one JSON file per row, named by the row's hash, written
atomically), so an interrupted sweep resumes where it stopped: cached rows are not run again.
"""

from __future__ import annotations

import json
import logging
import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from ofsmc._files import atomic_write
from ofsmc.bench.sweep import BenchRow, run_row
from ofsmc.errors import ConfigError, OfsmcError

__all__ = ["EXECUTORS", "RowCache", "run_rows"]

log = logging.getLogger(__name__)

EXECUTORS = ("local", "dask")


class RowCache:
    """One JSON file per finished row under ``folder`` (``None``: no cache)."""

    def __init__(self, folder: str | Path | None) -> None:
        self.folder = None if folder is None else Path(folder)
        if self.folder is not None:
            self.folder.mkdir(parents=True, exist_ok=True)

    def _path(self, row: BenchRow) -> Path | None:
        return None if self.folder is None else self.folder / f"{row.key()}.json"

    def get(self, row: BenchRow) -> dict[str, Any] | None:
        path = self._path(row)
        if path is None or not path.is_file():
            return None
        try:
            return json.loads(path.read_text())
        except (OSError, json.JSONDecodeError):
            log.warning("ignoring an unreadable cache file %s", path)
            return None

    def put(self, row: BenchRow, value: dict[str, Any]) -> None:
        path = self._path(row)
        if path is None:
            return
        atomic_write(path, json.dumps(value))


def _worker_init() -> None:
    """Small matrices: one OpenBLAS thread per worker (2 cores, many processes)."""
    os.environ["OPENBLAS_NUM_THREADS"] = "1"
    try:
        from threadpoolctl import threadpool_limits

        threadpool_limits(1)
    except ImportError:  # pragma: no cover - threadpoolctl is a dependency
        pass


def run_rows(rows: Sequence[BenchRow], *, executor: str = "local", workers: int = 1,
             scheduler: str | None = None, cache: RowCache | None = None,
             progress: Callable[[int, int, dict[str, Any]], None] | None = None,
             connect_timeout: float = 20.0) -> list[dict[str, Any]]:
    """Run every row not already cached; return the table rows in the order of ``rows``.

    Args:
        executor: ``local`` (``workers`` processes; 1 runs in this process) or ``dask``
            (a LocalCluster of ``workers`` processes, or the cluster at ``scheduler``).
        progress: called as ``progress(done, total, row_result)`` after each row.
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
    if progress is not None and done:
        progress(done, total, {})

    def finish(i: int, value: dict[str, Any]) -> None:
        nonlocal done
        cache.put(rows[i], value)
        results[i] = value
        done += 1
        if progress is not None:
            progress(done, total, value)

    if todo:
        if executor == "dask":
            _run_dask(rows, todo, workers, scheduler, finish, connect_timeout)
        elif workers == 1:
            _worker_init()
            for i in todo:
                finish(i, run_row(rows[i]))
        else:
            _run_processes(rows, todo, workers, finish)
    return [results[i] for i in range(len(rows))]


def _run_processes(rows, todo, workers, finish) -> None:
    from concurrent.futures import ProcessPoolExecutor, as_completed

    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    with ProcessPoolExecutor(max_workers=workers, initializer=_worker_init) as pool:
        futures = {pool.submit(run_row, rows[i]): i for i in todo}
        try:
            for fut in as_completed(futures):
                finish(futures[fut], fut.result())
        except BaseException:
            for fut in futures:
                fut.cancel()
            raise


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
            client = Client(scheduler, timeout=f"{connect_timeout}s")
        else:
            cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                   dashboard_address=None, silence_logs=logging.WARNING)
            client = Client(cluster)
    except (OSError, TimeoutError) as err:
        raise OfsmcError(f"cannot reach the Dask scheduler {scheduler!r}: {err}") from err
    try:
        client.run(_worker_init)
        futures = client.map(run_row, [rows[i] for i in todo], pure=False)
        index = {fut.key: i for fut, i in zip(futures, todo, strict=True)}
        for fut in as_completed(futures):
            finish(index[fut.key], fut.result())
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
