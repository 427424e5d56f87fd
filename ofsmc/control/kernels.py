r"""Compiled (numba) kernels of the sliding-mode laws' elementwise arithmetic.

The laws are a few dozen operations on vectors of 2–7 joints and ≤ 70 parameters; as NumPy
calls each costs ~0.5 µs of interpreter overhead, so a controller step costs several times the
Pinocchio calls it makes. These kernels do the same arithmetic in one call each. They are the
single implementation of :func:`sat`, the projection (17) and the adaptation step, used by the
classes in :mod:`ofsmc.control.shared` as well as by the fused controller step.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = [
    "adaptation_step",
    "adaptation_update",
    "clip_into",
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
def adaptation_step(theta, Y, S, gamma, lo, hi, inv_delta, floor, ceil, dt, project, out):
    r"""One Euler step of :math:`\dot{\hat\theta} = \mathrm{Proj}(\hat\theta, -\Gamma Y^T S)`,
    kept in ``[floor, ceil]`` = ``[a − δ, b + δ]`` when ``project``."""
    nv, p = Y.shape
    g = np.empty(p)
    for j in range(p):
        acc = 0.0
        for i in range(nv):
            acc += Y[i, j] * S[i]
        g[j] = acc
    adaptation_update(theta, g, gamma, lo, hi, inv_delta, floor, ceil, dt, project, out)


@njit(cache=True)
def adaptation_update(theta, g, gamma, lo, hi, inv_delta, floor, ceil, dt, project, out):
    r"""Eqs. (16)–(17) given :math:`g = Y^T S` (the compiled loop forms it without Y):
    :math:`\hat\theta^+ = \hat\theta + \Delta t\,\mathrm{Proj}(\hat\theta, -\Gamma g)`."""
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
