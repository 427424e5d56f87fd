"""The README's Python examples run as written (the encoder read is simulated)."""

from __future__ import annotations

import re
from pathlib import Path

README = Path(__file__).resolve().parents[1] / "README.md"


def test_readme_python_blocks_run(tmp_path, monkeypatch, capsys) -> None:
    text = README.read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, re.S)
    assert len(blocks) >= 3
    code = "\n".join(blocks)
    placeholder = "q_measured = ...                        # your encoders [rad]"
    assert placeholder in code
    code = code.replace(placeholder, "q_measured = np.zeros(2)")
    monkeypatch.chdir(tmp_path)
    exec(compile(code, str(README), "exec"), {})
    out = capsys.readouterr().out
    assert "(7, 70)" in out and "ok" in out
    assert (tmp_path / "run.npz").is_file()


def test_example_compare_under_noise(tmp_path, capsys) -> None:
    import runpy

    ns = runpy.run_path(str(README.parent / "examples" / "compare_under_noise.py"))
    summary = ns["compare"]("two_link_planar", tmp_path, duration=2.0, html=False)
    assert set(summary) == {"asmc[difference]", "aofbsmc"}
    # the output-feedback controller chatters far less under the same noise
    assert max(summary["aofbsmc"]["chattering"]) < 0.1 * max(
        summary["asmc[difference]"]["chattering"])
    assert (tmp_path / "two_link_planar-aofbsmc.png").is_file()
