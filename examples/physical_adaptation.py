"""Gradient + box projection against the physically consistent (log-det) law, and both with
the composite prediction term (README "Physically consistent adaptation", "Composite
adaptation").

Panda and UR5, AOFBSMC with every inertial parameter adapted (``params=full``), 20 s of the
persistently exciting reference (a sum of sines per joint), no noise, from two wrong guesses:
``box`` (half of every body's mass as a uniform cube at its centre of mass) and ``θ/2``. Prints a
Markdown table and writes ``docs/physical_adaptation.png`` (box guess: tracking error, the
base-parameter error, the prediction error, the smallest pseudo-inertia eigenvalue over the
bodies — what converges, shown over time).
Run: ``python examples/physical_adaptation.py [--out PNG] [--duration S]``.
"""

from __future__ import annotations

import argparse
import dataclasses
import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np

from ofsmc.scenarios import build, default_scenario
from ofsmc.sim import simulate

ROBOTS = ("panda", "ur5")
GUESSES = {"box": {"theta_hat_guess": "box"}, "θ/2": {"theta_hat_factor": 0.5}}
LAWS = ("gradient", "log-det", "composite", "composite-log-det")
COLORS = ("C3", "C0", "C1", "C2")


def run(robot: str, law: str, guess: dict, duration: float):
    scn = default_scenario(robot, "aofbsmc", params="full")
    spec = scn.controller
    spec = dataclasses.replace(spec, adaptation=dataclasses.replace(spec.adaptation, law=law))
    scn = dataclasses.replace(scn, controller=spec, **guess,
                              reference=dataclasses.replace(scn.reference, kind="exciting"),
                              sim=dataclasses.replace(scn.sim, duration=duration))
    plant, ctl, sim = build(scn)
    return simulate(plant, ctl, sim)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--out", default="docs/physical_adaptation.png")
    parser.add_argument("--duration", type=float, default=20.0)
    args = parser.parse_args(argv)
    runs = {(r, g, law): run(r, law, kw, args.duration)
            for r in ROBOTS for g, kw in GUESSES.items() for law in LAWS}
    print("| robot | θ̂(0) | law | non-physical samples | min λ(Ĵ) [kg·m²] | RMS e1 after 1 s "
          "[rad] | last 5 s | base error, start → end | prediction error, start → end | "
          "Σ mass error [kg], start → end | law's distance, start → end |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for (r, g, law), res in runs.items():
        m = res.metrics()
        mass = res.signals["body_mass_error"].sum(axis=1)
        dist = res.signals["param_distance"]
        s, t = res.signals, res.signals["t"]
        late = t >= t[-1] - 5.0
        e_late = np.sqrt(np.mean((s["q"][late] - s["q_d"][late]) ** 2, axis=0)).max()
        print(f"| {r} | {g} | {law} | {m['nonphysical_samples']} of {t.size} | "
              f"{m['min_pseudo_inertia_eig']:.3g} | {max(m['rms_error_after']):.4f} | "
              f"{e_late:.4f} | {m['base_error_start']:.3f} → {m['base_error_end']:.4f} | "
              f"{m['prediction_error_start']:.3f} → {m['prediction_error_end']:.4f} | "
              f"{mass[0]:.2f} → {mass[-1]:.2f} | {dist[0]:.3g} → {dist[-1]:.3g} |")
    from ofsmc.viz.plots import figure, save_figure

    fig = figure(figsize=(15, 6.4))
    axes = fig.subplots(len(ROBOTS), 4, squeeze=False, sharex=True)
    for i, r in enumerate(ROBOTS):
        for law, color in zip(LAWS, COLORS, strict=True):
            res = runs[(r, "box", law)]
            s, t = res.signals, res.signals["t"]
            axes[i, 0].plot(t, np.linalg.norm(s["q"] - s["q_d"], axis=1), color, lw=0.5,
                            label=law)
            axes[i, 1].plot(t, s["base_error"], color, lw=1.0, label=law)
            axes[i, 2].plot(t, s["prediction_error"], color, lw=1.0, label=law)
            axes[i, 3].plot(t, s["pseudo_inertia_min_eig"].min(axis=1), color, lw=1.0,
                            label=law)
        axes[i, 0].set_ylabel(f"{r}\n‖e1‖ [rad]")
        axes[i, 1].set_ylabel("base-parameter error ‖R π̃‖/‖R π‖")
        axes[i, 2].set_ylabel("prediction error (relative RMS τ)")
        for k in range(3):
            axes[i, k].set_yscale("log")
        axes[i, 3].set_ylabel("min over bodies λ_min(Ĵ)")
        axes[i, 3].set_yscale("symlog", linthresh=1e-5)
        axes[i, 3].axhline(0.0, color="k", lw=0.5)
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    axes[0, 0].legend(fontsize=8)
    fig.suptitle("AOFBSMC, params=full, exciting reference, θ̂(0) = half masses as uniform "
                 "cubes: gradient + box, log-det, and each with the prediction term (composite)",
                 fontsize=10)
    fig.tight_layout()
    print(f"wrote {save_figure(fig, args.out)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
