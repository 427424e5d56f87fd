"""The cross-robot benchmark: local and Dask agree, interrupted sweeps resume, clear errors."""

from __future__ import annotations

import json
import re
import socket
import threading
import time
from pathlib import Path

import pytest
from conftest import TWO_LINK, assert_one_line_error, cli, urdf_file

from ofsmc.bench import RowCache, make_rows, run_rows
from ofsmc.bench.executors import check_address
from ofsmc.bench.sweep import TIMING_FIELDS
from ofsmc.cli import main
from ofsmc.errors import (
    ConfigError,
    OfsmcError,
)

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


def test_an_adaptive_row_names_the_law_it_ran(reference_table) -> None:
    assert {r["adaptation"] for r in reference_table} == {"gradient"}  # the default, named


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


def test_the_adaptation_laws_multiply_the_adaptive_rows_only(capsys) -> None:
    """--adaptation gradient,composite-log-det: two rows of aofbsmc (each its law, which the
    run used: the rows differ), one of smc (no law); the law is in the cache key."""
    rows = make_rows(["two_link_planar"], ["smc", "aofbsmc"],
                     adaptation=["gradient", "composite-log-det"])
    assert [(r.controller, r.adaptation) for r in rows] == [
        ("smc", None), ("aofbsmc", "gradient"), ("aofbsmc", "composite-log-det")]
    assert len({r.key() for r in rows}) == 3
    code = main(["bench", "--robots", "two_link_planar", "--controllers", "smc,aofbsmc",
                 "--adaptation", "gradient,composite-log-det", "--duration", "0.3", "--noise", "0",
                 "--cache", "none", "--json"])
    assert code == 0
    table = json.loads(capsys.readouterr().out)
    assert [r["adaptation"] for r in table] == [None, "gradient", "composite-log-det"]
    assert table[1]["rms_error"] != table[2]["rms_error"]
    with pytest.raises(ConfigError, match="none of the controllers smc, ct adapts"):
        make_rows(["ur5"], ["smc", "ct"], adaptation=["composite"])
    with pytest.raises(ConfigError, match="'natural' is unknown"):
        make_rows(["ur5"], ["asmc"], adaptation=["natural"])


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


def test_cache_key_follows_the_urdf_content(tmp_path: Path):
    path = urdf_file(tmp_path, TWO_LINK)
    row = make_rows([str(path)], ["smc"], duration=0.05)[0]
    before = row.key()
    assert row.key() == before
    path.write_text(TWO_LINK.replace('<mass value="10" />', '<mass value="11" />', 1))
    assert row.key() != before


@pytest.mark.parametrize("content", ["[]", "{}", '"a string"', "{not json",
                                     '{"robot": "two_link_planar", "controller": "smc", '
                                     '"seed": 0, "status": "interrupted", "diverged": false, '
                                     '"t_end": 0.01, "rms_error": 0, "rms_error_joints": [0]}'])
def test_invalid_cache_files_are_run_again(content, tmp_path: Path, caplog):
    rows = make_rows(["two_link_planar"], ["smc"], duration=0.05)
    cache = RowCache(tmp_path)
    (tmp_path / f"{rows[0].key()}.json").write_text(content)
    with caplog.at_level("WARNING", logger="ofsmc"):
        table = run_rows(rows, cache=cache)
    assert "the row runs again" in caplog.text
    assert table[0]["status"] == "ok" and table[0]["t_end"] == pytest.approx(0.05)
    assert json.loads((tmp_path / f"{rows[0].key()}.json").read_text())["row"]["status"] == "ok"


def test_a_hand_edited_cache_row_is_no_result(tmp_path: Path, caplog):
    rows = make_rows(["two_link_planar"], ["smc"], duration=0.05)
    cache = RowCache(tmp_path)
    first = run_rows(rows, cache=cache)[0]
    path = tmp_path / f"{rows[0].key()}.json"
    stored = json.loads(path.read_text())
    stored["row"]["rms_error"] = 1e-9  # a better number, typed in
    path.write_text(json.dumps(stored))
    with caplog.at_level("WARNING", logger="ofsmc"):
        again = run_rows(rows, cache=cache)[0]
    assert "does not match its digest" in caplog.text
    assert again["rms_error"] == first["rms_error"] != 1e-9


def test_a_cache_folder_below_a_file_is_one_line(tmp_path: Path, capsys):
    (tmp_path / "f").write_text("x")
    code, _, err = cli(["bench", "--robots", "two_link_planar", "--controllers", "smc",
                        "--duration", "0.05", "--cache", str(tmp_path / "f" / "c")], capsys)
    assert code == 2
    assert_one_line_error(err, "cannot make the cache folder")


@pytest.mark.parametrize("address", ["127.0.0.1", "not a url", "tcp://", "tcp://h:99999"])
def test_scheduler_address_is_checked(address, capsys):
    with pytest.raises(ConfigError, match=r"expected \[tcp://\]HOST:PORT"):
        check_address(address)
    code, _, err = cli(["bench", "--robots", "two_link_planar", "--controllers", "smc",
                        "--executor", "dask", "--scheduler", address, "--cache", "none"], capsys)
    assert code == 2
    assert_one_line_error(err, "is not a scheduler address")


def test_a_silent_scheduler_fails_within_the_timeout():
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(8)
    port = server.getsockname()[1]
    accepted = []

    def accept():  # accept TCP and never answer
        while True:
            try:
                accepted.append(server.accept()[0])
            except OSError:
                return

    threading.Thread(target=accept, daemon=True).start()
    t0 = time.perf_counter()
    try:
        with pytest.raises(OfsmcError, match="did not answer within 2 s|cannot reach"):
            run_rows(make_rows(["two_link_planar"], ["smc"], duration=0.05), executor="dask",
                     scheduler=f"tcp://127.0.0.1:{port}", connect_timeout=2.0)
    finally:
        server.close()
    assert time.perf_counter() - t0 < 10


@pytest.mark.parametrize("argv,pattern", [
    (["--plants", "mujoco,mujoco"], "--plants 'mujoco,mujoco': mujoco given twice"),
    (["--plants", ","], "--plants ',': expected comma-separated names, none empty"),
    (["--robots", ""], "--robots '': expected comma-separated names"),
    (["--controllers", "smc,smc"], "smc given twice"),
    (["--noise", "0,0"], "--noise '0,0': 0 given twice"),
])
def test_bench_lists_are_not_empty_nor_repeated(argv, pattern, capsys):
    code, _, err = cli(["bench", "--cache", "none", "--duration", "0.05", *argv], capsys)
    assert code == 2
    assert_one_line_error(err, re.escape(pattern))

