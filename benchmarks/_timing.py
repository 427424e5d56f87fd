"""Timing helpers shared by the benchmarks: medians of repeated batches, never one sample."""

from __future__ import annotations

import os
import time
from collections.abc import Callable

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")


def median_us(fn: Callable[[], object], *, number: int = 2000, repeat: int = 15) -> float:
    """Median over ``repeat`` batches of the mean time of one call, in µs."""
    for _ in range(max(1, number // 10)):
        fn()
    samples = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        samples.append((time.perf_counter() - t0) / number * 1e6)
    samples.sort()
    return samples[len(samples) // 2]


def run_jobs(work: Callable, jobs: list, workers: int, describe: Callable[[dict], str]) -> None:
    """Run ``work(job)`` for every job — in ``workers`` forked processes when more than one —
    and print each finished one (``describe`` of its record) with the elapsed time."""
    import sys

    t0 = time.perf_counter()
    if workers > 1 and jobs:
        import multiprocessing

        with multiprocessing.get_context("fork").Pool(workers) as pool:
            for k, rec in enumerate(pool.imap_unordered(work, jobs), 1):
                print(f"[{k}/{len(jobs)}] {describe(rec)} ({time.perf_counter() - t0:.0f} s)",
                      file=sys.stderr, flush=True)
    else:
        for k, job in enumerate(jobs, 1):
            rec = work(job)
            print(f"[{k}/{len(jobs)}] {describe(rec)} ({time.perf_counter() - t0:.0f} s)",
                  file=sys.stderr, flush=True)
