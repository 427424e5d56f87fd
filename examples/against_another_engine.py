"""The default controllers against another engine's physics (README "Against another engine").

For panda, ur5 and kinova, each controller runs 8 s of the default reference with θ̂(0) = θ and
no noise, on:

1. the Pinocchio plant (the controller's own model: only the control law is under test);
2. the MuJoCo plant with no extra effect (the same dynamics through another engine);
3. MuJoCo with the URDF's joint damping (``plant.damping=urdf``);
4. MuJoCo with a rotor armature of 0.01 kg·m² on every joint (``plant.armature=0.01``);
5. on 3 and 4, the adaptive controllers again with the joints' friction and armature columns
   in θ (``--friction --armature``), started at zero: adaptation has to find them.

Prints a Markdown table (worst joint's RMS tracking error [rad], after the 1 s transient).
Run: ``python examples/against_another_engine.py [--duration S] [--json OUT]``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np

from ofsmc.scenarios import default_scenario, run_scenario
from ofsmc.scenarios.base import scenario_robot
from ofsmc.sim import PlantConfig

ROBOTS = ("panda", "ur5", "kinova")
CONTROLLERS = ("smc", "asmc", "aofbsmc", "ct")
PLANTS = {
    "Pinocchio": PlantConfig(),
    "MuJoCo": PlantConfig(engine="mujoco"),
    "MuJoCo + URDF damping": PlantConfig(engine="mujoco", damping="urdf"),
    "MuJoCo + armature 0.01": PlantConfig(engine="mujoco", armature=0.01),
}
ADAPTIVE = ("asmc", "aofbsmc")


def run(robot: str, controller: str, plant: PlantConfig, duration: float, columns: bool
        ) -> float | None:
    scn = default_scenario(robot, controller)
    scn = dataclasses.replace(scn, plant=plant,
                              sim=dataclasses.replace(scn.sim, duration=duration))
    if columns:  # friction and armature columns in θ, estimated from zero
        scn = dataclasses.replace(scn, friction=True, armature=True)
        model = scenario_robot(scn)
        theta = model.theta.copy()
        theta[model.parameterization.inertial_size:] = 0.0
        scn = dataclasses.replace(scn, controller=dataclasses.replace(
            scn.controller, theta_hat=tuple(theta)))
    res = run_scenario(scn, design=False)
    if res.status != "ok":
        return None
    return float(np.max(res.metrics()["rms_error_after"]))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--duration", type=float, default=8.0)
    parser.add_argument("--json", help="also write the numbers as JSON")
    args = parser.parse_args(argv)
    rows = []
    for robot in ROBOTS:
        for ctl in CONTROLLERS:
            row = {"robot": robot, "controller": ctl}
            for label, plant in PLANTS.items():
                row[label] = run(robot, ctl, plant, args.duration, False)
                if ctl in ADAPTIVE and plant.has_effects:
                    row[label + ", with columns"] = run(robot, ctl, plant, args.duration, True)
            rows.append(row)
            print(row, file=sys.stderr, flush=True)
    cols = ["Pinocchio", "MuJoCo", "MuJoCo + URDF damping", "MuJoCo + URDF damping, with columns",
            "MuJoCo + armature 0.01", "MuJoCo + armature 0.01, with columns"]
    print("| robot | controller | " + " | ".join(cols) + " |")
    print("|---|---|" + "---|" * len(cols))
    for row in rows:
        cells = ["—" if row.get(c) is None and c.endswith("columns") else
                 ("diverged" if row.get(c) is None else f"{row[c]:.2e}") for c in cols]
        print(f"| {row['robot']} | {row['controller']} | " + " | ".join(cells) + " |")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(rows, fh, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
