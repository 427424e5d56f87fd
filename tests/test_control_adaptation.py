"""Physically consistent adaptation: the pseudo-inertia map, the log-det law's step (in the cone
for any step), its Lyapunov function, the consistency signals, and the exciting reference."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys

import numpy as np
import pytest
from conftest import get_robot
from hypothesis import given, settings
from hypothesis import strategies as st

from ofsmc.control import adaptation
from ofsmc.control.adaptation import NO_BLOCKS, pseudo_inertia_matrix
from ofsmc.errors import ConfigError
from ofsmc.reference import SumOfSines
from ofsmc.robot.pseudo_inertia import (
    box_guess,
    gradient_matrix,
    log_det_divergence,
    pi_from_pseudo,
    pseudo_inertia,
)
from ofsmc.scenarios import build, default_scenario
from ofsmc.sim import simulate


def random_body(rng) -> np.ndarray:
    """π of a random physical body: J = A Aᵀ + εI (any positive definite J is one)."""
    A = rng.standard_normal((4, 4)) * rng.uniform(0.01, 2.0)
    J = A @ A.T + 1e-6 * np.eye(4)
    p = np.empty(10)
    pi_from_pseudo(J, p)
    return p


def J_of(p) -> np.ndarray:
    J = np.empty((4, 4))
    pseudo_inertia(np.ascontiguousarray(p), J)
    return J


def test_the_pseudo_inertia_map_its_inverse_and_its_adjoint() -> None:
    rng = np.random.default_rng(0)
    Jmat = pseudo_inertia_matrix()
    for _ in range(20):
        p = rng.standard_normal(10)
        back = np.empty(10)
        pi_from_pseudo(J_of(p), back)
        np.testing.assert_allclose(back, p, atol=1e-14)
        g = rng.standard_normal(10)
        G = np.empty((4, 4))
        gradient_matrix(g, G)
        # ⟨G, J(δπ)⟩ = gᵀ δπ for every δπ: the adjoint of J applied to G gives g back
        np.testing.assert_allclose(Jmat.T @ G.ravel(), g, atol=1e-14)
    # a point mass m at c: J = m [c; 1][c; 1]ᵀ (rank one, the boundary of the cone)
    m, c = 2.0, np.array([0.1, -0.2, 0.3])
    io = m * (c @ c * np.eye(3) - np.outer(c, c))
    p = np.array([m, *(m * c), io[0, 0], io[0, 1], io[1, 1], io[0, 2], io[1, 2], io[2, 2]])
    np.testing.assert_allclose(J_of(p), m * np.outer([*c, 1.0], [*c, 1.0]), atol=1e-15)


@settings(max_examples=200, deadline=None)
@given(seed=st.integers(0, 2**31), log_step=st.floats(-8.0, 2.0))
def test_one_log_det_step_from_a_physical_estimate_is_physical(seed, log_step) -> None:
    """Random bodies, random regressor gradients g = YᵀS of any size, steps γΔt from 1e-8 to
    100 (far beyond any stable gain): J⁺ stays positive definite, and mass scales and joint
    terms stay positive."""
    rng = np.random.default_rng(seed)
    nb = rng.integers(1, 4)
    theta = np.concatenate([random_body(rng) for _ in range(nb)] + [rng.uniform(1e-3, 5, 2)])
    g = rng.standard_normal(theta.size) * 10.0 ** rng.uniform(-3, 4)
    blocks = np.array([(10 * b, 10) for b in range(nb)] + [(10 * nb, 1), (10 * nb + 1, 1)])
    gamma_b = 10.0 ** rng.uniform(-2, 2, len(blocks))
    out = np.empty_like(theta)
    adaptation.mirror_update(theta, g, blocks, gamma_b, 10.0 ** log_step, out)
    for b in range(nb):
        J = J_of(out[10 * b:10 * b + 10])
        assert np.isfinite(J).all()
        assert np.linalg.eigvalsh(J)[0] > 0
    assert np.all(out[10 * nb:] > 0)


def test_the_step_is_the_natural_gradient_to_first_order() -> None:
    """``Ĵ⁺ = Ĵ − γΔt Ĵ G Ĵ + O(Δt²)``: the discrete law is the continuous mirror descent."""
    rng = np.random.default_rng(4)
    p = random_body(rng)
    g = rng.standard_normal(10)
    G = np.empty((4, 4))
    gradient_matrix(g, G)
    J = J_of(p)
    for h in (1e-4, 1e-5):
        c = h / np.linalg.norm(J @ G @ J)  # stay inside the trust region
        out = np.empty(10)
        adaptation.mirror_update(p, g, np.array([[0, 10]]), np.array([1.0]), c, out)
        err = np.linalg.norm(J_of(out) - (J - c * J @ G @ J))
        assert err <= 10 * (c * np.linalg.norm(J @ G @ J)) ** 2 * np.linalg.norm(J)


def test_the_divergence_is_a_distance_like_function() -> None:
    rng = np.random.default_rng(5)
    J, Jh = J_of(random_body(rng)), J_of(random_body(rng))
    assert log_det_divergence(J, J) == pytest.approx(0.0, abs=1e-12)
    assert log_det_divergence(J, Jh) > 0
    assert log_det_divergence(J, -Jh) == np.inf


def _log_det_scenario(robot, controller, duration, **kw):
    scn = default_scenario(robot, controller, params="full")
    spec = scn.controller
    spec = dataclasses.replace(spec, adaptation=dataclasses.replace(spec.adaptation,
                                                                   law="log-det"))
    return dataclasses.replace(scn, controller=spec,
                               sim=dataclasses.replace(scn.sim, duration=duration), **kw)


def test_v_is_non_increasing_for_the_state_feedback_log_det_law() -> None:
    """V = ½SᵀMS + Σ d_ψ(J‖Ĵ)/γ (ASMC, measured velocity, no noise, θ̂(0) = θ/2): the rule of
    claim 7 — no increase above 1e-4·V(0) over unsaturated samples."""
    plant, ctl, sim = build(_log_det_scenario("panda", "asmc", 5.0, theta_hat_factor=0.5))
    res = simulate(plant, ctl, sim)
    assert res.status == "ok"
    V = res.signals["V"]
    sat = np.any(np.abs(res.signals["tau_cmd"]) >= np.asarray(ctl.limit.tau_max), axis=1)
    free = ~(sat[:-1] | sat[1:])
    assert np.diff(V)[free].max() <= 1e-4 * V[0]
    assert V[-1] < 0.9 * V[0]


def test_the_compiled_step_runs_the_same_law() -> None:
    """One law, three callers: the compiled step, the kernels from Python, Pinocchio's regressor
    with the NumPy-side adaptation — the same θ̂ (the first two bit for bit)."""
    from test_control_sample import _reference, _run, _samples

    robot = get_robot("ur5", "full")
    ref = _reference("sinusoid", robot)
    samples = _samples(robot, ref, 200)
    scn = _log_det_scenario("ur5", "asmc", 1.0)
    spec = scn.controller
    out = {}
    for mode in ("compiled", "kernels", "pinocchio"):
        from ofsmc.control import make_controller

        ctl = make_controller(dataclasses.replace(spec, theta_hat=tuple(box_guess(robot))),
                              robot, ref, 1e-3)
        ctl.step_mode = mode
        ctl.reset(robot.posture())
        for k, (q, v) in enumerate(samples):
            ctl.step(k * 1e-3, q, v)
        out[mode] = ctl.theta_hat
    np.testing.assert_array_equal(out["compiled"], out["kernels"])
    np.testing.assert_allclose(out["compiled"], out["pinocchio"], rtol=1e-9, atol=1e-12)
    assert not np.array_equal(out["compiled"], box_guess(robot))
    del _run


def test_log_det_refuses_what_it_cannot_keep_physical() -> None:
    with pytest.raises(ConfigError, match="needs params full, payload or masses"):
        build(dataclasses.replace(_log_det_scenario("ur5", "asmc", 1.0), params="base"))
    robot = get_robot("ur5", "full")
    bad = robot.theta.copy()
    bad[0] = -1.0  # a negative mass
    scn = _log_det_scenario("ur5", "asmc", 1.0)
    with pytest.raises(ConfigError, match="smallest eigenvalue"):
        build(dataclasses.replace(scn, controller=dataclasses.replace(
            scn.controller, theta_hat=tuple(bad))))
    with pytest.raises(ConfigError, match="adaptation law 'newton' is unknown"):
        dataclasses.replace(scn.controller.adaptation, law="newton")
    assert NO_BLOCKS.shape == (0, 2)


@pytest.mark.parametrize("robot", ["panda", "ur5"])
def test_the_readme_runs(robot) -> None:
    """20 s exciting runs, θ̂(0) = the box guess and θ/2: the log-det law has no non-physical
    sample, the gradient law's count is measured (> 0 here: it is what the README reports);
    from θ/2 the log-det law tracks within 10 % of the gradient law; the parameter error falls
    under the exciting reference."""
    for guess in ({"theta_hat_guess": "box"}, {"theta_hat_factor": 0.5}):
        runs = {}
        for law in ("gradient", "log-det"):
            scn = _log_det_scenario(robot, "aofbsmc", 20.0, **guess)
            scn = dataclasses.replace(scn, reference=dataclasses.replace(scn.reference,
                                                                        kind="exciting"))
            if law == "gradient":
                scn = dataclasses.replace(scn, controller=dataclasses.replace(
                    scn.controller, adaptation=dataclasses.replace(scn.controller.adaptation,
                                                                   law="gradient")))
            plant, ctl, sim = build(scn)
            res = simulate(plant, ctl, sim)
            assert res.status == "ok"
            runs[law] = res
        m_log, m_grad = runs["log-det"].metrics(), runs["gradient"].metrics()
        assert m_log["nonphysical_samples"] == 0 and m_log["min_pseudo_inertia_eig"] > 0
        assert m_grad["nonphysical_samples"] > 0
        mass = runs["log-det"].signals["body_mass_error"].sum(axis=1)
        assert mass[-1] < 0.7 * mass[0]
        if "theta_hat_factor" in guess:
            assert max(m_log["rms_error_after"]) <= 1.1 * max(m_grad["rms_error_after"])


@pytest.mark.parametrize("law", ["log-det", "composite-log-det"])
def test_run_json_reports_the_consistency(law, tmp_path) -> None:
    out = subprocess.run(
        [sys.executable, "-m", "ofsmc", "run", "--robot", "ur5", "--controller", "asmc",
         "--params", "full", "--adaptation", law, "--reference", "exciting",
         "--duration", "0.5", "--set", "theta_hat_guess=box", "--json",
         "--out", str(tmp_path / "r.npz"), "--plot", str(tmp_path / "r.png")],
        capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    d = json.loads(out.stdout)
    assert d["nonphysical_samples"] == 0 and d["min_pseudo_inertia_eig"] > 0
    assert d["adaptation"] == law
    assert 0.4 < d["base_error_start"] < 0.6 and d["base_error_end"] < d["base_error_start"]
    assert d["prediction_error_end"] < d["prediction_error_start"]
    from ofsmc.sim import load_result

    res = load_result(tmp_path / "r.npz")
    assert res.signals["pseudo_inertia_min_eig"].shape == (500, 6)
    assert res.signals["param_distance"].shape == (500,)
    assert (tmp_path / "r.png").stat().st_size > 10_000


def test_the_exciting_reference() -> None:
    ref = SumOfSines(3, amplitude=[0.2, 0.3, 0.1], offset=[1.0, 0.0, -1.0], frequency=0.2)
    t = np.arange(0, 40, 1e-3)
    Q, QD, QDD = ref.sample(t)
    assert np.all(np.abs(Q - ref.offset) <= ref.amplitude + 1e-15)
    np.testing.assert_allclose(np.gradient(Q, t, axis=0)[1:-1], QD[1:-1], atol=1e-5)
    np.testing.assert_allclose(np.gradient(QD, t, axis=0)[1:-1], QDD[1:-1], atol=1e-4)
    q = ref(12.345)[0]
    np.testing.assert_allclose(q, ref.sample([12.345])[0][0])
    # persistently exciting: the joints' motions are far from collinear
    C = np.corrcoef((Q - ref.offset).T)
    assert np.max(np.abs(C - np.eye(3))) < 0.3


def test_the_signals_of_a_masses_run_are_the_direct_eigenvalues() -> None:
    """For params=masses the log uses λ(θ_i J̄_i) = θ_i λ(J̄_i); it equals the eigenvalues of
    every sample's pseudo-inertia, including a negative scale (gradient law, no box)."""
    from ofsmc.robot.pseudo_inertia import min_eigenvalues
    from ofsmc.sim.consistency import consistency_signals

    plant, ctl, _ = build(default_scenario("panda", "asmc"))
    par = ctl.robot.parameterization
    rng = np.random.default_rng(0)
    Th = ctl.theta0 * rng.uniform(-1.0, 2.0, (50, par.size))
    nb = par.pi0.size // 10
    PI = np.ascontiguousarray((par.pi0[None] + Th @ par.P.T).reshape(-1, nb, 10))
    direct = np.empty(PI.shape[:2])
    min_eigenvalues(PI, direct)
    got = consistency_signals(plant, ctl, Th)["pseudo_inertia_min_eig"]
    np.testing.assert_allclose(got, direct, rtol=1e-12, atol=1e-15)
    assert np.any(direct < 0)
