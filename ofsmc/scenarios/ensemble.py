r"""Outcomes that move with rounding, measured as ensembles.

An unstable or chattering run's escape time depends on the last bits of its arithmetic, and
those move with the CPU (numba/LLVM vectorize differently on AVX2 and AVX-512): the printed
reading ``smo-printed-w`` escapes at 4.2 s on one machine and 8.25 s on another. Such a run is
measured as an **ensemble**: the scenario itself and ``size − 1`` copies whose start differs by
a perturbation far below any physical meaning (``1e-12 rad`` on one joint's q(0), joint and
sign cycling), each run whole. A verdict stands only where every member agrees (all bounded, or
all escaped); otherwise it is *marginal*, and the spread says how (min / median / max escape
time, the fraction that escape within the run).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

__all__ = ["ENSEMBLE_SIZE", "MARGINAL", "PERTURBATION", "ensemble_summary", "perturbed_start",
           "run_ensemble", "verdict"]

#: the paper runs whose outcome was found to move with rounding
MARGINAL = ("smo-escape", "smo-printed-w", "smo-printed-w-nov", "smo-printed-v",
            "eps-0.05-nolimit")
#: members per ensemble (the scenario itself and 7 perturbed copies)
ENSEMBLE_SIZE = 8
#: [rad] the start's perturbation
PERTURBATION = 1e-12


def perturbed_start(q0: np.ndarray, member: int, scale: float = PERTURBATION) -> np.ndarray:
    """Member ``k``'s q(0): member 0 is ``q0``; member k ≥ 1 moves joint ``(k−1) mod n`` by
    ``±scale · (1 + (k−1) // (2n))``, the sign alternating."""
    q = np.array(q0, dtype=float)
    if member == 0:
        return q
    n = q.size
    j = (member - 1) % n
    sign = 1.0 if (member - 1) // n % 2 == 0 else -1.0
    q[j] += sign * scale * (1 + (member - 1) // (2 * n))
    return q


def run_ensemble(scn, nominal=None, *, size: int = ENSEMBLE_SIZE,
                 scale: float = PERTURBATION) -> dict[str, Any]:
    """Run ``scn``'s ensemble (reusing ``nominal``, the scenario's own result, as member 0 if
    given) and return :func:`ensemble_summary` of it. The members go through
    :func:`~ofsmc.sim.simulate_many` (one compiled batch where the fused loop runs them)."""
    from ofsmc.scenarios.base import build, run_scenario
    from ofsmc.sim import simulate_many

    if nominal is None:
        nominal = run_scenario(scn)
    runs = []
    for k in range(1, size):
        plant, controller, sim = build(scn)
        q0 = controller.reference(0.0)[0] if sim.q0 is None else np.asarray(sim.q0, float)
        sim = dataclasses.replace(sim, q0=tuple(perturbed_start(q0, k, scale)))
        runs.append((plant, controller, sim, None, scn.plant))
    members = [nominal, *simulate_many(runs)]
    return ensemble_summary(members, scale)


def ensemble_summary(members, scale: float = PERTURBATION) -> dict[str, Any]:
    """``size``, ``perturbation``, each member's ``status`` and ``t_end``, the fraction that
    ``escaped`` (diverged) and the min / median / max of their escape times."""
    status = [m.status for m in members]
    t_end = [float(m.t_end) for m in members]
    esc = [t for s, t in zip(status, t_end, strict=True) if s == "diverged"]
    return {"size": len(members), "perturbation": scale, "status": status, "t_end": t_end,
            "escaped": len(esc) / len(members),
            "t_escape": None if not esc else {"min": min(esc), "median": float(np.median(esc)),
                                              "max": max(esc)}}


def verdict(result) -> bool | None:
    """Whether ``result``'s run stays bounded: by its ensemble where it has one (``True``
    every member bounded, ``False`` every member escaped, ``None`` marginal), else by the run
    itself."""
    ens = result.meta.get("ensemble")
    if not ens:
        return result.status == "ok"
    if ens["escaped"] == 0.0:
        return True
    if ens["escaped"] == 1.0:
        return False
    return None


def describe(result) -> str:
    """The outcome in words, with the ensemble's spread where there is one."""
    ens = result.meta.get("ensemble")
    if not ens:
        return (f"{result.status} at t = {result.t_end:.3f} s" if result.status != "ok"
                else "bounded")
    n = ens["size"]
    k = round(ens["escaped"] * n)
    if k == 0:
        return f"bounded in all {n} members of its ensemble"
    te = ens["t_escape"]
    spread = (f"t = {te['min']:.3f} s" if te["min"] == te["max"] else
              f"t = {te['min']:.3f} / {te['median']:.3f} / {te['max']:.3f} s (min / median / "
              "max)")
    return (f"{'all' if k == n else f'{k} of'} {n} members of its ensemble escape, {spread}"
            + ("" if k == n else "; marginal"))
