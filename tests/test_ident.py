"""Identification from logged runs: exact on noise-free data, physically consistent under
noise, the excitation trajectory, the parameters going back in, and the errors."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from conftest import TWO_LINK, assert_one_line_error, cli, inverse_dynamics_csv, urdf_file

import ofsmc
from ofsmc.ident import (
    IdentificationError,
    excitation_trajectory,
    identify,
    load_log,
    predict_torque,
    write_urdf,
)
from ofsmc.reference import SumOfSines
from ofsmc.scenarios import PAPER_NOISE, default_scenario, run_scenario
from ofsmc.scenarios import build as _build
from ofsmc.scenarios.defaults import default_amplitude_offset
from ofsmc.sim import load_result


@pytest.mark.parametrize("name", ["two_link_planar", "three_link_planar_vertical", "ur5",
                                  "kinova", "z1"])
def test_noise_free_data_give_the_true_base_parameters(name, tmp_path) -> None:
    robot = ofsmc.load_robot(name, params="base")
    csv = inverse_dynamics_csv(robot, tmp_path / "run.csv")
    ident = identify([csv], robot, cutoff=30.0, held=False)
    theta = robot.theta
    err = np.abs(ident.theta - theta) / np.abs(theta).max()
    assert err.max() < 1e-7, (ident.names[int(np.argmax(err))], err.max())
    assert ident.residual_rms.max() < 1e-5 * np.abs(theta).max()
    assert ident.std is not None and np.isfinite(ident.condition_number)


@pytest.fixture(scope="module")
def noisy_runs(tmp_path_factory):
    """UR5 under the paper's noise: the excitation run to identify from, another to predict."""
    out = tmp_path_factory.mktemp("runs")
    files = []
    for kind, seed, duration in (("excitation", 0, 20.0), ("exciting", 1, 8.0)):
        scn = default_scenario("ur5", "aofbsmc")
        scn = dataclasses.replace(scn, reference=dataclasses.replace(scn.reference, kind=kind),
                                  sim=dataclasses.replace(scn.sim, duration=duration,
                                                          noise=PAPER_NOISE, seed=seed))
        res = run_scenario(scn, design=False)
        assert res.status == "ok"
        files.append(res.save(out / f"{kind}.npz"))
    return files


def test_with_noise_the_consistent_solution_is_physical_and_predicts(noisy_runs) -> None:
    fit, held_out = noisy_runs
    robot = ofsmc.load_robot("ur5", params="base")
    base = identify([fit], robot)
    cons = identify([fit], robot, consistent=True)
    assert cons.consistent and min(cons.min_pseudo_inertia_eig) > 0
    log = load_log(held_out, robot)
    rms = {}
    for name, ident in (("base", base), ("consistent", cons)):
        pred, meas = predict_torque(ident, robot, log)
        rms[name] = np.sqrt(np.mean((pred - meas) ** 2, axis=0))
    assert np.all(rms["consistent"] <= 1.1 * rms["base"])
    # the base estimate is close to the truth where the data are informative
    rel = np.abs(base.theta - robot.theta) / base.std
    assert np.median(rel) < 5.0


def test_the_excitation_trajectory_meets_its_limits_and_beats_a_random_one() -> None:
    robot = ofsmc.load_robot("ur5", params="base")
    ex = excitation_trajectory(robot)
    lim = ex.limits
    t = np.linspace(0, 1 / ex.reference.frequency, 4001)
    q, v, a = ex.reference.sample(t)
    assert np.all(np.abs(q - lim["center"]) <= lim["position"] * (1 + 1e-6))
    assert np.all(q >= robot.position_lower) and np.all(q <= robot.position_upper)
    assert np.all(np.abs(v) <= lim["velocity"] * (1 + 1e-6))
    assert np.all(np.abs(v) <= robot.velocity_limit)
    assert np.all(np.abs(a) <= lim["acceleration"] * (1 + 1e-6))
    assert ex.condition_number < 0.7 * ex.random_condition_number


def test_the_parameters_go_back_in(noisy_runs, tmp_path) -> None:
    robot = ofsmc.load_robot("ur5", params="base")
    ident = identify([noisy_runs[0]], robot, consistent=True)
    params = ident.save(tmp_path / "p.json")
    loaded = ofsmc.load_robot("ur5", theta=params)
    np.testing.assert_allclose(loaded.pi, ident.pi, atol=1e-14)
    urdf = write_urdf(robot, ident.pi, tmp_path / "ur5_identified.urdf")
    again = ofsmc.load_robot(str(urdf))
    np.testing.assert_allclose(again.pi, ident.pi, atol=1e-12)
    # the base parameters of the written model are the identified ones
    np.testing.assert_allclose(again.with_parameterization("base").theta,
                               robot.parameterization.theta_of(ident.pi), atol=1e-9)


def test_identify_refuses_what_it_cannot_identify(tmp_path, noisy_runs) -> None:
    robot = ofsmc.load_robot("kinova", params="base")
    with pytest.raises(IdentificationError, match=r"the run is of 'ur5'.*not of kinova"):
        identify([noisy_runs[0]], robot)
    short = inverse_dynamics_csv(robot, tmp_path / "short.csv", seconds=0.04)
    with pytest.raises(IdentificationError, match="samples; need at least 50"):
        identify([short], robot, held=False)
    few = inverse_dynamics_csv(robot, tmp_path / "few.csv", seconds=0.3)
    with pytest.raises(IdentificationError, match="equations for .* parameters; need at least"):
        identify([few], robot, held=False, cutoff=5.0)
    from ofsmc.reference import Sinusoid

    one = np.zeros(robot.nv)
    one[0] = 0.5  # only the first joint moves: the others' parameters are not excited
    still = inverse_dynamics_csv(robot, tmp_path / "still.csv",
                                 reference=Sinusoid(robot.nv, amplitude=one, frequency=0.3,
                                                    offset=robot.posture()))
    with pytest.raises(IdentificationError, match="rank-deficient .* do not excite"):
        identify([still], robot, held=False)
    bad = tmp_path / "bad.csv"
    bad.write_text("t,a,b\n0,1,2\n")
    with pytest.raises(IdentificationError, match="header"):
        identify([bad], robot)


def test_the_cli_identifies_and_starts_a_controller_there(noisy_runs, tmp_path) -> None:
    out = subprocess.run(
        [sys.executable, "-m", "ofsmc", "identify", str(noisy_runs[0]), "--consistent",
         "--out", str(tmp_path / "p.json"), "--json"], capture_output=True, text=True,
        timeout=300)
    assert out.returncode == 0, out.stderr
    report = json.loads(out.stdout)
    assert report["consistent"] and report["robot"] == "ur5"
    assert min(report["min_pseudo_inertia_eig"]) > 0 and report["condition_number"] > 1
    run = subprocess.run(
        [sys.executable, "-m", "ofsmc", "run", "--robot", "ur5", "--theta-hat",
         str(tmp_path / "p.json"), "--duration", "0.5", "--json",
         "--out", str(tmp_path / "r.npz")], capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr

    res = load_result(tmp_path / "r.npz")
    theta0 = res.signals["theta_hat"][0]
    model = ofsmc.load_robot("ur5", params="masses")
    expected = model.parameterization.theta_of(np.asarray(report["pi"]))
    np.testing.assert_allclose(theta0, expected, rtol=1e-9)


def test_joint_friction_columns_are_identified(tmp_path) -> None:
    """τ = RNEA + F_v q̇ (+ F_c tanh(q̇/0.01)): the friction columns come back too — the
    viscous one to the filter's accuracy; the Coulomb one, whose tanh switches within 0.01
    rad/s (a step the low-pass smears), to a few per cent."""
    from ofsmc.robot.params import coulomb_sign

    robot = ofsmc.load_robot("ur5", params="base", friction=True)
    amp, off = default_amplitude_offset(robot)
    ref = SumOfSines(robot.nv, amplitude=amp, offset=off, frequency=0.25)
    t = np.arange(20000) * 1e-3
    Q, V, A = ref.sample(t)
    n = robot.nv
    fv, fc = np.linspace(0.5, 2.0, n), np.linspace(0.1, 0.6, n)
    header = ",".join(["t", *(f"q_{j}" for j in robot.joint_names),
                       *(f"tau_{j}" for j in robot.joint_names)])
    for coulomb, tol_v, tol_c in ((0.0, 1e-6, None), (1.0, 3e-2, 0.1)):
        T = np.array([pin.rnea(robot.model, robot.data, robot.configuration(Q[k]), V[k], A[k])
                      + fv * V[k] + coulomb * fc * coulomb_sign(V[k]) for k in range(t.size)])
        path = tmp_path / f"f{coulomb}.csv"
        np.savetxt(path, np.column_stack([t, Q, T]), delimiter=",", fmt="%.17g",
                   header=header, comments="")
        ident = identify([path], robot, cutoff=30.0, held=False)
        np.testing.assert_allclose(ident.theta[-2 * n:-n], fv, rtol=tol_v)
        if tol_c is None:
            np.testing.assert_allclose(ident.theta[-n:], 0.0, atol=1e-5)
        else:
            np.testing.assert_allclose(ident.theta[-n:], fc, rtol=tol_c)


def test_theta_hat_takes_the_identified_friction_and_the_run_options(tmp_path, capsys) -> None:
    """--theta-hat applies after --friction/--lock/--set: θ̂(0) gets the file's identified
    friction (not the URDF's), and a --set theta_hat_factor beside it is refused."""

    robot = ofsmc.load_robot("two_link_planar", params="base", friction=True)
    fv = np.array([0.7, 1.3])
    csv = inverse_dynamics_csv(robot, tmp_path / "f.csv", joint_torque=lambda v, a: fv * v)
    params = tmp_path / "p.json"
    code, _, err = cli(["identify", str(csv), "--robot", "two_link_planar", "--friction",
                        "--sampled-torque", "--cutoff", "30", "--out", str(params)], capsys)
    assert code == 0, err
    out = tmp_path / "r.npz"
    code, _, err = cli(["run", "--controller", "asmc", "--friction", "--theta-hat",
                        str(params), "--duration", "0.01", "--out", str(out), "--json"], capsys)
    assert code == 0, err
    from ofsmc.sim import load_result

    res = load_result(out)
    names = res.meta.get("theta_names") or []
    theta0 = res.signals["theta_hat"][0]
    model = ofsmc.load_robot("two_link_planar", params="masses", friction=True)
    par = model.parameterization
    fv_at = [par.names.index(f"{j}.Fv") for j in model.joint_names]
    np.testing.assert_allclose(theta0[fv_at], fv, rtol=1e-5)
    assert names == [] or names == list(par.names)
    code, _, err = cli(["run", "--controller", "asmc", "--theta-hat", str(params), "--set",
                        "theta_hat_factor=0.5", "--duration", "0.01", "--out",
                        str(tmp_path / "x.npz")], capsys)
    assert code == 2
    assert_one_line_error(err, "both set θ̂")


def test_the_excitation_follows_an_edited_urdf(tmp_path: Path):
    from ofsmc.scenarios import default_scenario, override

    path = urdf_file(tmp_path, TWO_LINK)
    scn = override(override(default_scenario(str(path), "aofbsmc"), "reference.kind",
                            "excitation"), "sim.duration", 0.01)
    _, first, _ = _build(scn)
    path.write_text(TWO_LINK.replace('velocity="20"', 'velocity="2"'))
    _, edited, _ = _build(scn)
    t = np.linspace(0.0, 10.0, 2001)
    v = edited.reference.sample(t)[1]
    assert np.abs(v).max() <= 2.0 * (1 + 1e-6) < np.abs(first.reference.sample(t)[1]).max()


@pytest.mark.parametrize("name", ["panda", "ur5"])
def test_the_exciting_reference_keeps_half_the_velocity_limit(name):
    from ofsmc.scenarios import default_scenario, override

    scn = override(override(default_scenario(name, "aofbsmc"), "reference.kind", "exciting"),
                   "sim.duration", 0.01)
    plant, ctl, _ = _build(scn)
    v = ctl.reference.sample(np.linspace(0.0, 60.0, 60001))[1]
    assert np.all(np.abs(v).max(axis=0) <= 0.5 * plant.velocity_limit)



@pytest.mark.parametrize("name", ["ur5", "panda", "kinova", "three_link_planar_vertical"])
def test_armature_regroups_and_is_identified_on_every_arm(name, tmp_path) -> None:
    """τ = RNEA + I_a q̈: the armature of a joint whose body turns about that axis only (the
    first joint) is one base parameter with the body's inertia about the axis; the others
    are identified themselves — so ``--armature`` answers instead of being refused."""
    robot = ofsmc.load_robot(name, params="base", armature=True)
    ia = np.linspace(0.02, 0.2, robot.nv)
    path = inverse_dynamics_csv(robot, tmp_path / "a.csv", seconds=12.0,
                                joint_torque=lambda v, a: ia * a)
    ident = identify([path], robot, cutoff=30.0, held=False)
    regrouped = [j for j in robot.joint_names if f"{j}.Ia" not in ident.names]
    assert robot.joint_names[0] in regrouped  # the first joint's armature is in its Izz+
    for j, value in zip(robot.joint_names, ia, strict=True):
        if j not in regrouped:
            assert ident.theta[ident.names.index(f"{j}.Ia")] == pytest.approx(value, rel=1e-4)
    assert ident.heldout_rms is not None and ident.heldout_rms.max() < 1e-3


def test_held_out_validation_is_the_default_and_reported(noisy_runs) -> None:
    robot = ofsmc.load_robot("ur5", params="base")
    ident = identify([noisy_runs[0]], robot)
    assert ident.heldout.startswith("the last 20%") and ident.heldout_samples > 100
    assert ident.heldout_rms.shape == (robot.nv,)
    none = identify([noisy_runs[0]], robot, holdout=0.0)
    assert none.heldout_rms is None and none.samples > ident.samples
    other = identify([noisy_runs[0]], robot, validate=[noisy_runs[1]])
    assert "held.npz" not in other.heldout and str(noisy_runs[1]) in other.heldout
    assert other.samples == none.samples
    # the calibrated σ is wider than the classical one on filtered, decimated rows
    assert np.median(ident.std / ident.std_classical) > 1.3
    assert ident.effective_samples < ident.samples


def test_iv_converges_and_tests_least_squares(noisy_runs) -> None:
    from ofsmc.scenarios import closed_loop_instruments

    robot = ofsmc.load_robot("ur5", params="base")
    ls = identify([noisy_runs[0]], robot)
    iv = identify([noisy_runs[0]], robot, method="iv", instruments=closed_loop_instruments())
    assert 1 <= iv.iterations <= 10 and iv.method == "iv"
    np.testing.assert_allclose(iv.theta_ls, ls.theta)
    h = iv.hausman
    assert h["dof"] >= 1 and 0.0 <= h["p_value"] <= 1.0 and "least squares is" in h["verdict"]
    assert np.median(np.abs(iv.theta - ls.theta) / ls.std) < 3.0
    with pytest.raises(IdentificationError, match="needs the closed loop"):
        identify([noisy_runs[0]], robot, method="iv")


def test_iv_refuses_a_csv_which_records_no_experiment(tmp_path) -> None:
    from ofsmc.scenarios import closed_loop_instruments

    robot = ofsmc.load_robot("ur5", params="base")
    csv = inverse_dynamics_csv(robot, tmp_path / "run.csv")
    with pytest.raises(IdentificationError, match="records no experiment"):
        identify([csv], robot, held=False, method="iv", instruments=closed_loop_instruments())


def test_the_consistent_solution_survives_a_wrong_prior(noisy_runs) -> None:
    """A prior with every body's mass halved (the box guess): the solution's bodies are
    physical, its base parameters fit the data's to within a few σ, and it predicts the
    other run about as well as from the true prior."""
    robot = ofsmc.load_robot("ur5", params="base")
    log = load_log(noisy_runs[1], robot)
    right = identify([noisy_runs[0]], robot, consistent=True)
    wrong = identify([noisy_runs[0]], robot, consistent=True, prior="box")
    assert min(wrong.min_pseudo_inertia_eig) > 0 and wrong.prior.startswith("box")
    assert wrong.moved["base_misfit_sigma"] < 3.0 and wrong.weights_tried
    assert wrong.unseen["dimension"] == wrong.unseen["of"] - len(wrong.base_names)
    rms = {}
    for label, ident in (("right", right), ("wrong", wrong)):
        p, m = predict_torque(ident, robot, log)
        rms[label] = np.sqrt(np.mean((p - m) ** 2))
    assert rms["wrong"] < 1.2 * rms["right"]
    masses = wrong.pi[::10] / robot.pi[::10]
    prior_masses = 0.5
    assert np.median(np.abs(masses - 1)) < np.median(np.abs(prior_masses - 1))


def test_the_cli_takes_the_new_options_and_refuses_what_cannot_apply(noisy_runs, capsys,
                                                                     tmp_path) -> None:
    code, out, err = cli(["identify", str(noisy_runs[0]), "--prior", "box"], capsys)
    assert code == 2
    assert_one_line_error(err, "--prior shapes the consistent solution only")
    code, out, err = cli(["identify", str(noisy_runs[0]), "--holdout", "0.3", "--validate",
                          str(noisy_runs[1])], capsys)
    assert code == 2
    assert_one_line_error(err, "both choose the validation data")
    code, out, err = cli(["identify", str(noisy_runs[0]), "--method", "iv", "--json"], capsys)
    assert code == 0, err
    report = json.loads(out)
    assert report["method"] == "iv" and report["hausman"]["verdict"]
    assert report["heldout_rms"] and report["bandwidth"] >= 5
    code, out, err = cli(["identify", str(noisy_runs[0]), "--consistent", "--prior", "box"],
                         capsys)
    assert code == 0, err
    assert "prior: box" in out and "directions: there the prior decides" in out


def test_a_prior_of_point_masses_is_moved_just_inside_the_cone(tmp_path) -> None:
    """The paper's two-link arm has point-mass links: their pseudo-inertias are singular, and
    the log-det divergence needs J⁰ ≻ 0 — the prior's bodies move inside by 1e-6 of their
    trace (said in the report) and the solution is physical and fits."""
    robot = ofsmc.load_robot("two_link_planar", params="base")
    csv = inverse_dynamics_csv(robot, tmp_path / "run.csv")
    cons = identify([csv], robot, consistent=True, held=False)
    assert "moved inside by 1e-6" in cons.prior and min(cons.min_pseudo_inertia_eig) > 0
    assert cons.heldout_rms.max() < 1e-3 * np.abs(robot.pi).max()


def test_without_held_out_data_the_consistent_weight_is_the_default_or_the_given(noisy_runs):
    robot = ofsmc.load_robot("ur5", params="base")
    none = identify([noisy_runs[0]], robot, consistent=True, holdout=0.0)
    assert none.heldout_rms is None and not none.weights_tried and none.weight == 1e-3
    given = identify([noisy_runs[0]], robot, consistent=True, holdout=0.0, weight=1e3)
    assert given.weight == 1e3 and max(given.moved["divergence"]) < max(none.moved["divergence"])
    with pytest.raises(IdentificationError, match="prior shapes the consistent solution only"):
        identify([noisy_runs[0]], robot, prior="box")
    # the consistent residual is over the rows the fit kept, as the base one
    base = identify([noisy_runs[0]], robot, holdout=0.0)
    assert np.all(none.residual_rms <= 1.5 * base.residual_rms)


def test_rows_slower_than_min_speed_are_left_out_and_counted(noisy_runs):
    robot = ofsmc.load_robot("ur5", params="base", friction=True)
    default = identify([noisy_runs[0]], robot)
    none = identify([noisy_runs[0]], robot, min_speed=0.0)
    more = identify([noisy_runs[0]], robot, min_speed=0.5)
    assert none.slow == 0.0 < default.slow < more.slow and default.min_speed == 0.05
    assert not np.allclose(none.theta, more.theta)


def test_where_position_noise_biases_least_squares_iv_corrects_it_and_hausman_says_so(tmp_path):
    """The three-link arm under the paper's noise (σ_q = 1e-3 rad reaching q̈ through the
    differences: errors in variables): LS misses the truth by several σ, IV's estimate is
    within 3σ of it, and the Hausman test calls LS biased (by hundreds of its χ² units)."""
    from ofsmc.ident.solve import _as_kind, _extended_base
    from ofsmc.scenarios import closed_loop_instruments

    scn = default_scenario("three_link_planar_vertical", "aofbsmc")
    scn = dataclasses.replace(scn, reference=dataclasses.replace(scn.reference, kind="excitation"),
                              sim=dataclasses.replace(scn.sim, duration=20.0, noise=PAPER_NOISE))
    path = run_scenario(scn, design=False).save(tmp_path / "tl.npz")
    robot = ofsmc.load_robot("three_link_planar_vertical", params="base")
    full = _as_kind(robot, "full")
    truth = _extended_base(full).regroup @ full.theta
    ls = identify([path], robot)
    iv = identify([path], robot, method="iv", instruments=closed_loop_instruments())
    z_ls, z_iv = (ls.theta - truth) / ls.std, (iv.theta - truth) / iv.std
    assert np.sqrt(np.mean(z_ls ** 2)) > 1.5 and np.mean(np.abs(z_iv) <= 3) >= 0.85
    assert iv.hausman["biased"] and iv.hausman["p_value"] < 1e-6
