"""The runs ``ofsmc paper`` needs (the figures and files are written by
:func:`ofsmc.viz.paper_figures.write_paper`, downstream of the scenarios)."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import replace
from typing import Any

from ofsmc.scenarios.base import run_scenario
from ofsmc.scenarios.claims import CLAIM_RUNS
from ofsmc.scenarios.ensemble import MARGINAL, run_ensemble
from ofsmc.scenarios.paper import PAPER_SCENARIOS

__all__ = ["run_paper_scenarios"]


def run_paper_scenarios(*, duration: float | None = None,
                        report: Callable[[str, Any, float], None] | None = None,
                        keep: Callable[[str, Any], None] | None = None,
                        ensembles: bool = True, full: tuple[str, ...] = ()
                        ) -> dict[str, Any]:
    """Results of every scenario the figures and claims need (``duration`` shortens them).
    The runs of :data:`~ofsmc.scenarios.ensemble.MARGINAL` are measured as ensembles (their
    result's ``meta["ensemble"]``, :mod:`ofsmc.scenarios.ensemble`) unless ``ensembles`` is
    false; those named in ``full`` keep their full duration whatever ``duration`` says.
    ``keep(name, result)`` is called as each run ends, an interrupt deferred until it returns
    (so a run that finished is saved whatever moment a Ctrl-C comes)."""
    from ofsmc._signals import deferred_interrupts

    runs = {}
    for name in CLAIM_RUNS:
        scn = PAPER_SCENARIOS[name]
        if duration is not None and name not in full:
            scn = replace(scn, sim=replace(scn.sim, duration=min(duration, scn.sim.duration)))
        t0 = time.perf_counter()
        runs[name] = run_scenario(scn)
        cut = False
        if ensembles and name in MARGINAL and runs[name].status != "interrupted":
            summary = run_ensemble(scn, runs[name])
            cut = "interrupted" in summary["status"]  # a truncated ensemble: no measurement
            if not cut:
                runs[name].meta["ensemble"] = summary
        if keep is not None:
            with deferred_interrupts(f"saving {name}"):
                keep(name, runs[name])
        if report is not None:
            report(name, runs[name], time.perf_counter() - t0)
        if cut:
            raise KeyboardInterrupt(f"{name}'s ensemble was interrupted")
        if runs[name].status == "interrupted":  # the rest would not be the paper's runs
            break
    return runs
