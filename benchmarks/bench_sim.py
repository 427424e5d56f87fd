"""Real-time factor of the 1 kHz AOFBSMC closed loop (RK4, 1 substep, full logging), on the
fused compiled path and on the Pinocchio path, beside a MuJoCo Python PD loop in the same run.

Robots: panda (``params=masses`` and ``full``), two_link_planar, ur5, kinova; each measurement
is the median of 5 runs, the three loops interleaved so that machine load hits them alike. The
MuJoCo loop is ``mj_step`` at 1 ms with joint torques in ``qfrc_applied`` and PD gains scaled to
the effective inertia, with MuJoCo's default Euler integrator and, like for like with ofsmc's
plant, with its RK4, on the same URDF (visual and collision elements stripped, since MuJoCo
cannot read every mesh format; the model ofsmc's MuJoCo plant builds, with the same locked
fingers). Beside them: ofsmc's AOFBSMC (its compiled step each sample) on the MuJoCo plant
(issue 13), against the fused loop on the Pinocchio plant.
Target (issue 12): the fused loop ≥ 1.0× the MuJoCo loop on panda.
Run: ``python benchmarks/bench_sim.py [--json] [--docs]`` (``--docs`` writes the table of
docs/speed.md).
"""

from __future__ import annotations

import os
import statistics
import sys
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np

from ofsmc.scenarios import default_scenario, run_scenario

DURATION = 5.0
TARGET = 1.0  # × the MuJoCo PD loop


def ofsmc_rtf(robot: str, params: str, path: str, repeat: int = 1,
              plant: str = "pinocchio") -> list[float]:
    import dataclasses

    from ofsmc.sim import PlantConfig

    scn = default_scenario(robot, "aofbsmc", params=params)
    run_path = "auto" if path == "step" else path  # "step": what auto picks for MuJoCo
    scn = dataclasses.replace(scn, plant=PlantConfig(engine=plant),
                              sim=dataclasses.replace(scn.sim, duration=DURATION, path=run_path))
    out = []
    for _ in range(repeat):
        res = run_scenario(scn, design=False)
        assert res.meta["path"] == path, res.meta["path"]
        out.append(res.meta["real_time_factor"])
    return out


def mujoco_rtf(robot: str, repeat: int = 1, integrator: str = "Euler") -> list[float] | None:
    """A plain MuJoCo PD loop in Python on the model ofsmc's MuJoCo plant builds from the URDF
    (the same locked joints, contacts off)."""
    try:
        import mujoco
    except ImportError:
        return None
    from _mujoco_pd import ofsmc_model, pd_gains

    model = ofsmc_model(robot)
    model.opt.timestep = 1e-3
    model.opt.integrator = getattr(mujoco.mjtIntegrator, f"mjINT_{integrator.upper()}")
    data = mujoco.MjData(model)
    n = round(DURATION / 1e-3)
    nv = model.nv
    kp, kd = pd_gains(model)
    qd = np.zeros(nv)
    log = np.empty((n, nv))
    rtfs = []
    for _ in range(repeat):
        mujoco.mj_resetData(model, data)
        t0 = time.perf_counter()
        for k in range(n):
            data.qfrc_applied[:] = kp * (qd - data.qpos[:nv]) - kd * data.qvel
            mujoco.mj_step(model, data)
            log[k] = data.qpos[:nv]
        rtfs.append(DURATION / (time.perf_counter() - t0))
    return rtfs


CASES = (("panda", "masses"), ("panda", "full"), ("two_link_planar", "masses"),
         ("ur5", "masses"), ("kinova", "masses"))
REPEAT = 5


def main(argv: list[str] | None = None) -> int:
    import json

    argv = sys.argv[1:] if argv is None else argv
    rows = []
    for robot, params in CASES:
        ofsmc_rtf(robot, params, "compiled")  # compile / load the kernels and the tree
        fused, pin_path, mj, mj4, on_mj = [], [], [], [], []
        for _ in range(REPEAT):  # interleaved
            fused += ofsmc_rtf(robot, params, "compiled")
            pin_path += ofsmc_rtf(robot, params, "pinocchio")
            m = mujoco_rtf(robot)
            if m is not None:
                mj += m
                mj4 += mujoco_rtf(robot, integrator="RK4") or []
                on_mj += ofsmc_rtf(robot, params, "step", plant="mujoco")
        row = {"robot": robot, "params": params, "fused": statistics.median(fused),
               "pinocchio": statistics.median(pin_path),
               "mujoco": statistics.median(mj) if mj else None,
               "mujoco_rk4": statistics.median(mj4) if mj4 else None,
               "on_mujoco": statistics.median(on_mj) if on_mj else None}
        rows.append(row)
    if "--json" in argv:
        print(json.dumps(rows))
        return 0
    print(f"1 kHz AOFBSMC closed loop, {DURATION:g} s simulated, median of {REPEAT} interleaved "
          "runs, real-time factors")
    print(f"{'robot':16s} {'params':7s} {'fused':>8s} {'Pinocchio':>10s} {'MuJoCo PD':>10s} "
          f"{'fused/MuJoCo':>13s} {'MuJoCo RK4':>11s} {'fused/RK4':>10s} "
          f"{'fused/Pinocchio':>16s} {'on MuJoCo plant':>16s} {'MuJoCo/Pinocchio plant':>23s}")
    for r in rows:
        mj, mj4 = r["mujoco"], r["mujoco_rk4"]
        print(f"{r['robot']:16s} {r['params']:7s} {r['fused']:7.1f}× {r['pinocchio']:9.1f}× "
              + (f"{mj:9.1f}× {r['fused'] / mj:12.2f}× {mj4:10.1f}× {r['fused'] / mj4:9.2f}×"
                 if mj else f"{'—':>10s} {'—':>13s} {'—':>11s} {'—':>10s}")
              + f" {r['fused'] / r['pinocchio']:15.2f}×"
              + (f" {r['on_mujoco']:15.1f}× {r['on_mujoco'] / r['fused']:22.2f}×"
                 if r["on_mujoco"] else ""))
    panda = [r for r in rows if r["robot"] == "panda" and r["mujoco"]]
    for r in panda:
        verdict = "meets" if r["fused"] >= TARGET * r["mujoco"] else "misses"
        print(f"panda {r['params']}: fused ≥ {TARGET:g}× the MuJoCo loop: {verdict}")
    if "--docs" in argv:  # the table of docs/speed.md, from this run
        from _docs import write_section

        write_section("speed.md", "bench_sim", docs_table(rows))
    return 0


def docs_table(rows: list[dict]) -> str:
    """The real-time factors as the table of ``docs/speed.md``."""
    import platform

    def x(v, fmt="{:.1f}×"):
        return "—" if v is None else fmt.format(v)

    lines = [f"| 1 kHz AOFBSMC, RK4, full logging, {DURATION:g} s | fused | Pinocchio path | "
             "MuJoCo Python PD loop (Euler) | fused / MuJoCo | MuJoCo loop with RK4 | "
             "fused / MuJoCo RK4 | ofsmc on the MuJoCo plant | MuJoCo plant / fused |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        name = f"{r['robot']}, `params={r['params']}`" if r["robot"] == "panda" else r["robot"]
        mj, mj4, on = r["mujoco"], r["mujoco_rk4"], r["on_mujoco"]
        lines.append(f"| {name} | {x(r['fused'])} | {x(r['pinocchio'])} | {x(mj)} | "
                     f"{x(r['fused'] / mj if mj else None, '{:.2f}×')} | {x(mj4)} | "
                     f"{x(r['fused'] / mj4 if mj4 else None, '{:.2f}×')} | {x(on)} | "
                     f"{x(on / r['fused'] if on else None, '{:.2f}×')} |")
    lines.append(f"\n(Generated by `python benchmarks/bench_sim.py --docs` on "
                 f"{platform.machine()}, {os.cpu_count()} cores, Python "
                 f"{platform.python_version()}; medians of {REPEAT} interleaved runs.)")
    return "\n".join(lines)


if __name__ == "__main__":
    raise SystemExit(main())
