"""Matplotlib figures of runs: tracking, error and torque per joint (the paper's layout)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ofsmc._files import atomic_write

__all__ = ["figure", "plot_run", "save_figure"]


def figure(*args, **kwargs):
    """A new Matplotlib figure on the Agg backend (no display needed)."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt.figure(*args, **kwargs)


def save_figure(fig, path: str | Path, dpi: int = 110) -> Path:
    """Save atomically (temporary file, then rename) and close the figure."""
    import matplotlib.pyplot as plt

    try:
        return atomic_write(Path(path), lambda fh: fig.savefig(fh, dpi=dpi, format="png"))
    finally:
        plt.close(fig)


def plot_run(result, path: str | Path, *, joints: Sequence[int] | None = None,
             title: str | None = None) -> Path:
    """Tracking (desired dashed, output solid), error and torque for each joint, as a PNG; with
    an adaptive law, a fourth row: the smallest eigenvalue of each joint's body's estimated
    pseudo-inertia (below zero: not physical), and a last row across the figure: what can
    converge — the base parameters' relative error and the prediction error over time."""
    s = result.signals
    nv = s["q"].shape[1]
    joints = list(range(min(nv, 7))) if joints is None else list(joints)
    names = result.meta.get("joint_names") or [f"joint {j + 1}" for j in range(nv)]
    eig = s.get("pseudo_inertia_min_eig")
    rows = 4 if eig is not None and eig.size and eig.shape[1] == nv else 3
    converge = [k for k in ("base_error", "prediction_error") if k in s and s[k].size]
    rows += 1 if converge else 0
    fig = figure(figsize=(3.0 * len(joints) + 0.5, 2.2 * rows))
    axes = fig.subplots(rows, len(joints), squeeze=False, sharex=True)
    t = s["t"]
    for c, j in enumerate(joints):
        ax = axes[0, c]
        ax.plot(t, s["q_d"][:, j], "k--", lw=1.0, label="desired")
        ax.plot(t, s["q"][:, j], "C0", lw=1.0, label="output")
        ax.set_title(str(names[j]), fontsize=9)
        axes[1, c].plot(t, s["q"][:, j] - s["q_d"][:, j], "C3", lw=0.8)
        axes[2, c].plot(t, s["tau"][:, j], "C2", lw=0.6)
        if rows - bool(converge) == 4:
            axes[3, c].plot(t, eig[:, j], "C4", lw=0.8)
            axes[3, c].axhline(0.0, color="k", lw=0.5)
        axes[rows - 1, c].set_xlabel("t [s]")
    axes[0, 0].set_ylabel("q [rad]")
    axes[1, 0].set_ylabel("e1 [rad]")
    axes[2, 0].set_ylabel("τ [N·m]")
    if rows - bool(converge) == 4:
        axes[3, 0].set_ylabel("λ_min(Ĵ) [kg·m²]")
    if converge:  # one axis across the last row
        grid = axes[rows - 1, 0].get_gridspec()
        for ax in axes[rows - 1, :]:
            ax.remove()
        wide = fig.add_subplot(grid[rows - 1, :], sharex=axes[0, 0])
        labels = {"base_error": "base parameters ‖Rπ̃‖/‖Rπ‖",
                  "prediction_error": "prediction error (RMS τ, relative)"}
        for k, color in zip(converge, ("C5", "C1"), strict=False):
            wide.semilogy(t, np.maximum(s[k], 1e-16), color, lw=0.9, label=labels[k])
        wide.set_xlabel("t [s]")
        wide.set_ylabel("relative error")
        wide.legend(fontsize=7, loc="best")
    axes[0, 0].legend(fontsize=7, loc="best")
    status = "" if result.status == "ok" else f" — {result.status} at t = {result.t_end:.3f} s"
    fig.suptitle((title or f"{result.meta.get('robot', '')} · "
                  f"{result.meta.get('controller', '')}") + status, fontsize=10)
    fig.tight_layout()
    return save_figure(fig, path)


