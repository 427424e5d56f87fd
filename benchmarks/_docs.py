"""Benchmarks write their tables into the documentation: a page's section between
``<!-- NAME:begin -->`` and ``<!-- NAME:end -->`` is replaced by what the run measured, so the
docs' numbers are a run's, never pasted by hand."""

from __future__ import annotations

import re
from pathlib import Path

DOCS = Path(__file__).resolve().parents[1] / "docs"


def write_section(page: str, name: str, text: str) -> bool:
    """Put ``text`` between the markers ``name`` of ``docs/page``; ``False`` when the page has
    no such markers (the page is left as it is)."""
    path = DOCS / page
    doc = path.read_text()
    pattern = rf"(<!-- {re.escape(name)}:begin -->\n).*?(\n<!-- {re.escape(name)}:end -->)"
    new, n = re.subn(pattern, lambda m: m.group(1) + text.rstrip("\n") + m.group(2), doc,
                     flags=re.S)
    if n:
        path.write_text(new)
    return bool(n)
