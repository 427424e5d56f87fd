"""Convergence of an adaptive run's estimate, over time: the base-parameter error and the
prediction error (what can converge), checked against their definitions."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import ofsmc
from ofsmc.scenarios import build, default_scenario
from ofsmc.sim import simulate
from ofsmc.sim.consistency import PREDICTION_STRETCH, consistency_signals


def _run(theta_hat, duration=0.02):
    scn = default_scenario("ur5", "asmc", params="full")
    scn = dataclasses.replace(scn, sim=dataclasses.replace(scn.sim, duration=duration),
                              controller=dataclasses.replace(scn.controller,
                                                             theta_hat=tuple(theta_hat)))
    plant, ctl, sim = build(scn)
    return plant, ctl, simulate(plant, ctl, sim)


def test_from_the_truth_both_errors_start_at_zero_and_unseen_directions_do_not_count():
    robot = ofsmc.load_robot("ur5", params="full")
    _, _, res = _run(robot.theta)
    m = res.metrics()
    assert m["base_error_start"] == pytest.approx(0.0, abs=1e-12)
    assert m["prediction_error_start"] == pytest.approx(0.0, abs=1e-12)
    # a direction no torque depends on (the null space of the regrouping): the full estimate
    # is wrong, the base parameters and every torque are not
    R = robot.with_parameterization("base").parameterization.regroup
    null = np.linalg.svd(R)[2][-1]
    _, _, off = _run(robot.theta + 0.05 * np.abs(robot.theta).max() * null)
    m = off.metrics()
    # (the Gram form's square root meets rounding at √ε: 1e-8, not 1e-16)
    assert m["base_error_start"] < 1e-10 and m["prediction_error_start"] < 1e-8
    assert m["param_distance_start"] > 1e-6


def test_the_errors_follow_their_definitions():
    """base_error = ‖R π̃‖/‖Rπ‖; prediction_error = the RMS of Φπ̃ over the stretch over that
    of Φπ — by direct sums, for a wrong estimate."""
    robot = ofsmc.load_robot("ur5", params="full")
    wrong = robot.theta * np.linspace(0.6, 1.4, robot.theta.size)
    plant, ctl, res = _run(wrong)
    sig = consistency_signals(plant, ctl, res.signals["theta_hat"][:1])
    R = plant.with_parameterization("base").parameterization.regroup
    d = wrong - plant.pi
    assert sig["base_error"][0] == pytest.approx(np.linalg.norm(R @ d)
                                                 / np.linalg.norm(R @ plant.pi), rel=1e-10)
    span, count = PREDICTION_STRETCH
    qd, vd, ad = ctl.reference.sample(np.linspace(0, span, count))
    tau_err = [plant.full_regressor(qd[k], vd[k], vd[k], ad[k]) @ d for k in range(count)]
    tau = [plant.full_regressor(qd[k], vd[k], vd[k], ad[k]) @ plant.pi for k in range(count)]
    expected = np.sqrt(np.sum(np.square(tau_err)) / np.sum(np.square(tau)))
    assert sig["prediction_error"][0] == pytest.approx(expected, rel=1e-9)


def test_the_run_plot_gets_a_convergence_row(tmp_path, monkeypatch):
    """The figure of an adaptive run ends with one axis across it: the base error and the
    prediction error over time."""
    import matplotlib

    matplotlib.use("Agg")
    from ofsmc.viz import plots

    robot = ofsmc.load_robot("ur5", params="full")
    _, _, res = _run(robot.theta * 0.8, duration=0.05)
    made = []
    real = plots.save_figure

    def keep(fig, path, dpi=110):
        made.append([ax.get_ylabel() for ax in fig.axes])
        return real(fig, path, dpi)

    monkeypatch.setattr(plots, "save_figure", keep)
    plots.plot_run(res, tmp_path / "r.png")
    labels = made[0]
    assert labels[-1] == "relative error" and "λ_min(Ĵ) [kg·m²]" in labels
    assert (tmp_path / "r.png").stat().st_size > 10_000


def test_both_geometries_distances_follow_their_definitions():
    """param_error = ‖π̂ − π‖/‖π‖ and log_det_distance = Σ_b d_ψ(J_b‖Ĵ_b) (0 at the truth,
    inf once a body is not physical), reported at the start and the end of every run."""
    from ofsmc.robot.pseudo_inertia import log_det_divergence, pseudo_inertia, scaled_bodies

    robot = ofsmc.load_robot("ur5", params="full")
    nb = robot.pi.size // 10
    wrong = scaled_bodies(robot.pi, np.linspace(0.6, 1.4, nb), np.linspace(1.3, 0.7, nb))
    plant, ctl, res = _run(wrong)
    sig = consistency_signals(plant, ctl, res.signals["theta_hat"][:1])
    d = wrong - plant.pi
    assert sig["param_error"][0] == pytest.approx(np.linalg.norm(d) / np.linalg.norm(plant.pi),
                                                  rel=1e-12)
    J, Jh = np.empty((4, 4)), np.empty((4, 4))
    total = 0.0
    for b in range(plant.pi.size // 10):
        pseudo_inertia(np.ascontiguousarray(plant.pi[10 * b:10 * b + 10]), J)
        pseudo_inertia(np.ascontiguousarray(wrong[10 * b:10 * b + 10]), Jh)
        total += log_det_divergence(J, Jh)
    assert np.isfinite(total)
    assert sig["log_det_distance"][0] == pytest.approx(total, rel=1e-12)
    m = res.metrics()
    assert m["param_error_start"] == pytest.approx(sig["param_error"][0], rel=1e-12)
    assert "log_det_distance_end" in m
    _, _, truth = _run(robot.theta)
    mt = truth.metrics()
    assert mt["param_error_start"] == 0.0 and mt["log_det_distance_start"] == pytest.approx(
        0.0, abs=1e-9)
    flipped = robot.theta.copy()
    flipped[0] = -flipped[0]  # a negative mass: not physical
    sig = consistency_signals(plant, ctl, flipped[None, :])
    assert sig["log_det_distance"][0] == np.inf
