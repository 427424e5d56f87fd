"""The paper's claims (SPEC §4), each measured on results and judged by a stated relation.

Every function takes the results it needs and returns a :class:`Claim` with the numbers; a
claim that does not reproduce is reported as not holding, with its numbers.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from ofsmc._json import as_floats
from ofsmc.scenarios.ensemble import describe, verdict

__all__ = ["CLAIM_RUNS", "Claim", "claims_markdown", "evaluate_claims", "switching_authority"]


@dataclass(frozen=True)
class Claim:
    """One claim: ``id``, the ``claim`` in words, what was ``measured`` (numbers and the rule
    they were judged by) and whether it ``holds``; ``marginal`` when the members of an
    ensemble (:mod:`ofsmc.scenarios.ensemble`) disagree, so no verdict stands (``holds`` is
    then false)."""

    id: str
    claim: str
    measured: str
    holds: bool
    numbers: dict[str, Any]
    marginal: bool = False

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


#: the scenarios every claim needs
CLAIM_RUNS = ("fig1", "fig3", "fig4", "fig5", "fig6", "fig6-model-4", "fig6-model-0", "fig7",
              "smo-escape", "smo-printed-w", "smo-printed-w-fine", "smo-printed-w-nov",
              "smo-printed-w-nov-fine", "smo-printed-v", "smo-printed-v-fine", "eps-0.05",
              "eps-0.05-nolimit")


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


def claim_6(smo, escape) -> list[Claim]:
    """6a–6f on the pinned reading (``fig7``, 20 s) and its escape run (``smo-escape``)."""
    s = smo.signals
    t = s["t"]
    e = s["e_tilde"][:, 0]
    de = np.diff(e) / smo.meta["dt"]
    v1 = s["v_comp"][:, 0]
    th1 = s["theta_hat"][:, 0]
    true1 = smo.meta["theta_true"][0]
    changes = _sign_changes(e)
    v_flips = _sign_changes(v1)
    switching = e != 0  # sgn(ẽ) = 0 (exactly at rest, t = 0) gives v = 0 by definition
    v_min = float(np.abs(v1[switching]).min()) if switching.any() else 0.0
    first = t <= 1.0
    change_first = float(np.abs(th1[first] - th1[0]).max())
    dev_first = float(np.abs(th1[first] - true1).max())
    k4 = min(int(np.searchsorted(t, 4.0)), t.size - 1)
    drift_late = float(th1[-1] - th1[k4])
    bounded = smo.status == "ok"
    rms_de = float(np.sqrt(np.mean(de * de))) if de.size else 0.0
    return [
        Claim("6a", "The SMO's position error ẽ1 is not zero and switches (Fig 7)",
              f"max |ẽ1| = {np.abs(e).max():.3g} rad, {changes} sign changes in "
              f"{t[-1]:.2f} s; rule: max |ẽ1| > 0 and > 100 sign changes",
              bool(np.abs(e).max() > 0 and changes > 100),
              {"max_abs": float(np.abs(e).max()), "sign_changes": changes}),
        Claim("6b", "The derivative of the SMO's position error is not zero (Fig 9)",
              f"RMS dẽ1/dt = {rms_de:.3g} rad/s; rule: > 1e-3", bool(rms_de > 1e-3),
              {"rms": rms_de}),
        Claim("6c", "The compensation term v1 is discontinuous (Fig 10)",
              f"|v1| ≥ {v_min:.3g} whenever ẽ1 ≠ 0 and v1 changes sign {v_flips} times, each a "
              f"jump of at least {2 * v_min:.3g}; rule: bounded away from 0 and > 100 sign "
              "changes", bool(v_min > 0 and v_flips > 100),
              {"min_abs": v_min, "sign_changes": v_flips}),
        Claim("6d", "θ̂1 approaches its true value and then drifts without projection (Fig 11)",
              f"θ̂1(0) = θ1 = {true1:g} (pinned); within {dev_first:.3g} of θ1 in the first "
              f"second (change {change_first:.3g}), θ̂1 = {th1[k4]:.4g} at {t[k4]:.0f} s and "
              f"{th1[-1]:.4g} at {t[-1]:.0f} s: a drift of {drift_late:+.3g} after 4 s; rule: "
              "the loop stays bounded and the change after 4 s exceeds the first second's",
              bool(bounded and abs(drift_late) > change_first),
              {"change_first_second": change_first, "theta1_at_4s": float(th1[k4]),
               "theta1_end": float(th1[-1]), "drift_after_4s": drift_late}),
        Claim("6e", "Adding the discontinuous control term −K sgn(ŝ) to (28) makes the loop "
              "escape (K = 15)",
              f"with −K sgn(ŝ): {describe(escape)}; without: "
              f"{smo.status} through {smo.t_end:.1f} s; rule: it diverges (every member of "
              "the ensemble) and the loop without it does not",
              bool(verdict(escape) is False and bounded),
              {"t_end_with_term": escape.t_end, "status_with_term": escape.status,
               "ensemble": escape.meta.get("ensemble")},
              marginal=verdict(escape) is None),
        Claim("6f", "The SMO loop stays bounded for 20 s without the extra term",
              f"{smo.status} through t = {smo.t_end:.2f} s, RMS e1 "
              f"{_fmt(_m(smo)['rms_error'])} rad, max |τ| {np.abs(s['tau']).max():.3g} N·m; "
              f"rule: status ok over the whole run ({smo.meta['duration']:g} s)",
              bool(bounded and smo.t_end >= smo.meta["duration"] - 1e-9),
              {"status": smo.status, "t_end": smo.t_end, "rms_error": _m(smo)["rms_error"]}),
    ]


def _outcome(res) -> str:
    if res.status == "ok":
        return f"bounded through {res.t_end:.2f} s"
    return f"{res.status} at {res.t_end:.3f} s"


def switching_authority(res) -> dict[str, float]:
    """The observer's switching authority ``λ2o + λ1o |W_ii|`` per joint at the first reference
    switch (t = 4 s, or the last sample before it) beside the largest desired acceleration
    there: when the authority is the smaller, q̂2 cannot follow the reference's jump in q̈_d."""
    from ofsmc.robot import load_robot

    s, meta = res.signals, res.meta
    spec = meta["scenario"]["controller"]
    t = s["t"]
    k = min(int(np.searchsorted(t, 4.0)), t.size - 1)
    robot = load_robot(meta["scenario"]["robot"], params=meta["params"])
    model = robot.with_theta(s["theta_hat"][k], check=False)
    lam = np.broadcast_to(np.asarray(spec["smo_lam"], dtype=float), (robot.nv,))
    kfb = np.broadcast_to(np.asarray(spec["smo_k_feedback"], dtype=float), (robot.nv,))
    q = s["q"][k]
    vr = s["qd_d"][k] - lam * (q - s["q_d"][k])
    W = -(model.mass_matrix(q) * lam + model.coriolis_matrix(q, vr) + np.diag(kfb))
    smo = spec["smo"]
    authority = smo["lambda2o"] + smo["lambda1o"] * np.abs(np.diag(W))
    window = (t >= 3.9) & (t <= 4.3)
    qdd = np.abs(s["qdd_d"][window]).max(axis=0) if window.any() else np.abs(s["qdd_d"][k])
    return {"authority": authority.tolist(), "max_qdd_d": qdd.tolist(), "t": float(t[k])}


def claim_printed(printed_w, printed_w_fine, no_v, no_v_fine, printed_v, printed_v_fine
                  ) -> list[Claim]:
    """6g–6i: what each printed reading of (27) does, at 1 ms and at 0.1 ms."""
    auth = switching_authority(no_v)
    rows = [
        ("6g", "Read as printed, −W(ŝ − λ1o sgn ẽ) with v = −ψ sgn ẽ, the SMO loop stays "
         "bounded", printed_w, printed_w_fine, ""),
        ("6h", "Read as printed, −W(ŝ − λ1o sgn ẽ) without v (the first reading), the SMO loop "
         "stays bounded", no_v, no_v_fine,
         f"; at the first switch the observer's switching authority λ2o + λ1o|W_ii| = "
         f"{_fmt(auth['authority'])} rad/s² vs the reference's |q̈_d| up to "
         f"{_fmt(auth['max_qdd_d'])} rad/s²"),
        ("6i", "Read with the printed v = +ψ sgn ẽ injected (pinned W), the SMO loop stays "
         "bounded", printed_v, printed_v_fine, ""),
    ]
    out = []
    for cid, text, coarse, fine, extra in rows:
        bounded = verdict(coarse)
        ok = bounded is True and fine.status == "ok"
        out.append(Claim(
            cid, text,
            f"1 ms: {describe(coarse)} of {coarse.meta['duration']:g} s; 0.1 ms (one run): "
            f"{_outcome(fine)} of {fine.meta['duration']:g} s{extra}; rule: bounded at both "
            "periods (at 1 ms in every member of the ensemble)", bool(ok),
            {"status_1ms": coarse.status, "t_end_1ms": coarse.t_end,
             "ensemble_1ms": coarse.meta.get("ensemble"),
             "status_01ms": fine.status, "t_end_01ms": fine.t_end,
             **({"authority": auth} if cid == "6h" else {})},
            marginal=bounded is None))
    return out


def claim_7(fig1) -> Claim:
    s = fig1.signals
    V = s["V"]
    tmax = as_floats(fig1.meta["tau_max"])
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
    free = verdict(eps05_free)
    ok = free is True and max(a["rms_error"]) < 2 * max(c["rms_error"])
    return Claim("8", "The paper's observer ε = 0.05 (H = I) is fast enough for the loop "
                 "(§4.1, Figs 4–5)",
                 f"design check {'warns' if warned else 'passes'}; without a torque limit "
                 f"{describe(eps05_free)}; with τ_max = 300 N·m "
                 f"RMS e1 {_fmt(a['rms_error'])} rad vs {_fmt(c['rms_error'])} rad at ε = 0.01",
                 bool(ok), {"t_end_nolimit": eps05_free.t_end, "status_nolimit":
                            eps05_free.status, "ensemble_nolimit":
                            eps05_free.meta.get("ensemble"), "rms_error": a["rms_error"],
                            "rms_error_eps_001": c["rms_error"], "design_warned": warned},
                 marginal=free is None)


def evaluate_claims(runs: dict[str, Any]) -> list[Claim]:
    """All claims from the results of :data:`CLAIM_RUNS` (``fig4`` stands for ε = 0.01)."""
    r = runs
    return [
        claim_1(r["fig1"]), claim_2(r["fig1"], r["fig3"]), claim_3(r["fig1"], r["fig4"]),
        claim_4(r["fig3"], r["fig5"]), claim_5a(r["fig6"], r["fig6-model-4"]),
        claim_5b(r["fig6"], r["fig6-model-0"]), *claim_6(r["fig7"], r["smo-escape"]),
        *claim_printed(r["smo-printed-w"], r["smo-printed-w-fine"], r["smo-printed-w-nov"],
                       r["smo-printed-w-nov-fine"], r["smo-printed-v"], r["smo-printed-v-fine"]),
        claim_7(r["fig1"]), claim_8(r["eps-0.05"], r["eps-0.05-nolimit"], r["fig4"]),
    ]


def claims_markdown(claims: list[Claim]) -> str:
    lines = ["| id | claim | measured | holds |", "|---|---|---|---|"]
    for c in claims:
        verdict_text = "yes" if c.holds else "marginal" if c.marginal else "**no**"
        lines.append(f"| {c.id} | {c.claim} | {c.measured.replace('|', chr(92) + '|')} | "
                     f"{verdict_text} |")
    from ofsmc.scenarios.ensemble import ENSEMBLE_SIZE, MARGINAL, PERTURBATION

    lines += ["", f"The runs whose outcome moves with rounding ({', '.join(MARGINAL)}) are "
              f"measured as ensembles of {ENSEMBLE_SIZE}: the scenario and "
              f"{ENSEMBLE_SIZE - 1} copies with one joint's q(0) moved by {PERTURBATION:g} rad "
              "(joint and sign cycling); a verdict stands only where every member agrees, "
              "else the claim is marginal. The spread (min / median / max escape time) is in "
              "the measured column."]
    return "\n".join(lines) + "\n"
