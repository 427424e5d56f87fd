"""meshcat replay: HTML written, opened in headless Chromium, robot drawn, animation playing."""

from __future__ import annotations

import dataclasses
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from conftest import get_robot

from ofsmc.cli import main
from ofsmc.errors import ResultFileError, RobotLoadError
from ofsmc.scenarios import PAPER_SCENARIOS, default_scenario, run_scenario
from ofsmc.sim import Result, load_result
from ofsmc.viz.replay import RecordingViewer, frame_indices, write_html

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
needs_chromium = pytest.mark.skipif(
    CHROMIUM is None and not os.environ.get("CI"),
    reason="Debian's chromium is not installed (.ci/run installs it)")


def screenshot(html: Path, out: Path, budget_ms: int) -> np.ndarray:
    """Load ``html`` in headless Chromium, let ``budget_ms`` of virtual time pass, screenshot."""
    import matplotlib.image

    assert CHROMIUM is not None, "chromium must be installed for this test"
    profile = out.with_suffix(".profile")
    cmd = [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--no-first-run",
           "--disable-background-networking", "--disable-component-update", "--disable-sync",
           f"--user-data-dir={profile}", "--window-size=640,480",
           f"--virtual-time-budget={budget_ms}", f"--screenshot={out}", html.as_uri()]
    subprocess.run(cmd, check=True, capture_output=True, timeout=120)
    return matplotlib.image.imread(out)[..., :3]


def changed(a: np.ndarray, b: np.ndarray) -> float:
    """Fraction of pixels that differ visibly between two screenshots."""
    return float(np.mean(np.abs(a - b).max(axis=2) > 0.1))


@pytest.fixture(scope="module")
def results():
    two = run_scenario(dataclasses.replace(
        PAPER_SCENARIOS["fig4"], sim=dataclasses.replace(PAPER_SCENARIOS["fig4"].sim,
                                                         duration=4.0)))
    scn = default_scenario("panda")
    panda = run_scenario(dataclasses.replace(scn, sim=dataclasses.replace(scn.sim,
                                                                          duration=4.0)))
    return {"two_link_planar": two, "panda": panda}


@needs_chromium
@pytest.mark.parametrize("robot", ["two_link_planar", "panda"])
def test_html_replay_draws_the_robot_and_plays(robot, results, tmp_path: Path) -> None:
    html = write_html(results[robot], tmp_path / f"{robot}.html", fps=20)
    empty = tmp_path / "empty.html"
    empty.write_text(RecordingViewer().html())
    blank = screenshot(empty, tmp_path / "empty.png", 1500)
    early = screenshot(html, tmp_path / "early.png", 1500)
    late = screenshot(html, tmp_path / "late.png", 3500)
    assert changed(early, blank) > 0.002, "the robot is not drawn"
    assert changed(early, late) > 0.0005, "the animation does not play"


def test_downsampling_to_display_rate() -> None:
    t = np.arange(20000) * 1e-3
    idx = frame_indices(t, fps=30.0, speed=1.0)
    assert idx.size == 600 and idx[0] == 0 and idx[-1] <= 19999
    np.testing.assert_allclose(np.diff(idx), 1000 / 30, atol=1)
    assert frame_indices(t, fps=30.0, speed=2.0).size == 300


def test_side_by_side_and_file_size(results, tmp_path: Path, capsys) -> None:
    a = results["two_link_planar"]
    path = tmp_path / "r.npz"
    a.save(path)
    assert main(["replay", str(path), str(path), "--html", str(tmp_path / "two.html"),
                 "--fps", "10"]) == 0
    out = capsys.readouterr().out
    assert "MB" in out and (tmp_path / "two.html").is_file()
    text = (tmp_path / "two.html").read_text()
    assert text.count("handle_command_bytearray") > 10
    assert (tmp_path / "two.html").stat().st_size < 20e6


def test_replay_errors(results, tmp_path: Path) -> None:
    with pytest.raises(ResultFileError, match="result file not found"):
        load_result(tmp_path / "nothing.npz")
    res = results["two_link_planar"]
    lost = Result(signals=res.signals, meta={**res.meta, "robot": "ghost_arm",
                                             "robot_source": str(tmp_path / "gone.urdf")})
    with pytest.raises(RobotLoadError, match="robot 'ghost_arm' cannot be found"):
        write_html(lost, tmp_path / "x.html")


def test_replay_cli_errors(tmp_path: Path, capsys) -> None:
    bad = tmp_path / "bad.npz"
    bad.write_text("not a result")
    assert main(["replay", str(bad), "--html", str(tmp_path / "x.html")]) == 2
    assert "not an ofsmc result file" in capsys.readouterr().err


def test_live_replay_serves_and_prints_the_url(results) -> None:
    from ofsmc.viz.replay import replay_live

    res = results["two_link_planar"]
    short = Result(signals={k: v[:300] for k, v in res.signals.items()}, meta=res.meta)
    urls = []
    viewer = replay_live(short, fps=10, speed=3.0, loops=1, on_url=urls.append)
    assert urls and urls[0].startswith("http://127.0.0.1:")
    proc = getattr(viewer.window, "server_proc", None)
    if proc is not None:
        proc.kill()


def test_several_runs_are_placed_by_their_size_and_labelled(results, tmp_path: Path) -> None:
    """The 2 m two-link arm beside the 0.9 m Panda: each pair 1.2 × the sum of their reaches
    apart (neither hides the other), and each run's label — number, robot, controller — on
    the ground in front of it."""
    from meshcat.servers.tree import find_node

    from ofsmc.viz import replay

    assert replay.run_offsets([0.8, 2.3, 0.5]) == pytest.approx([0.0, 3.72, 7.08])
    assert replay.run_offsets([0.8, 2.3], spacing=2.0) == [0.0, 2.0]
    png = replay.label_png("1: panda · aofbsmc · 4 s")
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    import matplotlib.image

    (tmp_path / "l.png").write_bytes(png)
    pixels = matplotlib.image.imread(tmp_path / "l.png")[..., :3]
    assert (pixels.max(axis=2) < 0.5).mean() > 0.01  # dark text on the white plate
    recorder = RecordingViewer()
    viewer = replay._visualizer(recorder)
    runs = [results["two_link_planar"], results["panda"]]
    replay._build_scene(viewer, runs, ghost=False, spacing=None)
    for i in range(2):
        assert find_node(recorder.tree, ["ofsmc", f"run{i}", "label"]).object is not None
    one = RecordingViewer()
    replay._build_scene(replay._visualizer(one), runs[:1], ghost=False, spacing=None)
    assert "label" not in find_node(one.tree, ["ofsmc", "run0"])


@pytest.mark.parametrize("name", ["two_link_planar", "panda"])
def test_camera_sees_the_whole_swept_volume(name):
    from ofsmc.viz.replay import CAMERA_FOV, camera_pose, swept_points

    robot = get_robot(name, "masses")
    rng = np.random.default_rng(0)
    q = np.array([robot.random_configuration(rng) for _ in range(30)])
    pts = swept_points(robot, q)
    target, position = camera_pose(pts)
    forward = (target - position) / np.linalg.norm(target - position)
    rel = pts - position
    depth = rel @ forward
    assert np.all(depth > 0), "a point is behind the camera"
    off_axis = np.degrees(np.arccos(np.clip(depth / np.linalg.norm(rel, axis=1), -1, 1)))
    assert off_axis.max() < CAMERA_FOV / 2  # inside the vertical field of view's cone
    # and the motion fills a good part of it (not a small corner)
    assert off_axis.max() > 0.5 * CAMERA_FOV / 2


def test_ground_grid_sits_under_the_base():
    from ofsmc.viz.replay import ground_grid

    grid = ground_grid(np.array([-0.2, -0.6, 0.0]), np.array([0.9, 0.6, 1.2]))
    pts = np.asarray(grid.geometry.position, dtype=float).T  # (3, n) → (n, 3)
    assert np.allclose(pts[:, 2], 0.0)
    assert pts[:, 0].min() < -0.2 and pts[:, 0].max() > 0.9
    assert pts[:, 1].min() < -0.6 and pts[:, 1].max() > 0.6

