"""The sliding-mode observer (27) and its controller (28) against the paper's two-link closed
form, and the pinned reading's signs (SPEC §2)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from conftest import get_robot

from ofsmc.control import ControllerSpec, make_controller
from ofsmc.control.smo_asmc import SMOAdaptiveController
from ofsmc.errors import ConfigError
from ofsmc.observers import SlidingModeObserverConfig
from ofsmc.observers.sliding_mode import smo_psi
from ofsmc.reference import FilteredSquareWave, Sinusoid
from ofsmc.scenarios import PAPER_SCENARIOS

LAM = np.array([0.5, 0.5])
KFB = np.array([25.0, 30.0])


def _controller(theta=(1.0, 2.0), **kw) -> SMOAdaptiveController:
    robot = get_robot("two_link_planar", "masses")  # θ = (m1 l², m2 l²), l = 1 m
    return SMOAdaptiveController(robot, Sinusoid(2, amplitude=0.5, frequency=0.3), 1e-3,
                                 k_feedback=KFB, lam=LAM, eta=3.0, theta_hat=theta, **kw)


def printed_W(q2: float, vr: np.ndarray, th: np.ndarray) -> np.ndarray:
    """The paper's printed 2×2 entries of W (section 4)."""
    c, s = np.cos(q2), np.sin(q2)
    t1, t2 = th
    l1, l2 = LAM
    return np.array([
        [-2 * c * t2 * l1 - 2 * t2 * l1 - t1 * l1 - KFB[0],
         -c * t2 * l2 - t2 * l2 - 2 * s * vr[0] * t2 - s * vr[1] * t2],
        [-c * t2 * l1 - t2 * l1 - t2 * s * vr[0], -t2 * l2 - KFB[1]],
    ])


def printed_coriolis_part(q2: float, vr: np.ndarray, th: np.ndarray) -> np.ndarray:
    s = np.sin(q2)
    return np.array([[0.0, -2 * s * vr[0] * th[1] - s * vr[1] * th[1]],
                     [-th[1] * s * vr[0], 0.0]])


def christoffel(q2: float, v: np.ndarray, th: np.ndarray) -> np.ndarray:
    """C(q, v) of eq. (25) in Christoffel form (SPEC §1)."""
    return th[1] * np.sin(q2) * np.array([[-v[1], -(v[0] + v[1])], [v[0], 0.0]])


@pytest.mark.parametrize("seed", range(5))
def test_W_n_link_form_against_the_printed_entries(seed) -> None:
    rng = np.random.default_rng(seed)
    ctl = _controller(theta=tuple(rng.uniform(0.5, 3.0, 2)))
    q = rng.uniform(-2, 2, 2)
    vr = rng.standard_normal(2)
    th = ctl.theta_hat
    W = ctl.W(q, vr)
    printed = printed_W(q[1], vr, th)
    # the inertia and gain parts are the printed ones exactly
    np.testing.assert_allclose(W + christoffel(q[1], vr, th),
                               printed - printed_coriolis_part(q[1], vr, th), atol=1e-12)
    # the Coriolis parts agree on the second row; the first row's printed Coriolis differs from
    # the Christoffel −Ĉ(q, q̇r) by θ̂2 sin q2 (q̇r2, 3 q̇r1 + 2 q̇r2) (SPEC §2: negligible effect)
    np.testing.assert_allclose(W[1], printed[1], atol=1e-12)
    diff = W[0] - printed[0]
    s = np.sin(q[1]) * th[1]
    np.testing.assert_allclose(diff, [s * vr[1], s * (3 * vr[0] + 2 * vr[1])], atol=1e-12)


def test_psi_closed_form() -> None:
    cfg = SlidingModeObserverConfig(alpha1=2.0, alpha2=2.0, alpha3=1.0, lambda1o=0.1)
    q2, tau = np.array([3.0, 4.0]), np.array([6.0, 8.0])  # |q̂2| = 5, |τ| = 10
    assert smo_psi(cfg, q2, tau) == pytest.approx(2 * 25 + 2 * 2 * 5 * 0.1 + 0.01 + 2 + 10)


def _one_step(smo_cfg: SlidingModeObserverConfig, **kw):
    ctl = _controller(observer=smo_cfg, **kw)
    ctl.reset(np.array([0.2, -0.1]), v0=np.array([0.3, 0.1]))
    obs = ctl.smo
    obs.q1 = np.array([0.21, -0.12])  # ẽ = q̂1 − q = (+0.01, −0.02): sgn (+1, −1)
    q = np.array([0.2, -0.1])
    theta0 = ctl.theta_hat.copy()
    q1, q2 = obs.q1.copy(), obs.q2.copy()
    tau = ctl.step(0.0, q)
    return ctl, q, q1, q2, theta0, tau


@pytest.mark.parametrize(("compensation", "model_sign", "v_sign"),
                         [("oppose", 1.0, -1.0), ("printed", 1.0, 1.0), ("off", -1.0, 0.0),
                          ("oppose", -1.0, -1.0)])
def test_observer_update_signs(compensation, model_sign, v_sign) -> None:
    cfg = SlidingModeObserverConfig(compensation=compensation, model_sign=model_sign)
    ctl, q, q1, q2, theta0, tau = _one_step(cfg)
    qd, qd_d, _ = ctl.reference(0.0)
    sgn = np.sign(q1 - q)
    np.testing.assert_array_equal(sgn, [1.0, -1.0])
    s_hat = (q2 - qd_d) + LAM * (q - qd)
    vr = qd_d - LAM * (q - qd)
    theta1, ctl.theta_hat = ctl.theta_hat, theta0  # W is built before the adaptation step
    W = ctl.W(q, vr)
    ctl.theta_hat = theta1
    psi = smo_psi(cfg, q2, tau)
    dq1 = q2 - cfg.gamma1o * (q1 - q) - cfg.lambda1o * sgn
    dq2 = -cfg.lambda2o * sgn + model_sign * W @ (s_hat - cfg.lambda1o * sgn) \
        + v_sign * psi * sgn
    np.testing.assert_allclose(ctl.smo.q1, q1 + 1e-3 * dq1, rtol=1e-12)
    np.testing.assert_allclose(ctl.smo.q2, q2 + 1e-3 * dq2, rtol=1e-12, atol=1e-12)
    # v is logged with the sign it has (or would have, when off)
    logged = -psi * sgn if compensation != "printed" else psi * sgn
    np.testing.assert_allclose(ctl.signals["v_comp"], logged, rtol=1e-12)


@pytest.mark.parametrize("reconstruct", [True, False])
def test_adaptation_uses_the_papers_reconstruction(reconstruct) -> None:
    ctl, q, q1, q2, theta0, _ = _one_step(SlidingModeObserverConfig(), reconstruct=reconstruct)
    qd, qd_d, qdd_d = ctl.reference(0.0)
    sgn = np.sign(q1 - q)
    s_hat = (q2 - qd_d) + LAM * (q - qd)
    vr = qd_d - LAM * (q - qd)
    ar = qdd_d - LAM * (q2 - qd_d)
    robot = ctl.robot
    if reconstruct:
        Y = robot.regressor(q, q2, vr, ar + 0.1 * LAM * sgn)
        s = s_hat - 0.1 * sgn
    else:
        Y, s = robot.regressor(q, q2, vr, ar), s_hat
    np.testing.assert_allclose(ctl.theta_hat, theta0 - 1e-3 * 3.0 * (Y.T @ s), rtol=1e-12)
    np.testing.assert_allclose(ctl.signals["S"], s_hat, rtol=1e-12)


def test_controller_torque_and_the_escape_term() -> None:
    for K in (0.0, 15.0):
        ctl, q, _, q2, theta0, _ = _one_step(SlidingModeObserverConfig(), switching_gain=K)
        qd, qd_d, qdd_d = ctl.reference(0.0)
        s_hat = (q2 - qd_d) + LAM * (q - qd)
        vr = qd_d - LAM * (q - qd)
        ar = qdd_d - LAM * (q2 - qd_d)
        expected = ctl.robot.regressor(q, q2, vr, ar) @ theta0 - KFB * s_hat \
            - K * np.sign(s_hat)
        np.testing.assert_allclose(ctl.signals["tau_cmd"], expected, rtol=1e-12)


def test_config_errors() -> None:
    with pytest.raises(ConfigError, match="compensation='always' must be one of oppose"):
        SlidingModeObserverConfig(compensation="always")
    with pytest.raises(ConfigError, match=r"model_sign=2.0 must be \+1"):
        SlidingModeObserverConfig(model_sign=2.0)
    with pytest.raises(ConfigError, match="switching_gain=-1 must be ≥ 0"):
        _controller(switching_gain=-1)


def test_scenarios_carry_the_pinned_and_printed_readings() -> None:
    fig7 = PAPER_SCENARIOS["fig7"]
    smo = fig7.controller.smo
    assert (smo.compensation, smo.model_sign) == ("oppose", 1.0)
    assert fig7.controller.smo_reconstruct and fig7.controller.smo_switch == 0
    assert (fig7.sim.duration, fig7.controller.tau_max, fig7.sim.noise.is_noisy) == (20, 300, False)
    assert fig7.theta_true == (1, 2) and fig7.controller.theta_hat == (1, 2)
    assert PAPER_SCENARIOS["smo-escape"].controller.smo_switch == 15
    assert PAPER_SCENARIOS["smo-printed-w"].controller.smo.model_sign == -1
    assert PAPER_SCENARIOS["smo-printed-w-nov"].controller.smo.compensation == "off"
    assert PAPER_SCENARIOS["smo-printed-v"].controller.smo.compensation == "printed"
    for name in ("smo-printed-w", "smo-printed-w-nov", "smo-printed-v"):
        fine = PAPER_SCENARIOS[f"{name}-fine"]
        assert fine.sim.dt == 1e-4
        assert dataclasses.replace(fine.controller) == PAPER_SCENARIOS[name].controller


def test_factory_passes_the_smo_options() -> None:
    robot = get_robot("two_link_planar", "masses")
    spec = ControllerSpec(name="smo-asmc", smo_switch=15.0, smo_reconstruct=False)
    ctl = make_controller(spec, robot, FilteredSquareWave(2), 1e-3)
    assert ctl.switching_gain == 15.0 and not ctl.reconstruct


@pytest.mark.parametrize("name", ["two_link_planar", "three_link_planar_vertical", "ur5"])
def test_w_on_the_compiled_tree_is_the_regressors(name) -> None:
    """W = −(M̂Λ + Ĉ(q, q̇_r) + 𝒦) from the compiled tree equals the regressor's, for a
    θ̂ that is not physical (a negative mass) too."""
    robot = get_robot(name, "masses")
    ctl = SMOAdaptiveController(robot, FilteredSquareWave(robot.nv), 1e-3,
                                k_feedback=np.linspace(5, 9, robot.nv), lam=0.5)
    rng = np.random.default_rng(3)
    assert ctl._compiled_tree() is not None
    for scale in (1.0, -0.7):
        ctl.theta_hat = scale * robot.theta * rng.uniform(0.5, 1.5, robot.theta.size)
        for _ in range(3):
            q, vr = robot.random_configuration(rng), rng.standard_normal(robot.nv)
            W, ref = ctl.W(q, vr), ctl.W_regressor(q, vr)
            np.testing.assert_allclose(W, ref, rtol=1e-12, atol=1e-12 * np.abs(ref).max())


def test_the_compiled_law_is_the_regressors_sample_by_sample() -> None:
    """SMO-ASMC's torque, observer and adaptation on the compiled tree (Slotine–Li pass,
    Yᵀs pass) against the regressor form, fed the same measurements of a recorded run."""
    from ofsmc.scenarios import build, override, run_scenario

    scn = override(PAPER_SCENARIOS["fig7"], "sim.duration", "0.4")
    rec = run_scenario(scn, design=False)
    _, fast, _ = build(scn)
    _, slow, _ = build(scn)
    slow._fast_tree = lambda: None  # the regressor form
    assert fast._fast_tree() is not None
    q0 = rec.signals["q_meas"][0]
    for ctl in (fast, slow):
        ctl.reset(q0)
    for k, (t, q) in enumerate(zip(rec.t, rec.signals["q_meas"], strict=True)):
        a, b = fast.step(t, q), slow.step(t, q)
        np.testing.assert_allclose(a, b, rtol=1e-10, atol=1e-10, err_msg=f"sample {k}")
        np.testing.assert_allclose(fast.theta_hat, slow.theta_hat, rtol=1e-12, atol=1e-13)
