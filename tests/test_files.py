"""Output files (:mod:`ofsmc._files`): checked before a long run starts, written atomically
with the umask's mode, no temporary left behind."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import assert_one_line_error, cli

from ofsmc.sim import Result


def test_unwritable_out_is_found_before_simulating(tmp_path: Path, capsys):
    (tmp_path / "afile").write_text("x")
    t0 = time.perf_counter()
    for out, pattern in ((tmp_path, "is a directory"),
                         (tmp_path / "afile" / "run.npz", "is a file, so no folder")):
        code, _, err = cli(["run", "--duration", "5", "--out", str(out)], capsys)
        assert code == 2
        assert_one_line_error(err, pattern)
    code, _, err = cli(["paper", "--out", str(tmp_path / "afile")], capsys)
    assert code == 2
    assert_one_line_error(err, "is a file")
    assert time.perf_counter() - t0 < 30  # nothing was simulated


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_read_only_folder(tmp_path: Path, capsys):  # pragma: no cover - CI runs as root
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    code, _, err = cli(["run", "--out", str(ro / "x.npz")], capsys)
    assert code == 2
    assert_one_line_error(err, "cannot be written")


def test_a_write_killed_midway_leaves_no_tmp_after_the_next(tmp_path: Path):
    """SIGKILL cannot be caught: the writer's temporary file stays until the next write of the
    same file removes it (its name carries the dead writer's pid)."""
    target = tmp_path / "r.npz"
    # the writer blocks on its stdin (never written) until it is killed: no guessed time
    code = ("import sys; from ofsmc._files import atomic_write\n"
            "def slow(fh):\n    fh.write(b'x'); print('writing', flush=True); sys.stdin.read()\n"
            f"atomic_write({str(target)!r}, slow)")
    proc = subprocess.Popen([sys.executable, "-c", code], stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "writing"
    assert len(list(tmp_path.glob(".r.npz.*.tmp"))) == 1
    proc.kill()
    proc.wait(timeout=30)
    from ofsmc._files import atomic_write

    atomic_write(target, b"done")
    assert target.read_bytes() == b"done" and list(tmp_path.glob("*.tmp")) == []


def test_result_files_get_the_umask_mode_and_no_tmp_is_left(tmp_path: Path):
    from ofsmc._files import atomic_write
    from ofsmc.errors import OutputError

    old = os.umask(0o022)
    try:
        path = Result(signals={"t": np.zeros(1), "q": np.zeros((1, 2)),
                               "tau": np.zeros((1, 2))}).save(tmp_path / "r.npz")
        assert (path.stat().st_mode & 0o777) == 0o644

        def broken(fh):
            fh.write(b"half")
            raise OSError(28, "No space left on device")

        with pytest.raises(OutputError, match="No space left"):
            atomic_write(tmp_path / "x.bin", broken)
        assert sorted(p.name for p in tmp_path.iterdir()) == ["r.npz"]
    finally:
        os.umask(old)

