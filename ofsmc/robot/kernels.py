"""Compiled (numba) helpers of the model layer's hot paths."""

from __future__ import annotations

import math

from numba import njit

__all__ = ["all_finite4", "polarization"]


@njit(cache=True)
def polarization(v, v_r, w1, w2):
    """``w1 = (v + v_r)/2``, ``w2 = (v − v_r)/2`` (into ``w1``, ``w2``)."""
    for i in range(v.size):
        w1[i] = 0.5 * (v[i] + v_r[i])
        w2[i] = 0.5 * (v[i] - v_r[i])


@njit(cache=True)
def all_finite4(a, b, c, d):
    """Whether four equal-length vectors hold only finite values."""
    for i in range(a.size):
        if not (math.isfinite(a[i]) and math.isfinite(b[i]) and math.isfinite(c[i])
                and math.isfinite(d[i])):
            return False
    return True
