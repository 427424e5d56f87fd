"""Median µs per call of the model layer, beside one Pinocchio inverse-dynamics regressor call.

Target: the Slotine–Li regressor costs ≤ 2.5× one ``pin.computeJointTorqueRegressor`` call.
Run: ``python benchmarks/bench_model.py``.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np
import pinocchio as pin
from _timing import median_us

import ofsmc

TARGET = 2.5


def bench(name: str) -> dict[str, float]:
    robot = ofsmc.load_robot(name)
    rng = np.random.default_rng(0)
    q = robot.random_configuration(rng)
    v, vr, ar = rng.standard_normal((3, robot.nv))
    qp = robot.configuration(q)
    m, d = robot.model, robot.model.createData()
    out = {
        "pin.computeJointTorqueRegressor": median_us(
            lambda: pin.computeJointTorqueRegressor(m, d, qp, v, ar)),
        "regressor (Slotine–Li, checked)": median_us(lambda: robot.regressor(q, v, vr, ar)),
        "_full_regressor (loop path)": median_us(lambda: robot._full_regressor(q, v, vr, ar)),
        "mass_matrix": median_us(lambda: robot.mass_matrix(q)),
        "coriolis_matrix": median_us(lambda: robot.coriolis_matrix(q, v)),
        "gravity": median_us(lambda: robot.gravity(q)),
    }
    # composite adaptation's prediction model: the momentum and bias regressors (Y_p, Y_h),
    # the compiled tree's passes against the Pinocchio reference (10 N Coriolis evaluations)
    from ofsmc.dynamics.momentum import momentum_regressors
    from ofsmc.robot.momentum import bias_regressor, momentum_regressor

    full = ofsmc.load_robot(name, params="full")
    tree = full.compiled_tree()
    momentum_regressors(tree, q, v)  # compiled once
    out["Y_p, Y_h (compiled tree)"] = median_us(lambda: momentum_regressors(tree, q, v))
    out["Y_p, Y_h (Pinocchio reference)"] = median_us(
        lambda: (momentum_regressor(full, q, v), bias_regressor(full, q, v)), number=20)
    return out


def main() -> int:
    worst = checked = 0.0
    for name in ("panda", "ur5"):
        res = bench(name)
        base = res["pin.computeJointTorqueRegressor"]
        print(f"\n{name}: median µs per call (ratio to one computeJointTorqueRegressor)")
        for key, us in res.items():
            print(f"  {key:36s} {us:8.2f} µs  {us / base:5.2f}×")
        worst = max(worst, res["_full_regressor (loop path)"] / base)
        checked = max(checked, res["regressor (Slotine–Li, checked)"] / base)
    verdict = "meets" if worst <= TARGET else "misses"
    print(f"\nSlotine–Li regressor (loop path) / Y_id: worst {worst:.2f}× — {verdict} the "
          f"≤ {TARGET}× target; with the public shape checks: {checked:.2f}×")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
