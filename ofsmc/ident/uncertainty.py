r"""Uncertainty of a least-squares or instrumental-variable estimate whose residuals are
correlated in time, and the Durbin–Wu–Hausman test of least squares against IV.

**Why the classical σ is too small here.** ``σ̂² (AᵀA)⁻¹`` holds for independent residuals.
Identification filters q and τ with a zero-phase low-pass at ``f_c`` and keeps ten samples per
cutoff period: neighbouring residuals then share most of their noise (they are correlated over
about ``fs / (2 f_c)`` raw samples, five kept ones), and an unmodelled effect (dry friction near
a velocity reversal) correlates them over longer still. Treating ``N`` correlated rows as
independent shrinks σ by about the square root of the correlation length: 2–3× here.

**What is computed instead** — the heteroscedasticity-and-autocorrelation-consistent (HAC)
sandwich of Newey & West (1987). With the estimate ``θ̂ = B⁻¹ Σ_k Z_kᵀ W y_k`` (``B = Σ_k
Z_kᵀ W A_k``; ``Z = A`` for least squares), its error is ``B⁻¹ Σ_k g_k`` with the per-sample
scores ``g_k = Z_kᵀ W e_k`` (``k`` a sample time; the ``nv`` rows of one time are summed, so
the correlation between joints at one time is kept too), and

.. math::

    \operatorname{Cov} θ̂ = B^{-1} S B^{-T}, \qquad
    S = Γ_0 + \sum_{l=1}^{L} \Bigl(1 - \frac{l}{L+1}\Bigr) (Γ_l + Γ_l^T), \qquad
    Γ_l = \sum_k g_k g_{k-l}^T

(the Bartlett weights keep S positive semi-definite; lags do not cross from one log to the
next). The bandwidth ``L`` is the larger of the filter's correlation length and Andrews's
(1991) plug-in rule for an AR(1) fit of each score, ``L = 1.1447 (α N)^{1/3}``,
``α = 4ρ²/((1-ρ)²(1+ρ)²)`` (pooled over the scores) — so a long correlation the filter does not
explain widens L by itself. The report gives ``σ`` from this, the classical one beside it
(``std_classical``), and the *effective samples*: ``N`` divided by the median variance
inflation ``(σ / σ_classical)²``.

A block bootstrap over trajectory segments would estimate the same S by resampling (and cost
hundreds of solutions); decimating to the filter's bandwidth would discard most of the data and
still leave the friction's longer correlation. The sandwich keeps every sample and costs one
pass over the scores.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ofsmc._validation import FloatArray

__all__ = ["Hausman", "andrews_bandwidth", "hac_covariance", "hausman_test", "scores"]


def scores(Z: FloatArray, w2: FloatArray, e: FloatArray, nv: int) -> FloatArray:
    """Per-sample scores ``g_k = Σ_j Z_{k,j}ᵀ w²_{k,j} e_{k,j}``: ``(N, p)`` from the stacked
    ``(N nv, p)`` instruments (or regressor), the rows' squared weights and residuals."""
    return (Z * (w2 * e)[:, None]).reshape(-1, nv, Z.shape[1]).sum(axis=1)


def andrews_bandwidth(g: FloatArray) -> float:
    """Andrews's (1991) Bartlett bandwidth from AR(1) fits of each score column, pooled
    (each column weighted by its innovation variance, as his rule does)."""
    num = den = 0.0
    for col in g.T:
        x = col - col.mean()
        d = float(x[:-1] @ x[:-1])
        if d <= 0:
            continue
        rho = min(max(float(x[1:] @ x[:-1]) / d, -0.97), 0.97)
        s2 = float(np.mean((x[1:] - rho * x[:-1]) ** 2))
        w = s2 * s2 / (1 - rho) ** 4
        num += 4 * rho * rho * w / ((1 - rho) ** 2 * (1 + rho) ** 2)
        den += w
    alpha = num / den if den > 0 else 0.0
    return 1.1447 * (alpha * g.shape[0]) ** (1.0 / 3.0)


def hac_covariance(B: FloatArray, blocks: list[FloatArray], floor: float = 0.0
                   ) -> tuple[FloatArray, int]:
    """``(B⁻¹ S B⁻ᵀ, L)``: the Newey–West covariance from the scores of each log (``blocks``,
    each ``(N_i, p)``; lags stay within a block), the Bartlett bandwidth ``L`` the larger of
    ``floor`` and :func:`andrews_bandwidth`, at most a quarter of the shortest block."""
    g = np.vstack(blocks)
    shortest = min(b.shape[0] for b in blocks)
    L = int(min(max(math.ceil(floor), math.ceil(andrews_bandwidth(g))), max(0, shortest // 4)))
    S = sum(b.T @ b for b in blocks)
    for lag in range(1, L + 1):
        k = 1.0 - lag / (L + 1.0)
        G = sum(b[lag:].T @ b[:-lag] for b in blocks)
        S = S + k * (G + G.T)
    Binv = np.linalg.inv(B)
    return Binv @ S @ Binv.T, L


@dataclass(frozen=True)
class Hausman:
    """The Durbin–Wu–Hausman test of "least squares is unbiased here" against IV.

    ``statistic = dᵀ (Cov_IV − Cov_LS)⁺ d`` with ``d = θ_IV − θ_LS`` is χ²(``dof``) under the
    hypothesis (``dof`` the rank of the covariance difference); ``biased`` when its
    ``p_value`` is below ``level``."""

    statistic: float
    dof: int
    p_value: float
    level: float = 0.05
    conservative: bool = False

    @property
    def biased(self) -> bool:
        return self.dof > 0 and self.p_value < self.level

    @property
    def verdict(self) -> str:
        if self.dof == 0:
            return "the Hausman test is inconclusive here (no direction to test)"
        form = (" in its conservative form dᵀCov_IV⁻¹d: Cov_IV − Cov_LS is not positive "
                "semi-definite here" if self.conservative else "")
        return (f"least squares is {'' if self.biased else 'not '}biased here (Hausman "
                f"H = {self.statistic:.3g} on {self.dof} degrees of freedom, p = "
                f"{self.p_value:.3g}{' <' if self.biased else ' ≥'} {self.level:g}{form})")

    def as_dict(self) -> dict:
        return {"statistic": self.statistic, "dof": self.dof, "p_value": self.p_value,
                "level": self.level, "biased": self.biased, "conservative": self.conservative,
                "verdict": self.verdict}


def hausman_test(theta_iv: FloatArray, cov_iv: FloatArray, theta_ls: FloatArray,
                 cov_ls: FloatArray, level: float = 0.05) -> Hausman:
    """:class:`Hausman` of two estimates of the same parameters (the pseudo-inverse keeps the
    directions where IV is the less certain, by more than rounding: ``Cov_IV − Cov_LS`` is
    positive semi-definite in theory, not always in a sample)."""
    import scipy.stats

    d = np.asarray(theta_iv) - np.asarray(theta_ls)
    # scale-free: in units of the LS σ, so directions of very different size are comparable
    s = np.sqrt(np.maximum(np.diag(cov_ls), 1e-300))
    V = (cov_iv - cov_ls) / np.outer(s, s)
    V = 0.5 * (V + V.T)
    lam, U = np.linalg.eigh(V)
    big = max(float(np.abs(lam).max()), 1e-300)
    conservative = bool(lam.min() < -1e-6 * big)
    if conservative:
        # in a sample (HAC covariances, a misspecified model) IV can come out the more
        # certain in some directions, where the difference is not a covariance: test with
        # Cov_IV itself, which bounds the difference from above — a smaller H, so a verdict
        # of "biased" still holds
        W = cov_iv / np.outer(s, s)
        lam, U = np.linalg.eigh(0.5 * (W + W.T))
        big = max(float(np.abs(lam).max()), 1e-300)
    keep = lam > 1e-8 * big
    if not np.any(keep):
        return Hausman(0.0, 0, 1.0, level, conservative)
    x = U[:, keep].T @ (d / s)
    stat = float(np.sum(x * x / lam[keep]))
    dof = int(keep.sum())
    return Hausman(stat, dof, float(scipy.stats.chi2.sf(stat, dof)), level, conservative)
