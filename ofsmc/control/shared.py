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
                                  self._inv_delta, self._floor, self._ceil, float(dt), True,
                                  NO_BLOCKS, np.zeros(0), out)
        return out


#: the gradient law's (empty) block table
NO_BLOCKS = np.zeros((0, 2), dtype=np.int64)


class GradientAdaptation:
    r"""The adaptation law :math:`\dot{\hat\theta} = \mathrm{Proj}(\hat\theta, -\Gamma Y^T S)`.

    Args:
        gamma: adaptation gain Γ (scalar or per parameter, > 0).
        projection: a :class:`SmoothProjection`, or ``None`` for the plain gradient law.
    """

    law = "gradient"

    def __init__(self, gamma: FloatArray, projection: SmoothProjection | None) -> None:
        self.gamma = np.ascontiguousarray(gamma, dtype=float)
        self.projection = projection
        p = self.gamma.size
        if projection is None:
            inf = np.full(p, np.inf)
            self._box = (-inf, inf, np.ones(p), -inf, inf, False, NO_BLOCKS, np.zeros(0))
        else:
            pr = projection
            self._box = (pr.lower, pr.upper, pr._inv_delta, pr._floor, pr._ceil, True,
                         NO_BLOCKS, np.zeros(0))

    def box(self) -> tuple:
        """``(a, b, 1/δ, a − δ, b + δ, project, blocks, γ_blocks)`` as the compiled law takes
        them (no blocks: the gradient law)."""
        return self._box

    def step(self, theta: FloatArray, Y: FloatArray, S: FloatArray, dt: float) -> FloatArray:
        """One step of the law (a new array; ``theta`` is not modified)."""
        out = np.empty_like(theta)
        kernels.adaptation_step(theta, Y, S, self.gamma, *self._box[:5], dt, *self._box[5:],
                                out)
        return out

    def step_g(self, theta: FloatArray, g: FloatArray, dt: float) -> FloatArray:
        """One step given ``g = Yᵀ S`` (formed without Y, e.g. on the compiled tree)."""
        out = np.empty_like(theta)
        kernels.adaptation_update(theta, np.ascontiguousarray(g, dtype=float), self.gamma,
                                  *self._box[:5], dt, *self._box[5:], out)
        return out

    def start(self, theta0: FloatArray) -> None:
        """Check θ̂(0) for this law (any value suits the gradient law)."""

    def divergence(self, theta: FloatArray, theta_hat: FloatArray) -> FloatArray:
        """The parameter term of V (20): ``½ θ̃ᵀ Γ⁻¹ θ̃`` for each row of ``theta_hat``."""
        err = theta - theta_hat
        return 0.5 * np.sum(err * err / self.gamma, axis=-1)


class LogDetAdaptation(GradientAdaptation):
    r"""The physically consistent law (:func:`~ofsmc.control.kernels.mirror_update`): each
    body's 10 parameters stay inside the cone of positive definite pseudo-inertias, every
    positive scalar (a mass scale, a friction, an armature) stays > 0, at every sample.

    Its gain is one γ per block, scaled from the gradient law's Γ at θ̂(0): the natural law moves
    π at ``γ H⁻¹ g`` (H the Hessian of −log det J), the gradient law at ``Γ g``, and
    ``(H⁻¹)_mm = m̂²``, so ``γ_b = gain · Γ_m / m̂0²`` moves the body's mass ``gain`` times as
    fast as the gradient law does at the start (a scalar block: ``γ = gain · Γ / x̂0²``). The
    default ``gain = 3`` is measured, not derived: on the 20 s exciting runs of panda, ur5 and
    kinova (θ̂(0) = θ/2) it tracks within 7 % of the gradient law or better; 1 tracks up to 65 %
    worse (slower adaptation), 10 made AOFBSMC escape on panda and ur5 before the trust region
    of :data:`~ofsmc.control.kernels.MAX_RELATIVE_STEP` (the natural flow ``Ĵ̇ = −γĴGĴ`` is
    quadratic in Ĵ) and tracks no better with it. Its Lyapunov term is
    ``Σ_b d_ψ(J_b ‖ Ĵ_b) / γ_b`` (:meth:`divergence`).

    Args:
        gamma: Γ per parameter (as for the gradient law).
        blocks: ``(start, size)`` rows covering θ, size 10 (a body) or 1.
    """

    law = "log-det"

    def __init__(self, gamma: FloatArray, blocks: np.ndarray, gain: float = 3.0) -> None:
        super().__init__(gamma, None)
        self.gain = float(gain)
        self.blocks = np.ascontiguousarray(blocks, dtype=np.int64).reshape(-1, 2)
        self.gamma_b = np.ones(self.blocks.shape[0])
        self._set_box()

    def _set_box(self) -> None:
        p = self.gamma.size
        inf = np.full(p, np.inf)
        self._box = (-inf, inf, np.ones(p), -inf, inf, False, self.blocks, self.gamma_b)

    def start(self, theta0: FloatArray) -> None:
        """Check that θ̂(0) is strictly physical and set the γ of each block there.

        Raises:
            ConfigError: a body's pseudo-inertia (or a scalar) at θ̂(0) is not positive.
        """
        from ofsmc.robot.pseudo_inertia import pseudo_inertia

        theta0 = np.asarray(theta0, dtype=float)
        gb = np.empty(self.blocks.shape[0])
        for b, (s0, size) in enumerate(self.blocks):
            gam = self.gamma[s0:s0 + size]
            if size == 1:
                x = theta0[s0]
                if not x > 0:
                    raise ConfigError(
                        f"adaptation law 'log-det' keeps θ̂[{s0}] > 0, but θ̂(0)[{s0}] = {x:g}: "
                        "start from a positive value")
                gb[b] = self.gain * gam[0] / (x * x)
                continue
            J = np.empty((4, 4))
            pseudo_inertia(np.ascontiguousarray(theta0[s0:s0 + size]), J)
            low = float(np.linalg.eigvalsh(J)[0])
            if not low > 0:
                raise ConfigError(
                    f"adaptation law 'log-det' keeps every body's pseudo-inertia positive "
                    f"definite, but at θ̂(0) the body of θ̂[{s0}:{s0 + 10}] has smallest "
                    f"eigenvalue {low:.3g}: start from a physical guess with some extent (e.g. "
                    "a uniform box per link)")
            # (H⁻¹)_mm = m̂0²: gain · Γ_m / m̂0²
            gb[b] = self.gain * gam[0] / float(_hessian_inverse(J)[0, 0])
        self.gamma_b[:] = gb

    def divergence(self, theta: FloatArray, theta_hat: FloatArray) -> FloatArray:
        """``Σ_b d_ψ(J_b ‖ Ĵ_b) / γ_b`` for each row of ``theta_hat`` (inf where an estimate
        is not positive definite)."""
        from ofsmc.robot.pseudo_inertia import divergence_rows

        th = np.atleast_2d(np.asarray(theta_hat, dtype=float))
        out = np.zeros(th.shape[0])
        d = np.empty(th.shape[0])
        for b, (s0, size) in enumerate(self.blocks):
            if size == 1:
                x, xh = theta[s0], th[:, s0]
                with np.errstate(divide="ignore", invalid="ignore"):
                    d = np.where(xh > 0, np.log(xh / x) + x / xh - 1.0, np.inf)
                out += d / self.gamma_b[b]
                continue
            divergence_rows(np.ascontiguousarray(theta[s0:s0 + 10]),
                            np.ascontiguousarray(th[:, s0:s0 + 10]), d)
            out += d / self.gamma_b[b]
        return out if np.ndim(theta_hat) > 1 else out[:1].reshape(())


def pseudo_inertia_matrix() -> FloatArray:
    """The linear map π ↦ vec J(π) as a 16×10 matrix (its transpose is the adjoint)."""
    from ofsmc.robot.pseudo_inertia import pseudo_inertia

    out = np.empty((16, 10))
    X = np.empty((4, 4))
    for k in range(10):
        pseudo_inertia(np.eye(10)[k], X)
        out[:, k] = X.ravel()
    return out


def _hessian_inverse(J: FloatArray) -> FloatArray:
    """``H⁻¹`` (10×10) of π ↦ −log det J(π) at J: ``H = 𝒥ᵀ (J⁻¹ ⊗ J⁻¹) 𝒥``."""
    Jmat = pseudo_inertia_matrix()
    Ji = np.linalg.inv(J)
    H = Jmat.T @ np.kron(Ji, Ji) @ Jmat
    return np.linalg.inv(0.5 * (H + H.T))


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
