r"""Compiled (numba) kernels of the sliding-mode laws' elementwise arithmetic.

The laws are a few dozen operations on vectors of 2–7 joints and ≤ 70 parameters; as NumPy
calls each costs ~0.5 µs of interpreter overhead, so a controller step costs several times the
Pinocchio calls it makes. These kernels do the same arithmetic in one call each. They are the
single implementation of ``sat``, the sliding variables and the feedback (3)/(15), used by
the classes in :mod:`ofsmc.control.shared` and by the one compiled control sample
(:mod:`ofsmc.control.sample`); the adaptation laws' kernels are in
:mod:`ofsmc.control.adaptation`.
"""

from __future__ import annotations

from numba import njit

__all__ = [
    "clip_into",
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
def sliding_pre(q, v, qd, qd_d, qdd_d, lam, S, vr, ar):
    r""":math:`S = e_2 + \lambda e_1`, :math:`\dot q_r = \dot q_d - \lambda e_1`,
    :math:`\ddot q_r = \ddot q_d - \lambda e_2`."""
    for i in range(q.size):
        e1 = q[i] - qd[i]
        e2 = v[i] - qd_d[i]
        s = e2 + lam[i] * e1
        r = qd_d[i] - lam[i] * e1
        S[i] = s
        vr[i] = r
        ar[i] = qdd_d[i] - lam[i] * e2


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
