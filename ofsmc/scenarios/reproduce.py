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
                        ensembles: bool = True, full: tuple[str, ...] = (),
                        workers: int = 1) -> dict[str, Any]:
    """Results of every scenario the figures and claims need (``duration`` shortens them).

    The runs of :data:`~ofsmc.scenarios.ensemble.MARGINAL` are measured as ensembles (their
    result's ``meta["ensemble"]``, :mod:`ofsmc.scenarios.ensemble`) unless ``ensembles`` is
    false; those named in ``full`` keep their full duration whatever ``duration`` says. With
    ``workers > 1`` the scenarios (each with its ensemble) run in that many forked processes,
    the longest first; the results are the same arrays as one process gives.
    ``keep(name, result)`` is called as each run ends, an interrupt deferred until it returns
    (so a run that finished is saved whatever moment a Ctrl-C comes); ``report(name, result,
    seconds)`` after it."""
    from ofsmc._signals import deferred_interrupts, raise_if_interrupted

    tasks = []
    for name in CLAIM_RUNS:
        scn = PAPER_SCENARIOS[name]
        if duration is not None and name not in full:
            scn = replace(scn, sim=replace(scn.sim, duration=min(duration, scn.sim.duration)))
        tasks.append((name, scn, ensembles and name in MARGINAL))
    runs: dict[str, Any] = {}

    def finish(name: str, res, seconds: float) -> None:
        runs[name] = res
        if keep is not None:
            with deferred_interrupts(f"saving {name}"):
                keep(name, res)
        if report is not None:
            report(name, res, seconds)
        raise_if_interrupted("the next run")  # a Ctrl-C held while saving stops the rest

    if workers > 1:
        _run_in_pool(tasks, workers, finish)
        return {name: runs[name] for name in CLAIM_RUNS if name in runs}
    for task in tasks:
        name, res, seconds, cut = _paper_task(task)
        finish(name, res, seconds)
        if cut:
            raise KeyboardInterrupt(f"{name}'s ensemble was interrupted")
        if res.status == "interrupted":  # the rest would not be the paper's runs
            break
    return runs


def _paper_task(task) -> tuple[str, Any, float, bool]:
    """One scenario and, if asked, its ensemble: ``(name, result, seconds, cut)`` (``cut``: the
    ensemble was interrupted, so the result carries none)."""
    name, scn, ensemble = task
    t0 = time.perf_counter()
    res = run_scenario(scn)
    cut = False
    if ensemble and res.status != "interrupted":
        summary = run_ensemble(scn, res)
        cut = "interrupted" in summary["status"]  # a truncated ensemble: no measurement
        if not cut:
            res.meta["ensemble"] = summary
    return name, res, time.perf_counter() - t0, cut


#: [s] the runs' cost on one core, roughly, to start the longest first (the SMO runs on the
#: Pinocchio path, their ensembles, the 0.1 ms runs)
_COST = {"smo-printed-w-fine": 40, "smo-printed-w-nov-fine": 14, "fig7": 12,
         "smo-printed-w": 20, "smo-printed-w-nov": 17, "smo-escape": 4, "smo-printed-v-fine": 2}


def _run_in_pool(tasks, workers: int, finish) -> None:
    """The tasks in a fork pool of ``workers`` (kernels loaded first, so the workers inherit
    them), the longest first; ``finish`` as each ends. A Ctrl-C terminates the workers: what
    they were running is not a result, what had finished is kept."""
    from ofsmc._pool import run_in_pool

    run_scenario(replace(PAPER_SCENARIOS["fig4"], sim=replace(PAPER_SCENARIOS["fig4"].sim,
                                                               duration=0.002)))
    order = sorted(tasks, key=lambda t: -_COST.get(t[0], 1))

    def each(value) -> None:
        name, res, seconds, cut = value
        finish(name, res, seconds)
        if cut or res.status == "interrupted":
            raise KeyboardInterrupt(f"{name} was interrupted")

    run_in_pool(_paper_task, order, workers, each)
