"""Identification refuses what it cannot answer: outliers, a cutoff near Nyquist or one where
the noise dominates q̈, a diverged run, too few independent samples, the same log twice, logs
and parameter files of another robot, and every malformed input — each as one clear error."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from conftest import assert_one_line_error, cli, inverse_dynamics_csv

import ofsmc
from ofsmc.errors import IdentificationError
from ofsmc.ident import identify, load_log, read_parameters, write_urdf

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def robot():
    return ofsmc.load_robot("two_link_planar", params="base")


@pytest.fixture(scope="module")
def clean(robot, tmp_path_factory) -> Path:
    return inverse_dynamics_csv(robot, tmp_path_factory.mktemp("logs") / "clean.csv")


def _rows(path: Path) -> tuple[str, np.ndarray]:
    lines = path.read_text().splitlines()
    return lines[0], np.loadtxt(path, delimiter=",", skiprows=1)


def _write(path: Path, header: str, data: np.ndarray) -> Path:
    np.savetxt(path, data, delimiter=",", fmt="%.17g", header=header, comments="")
    return path


def _noisy(clean: Path, out: Path, sigma: float, seed: int = 0) -> Path:
    header, data = _rows(clean)
    rng = np.random.default_rng(seed)
    data[:, 1:3] += sigma * rng.standard_normal((data.shape[0], 2))
    return _write(out, header, data)


def test_clean_noisy_and_quantized_logs_pass_and_are_right(robot, clean, tmp_path):
    ident = identify([clean], robot, held=False, cutoff=10.0)
    np.testing.assert_allclose(ident.theta, robot.theta, rtol=1e-6, atol=1e-6)
    header, data = _rows(clean)
    data[:, 1:3] = np.round(data[:, 1:3] / 1e-5) * 1e-5  # a 1e-5 rad encoder
    quantized = identify([_write(tmp_path / "quant.csv", header, data)], robot, held=False)
    np.testing.assert_allclose(quantized.theta, robot.theta, rtol=1e-3, atol=1e-3)
    noisy = identify([_noisy(clean, tmp_path / "noisy.csv", 1e-3)], robot, held=False)
    assert max(noisy.noise_share) < 0.35 and noisy.effective_samples > 300


def test_a_cutoff_near_nyquist_is_refused(robot, clean):
    with pytest.raises(IdentificationError, match=r"cutoff 250.0 Hz must be in \(0, 125\] Hz"):
        identify([clean], robot, cutoff=250.0, held=False)


def test_a_cutoff_where_the_noise_dominates_qdd_is_refused(robot, clean, tmp_path):
    noisy = _noisy(clean, tmp_path / "noisy.csv", 1e-3)
    with pytest.raises(IdentificationError, match=r"at the 60 Hz cutoff the position noise.*"
                       r"lower --cutoff \(about"):
        identify([noisy], robot, cutoff=60.0, held=False)


@pytest.mark.parametrize("glitch", [1e12, 0.5, 0.01])
def test_a_position_outlier_is_refused(robot, clean, tmp_path, glitch):
    header, data = _rows(clean)
    data[12345, 2] += glitch
    path = _write(tmp_path / "glitch.csv", header, data)
    with pytest.raises(IdentificationError, match=r"1 position sample\(s\) are outliers, the "
                       r"worst of joint joint2 at t = 12.345 s"):
        identify([path], robot, held=False)


def test_a_sliding_mode_run_with_a_square_wave_is_no_outlier(robot, tmp_path):
    """A chattering torque and the square wave's steps move q̈ abruptly, never q."""
    from ofsmc.scenarios import get_scenario, override, run_scenario

    scn = override(get_scenario("fig4"), "sim.duration", 9.0)  # two steps of the square wave
    res = run_scenario(scn, design=False)
    assert res.status == "ok"
    from ofsmc.ident import check_outliers

    check_outliers(load_log(res.save(tmp_path / "fig4.npz"), robot), robot)


def test_a_diverged_run_is_refused(robot, tmp_path):
    from ofsmc.scenarios import default_scenario, override, run_scenario

    scn = override(override(default_scenario("two_link_planar", "asmc"), "sim.duration", 1.0),
                   "sim.max_position", 0.05)
    res = run_scenario(scn, design=False)
    assert res.status == "diverged"
    with pytest.raises(IdentificationError, match="the run diverged at t = .* identify from "
                       "runs that stayed bounded"):
        identify([res.save(tmp_path / "d.npz")], robot)


def test_too_few_independent_samples_are_refused(robot, clean, tmp_path):
    header, data = _rows(clean)
    path = _write(tmp_path / "short.csv", header, data[:900])  # 0.9 s: 17 kept samples
    with pytest.raises(IdentificationError, match="independent at the 10 Hz cutoff, give .* "
                       "independent equations for 4 parameters; need at least 20"):
        identify([path], robot, held=False)


def test_the_same_log_twice_is_refused(robot, clean, tmp_path):
    copy = shutil.copy(clean, tmp_path / "copy.csv")
    with pytest.raises(IdentificationError, match="holds the same samples as .*clean.csv"):
        identify([clean, copy], robot, held=False)


def test_a_headerless_csv_is_refused(robot, clean, tmp_path):
    _, data = _rows(clean)
    path = tmp_path / "bare.csv"
    np.savetxt(path, data, delimiter=",")
    with pytest.raises(IdentificationError, match="no header: a CSV must name its joints"):
        identify([path], robot, held=False)


def test_a_run_of_a_robot_with_the_same_joint_names_is_refused(tmp_path):
    """double_pendulum's joints are named like the two-link's; its links are not."""
    from ofsmc.scenarios import default_scenario, override, run_scenario

    two = ofsmc.load_robot("two_link_planar", params="base")
    pend = ofsmc.load_robot("double_pendulum", params="base")
    assert list(two.joint_names) == list(pend.joint_names)
    res = run_scenario(override(default_scenario("two_link_planar", "asmc"), "sim.duration",
                                0.2), design=False)
    with pytest.raises(IdentificationError, match="moves unlike double_pendulum"):
        load_log(res.save(tmp_path / "two.npz"), pend)


@pytest.fixture(scope="module")
def params_file(robot, clean, tmp_path_factory) -> Path:
    return identify([clean], robot, held=False).save(
        tmp_path_factory.mktemp("params") / "two_link.json")


def test_a_parameters_file_of_another_robot_is_refused(params_file):
    with pytest.raises(IdentificationError, match="moves unlike double_pendulum"):
        ofsmc.load_robot("double_pendulum", theta=params_file)
    from ofsmc.ident import parameters_theta

    two = ofsmc.load_robot("two_link_planar", params="base")
    np.testing.assert_allclose(parameters_theta(read_parameters(params_file), two), two.theta,
                               rtol=1e-6, atol=1e-6)


@pytest.mark.parametrize("edit,match", [
    ({"version": 99}, "parameters version 99; this ofsmc reads versions 1 to 2"),
    ({"version": "1"}, "parameters version '1'"),
    ({"theta": None}, "theta must be a list of finite numbers"),
    ({"theta": ["a", 1, 2, 3]}, "theta must be a list of finite numbers"),
    ({"theta": [1.0, None, 2.0, 3.0]}, "theta must be a list of finite numbers"),
    ({"theta": [1.0, 2.0]}, "2 values in theta for 4 names"),
    ({"pi": [float("nan")] * 20}, "pi must be a list of finite numbers or null"),
    ({"pi": [1.0] * 19}, "pi has 19 values; two_link_planar has 2 bodies"),
    ({"pi": [1.0] * 21}, "pi has 21 values"),
    ({"kinematics": None}, "kinematics must be a list of finite numbers"),
    ({"names": "x"}, "names must be a list of names"),
])
def test_a_broken_parameters_file_is_refused_by_field(params_file, tmp_path, edit, match):
    data = json.loads(params_file.read_text())
    data.update(edit)
    path = tmp_path / "p.json"
    path.write_text(json.dumps(data).replace("NaN", "NaN"))
    with pytest.raises(IdentificationError, match=match):
        ofsmc.load_robot("two_link_planar", theta=read_parameters(path) and path)


@pytest.mark.parametrize("content,match", [
    (None, "no such file"),
    ("<dir>", "not a file"),
    (b"\x89PNG\r\n\x1a\n\x00\xff\xfe", "not a CSV text file"),
    ("t,q_joint1,q_joint2,tau_joint1,tau_joint2\n0,0,0\x00,0,0\n", "not a CSV text file|row 2"),
    ("t,q_joint1,q_joint2,tau_joint1,tau_joint2\n0,0,abc,0,0\n", "row 2, column q_joint2: "
     "'abc' is not a finite number"),
    ("t,q_joint1,q_joint2,tau_joint1,tau_joint2\n0,0,,0,0\n", "row 2, column q_joint2: ''"),
    ("t,q_joint1,q_joint2,tau_joint1,tau_joint2\n0,0,0,0,0\n0.001,0,0,0\n",
     "row 3 has 4 cells; expected 5"),
    ("t,q_joint1,q_joint2,tau_joint1,tau_joint2\n0,0,0,inf,0\n",
     "column tau_joint1: 'inf' is not a finite number"),
    ("t,q_joint1,q_joint2,tau_joint1,tau_joint2\n" + "1,0,0,0,0\n" * 60,
     "t does not increase at sample 1"),
    ("", "empty file"),
])
def test_a_broken_log_is_one_clear_error(robot, tmp_path, content, match):
    path = tmp_path / "log.csv"
    if content == "<dir>":
        path.mkdir()
    elif isinstance(content, bytes):
        path.write_bytes(content)
    elif content is not None:
        path.write_text(content)
    with pytest.raises(IdentificationError, match=match):
        load_log(path, robot)


def test_a_result_without_measured_positions_is_refused(robot, tmp_path):
    import io
    import zipfile

    from ofsmc.scenarios import default_scenario, override, run_scenario

    res = run_scenario(override(default_scenario("two_link_planar", "asmc"), "sim.duration",
                                0.1), design=False)
    full = res.save(tmp_path / "r.npz")
    stripped = tmp_path / "s.npz"
    with zipfile.ZipFile(full) as src, zipfile.ZipFile(stripped, "w") as dst:
        for item in src.namelist():
            if item != "q_meas.npy":
                dst.writestr(item, io.BytesIO(src.read(item)).getvalue())
    with pytest.raises(IdentificationError, match="has no q_meas"):
        load_log(stripped, robot)


def test_write_urdf_refuses_a_bad_pi(tmp_path):
    full = ofsmc.load_robot("two_link_planar", params="full")
    for pi, match in ((np.full(20, np.nan), "non-finite"), (full.pi[:-1], r"shape \(19,\)"),
                      (["a"] * 20, "must be numbers")):
        with pytest.raises(IdentificationError, match=match):
            write_urdf(full, pi, tmp_path / "x.urdf")


def test_a_urdf_copy_keeps_meshes_comments_and_namespaces(tmp_path, monkeypatch):
    panda = ofsmc.load_robot("panda", params="full")
    copy = write_urdf(panda, panda.pi, tmp_path / "deep" / "panda.urdf")
    text = copy.read_text()
    assert "package://" not in text and text.count("<!--") > 0
    monkeypatch.chdir(tmp_path)
    again = ofsmc.load_robot(str(copy), params="full", lock=dict(panda.locked))
    np.testing.assert_allclose(again.pi, panda.pi, atol=1e-12)
    assert len(again.visual_model.geometryObjects) == len(panda.visual_model.geometryObjects)
    src = (ROOT / "models/urdf/two_link_planar.urdf").read_text()
    spaced = src.replace("<robot ", '<robot xmlns:xacro="http://www.ros.org/wiki/xacro" ', 1
                         ).replace("</robot>", '<xacro:property name="l" value="1"/></robot>')
    assert spaced != src
    (tmp_path / "ns.urdf").write_text(spaced)
    ns = ofsmc.load_robot(str(tmp_path / "ns.urdf"), params="full")
    out = write_urdf(ns, ns.pi, tmp_path / "ns_copy.urdf").read_text()
    assert 'xmlns:xacro="http://www.ros.org/wiki/xacro"' in out and "ns0" not in out
    assert '<xacro:property name="l" value="1"' in out


def test_identify_cli_resolves_the_robot_the_run_was_made_with(tmp_path, capsys, monkeypatch):
    """A run made with a relative --robot arm.urdf is identified against that URDF, not the
    arm.urdf of the folder identify runs in; where the original is gone, against the result's
    folder — and a different arm there is refused by its kinematics."""
    made, other = tmp_path / "made", tmp_path / "other"
    made.mkdir()
    other.mkdir()
    src = (ROOT / "models/urdf/two_link_planar.urdf").read_text()
    (made / "arm.urdf").write_text(src)
    joint2 = '<child link="link2" />\n    <origin xyz="1 0 0"'
    longer = src.replace(joint2, joint2.replace('"1 0 0"', '"1.5 0 0"'))
    assert longer != src
    (other / "arm.urdf").write_text(longer)
    monkeypatch.chdir(made)
    code, _, err = cli(["run", "--robot", "arm.urdf", "--controller", "asmc", "--duration",
                        "0.2", "--out", str(made / "r.npz"), "--json"], capsys)
    assert code == 0, err
    monkeypatch.chdir(other)
    code, _, err = cli(["identify", str(made / "r.npz")], capsys)
    assert "moves unlike" not in err  # the made-with URDF was used (too short a run, though)
    assert_one_line_error(err, "independent equations")
    shutil.copy(other / "arm.urdf", made / "arm.urdf")  # the original replaced by another arm
    code, _, err = cli(["identify", str(made / "r.npz")], capsys)
    assert code == 2
    assert_one_line_error(err, "moves unlike")


def test_a_burst_the_low_pass_cannot_follow_is_left_out_and_counted(robot, clean, tmp_path):
    """Half a second of a sample-rate oscillation in the torque (a loop near instability):
    those samples are flagged by their content above the cutoff, left out of the fit and
    counted; the clean log has none, and the answer stays the truth's."""
    from ofsmc.ident import high_frequency, load_log

    header, data = _rows(clean)
    log = load_log(clean, robot)
    assert np.mean(high_frequency(log, 10.0) > 10.0) == 0.0
    t = data[:, 0]
    burst = (t > 8.0) & (t < 8.5)
    n = robot.nv
    data[burst, 1 + n:] += 5.0 * np.where(np.arange(burst.sum()) % 2, 1.0, -1.0)[:, None]
    path = _write(tmp_path / "burst.csv", header, data)
    flagged = high_frequency(load_log(path, robot), 10.0) > 10.0
    assert 0.02 < flagged.mean() < 0.1
    ident = identify([path], robot, held=False)
    assert 0.02 < ident.bursts < 0.1
    ref = identify([clean], robot, held=False)
    np.testing.assert_allclose(ident.theta, ref.theta, atol=1e-3 * np.abs(ref.theta).max())


def test_a_log_splits_into_fit_and_held_out_parts(robot, clean):
    from ofsmc.ident import load_log

    log = load_log(clean, robot)
    head, tail = log.split(0.2)
    assert head.t.size + tail.t.size == log.t.size and tail.t[0] > head.t[-1]
    assert abs(tail.t.size - 0.2 * log.t.size) <= 1 and "held-out" in tail.path


def test_a_saturated_joint_of_an_outstretched_arm_is_no_outlier(tmp_path):
    """UR5's shoulder saturates at 150 N·m on the excitation and decelerates at ~600 rad/s²
    where the arm is outstretched — 12× what the mass matrix at the log's median posture
    allows: exact positions there are no outliers (the bound takes M where the arm is)."""
    import dataclasses

    from ofsmc.scenarios import default_scenario, run_scenario
    from ofsmc.sim import NoiseConfig

    scn = default_scenario("ur5", "aofbsmc")
    scn = dataclasses.replace(
        scn, reference=dataclasses.replace(scn.reference, kind="excitation"),
        sim=dataclasses.replace(scn.sim, duration=20.0, noise=NoiseConfig(sigma_tau=0.5)))
    res = run_scenario(scn, design=False)
    assert np.abs(res.signals["tau"][:, 0]).max() >= 149.0  # it saturates
    path = res.save(tmp_path / "sat.npz")
    robot = ofsmc.load_robot("ur5", params="base")
    ident = identify([path], robot)
    assert ident.heldout_rms is not None
