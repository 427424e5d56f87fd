"""Worker processes of ofsmc's pools (the benchmark's local executor, ``ofsmc paper``): one
OpenBLAS thread each, Ctrl-C left to the parent, and no worker outliving its parent."""

from __future__ import annotations

import os

__all__ = ["die_with_parent", "fork_pool", "run_in_pool", "worker_init"]


def fork_pool(workers: int):
    """A ``multiprocessing`` pool of ``workers`` forked processes set up by
    :func:`worker_init` (forked: they inherit the kernels the parent loaded)."""
    import multiprocessing

    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    return multiprocessing.get_context("fork").Pool(workers, initializer=worker_init)


def run_in_pool(func, items, workers: int, each) -> None:
    """``func`` over ``items`` in a :func:`fork_pool` of ``workers``, ``each(value)`` in this
    process as each ends (in the order they end). On Ctrl-C, an error, or one that ``each``
    raises, the workers are terminated at once (what they were running is lost, what had
    ended is the caller's)."""
    pool = fork_pool(workers)
    try:
        for value in pool.imap_unordered(func, items):
            each(value)
        pool.close()
    except BaseException:
        pool.terminate()
        raise
    finally:
        pool.join()


def worker_init() -> None:
    """A worker process: one OpenBLAS thread and one thread for ``simulate_many``'s loops (2
    cores, many processes); Ctrl-C is the parent's
    to handle (it stops the pool); and the worker dies with its parent, even after SIGKILL."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)  # the pool's terminate() must end the worker
    die_with_parent()
    os.environ["OPENBLAS_NUM_THREADS"] = "1"
    os.environ["OFSMC_THREADS"] = "1"  # simulate_many's loops: the pool is the parallelism
    try:
        from threadpoolctl import threadpool_limits

        threadpool_limits(1)
    except ImportError:  # pragma: no cover - threadpoolctl is a dependency
        pass


def die_with_parent() -> None:
    """Linux: ask the kernel to SIGKILL this process when its parent dies
    (``prctl(PR_SET_PDEATHSIG)``); everywhere: a watchdog thread that exits when the parent
    process is gone (re-parented), checked every 0.5 s."""
    import threading
    import time

    parent = os.getppid()
    try:
        import ctypes
        import signal

        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, int(signal.SIGKILL), 0, 0, 0)  # PR_SET_PDEATHSIG = 1
    except (OSError, AttributeError):  # pragma: no cover - not Linux
        pass

    def watch() -> None:
        while True:
            time.sleep(0.5)
            if os.getppid() != parent:
                os._exit(1)

    threading.Thread(target=watch, daemon=True, name="ofsmc-parent-watch").start()
