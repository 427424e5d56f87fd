"""Worker pools (:mod:`ofsmc._pool`): every item's result reaches the caller, one OpenBLAS
thread per worker, Ctrl-C left to the parent, and an error in the caller's hand stops the pool
at once."""

from __future__ import annotations

import os
import signal

import pytest

from ofsmc._pool import run_in_pool


def _square(x: int) -> int:
    return x * x


def _worker_setup(_: int) -> tuple:
    return (os.environ.get("OPENBLAS_NUM_THREADS"), signal.getsignal(signal.SIGINT))


def test_every_result_reaches_the_caller() -> None:
    got: list[int] = []
    run_in_pool(_square, range(12), 2, got.append)
    assert sorted(got) == [x * x for x in range(12)]


def test_workers_have_one_blas_thread_and_ignore_ctrl_c() -> None:
    got: list[tuple] = []
    run_in_pool(_worker_setup, range(4), 2, got.append)
    assert all(g == ("1", signal.SIG_IGN) for g in got), got


def test_an_error_in_each_stops_the_pool_and_reaches_the_caller() -> None:
    seen: list[int] = []

    def each(value: int) -> None:
        seen.append(value)
        raise RuntimeError("the caller stops")

    with pytest.raises(RuntimeError, match="the caller stops"):
        run_in_pool(_square, range(50), 2, each)
    assert len(seen) == 1
