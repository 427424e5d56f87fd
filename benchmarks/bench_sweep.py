"""Wall time of the default ``ofsmc bench`` sweep (90 rows × 8 s) on 2 local workers, no cache:
the fused compiled path against the Pinocchio path (0.1's loop) in the same run, and the two
tables compared row by row.

Targets (issue 12): compiled wall ≤ 1/5 of the Pinocchio path's; the same table to 1e-9.
Run: ``python benchmarks/bench_sweep.py [--duration S] [--workers N]``.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from ofsmc.bench import DEFAULT_CONTROLLERS, DEFAULT_ROBOTS, make_rows, run_rows

METRICS = ("rms_error", "max_error", "rms_torque", "chattering", "saturated")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--duration", type=float, default=8.0)
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args(argv)
    tables, walls = {}, {}
    for path in ("compiled", "pinocchio", "compiled"):  # compiled twice: warm and measured
        rows = make_rows(DEFAULT_ROBOTS, DEFAULT_CONTROLLERS, noise=(0.0, 1.0), mismatch=(0.5,),
                         duration=args.duration, path=path)
        t0 = time.perf_counter()
        tables[path] = run_rows(rows, workers=args.workers)
        walls[path] = time.perf_counter() - t0
    n = len(tables["compiled"])
    print(f"{n} rows × {args.duration:g} s on {args.workers} workers: compiled "
          f"{walls['compiled']:.1f} s, Pinocchio path {walls['pinocchio']:.1f} s wall: "
          f"ratio {walls['compiled'] / walls['pinocchio']:.3f} (target ≤ 0.2)")
    worst, where = 0.0, ""
    for a, b in zip(tables["compiled"], tables["pinocchio"], strict=True):
        for key in METRICS:
            x, y = a[key], b[key]
            if x is None or y is None:
                continue
            d = abs(x - y) / max(1.0, abs(y))
            if d > worst or (math.isnan(d)):
                worst, where = d, f"{a['robot']} {a['controller']} noise {a['noise']} {key}"
        if a["status"] != b["status"]:
            print(f"status differs: {a['robot']} {a['controller']}: {a['status']} vs "
                  f"{b['status']}")
    print(f"largest relative difference of the table's metrics: {worst:.3g} ({where})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
