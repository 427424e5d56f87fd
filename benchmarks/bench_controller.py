"""Median µs of one AOFBSMC controller step, beside the Pinocchio calls the step makes.

The step makes two ``pin.computeJointTorqueRegressor`` calls (the Slotine–Li polarization);
everything else is the sample's checks (shape, finiteness, plausibility, time order, the
snapshot that rolls a bad sample back), the observer update, the reference, and the law,
adaptation and saturation kernels. Target (issue 12): the step costs ≤ 0.5× those calls.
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


def bench(name: str) -> dict[str, float]:
    robot = ofsmc.load_robot(name)
    q0 = robot.posture()
    ref = Sinusoid(robot.nv, amplitude=0.2, frequency=0.25, offset=q0)
    ctl = make_controller(ControllerSpec(name="aofbsmc"), robot, ref, 1e-3)
    ctl.reset(q0)
    rng = np.random.default_rng(0)
    offset = 0.01 * rng.standard_normal(robot.nv)
    state = {"t": 0.0}

    def step() -> None:  # the measured position follows the reference, 0.01 rad off
        t = state["t"] = state["t"] + 1e-3
        ctl.step(t, ref(t)[0] + offset)

    m, d = robot.model, robot.model.createData()
    m0 = robot._model_nog
    d0 = m0.createData()
    qp = robot.configuration(q0)
    v, a = rng.standard_normal((2, robot.nv))
    z = np.zeros(robot.nv)
    y1 = median_us(lambda: pin.computeJointTorqueRegressor(m, d, qp, v, a))
    y2 = median_us(lambda: pin.computeJointTorqueRegressor(m0, d0, qp, v, z))
    reference = median_us(lambda: ref(0.3))
    return {"step": median_us(step), "pinocchio calls": y1 + y2, "reference alone": reference,
            "p": robot.parameterization.size}


def main() -> int:
    worst = 0.0
    for name in ("panda", "ur5"):
        r = bench(name)
        ratio = r["step"] / r["pinocchio calls"]
        worst = max(worst, ratio)
        print(f"{name:6s} p={int(r['p']):3d}  AOFBSMC step {r['step']:6.2f} µs   its Pinocchio "
              f"calls {r['pinocchio calls']:6.2f} µs   ratio {ratio:4.2f}×   "
              f"(of which reference {r['reference alone']:4.2f} µs)")
    verdict = "meets" if worst <= TARGET else "misses"
    print(f"worst ratio {worst:.2f}× — {verdict} the ≤ {TARGET}× target")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
