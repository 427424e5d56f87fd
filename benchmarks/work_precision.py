"""Work-precision of the plant integrators: ofsmc's against MuJoCo's on the same URDF, in one run.

Panda (the model ofsmc's MuJoCo plant builds from the URDF: the fingers locked, no contacts),
1 kHz control held over each period, 5 s, no noise. Each point is a closed loop integrated
with an integrator and a number of steps per control period; its **error** is the largest
joint-angle difference over the run from the same loop integrated finely (RK4, 32 steps per
period; each engine against its own), its **work** the loop's wall time per simulated second
(median of 3 interleaved runs, ``OPENBLAS_NUM_THREADS=1``).

- ofsmc fused loop, AOFBSMC (the controller of the paper; its compiled sample each period):
  RK4, the midpoint rule (rk2) and semi-implicit Euler (``SimConfig.integrator``);
- a MuJoCo Python loop running only a PD law (``qfrc_applied`` then ``mj_step``): the cheapest
  loop MuJoCo's Python bindings allow, with MuJoCo's Euler (its default) and RK4;
- ofsmc's AOFBSMC on the MuJoCo plant (its compiled step each period, ``mj_step`` between):
  MuJoCo running the same controller.

The two fine solutions of AOFBSMC (ofsmc's plant and MuJoCo's) are compared too: they solve
the same equations. Output: a table, the ratios the issue asks for, ``--json``, and the figure
``--png PATH`` (default ``docs/work_precision.png``).
Run: ``python benchmarks/work_precision.py [--duration 5] [--png PATH] [--json] [--docs]``
(``--docs`` writes the table of docs/speed.md).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import statistics
import sys
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _mujoco_pd import ofsmc_model, pd_gains

ROBOT = "panda"
FINE = 32  # steps per period of the reference solutions (RK4)
OFSMC = {"rk4": (1, 2, 4), "rk2": (1, 2, 4, 8), "euler": (1, 4, 16, 64)}
MUJOCO = {"euler": (1, 4, 16, 64), "rk4": (1, 2, 4)}
ON_MUJOCO = {"euler": (1, 4), "rk4": (1,)}
REPEAT = 3


def cpu_name() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def ofsmc_loop(integrator: str, substeps: int, duration: float, plant: str = "pinocchio"):
    """(q log, wall per simulated second [ms]) of AOFBSMC on the fused loop or MuJoCo."""
    from ofsmc.scenarios import default_scenario, run_scenario
    from ofsmc.sim import PlantConfig

    scn = default_scenario(ROBOT, "aofbsmc")
    scn = dataclasses.replace(scn, plant=PlantConfig(engine=plant), sim=dataclasses.replace(
        scn.sim, duration=duration, integrator=integrator, substeps=substeps))
    res = run_scenario(scn, design=False)
    assert res.status == "ok", res.message
    return res.signals["q"], 1e3 * res.meta["wall_time"] / duration


def mujoco_pd_loop(integrator: str, substeps: int, duration: float):
    """(q log, wall per simulated second [ms]) of a PD law at 1 kHz on MuJoCo, ``substeps``
    ``mj_step`` of ``1 ms / substeps`` per period (the torque held)."""
    import mujoco

    model = ofsmc_model(ROBOT)
    model.opt.timestep = 1e-3 / substeps
    model.opt.integrator = getattr(mujoco.mjtIntegrator, f"mjINT_{integrator.upper()}")
    data = mujoco.MjData(model)
    nv = model.nv
    kp, kd = pd_gains(model)
    qd = np.zeros(nv)
    data.qpos[:nv] = 0.3  # a start off the set point: the loop has something to do
    mujoco.mj_forward(model, data)
    n = round(duration / 1e-3)
    log = np.empty((n, nv))
    step = mujoco.mj_step
    t0 = time.perf_counter()
    for k in range(n):
        log[k] = data.qpos[:nv]
        data.qfrc_applied[:nv] = kp * (qd - data.qpos[:nv]) - kd * data.qvel[:nv]
        for _ in range(substeps):
            step(model, data)
    return log, 1e3 * (time.perf_counter() - t0) / duration


def measure(duration: float) -> dict:
    families = {
        "ofsmc fused (AOFBSMC)": (lambda i, s: ofsmc_loop(i, s, duration), OFSMC),
        "MuJoCo PD loop": (lambda i, s: mujoco_pd_loop(i, s, duration), MUJOCO),
        "ofsmc AOFBSMC on MuJoCo": (lambda i, s: ofsmc_loop(i, s, duration, "mujoco"),
                                    ON_MUJOCO),
    }
    refs = {name: run("rk4", FINE)[0] for name, (run, _) in families.items()}
    for run, grid in families.values():  # warm: kernels loaded, models built
        run(next(iter(grid)), 1)
    walls: dict = {}
    errors: dict = {}
    for _ in range(REPEAT):  # interleaved rounds
        for name, (run, grid) in families.items():
            for integ, subs in grid.items():
                for s in subs:
                    q, w = run(integ, s)
                    walls.setdefault((name, integ, s), []).append(w)
                    errors[(name, integ, s)] = float(np.abs(q - refs[name]).max())
    points = [{"loop": name, "integrator": integ, "substeps": s,
               "error_rad": errors[(name, integ, s)],
               "ms_per_simulated_s": statistics.median(walls[(name, integ, s)])}
              for (name, integ, s) in walls]
    same = float(np.abs(refs["ofsmc fused (AOFBSMC)"] - refs["ofsmc AOFBSMC on MuJoCo"]).max())
    return {"robot": ROBOT, "duration": duration, "cpu": cpu_name(), "points": points,
            "fine_solutions_differ_rad": same}


def _point(out: dict, loop: str, integ: str, s: int) -> dict:
    return next(p for p in out["points"] if (p["loop"], p["integrator"], p["substeps"])
                == (loop, integ, s))


def ratios(out: dict) -> dict:
    """The issue's comparisons: the fused RK4 loop at 1 ms against MuJoCo's default (Euler,
    1 ms) and against MuJoCo's cheapest PD loop at least as accurate."""
    ours = _point(out, "ofsmc fused (AOFBSMC)", "rk4", 1)
    default = _point(out, "MuJoCo PD loop", "euler", 1)
    pd = [p for p in out["points"] if p["loop"] == "MuJoCo PD loop"]
    accurate = [p for p in pd if p["error_rad"] <= ours["error_rad"] * 3.0]
    cheapest = min(accurate, key=lambda p: p["ms_per_simulated_s"]) if accurate else None
    same_ctl = _point(out, "ofsmc AOFBSMC on MuJoCo", "rk4", 1)
    return {"vs_mujoco_default": default["ms_per_simulated_s"] / ours["ms_per_simulated_s"],
            "vs_mujoco_equal_accuracy": (cheapest["ms_per_simulated_s"]
                                         / ours["ms_per_simulated_s"]) if cheapest else None,
            "equal_accuracy_point": cheapest,
            "vs_mujoco_same_controller": (same_ctl["ms_per_simulated_s"]
                                          / ours["ms_per_simulated_s"])}


def figure(out: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.5, 5.0))
    styles = {"ofsmc fused (AOFBSMC)": "-o", "MuJoCo PD loop": "--s",
              "ofsmc AOFBSMC on MuJoCo": ":^"}
    for loop, style in styles.items():
        for integ in ("rk4", "rk2", "euler"):
            pts = sorted((p for p in out["points"] if p["loop"] == loop
                          and p["integrator"] == integ), key=lambda p: p["substeps"])
            if not pts:
                continue
            x = [p["ms_per_simulated_s"] for p in pts]
            y = [max(p["error_rad"], 1e-16) for p in pts]
            line, = ax.loglog(x, y, style, label=f"{loop}: {integ}")
            for p, xi, yi in zip(pts, x, y, strict=True):
                ax.annotate(f"{p['substeps']}", (xi, yi), textcoords="offset points",
                            xytext=(4, 3), fontsize=7, color=line.get_color())
    ax.set_xlabel("wall time per simulated second [ms] (lower is faster)")
    ax.set_ylabel(f"max |q − q_fine| over {out['duration']:g} s [rad]")
    ax.set_title(f"{out['robot']}, 1 kHz control; labels: integrator steps per period\n"
                 f"{out['cpu']}", fontsize=9)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    tmp.replace(path)


def docs_table(out: dict, duration: float) -> str:
    """The work-precision points and the ratios, as docs/speed.md shows them."""
    lines = ["| loop | integrator, steps per period | error [rad] | ms per simulated s |",
             "|---|---|---|---|"]
    for p in out["points"]:
        lines.append(f"| {p['loop']} | {p['integrator']}, {p['substeps']} | "
                     f"{p['error_rad']:.1e} | {p['ms_per_simulated_s']:.1f} |")
    r, eq = out["ratios"], out["ratios"]["equal_accuracy_point"]
    lines += ["", f"Fused RK4 at 1 ms against MuJoCo's default (Euler, 1 ms): "
              f"**{r['vs_mujoco_default']:.2f}×**; against MuJoCo's cheapest PD loop at equal "
              "accuracy: " + (f"**{r['vs_mujoco_equal_accuracy']:.2f}×** ({eq['integrator']}, "
                              f"{eq['substeps']} steps per period, {eq['error_rad']:.1e} rad)"
                              if eq else "none is that accurate")
              + f"; against MuJoCo running the same AOFBSMC: "
              f"**{r['vs_mujoco_same_controller']:.2f}×**. The two engines' fine AOFBSMC "
              f"solutions are {out['fine_solutions_differ_rad']:.1e} rad apart.",
              "", f"(Generated by `python benchmarks/work_precision.py --docs`: Panda, "
              f"{duration:g} s at 1 kHz, {out['cpu']}, median of {REPEAT}.)"]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=5.0)
    parser.add_argument("--png", default=str(Path(__file__).resolve().parents[1] / "docs"
                                             / "work_precision.png"))
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--docs", action="store_true",
                        help="write the table of docs/speed.md from this run")
    args = parser.parse_args(argv)
    try:
        import mujoco  # noqa: F401
    except ImportError:
        print("work_precision: MuJoCo is not installed (pip install 'ofsmc[mujoco]')",
              file=sys.stderr)
        return 2
    out = measure(args.duration)
    out["ratios"] = ratios(out)
    figure(out, Path(args.png))
    if args.docs:
        sys.path.insert(0, str(Path(__file__).resolve().parent))
        from _docs import write_section

        write_section("speed.md", "work_precision", docs_table(out, args.duration))
    if args.json:
        print(json.dumps(out))
        return 0
    print(f"{out['robot']}, 1 kHz, {args.duration:g} s, {out['cpu']}; error against each "
          f"loop's own RK4 solution at {FINE} steps per period; median of {REPEAT}")
    print(f"{'loop':26s} {'integrator':10s} {'steps':>5s} {'error [rad]':>12s} "
          f"{'ms per sim s':>13s}")
    for p in out["points"]:
        print(f"{p['loop']:26s} {p['integrator']:10s} {p['substeps']:5d} "
              f"{p['error_rad']:12.2e} {p['ms_per_simulated_s']:13.2f}")
    r = out["ratios"]
    print(f"fine solutions of AOFBSMC, ofsmc's plant vs MuJoCo's: "
          f"{out['fine_solutions_differ_rad']:.2e} rad apart")
    print(f"fused RK4 at 1 ms vs MuJoCo's default (Euler, 1 ms): {r['vs_mujoco_default']:.2f}× "
          "(target ≥ 1.0×)")
    eq = r["equal_accuracy_point"]
    print("fused RK4 at 1 ms vs MuJoCo's cheapest PD loop at equal accuracy: "
          + (f"{r['vs_mujoco_equal_accuracy']:.2f}× (MuJoCo {eq['integrator']}, "
             f"{eq['substeps']} steps per period, {eq['error_rad']:.1e} rad) (target ≥ 2×)"
             if eq else "MuJoCo has no point that accurate"))
    print(f"fused RK4 vs MuJoCo running the same AOFBSMC (RK4, 1 ms): "
          f"{r['vs_mujoco_same_controller']:.2f}×")
    print(f"figure: {args.png}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
