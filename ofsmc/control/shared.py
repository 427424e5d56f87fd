r"""The pieces every sliding-mode controller here shares, written once.

- ``sat``: :math:`\mathrm{sat}(y) = \mathrm{clip}(y, -1, 1)`.
- ``sliding_variables``: :math:`S = e_2 + \lambda e_1`, :math:`\dot q_r = \dot q_d - \lambda
  e_1`, :math:`\ddot q_r = \ddot q_d - \lambda e_2` (the paper's "λ ė2" is a typo, SPEC §6).
- the adaptation laws (16)–(17) and log-det: :mod:`ofsmc.control.adaptation`.
- :class:`TorqueLimit`: :math:`\tau_i \leftarrow \tau_{\max,i}\,\mathrm{sat}(\tau_i/\tau_{\max,i})`.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from ofsmc._validation import FloatArray
from ofsmc.control import kernels
from ofsmc.errors import ConfigError

__all__ = [
    "TorqueLimit",
    "sat",
    "sliding_variables",
]


def sat(y: FloatArray) -> FloatArray:
    """Unit saturation, elementwise."""
    y = np.ascontiguousarray(y, dtype=float)
    flat = y.reshape(-1)
    out = np.empty_like(flat)
    kernels.sat_into(flat, out)
    return out.reshape(y.shape)


def sliding_variables(
    e1: FloatArray, e2: FloatArray, lam: FloatArray, qd_d: FloatArray, qdd_d: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``(S, q̇_r, q̈_r)`` for position error ``e1`` [rad] and velocity error ``e2`` [rad/s]
    (the arithmetic of :func:`ofsmc.control.kernels.sliding_pre`, which the controllers call)."""
    e1, e2 = np.ascontiguousarray(e1, dtype=float), np.ascontiguousarray(e2, dtype=float)
    n = e1.size
    S, vr, ar = (np.empty(n) for _ in range(3))
    zero = np.zeros(n)
    lam = np.broadcast_to(np.asarray(lam, dtype=float), (n,)).copy()
    # with q = e1, q_d = 0 and v = e2 + q̇_d the kernel's errors are e1 and e2
    kernels.sliding_pre(e1, e2 + qd_d, zero, np.ascontiguousarray(qd_d, dtype=float),
                        np.ascontiguousarray(qdd_d, dtype=float), lam, S, vr, ar)
    return S, vr, ar


class TorqueLimit:
    """Symmetric torque saturation ``|τ_i| ≤ τ_max,i`` (infinite entries never saturate)."""

    def __init__(self, tau_max: ArrayLike, nv: int) -> None:
        arr = np.asarray(tau_max, dtype=float)
        if arr.ndim == 0:
            arr = np.full(nv, float(arr))
        if arr.shape != (nv,):
            raise ConfigError(f"tau_max: expected a scalar or shape ({nv},) but found {arr.shape}")
        if not np.all(arr > 0):  # also rejects NaN
            raise ConfigError(f"tau_max={arr} must be > 0 (inf for no limit)")
        self.tau_max = arr
        self.active = bool(np.any(np.isfinite(arr)))

    def apply(self, tau: FloatArray) -> FloatArray:
        if not self.active:
            return tau
        out = np.empty_like(tau)
        kernels.clip_into(tau, self.tau_max, out)
        return out
