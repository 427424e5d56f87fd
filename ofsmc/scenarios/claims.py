"""The paper's claims (SPEC §4), each measured on results and judged by a stated relation.

Every function takes the results it needs and returns a :class:`Claim` with the numbers; a
claim that does not reproduce is reported as not holding, with its numbers.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

__all__ = ["CLAIM_RUNS", "Claim", "claims_markdown", "evaluate_claims"]


@dataclass(frozen=True)
class Claim:
    """One claim: ``id``, the ``claim`` in words, what was ``measured`` (numbers and the rule
    they were judged by) and whether it ``holds``."""

    id: str
    claim: str
    measured: str
    holds: bool
    numbers: dict[str, Any]

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


#: the scenarios every claim needs
CLAIM_RUNS = ("fig1", "fig3", "fig4", "fig5", "fig6", "fig6-model-4", "fig6-model-0", "fig7",
              "smo-compensated", "eps-0.05", "eps-0.05-nolimit")


def _m(res) -> dict[str, Any]:
    return res.metrics()


def _fmt(xs) -> str:
    return "(" + ", ".join(f"{x:.3g}" for x in xs) + ")"


def claim_1(fig1) -> Claim:
    m = _m(fig1)
    ok = fig1.status == "ok" and max(m["max_error_after"]) < 0.05
    return Claim("1", "ASMC tracks the reference with no noise (Fig 1)",
                 f"status {fig1.status}; RMS e1 {_fmt(m['rms_error'])} rad, max |e1| after "
                 f"{m['transient']:g} s {_fmt(m['max_error_after'])} rad (rule: < 0.05 rad, 5 % "
                 f"of the ±1 rad reference)", bool(ok),
                 {"rms_error": m["rms_error"], "max_error_after": m["max_error_after"]})


def claim_2(fig1, fig3) -> Claim:
    a, b = _m(fig1), _m(fig3)
    effort = np.array(b["rms_torque"]) / np.array(a["rms_torque"])
    chatter = np.array(b["chattering"]) / np.array(a["chattering"])
    ok = effort.min() > 2.0 and chatter.min() > 100.0
    return Claim("2", "With noise, ASMC on differentiated position needs much larger control "
                 "effort and chatters (Fig 3)",
                 f"RMS τ {_fmt(b['rms_torque'])} vs {_fmt(a['rms_torque'])} N·m noise-free "
                 f"(×{_fmt(effort)}); chattering {_fmt(b['chattering'])} vs "
                 f"{_fmt(a['chattering'])} N·m/s (×{_fmt(chatter)}); rule: effort ×2 and "
                 "chattering ×100 on both joints", bool(ok),
                 {"effort_ratio": effort.tolist(), "chattering_ratio": chatter.tolist()})


def claim_3(fig1, fig4) -> Claim:
    a, b = _m(fig1), _m(fig4)
    de = np.abs(np.array(b["rms_error"]) / np.array(a["rms_error"]) - 1)
    dt = np.abs(np.array(b["rms_torque"]) / np.array(a["rms_torque"]) - 1)
    ok = de.max() < 0.2 and dt.max() < 0.2
    return Claim("3", "AOFBSMC without noise performs like ASMC (Fig 4 vs Fig 1)",
                 f"RMS e1 {_fmt(b['rms_error'])} vs {_fmt(a['rms_error'])} rad, RMS τ "
                 f"{_fmt(b['rms_torque'])} vs {_fmt(a['rms_torque'])} N·m; rule: within 20 %",
                 bool(ok), {"error_rel_diff": de.tolist(), "torque_rel_diff": dt.tolist()})


def claim_4(fig3, fig5) -> Claim:
    a, b = _m(fig3), _m(fig5)
    err = np.array(b["rms_error"]) / np.array(a["rms_error"])
    eff = np.array(b["rms_torque"]) / np.array(a["rms_torque"])
    chat = np.array(b["chattering"]) / np.array(a["chattering"])
    ok = err.max() < 0.5 and eff.max() < 0.5
    return Claim("4", "With noise, AOFBSMC tracks much better than ASMC and with much smaller "
                 "effort (Fig 5 vs Fig 3)",
                 f"AOFBSMC/ASMC: RMS e1 ×{_fmt(err)}, RMS τ ×{_fmt(eff)}, chattering "
                 f"×{_fmt(chat)}; rule: error and effort at most half on both joints", bool(ok),
                 {"error_ratio": err.tolist(), "effort_ratio": eff.tolist(),
                  "chattering_ratio": chat.tolist()})


def _compare_observers(cid: str, text: str, linear, model) -> Claim:
    a, b = _m(linear), _m(model)
    err = np.array(a["rms_error"]) / np.array(b["rms_error"])
    eff = np.array(a["rms_torque"]) / np.array(b["rms_torque"])
    err_ok, eff_ok = bool(err.max() < 1.0), bool(eff.max() < 1.0)
    verdict = {(True, True): "both smaller", (True, False): "error smaller, effort NOT smaller",
               (False, True): "effort smaller, error NOT smaller",
               (False, False): "neither smaller"}[(err_ok, eff_ok)]
    return Claim(cid, text,
                 f"linear/model-based: RMS e1 ×{_fmt(err)} (linear {_fmt(a['rms_error'])}, "
                 f"model-based {_fmt(b['rms_error'])} rad), RMS τ ×{_fmt(eff)} (linear "
                 f"{_fmt(a['rms_torque'])}, model-based {_fmt(b['rms_torque'])} N·m): "
                 f"{verdict}; rule: the linear observer's error and effort both smaller on both "
                 "joints", err_ok and eff_ok,
                 {"error_ratio": err.tolist(), "effort_ratio": eff.tolist(),
                  "error_smaller": err_ok, "effort_smaller": eff_ok})


def claim_5a(fig6, model4) -> Claim:
    return _compare_observers(
        "5a", "With model error in the observer (θ̂_obs = θ − 4), the linear observer beats the "
        "model-based one (Fig 6 left)", fig6, model4)


def claim_5b(fig6, model0) -> Claim:
    return _compare_observers(
        "5b", "With an exact model in the observer (θ̂_obs = θ), the linear observer still "
        "beats the model-based one, as the paper says (Fig 6 right)", fig6, model0)


def _sign_changes(x: np.ndarray) -> int:
    s = np.sign(x)
    s = s[s != 0]
    return int(np.sum(s[1:] != s[:-1]))


def claim_6(smo, compensated) -> list[Claim]:
    s = smo.signals
    t = s["t"]
    # before an escape, judge on the run up to 0.25 s before it
    valid = t < max(t[-1] - 0.25, 0.0) if smo.status != "ok" else np.ones(t.size, bool)
    e = s["e_tilde"][valid, 0]
    de = np.diff(e) / smo.meta["dt"]
    v1 = s["v_comp"][valid, 0]
    th1 = s["theta_hat"][valid, 0]
    true1 = smo.meta["theta_true"][0]
    changes = _sign_changes(e)
    v_flips = _sign_changes(v1)
    switching = e != 0  # sgn(ẽ) = 0 (exactly at rest, t = 0) gives v = 0 by definition
    v_min = float(np.abs(v1[switching]).min()) if switching.any() else 0.0
    dev = np.abs(th1 - true1)
    early = dev[t[valid] <= 1.0]
    late_drift = float(dev[-1]) if dev.size else 0.0
    t_last = float(t[valid][-1]) if valid.any() else 0.0
    escape = float(np.abs(s["theta_hat"][:, 0] - true1).max())
    out = [
        Claim("6a", "The SMO's position error ẽ1 is not zero and switches (Fig 7)",
              f"max |ẽ1| = {np.abs(e).max():.3g} rad, {changes} sign changes in "
              f"{t[valid][-1]:.2f} s; rule: max |ẽ1| > 0 and > 100 sign changes",
              bool(np.abs(e).max() > 0 and changes > 100),
              {"max_abs": float(np.abs(e).max()), "sign_changes": changes}),
        Claim("6b", "The derivative of the SMO's position error is not zero (Fig 9)",
              f"RMS dẽ1/dt = {np.sqrt(np.mean(de * de)):.3g} rad/s; rule: > 1e-3",
              bool(np.sqrt(np.mean(de * de)) > 1e-3), {"rms": float(np.sqrt(np.mean(de * de)))}),
        Claim("6c", "The compensation term v1 is discontinuous (Fig 10)",
              f"|v1| ≥ {v_min:.3g} whenever ẽ1 ≠ 0 and v1 changes sign {v_flips} times, each a "
              f"jump of at least {2 * v_min:.3g}; rule: bounded away from 0 and > 100 sign "
              "changes", bool(v_min > 0 and v_flips > 100),
              {"min_abs": v_min, "sign_changes": v_flips}),
        Claim("6d", "θ̂1 approaches its true value and then drifts without projection (Fig 11)",
              f"θ̂(0) = θ here (pinned), so the approach is trivial; |θ̂1 − θ1| ≤ "
              f"{early.max() if early.size else 0:.3g} in the first second and "
              f"{late_drift:.3g} at t = {t_last:.2f} s, {escape:.3g} during the escape; "
              "rule: the error at the end of the pre-escape window is larger than in the first "
              "second (a drift)",
              bool(early.size and late_drift > early.max()),
              {"early_max": float(early.max()) if early.size else 0.0, "late": late_drift}),
        Claim("6e", "Injecting the discontinuous compensation v makes the loop escape",
              f"with v: {compensated.status} at t = {compensated.t_end:.3f} s; without v: "
              f"{smo.status} at t = {smo.t_end:.3f} s; rule: diverges within 1 s with v",
              bool(compensated.status == "diverged" and compensated.t_end < 1.0),
              {"t_end_with_v": compensated.t_end, "t_end_without_v": smo.t_end,
               "status_without_v": smo.status}),
    ]
    return out


def claim_7(fig1) -> Claim:
    s = fig1.signals
    V = s["V"]
    tmax = np.array([np.inf if x is None else x for x in fig1.meta["tau_max"]])
    sat = np.any(np.abs(s["tau_cmd"]) >= tmax, axis=1)
    free = ~(sat[:-1] | sat[1:])
    dV = np.diff(V)
    tol = 1e-4 * V[0]
    worst_free = float(dV[free].max()) if free.any() else 0.0
    worst_sat = float(dV[~free].max()) if (~free).any() else 0.0
    ok = worst_free <= tol
    return Claim("7", "V is non-increasing for the state-feedback ASMC without noise while the "
                 "torque is not saturated (eq. 20)",
                 f"largest increase of V over unsaturated samples {worst_free:.3g} "
                 f"(tolerance 1e-4·V(0) = {tol:.3g} for the 1 ms sampling), over saturated "
                 f"samples {worst_sat:.3g} ({np.mean(sat):.1%} of samples saturated)", bool(ok),
                 {"max_increase_unsaturated": worst_free, "max_increase_saturated": worst_sat,
                  "saturated_fraction": float(np.mean(sat))})


def claim_8(eps05, eps05_free, eps001) -> Claim:
    a, c = _m(eps05), _m(eps001)
    warned = bool(eps05.meta.get("design", {}).get("warnings"))
    ok = eps05_free.status == "ok" and max(a["rms_error"]) < 2 * max(c["rms_error"])
    return Claim("8", "The paper's observer ε = 0.05 (H = I) is fast enough for the loop "
                 "(§4.1, Figs 4–5)",
                 f"design check {'warns' if warned else 'passes'}; without a torque limit "
                 f"{eps05_free.status} at t = {eps05_free.t_end:.3f} s; with τ_max = 300 N·m "
                 f"RMS e1 {_fmt(a['rms_error'])} rad vs {_fmt(c['rms_error'])} rad at ε = 0.01",
                 bool(ok), {"t_end_nolimit": eps05_free.t_end, "status_nolimit":
                            eps05_free.status, "rms_error": a["rms_error"],
                            "rms_error_eps_001": c["rms_error"], "design_warned": warned})


def evaluate_claims(runs: dict[str, Any]) -> list[Claim]:
    """All claims from the results of :data:`CLAIM_RUNS` (``fig4`` stands for ε = 0.01)."""
    r = runs
    return [
        claim_1(r["fig1"]), claim_2(r["fig1"], r["fig3"]), claim_3(r["fig1"], r["fig4"]),
        claim_4(r["fig3"], r["fig5"]), claim_5a(r["fig6"], r["fig6-model-4"]),
        claim_5b(r["fig6"], r["fig6-model-0"]), *claim_6(r["fig7"], r["smo-compensated"]),
        claim_7(r["fig1"]), claim_8(r["eps-0.05"], r["eps-0.05-nolimit"], r["fig4"]),
    ]


def claims_markdown(claims: list[Claim]) -> str:
    lines = ["| id | claim | measured | holds |", "|---|---|---|---|"]
    for c in claims:
        lines.append(f"| {c.id} | {c.claim} | {c.measured.replace('|', chr(92) + '|')} | "
                     f"{'yes' if c.holds else '**no**'} |")
    return "\n".join(lines) + "\n"
