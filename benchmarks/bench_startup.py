"""How fast the house opens: ``ofsmc --help`` and ``import ofsmc.errors`` in a fresh Python,
medians of 7 runs each, beside a bare ``python -c pass`` measured in the same run (the
interpreter's own start). The facade is lazy (PEP 562): neither loads numba nor Pinocchio.
Target: ``ofsmc --help`` ≤ 0.3 s. Run: ``python benchmarks/bench_startup.py``.
"""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import time

TARGET_HELP = 0.3
COMMANDS = {
    "python -c pass": [sys.executable, "-c", "pass"],
    "import ofsmc.errors": [sys.executable, "-c", "import ofsmc.errors"],
    "ofsmc --help": [sys.executable, "-m", "ofsmc", "--help"],
    "import ofsmc.errors loads neither numba nor pinocchio": [
        sys.executable, "-c", "import sys, ofsmc.errors; "
        "assert 'numba' not in sys.modules and 'pinocchio' not in sys.modules"],
}


def wall(cmd: list[str], repeats: int = 7) -> float:
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True, capture_output=True, env=env)
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main() -> int:
    out = {name: wall(cmd) for name, cmd in COMMANDS.items()}
    for name, seconds in out.items():
        print(f"{name:55s} {seconds * 1e3:7.0f} ms")
    ok = out["ofsmc --help"] <= TARGET_HELP
    print(f"ofsmc --help: {out['ofsmc --help']:.3f} s (target ≤ {TARGET_HELP} s): "
          f"{'meets' if ok else 'misses'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
