r"""The composite laws' prediction term, compiled (Slotine & Li, Automatica 1989; SPEC §10).

Through the momentum ``p = M(q) q̇`` the dynamics read ``τ = ṗ − Cᵀq̇ + g``, both linear in θ
with regressors of q and q̇ only (:mod:`ofsmc.dynamics.momentum`). The filter ``W(s) = λ_f/(s +
λ_f)`` removes the acceleration, ``W(s)s = λ_f(1 − W(s))``, so

.. math:: \tau_f = W[\tau] = W_f\theta, \qquad W_f = \lambda_f (Y_p - W[Y_p]) + W[Y_h],
          \qquad \varepsilon = \tau_f - W_f\hat\theta,

and the composite law adds the gradient of ``½ εᵀRε`` to the tracking term:

.. math:: g = Y^T S - W_f^T R\,\varepsilon,

which the gradient law (16)–(17) or the log-det law (
:func:`~ofsmc.control.adaptation.mirror_update`: the prediction gradient joins ``YᵀS`` in G before
the exponential map, so
bodies stay physical) turns into the next θ̂. Without noise ``ε = W_f θ̃``, so V = ½SᵀMS + (the
law's parameter term) gains ``−θ̃ᵀW_fᵀRW_fθ̃ ≤ 0``: the composite laws decrease the same V.

**The gradient law's step is normalized.** An explicit step ``Δt Γ W_fᵀRε`` of the quadratic
``½εᵀRε`` overshoots once ``Δt λ_max(Γ W_fᵀ R W_f) > 2`` (a large ρ: the estimate then
alternates sample to sample and diverges, measured on Panda from ρ ≈ 100); the gradient
geometry divides the prediction term by ``1 + Δt tr(R W_f Γ W_fᵀ)`` — the normalized gradient:
the step multiplies ε by ``I − Δt R W_f Γ W_fᵀ/(1 + Δt tr)``, whose eigenvalues lie in [0, 1)
since λ_max ≤ tr, so a step never increases the prediction error, for any ρ; the factor → 1
as Δt → 0 (the continuous law, and its V, unchanged). (The proximal step, an n × n solve, does
the same exactly, at 2 µs more per sample on Panda.) The log-det law keeps the plain term: its
exponential map is already capped per sample (:data:`~ofsmc.control.adaptation.MAX_RELATIVE_STEP`).

``R = ρ 𝒦⁻¹`` per joint (ρ the config's ``prediction_weight``, 𝒦 the feedback gain): ε weighs
as the velocity error ``𝒦⁻¹ε`` the feedback would leave, so ``W_fᵀRε`` has the units of
``YᵀS`` whatever the arm's scale.

The filter is the reference's (:func:`ofsmc.robot.momentum.filter_sample`): exact for the
torque held over the period, first-order hold for the regressors; the states hold the pending
part ``G = aF + b0 u`` and start consistently at the first sample. Each regressor carries one
more column, the part of p and h no θ carries (π0's, the known armature's).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from ofsmc.dynamics.momentum import momentum_regressors_ws
from ofsmc.robot.params import COULOMB_VELOCITY

__all__ = ["NO_PREDICTION", "Prediction", "PredictionState", "PredictionTerm",
           "PredictionWork", "prediction_gradient", "prediction_torque"]


class Prediction(NamedTuple):
    """The prediction term's compiled form: ``coef = (a, b0, b1, λ_f, identity, normalized)`` —
    the filter's (:func:`~ofsmc.robot.momentum.filter_coefficients`; size 0: no prediction
    term), 1 when θ's inertial columns are π itself (``params="full"``: no compression), 1 for
    the normalized step (the gradient geometry) — and the weight R per joint."""

    coef: np.ndarray
    weight: np.ndarray


#: no prediction term (the gradient and log-det laws)
NO_PREDICTION = Prediction(np.zeros(0), np.zeros(0))


class PredictionState(NamedTuple):
    """The filter's state (part of the sample's transaction): ``gp``, ``gh`` ``(n, p + 1)``,
    ``tau_f`` ``(n,)``, ``ready`` ``(1,)`` (0 before the first sample)."""

    gp: np.ndarray
    gh: np.ndarray
    tau_f: np.ndarray
    ready: np.ndarray


class PredictionWork(NamedTuple):
    """The full regressors ``yfp, yfh`` ``(n, 10 N)``, θ's ``yp, yh``, ``wf`` ``(n, p + 1)``,
    ε ``(n,)``, the regressors' workspace ``mw`` ``(7, n, 6)`` with its zero vectors, and the
    weighted error ``z`` ``(n,)``."""

    yfp: np.ndarray
    yfh: np.ndarray
    yp: np.ndarray
    yh: np.ndarray
    wf: np.ndarray
    eps: np.ndarray
    mw: np.ndarray
    zero: np.ndarray
    nog: np.ndarray
    z: np.ndarray


@njit(cache=True, inline="always")
def _known_column(full_p, full_h, pr, v, yp, yh, p):
    """Column p: the part of p and h no θ carries, ``Y_full π0`` (+ the known armature's
    ``I_a q̇`` in p)."""
    for i in range(v.size):
        kp = pr.arm_known[i] * v[i]
        kh = 0.0
        for j in range(pr.pi0.size):
            x = pr.pi0[j]
            if x != 0.0:
                kp += full_p[i, j] * x
                kh += full_h[i, j] * x
        yp[i, p] = kp
        yh[i, p] = kh


@njit(cache=True, inline="always")
def _regressors_into(kin, g, pr, v, identity, pw, p):
    """θ's ``Y_p, Y_h`` (and the known column) into ``pw.yp, pw.yh``: the full regressors
    written straight into θ's columns when P is the identity (``params="full"``), else into
    ``pw.yfp, pw.yfh`` and compressed by P's columns."""
    parent, kind, axis, R, P = kin
    n, m = v.size, pr.pi0.size
    yp, yh = pw.yp, pw.yh
    if identity:
        momentum_regressors_ws(parent, kind, axis, R, P, g, v, yp[:, :m], yh[:, :m], pw.mw,
                               pw.zero, pw.nog)
        _known_column(yp, yh, pr, v, yp, yh, p)
    else:
        yfp, yfh = pw.yfp, pw.yfh
        momentum_regressors_ws(parent, kind, axis, R, P, g, v, yfp, yfh, pw.mw, pw.zero,
                               pw.nog)
        for c in range(pr.p_in):
            for i in range(n):
                yp[i, c] = 0.0
                yh[i, c] = 0.0
            for e in range(pr.ptr[c], pr.ptr[c + 1]):
                r, x = pr.row[e], pr.val[e]
                for i in range(n):
                    yp[i, c] += x * yfp[i, r]
                    yh[i, c] += x * yfh[i, r]
        _known_column(yfp, yfh, pr, v, yp, yh, p)
    for t_ in range(pr.terms.size):
        for i in range(n):
            c = pr.p_in + t_ * n
            for j in range(n):
                yp[i, c + j] = 0.0
                yh[i, c + j] = 0.0
            if pr.terms[t_] == 0:
                yh[i, c + i] = v[i]
            elif pr.terms[t_] == 1:
                yh[i, c + i] = math.tanh(v[i] / COULOMB_VELOCITY)
            else:
                yp[i, c + i] = v[i]


@njit(cache=True, inline="always")
def prediction_gradient(kin, g, pr, v, theta, pred, st, pw, gamma, dt, grad):
    """Add ``−W_fᵀRε`` to ``grad`` (the module's description) at the joint transforms of
    ``kin`` and the velocity ``v`` (measured or the observer's q̂̇), and advance the filter's
    regressor states; ε into ``pw.eps``. ``pr`` is the law's
    :class:`~ofsmc.control.law.Parameterization`; in the gradient geometry (``coef[5]``) ``Rε``
    is normalized by ``1 + Δt tr(R W_f Γ W_fᵀ)`` (Γ = ``gamma``, Δt = ``dt``)."""
    n, p = v.size, theta.size
    _regressors_into(kin, g, pr, v, pred.coef[4] != 0.0, pw, p)
    yp, yh, wf = pw.yp, pw.yh, pw.wf
    a, b0, b1, lam = pred.coef[0], pred.coef[1], pred.coef[2], pred.coef[3]
    gp, gh = st.gp, st.gh
    if st.ready[0] == 0.0:  # consistent start: F_p = Y_p, F_h = 0, τ_f = 0
        for i in range(n):
            st.tau_f[i] = 0.0
            for c in range(p + 1):
                gp[i, c] = (1.0 - b1) * yp[i, c]
                gh[i, c] = -b1 * yh[i, c]
        st.ready[0] = 1.0
    trace = 0.0  # tr(R W_f Γ W_fᵀ)
    for i in range(n):
        acc = st.tau_f[i]
        row = 0.0
        for c in range(p + 1):
            fp = gp[i, c] + b1 * yp[i, c]
            fh = gh[i, c] + b1 * yh[i, c]
            w = lam * (yp[i, c] - fp) + fh
            wf[i, c] = w
            gp[i, c] = a * fp + b0 * yp[i, c]
            gh[i, c] = a * fh + b0 * yh[i, c]
        for c in range(p):
            acc -= wf[i, c] * theta[c]
            row += gamma[c] * wf[i, c] * wf[i, c]
        pw.eps[i] = acc - wf[i, p]
        trace += pred.weight[i] * row
    scale = 1.0 / (1.0 + dt * trace) if pred.coef[5] != 0.0 else 1.0
    z = pw.z
    for i in range(n):
        z[i] = scale * pred.weight[i] * pw.eps[i]
    for i in range(n):
        for c in range(p):
            grad[c] -= wf[i, c] * z[i]


@njit(cache=True, inline="always")
def prediction_torque(pred, st, tau):
    """The torque filter's state after the sample's applied ``tau`` (held: zero-order)."""
    a = pred.coef[0]
    for i in range(tau.size):
        st.tau_f[i] = a * st.tau_f[i] + (1.0 - a) * tau[i]


class PredictionTerm:
    """The composite laws' prediction term on the Python side: the filter's bandwidth λ_f
    [rad/s] and the weight R per joint (module description); :meth:`compiled` gives its
    :class:`Prediction` at the control period."""

    def __init__(self, bandwidth: float, weight: np.ndarray) -> None:
        self.bandwidth = float(bandwidth)
        self.weight = np.ascontiguousarray(weight, dtype=float)

    def compiled(self, dt: float, identity: bool = False,
                 normalized: bool = False) -> Prediction:
        from ofsmc.robot.momentum import filter_coefficients

        return Prediction(np.array([*filter_coefficients(self.bandwidth, dt), self.bandwidth,
                                    float(identity), float(normalized)]), self.weight)
