r"""Compiled (numba) kernels of the sliding-mode laws' elementwise arithmetic.

The laws are a few dozen operations on vectors of 2–7 joints and ≤ 70 parameters; as NumPy
calls each costs ~0.5 µs of interpreter overhead, so a controller step costs several times the
Pinocchio calls it makes. These kernels do the same arithmetic in one call each. They are the
single implementation of :func:`sat`, the projection (17) and the adaptation step, used by the
classes in :mod:`ofsmc.control.shared` as well as by the fused controller step.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ofsmc.dynamics.tree import cholesky_into
from ofsmc.robot.pseudo_inertia import gradient_matrix, pi_from_pseudo, pseudo_inertia

__all__ = [
    "adaptation_step",
    "adaptation_update",
    "clip_into",
    "mirror_update",
    "projection_rate_into",
    "sat_into",
    "sliding_pre",
    "smc_feedback",
    "smc_torque",
]


@njit(cache=True, inline="always")
def _sat(y: float) -> float:
    if y > 1.0:
        return 1.0
    if y < -1.0:
        return -1.0
    return y


@njit(cache=True, inline="always")
def _proj(theta: float, psi: float, lo: float, hi: float, inv_delta: float) -> float:
    # eq. (17): shrink only the outward rate beyond the box
    if theta > hi and psi > 0.0:
        return psi * (1.0 + (hi - theta) * inv_delta)
    if theta < lo and psi < 0.0:
        return psi * (1.0 + (theta - lo) * inv_delta)
    return psi


@njit(cache=True)
def sat_into(y, out):
    """``out = clip(y, −1, 1)`` (kernels write into ``out``: returning arrays costs more)."""
    for i in range(y.size):
        out[i] = _sat(y[i])


@njit(cache=True)
def clip_into(x, limit, out):
    """``out = clip(x, −limit, limit)`` elementwise."""
    for i in range(x.size):
        v = x[i]
        m = limit[i]
        out[i] = m if v > m else (-m if v < -m else v)


@njit(cache=True)
def projection_rate_into(theta, psi, lo, hi, inv_delta, out):
    """The projected rate (17) of the unprojected ``psi``."""
    for j in range(theta.size):
        out[j] = _proj(theta[j], psi[j], lo[j], hi[j], inv_delta[j])


@njit(cache=True)
def adaptation_step(theta, Y, S, gamma, lo, hi, inv_delta, floor, ceil, dt, project, blocks,
                    gamma_b, out):
    r"""One step of the adaptation law (:func:`adaptation_update`) given Y and S."""
    nv, p = Y.shape
    g = np.empty(p)
    for j in range(p):
        acc = 0.0
        for i in range(nv):
            acc += Y[i, j] * S[i]
        g[j] = acc
    adaptation_update(theta, g, gamma, lo, hi, inv_delta, floor, ceil, dt, project, blocks,
                      gamma_b, out)


@njit(cache=True)
def adaptation_update(theta, g, gamma, lo, hi, inv_delta, floor, ceil, dt, project, blocks,
                      gamma_b, out):
    r"""The adaptation law given :math:`g = Y^T S` (the compiled loop forms it without Y).

    Without ``blocks`` (shape ``(0, 2)``): the gradient law (16)–(17),
    :math:`\hat\theta^+ = \hat\theta + \Delta t\,\mathrm{Proj}(\hat\theta, -\Gamma g)`.
    With ``blocks`` (rows ``(start, size)`` covering θ): the log-det law,
    :func:`mirror_update`."""
    if blocks.shape[0] > 0:
        mirror_update(theta, g, blocks, gamma_b, dt, out)
        return
    for j in range(theta.size):
        psi = -gamma[j] * g[j]
        th = theta[j]
        if project:
            psi = _proj(th, psi, lo[j], hi[j], inv_delta[j])
        th = th + dt * psi
        if project:
            if th < floor[j]:
                th = floor[j]
            elif th > ceil[j]:
                th = ceil[j]
        out[j] = th


#: the log-det law's largest step on a body per sample, ‖γΔt LᵀGL‖_F: a trust region (the
#: natural flow is quadratic in Ĵ, so an unbounded discrete step can escape within a few
#: samples of a large transient); the step stays the exponential map, so still in the cone
MAX_RELATIVE_STEP = 0.01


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
    after scaling and squaring: an even Taylor polynomial of ``e^x`` is > 0 for every real x,
    so the computed matrix is positive definite by the same argument, not only in exact
    arithmetic. A size-1 block is the 1×1 case, ``x⁺ = x exp(−γ Δt x g)`` (the log-barrier of
    x): always > 0. Both are capped to a relative step of :data:`MAX_RELATIVE_STEP` per sample
    (a trust region that keeps the exponential map, hence the cone).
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
        _pseudo(theta, s0, J)
        _grad_matrix(g, s0, G)
        cholesky_into(J, L)
        _congruence(L, G, T1, A, True)  # A = Lᵀ G L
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
        _expm_sym(A, E, T1, T2)
        _congruence(L, E, T1, J, False)  # J⁺ = L E Lᵀ
        for i in range(4):
            for j in range(i + 1, 4):
                x = 0.5 * (J[i, j] + J[j, i])
                J[i, j] = x
                J[j, i] = x
        _unpseudo(J, out, s0)


@njit(cache=True)
def _matmul(X, Y, out):
    n = X.shape[0]
    for i in range(n):
        for j in range(n):
            acc = 0.0
            for k in range(n):
                acc += X[i, k] * Y[k, j]
            out[i, j] = acc


@njit(cache=True)
def _congruence(L, X, tmp, out, inner):
    """``out = Lᵀ X L`` when ``inner``, else ``L X Lᵀ``: ``out = A X Aᵀ`` with ``A = Lᵀ``
    or ``L``."""
    n = L.shape[0]
    for i in range(n):
        for m in range(n):
            acc = 0.0
            for k in range(n):
                acc += (L[k, i] if inner else L[i, k]) * X[k, m]
            tmp[i, m] = acc
    for i in range(n):
        for j in range(n):
            acc = 0.0
            for m in range(n):
                acc += tmp[i, m] * (L[m, j] if inner else L[j, m])
            out[i, j] = acc


@njit(cache=True, inline="always")
def _pseudo(theta, s0, J):
    pseudo_inertia(theta[s0:s0 + 10], J)


@njit(cache=True, inline="always")
def _grad_matrix(g, s0, G):
    gradient_matrix(g[s0:s0 + 10], G)


@njit(cache=True, inline="always")
def _unpseudo(J, out, s0):
    pi_from_pseudo(J, out[s0:s0 + 10])


@njit(cache=True)
def _expm_sym(A, E, term, tmp):
    """``E = exp(A)`` of a small symmetric A: scaling and squaring around an even-degree
    Taylor polynomial (positive definite for every symmetric A, see :func:`mirror_update`)."""
    n = A.shape[0]
    norm = 0.0
    for i in range(n):
        for j in range(n):
            norm += A[i, j] * A[i, j]
    norm = math.sqrt(norm)
    squarings = 0
    while norm > 0.125:  # then 12 terms at most reach 1e-19
        norm *= 0.5
        squarings += 1
    scale = 0.5 ** squarings
    for i in range(n):
        for j in range(n):
            E[i, j] = 1.0 if i == j else 0.0
            term[i, j] = E[i, j]
    k = 1
    while True:  # terms until they no longer count, ending on an even degree
        _matmul(term, A, tmp)
        big = 0.0
        for i in range(n):
            for j in range(n):
                x = tmp[i, j] * (scale / k)
                term[i, j] = x
                E[i, j] += x
                big = max(big, abs(x))
        if k % 2 == 0 and (big < 1e-18 or k >= 16):
            break
        k += 1
    for _ in range(squarings):
        _matmul(E, E, tmp)
        for i in range(n):
            for j in range(n):
                E[i, j] = tmp[i, j]


@njit(cache=True)
def sliding_pre(q, v, qd, qd_d, qdd_d, lam, S, vr, ar, w1, w2):
    r""":math:`S = e_2 + \lambda e_1`, :math:`\dot q_r = \dot q_d - \lambda e_1`,
    :math:`\ddot q_r = \ddot q_d - \lambda e_2`, and the regressor's polarization velocities
    :math:`w_2 = (v - \dot q_r)/2 = S/2`, :math:`w_1 = \dot q_r + S/2 = (v + \dot q_r)/2`."""
    for i in range(q.size):
        e1 = q[i] - qd[i]
        e2 = v[i] - qd_d[i]
        s = e2 + lam[i] * e1
        r = qd_d[i] - lam[i] * e1
        S[i] = s
        vr[i] = r
        ar[i] = qdd_d[i] - lam[i] * e2
        w2[i] = 0.5 * s
        w1[i] = r + 0.5 * s


@njit(cache=True)
def smc_torque(Y, theta, known, S, kfb, ksw, inv_phi, out):
    r""":math:`\tau = Y\hat\theta + \text{known} - \mathcal K S - K\,\mathrm{sat}(S/\phi)`."""
    nv, p = Y.shape
    for i in range(nv):
        acc = known[i]
        for j in range(p):
            acc += Y[i, j] * theta[j]
        out[i] = acc
    smc_feedback(out, S, kfb, ksw, inv_phi, out)


@njit(cache=True)
def smc_feedback(model_torque, S, kfb, ksw, inv_phi, out):
    r"""Eq. (3)/(15) given the model torque :math:`Y\hat\theta + \text{known}`:
    :math:`\tau = Y\hat\theta + \text{known} - \mathcal K S - K\,\mathrm{sat}(S/\phi)`."""
    for i in range(S.size):
        out[i] = model_torque[i] - kfb[i] * S[i] - ksw[i] * _sat(S[i] * inv_phi[i])
