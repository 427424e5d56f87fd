"""Metrics of a run (SPEC §3), per joint, as plain lists (JSON-ready)."""

from __future__ import annotations

from typing import Any

import numpy as np

from ofsmc._json import as_floats

__all__ = ["DEFAULT_TRANSIENT", "compute_metrics"]

DEFAULT_TRANSIENT = 1.0  # [s]


def _rms(x: np.ndarray) -> list[float]:
    if x.shape[0] == 0:
        return [float("nan")] * x.shape[1]
    return np.sqrt(np.mean(x * x, axis=0)).tolist()


def _max(x: np.ndarray) -> list[float]:
    if x.shape[0] == 0:
        return [float("nan")] * x.shape[1]
    return np.max(np.abs(x), axis=0).tolist()


def compute_metrics(result, transient: float | None = None) -> dict[str, Any]:
    """Per joint: RMS and max |e1| [rad] over the whole run and after ``transient`` [s], RMS and
    max |τ| [N·m], chattering index Σ|τ_k − τ_{k−1}| / T [N·m/s], RMS velocity-estimation error
    [rad/s] (with an observer), the fraction of samples saturated; and whether V is
    non-increasing where it is logged. τ is the torque the controller applies (saturated).
    The default transient is 1 s, or a quarter of a shorter run."""
    s = result.signals
    t = s["t"]
    e = s["q"] - s["q_d"]
    tau = s["tau"]
    n = t.size
    dt = float(result.meta.get("dt", t[1] - t[0] if n > 1 else 1.0))
    duration = n * dt
    if transient is None:  # 1 s, or a quarter of a shorter run
        transient = min(DEFAULT_TRANSIENT, 0.25 * float(result.meta.get("duration", duration)))
    after = t >= transient
    out: dict[str, Any] = {
        "status": result.status,
        "t_end": result.t_end,
        "samples": n,
        "rms_error": _rms(e),
        "max_error": _max(e),
        "rms_error_after": _rms(e[after]),
        "max_error_after": _max(e[after]),
        "transient": transient,
        "rms_torque": _rms(tau),
        "max_torque": _max(tau),
        "chattering": (np.sum(np.abs(np.diff(tau, axis=0)), axis=0) / duration).tolist()
        if n > 1 else [0.0] * tau.shape[1],
    }
    if "v_hat" in s:
        out["rms_velocity_error"] = _rms(s["v_hat"] - s["v"])
    if "tau_max" in result.meta and result.meta["tau_max"] is not None:
        tmax = as_floats(result.meta["tau_max"])
        out["saturated_fraction"] = (np.mean(np.abs(s["tau_cmd"]) > tmax, axis=0).tolist()
                                     if n else [float("nan")] * tau.shape[1])
    else:
        out["saturated_fraction"] = [0.0] * tau.shape[1]
    if "pseudo_inertia_min_eig" in s and s["pseudo_inertia_min_eig"].size:
        from ofsmc.robot.pseudo_inertia import NONPHYSICAL

        eig = s["pseudo_inertia_min_eig"]
        out["min_pseudo_inertia_eig"] = float(np.min(eig))
        out["nonphysical_samples"] = int(np.sum(np.any(eig < NONPHYSICAL, axis=1)))
    for name in ("base_error", "prediction_error", "param_error", "log_det_distance",
                 "param_distance"):
        if name in s and s[name].size:
            out[f"{name}_start"] = float(s[name][0])
            out[f"{name}_end"] = float(s[name][-1])
    return out
