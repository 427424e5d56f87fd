"""``ofsmc paper``: run the paper's scenarios, draw Figs 1–11 and measure every claim."""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

from ofsmc._files import atomic_write
from ofsmc._signals import deferred_interrupts
from ofsmc.scenarios.base import run_scenario
from ofsmc.scenarios.claims import CLAIM_RUNS, claims_markdown, evaluate_claims
from ofsmc.scenarios.paper import PAPER_SCENARIOS

__all__ = ["run_paper_scenarios", "write_paper"]


def run_paper_scenarios(*, duration: float | None = None,
                        report: Callable[[str, Any, float], None] | None = None
                        ) -> dict[str, Any]:
    """Results of every scenario the figures and claims need (``duration`` shortens them)."""
    runs = {}
    for name in CLAIM_RUNS:
        scn = PAPER_SCENARIOS[name]
        if duration is not None:
            scn = replace(scn, sim=replace(scn.sim, duration=min(duration, scn.sim.duration)))
        t0 = time.perf_counter()
        runs[name] = run_scenario(scn)
        if report is not None:
            report(name, runs[name], time.perf_counter() - t0)
        if runs[name].status == "interrupted":  # the rest would not be the paper's runs
            break
    return runs


def write_paper(out: str | Path, *, duration: float | None = None, save_results: bool = True,
                report: Callable[[str, Any, float], None] | None = None) -> dict[str, Any]:
    """Write ``fig1.png`` … ``fig11.png``, ``eps.png`` (the ε = 0.05 finding), ``claims.json``,
    ``claims.md`` (and the result files)
    to ``out``; return ``{"figures": [...], "claims": [...], "runs": {...}}``."""
    from ofsmc.viz.paper_figures import (
        PAPER_CAPTIONS,
        disturbance_figure,
        epsilon_figure,
        observer_comparison_figure,
        smo_figure,
        tracking_figure,
    )

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    runs = run_paper_scenarios(duration=duration, report=report)
    stopped = [name for name, res in runs.items() if res.status == "interrupted"]
    if stopped:  # never draw or judge from a truncated run
        if save_results:
            with deferred_interrupts("saving the finished runs"):
                for name, res in runs.items():
                    res.save(out / "runs" / f"{name}.npz")
        raise KeyboardInterrupt(f"{stopped[0]} was interrupted")
    figs = []
    for fig in ("fig1", "fig3", "fig4", "fig5"):
        figs.append(tracking_figure(runs[fig], out / f"{fig}.png",
                                    f"Fig. {fig[3:]}: {PAPER_CAPTIONS[fig]}"))
    figs.append(disturbance_figure(runs["fig3"], out / "fig2.png",
                                   f"Fig. 2: {PAPER_CAPTIONS['fig2']}"))
    figs.append(observer_comparison_figure(runs["fig6"], runs["fig6-model-4"],
                                           runs["fig6-model-0"], out / "fig6.png",
                                           f"Fig. 6: {PAPER_CAPTIONS['fig6']}"))
    for k in range(7, 12):
        name = f"fig{k}"
        figs.append(smo_figure(runs["fig7"], name, out / f"{name}.png",
                               f"Fig. {k}: {PAPER_CAPTIONS[name]}"))
    figs.append(epsilon_figure(runs["eps-0.05"], runs["eps-0.05-nolimit"], runs["fig4"],
                               out / "eps.png", "The paper's observer ε = 0.05 vs ε = 0.01 "
                               "(AOFBSMC, no noise)"))
    claims = evaluate_claims(runs)
    atomic_write(out / "claims.json",
                      json.dumps([{"id": c.id, "claim": c.claim, "measured": c.measured,
                                   "holds": c.holds} for c in claims], indent=2) + "\n")
    atomic_write(out / "claims.md", claims_markdown(claims))
    if save_results:
        for name, res in runs.items():
            res.save(out / "runs" / f"{name}.npz")
    return {"figures": sorted(str(p) for p in figs), "claims": claims, "runs": runs}
