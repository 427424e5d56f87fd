r"""The adaptation laws, siblings under one small interface (:class:`AdaptationLaw`).

- :class:`GradientAdaptation`: :math:`\dot{\hat\theta} = \mathrm{Proj}(\hat\theta, -\Gamma Y^T S)`
  (16) with the smooth projection (17) (:class:`SmoothProjection`; the paper's + sign is an
  erratum), integrated at the control period.
- :class:`LogDetAdaptation`: the physically consistent law
  (:func:`~ofsmc.control.adaptation.mirror_update`), mirror descent in the log-det geometry
  of each body's pseudo-inertia.

Each law hands over its compiled form, :meth:`~ofsmc.control.AdaptationLaw.compiled`: an
:class:`AdaptArrays`
named tuple (its law code and arrays) that the one compiled control sample
(:mod:`ofsmc.control.sample`) and the Python step both pass to
:func:`~ofsmc.control.adaptation.adaptation_update`.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numba import njit

from ofsmc._validation import FloatArray, require_positive
from ofsmc.dense import cholesky_into, congruence_into, expm_sym_into
from ofsmc.errors import ConfigError
from ofsmc.robot.pseudo_inertia import gradient_matrix, pi_from_pseudo, pseudo_inertia

__all__ = ["GRADIENT", "LOG_DET", "MAX_RELATIVE_STEP", "NO_ADAPTATION", "NO_BLOCKS",
           "AdaptArrays", "AdaptationLaw", "GradientAdaptation", "LogDetAdaptation",
           "SmoothProjection", "adaptation_step", "adaptation_update", "mirror_update",
           "no_adaptation", "projection_rate_into"]

#: the law codes of :class:`AdaptArrays` (defined here only)
NO_ADAPTATION, GRADIENT, LOG_DET = 0, 1, 2
#: the gradient law's (empty) block table
NO_BLOCKS = np.zeros((0, 2), dtype=np.int64)
#: the log-det law's largest step on a body per sample, ‖γΔt LᵀGL‖_F: a trust region (the
#: natural flow is quadratic in Ĵ, so an unbounded discrete step can escape within a few
#: samples of a large transient); the step stays the exponential map, so still in the cone
MAX_RELATIVE_STEP = 0.01


class AdaptArrays(NamedTuple):
    """A law's compiled form. ``law`` is :data:`NO_ADAPTATION`, :data:`GRADIENT` or
    :data:`LOG_DET`; the gradient law reads ``gamma`` and the box ``lo, hi`` (17) with
    ``inv_delta = 1/δ`` and its clip ``floor = a − δ``, ``ceil = b + δ`` (infinite: no
    projection); the log-det law reads ``blocks`` (rows ``(start, size)``) and their
    ``gamma_b``."""

    law: int
    gamma: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    inv_delta: np.ndarray
    floor: np.ndarray
    ceil: np.ndarray
    blocks: np.ndarray
    gamma_b: np.ndarray


def _unbounded(law: int, gamma: np.ndarray, blocks=NO_BLOCKS, gamma_b=None) -> AdaptArrays:
    p = gamma.size
    inf = np.full(p, np.inf)
    return AdaptArrays(law, gamma, -inf, inf.copy(), np.ones(p), -inf, inf.copy(), blocks,
                       np.zeros(0) if gamma_b is None else gamma_b)


def no_adaptation(p: int) -> AdaptArrays:
    """The compiled form of a fixed θ̂ (never read but for its law code)."""
    return _unbounded(NO_ADAPTATION, np.ones(p))


@njit(cache=True, inline="always")
def _proj(theta: float, psi: float, lo: float, hi: float, inv_delta: float) -> float:
    # eq. (17): shrink only the outward rate beyond the box
    if theta > hi and psi > 0.0:
        return psi * (1.0 + (hi - theta) * inv_delta)
    if theta < lo and psi < 0.0:
        return psi * (1.0 + (theta - lo) * inv_delta)
    return psi


@njit(cache=True)
def projection_rate_into(theta, psi, lo, hi, inv_delta, out):
    """The projected rate (17) of the unprojected ``psi``."""
    for j in range(theta.size):
        out[j] = _proj(theta[j], psi[j], lo[j], hi[j], inv_delta[j])


@njit(cache=True)
def update_fields(theta, g, law, gamma, lo, hi, inv_delta, floor, ceil, blocks, gamma_b, dt,
                  out):
    """:func:`~ofsmc.control.adaptation.adaptation_update` with the :class:`AdaptArrays` fields
    spread (how Python calls
    it: entering compiled code with a named tuple costs ~10 µs, with its arrays ~1 µs)."""
    _update(theta, g, law, gamma, lo, hi, inv_delta, floor, ceil, blocks, gamma_b, dt, out)


@njit(cache=False)  # internal: compiled with its caller (see ofsmc._numba_cache)
def _update(theta, g, law, gamma, lo, hi, inv_delta, floor, ceil, blocks, gamma_b, dt, out):
    if law == LOG_DET:
        mirror_update(theta, g, blocks, gamma_b, dt, out)
        return
    for j in range(theta.size):
        psi = -gamma[j] * g[j]
        th = theta[j]
        psi = _proj(th, psi, lo[j], hi[j], inv_delta[j])  # no box: never applies
        th = th + dt * psi
        if th < floor[j]:
            th = floor[j]
        elif th > ceil[j]:
            th = ceil[j]
        out[j] = th


@njit(cache=True, inline="always")
def adaptation_update(theta, g, ad, dt, out):
    r"""One sample of the law ``ad`` (an :class:`AdaptArrays`) given :math:`g = Y^T S` (the
    compiled law forms it without Y): the gradient law (16)–(17),
    :math:`\hat\theta^+ = \hat\theta + \Delta t\,\mathrm{Proj}(\hat\theta, -\Gamma g)` kept in
    ``[a − δ, b + δ]``, or the log-det law (:func:`~ofsmc.control.adaptation.mirror_update`)."""
    _update(theta, g, ad.law, ad.gamma, ad.lo, ad.hi, ad.inv_delta, ad.floor, ad.ceil,
            ad.blocks, ad.gamma_b, dt, out)


@njit(cache=True)
def adaptation_step(theta, Y, S, law, gamma, lo, hi, inv_delta, floor, ceil, blocks, gamma_b,
                    dt, out):
    r"""One sample given Y and S (:math:`g = Y^T S` formed here; fields spread as in
    ``update_fields``)."""
    nv, p = Y.shape
    g = np.empty(p)
    for j in range(p):
        acc = 0.0
        for i in range(nv):
            acc += Y[i, j] * S[i]
        g[j] = acc
    update_fields(theta, g, law, gamma, lo, hi, inv_delta, floor, ceil, blocks, gamma_b, dt,
                  out)


@njit(cache=True)
def mirror_update(theta, g, blocks, gamma_b, dt, out):
    r"""The physically consistent (log-det) adaptation law, one sample.

    Each block of θ is a body's 10 parameters (``size`` 10: ``params="full"`` or ``"payload"``)
    or one positive number (``size`` 1: a mass scale of ``params="masses"``, a friction or an
    armature). Continuous time, the law is mirror descent on the Bregman divergence of
    ψ(J) = −log det J (Lee, Kwon & Park 2018; Wensing & Slotine 2020): with G the gradient
    ``g = Yᵀ S`` written as a matrix on the pseudo-inertia
    (:func:`~ofsmc.robot.pseudo_inertia.gradient_matrix`),

    .. math:: \frac{d}{dt}\nabla\psi(\hat J) = -\gamma G
              \iff \dot{\hat J} = -\gamma \hat J G \hat J,

    so that :math:`\frac{d}{dt} d_\psi(J\|\hat J)/\gamma = -\tilde\pi^T Y^T S` cancels the
    parameter term of :math:`\tfrac12 S^T M S` as in (20). In discrete time the sample is the
    exponential map of the affine-invariant metric,

    .. math:: \hat J^+ = L\,\exp(-\gamma\Delta t\, L^T G L)\,L^T, \qquad \hat J = L L^T,

    (L the Cholesky factor: the same point as :math:`\hat J^{1/2} \exp(\cdot) \hat J^{1/2}`).
    **Why it stays in the cone:** ``LᵀGL`` is symmetric, so its exponential is positive
    definite, and a congruence ``L X Lᵀ`` of a positive definite X by an invertible L is
    positive definite — for any step size. The exponential is an even-degree Taylor polynomial
    after scaling and squaring (:func:`~ofsmc.dense.expm_sym_into`), positive definite by the
    same argument in floating point too, at the trust region's step sizes. A size-1 block is
    the 1×1 case, ``x⁺ = x exp(−γ Δt x g)`` (the log-barrier of x): always > 0. Both are
    capped to a relative step of :data:`~ofsmc.control.adaptation.MAX_RELATIVE_STEP` per sample (a
    trust region that
    keeps the exponential map, hence the cone).
    """
    J, G, L = np.empty((4, 4)), np.empty((4, 4)), np.empty((4, 4))
    A, E, T1, T2 = np.empty((4, 4)), np.empty((4, 4)), np.empty((4, 4)), np.empty((4, 4))
    for b in range(blocks.shape[0]):
        s0, size = blocks[b, 0], blocks[b, 1]
        c = gamma_b[b] * dt
        if size == 1:
            x = theta[s0]
            step = -c * x * g[s0]
            step = max(-MAX_RELATIVE_STEP, min(MAX_RELATIVE_STEP, step))
            out[s0] = x * math.exp(step)
            continue
        pseudo_inertia(theta[s0:s0 + 10], J)
        gradient_matrix(g[s0:s0 + 10], G)
        cholesky_into(J, L)
        congruence_into(L, G, T1, A, True)  # A = Lᵀ G L
        norm = 0.0
        for i in range(4):
            for j in range(4):
                A[i, j] *= -c
                norm += A[i, j] * A[i, j]
        norm = math.sqrt(norm)
        if norm > MAX_RELATIVE_STEP:  # trust region: at most this relative change per sample
            for i in range(4):
                for j in range(4):
                    A[i, j] *= MAX_RELATIVE_STEP / norm
        expm_sym_into(A, E, T1, T2)
        congruence_into(L, E, T1, J, False)  # J⁺ = L E Lᵀ
        for i in range(4):
            for j in range(i + 1, 4):
                x = 0.5 * (J[i, j] + J[j, i])
                J[i, j] = x
                J[j, i] = x
        pi_from_pseudo(J, out[s0:s0 + 10])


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

    def arrays(self, gamma: FloatArray) -> AdaptArrays:
        """The gradient law's compiled form with gain Γ on this box."""
        d = self.delta
        return AdaptArrays(GRADIENT, np.ascontiguousarray(gamma, dtype=float), self.lower,
                           self.upper, 1.0 / d, self.lower - d, self.upper + d, NO_BLOCKS,
                           np.zeros(0))

    def rate(self, theta: FloatArray, psi: FloatArray) -> FloatArray:
        """The projected rate for the unprojected rate ``psi``."""
        theta = np.ascontiguousarray(theta, dtype=float)
        psi = np.ascontiguousarray(psi, dtype=float)
        out = np.empty_like(psi)
        projection_rate_into(theta, psi, self.lower, self.upper, 1.0 / self.delta, out)
        return out

    def step(self, theta: FloatArray, psi: FloatArray, dt: float) -> FloatArray:
        """One Euler step of ``θ̇ = Proj(θ, Ψ)``, kept in ``[a − δ, b + δ]``: the compiled
        gradient law (:func:`~ofsmc.control.adaptation.adaptation_update` with Γ = 1 and ``g =
        −Ψ``)."""
        theta = np.ascontiguousarray(theta, dtype=float)
        psi = np.ascontiguousarray(psi, dtype=float)
        out = np.empty_like(theta)
        update_fields(theta, -psi, *self.arrays(np.ones(theta.size)), float(dt), out)
        return out


class AdaptationLaw(ABC):
    r"""An adaptation law :math:`\hat\theta^+ = F(\hat\theta, Y^T S, \Delta t)`.

    Attributes:
        gamma: Γ per parameter.
        law: the law's name (``"gradient"``, ``"log-det"``; with a prediction term
            ``"composite"``, ``"composite-log-det"``).
        prediction: the composite laws' :class:`~ofsmc.control.composite.PredictionTerm`
            (``None``: the tracking term alone) — it adds ``−W_fᵀRε`` to ``g = YᵀS``.
    """

    law: str = ""
    geometry: str = ""

    def __init__(self, gamma: FloatArray, prediction=None) -> None:
        self.gamma = np.ascontiguousarray(gamma, dtype=float)
        self.prediction = prediction
        self.law = self.geometry if prediction is None else (
            "composite" if self.geometry == "gradient" else f"composite-{self.geometry}")

    def prediction_form(self, dt: float, identity: bool = False):
        """The prediction term's compiled form at the period ``dt``
        (:data:`~ofsmc.control.composite.NO_PREDICTION` without one); ``identity`` when θ's
        inertial part is π itself."""
        from ofsmc.control.composite import NO_PREDICTION

        return (NO_PREDICTION if self.prediction is None
                else self.prediction.compiled(dt, identity, self.geometry == "gradient"))

    @abstractmethod
    def compiled(self) -> AdaptArrays:
        """The law's compiled form (valid after ``start()``)."""

    def start(self, theta0: FloatArray) -> None:  # noqa: B027 - a law may accept any θ̂(0)
        """Check θ̂(0) for this law (and set what depends on it)."""

    @abstractmethod
    def divergence(self, theta: FloatArray, theta_hat: FloatArray) -> FloatArray:
        """The parameter term of the Lyapunov function V (20) for each row of ``theta_hat``."""

    def step(self, theta: FloatArray, Y: FloatArray, S: FloatArray, dt: float) -> FloatArray:
        """One step of the law given Y and S (a new array; ``theta`` is not modified)."""
        out = np.empty_like(theta)
        adaptation_step(theta, Y, S, *self.compiled(), dt, out)
        return out

    def step_g(self, theta: FloatArray, g: FloatArray, dt: float) -> FloatArray:
        """One step given ``g = Yᵀ S`` (formed without Y, e.g. on the compiled tree)."""
        out = np.empty_like(theta)
        update_fields(theta, np.ascontiguousarray(g, dtype=float), *self.compiled(), dt, out)
        return out


class GradientAdaptation(AdaptationLaw):
    r"""The adaptation law :math:`\dot{\hat\theta} = \mathrm{Proj}(\hat\theta, -\Gamma Y^T S)`.

    Args:
        gamma: adaptation gain Γ (scalar or per parameter, > 0).
        projection: a :class:`SmoothProjection`, or ``None`` for the plain gradient law.
        prediction: a :class:`~ofsmc.control.composite.PredictionTerm` for the composite law.
    """

    geometry = "gradient"

    def __init__(self, gamma: FloatArray, projection: SmoothProjection | None,
                 prediction=None) -> None:
        super().__init__(gamma, prediction)
        self.projection = projection
        self._arrays = (_unbounded(GRADIENT, self.gamma) if projection is None
                        else projection.arrays(self.gamma))

    def compiled(self) -> AdaptArrays:
        return self._arrays

    def divergence(self, theta: FloatArray, theta_hat: FloatArray) -> FloatArray:
        """``½ θ̃ᵀ Γ⁻¹ θ̃`` for each row of ``theta_hat``."""
        err = theta - theta_hat
        return 0.5 * np.sum(err * err / self.gamma, axis=-1)


class LogDetAdaptation(AdaptationLaw):
    r"""The physically consistent law (:func:`~ofsmc.control.adaptation.mirror_update`): each
    body's 10 parameters stay
    inside the cone of positive definite pseudo-inertias, every positive scalar (a mass scale,
    a friction, an armature) stays > 0, at every sample.

    Its gain is one γ per block, scaled from the gradient law's Γ at θ̂(0): the natural law moves
    π at ``γ H⁻¹ g`` (H the Hessian of −log det J), the gradient law at ``Γ g``, and
    ``(H⁻¹)_mm = m̂²``, so ``γ_b = gain · Γ_m / m̂0²`` moves the body's mass ``gain`` times as
    fast as the gradient law does at the start (a scalar block: ``γ = gain · Γ / x̂0²``). The
    default ``gain = 3`` is measured, not derived: on the 20 s exciting runs of panda, ur5 and
    kinova (θ̂(0) = θ/2) it tracks within 7 % of the gradient law or better; 1 tracks up to 65 %
    worse (slower adaptation), 10 made AOFBSMC escape on panda and ur5 before the trust region
    of :data:`~ofsmc.control.adaptation.MAX_RELATIVE_STEP` (the natural flow ``Ĵ̇ = −γĴGĴ`` is
    quadratic in Ĵ) and tracks
    no better with it. Its Lyapunov term is ``Σ_b d_ψ(J_b ‖ Ĵ_b) / γ_b`` (:meth:`divergence`).

    Args:
        gamma: Γ per parameter (as for the gradient law).
        blocks: ``(start, size)`` rows covering θ, size 10 (a body) or 1.
        gain: the rate on each body's mass relative to the gradient law's at θ̂(0).
        prediction: a :class:`~ofsmc.control.composite.PredictionTerm` for the composite
            log-det law (its gradient joins ``YᵀS`` in G before the exponential map).
    """

    geometry = "log-det"

    def __init__(self, gamma: FloatArray, blocks: np.ndarray, gain: float = 3.0,
                 prediction=None) -> None:
        super().__init__(gamma, prediction)
        self.gain = float(gain)
        self.blocks = np.ascontiguousarray(blocks, dtype=np.int64).reshape(-1, 2)
        self.gamma_b = np.ones(self.blocks.shape[0])
        self._arrays = _unbounded(LOG_DET, self.gamma, self.blocks, self.gamma_b)

    def compiled(self) -> AdaptArrays:
        return self._arrays

    def start(self, theta0: FloatArray) -> None:
        """Check that θ̂(0) is strictly physical and set the γ of each block there.

        Raises:
            ConfigError: a body's pseudo-inertia (or a scalar) at θ̂(0) is not positive.
        """
        theta0 = np.asarray(theta0, dtype=float)
        gb = np.empty(self.blocks.shape[0])
        for b, (s0, size) in enumerate(self.blocks):
            gam = self.gamma[s0:s0 + size]
            if size == 1:
                x = theta0[s0]
                if not x > 0:
                    raise ConfigError(
                        f"adaptation law {self.law!r} keeps θ̂[{s0}] > 0, but θ̂(0)[{s0}] = {x:g}: "
                        "start from a positive value")
                gb[b] = self.gain * gam[0] / (x * x)
                continue
            J = np.empty((4, 4))
            pseudo_inertia(np.ascontiguousarray(theta0[s0:s0 + size]), J)
            low = float(np.linalg.eigvalsh(J)[0])
            if not low > 0:
                raise ConfigError(
                    f"adaptation law {self.law!r} keeps every body's pseudo-inertia positive "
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
