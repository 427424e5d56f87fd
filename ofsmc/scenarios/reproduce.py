"""The runs ``ofsmc paper`` needs (the figures and files are written by
:func:`ofsmc.viz.paper_figures.write_paper`, downstream of the scenarios)."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import replace
from typing import Any

from ofsmc.scenarios.base import run_scenario
from ofsmc.scenarios.claims import CLAIM_RUNS
from ofsmc.scenarios.paper import PAPER_SCENARIOS

__all__ = ["run_paper_scenarios"]


def run_paper_scenarios(*, duration: float | None = None,
                        report: Callable[[str, Any, float], None] | None = None,
                        keep: Callable[[str, Any], None] | None = None) -> dict[str, Any]:
    """Results of every scenario the figures and claims need (``duration`` shortens them).
    ``keep(name, result)`` is called as each run ends, an interrupt deferred until it returns
    (so a run that finished is saved whatever moment a Ctrl-C comes)."""
    from ofsmc._signals import deferred_interrupts

    runs = {}
    for name in CLAIM_RUNS:
        scn = PAPER_SCENARIOS[name]
        if duration is not None:
            scn = replace(scn, sim=replace(scn.sim, duration=min(duration, scn.sim.duration)))
        t0 = time.perf_counter()
        runs[name] = run_scenario(scn)
        if keep is not None:
            with deferred_interrupts(f"saving {name}"):
                keep(name, runs[name])
        if report is not None:
            report(name, runs[name], time.perf_counter() - t0)
        if runs[name].status == "interrupted":  # the rest would not be the paper's runs
            break
    return runs
