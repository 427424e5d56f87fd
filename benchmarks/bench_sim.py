"""Real-time factor of the 1 kHz AOFBSMC closed loop (RK4, 1 substep, full logging).

On panda and two_link_planar, each run 3 times (median); if mujoco is installed, beside a MuJoCo
Python PD loop (``mj_step`` at 1 ms, joint torques in ``qfrc_applied``, gains scaled to the
effective inertia) on the same URDF (visual and collision elements stripped, since MuJoCo cannot
read every mesh format; Panda's fingers stay free there), in the same run.
Target: panda ≥ 40× real time.  Run: ``python benchmarks/bench_sim.py``.
"""

from __future__ import annotations

import os
import re
import statistics
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np

from ofsmc.scenarios import default_scenario, run_scenario

DURATION = 5.0
TARGET = 40.0


def ofsmc_rtf(robot: str) -> float:
    import dataclasses

    scn = default_scenario(robot, "aofbsmc")
    scn = dataclasses.replace(scn, sim=dataclasses.replace(scn.sim, duration=DURATION))
    rtfs = []
    for _ in range(3):
        res = run_scenario(scn, design=False)
        rtfs.append(res.meta["real_time_factor"])
    return statistics.median(rtfs)


def mujoco_rtf(robot: str) -> float | None:
    try:
        import mujoco
    except ImportError:
        return None
    from ofsmc.robot import load_robot

    r = load_robot(robot)
    text = Path(r.source.urdf).read_text()
    text = re.sub(r"<visual>.*?</visual>|<collision>.*?</collision>", "", text, flags=re.S)
    # MuJoCo rejects point masses: give zero principal moments a negligible value
    text = re.sub(r'(ixx|iyy|izz)="0(\.0*)?"', r'\1="1e-6"', text)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "robot.urdf"
        path.write_text(text)
        model = mujoco.MjModel.from_xml_path(str(path))
    model.opt.timestep = 1e-3
    data = mujoco.MjData(model)
    n = round(DURATION / 1e-3)
    nv = model.nv
    mujoco.mj_forward(model, data)
    full = np.zeros((nv, nv))
    mujoco.mj_fullM(model, data, full)
    m_eff = 1.0 / np.diag(np.linalg.inv(full))  # same scaling rule as ofsmc's defaults
    kp, kd = 100.0 * m_eff, 20.0 * m_eff
    qd = np.zeros(nv)
    log = np.empty((n, nv))
    rtfs = []
    for _ in range(3):
        mujoco.mj_resetData(model, data)
        t0 = time.perf_counter()
        for k in range(n):
            data.qfrc_applied[:] = kp * (qd - data.qpos[:nv]) - kd * data.qvel
            mujoco.mj_step(model, data)
            log[k] = data.qpos[:nv]
        rtfs.append(DURATION / (time.perf_counter() - t0))
    return statistics.median(rtfs)


def main() -> int:
    print(f"1 kHz closed loop, {DURATION:g} s simulated, median of 3 runs")
    for robot in ("panda", "two_link_planar"):
        ours = ofsmc_rtf(robot)
        mj = mujoco_rtf(robot)
        extra = "" if mj is None else f"   MuJoCo PD loop {mj:7.1f}×   ratio {ours / mj:4.2f}"
        print(f"{robot:16s} ofsmc AOFBSMC {ours:6.1f}× real time{extra}")
        if robot == "panda":
            verdict = "meets" if ours >= TARGET else "misses"
            print(f"{'':16s} target ≥ {TARGET:g}× on panda: {verdict}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
