"""The composite laws: the compiled prediction term against the NumPy/Pinocchio reference, the
filtered model's error at the truth, the Lyapunov function, physical consistency, and the
settings."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from conftest import get_robot, rk4_held

from ofsmc.control import AdaptationConfig, ControllerSpec, make_controller
from ofsmc.control.registry import ADAPTATION_LAWS
from ofsmc.errors import ConfigError
from ofsmc.reference import SumOfSines
from ofsmc.robot.momentum import PredictionFilter
from ofsmc.robot.pseudo_inertia import box_guess
from ofsmc.scenarios import build, default_scenario
from ofsmc.sim import simulate


def _reference(robot) -> SumOfSines:
    return SumOfSines(robot.nv, amplitude=0.3, offset=robot.posture(), frequency=0.4)


def _samples(robot, count: int, seed: int = 0):
    """A smooth joint motion (not a closed loop: the law's arithmetic is what is compared)."""
    rng = np.random.default_rng(seed)
    q0, w = robot.posture(), rng.uniform(1.0, 3.0, robot.nv)
    t = np.arange(count) * 1e-3
    q = q0 + 0.3 * np.sin(np.outer(t, w))
    v = 0.3 * w * np.cos(np.outer(t, w))
    return q, v


@pytest.mark.parametrize(("params", "law"), [("full", "composite"),
                                             ("full", "composite-log-det"),
                                             ("payload", "composite-log-det"),
                                             ("masses", "composite")])
def test_one_law_three_callers(params, law):
    """The compiled sample, the law's kernel from Python, and Pinocchio's regressors with the
    NumPy filter (:func:`ofsmc.robot.momentum.filter_sample`): the same θ̂ — the prediction
    term included (it moves θ̂ by more than the agreement asked)."""
    robot = get_robot("ur5", params)
    ref = _reference(robot)
    q, v = _samples(robot, 120)
    theta0 = box_guess(robot) if params == "full" else robot.theta * 0.7
    out = {}
    for the_law in (law, law.replace("composite-", "").replace("composite", "gradient")):
        extra = {"prediction_weight": 20.0} if the_law.startswith("composite") else {}
        spec = ControllerSpec(name="asmc", theta_hat=tuple(theta0),
                              adaptation=AdaptationConfig(law=the_law, gamma=5.0, **extra))
        for mode in ("compiled", "kernels", "pinocchio"):
            ctl = make_controller(spec, robot, ref, 1e-3)
            ctl.step_mode = mode
            ctl.reset(q[0], v[0])
            for k in range(q.shape[0]):
                ctl.step(k * 1e-3, q[k], v[k])
            out[the_law, mode] = ctl.theta_hat
    base = law.replace("composite-", "").replace("composite", "gradient")
    scale = np.abs(out[law, "compiled"] - out[base, "compiled"]).max()
    assert scale > 1e-6  # the prediction term does move θ̂
    np.testing.assert_allclose(out[law, "kernels"], out[law, "compiled"], rtol=1e-12,
                               atol=1e-12 * scale)
    np.testing.assert_allclose(out[law, "pinocchio"], out[law, "compiled"], rtol=1e-8,
                               atol=1e-8 * scale)


def test_the_compiled_prediction_error_vanishes_at_the_truth():
    """A held-torque closed loop on the true model (payload θ: the known arm's column is in
    the prediction) and θ̂ = θ with a negligible Γ: ε = τ_f − W_f θ is the filter's
    discretization only — below 1e-5 of the filtered torque (measured 5e-8 on this arm: second
    order in dt); at θ̂ = 0.8 θ it is not."""
    robot = get_robot("ur5", "payload")
    ref = _reference(robot)
    for factor, bound in ((1.0, 1e-5), (0.8, None)):
        spec = ControllerSpec(name="asmc", theta_hat=tuple(factor * robot.theta),
                              adaptation=AdaptationConfig(law="composite", gamma=1e-12))
        ctl = make_controller(spec, robot, ref, 1e-3)
        sample = ctl._compiled()
        q, v = ref(0.0)[0], np.zeros(robot.nv)
        ctl.reset(q, v)
        worst, size = 0.0, 0.0
        for k in range(600):
            tau = np.array(ctl.step(k * 1e-3, q, v))
            eps = sample.work_view("p_eps")
            tau_f = sample.state_view("p_tau")
            if k > 100:
                worst, size = max(worst, np.abs(eps).max()), max(size, np.abs(tau_f).max())
            q, v = rk4_held(robot, q, v, tau, 1e-3)
        if bound is None:
            assert worst > 1e-3 * size  # the payload's 20 % error: 100× the truth's bound
        else:
            assert worst < bound * size, (worst, size)


def test_the_compiled_filter_is_the_reference_filter():
    """The compiled sample's ε at one θ̂ equals :class:`PredictionFilter`'s on the same
    samples and applied torques."""
    robot = get_robot("panda", "full")
    ref = _reference(robot)
    spec = ControllerSpec(name="asmc", theta_hat=tuple(box_guess(robot)),
                          adaptation=AdaptationConfig(law="composite", gamma=1e-12))
    ctl = make_controller(spec, robot, ref, 1e-3)
    sample = ctl._compiled()
    filt = PredictionFilter(robot, bandwidth=ctl.adaptation.prediction.bandwidth, dt=1e-3)
    q, v = _samples(robot, 50, seed=3)
    ctl.reset(q[0], v[0])
    for k in range(q.shape[0]):
        tau = np.array(ctl.step(k * 1e-3, q[k], v[k]))
        w_f, tau_f = filt.update(q[k], v[k], tau)
        mine = sample.work_view("p_eps")
        np.testing.assert_allclose(mine, filt.prediction_error(ctl.theta_hat, w_f, tau_f),
                                   rtol=1e-9, atol=1e-9 * (1 + np.abs(tau_f).max()))


def _run(robot_name, law, duration, **kw):
    scn = default_scenario(robot_name, "asmc", params="full")
    spec = scn.controller
    spec = dataclasses.replace(spec, adaptation=dataclasses.replace(spec.adaptation, law=law))
    scn = dataclasses.replace(scn, controller=spec,
                              sim=dataclasses.replace(scn.sim, duration=duration), **kw)
    plant, ctl, sim = build(scn)
    return ctl, simulate(plant, ctl, sim)


@pytest.mark.parametrize("law", ["composite", "composite-log-det"])
def test_v_is_non_increasing_and_the_base_converges_faster(law):
    """State-feedback ASMC, no noise, θ̂(0) = the box guess: the rule of claim 7 (no increase
    above 1e-4·V(0) over unsaturated samples) holds for V = ½SᵀMS + the law's parameter term
    (the prediction term adds −θ̃ᵀW_fᵀRW_fθ̃), and the base parameters converge faster than
    with the tracking term alone."""
    runs = {}
    for the_law in (law, law.replace("composite-", "").replace("composite", "gradient")):
        ctl, res = _run("panda", the_law, 3.0, theta_hat_guess="box")
        assert res.status == "ok"
        runs[the_law] = res
    res = runs[law]
    V = res.signals["V"]
    sat = np.any(np.abs(res.signals["tau_cmd"]) >= np.asarray(ctl.limit.tau_max), axis=1)
    free = ~(sat[:-1] | sat[1:])
    assert np.diff(V)[free].max() <= 1e-4 * V[0]
    other = next(r for k, r in runs.items() if k != law).metrics()
    m = res.metrics()
    # measured 0.103 vs 0.130 (composite), 0.030 vs 0.064 (composite log-det) in these 3 s
    assert m["base_error_end"] < 0.9 * other["base_error_end"] < 0.9 * m["base_error_start"]
    if law == "composite-log-det":
        assert m["nonphysical_samples"] == 0


def test_the_settings_are_checked_by_name():
    for bad in ({"prediction_weight": 0.0}, {"prediction_bandwidth": -1.0},
                {"prediction_weight": float("nan")}):
        with pytest.raises(ConfigError, match=next(iter(bad))):
            AdaptationConfig(law="composite", **bad)
    with pytest.raises(ConfigError, match="k_feedback"):
        AdaptationConfig(law="composite").build(3)
    with pytest.raises(ConfigError, match="'composite-log-det' needs params full"):
        make_controller(ControllerSpec(name="asmc", adaptation=AdaptationConfig(
            law="composite-log-det")), get_robot("ur5", "base"), _reference(get_robot("ur5")),
            1e-3)
    assert set(ADAPTATION_LAWS) >= {"composite", "composite-log-det"}


def test_a_weight_beyond_the_explicit_steps_bound_does_not_make_the_gradient_law_diverge():
    """ρ = 300 on Panda: Δt λ_max(Γ W_fᵀRW_f) > 2, where an explicit step alternates and the
    base error ends above its start (measured 1.32 with the plain step); the normalized
    step keeps it below the start, without a sample-to-sample alternation of θ̂."""
    spec = default_scenario("panda", "asmc", params="full").controller
    a = dataclasses.replace(spec.adaptation, law="composite", prediction_weight=300.0)
    scn = default_scenario("panda", "asmc", params="full")
    scn = dataclasses.replace(scn, controller=dataclasses.replace(scn.controller, adaptation=a),
                              theta_hat_guess="box",
                              sim=dataclasses.replace(scn.sim, duration=1.0))
    plant, ctl, sim = build(scn)
    big = simulate(plant, ctl, sim)
    m = big.metrics()
    assert big.status == "ok" and m["base_error_end"] < m["base_error_start"]
    steps = np.diff(big.signals["theta_hat"], axis=0)
    flips = np.mean(np.sum(steps[1:] * steps[:-1], axis=1) < 0)
    assert flips < 0.2, flips  # not a sample-to-sample alternation


def test_the_api_refuses_what_a_law_does_not_read():
    for law, field in (("gradient", "prediction_weight"), ("log-det", "prediction_bandwidth"),
                       ("composite", "log_det_gain")):
        with pytest.raises(ConfigError, match=f"{field} cannot apply: the {law} law"):
            AdaptationConfig(law=law, **{field: 5.0}).build(3, None, np.ones(2))
    AdaptationConfig(law="composite", prediction_weight=(1.0, 2.0)).build(3, None, np.ones(2))
    robot = get_robot("ur5", "full")
    with pytest.raises(ConfigError, match="prediction_weight cannot apply: the gradient law"):
        make_controller(ControllerSpec(name="asmc", adaptation=AdaptationConfig(
            prediction_weight=2.0)), robot, _reference(robot), 1e-3)
    for name, why in (("smc", "does not adapt"), ("smo-asmc", "adapts by its own law")):
        with pytest.raises(ConfigError, match=f"'composite-log-det' cannot apply: {name} {why}"):
            make_controller(ControllerSpec(name=name, adaptation=AdaptationConfig(
                law="composite-log-det")), robot, _reference(robot), 1e-3)


def test_the_weight_is_relative_to_the_feedback_gain():
    """R = ρ 𝒦⁻¹ per joint: doubling 𝒦 halves R."""
    from ofsmc.control import SMCGains

    robot = get_robot("two_link_planar", "masses")
    ref = _reference(robot)
    ws = []
    for k in (100.0, 200.0):
        spec = ControllerSpec(name="asmc", gains=SMCGains(k_feedback=k),
                              adaptation=AdaptationConfig(law="composite",
                                                          prediction_weight=2.0))
        ws.append(make_controller(spec, robot, ref, 1e-3).adaptation.prediction.weight)
    np.testing.assert_allclose(ws[0], 2.0 / 100.0)
    np.testing.assert_allclose(ws[1], ws[0] / 2)
