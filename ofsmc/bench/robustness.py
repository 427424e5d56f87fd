"""The robustness benchmark: how much of each kind of trouble a controller survives on an arm.

After the double-pendulum benchmark's robustness leaderboard (six axes, each a sweep of
severity, scored as the fraction of levels at which the controller still succeeds), for any
URDF arm. Every axis is swept alone, the others at their nominal value (the exact model, no
noise, ideal actuators); a run **succeeds** when it does not diverge and its worst joint's RMS
tracking error after the first second is at most the tolerance (default 0.05 rad). Per robot,
controller and axis:

- ``score``: the fraction of levels × seeds that succeed;
- ``critical``: the first level (in increasing severity) at which fewer than half of the seeds
  succeed (``None``: none fails).

The axes (severity 0 = nominal; the torque scales are fractions of each joint's effort limit,
so one grid fits arms from 1 to 300 N·m):

=================== =====================================================================
``model``           θ̂(0) = (1 − s)·θ: the model's (and the adaptation's start) parameter error
``noise``           σ_q = s rad of position noise
``torque_noise``    σ_τ = s · τ_max of torque noise
``torque_response`` the actuators' lag T_a = s seconds (:class:`~ofsmc.sim.ActuatorConfig`)
``delay``           s samples of measurement delay
``perturbation``    3 impulses of s · τ_max · 20 ms and 1 step of s · τ_max for 0.2 s at seeded
                    times after 1 s (:class:`~ofsmc.sim.DisturbanceConfig`)
``friction_loss``   MuJoCo's dry friction s · τ_max (the MuJoCo plant only)
``damping``         MuJoCo's joint damping s N·m·s/rad (the MuJoCo plant only)
=================== =====================================================================

The rows are ordinary :class:`~ofsmc.bench.BenchRow` s (``axis``, ``level``): cached, run on
local processes or Dask, one robot's rows batched, like ``ofsmc bench``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from ofsmc.errors import ConfigError

__all__ = ["AXES", "DEFAULT_ROBUSTNESS_CONTROLLERS", "DEFAULT_ROBUSTNESS_ROBOTS",
           "MUJOCO_AXES", "TOLERANCE", "format_scores", "make_robustness_rows", "scores",
           "write_charts"]

#: severity levels per axis, increasing (the first is nominal)
AXES: dict[str, tuple[float, ...]] = {
    "model": (0.0, 0.1, 0.2, 0.3, 0.5, 0.7, 0.8, 0.9),
    "noise": (0.0, 1e-4, 3e-4, 1e-3, 3e-3, 1e-2, 3e-2, 1e-1),
    "torque_noise": (0.0, 1e-3, 3e-3, 1e-2, 3e-2, 0.1, 0.3, 1.0),
    "torque_response": (0.0, 0.002, 0.005, 0.01, 0.02, 0.05, 0.1, 0.2),
    "delay": (0.0, 1.0, 2.0, 4.0, 8.0, 16.0, 32.0, 64.0),
    "perturbation": (0.0, 0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0),
    "friction_loss": (0.0, 1e-4, 3e-4, 1e-3, 3e-3, 1e-2, 3e-2, 0.1),
    "damping": (0.0, 0.01, 0.03, 0.1, 0.3, 1.0, 3.0, 10.0),
}
#: the axes that need the MuJoCo plant
MUJOCO_AXES = ("friction_loss", "damping")
UNITS = {"model": "1 − θ̂(0)/θ", "noise": "σ_q [rad]", "torque_noise": "σ_τ / τ_max",
         "torque_response": "T_a [s]", "delay": "samples", "perturbation": "× τ_max",
         "friction_loss": "× τ_max", "damping": "N·m·s/rad"}
TOLERANCE = 0.05  # [rad], worst joint's RMS error after the transient
DEFAULT_ROBUSTNESS_ROBOTS = ("two_link_planar", "three_link_planar_vertical", "panda", "ur5",
                             "kinova")
#: the paper's controllers: its four laws, its SMO comparison, and ASMC on a differentiated
#: position (the output-feedback problem solved the naive way)
DEFAULT_ROBUSTNESS_CONTROLLERS = ("smc", "ofbsmc", "asmc", "aofbsmc", "smo-asmc",
                                  "asmc:difference")


def make_robustness_rows(robots: Sequence[str], controllers: Sequence[str], *,
                         axes: Sequence[str] | None = None, seeds: int = 3,
                         duration: float = 10.0, plants: Sequence[str] = ("pinocchio",),
                         integrator: str = "rk4"):
    """Every robot × plant × controller × axis × level × seed as a BenchRow (robot-major).
    The MuJoCo axes are swept on the MuJoCo plant only; asking for them without it is
    refused."""
    from ofsmc.bench.sweep import make_rows

    axes = tuple(AXES) if axes is None else tuple(axes)
    for a in axes:
        if a not in AXES:
            raise ConfigError(f"robustness axis {a!r} is unknown; expected one of "
                              f"{', '.join(AXES)}")
    if len(set(axes)) != len(axes):
        raise ConfigError(f"robustness axes {','.join(axes)}: an axis is repeated")
    if any(a in MUJOCO_AXES for a in axes) and "mujoco" not in plants:
        raise ConfigError(f"robustness axes {', '.join(a for a in axes if a in MUJOCO_AXES)} "
                          "act on the MuJoCo plant: add --plants pinocchio,mujoco (or drop "
                          "them with --axes)")
    base = make_rows(robots, controllers, seeds=seeds, noise=(0.0,), mismatch=(1.0,),
                     duration=duration, plants=tuple(plants), integrator=integrator)
    import dataclasses

    rows = []
    for row in base:
        for a in axes:
            if a in MUJOCO_AXES and row.plant != "mujoco":
                continue
            for level in AXES[a]:
                rows.append(dataclasses.replace(row, axis=a, level=float(level)))
    return rows


def scores(table: list[dict[str, Any]], tolerance: float = TOLERANCE) -> list[dict[str, Any]]:
    """The table's rows (``run_rows`` of :func:`make_robustness_rows`) grouped per robot ×
    plant × controller × axis: ``score``, ``critical`` and the successes per level."""
    if not (isinstance(tolerance, int | float) and math.isfinite(tolerance) and tolerance > 0):
        raise ConfigError(f"tolerance={tolerance!r} must be a finite value > 0 [rad]")
    groups: dict[tuple, dict[float, list[bool]]] = {}
    for r in table:
        if r.get("axis") is None:
            continue
        key = (r["robot"], r["plant"], r["controller"], r["axis"])
        err = r.get("rms_error_after")
        ok = (r.get("status") == "ok" and err is not None and math.isfinite(err)
              and err <= tolerance)
        groups.setdefault(key, {}).setdefault(float(r["level"]), []).append(ok)
    out = []
    for (robot, plant, controller, axis), levels in groups.items():
        order = sorted(levels)
        flat = [ok for lv in order for ok in levels[lv]]
        critical = next((lv for lv in order
                         if sum(levels[lv]) < 0.5 * len(levels[lv])), None)
        out.append({"robot": robot, "plant": plant, "controller": controller, "axis": axis,
                    "score": sum(flat) / len(flat), "critical": critical,
                    "unit": UNITS[axis], "levels": order,
                    "succeeded": [sum(levels[lv]) for lv in order],
                    "seeds": [len(levels[lv]) for lv in order], "tolerance": tolerance})
    return out


def write_charts(table: list[dict[str, Any]], folder) -> list:
    """Per robot (and plant) a bar chart of every controller's score per axis, and per axis a
    heatmap robots × controllers of the score (the critical level written in each cell); PNG
    files written atomically into ``folder``. Returns their paths."""
    from pathlib import Path

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    written = []

    def save(fig, name: str) -> None:
        path = folder / name
        tmp = path.with_suffix(".tmp.png")
        fig.savefig(tmp, dpi=100)
        plt.close(fig)
        tmp.replace(path)
        written.append(path)

    def order(key: str) -> list:
        seen: list = []
        for r in table:
            if r[key] not in seen:
                seen.append(r[key])
        return seen

    controllers, axes = order("controller"), order("axis")
    for robot in order("robot"):
        for plant in order("plant"):
            rows = [r for r in table if r["robot"] == robot and r["plant"] == plant]
            if not rows:
                continue
            ax_here = [a for a in axes if any(r["axis"] == a for r in rows)]
            fig, ax = plt.subplots(figsize=(max(6.0, 1.3 * len(ax_here)), 3.6))
            width = 0.8 / max(len(controllers), 1)
            for c_i, ctl in enumerate(controllers):
                vals = [next((r["score"] for r in rows if r["axis"] == a
                              and r["controller"] == ctl), np.nan) for a in ax_here]
                ax.bar(np.arange(len(ax_here)) + (c_i - (len(controllers) - 1) / 2) * width,
                       vals, width, label=ctl)
            ax.set_xticks(np.arange(len(ax_here)), ax_here, fontsize=8)
            ax.set_ylim(0, 1.05)
            ax.set_ylabel("score (fraction succeeded)")
            ax.set_title(f"{robot} ({plant}): robustness per axis", fontsize=10)
            ax.legend(fontsize=7, ncol=3, loc="lower left")
            fig.tight_layout()
            save(fig, f"robustness_{Path(str(robot)).stem}_{plant}.png")
    robots = order("robot")
    for axis in axes:
        rows = [r for r in table if r["axis"] == axis]
        grid = np.full((len(robots), len(controllers)), np.nan)
        crit = [["" for _ in controllers] for _ in robots]
        for r in rows:
            i, j = robots.index(r["robot"]), controllers.index(r["controller"])
            grid[i, j] = r["score"]
            crit[i][j] = "—" if r["critical"] is None else f"{r['critical']:g}"
        fig, ax = plt.subplots(figsize=(1.4 * len(controllers) + 2.5, 0.6 * len(robots) + 1.6))
        im = ax.imshow(grid, vmin=0, vmax=1, cmap="RdYlGn", aspect="auto")
        for i in range(len(robots)):
            for j in range(len(controllers)):
                if np.isfinite(grid[i, j]):
                    ax.text(j, i, f"{grid[i, j]:.2f}\n{crit[i][j]}", ha="center", va="center",
                            fontsize=7)
        ax.set_xticks(range(len(controllers)), controllers, fontsize=8, rotation=20)
        ax.set_yticks(range(len(robots)), [Path(str(r)).stem for r in robots], fontsize=8)
        ax.set_title(f"{axis}: score (critical level, {UNITS[axis]})", fontsize=9)
        fig.colorbar(im, ax=ax, fraction=0.04)
        fig.tight_layout()
        save(fig, f"robustness_heatmap_{axis}.png")
    return written


def _score_cells(table: list[dict[str, Any]]) -> list[list[str]]:
    """A header and one row per robot × plant × controller, a column per axis (the score, and
    the critical level in brackets)."""
    axes = []
    for r in table:
        if r["axis"] not in axes:
            axes.append(r["axis"])
    lines = {}
    for r in table:
        key = (r["robot"], r["plant"], r["controller"])
        crit = "—" if r["critical"] is None else f"{r['critical']:g}"
        lines.setdefault(key, {})[r["axis"]] = f"{r['score']:.2f} ({crit})"
    head = ["robot", "plant", "controller", *axes]
    return [head] + [[str(k[0]), k[1], k[2], *(v.get(a, "") for a in axes)]
                     for k, v in lines.items()]


def scores_markdown(table: list[dict[str, Any]]) -> str:
    """The scores (:func:`scores` rows, or ``scores.json``) as a Markdown table."""
    cells = _score_cells(table)
    out = ["| " + " | ".join(c) + " |" for c in cells]
    out.insert(1, "|" + "---|" * len(cells[0]))
    return "\n".join(out)


def format_scores(table: list[dict[str, Any]]) -> str:
    """The scores as a plain-text table: one line per robot × plant × controller, a column
    per axis (score, and the critical level in brackets)."""
    cells = _score_cells(table)
    head = cells[0]
    widths = [max(len(c[i]) for c in cells) for i in range(len(head))]
    out = ["  ".join(x.ljust(w) for x, w in zip(c, widths, strict=True)) for c in cells]
    out.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(out)
