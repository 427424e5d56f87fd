"""One AOFBSMC control sample as a real-time loop calls it, beside the Pinocchio calls a Python
step of the same law makes, and its latency distribution.

In 0.1 the step made two ``pin.computeJointTorqueRegressor`` calls (the Slotine–Li
polarization) plus the sample's checks, the observer, the reference and the law's kernels. Now
``Controller.update(t, period, q)`` is one compiled call (:mod:`ofsmc.control.sample`: checks,
reference, observer, recursive Slotine–Li law with Yᵀs, adaptation, saturation,
commit-if-finite) that allocates nothing; ``step`` is the same sample into a new buffer. Printed
per robot (``params="full"``, p = 10 per body), medians in µs measured in the same run:

- ``update`` and ``step``, and the bare compiled call (what the Python wrapper adds is the
  difference); the same sample inside a compiled loop (what the call itself adds);
- the two Pinocchio regressor calls, and the ratio ``update`` / those (issue 21: ≤ 0.5×);
- the latency of ``update`` over 10⁶ calls, gc on, one ``perf_counter_ns`` pair per call:
  p50, p99, p99.9, max (issue 21: p99.9 ≤ 3× p50).

Run: ``python benchmarks/bench_controller.py [--calls N]``.
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np
import pinocchio as pin
from _timing import median_us

import ofsmc
from ofsmc.control import ControllerSpec, make_controller
from ofsmc.control import sample as S
from ofsmc.reference import Sinusoid

TARGET = 0.5
TAIL = 3.0


def _controller(robot, ref, q0):
    ctl = make_controller(ControllerSpec(name="aofbsmc"), robot, ref, 1e-3)
    ctl.reset(q0)
    return ctl


def _positions(robot, ref, n):
    """The measured positions follow the reference, 0.01 rad off (made before timing: the
    caller's reference is not the controller's cost)."""
    offset = 0.01 * np.random.default_rng(0).standard_normal(robot.nv)
    return np.ascontiguousarray(ref.sample(np.arange(n) * 1e-3)[0] + offset)


def _loop():
    from numba import njit

    @njit(cache=False)
    def loop(m, t0, Q, lim, F, I, X, XI, W, out):
        c, s, w, o = S.unpack(F, I, X, XI, W, out)
        none = np.zeros(0)
        acc = 0
        for k in range(m):
            acc += S.control_sample(t0 + k * 1e-3, math.nan, Q[k % Q.shape[0]], none, lim,
                                    False, c, s, w, o)
        return acc

    return loop


def bench(name: str, calls: int) -> dict[str, float]:
    robot = ofsmc.load_robot(name, params="full")
    q0 = robot.posture()
    ref = Sinusoid(robot.nv, amplitude=0.2, frequency=0.25, offset=q0)
    Q = _positions(robot, ref, max(calls, 400_000) + 2000)
    out: dict[str, float] = {"p": robot.parameterization.size}

    ctl = _controller(robot, ref, q0)
    state = {"k": 0}

    def update() -> None:
        k = state["k"] = state["k"] + 1
        ctl.update(k * 1e-3, 1e-3, Q[k])

    out["update"] = median_us(update)
    ctl2 = _controller(robot, ref, q0)
    state2 = {"k": 0}

    def step() -> None:
        k = state2["k"] = state2["k"] + 1
        ctl2.step(k * 1e-3, Q[k])

    out["step"] = median_us(step)
    ctl3 = _controller(robot, ref, q0)
    rt, lim, none, buf = ctl3.__dict__["_rt"], ctl3.limits, np.zeros(0), np.zeros(
        ctl3.__dict__["_rt"].out_size)
    state3 = {"k": 0}

    def bare() -> None:
        k = state3["k"] = state3["k"] + 1
        S.step_kernel(k * 1e-3, 1e-3, Q[k], none, lim, rt.F, rt.I, rt.X, rt.XI, rt.W, buf)

    out["bare call"] = median_us(bare)
    loop = _loop()
    ctl4 = _controller(robot, ref, q0)
    rt4 = ctl4.__dict__["_rt"]
    args = (ctl4.limits, rt4.F, rt4.I, rt4.X, rt4.XI, rt4.W, np.zeros(rt4.out_size))
    loop(10, 0.0, Q, *args)
    samples = []
    for r in range(7):
        t0 = time.perf_counter()
        loop(20_000, 1.0 + r * 30.0, Q, *args)
        samples.append((time.perf_counter() - t0) / 20_000 * 1e6)
    out["in a compiled loop"] = sorted(samples)[3]

    m, d = robot.model, robot.model.createData()
    m0 = robot._model_nog
    d0 = m0.createData()
    qp = robot.configuration(q0)
    v, a = np.random.default_rng(0).standard_normal((2, robot.nv))
    z = np.zeros(robot.nv)
    out["pinocchio calls"] = (median_us(lambda: pin.computeJointTorqueRegressor(m, d, qp, v, a))
                              + median_us(lambda: pin.computeJointTorqueRegressor(m0, d0, qp, v,
                                                                                   z)))
    # the latency distribution of update(): 10⁶ calls, gc on
    ctl5 = _controller(robot, ref, q0)
    upd, clock = ctl5.update, time.perf_counter_ns
    lat = np.empty(calls, dtype=np.int64)
    times = np.arange(calls + 1000) * 1e-3
    for k in range(1, 1000):
        upd(times[k].item(), 1e-3, Q[k])
    for k in range(calls):
        t = times[k + 1000].item()
        q = Q[k + 1000]
        t0 = clock()
        upd(t, 1e-3, q)
        lat[k] = clock() - t0
    p50, p99, p999 = np.percentile(lat, [50, 99, 99.9]) / 1e3
    out.update({"p50": p50, "p99": p99, "p99.9": p999, "max": lat.max() / 1e3})
    return out


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    calls = int(argv[argv.index("--calls") + 1]) if "--calls" in argv else 1_000_000
    worst, worst_tail = 0.0, 0.0
    for name in ("panda", "ur5"):
        r = bench(name, calls)
        ratio = r["update"] / r["pinocchio calls"]
        tail = r["p99.9"] / r["p50"]
        worst, worst_tail = max(worst, ratio), max(worst_tail, tail)
        print(f"{name:6s} p={int(r['p']):3d}  update {r['update']:5.2f} µs  step "
              f"{r['step']:5.2f}  bare compiled call {r['bare call']:5.2f}  in a compiled loop "
              f"{r['in a compiled loop']:5.2f}   Pinocchio regressor pair "
              f"{r['pinocchio calls']:5.2f} µs   ratio {ratio:4.2f}×")
        print(f"        latency of update over {calls:.0e} calls (gc on): p50 {r['p50']:.2f}  "
              f"p99 {r['p99']:.2f}  p99.9 {r['p99.9']:.2f}  max {r['max']:.1f} µs  "
              f"(p99.9/p50 {tail:.2f})")
    print(f"worst ratio {worst:.2f}× — {'meets' if worst <= TARGET else 'misses'} the ≤ "
          f"{TARGET}× target; worst p99.9/p50 {worst_tail:.2f} — "
          f"{'meets' if worst_tail <= TAIL else 'misses'} the ≤ {TAIL}× target")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
