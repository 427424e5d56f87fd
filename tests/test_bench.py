"""The cross-robot benchmark: local and Dask agree, interrupted sweeps resume, clear errors."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from ofsmc.bench import RowCache, make_rows, run_rows
from ofsmc.bench.sweep import TIMING_FIELDS
from ofsmc.cli import main
from ofsmc.errors import ConfigError

ROWS = dict(robots=["two_link_planar", "ur5"], controllers=["asmc", "aofbsmc"], seeds=2,
            noise=(1.0,), mismatch=(0.5,), duration=0.5)


def numbers(table):
    return [{k: v for k, v in row.items() if k not in TIMING_FIELDS} for row in table]


@pytest.fixture(scope="module")
def reference_table():
    return run_rows(make_rows(**ROWS), workers=1)


def test_rows_cover_the_product() -> None:
    rows = make_rows(**ROWS)
    assert len(rows) == 2 * 2 * 2
    assert {(r.robot, r.controller, r.seed) for r in rows} == {
        (a, b, s) for a in ROWS["robots"] for b in ROWS["controllers"] for s in (0, 1)}


def test_seeds_change_noisy_rows(reference_table) -> None:
    by = {(r["robot"], r["controller"], r["seed"]): r for r in reference_table}
    assert by[("ur5", "asmc", 0)]["rms_error"] != by[("ur5", "asmc", 1)]["rms_error"]


def test_local_processes_and_dask_give_identical_numbers(reference_table) -> None:
    rows = make_rows(**ROWS)
    local = run_rows(rows, executor="local", workers=2)
    dask = run_rows(rows, executor="dask", workers=2)
    assert numbers(local) == numbers(reference_table)
    assert numbers(dask) == numbers(reference_table)


def test_interrupted_sweep_resumes_to_the_same_table(reference_table, tmp_path: Path) -> None:
    rows = make_rows(**ROWS)
    cache = RowCache(tmp_path / "cache")

    def stop_after_three(done, total, row):
        if done >= 3:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_rows(rows, workers=1, cache=cache, progress=stop_after_three)
    assert len(list((tmp_path / "cache").glob("*.json"))) == 3
    ran = []
    resumed = run_rows(rows, workers=1, cache=cache,
                       progress=lambda done, total, row: ran.append(done))
    assert ran[0] == 3 and len(ran) == 1 + len(rows) - 3  # the cached rows were not run again
    assert numbers(resumed) == numbers(reference_table)


def test_cli_json_and_csv(tmp_path: Path, capsys) -> None:
    csv_path = tmp_path / "t.csv"
    code = main(["bench", "--robots", "two_link_planar", "--controllers", "smc,ct",
                 "--duration", "0.3", "--noise", "0", "--mismatch", "1", "--cache",
                 str(tmp_path / "c"), "--json", "--csv", str(csv_path)])
    assert code == 0
    table = json.loads(capsys.readouterr().out)
    assert [r["controller"] for r in table] == ["smc", "ct"]
    for key in ("rms_error", "max_error", "rms_torque", "chattering", "saturated", "diverged",
                "wall_time", "real_time_factor"):
        assert key in table[0]
    assert csv_path.read_text().splitlines()[0].startswith("robot,controller,seed")


def test_cli_velocity_applies_to_state_feedback(capsys) -> None:
    code = main(["bench", "--robots", "two_link_planar", "--controllers", "asmc,aofbsmc",
                 "--velocity", "levant", "--duration", "0.2", "--noise", "0", "--cache", "none",
                 "--json"])
    assert code == 0
    assert [r["controller"] for r in json.loads(capsys.readouterr().out)] == [
        "asmc:levant", "aofbsmc"]


def test_cli_prints_a_table(tmp_path: Path, capsys) -> None:
    assert main(["bench", "--robots", "two_link_planar", "--controllers", "ct",
                 "--duration", "0.2", "--cache", "none"]) == 0
    out = capsys.readouterr().out
    assert "rms e [rad]" in out and "chatter" in out and "2 rows, 0 diverged" in out


@pytest.mark.parametrize("argv, match", [
    (["--robots", "pandaa"], "unknown robot 'pandaa'; expected one of"),
    (["--controllers", "pid"], "controller 'pid' is unknown; expected one of smc"),
    (["--controllers", "aofbsmc:difference"], "aofbsmc estimates its own velocity"),
    (["--seeds", "0"], "seeds=0 must be ≥ 1"),
    (["--noise", "-1"], "every value must be ≥ 0"),
    (["--mismatch", "0"], "every value must be > 0"),
    (["--noise", "loud"], "expected comma-separated numbers"),
    (["--workers", "0"], "workers=0 must be ≥ 1"),
    (["--duration", "-1"], "must be > 0"),
])
def test_cli_errors(argv, match, capsys) -> None:
    assert main(["bench", "--cache", "none", *argv]) == 2
    assert match in capsys.readouterr().err


def test_row_validation() -> None:
    with pytest.raises(ConfigError, match="payload=-1.0 must be ≥ 0"):
        make_rows(["ur5"], ["smc"], payload=(-1.0,))


def test_dask_on_an_existing_scheduler(reference_table) -> None:
    from dask.distributed import LocalCluster

    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                      dashboard_address=None) as cluster:
        table = run_rows(make_rows(**ROWS), executor="dask", scheduler=cluster.scheduler_address)
    assert numbers(table) == numbers(reference_table)


def test_unreachable_scheduler_is_a_clear_error() -> None:
    from ofsmc.errors import OfsmcError

    with pytest.raises(OfsmcError, match="cannot reach the Dask scheduler"):
        run_rows(make_rows(**ROWS)[:1], executor="dask", scheduler="tcp://127.0.0.1:1",
                 connect_timeout=2.0)
