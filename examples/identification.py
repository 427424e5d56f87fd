"""Identify Panda and UR5 from a simulated excitation run, check on a held-out run, and start
AOFBSMC from the identified parameters (README "Identification").

For each robot: 20 s of AOFBSMC on the optimized excitation trajectory under the paper's noise
(σ_q = 1e-3 rad, σ_τ = 0.5 N·m per 300 N·m of effort); identification of the base parameters
and of the physically consistent full ones; the torque prediction on a different run (8 s of the
sum-of-sines reference, another noise seed); then AOFBSMC (``params=full``) on the default
reference started from the identified full parameters and from half the masses. Prints a
Markdown table and writes ``docs/identification.png`` (the error transients side by side).
Run: ``python examples/identification.py [--out PNG]``.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import tempfile
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np

import ofsmc
from ofsmc.ident import excitation_trajectory, identify, load_log, predict_torque
from ofsmc.scenarios import PAPER_NOISE, build, default_scenario, run_scenario
from ofsmc.sim import simulate

ROBOTS = ("panda", "ur5")


def logged_run(robot: str, kind: str, seed: int, duration: float, folder: Path) -> Path:
    scn = default_scenario(robot, "aofbsmc")
    scn = dataclasses.replace(scn, reference=dataclasses.replace(scn.reference, kind=kind),
                              sim=dataclasses.replace(scn.sim, duration=duration,
                                                      noise=PAPER_NOISE, seed=seed))
    return run_scenario(scn, design=False).save(folder / f"{robot}-{kind}.npz")


def started_from(robot: str, theta_full: np.ndarray | None, duration: float = 4.0):
    scn = default_scenario(robot, "aofbsmc", params="full")
    scn = dataclasses.replace(scn, sim=dataclasses.replace(scn.sim, duration=duration))
    if theta_full is None:  # half the masses (every body's 10 parameters halved)
        scn = dataclasses.replace(scn, theta_hat_factor=0.5)
    else:
        scn = dataclasses.replace(scn, controller=dataclasses.replace(
            scn.controller, theta_hat=tuple(theta_full)))
    plant, ctl, sim = build(scn)
    return simulate(plant, ctl, sim)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--out", default="docs/identification.png")
    args = parser.parse_args(argv)
    rows, transients = [], {}
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        for name in ROBOTS:
            robot = ofsmc.load_robot(name, params="base")
            ex = excitation_trajectory(robot)
            fit = logged_run(name, "excitation", 0, 20.0, folder)
            held = load_log(logged_run(name, "exciting", 1, 8.0, folder), robot)
            base = identify([fit], robot)
            cons = identify([fit], robot, consistent=True)
            err = np.abs(base.theta - robot.theta)
            within = np.mean(err <= 3 * base.std)
            pred = {}
            for label, ident in (("base", base), ("consistent", cons)):
                p, m = predict_torque(ident, robot, held)
                pred[label] = np.sqrt(np.mean((p - m) ** 2, axis=0))
            truth = dataclasses.replace(base, theta=robot.theta)
            p, m = predict_torque(truth, robot, held)
            pred["truth"] = np.sqrt(np.mean((p - m) ** 2, axis=0))
            mass_true = robot.pi[::10]
            mass_err = np.abs(cons.pi[::10] - mass_true) / mass_true
            rows.append((name, ex, base, cons, within, pred, mass_err))
            transients[name] = (started_from(name, cons.pi), started_from(name, None))
    print("| robot | excitation cond (random start) | base params | within 3σ of the truth | "
          "residual RMS [N·m] | held-out τ RMS, base / consistent / true model [N·m] | "
          "consistent: min λ(J) | body masses, relative error |")
    print("|---|---|---|---|---|---|---|---|")
    for name, ex, base, cons, within, pred, mass_err in rows:
        print(f"| {name} | {ex.condition_number:.3g} ({ex.random_condition_number:.3g}) | "
              f"{base.theta.size} | {within:.0%} | {base.residual_rms.max():.3g} | "
              f"{pred['base'].max():.3g} / {pred['consistent'].max():.3g} / "
              f"{pred['truth'].max():.3g} | {min(cons.min_pseudo_inertia_eig):.2g} | "
              f"{np.median(mass_err):.1%} median, {mass_err.max():.0%} max |")
    print()
    print("| robot | AOFBSMC from | RMS e1 over 0–4 s [rad] | max e1 [rad] |")
    print("|---|---|---|---|")
    for name, (ident_run, half_run) in transients.items():
        for label, res in (("identified", ident_run), ("half the masses", half_run)):
            m = res.metrics()
            print(f"| {name} | {label} | {max(m['rms_error']):.3g} | {max(m['max_error']):.3g} |")
    from ofsmc.viz.plots import figure, save_figure

    fig = figure(figsize=(11, 3.6))
    axes = fig.subplots(1, len(ROBOTS), squeeze=False)[0]
    for ax, (name, (ident_run, half_run)) in zip(axes, transients.items(), strict=True):
        for res, label, color in ((half_run, "θ̂(0) = half the masses", "C3"),
                                  (ident_run, "θ̂(0) = identified", "C0")):
            s = res.signals
            ax.semilogy(s["t"], np.linalg.norm(s["q"] - s["q_d"], axis=1), color, lw=0.8,
                        label=label)
        ax.set_title(f"{name}: AOFBSMC, params=full", fontsize=9)
        ax.set_xlabel("t [s]")
        ax.set_ylabel("‖e1‖ [rad]")
        ax.legend(fontsize=8)
    fig.tight_layout()
    print(f"wrote {save_figure(fig, args.out)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
