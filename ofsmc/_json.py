"""JSON output helpers."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = ["json_safe"]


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
