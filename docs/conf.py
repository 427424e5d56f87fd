"""Sphinx configuration: the site is built strict (``sphinx-build -W -n``: every warning an
error, every cross-reference resolved); ``.ci/run`` builds it."""

project = "ofsmc"
author = "ofsmc developers"
copyright = "2026, ofsmc developers"
extensions = ["sphinx.ext.autodoc", "sphinx.ext.napoleon", "sphinx.ext.mathjax", "myst_parser"]
source_suffix = {".md": "markdown", ".rst": "restructuredtext"}
root_doc = "index"
# claims.md is included by paper.md (written by ``ofsmc paper``), not a page of its own
exclude_patterns = ["_build", "_generated", "**/runs.json", "paper/claims.md"]
nitpicky = True
# outside ofsmc, with no inventory to link to (the build runs offline)
nitpick_ignore_regex = [(r"py:.*", r"(numpy|np|pinocchio|pin|scipy|matplotlib|meshcat|dask|"
                         r"mujoco|pylibfranka|numba|typing|collections|pathlib|argparse)\b.*"),
                        (r"py:class", r"(ArrayLike|FloatArray|Path|Callable|Iterable|Mapping|"
                         r"Sequence|Any|Iterator|NamedTuple|optional|abc\.ABC)")]
autodoc_typehints = "none"
autodoc_member_order = "bysource"
# no default ``members``: Sphinx would let it override a page's explicit list (each page says
# what it documents)
autodoc_default_options = {"show-inheritance": False}
napoleon_google_docstring = True
napoleon_numpy_docstring = False
napoleon_use_ivar = True
myst_enable_extensions = ["dollarmath", "colon_fence"]
myst_heading_anchors = 3
html_theme = "furo"
html_title = "ofsmc"
suppress_warnings = ["myst.header"]


def _write_internals() -> None:
    """``api/internals.rst``: every module below the packages, with the names of its
    ``__all__`` that its package does not re-export (those are documented on the layer's page,
    which also answers for their module path: autodoc gives them a canonical name)."""
    import importlib
    import pkgutil
    import re
    from pathlib import Path

    import ofsmc

    lines = ["Modules", "=======", "",
             "Each module of the layers, with what its package does not re-export (the rest is",
             "on the layer's page). The equations sit beside their code.", ""]
    for info in sorted(pkgutil.walk_packages(ofsmc.__path__, "ofsmc."), key=lambda i: i.name):
        name = info.name
        parts = name.split(".")
        if info.ispkg or any(p.startswith("_") for p in parts[1:]) or name in (
                "ofsmc.cli", "ofsmc.errors", "ofsmc.reference") or name.endswith("__main__"):
            continue
        module = importlib.import_module(name)
        package = importlib.import_module(".".join(parts[:-1]))
        exported = getattr(package, "__all__", ())
        source = Path(module.__file__).read_text()
        defined = [n for n, obj in vars(module).items() if not n.startswith("_") and (
            (getattr(obj, "__module__", None) == name and callable(obj))
            or re.search(rf"^(\w+\s*,\s*)*{re.escape(n)}\s*(,\s*\w+\s*)*(:[^=\n]*)?=",
                         source, re.M))]
        # a re-exported function or class is documented on the layer's page; a constant
        # only here (autodoc cannot tell a package's imported data from its own)
        own = [n for n in dict.fromkeys([*getattr(module, "__all__", ()), *defined])
               if hasattr(module, n)
               and not (n in exported and getattr(package, n, None) is getattr(module, n)
                        and (callable(getattr(module, n)) or isinstance(getattr(module, n),
                                                                         type)))]
        # what it imports and lists in ``__all__`` is documented where it is defined (the
        # default ``members`` would add it: two descriptions of one object)
        imported = [n for n in getattr(module, "__all__", ()) if n not in defined]
        lines += [f".. automodule:: {name}",
                  f"   :members: {', '.join(own)}" if own else "   :no-members:",
                  "   :undoc-members:" if own else "",
                  f"   :exclude-members: {', '.join(imported)}" if own and imported else "", ""]
    Path(__file__).with_name("api").joinpath("internals.rst").write_text("\n".join(lines))


_write_internals()


def _write_generated() -> None:
    """Tables rendered at build time from the files a run wrote (never pasted): the
    robustness scores from ``robustness/scores.json`` (``ofsmc bench --robustness --charts``)."""
    import json
    from pathlib import Path

    from ofsmc.bench.robustness import scores_markdown

    here = Path(__file__).parent
    out = here / "_generated"
    out.mkdir(exist_ok=True)
    table = json.loads((here / "robustness" / "scores.json").read_text())
    (out / "robustness_scores.md").write_text(scores_markdown(table) + "\n")


_write_generated()


def _no_inline_type(app, what, name, obj, options, lines) -> None:
    """A constant's or attribute's ``#:`` comment is prose: napoleon would read the words before
    its first colon as a type (``#: the plant's integrators, by name: …``)."""
    import re

    if what not in ("attribute", "data", "property") or not lines:
        return
    parts = re.split(r"(:(?:[a-zA-Z0-9]+[\-_.])*[a-zA-Z0-9]+:`.+?`|``.+?``|`.+?`)", lines[0])
    for i in range(0, len(parts), 2):  # the text between roles and literals
        if re.search(r"(?<!:):(?!:)", parts[i]):
            parts[i] = re.sub(r"\s*(?<!:):(?!:)", " —", parts[i], count=1)
            lines[0] = "".join(parts)
            return


def _attribute_names(app, what, name, obj, options, lines) -> None:
    """``a, b: …`` in an Attributes section names two attributes: written ``a/b``, one field
    (a field's name is one word; the comma would make the first a type)."""
    import re

    inside, indent = False, None
    for i, line in enumerate(lines):
        if re.match(r"^\s*Attributes:\s*$", line):
            inside, indent = True, None
            continue
        if inside:
            if line.strip() and indent is None:
                indent = len(line) - len(line.lstrip())
            if line.strip() and len(line) - len(line.lstrip()) < (indent or 0):
                inside = False
                continue
            m = re.match(r"^(\s*)([\w.]+(?:,\s*[\w.]+)+):(\s|$)", line)
            if m and len(m.group(1)) == indent:
                lines[i] = m.group(1) + re.sub(r",\s*", "/", m.group(2)) + line[m.end(2):]


def _absolute_values(app, what, name, obj, options, lines) -> None:
    """``|x|`` in a docstring is an absolute value (ofsmc defines no substitutions)."""
    import re

    bars = re.compile(r"(?<![\\|])\|(?=[^|\s])([^|`]*?[^|\s])\|(?!\|)")
    for i, line in enumerate(lines):
        if "|" in line:
            parts = re.split(r"(``.+?``)", line)  # not inside inline literals
            lines[i] = "".join(p if k % 2 else bars.sub(r"\\|\1\\|", p)
                               for k, p in enumerate(parts))


def setup(app) -> None:
    app.connect("autodoc-process-docstring", _absolute_values, priority=400)
    app.connect("autodoc-process-docstring", _no_inline_type, priority=400)
    app.connect("autodoc-process-docstring", _attribute_names, priority=400)
