r"""The pieces every sliding-mode controller here shares, written once.

- :func:`sat`: :math:`\mathrm{sat}(y) = \mathrm{clip}(y, -1, 1)`.
- :func:`sliding_variables`: :math:`S = e_2 + \lambda e_1`, :math:`\dot q_r = \dot q_d - \lambda
  e_1`, :math:`\ddot q_r = \ddot q_d - \lambda e_2` (the paper's "λ ė2" is a typo, SPEC §6).
- :class:`SmoothProjection`: eq. (17).
- :class:`GradientAdaptation`: :math:`\dot{\hat\theta} = \mathrm{Proj}(\hat\theta, -\Gamma Y^T S)`
  (the paper's + sign is an erratum), integrated at the control period.
- :class:`TorqueLimit`: :math:`\tau_i \leftarrow \tau_{\max,i}\,\mathrm{sat}(\tau_i/\tau_{\max,i})`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from ofsmc._validation import FloatArray, require_positive
from ofsmc.control import kernels
from ofsmc.errors import ConfigError

__all__ = [
    "GradientAdaptation",
    "SmoothProjection",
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
    S, vr, ar, w1, w2 = (np.empty(n) for _ in range(5))
    zero = np.zeros(n)
    lam = np.broadcast_to(np.asarray(lam, dtype=float), (n,)).copy()
    # with q = e1, q_d = 0 and v = e2 + q̇_d the kernel's errors are e1 and e2
    kernels.sliding_pre(e1, e2 + qd_d, zero, np.ascontiguousarray(qd_d, dtype=float),
                        np.ascontiguousarray(qdd_d, dtype=float), lam, S, vr, ar, w1, w2)
    return S, vr, ar


@dataclass(frozen=True)
class SmoothProjection:
    r"""Smooth parameter projection (17) on the box ``a ≤ θ ≤ b`` with margin δ.

    .. math::

        \mathrm{Proj}(\hat\theta, \Psi)_i = \begin{cases}
          (1 + (b_i - \hat\theta_i)/\delta)\,\Psi_i & \hat\theta_i > b_i,\ \Psi_i > 0 \\
          (1 + (\hat\theta_i - a_i)/\delta)\,\Psi_i & \hat\theta_i < a_i,\ \Psi_i < 0 \\
          \Psi_i & \text{otherwise}
        \end{cases}

    In continuous time the estimate stays in ``[a − δ, b + δ]``; :meth:`step` also clips to that
    box so that the discrete (Euler) update keeps the property exactly.
    """

    lower: FloatArray
    upper: FloatArray
    delta: float | FloatArray

    def __post_init__(self) -> None:
        lo = np.atleast_1d(np.asarray(self.lower, dtype=float))
        hi = np.atleast_1d(np.asarray(self.upper, dtype=float))
        if lo.shape != hi.shape:
            raise ConfigError(f"projection bounds a {lo.shape} and b {hi.shape} differ in shape")
        if not np.all(lo < hi):
            raise ConfigError(f"projection bounds a={lo} and b={hi} must satisfy a < b")
        require_positive("delta", self.delta)
        object.__setattr__(self, "delta", np.broadcast_to(
            np.asarray(self.delta, dtype=float), lo.shape).copy())
        object.__setattr__(self, "lower", lo)
        object.__setattr__(self, "upper", hi)
        object.__setattr__(self, "_inv_delta", 1.0 / self.delta)
        object.__setattr__(self, "_floor", lo - self.delta)
        object.__setattr__(self, "_ceil", hi + self.delta)

    def rate(self, theta: FloatArray, psi: FloatArray) -> FloatArray:
        """The projected rate for the unprojected rate ``psi``."""
        theta = np.ascontiguousarray(theta, dtype=float)
        psi = np.ascontiguousarray(psi, dtype=float)
        out = np.empty_like(psi)
        kernels.projection_rate_into(theta, psi, self.lower, self.upper, self._inv_delta, out)
        return out

    def step(self, theta: FloatArray, psi: FloatArray, dt: float) -> FloatArray:
        """One Euler step of ``θ̇ = Proj(θ, Ψ)``, kept in ``[a − δ, b + δ]``: the compiled
        update every adaptive controller and the fused loop run
        (:func:`~ofsmc.control.kernels.adaptation_update` with Γ = 1 and ``g = −Ψ``)."""
        theta = np.ascontiguousarray(theta, dtype=float)
        psi = np.ascontiguousarray(psi, dtype=float)
        out = np.empty_like(theta)
        kernels.adaptation_update(theta, -psi, np.ones(theta.size), self.lower, self.upper,
                                  self._inv_delta, self._floor, self._ceil, float(dt), True, out)
        return out


class GradientAdaptation:
    r"""The adaptation law :math:`\dot{\hat\theta} = \mathrm{Proj}(\hat\theta, -\Gamma Y^T S)`.

    Args:
        gamma: adaptation gain Γ (scalar or per parameter, > 0).
        projection: a :class:`SmoothProjection`, or ``None`` for the plain gradient law.
    """

    def __init__(self, gamma: FloatArray, projection: SmoothProjection | None) -> None:
        self.gamma = np.ascontiguousarray(gamma, dtype=float)
        self.projection = projection
        p = self.gamma.size
        if projection is None:
            inf = np.full(p, np.inf)
            self._box = (-inf, inf, np.ones(p), -inf, inf, False)
        else:
            pr = projection
            self._box = (pr.lower, pr.upper, pr._inv_delta, pr._floor, pr._ceil, True)

    def box(self) -> tuple:
        """``(a, b, 1/δ, a − δ, b + δ, project)`` as the compiled law takes them."""
        return self._box

    def step(self, theta: FloatArray, Y: FloatArray, S: FloatArray, dt: float) -> FloatArray:
        """One Euler step of the law (a new array; ``theta`` is not modified)."""
        lo, hi, inv_delta, floor, ceil, project = self._box
        out = np.empty_like(theta)
        kernels.adaptation_step(theta, Y, S, self.gamma, lo, hi, inv_delta, floor, ceil, dt,
                                project, out)
        return out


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
