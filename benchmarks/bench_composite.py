"""Which adaptation law tracks best when the model is wrong? A Monte Carlo in the style of the
SNU study of Lee, Kwon & Park (100 runs, a 7-DoF arm, RMS tracking per law), README
"Composite adaptation".

For each robot (Panda, UR5) and run r: the **truth** is the URDF with every body's mass and its
inertia about the centre of mass each scaled by an independent factor uniform in [0.7, 1.3]
(centres of mass kept: still physical, :func:`~ofsmc.robot.pseudo_inertia.scaled_bodies`) and
a payload uniform in [0, 2] kg on the last body; the **controller** starts from the nominal
URDF (``params=full``). 20 s of AOFBSMC on the exciting sum-of-sines reference at 1 kHz with
the benchmark's noise (σ_q = 1e-3 rad, σ_τ = 0.5 N·m per 300 N·m of effort limit; seed r), for
each law: no adaptation (OFBSMC on the nominal model), gradient, log-det, composite,
composite log-det — the same truth, payload and noise for all five. Reported per law: the RMS
tracking error after the first second (over all joints, in degrees), the worst joint's, the
final base-parameter error (relative), the final prediction error (relative RMS torque), and the
samples at which a body was non-physical.

The runs of one robot and one r go through :func:`ofsmc.sim.simulate_many` (one compiled batch).
Run: ``python benchmarks/bench_composite.py [--runs 100] [--workers 2] [--out DIR]``; each
run's numbers are kept in ``DIR/<robot>-<r>.json`` (a rerun reuses them), the table is printed
as Markdown and written to ``DIR/table.md``, the box plots to ``DIR/composite_mc.png``.

``--speed``: what the prediction term costs — the fused loop's real-time factor (5 s, median
of 5 interleaved runs) and the real-time ``update()`` call (median µs) per law, and the
composite laws' ratio to their law without it, measured in the same run (target: the fused
loop's RTF with the composite law ≥ 0.7× without).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np
from _timing import run_jobs

ROBOTS = ("panda", "ur5")
LAWS = ("none", "gradient", "log-det", "composite", "composite-log-det")
DURATION, TRANSIENT = 20.0, 1.0
SPREAD, PAYLOAD = 0.3, 2.0


def truth(robot, rng: np.random.Generator) -> tuple[np.ndarray, float]:
    """The run's perturbed π and payload [kg]."""
    from ofsmc.robot.pseudo_inertia import scaled_bodies

    nb = robot.pi.size // 10
    f = rng.uniform(1 - SPREAD, 1 + SPREAD, size=(nb, 2))
    return scaled_bodies(robot.pi, f[:, 0], f[:, 1]), float(rng.uniform(0.0, PAYLOAD))


def scenarios(robot_name: str, run: int, duration: float):
    import ofsmc
    from ofsmc.scenarios import default_scenario
    from ofsmc.scenarios.base import scenario_robot
    from ofsmc.sim import NoiseConfig

    robot = ofsmc.load_robot(robot_name, params="full")
    pi, payload = truth(robot, np.random.default_rng([ROBOTS.index(robot_name), run]))
    out = []
    for law in LAWS:
        scn = default_scenario(robot_name, "ofbsmc" if law == "none" else "aofbsmc",
                               params="full")
        effort = scenario_robot(scn).effort_limit
        scale = np.where(np.isfinite(effort), effort / 300.0, 1.0)
        spec = scn.controller
        if law != "none":
            spec = dataclasses.replace(spec, adaptation=dataclasses.replace(spec.adaptation,
                                                                            law=law))
        out.append(dataclasses.replace(
            scn, controller=spec, theta_true=tuple(pi), payload=payload,
            fixed=(*scn.fixed, "controller.adaptation.law") if law != "none" else scn.fixed,
            reference=dataclasses.replace(scn.reference, kind="exciting"),
            sim=dataclasses.replace(scn.sim, duration=duration, seed=run,
                                    noise=NoiseConfig(sigma_q=1e-3,
                                                      sigma_tau=tuple(0.5 * scale)))))
    return out, payload


def one_run(robot_name: str, run: int, duration: float) -> dict:
    from ofsmc.scenarios.base import build
    from ofsmc.sim import simulate_many

    scns, payload = scenarios(robot_name, run, duration)
    built = [build(s) for s in scns]
    results = simulate_many([(p, c, sim, None, s.plant)
                             for (p, c, sim), s in zip(built, scns, strict=True)])
    rec = {"robot": robot_name, "run": run, "payload": payload, "laws": {}}
    for law, res in zip(LAWS, results, strict=True):
        s = res.signals
        after = s["t"] >= TRANSIENT
        e = np.degrees(s["q"][after] - s["q_d"][after])
        m = res.metrics()
        rec["laws"][law] = {
            "status": res.status,
            "rms_deg": float(np.sqrt(np.mean(e * e))),
            "worst_joint_rms_deg": float(np.sqrt(np.mean(e * e, axis=0)).max()),
            "base_error_end": m.get("base_error_end"),
            "base_error_start": m.get("base_error_start"),
            "prediction_error_end": m.get("prediction_error_end"),
            "nonphysical_samples": m.get("nonphysical_samples"),
        }
    return rec


def _work(job) -> dict:
    robot, run, duration, path = job
    rec = one_run(robot, run, duration)
    tmp = Path(path).with_suffix(".tmp")
    tmp.write_text(json.dumps(rec))
    tmp.replace(path)
    return rec


def table(records: list[dict]) -> str:
    def q(values):
        v = np.asarray([x for x in values if x is not None], dtype=float)
        if v.size == 0:
            return "—"
        lo, med, hi = np.percentile(v, [25, 50, 75])
        return f"{med:.3g} [{lo:.3g}, {hi:.3g}]"

    lines = ["| robot | law | runs | RMS tracking [°] median [IQR] | worst joint [°] | "
             "final base error | final prediction error | runs with a non-physical sample | "
             "diverged |", "|---|---|---|---|---|---|---|---|---|"]
    for robot in ROBOTS:
        rs = [r for r in records if r["robot"] == robot]
        if not rs:
            continue
        for law in LAWS:
            xs = [r["laws"][law] for r in rs]
            ok = [x for x in xs if x["status"] == "ok"]
            lines.append(
                f"| {robot} | {law} | {len(xs)} | {q(x['rms_deg'] for x in ok)} | "
                f"{q(x['worst_joint_rms_deg'] for x in ok)} | "
                f"{q(x['base_error_end'] for x in ok) if law != 'none' else '—'} | "
                f"{q(x['prediction_error_end'] for x in ok) if law != 'none' else '—'} | "
                f"{sum(1 for x in xs if (x['nonphysical_samples'] or 0) > 0)} | "
                f"{sum(1 for x in xs if x['status'] != 'ok')} |")
    return "\n".join(lines)


def box_plots(records: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    robots = [r for r in ROBOTS if any(x["robot"] == r for x in records)]
    fig, axes = plt.subplots(2, len(robots), figsize=(5.5 * len(robots), 7), squeeze=False)
    for j, robot in enumerate(robots):
        rs = [r for r in records if r["robot"] == robot]
        for i, (key, label, laws) in enumerate((
                ("rms_deg", "RMS tracking after 1 s [°]", LAWS),
                ("base_error_end", "final base-parameter error (relative)", LAWS[1:]))):
            ax = axes[i, j]
            data = [[r["laws"][law][key] for r in rs if r["laws"][law]["status"] == "ok"]
                    for law in laws]
            ax.boxplot(data, tick_labels=[x.replace("composite-", "comp.-") for x in laws],
                       showfliers=True)
            ax.set_yscale("log")
            ax.set_title(f"{robot} ({len(rs)} runs)" if i == 0 else "")
            ax.set_ylabel(label)
            ax.tick_params(axis="x", labelrotation=20)
            ax.grid(True, axis="y", alpha=0.3)
    fig.suptitle("Truth ±30 % per body and a 0–2 kg payload; AOFBSMC, exciting reference, "
                 "noise on, 20 s")
    fig.tight_layout()
    tmp = path.with_suffix(".tmp.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    tmp.replace(path)


def _speed_scenario(robot: str, law: str, duration: float, kind: str = "exciting"):
    from ofsmc.scenarios import default_scenario

    scn = default_scenario(robot, "aofbsmc", params="full")
    spec = scn.controller
    spec = dataclasses.replace(spec, adaptation=dataclasses.replace(spec.adaptation, law=law))
    return dataclasses.replace(scn, controller=spec, fixed=(*scn.fixed,
                                                            "controller.adaptation.law"),
                               reference=dataclasses.replace(scn.reference, kind=kind),
                               sim=dataclasses.replace(scn.sim, duration=duration))


def update_us(robot: str, law: str, calls: int = 5000) -> float:
    """Median µs of ``update()`` over ``calls`` samples of a recorded closed loop (on the
    default square-wave reference, which compiles: the sum of sines is called from Python
    each sample, ≈ 40 µs that would hide the law)."""
    from ofsmc.scenarios import run_scenario
    from ofsmc.scenarios.base import build

    scn = _speed_scenario(robot, law, calls * 1e-3, kind="square")
    res = run_scenario(scn, design=False)
    q = np.ascontiguousarray(res.signals["q"])
    _, ctl, _ = build(scn)
    ctl.reset(q[0])
    times = np.empty(calls)
    clock = time.perf_counter_ns
    for k in range(calls):
        t0 = clock()
        ctl.update(k * 1e-3, 1e-3, q[k])
        times[k] = clock() - t0
    return float(np.median(times[100:]) / 1e3)


def speed(robots, repeat: int = 5) -> str:
    from ofsmc.scenarios import run_scenario

    laws = ("gradient", "composite", "log-det", "composite-log-det")
    lines = ["| robot | law | fused RTF (median of 5) | update() [µs] | RTF vs the law without "
             "the prediction term | update() vs without |", "|---|---|---|---|---|---|"]
    for robot in robots:
        for law in laws:  # compile and load once
            run_scenario(_speed_scenario(robot, law, 0.05), design=False)
        rtf: dict[str, list[float]] = {law: [] for law in laws}
        for _ in range(repeat):  # interleaved, so that machine load hits every law alike
            for law in laws:
                res = run_scenario(_speed_scenario(robot, law, 5.0), design=False)
                assert res.meta["path"] == "compiled"
                rtf[law].append(res.meta["real_time_factor"])
        us = {law: update_us(robot, law) for law in laws}
        for law in laws:
            base = law.replace("composite-", "").replace("composite", "gradient")
            r = np.median(rtf[law])
            ratio = "" if base == law else f"{r / np.median(rtf[base]):.2f}×"
            uratio = "" if base == law else f"{us[law] / us[base]:.2f}×"
            lines.append(f"| {robot} | {law} | {r:.1f}× | {us[law]:.1f} | {ratio} | {uratio} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--speed", action="store_true",
                        help="time the prediction term instead (fused loop and update())")
    parser.add_argument("--runs", type=int, default=100)
    parser.add_argument("--robots", default=",".join(ROBOTS))
    parser.add_argument("--duration", type=float, default=DURATION)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", default="out/bench-composite")
    args = parser.parse_args(argv)
    robots = args.robots.split(",")
    for r in robots:
        if r not in ROBOTS:
            parser.error(f"--robots: {r!r} is not one of {', '.join(ROBOTS)}")
    if args.speed:
        print(speed(robots))
        return 0
    folder = Path(args.out)
    folder.mkdir(parents=True, exist_ok=True)
    jobs = [(robot, r, args.duration, str(folder / f"{robot}-{r}.json"))
            for robot in robots for r in range(args.runs)
            if not (folder / f"{robot}-{r}.json").exists()]
    run_jobs(_work, jobs, args.workers, lambda rec: f"{rec['robot']} run {rec['run']}")
    records = [json.loads((folder / f"{robot}-{r}.json").read_text())
               for robot in robots for r in range(args.runs)]
    text = table(records)
    (folder / "table.md").write_text(text + "\n")
    box_plots(records, folder / "composite_mc.png")
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
