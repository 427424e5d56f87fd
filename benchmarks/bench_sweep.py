"""Wall time of the default ``ofsmc bench`` sweep on 1 and 2 local workers, no cache.

Target: ≥ 1.7× speed-up with 2 workers on this 2-core machine.
Run: ``python benchmarks/bench_sweep.py [--duration S]`` (default: the CLI's 8 s per row).
"""

from __future__ import annotations

import argparse
import os
import sys
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from ofsmc.bench import DEFAULT_CONTROLLERS, DEFAULT_ROBOTS, make_rows, run_rows

TARGET = 1.7


def main(argv=None) -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--duration", type=float, default=8.0)
    args = parser.parse_args(argv)
    rows = make_rows(DEFAULT_ROBOTS, DEFAULT_CONTROLLERS, noise=(0.0, 1.0), mismatch=(0.5,),
                     duration=args.duration)
    walls = {}
    for workers in (1, 2):
        t0 = time.perf_counter()
        run_rows(rows, workers=workers)
        walls[workers] = time.perf_counter() - t0
        print(f"{len(rows)} rows × {args.duration:g} s on {workers} worker(s): "
              f"{walls[workers]:6.1f} s wall", flush=True)
    speedup = walls[1] / walls[2]
    verdict = "meets" if speedup >= TARGET else "misses"
    print(f"speed-up 2 vs 1 worker: {speedup:.2f}× — {verdict} the ≥ {TARGET}× target "
          f"({os.cpu_count()} cores)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
