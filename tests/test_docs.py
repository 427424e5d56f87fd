"""Snippets that stay true: every ``python`` block of the README and of the documentation site
(``docs/**/*.md``) runs, page by page in order, in a fresh folder; every ``ofsmc`` command of
their ``bash`` blocks parses with ofsmc's own argument parser (the commands themselves — the
paper, sweeps, a robot — are run by the tests of their subcommands); ``text`` blocks are
outputs and synopses. The site's strict build (warnings as errors, every cross-reference
resolved) is ``.ci/run``'s docs step. The examples run too."""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted(p for p in (ROOT / "docs").rglob("*.md")
                                     if not {"_build", "_generated"} & set(p.parts))]
#: pages whose code needs something a test provides: run where that test runs
ELSEWHERE = {"franka.md": "runs against franky-sim in tests/test_franka.py "
                          "(test_the_docs_python_example_runs)"}
#: what a snippet leaves to the reader, and what the test puts there
PLACEHOLDERS = {"q_measured = ...                        # your encoders [rad]":
                "q_measured = np.zeros(2)"}


def blocks(page: Path, lang: str) -> list[str]:
    return re.findall(rf"```{lang}\n(.*?)```", page.read_text(), re.S)


def _name(page: Path) -> str:
    return str(page.relative_to(ROOT))


@pytest.mark.parametrize("page", [p for p in PAGES if blocks(p, "python")], ids=_name)
def test_every_python_block_runs(page: Path, tmp_path, monkeypatch, capsys) -> None:
    if page.name in ELSEWHERE:
        pytest.skip(ELSEWHERE[page.name])
    code = "\n".join(blocks(page, "python"))
    for placeholder, value in PLACEHOLDERS.items():
        code = code.replace(placeholder, value)
    code = code.replace('"models/urdf/', f'"{ROOT}/models/urdf/')  # paths from the repository
    monkeypatch.chdir(tmp_path)
    exec(compile(code, str(page), "exec"), {"__name__": "__docs__"})
    capsys.readouterr()


def test_the_readme_example_prints_what_it_says(tmp_path, monkeypatch, capsys) -> None:
    monkeypatch.chdir(tmp_path)
    exec(compile("\n".join(blocks(ROOT / "README.md", "python")), "README.md", "exec"), {})
    out = capsys.readouterr().out.splitlines()
    assert out[0] == "(7, 70)" and out[1].startswith("ok [")


def _commands(page: Path) -> list[str]:
    found = []
    for block in blocks(page, "bash"):
        for line in block.replace("\\\n", " ").splitlines():
            for part in re.split(r"&&|;|\|", line.split(" #")[0]):
                part = part.strip().rstrip("&").strip()
                if part.startswith("ofsmc "):
                    found.append(part)
    return found


COMMANDS = [(p, c) for p in PAGES for c in _commands(p)]


def test_the_pages_have_commands_to_check() -> None:
    assert len(COMMANDS) >= 10


@pytest.mark.parametrize("page,command", COMMANDS,
                         ids=[f"{_name(p)}:{c[:40]}" for p, c in COMMANDS])
def test_every_ofsmc_command_parses(page: Path, command: str) -> None:
    from ofsmc.cli import get_argument_parser

    argv = shlex.split(command)[1:]
    try:
        get_argument_parser().parse_args(argv)
    except SystemExit as err:  # argparse's way of refusing
        pytest.fail(f"{_name(page)}: `{command}` does not parse (exit {err.code})")


def test_every_page_is_in_the_site() -> None:
    """A page nobody can reach is a page nobody keeps true."""
    index = "\n".join(p.read_text() for p in PAGES[1:])
    for page in PAGES[1:]:
        rel = page.relative_to(ROOT / "docs").with_suffix("").as_posix()
        if rel in ("index",):
            continue
        name = page.with_suffix("").name
        assert re.search(rf"(?m)^{re.escape(name)}$|^{re.escape(rel)}$|\{{include\}} "
                         rf"{re.escape(rel)}\.md", index), f"{rel} is in no toctree"


def test_example_compare_under_noise(tmp_path, capsys) -> None:
    import runpy

    ns = runpy.run_path(str(ROOT / "examples" / "compare_under_noise.py"))
    summary = ns["compare"]("two_link_planar", tmp_path, duration=2.0, html=False)
    assert set(summary) == {"asmc[difference]", "aofbsmc"}
    # the output-feedback controller chatters far less under the same noise
    assert max(summary["aofbsmc"]["chattering"]) < 0.1 * max(
        summary["asmc[difference]"]["chattering"])
    assert (tmp_path / "two_link_planar-aofbsmc.png").is_file()


def _synopses(page: Path) -> list[tuple[str, set[str]]]:
    """``(subcommand, its --options)`` of each ``ofsmc SUB …`` synopsis in the ``text`` blocks
    (continuation lines indented under it included; comments after ``#`` dropped)."""
    found: list[tuple[str, set[str]]] = []
    for block in blocks(page, "text"):
        for line in block.splitlines():
            code = line.split(" #")[0]
            m = re.match(r"ofsmc (\w[\w-]*)", code)
            if m:
                found.append((m.group(1), set()))
            elif not code.startswith(" ") or not found:
                continue
            found[-1][1].update(re.findall(r"(?<![\w-])--[a-z][\w-]*", code))
    return found


SYNOPSES = [(p, sub, opts) for p in PAGES for sub, opts in _synopses(p)]


@pytest.mark.parametrize("page,sub,options", SYNOPSES,
                         ids=[f"{_name(p)}:{s}" for p, s, _ in SYNOPSES])
def test_every_synopsis_names_real_options(page: Path, sub: str, options: set[str]) -> None:
    """The CLI at a glance (README) and the command line page list only options that exist."""
    import argparse

    from ofsmc.cli import get_argument_parser

    subparsers = next(a for a in get_argument_parser()._actions
                      if isinstance(a, argparse._SubParsersAction))
    assert sub in subparsers.choices, f"{_name(page)}: `ofsmc {sub}` is no subcommand"
    known = set(subparsers.choices[sub]._option_string_actions)
    assert options <= known, f"{_name(page)}: ofsmc {sub} has no {sorted(options - known)}"
