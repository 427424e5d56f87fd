"""The paper's figures, laid out like the paper: desired dashed, output solid, torque below."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from ofsmc._files import atomic_write
from ofsmc.scenarios.claims import claims_markdown, evaluate_claims
from ofsmc.scenarios.reproduce import run_paper_scenarios
from ofsmc.viz.plots import figure, save_figure

__all__ = [
    "PAPER_CAPTIONS",
    "disturbance_figure",
    "epsilon_figure",
    "observer_comparison_figure",
    "smo_figure",
    "tracking_figure",
    "write_paper",
]

PAPER_CAPTIONS = {
    "fig1": "ASMC, true velocity, no noise, θ̂(0) = 0",
    "fig2": "Disturbance levels: measurement noise on q and input noise on τ",
    "fig3": "ASMC on differentiated noisy position, θ̂(0) = (2, 2), Γ = I",
    "fig4": "AOFBSMC (linear observer, ε = 0.01), no noise",
    "fig5": "AOFBSMC (linear observer, ε = 0.01) with noise",
    "fig6": "AOFBSMC: linear observer (9) solid, model-based (26) dashed",
    "fig7": "SMO: position estimation error ẽ1 of joint 1",
    "fig8": "SMO: velocity estimation error of joint 1",
    "fig9": "SMO: derivative of the position estimation error of joint 1",
    "fig10": "SMO: compensation term v1",
    "fig11": "SMO-ASMC: estimate θ̂1 (true value dashed)",
}


def _status(res) -> str:
    return "" if res.status == "ok" else f" — {res.status} at t = {res.t_end:.2f} s"


def tracking_figure(res, path: str | Path, title: str) -> Path:
    s = res.signals
    fig = figure(figsize=(8.5, 5.2))
    axes = fig.subplots(2, 2, sharex=True)
    for j in range(2):
        ax = axes[0, j]
        ax.plot(s["t"], s["q_d"][:, j], "k--", lw=1.0, label="desired")
        ax.plot(s["t"], s["q"][:, j], "C0", lw=1.0, label="output")
        ax.set_title(f"joint {j + 1}", fontsize=9)
        ax.set_ylabel("q [rad]")
        axes[1, j].plot(s["t"], s["tau"][:, j], "C2", lw=0.6)
        axes[1, j].set_ylabel("τ [N·m]")
        axes[1, j].set_xlabel("t [s]")
    axes[0, 0].legend(fontsize=7)
    fig.suptitle(title + _status(res), fontsize=10)
    fig.tight_layout()
    return save_figure(fig, path)


def disturbance_figure(res, path: str | Path, title: str) -> Path:
    s = res.signals
    fig = figure(figsize=(8.5, 5.2))
    axes = fig.subplots(2, 2, sharex=True)
    wq = s["q_meas"] - s["q"]
    wt = s["tau_applied"] - s["tau"]
    for j in range(2):
        axes[0, j].plot(s["t"], wq[:, j] * 1e3, "C0", lw=0.3)
        axes[0, j].set_ylabel("w on q [mrad]")
        axes[0, j].set_title(f"joint {j + 1}: σ = {wq[:, j].std() * 1e3:.2g} mrad, "
                             f"{wt[:, j].std():.2g} N·m", fontsize=9)
        axes[1, j].plot(s["t"], wt[:, j], "C1", lw=0.3)
        axes[1, j].set_ylabel("w on τ [N·m]")
        axes[1, j].set_xlabel("t [s]")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return save_figure(fig, path)


def observer_comparison_figure(linear, model4, model0, path: str | Path, title: str) -> Path:
    fig = figure(figsize=(9.0, 8.0))
    axes = fig.subplots(4, 2, sharex=True)
    for c, (model, label) in enumerate(((model4, "θ̂_obs = θ − 4"), (model0, "θ̂_obs = θ"))):
        for r, (key, j, ylabel) in enumerate((("e", 0, "(a) e1, joint 1 [rad]"),
                                              ("e", 1, "(b) e1, joint 2 [rad]"),
                                              ("tau", 0, "(c) τ1 [N·m]"),
                                              ("tau", 1, "(d) τ2 [N·m]"))):
            ax = axes[r, c]
            for res, style in ((linear, "C0-"), (model, "C3--")):
                s = res.signals
                y = s["q"][:, j] - s["q_d"][:, j] if key == "e" else s["tau"][:, j]
                ax.plot(s["t"], y, style, lw=0.8)
            if c == 0:
                ax.set_ylabel(ylabel, fontsize=8)
            if r == 0:
                ax.set_title(label + _status(model), fontsize=9)
        axes[3, c].set_xlabel("t [s]")
    axes[0, 0].legend(["linear (9)", "model-based (26)"], fontsize=7)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return save_figure(fig, path)


def epsilon_figure(eps05, eps05_free, eps001, path: str | Path, title: str) -> Path:
    """Tracking error of AOFBSMC with the paper's ε = 0.05 (with and without the torque limit)
    beside ε = 0.01, per joint."""
    fig = figure(figsize=(8.5, 4.6))
    axes = fig.subplots(2, 2, sharex=True)
    runs = ((eps001, "C0-", "ε = 0.01, τ_max = 300 N·m"),
            (eps05, "C3-", "ε = 0.05, τ_max = 300 N·m"),
            (eps05_free, "k--", f"ε = 0.05, no limit ({eps05_free.status}"
                                f" at {eps05_free.t_end:.2f} s)"))
    for j in range(2):
        for res, style, label in runs:
            s = res.signals
            axes[0, j].plot(s["t"], s["q"][:, j] - s["q_d"][:, j], style, lw=0.7, label=label)
            axes[1, j].plot(s["t"], s["tau"][:, j], style, lw=0.5)
        axes[0, j].set_title(f"joint {j + 1}", fontsize=9)
        axes[0, j].set_ylim(-1.5, 1.5)
        axes[0, j].set_ylabel("e1 [rad]")
        axes[1, j].set_ylim(-400, 400)
        axes[1, j].set_ylabel("τ [N·m]")
        axes[1, j].set_xlabel("t [s]")
    axes[0, 0].legend(fontsize=7, loc="lower left")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return save_figure(fig, path)


def smo_figure(res, which: str, path: str | Path, title: str) -> Path:
    s = res.signals
    t = s["t"]
    fig = figure(figsize=(7.0, 3.4))
    ax = fig.subplots()
    if which == "fig7":
        ax.plot(t, s["e_tilde"][:, 0], "C0", lw=0.6)
        ax.set_ylabel("ẽ1 = q̂1 − q1 [rad]")
    elif which == "fig8":
        ax.plot(t, s["v_hat"][:, 0] - s["v"][:, 0], "C1", lw=0.6)
        ax.set_ylabel("q̂̇1 − q̇1 [rad/s]")
    elif which == "fig9":
        ax.plot(t[1:], np.diff(s["e_tilde"][:, 0]) / res.meta["dt"], "C2", lw=0.4)
        ax.set_ylabel("dẽ1/dt [rad/s]")
    elif which == "fig10":
        ax.plot(t, s["v_comp"][:, 0], "C3", lw=0.4)
        ax.set_ylabel("v1")
    elif which == "fig11":
        ax.plot(t, s["theta_hat"][:, 0], "C0", lw=1.0, label="θ̂1")
        ax.axhline(res.meta["theta_true"][0], color="k", ls="--", lw=1.0, label="θ1")
        ax.set_ylabel("θ̂1")
        ax.legend(fontsize=7)
    ax.set_xlabel("t [s]")
    fig.suptitle(title + _status(res), fontsize=10)
    fig.tight_layout()
    return save_figure(fig, path)


def write_paper(out: str | Path, *, duration: float | None = None, save_results: bool = True,
                report: Callable[[str, Any, float], None] | None = None,
                workers: int = 1) -> dict[str, Any]:
    """Write ``fig1.png`` … ``fig11.png``, ``eps.png`` (the ε = 0.05 finding), ``claims.json``,
    ``claims.md`` (and the result files)
    to ``out``; return ``{"figures": [...], "claims": [...], "runs": {...}}``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    def keep(name: str, res) -> None:  # each run as it ends: an interrupt loses none
        res.save(out / "runs" / f"{name}.npz")

    runs = run_paper_scenarios(duration=duration, report=report,
                               keep=keep if save_results else None, workers=workers)
    stopped = [name for name, res in runs.items() if res.status == "interrupted"]
    if stopped:  # never draw or judge from a truncated run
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
                                   "holds": c.holds, "marginal": c.marginal}
                                  for c in claims], indent=2) + "\n")
    atomic_write(out / "claims.md", claims_markdown(claims))
    return {"figures": sorted(str(p) for p in figs), "claims": claims, "runs": runs}
