"""ASMC on a differentiated position vs AOFBSMC, both under the paper's noise, on any arm.

Writes a plot of each run and a side-by-side meshcat replay (HTML) into OUT:

    python examples/compare_under_noise.py --robot panda --out out/compare
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

from ofsmc.scenarios import default_scenario, run_scenario
from ofsmc.sim import NoiseConfig
from ofsmc.viz import plot_run
from ofsmc.viz.replay import write_html


def compare(robot: str, out: Path, duration: float = 8.0, html: bool = True) -> dict:
    """Run both controllers with the same noise and seed; return their metrics."""
    out.mkdir(parents=True, exist_ok=True)
    results = {}
    for controller, velocity in (("asmc", "difference"), ("aofbsmc", "true")):
        scn = default_scenario(robot, controller, velocity=velocity)
        noise = NoiseConfig(sigma_q=1e-3, sigma_tau=0.05)
        scn = dataclasses.replace(scn, sim=dataclasses.replace(scn.sim, duration=duration,
                                                               noise=noise))
        res = run_scenario(scn)
        plot_run(res, out / f"{robot}-{controller}.png")
        results[scn.controller.label] = res
    if html:
        path = write_html(list(results.values()), out / f"{robot}-compare.html", fps=20)
        print(f"replay: {path} ({path.stat().st_size / 1e6:.1f} MB)")
    summary = {}
    for label, res in results.items():
        m = res.metrics()
        summary[label] = m
        print(f"{label:18s} {res.status:8s} max RMS e1 {max(m['rms_error']):.4f} rad   "
              f"max RMS τ {max(m['rms_torque']):.3g} N·m   "
              f"max chattering {max(m['chattering']):.3g} N·m/s")
    return summary


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robot", default="panda")
    parser.add_argument("--out", default="out/compare")
    parser.add_argument("--duration", type=float, default=8.0)
    parser.add_argument("--no-html", action="store_true")
    args = parser.parse_args(argv)
    compare(args.robot, Path(args.out), args.duration, html=not args.no_html)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
