"""Median µs of one AOFBSMC controller step, beside the Pinocchio calls the step makes.

In 0.1 the step made two ``pin.computeJointTorqueRegressor`` calls (the Slotine–Li
polarization) plus the sample's checks, the observer, the reference and the law's kernels. Now
it is one compiled call (:mod:`ofsmc.control.realtime`: checks, reference, observer, recursive
Slotine–Li law, adaptation, saturation, commit-if-finite); the same step in Python (the same
functions called one by one) is timed beside it. Target (issue 12): the step costs ≤ 0.5× those
two Pinocchio calls. ``params="full"`` (p = 10 per body).
Run: ``python benchmarks/bench_controller.py``.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np
import pinocchio as pin
from _timing import median_us

import ofsmc
from ofsmc.control import ControllerSpec, make_controller
from ofsmc.reference import Sinusoid

TARGET = 0.5


def step_us(robot, ref, q0, compiled: bool) -> float:
    ctl = make_controller(ControllerSpec(name="aofbsmc"), robot, ref, 1e-3)
    ctl.step_mode = "compiled" if compiled else "kernels"
    ctl.reset(q0)
    rng = np.random.default_rng(0)
    offset = 0.01 * rng.standard_normal(robot.nv)
    # the measured positions follow the reference, 0.01 rad off (computed before timing: the
    # caller's reference is not the controller's cost)
    Q = ref.sample(np.arange(400_000) * 1e-3)[0] + offset
    state = {"k": 0}

    def step() -> None:
        k = state["k"] = state["k"] + 1
        ctl.step(k * 1e-3, Q[k])

    return median_us(step)


def bench(name: str) -> dict[str, float]:
    robot = ofsmc.load_robot(name, params="full")
    q0 = robot.posture()
    ref = Sinusoid(robot.nv, amplitude=0.2, frequency=0.25, offset=q0)
    rng = np.random.default_rng(0)

    m, d = robot.model, robot.model.createData()
    m0 = robot._model_nog
    d0 = m0.createData()
    qp = robot.configuration(q0)
    v, a = rng.standard_normal((2, robot.nv))
    z = np.zeros(robot.nv)
    y1 = median_us(lambda: pin.computeJointTorqueRegressor(m, d, qp, v, a))
    y2 = median_us(lambda: pin.computeJointTorqueRegressor(m0, d0, qp, v, z))
    reference = median_us(lambda: ref(0.3))
    return {"step": step_us(robot, ref, q0, True), "python step": step_us(robot, ref, q0, False),
            "pinocchio calls": y1 + y2, "reference alone": reference,
            "p": robot.parameterization.size}


def main() -> int:
    worst = 0.0
    for name in ("panda", "ur5"):
        r = bench(name)
        ratio = r["step"] / r["pinocchio calls"]
        worst = max(worst, ratio)
        print(f"{name:6s} p={int(r['p']):3d}  AOFBSMC step {r['step']:6.2f} µs (compiled; "
              f"{r['python step']:5.2f} µs step in Python)   the Pinocchio regressor pair "
              f"{r['pinocchio calls']:5.2f} µs   ratio {ratio:4.2f}×   (a Python reference call "
              f"{r['reference alone']:4.2f} µs)")
    verdict = "meets" if worst <= TARGET else "misses"
    print(f"worst ratio {worst:.2f}× — {verdict} the ≤ {TARGET}× target")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
