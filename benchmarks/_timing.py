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
