"""The robustness benchmark (:mod:`ofsmc.bench.robustness`): its rows, each axis's setting,
the score and critical level by their definitions, the command line and its files."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from conftest import assert_one_line_error, cli

from ofsmc.bench import BenchRow, run_rows
from ofsmc.bench import robustness as rb
from ofsmc.bench.sweep import _scenario
from ofsmc.errors import ConfigError


def test_the_rows_are_the_product_and_the_mujoco_axes_need_mujoco() -> None:
    rows = rb.make_robustness_rows(["two_link_planar", "panda"], ["smc", "aofbsmc"],
                                   axes=["noise", "delay"], seeds=2, duration=1.0)
    assert len(rows) == 2 * 2 * 2 * 8 * 2
    assert {(r.axis, r.level) for r in rows} == {(a, lv) for a in ("noise", "delay")
                                                 for lv in rb.AXES[a]}
    assert all(r.noise == 0.0 and r.mismatch == 1.0 for r in rows)  # from the nominal run
    with pytest.raises(ConfigError, match="act on the MuJoCo plant: add --plants"):
        rb.make_robustness_rows(["panda"], ["smc"], axes=["damping"])
    with pytest.raises(ConfigError, match="robustness axis 'wind' is unknown"):
        rb.make_robustness_rows(["panda"], ["smc"], axes=["wind"])
    with pytest.raises(ConfigError, match="an axis is repeated"):
        rb.make_robustness_rows(["panda"], ["smc"], axes=["noise", "noise"])
    both = rb.make_robustness_rows(["panda"], ["smc"], axes=["damping", "noise"], seeds=1,
                                   plants=("pinocchio", "mujoco"))
    assert {(r.plant, r.axis) for r in both} == {("pinocchio", "noise"), ("mujoco", "noise"),
                                                 ("mujoco", "damping")}


def test_each_axis_sets_what_it_names_at_its_level() -> None:
    from ofsmc.scenarios.base import scenario_robot

    nominal = _scenario(BenchRow("panda", "aofbsmc", mismatch=1.0))
    effort = scenario_robot(nominal).effort_limit
    at = {a: _scenario(BenchRow("panda", "aofbsmc", mismatch=1.0, axis=a, level=s,
                                plant="mujoco" if a in rb.MUJOCO_AXES else "pinocchio"))
          for a, s in (("model", 0.3), ("noise", 0.01), ("torque_noise", 0.1),
                       ("torque_response", 0.02), ("delay", 4.0), ("perturbation", 0.2),
                       ("friction_loss", 0.01), ("damping", 0.3))}
    assert at["model"].theta_hat_factor == pytest.approx(0.7)
    assert at["noise"].sim.noise.sigma_q == 0.01
    np.testing.assert_allclose(at["torque_noise"].sim.noise.sigma_tau, 0.1 * effort)
    assert at["torque_response"].sim.actuator.time_constant == 0.02
    assert at["delay"].sim.noise.delay == 4
    d = at["perturbation"].sim.disturbance
    assert (d.impulses, d.steps) == (3, 1)
    np.testing.assert_allclose(d.impulse, 0.2 * 0.02 * effort)
    np.testing.assert_allclose(d.step, 0.2 * effort)
    np.testing.assert_allclose(at["friction_loss"].plant.frictionloss, 0.01 * effort)
    assert at["damping"].plant.damping == 0.3
    for a in rb.AXES:  # level 0 is the nominal run itself
        zero = _scenario(BenchRow("panda", "aofbsmc", mismatch=1.0, axis=a, level=0.0,
                                  plant="mujoco" if a in rb.MUJOCO_AXES else "pinocchio"))
        assert zero.sim == nominal.sim and zero.theta_hat_factor == nominal.theta_hat_factor
    with pytest.raises(ConfigError, match="acts on the MuJoCo plant"):
        BenchRow("panda", "smc", axis="damping", level=1.0)
    with pytest.raises(ConfigError, match="level=-1.0 must be finite and ≥ 0"):
        BenchRow("panda", "smc", axis="noise", level=-1.0)


def test_score_and_critical_by_their_definitions() -> None:
    """Levels 0, 1, 2, 3 with 3 seeds: successes 3, 2, 1, 3 → score 9/12; the first level
    where fewer than half succeed is 2 (a later recovery does not undo it). A diverged run and
    one above the tolerance fail."""
    table = []
    for level, oks in ((0.0, (1, 1, 1)), (1.0, (1, 1, 0)), (2.0, (1, 0, 0)), (3.0, (1, 1, 1))):
        for seed, ok in enumerate(oks):
            table.append({"robot": "r", "plant": "pinocchio", "controller": "c",
                          "axis": "delay", "level": level, "seed": seed,
                          "status": "ok" if ok or seed != 2 else "diverged",
                          "rms_error_after": 0.01 if ok else 0.2})
    (s,) = rb.scores(table, 0.05)
    assert s["score"] == pytest.approx(9 / 12) and s["critical"] == 2.0
    assert s["succeeded"] == [3, 2, 1, 3] and s["seeds"] == [3, 3, 3, 3]
    (loose,) = rb.scores(table, 0.5)  # the diverged one still fails
    assert loose["score"] == pytest.approx(10 / 12) and loose["critical"] is None
    with pytest.raises(ConfigError, match="tolerance=0 must be"):
        rb.scores(table, 0)


def test_bench_robustness_on_the_command_line(tmp_path: Path, capsys) -> None:
    """--json: one object per robot × controller × axis; --charts: the PNGs and the scores;
    local processes give the same table as one process."""
    charts = tmp_path / "charts"
    argv = ["bench", "--robustness", "--robots", "two_link_planar", "--controllers",
            "smc,aofbsmc", "--axes", "delay,perturbation", "--seeds", "1", "--duration", "1.5",
            "--cache", "none"]
    code, out, _ = cli([*argv, "--json", "--charts", str(charts)], capsys)
    objs = [json.loads(x) for x in out.splitlines()]
    assert code == 0 and len(objs) == 4
    for o in objs:
        assert {"robot", "controller", "axis", "score", "critical"} <= o.keys()
        assert 0.0 <= o["score"] <= 1.0
    names = {p.name for p in charts.iterdir()}
    assert {"robustness_two_link_planar_pinocchio.png", "robustness_heatmap_delay.png",
            "robustness_heatmap_perturbation.png", "scores.json", "scores.csv",
            "runs.json"} <= names
    assert json.loads((charts / "scores.json").read_text()) == objs
    rows = rb.make_robustness_rows(["two_link_planar"], ["smc"], axes=["delay"], seeds=1,
                                   duration=1.0)
    here, two = run_rows(rows), run_rows(rows, workers=2)
    key = ("status", "rms_error_after", "max_error")
    assert [[r[k] for k in key] for r in here] == [[r[k] for k in key] for r in two]


@pytest.mark.parametrize("argv,match", [
    (["--robustness", "--noise", "1"], "--noise does not apply with --robustness"),
    (["--robustness", "--adaptation", "log-det"], "--adaptation does not apply"),
    (["--axes", "noise"], "--axes applies to the robustness benchmark"),
    (["--robustness", "--tolerance", "-1"], "--tolerance -1.0 must be"),
    (["--robustness", "--axes", "damping"], "act on the MuJoCo plant"),
])
def test_what_does_not_apply_is_refused_by_name(argv, match, capsys) -> None:
    code, _, err = cli(["bench", *argv, "--robots", "two_link_planar", "--cache", "none"],
                       capsys)
    assert code != 0
    assert_one_line_error(err, match)


def test_the_mujoco_axes_run_on_the_mujoco_plant() -> None:
    """friction_loss and damping act on MuJoCo's joints: the tracking error grows with the
    level (a friction loss the model does not know is what the light wrists feel first)."""
    pytest.importorskip("mujoco")
    rows = rb.make_robustness_rows(["panda"], ["aofbsmc"], axes=["friction_loss", "damping"],
                                   seeds=1, duration=1.5, plants=("mujoco",))
    table = run_rows(rows)
    assert {r["plant"] for r in table} == {"mujoco"} and len(table) == 16
    for axis in ("friction_loss", "damping"):
        errs = [r["rms_error"] for r in table if r["axis"] == axis]
        assert errs[-1] > 10 * errs[0], (axis, errs)
    assert {s["axis"] for s in rb.scores(table)} == {"friction_loss", "damping"}
