r"""Physically consistent full parameters that survive a wrong prior (Lee, Wensing & Park, TRO
2020): least squares regularized by the log-det divergence of every body's pseudo-inertia to a
prior's,

.. math::

    \min_{x} \; \tfrac12 \|W (A x - y)\|^2 / N
        + λ \Bigl[\sum_b d_ψ(J_b(x) \,\|\, J_b^0)
        + \tfrac12 \sum_j \bigl((x_j - x_j^0) / s_j\bigr)^2\Bigr]

over the full parameters ``x`` (10 per body, then the joint terms: friction, armature) with
``d_ψ(J‖J⁰) = tr(J⁰⁻¹ J) − log det J + log det J⁰ − 4`` (
:func:`~ofsmc.robot.pseudo_inertia.log_det_divergence`) and a Euclidean pull for the joint terms
(scale ``s_j``: the prior's value,
or a floor where it is 0). J is linear in x, ``−log det`` is convex and infinite on the cone's
boundary: the problem is **strictly convex** for λ > 0 on the open set of physical bodies, so
damped Newton along the central path from the prior (which must be physical) converges to
the one minimum, every iterate inside the cone. Directions the data do not see (the
regressor's null space) take the point nearest the prior in the divergence — not the prior
itself — and those the data see follow the data as λ → 0; the prior need not be right.

The weight λ is chosen on held-out data: the solution for each λ of a grid (warm-started from
the larger λ) predicts the held-out torques, and the λ of the smallest held-out residual wins.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from ofsmc._validation import FloatArray
from ofsmc.errors import IdentificationError

__all__ = ["WEIGHT_GRID", "Regularized", "choose_weight", "divergences", "solve_regularized"]

#: the weights λ tried (per unit of the data term's mean squared weighted residual)
WEIGHT_GRID = tuple(10.0 ** k for k in range(2, -9, -1))
#: the central path's step: each stage's weight is the last one's over this
PATH_RATIO = 2.0
#: joint-term scale where the prior's value is 0: viscous [N·m·s/rad], Coulomb [N·m],
#: armature [kg·m²]
JOINT_FLOOR = {"viscous": 0.1, "coulomb": 0.1, "armature": 0.01}


@functools.cache
def _basis() -> FloatArray:
    """``E_k = J(e_k)``, the pseudo-inertia of each unit parameter vector: (10, 4, 4) (made
    once)."""
    from ofsmc.robot.pseudo_inertia import pseudo_inertia

    E = np.zeros((10, 4, 4))
    for k in range(10):
        e = np.zeros(10)
        e[k] = 1.0
        pseudo_inertia(e, E[k])
    return E


def _J(x: FloatArray, nb: int) -> FloatArray:
    return np.einsum("bk,kij->bij", x[: 10 * nb].reshape(nb, 10), _basis())


def divergences(x: FloatArray, prior: FloatArray, nb: int) -> FloatArray:
    """``d_ψ(J_b(x) ‖ J_b(prior))`` per body (``inf`` where x's body is not physical)."""
    J, J0 = _J(x, nb), _J(prior, nb)
    out = np.empty(nb)
    for b in range(nb):
        try:
            L = np.linalg.cholesky(J[b])
            L0 = np.linalg.cholesky(J0[b])
        except np.linalg.LinAlgError:
            out[b] = math.inf
            continue
        X = np.linalg.solve(L0, L)
        out[b] = (2 * np.sum(np.log(np.diag(L0))) - 2 * np.sum(np.log(np.diag(L)))
                  + float(np.sum(X * X)) - 4.0)
    return out


@dataclass
class Regularized:
    """One regularized solution: ``x`` (full parameters and joint terms), the weight, its
    objective's parts and the Newton iterations it took."""

    x: FloatArray
    weight: float
    data: float
    divergence: float
    iterations: int  # Newton steps, every stage of the path
    converged: bool = True


def _value(x, prior, nb, inv0, s) -> float:
    """The bracket's value alone: Σ d_ψ (without its constants) + ½ Σ ((x_j − x⁰_j)/s_j)²;
    ``inf`` when a body of x is not physical."""
    J = _J(x, nb)
    try:
        L = np.linalg.cholesky(J)
    except np.linalg.LinAlgError:
        return math.inf
    logdet = 2.0 * float(np.sum(np.log(np.diagonal(L, axis1=1, axis2=2))))
    d = (x[10 * nb:] - prior[10 * nb:]) / s
    return float(np.sum(inv0 * J)) - logdet + 0.5 * float(d @ d)


def _regularizer(x, prior, nb, inv0, s):
    """``(value, gradient, Hessian)`` of the bracket (:func:`_value`); ``None`` when a body of
    x is not physical. The gradient of d_ψ in π is ``tr((J⁰⁻¹ − J⁻¹) E_k)``, its Hessian
    ``tr(J⁻¹ E_k J⁻¹ E_l)`` (every body at once)."""
    E = _basis()
    n = x.size
    J = _J(x, nb)
    try:
        L = np.linalg.cholesky(J)
    except np.linalg.LinAlgError:
        return None
    Ji = np.linalg.inv(J)
    d = (x[10 * nb:] - prior[10 * nb:]) / s
    val = (float(np.sum(inv0 * J)) - 2.0 * float(np.sum(np.log(np.diagonal(L, axis1=1,
                                                                           axis2=2))))
           + 0.5 * float(d @ d))
    g = np.empty(n)
    g[: 10 * nb] = np.einsum("bij,kji->bk", inv0 - Ji, E).ravel()
    g[10 * nb:] = d / s
    JE = np.einsum("bij,kjl->bkil", Ji, E)  # J⁻¹ E_k per body
    blocks = np.einsum("bkij,blji->bkl", JE, JE)
    Hs = np.zeros((n, n))
    for k in range(nb):
        Hs[10 * k:10 * k + 10, 10 * k:10 * k + 10] = blocks[k]
    Hs[10 * nb:, 10 * nb:] = np.diag(1.0 / (s * s))
    return val, g, Hs


def _max_step(x, step, nb) -> float:
    """The largest t with every ``J(x + t·step) ≻ 0``: ``1/λ_max(−L⁻¹ ΔJ L⁻ᵀ)`` per body
    (``inf`` where the step never leaves the cone)."""
    J, dJ = _J(x, nb), _J(step, nb)
    L = np.linalg.cholesky(J)
    Li = np.linalg.inv(L)
    lam = np.linalg.eigvalsh(-Li @ dJ @ np.swapaxes(Li, 1, 2))[:, -1]
    worst = float(lam.max())
    return math.inf if worst <= 0 else 1.0 / worst


def solve_regularized(H: FloatArray, b: FloatArray, c: float, prior: FloatArray, nb: int,
                      weight: float, start: FloatArray | None = None, scale=None,
                      max_iter: int = 200, start_weight: float | None = None) -> Regularized:
    """The minimum of ``½ xᵀHx − bᵀx + c/2 + λ·regularizer`` (module description) by damped
    Newton, every step inside the cone (a backtracking line search that keeps every J ≻ 0 and
    decreases the objective).

    A small weight makes the divergence a weak barrier beside a data term that may want a
    non-physical body, and damped Newton then crawls along the cone's boundary (its progress
    per step scales with the weight: thousands of steps). So the solution follows the central
    path: from the prior (it must be physical) at a weight as large as the data term there,
    or from ``start`` solved at ``start_weight``, down by ``PATH_RATIO`` per stage, each
    solution starting the next (5–30 Newton steps a stage). ``start`` without
    ``start_weight``: Newton from there directly.

    Raises:
        IdentificationError: the prior is not physical.
    """
    J0 = _J(prior, nb)
    try:
        for j in J0:
            np.linalg.cholesky(j)
        inv0 = np.linalg.inv(J0)
    except np.linalg.LinAlgError:
        bad = [k for k in range(nb) if np.linalg.eigvalsh(J0[k])[0] <= 0]
        raise IdentificationError(
            f"the prior's bodies {bad} are not physical (pseudo-inertia not positive "
            "definite): a log-det prior must be a physical body") from None
    s = np.ones(prior.size - 10 * nb) if scale is None else np.asarray(scale, dtype=float)
    x = np.array(prior if start is None else start, dtype=float)
    steps = 0
    if start is None or start_weight is not None:
        lam = (max(weight, 0.5 * float(x @ H @ x) - float(b @ x) + 0.5 * c, 1.0)
               if start is None else float(start_weight))
        while lam > PATH_RATIO * weight:
            lam /= PATH_RATIO
            stage = solve_regularized(H, b, c, prior, nb, lam, start=x, scale=scale,
                                      max_iter=max_iter)
            x, steps = stage.x, steps + stage.iterations

    def data_term(z):
        return 0.5 * float(z @ H @ z) - float(b @ z) + 0.5 * c

    if _regularizer(x, prior, nb, inv0, s) is None:
        x = np.array(prior, dtype=float)
    f = data_term(x) + weight * _value(x, prior, nb, inv0, s)
    # f is a small difference of large terms (c is the data's θ̂ᵀΣ⁻¹θ̂): its rounding, and the
    # smallest Newton decrement there is, scale with them
    fscale = max(1.0, abs(f), 0.5 * abs(c))
    it, converged = 0, False
    for it in range(1, max_iter + 1):  # noqa: B007
        _, rg, rH = _regularizer(x, prior, nb, inv0, s)
        g = H @ x - b + weight * rg
        step = _newton_step(H, rH, weight, g)
        decrement = -float(g @ step)
        if decrement <= 1e-13 * fscale:
            converged = True
            break
        t = min(1.0, 0.99 * _max_step(x, step, nb))  # stay inside the cone
        while t > 1e-12:
            z = x + t * step
            f_new = data_term(z) + weight * _value(z, prior, nb, inv0, s)
            if f_new <= f - 0.25 * t * decrement:
                break
            t *= 0.5
        else:  # no step improves f in floating point: converged if the decrement is tiny
            converged = decrement <= 1e-9 * fscale
            break
        x, f = z, f_new
    return Regularized(x, weight, data_term(x), float(np.sum(divergences(x, prior, nb))),
                       steps + it, converged)


def _newton_step(H, rH, weight, g):
    """``−(H + λ H_reg)⁻¹ g``, accurate where the data's H is huge in a few directions and 0
    in the others (condition numbers of 1e13 and more): in the coordinates that whiten the
    regularizer's Hessian (``H_reg = L Lᵀ``, positive definite), ``L⁻¹ H L⁻ᵀ = U Λ Uᵀ`` and
    the step is ``−L⁻ᵀ U (Λ + λ)⁻¹ Uᵀ L⁻¹ g``, each eigen-direction solved on its own."""
    import scipy.linalg

    try:
        L = np.linalg.cholesky(rH)
    except np.linalg.LinAlgError:  # a body at the cone's edge: the plainly scaled solve
        K = H + weight * rH
        d = 1.0 / np.sqrt(np.maximum(np.diag(K), 1e-300))
        return -d * np.linalg.lstsq(K * np.outer(d, d), g * d, rcond=None)[0]
    Li_H = scipy.linalg.solve_triangular(L, H, lower=True)
    M = scipy.linalg.solve_triangular(L, Li_H.T, lower=True)
    lam, U = np.linalg.eigh(0.5 * (M + M.T))
    gt = scipy.linalg.solve_triangular(L, g, lower=True)
    st = -U @ ((U.T @ gt) / (np.maximum(lam, 0.0) + weight))
    return scipy.linalg.solve_triangular(L.T, st, lower=False)


def choose_weight(H, b, c, prior, nb, held, scale=None, grid=WEIGHT_GRID, block: int = 10
                  ) -> tuple[Regularized, list[tuple[float, float]]]:
    """The solution of the largest weight (of ``grid``, each solution warm-started from the
    larger weight's) whose held-out loss is within one standard error of the smallest — the
    "one-standard-error rule" (Hastie, Tibshirani & Friedman): a weight the held-out data
    cannot tell from the best keeps more of the prior, where the data see least.

    ``held(x)`` gives the held-out loss per sample (the weighted squared residual summed over
    the joints); the standard error of the difference of two weights' losses comes from the
    means of consecutive ``block``-sample blocks (the samples are correlated over about a
    block). Returns the solution and every ``(weight, held-out RMS)`` tried."""
    runs, start, start_weight = [], None, None
    for lam in sorted(grid, reverse=True):
        sol = solve_regularized(H, b, c, prior, nb, lam, start=start, scale=scale,
                                start_weight=start_weight)
        start, start_weight = sol.x, lam
        runs.append((lam, sol, np.asarray(held(sol.x), dtype=float)))
    best = min(runs, key=lambda r: float(np.mean(r[2])))[2]
    chosen = runs[-1][1]
    for _, sol, loss in runs:  # from the largest weight
        d = loss - best
        n = d.size // block
        if n >= 2:
            means = d[: n * block].reshape(n, block).mean(axis=1)
            se = float(np.std(means, ddof=1) / math.sqrt(n))
        else:
            se = 0.0
        if float(np.mean(d)) <= se:
            chosen = sol
            break
    return chosen, [(lam, float(np.sqrt(np.mean(loss)))) for lam, _, loss in runs]
