"""JSON output helpers."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = ["as_floats", "json_plain", "json_safe"]


def json_safe(x: Any) -> Any:
    """``x`` with NumPy scalars made plain and non-finite floats made ``None`` (strict JSON)."""
    if isinstance(x, dict):
        return {k: json_safe(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [json_safe(v) for v in x]
    if isinstance(x, np.floating | np.integer):
        return json_safe(x.item())
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def json_plain(x: Any) -> Any:
    """``x`` as plain JSON for ofsmc's files: NumPy values made plain, tuples made lists, and
    non-finite floats written the one way the files use, as the strings ``"inf"``, ``"-inf"``,
    ``"nan"`` (``float()`` reads them back; ``null`` would lose "no limit")."""
    if isinstance(x, dict):
        return {k: json_plain(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [json_plain(v) for v in x]
    if isinstance(x, np.ndarray):
        return json_plain(x.tolist())
    if isinstance(x, np.floating | np.integer | np.bool_):
        return json_plain(x.item())
    if isinstance(x, float) and not math.isfinite(x):
        return str(x)
    return x


def as_floats(values: Any, missing: float = math.inf) -> np.ndarray:
    """A list read from a file (numbers, ``"inf"`` strings, or ``None`` in older files, read as
    ``missing``) as a float array."""
    return np.asarray([missing if v is None else float(v) for v in values], dtype=float)
