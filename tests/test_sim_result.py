"""Result files (:mod:`ofsmc.sim.result`): bad files are clear errors; a file without the
desired trajectory still replays."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from conftest import cli, get_robot

from ofsmc.control import ControllerSpec, make_controller
from ofsmc.errors import (
    ResultFileError,
)
from ofsmc.reference import FilteredSquareWave
from ofsmc.sim import Result, SimConfig, load_result, simulate


def _good_result() -> Result:
    robot = get_robot("two_link_planar", "masses")
    ctl = make_controller(ControllerSpec(name="smc"), robot, FilteredSquareWave(2), 1e-3)
    return simulate(robot, ctl, SimConfig(duration=0.05))


def _rewrite(path: Path, header=None, drop=(), replace=None) -> None:
    arrays = dict(np.load(path))
    if header is not None:
        arrays["__ofsmc__"] = np.frombuffer(json.dumps(header).encode(), dtype=np.uint8)
    for k in drop:
        arrays.pop(k)
    arrays.update(replace or {})
    with open(path, "wb") as fh:
        np.savez(fh, **arrays)


def test_bad_result_files_are_clear_errors(tmp_path: Path):
    npy = tmp_path / "a.npz"
    with open(npy, "wb") as fh:
        np.save(fh, np.zeros(3))
    with pytest.raises(ResultFileError, match="a single NumPy array"):
        load_result(npy)
    path = _good_result().save(tmp_path / "r.npz")
    header = json.loads(bytes(np.load(path)["__ofsmc__"]).decode())
    cases = [
        ({**header, "version": "abc"}, (), None, r"header version 'abc'; expected a whole"),
        ([1, 2], (), None, r"header is a JSON list; expected a JSON object"),
        ({**header, "status": "great"}, (), None, r"status 'great'"),
        (None, (), {"q": np.zeros(50)}, r"signal 'q' has shape \(50,\); expected \(samples"),
        (None, (), {"tau": np.zeros((7, 2))}, r"signal 'tau' has shape \(7, 2\); expected 50"),
    ]
    for i, (hdr, drop, repl, pattern) in enumerate(cases):
        p = tmp_path / f"c{i}.npz"
        p.write_bytes(path.read_bytes())
        _rewrite(p, hdr, drop, repl)
        with pytest.raises(ResultFileError, match=pattern):
            load_result(p)


def test_replay_without_desired_trajectory(tmp_path: Path, capsys):
    path = _good_result().save(tmp_path / "r.npz")
    _rewrite(path, drop=("q_d",))
    code, _, err = cli(["replay", str(path), "--html", str(tmp_path / "r.html")], capsys)
    assert code == 0, err
    assert (tmp_path / "r.html").stat().st_size > 10_000

