"""Batch throughput on the cores: 32 Panda runs × 5 s of AOFBSMC (1 kHz, RK4, the paper's noise
seeded per run), ofsmc beside MuJoCo in the same run, in robot-seconds per wall second.

ofsmc (each measured on kernels already loaded; building the runs is not timed, their
finish — metrics, θ̂'s physical-consistency signals — is):

- ``single``: ``simulate`` run after run in one process;
- ``simulate_many``: the same runs side by side in one process, on one thread and on two
  (``threads=2``: the compiled loops release the GIL; all 32 runs);
- ``2 processes``: two forked processes, 16 runs each through ``simulate_many`` at the same
  time (the wall from the start of both to the end of the later);
- ``ofsmc bench``: the sweep's own path (``run_rows`` on 2 local workers, 32 rows: build,
  run, metrics; no cache), what ``ofsmc bench --robots panda --controllers aofbsmc --seeds 32
  --noise 1 --duration 5 --workers 2`` does.

MuJoCo on the model ofsmc's MuJoCo plant builds from the same URDF (fingers locked, no
contacts): a closed loop of 32 ``MjData`` with a PD law vectorized across the batch in NumPy
(Euler, MuJoCo's default, and RK4; one process, and two processes of 16). (``mujoco.rollout``,
its open-loop batch, needs actuators; the URDF's model has none: torques go in
``qfrc_applied``.)

Targets (issue 24): 2 cores ≥ 250 robot-s/s for Panda ``params=masses`` and ≥ 200 for
``full``. Run: ``python benchmarks/bench_batch.py [--runs 32] [--duration 5] [--json] [--docs]``
(``--docs`` writes the table of docs/speed.md).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import statistics
import sys
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np
from _mujoco_pd import ofsmc_model, pd_gains

ROBOT = "panda"
REPEAT = 3
TARGETS = {"masses": 250.0, "full": 200.0}


def _runs(params: str, seeds, duration: float) -> list[tuple]:
    from ofsmc.scenarios import PAPER_NOISE, default_scenario
    from ofsmc.scenarios.base import build

    out = []
    for seed in seeds:
        scn = default_scenario(ROBOT, "aofbsmc", params=params)
        scn = dataclasses.replace(scn, sim=dataclasses.replace(
            scn.sim, duration=duration, noise=PAPER_NOISE, seed=int(seed), path="compiled"))
        out.append((*build(scn), None))
    return out


def ofsmc_single(params: str, seeds, duration: float) -> float:
    from ofsmc.sim import simulate

    runs = _runs(params, seeds, duration)
    t0 = time.perf_counter()
    for plant, ctl, cfg, _ in runs:
        assert simulate(plant, ctl, cfg).status == "ok"
    return len(runs) * duration / (time.perf_counter() - t0)


def ofsmc_many(params: str, seeds, duration: float, threads: int = 1) -> float:
    from ofsmc.sim import simulate_many

    runs = _runs(params, seeds, duration)
    t0 = time.perf_counter()
    results = simulate_many(runs, threads=threads)
    wall = time.perf_counter() - t0
    assert all(r.status == "ok" for r in results)
    return len(runs) * duration / wall


def _many_job(job) -> tuple[float, float]:
    params, seeds, duration, barrier_time = job
    from ofsmc.sim import simulate_many

    runs = _runs(params, seeds, duration)
    while time.time() < barrier_time:  # both processes start their batch together
        time.sleep(0.001)
    t0 = time.time()
    results = simulate_many(runs, threads=1)
    assert all(r.status == "ok" for r in results)
    return t0, time.time()


def ofsmc_processes(params: str, seeds, duration: float, pool) -> float:
    halves = [list(seeds[: len(seeds) // 2]), list(seeds[len(seeds) // 2:])]
    start = time.time() + 3.0  # time to build the runs first (not timed)
    spans = pool.map(_many_job, [(params, h, duration, start) for h in halves])
    wall = max(t1 for _, t1 in spans) - min(t0 for t0, _ in spans)
    return len(seeds) * duration / wall


def ofsmc_bench(params: str, seeds, duration: float) -> float:
    from ofsmc.bench import BenchRow, run_rows

    rows = [BenchRow(ROBOT, "aofbsmc", seed=int(s), noise=1.0, duration=duration)
            for s in seeds]
    t0 = time.perf_counter()
    out = run_rows(rows, workers=2)
    wall = time.perf_counter() - t0
    assert all(r["status"] == "ok" for r in out), [r["status"] for r in out]
    return len(rows) * duration / wall


def mujoco_closed_loop(count: int, duration: float, integrator: str) -> float:
    """``count`` MjData stepped in one Python loop, the PD law for all of them in one NumPy
    expression per sample, the torques noisy like ofsmc's runs, q logged."""
    import mujoco

    model = ofsmc_model(ROBOT)
    model.opt.timestep = 1e-3
    model.opt.integrator = getattr(mujoco.mjtIntegrator, f"mjINT_{integrator.upper()}")
    nv = model.nv
    kp, kd = pd_gains(model)
    datas = [mujoco.MjData(model) for _ in range(count)]
    rng = np.random.default_rng(0)
    for d in datas:
        d.qpos[:nv] = rng.uniform(-0.3, 0.3, nv)
    n = round(duration / 1e-3)
    log = np.empty((n, count, nv))
    Q, V = np.empty((count, nv)), np.empty((count, nv))
    noise = rng.standard_normal((n, count, nv)) * 0.5
    step = mujoco.mj_step
    t0 = time.perf_counter()
    for k in range(n):
        for b, d in enumerate(datas):
            Q[b] = d.qpos[:nv]
            V[b] = d.qvel[:nv]
        log[k] = Q
        tau = -kp * Q - kd * V + noise[k]
        for b, d in enumerate(datas):
            d.qfrc_applied[:nv] = tau[b]
            step(model, d)
    return count * duration / (time.perf_counter() - t0)


def _mj_job(job) -> tuple[float, float]:
    count, duration, integrator, barrier_time = job
    while time.time() < barrier_time:
        time.sleep(0.001)
    t0 = time.time()
    mujoco_closed_loop(count, duration, integrator)
    return t0, time.time()


def mujoco_processes(count: int, duration: float, integrator: str, pool) -> float:
    start = time.time() + 0.5
    spans = pool.map(_mj_job, [(count // 2, duration, integrator, start)] * 2)
    wall = max(t1 for _, t1 in spans) - min(t0 for t0, _ in spans)
    return count * duration / wall


def docs_table(out: dict) -> str:
    """The batch throughputs as docs/speed.md shows them."""
    lines = ["| | how | cores | robot-s/s | per core |", "|---|---|---|---|---|"]
    last = None
    for r in out["rows"]:
        what = "" if r["what"] == last else (f"`params={r['what']}`" if r["what"] != "mujoco"
                                              else "MuJoCo, PD in NumPy across the runs' MjData")
        last = r["what"]
        lines.append(f"| {what} | {r['how']} | {r['cores']} | {r['robot_s_per_s']:.0f} | "
                     f"{r['robot_s_per_s'] / r['cores']:.0f} |")
    lines += ["", f"(Generated by `python benchmarks/bench_batch.py --docs`: {out['runs']} "
              f"{out['robot']} runs × {out['duration']:g} s, {out['cpu']}, median of {REPEAT} "
              "interleaved rounds.)"]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=32)
    parser.add_argument("--duration", type=float, default=5.0)
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--docs", action="store_true",
                        help="write the table of docs/speed.md from this run")
    args = parser.parse_args(argv)
    from work_precision import cpu_name

    from ofsmc._pool import fork_pool

    seeds = list(range(args.runs))
    ofsmc_single("masses", seeds[:1], 0.2)  # load the kernels before forking
    ofsmc_single("full", seeds[:1], 0.2)
    try:
        import mujoco  # noqa: F401
        have_mj = True
    except ImportError:
        have_mj = False
    pool = fork_pool(2)
    results: dict = {}
    try:
        for _ in range(REPEAT):  # interleaved rounds
            for params in ("masses", "full"):
                for name, fn in (("single", lambda p: ofsmc_single(p, seeds[:16], args.duration)),
                                 ("simulate_many",
                                  lambda p: ofsmc_many(p, seeds[:16], args.duration)),
                                 ("simulate_many, 2 threads",
                                  lambda p: ofsmc_many(p, seeds, args.duration, 2)),
                                 ("2 processes",
                                  lambda p: ofsmc_processes(p, seeds, args.duration, pool))):
                    results.setdefault((params, name), []).append(fn(params))
            results.setdefault(("masses", "ofsmc bench"), []).append(
                ofsmc_bench("masses", seeds, args.duration))
            if have_mj:
                for integ in ("euler", "rk4"):
                    results.setdefault(("mujoco", f"closed loop {integ}, 1 process"), []).append(
                        mujoco_closed_loop(args.runs, args.duration, integ))
                    results.setdefault(("mujoco", f"closed loop {integ}, 2 processes"),
                                       []).append(
                        mujoco_processes(args.runs, args.duration, integ, pool))
    finally:
        pool.terminate()
        pool.join()
    table = [{"what": what, "how": how, "robot_s_per_s": statistics.median(v),
              "cores": 2 if ("2 processes" in how or "2 threads" in how
                             or how == "ofsmc bench") else 1}
             for (what, how), v in results.items()]
    out = {"robot": ROBOT, "runs": args.runs, "duration": args.duration, "cpu": cpu_name(),
           "rows": table}
    if args.docs:
        from _docs import write_section

        write_section("speed.md", "bench_batch", docs_table(out))
    if args.json:
        print(json.dumps(out))
        return 0
    print(f"{args.runs} {ROBOT} runs × {args.duration:g} s, AOFBSMC 1 kHz RK4 with the paper's "
          f"noise; {out['cpu']}; median of {REPEAT} interleaved rounds")
    print(f"{'':8s} {'how':34s} {'cores':>5s} {'robot-s/s':>10s} {'per core':>9s}")
    for r in table:
        print(f"{r['what']:8s} {r['how']:34s} {r['cores']:5d} {r['robot_s_per_s']:10.1f} "
              f"{r['robot_s_per_s'] / r['cores']:9.1f}")
    for params, target in TARGETS.items():
        got = max(statistics.median(results[(params, how)])
                  for how in ("2 processes", "simulate_many, 2 threads"))
        print(f"{params}: 2 cores, the better of threads and processes: {got:.0f} robot-s/s "
              f"(target ≥ {target:g}): " + ("meets" if got >= target else "misses"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
