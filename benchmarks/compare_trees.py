"""The fused loop's real-time factor of two source trees, measured in the same run.

``python benchmarks/compare_trees.py BEFORE AFTER [--rounds 5]`` runs the 1 kHz AOFBSMC closed
loop (5 s, RK4, full logging; the robots of :mod:`bench_sim`) once per round and robot in a
fresh process for each tree (``PYTHONPATH`` set to it), the trees alternating so that machine
load hits both alike, and prints the median real-time factor of each and their ratio. Use it
before and after a change of the hot path (``git archive`` each revision into a folder).
Each tree gets a fresh numba cache folder, filled by one untimed warm-up run (so neither
tree runs on kernels an earlier session compiled in another order). ``--cases
two_link_planar:masses,panda:full`` picks the cases.
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys

CASES = [("panda", "masses"), ("panda", "full"), ("two_link_planar", "masses"),
         ("ur5", "masses"), ("kinova", "masses")]
_SNIPPET = r"""
import dataclasses, json, sys
from ofsmc.scenarios import default_scenario, run_scenario
robot, params = sys.argv[1], sys.argv[2]
scn = default_scenario(robot, "aofbsmc")
scn = dataclasses.replace(scn, params=params, sim=dataclasses.replace(scn.sim, duration=5.0))
res = run_scenario(scn, design=False)
assert res.status == "ok" and res.meta["path"] == "compiled", res.meta["path"]
print(json.dumps(res.meta["real_time_factor"]))
"""


_CACHES: dict[str, str] = {}


def rtf(tree: str, robot: str, params: str) -> float:
    if tree not in _CACHES:
        import tempfile

        _CACHES[tree] = tempfile.mkdtemp(prefix="ofsmc-compare-")
    env = dict(os.environ, PYTHONPATH=os.path.abspath(tree), OPENBLAS_NUM_THREADS="1",
               NUMBA_CACHE_DIR=_CACHES[tree])
    out = subprocess.run([sys.executable, "-c", _SNIPPET, robot, params], env=env,
                         capture_output=True, text=True, cwd=os.path.abspath(tree))
    if out.returncode != 0:
        raise SystemExit(f"{tree} {robot} {params}: the run failed\n{out.stderr[-3000:]}")
    return float(json.loads(out.stdout.strip().splitlines()[-1]))


def main(argv: list[str]) -> int:
    rounds = int(argv[argv.index("--rounds") + 1]) if "--rounds" in argv else 5
    cases = CASES
    if "--cases" in argv:
        cases = [tuple(c.split(":")) for c in argv[argv.index("--cases") + 1].split(",")]
    skip = {argv[i + 1] for i, a in enumerate(argv) if a in ("--rounds", "--cases")}
    trees = [a for a in argv if not a.startswith("--") and a not in skip][:2]
    if len(trees) != 2:
        print(__doc__)
        return 2
    for tree in trees:  # warm each tree's numba cache
        for case in cases:
            rtf(tree, *case)
    got = {(t, c): [] for t in trees for c in cases}
    for _ in range(rounds):
        for case in cases:
            for tree in trees:
                got[(tree, case)].append(rtf(tree, *case))
    print(f"{'robot':16s} {'params':7s} {'before':>9s} {'after':>9s} {'ratio':>6s}")
    for case in cases:
        b, a = (statistics.median(got[(t, case)]) for t in trees)
        print(f"{case[0]:16s} {case[1]:7s} {b:8.1f}× {a:8.1f}× {a / b:6.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
