"""The paper's claims, measured on its scenarios (8 s instead of 20 s, every other pinned value
kept) and asserted as relations between runs; claims that do not reproduce are pinned as such."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from ofsmc.cli import main
from ofsmc.scenarios import PAPER_SCENARIOS
from ofsmc.scenarios.claims import evaluate_claims
from ofsmc.scenarios.ensemble import MARGINAL
from ofsmc.scenarios.reproduce import run_paper_scenarios


@pytest.fixture(scope="module")
def runs():
    """8 s runs, but the marginal ones whole (20 s) and as ensembles: their verdicts are the
    paper's and every CPU's."""
    return run_paper_scenarios(duration=8.0, full=MARGINAL, workers=2)


@pytest.fixture(scope="module")
def claims(runs):
    return {c.id: c for c in evaluate_claims(runs)}


def m(res):
    return res.metrics()


def test_pinned_values_are_spec_section_4() -> None:
    fig5 = PAPER_SCENARIOS["fig5"]
    c = fig5.controller
    assert (c.gains.k_feedback, c.gains.k_switch, c.gains.phi, c.gains.lam) == (125, 15, 0.7, 5)
    assert (c.adaptation.gamma, c.adaptation.lower, c.adaptation.upper, c.adaptation.delta) == \
        (10, -10, 10, 0.5)
    assert (c.observer.H1, c.observer.H2, c.observer.epsilon) == (1, 1, 0.01)
    assert fig5.theta_true == (10, 10) and c.theta_hat == (0, 0) and c.tau_max == 300
    assert (fig5.sim.noise.sigma_q, fig5.sim.noise.sigma_tau, fig5.sim.dt) == (1e-3, 0.5, 1e-3)
    assert PAPER_SCENARIOS["fig3"].controller.theta_hat == (2, 2)
    assert PAPER_SCENARIOS["fig3"].controller.adaptation.gamma == 1
    assert PAPER_SCENARIOS["eps-0.05"].controller.observer.epsilon == 0.05
    assert PAPER_SCENARIOS["fig6"].controller.observer.epsilon == 0.1


def test_claim_1_asmc_tracks(runs, claims) -> None:
    r = m(runs["fig1"])
    assert runs["fig1"].status == "ok"
    assert max(r["max_error_after"]) < 0.05 and claims["1"].holds


def test_claim_2_noise_blows_up_asmc_effort_and_chattering(runs, claims) -> None:
    a, b = m(runs["fig1"]), m(runs["fig3"])
    assert np.all(np.array(b["rms_torque"]) > 2 * np.array(a["rms_torque"]))
    assert np.all(np.array(b["chattering"]) > 100 * np.array(a["chattering"]))
    assert claims["2"].holds


def test_claim_3_aofbsmc_like_asmc_without_noise(runs, claims) -> None:
    a, b = m(runs["fig1"]), m(runs["fig4"])
    np.testing.assert_allclose(b["rms_error"], a["rms_error"], rtol=0.2)
    np.testing.assert_allclose(b["rms_torque"], a["rms_torque"], rtol=0.2)
    assert claims["3"].holds


def test_claim_4_aofbsmc_beats_asmc_under_noise(runs, claims) -> None:
    a, b = m(runs["fig3"]), m(runs["fig5"])
    assert np.all(np.array(b["rms_error"]) < 0.5 * np.array(a["rms_error"]))
    assert np.all(np.array(b["rms_torque"]) < 0.5 * np.array(a["rms_torque"]))
    assert np.all(np.array(b["chattering"]) < 0.1 * np.array(a["chattering"]))
    assert claims["4"].holds


def test_claim_5a_linear_observer_tracks_better_but_not_with_less_effort(runs, claims) -> None:
    """Reproduces in error, not in effort: the model-based observer with θ̂_obs = θ − 4 tracks
    worse, but the linear observer's (H = 20, ε = 0.1) ringing costs more torque."""
    lin, mod = m(runs["fig6"]), m(runs["fig6-model-4"])
    assert np.all(np.array(lin["rms_error"]) < np.array(mod["rms_error"]))
    assert np.all(np.array(lin["rms_torque"]) > np.array(mod["rms_torque"]))
    assert not claims["5a"].holds


def test_claim_5b_exact_model_observer_is_not_worse(runs, claims) -> None:
    """Does not reproduce: with an exact observer model, model-based tracks better."""
    lin, mod = m(runs["fig6"]), m(runs["fig6-model-0"])
    assert np.array(mod["rms_error"])[1] < np.array(lin["rms_error"])[1]
    assert not claims["5b"].holds


def test_claim_6_smo_pinned_reading(runs, claims) -> None:
    """The pinned reading (SPEC §2): bounded, switching, and θ̂1 drifting after 4 s."""
    smo, escape = runs["fig7"], runs["smo-escape"]
    assert smo.status == "ok" and smo.t_end == pytest.approx(8.0)
    e = smo.signals["e_tilde"][:, 0]
    assert np.abs(e).max() > 0 and np.sum(np.diff(np.sign(e)) != 0) > 100
    assert claims["6a"].holds and claims["6b"].holds and claims["6c"].holds
    th1, t = smo.signals["theta_hat"][:, 0], smo.t
    first = np.abs(th1[t <= 1.0] - th1[0]).max()
    after4 = abs(th1[-1] - th1[np.searchsorted(t, 4.0)])
    assert after4 > first  # the drift after 4 s is larger than the first second's change
    assert claims["6d"].holds
    # the discontinuous −K sgn(ŝ) in (28) makes the bounded loop escape
    ens = escape.meta["ensemble"]
    assert ens["escaped"] == 1.0 and ens["t_escape"]["max"] < smo.t_end, ens
    assert claims["6e"].holds and claims["6f"].holds
    # the observer tracks the measured position far inside its switching layer
    assert np.abs(e[t > 1.0]).max() < smo.meta["scenario"]["controller"]["smo"]["lambda1o"]


def test_claim_6_printed_readings(runs, claims) -> None:
    """Each printed reading escapes at 1 ms in every member of its ensemble: the printed v at
    once (before the first switch of the reference at 4 s), the printed W without v at that
    first switch (where the observer's switching authority is below the reference's
    acceleration, to 1 ms in every member), the printed W with v after it (its escape time
    moves by seconds with the last bits: 4.2 s in most members, 8.25 s in one on this CPU and
    4.2 s on another — so only "after the first switch, within the 20 s" is asserted)."""
    w, nov, v = runs["smo-printed-w"], runs["smo-printed-w-nov"], runs["smo-printed-v"]
    for res in (w, nov, v):
        ens = res.meta["ensemble"]
        assert ens["size"] == 8 and ens["escaped"] == 1.0, ens
    assert v.meta["ensemble"]["t_escape"]["max"] < 4.0
    te = nov.meta["ensemble"]["t_escape"]
    assert 4.0 < te["min"] and te["max"] < 5.0 and te["max"] - te["min"] < 0.01
    assert 4.0 < w.meta["ensemble"]["t_escape"]["min"] <= w.meta["duration"]
    auth = claims["6h"].numbers["authority"]
    assert min(auth["authority"]) < max(auth["max_qdd_d"])
    v_fine, nov_fine = runs["smo-printed-v-fine"], runs["smo-printed-w-nov-fine"]
    assert v_fine.status == "diverged" and v_fine.t_end < 4.0
    # without v the printed W escapes at the first switch at 0.1 ms too: not a rounding effect
    assert nov_fine.status == "diverged" and 4.0 < nov_fine.t_end < 5.0
    assert not (claims["6g"].holds or claims["6h"].holds or claims["6i"].holds)
    assert not any(claims[c].marginal for c in ("6g", "6h", "6i"))


def test_an_ensemble_verdict_needs_every_member():
    from types import SimpleNamespace

    from ofsmc.scenarios.ensemble import ensemble_summary, perturbed_start, verdict

    def res(status, t):
        return SimpleNamespace(status=status, t_end=t, meta={})

    mixed = SimpleNamespace(meta={"ensemble": ensemble_summary(
        [res("ok", 20.0), res("diverged", 4.2), res("diverged", 4.4)])}, status="ok")
    assert verdict(mixed) is None
    assert mixed.meta["ensemble"]["t_escape"] == {"min": 4.2, "median": pytest.approx(4.3),
                                                  "max": 4.4}
    assert verdict(SimpleNamespace(meta={"ensemble": ensemble_summary(
        [res("ok", 20.0)] * 3)}, status="ok")) is True
    q0 = np.zeros(2)
    starts = [perturbed_start(q0, k) for k in range(8)]
    assert np.array_equal(starts[0], q0)
    steps = [s - q0 for s in starts[1:]]
    assert all(np.count_nonzero(d) == 1 and abs(d).max() <= 4e-12 for d in steps)
    assert len({tuple(d) for d in steps}) == 7  # every member a different start


def test_claim_7_lyapunov(runs, claims) -> None:
    assert claims["7"].holds
    assert claims["7"].numbers["max_increase_saturated"] > claims["7"].numbers[
        "max_increase_unsaturated"]


def test_claim_8_eps_005_is_too_slow(runs, claims) -> None:
    free, limited, ok = runs["eps-0.05-nolimit"], runs["eps-0.05"], runs["fig4"]
    ens = free.meta["ensemble"]  # every member escapes; when, moves by a second
    assert ens["escaped"] == 1.0 and ens["t_escape"]["max"] < 8.0, ens
    assert limited.status == "ok"
    assert min(m(limited)["rms_error"]) > 5 * max(m(ok)["rms_error"])
    assert limited.meta["design"]["warnings"] and not ok.meta["design"]["warnings"]
    assert not claims["8"].holds


def test_paper_command_writes_figures_and_claims(tmp_path: Path, capsys) -> None:
    code = main(["paper", "--out", str(tmp_path), "--duration", "2", "--no-results"])
    assert code == 0
    cap = capsys.readouterr()
    # the escapes the claims measure are said once, not warned about one by one
    assert "runs escaped, as the claims that measure them expect" in cap.out
    assert "rejected the sample" not in cap.err and "left the bounds" not in cap.err
    for name in [f"fig{k}" for k in range(1, 12)] + ["eps"]:
        png = tmp_path / f"{name}.png"
        assert png.is_file() and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    data = json.loads((tmp_path / "claims.json").read_text())
    assert {c["id"] for c in data} >= {"1", "2", "3", "4", "5a", "5b", "6a", "6e", "6f", "6g",
                                        "6h", "6i", "7", "8"}
    assert all(set(c) == {"id", "claim", "measured", "holds", "marginal"} for c in data)
    assert (tmp_path / "claims.md").read_text().startswith("| id | claim |")


@pytest.mark.slow
def test_the_verdicts_are_the_same_with_kernels_for_a_generic_cpu(claims, tmp_path) -> None:
    """The kernels compiled for a generic x86-64 (no AVX, other rounding in the vectorized
    loops) give every claim the same verdict as the host's: what a claim states does not move
    with the CPU. (A fresh numba cache: the generic kernels compile once, ~1 min.)"""
    import os
    import subprocess
    import sys

    code = ("import json\n"
            "from ofsmc.scenarios.claims import evaluate_claims\n"
            "from ofsmc.scenarios.ensemble import MARGINAL\n"
            "from ofsmc.scenarios.reproduce import run_paper_scenarios\n"
            "runs = run_paper_scenarios(duration=8.0, full=MARGINAL)\n"
            "print(json.dumps({c.id: [c.holds, c.marginal] for c in evaluate_claims(runs)}))\n")
    env = dict(os.environ, NUMBA_CPU_NAME="generic", NUMBA_CPU_FEATURES="",
               NUMBA_CACHE_DIR=str(tmp_path / "numba"), OPENBLAS_NUM_THREADS="1")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env=env, timeout=1800)
    assert out.returncode == 0, out.stderr[-3000:]
    generic = json.loads(out.stdout.strip().splitlines()[-1])
    host = {cid: [c.holds, c.marginal] for cid, c in claims.items()}
    assert generic == host


def test_the_paper_on_two_workers_gives_the_same_arrays() -> None:
    """The scenarios side by side in forked workers: every run bit-identical to one process's,
    returned in the claims' order."""
    one = run_paper_scenarios(duration=0.3, ensembles=False)
    two = run_paper_scenarios(duration=0.3, ensembles=False, workers=2)
    assert list(two) == list(one)
    for name, res in one.items():
        assert two[name].status == res.status and two[name].t_end == res.t_end
        for key, arr in res.signals.items():
            assert np.array_equal(two[name].signals[key], arr, equal_nan=True), (name, key)
