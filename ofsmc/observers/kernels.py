"""Compiled (numba) update of the discrete linear observers (the NumPy form costs ~4 µs)."""

from __future__ import annotations

import math

from numba import njit

__all__ = ["backward_difference", "levant_update", "propagate_and_read", "velocity_source"]


@njit(cache=True)
def propagate_and_read(x, Ad, Bd, e1_held, Fd, f_held, propagate, with_f, q_meas, qd, qd_d,
                       x_out, e1, q_hat, v_hat):
    """One sample of the exact discretization, into the output arrays.

    ``x_out = Ad x + Bd e1_held (+ Fd f_held)`` with ``propagate`` (else ``x``); then, with
    ``x_out = [ê1, ê2]``: ``e1 = q_meas − q_d``, ``q̂ = ê1 + q_d``, ``q̂̇ = ê2 + q̇_d``.
    """
    n2 = x.size
    n = n2 // 2
    for i in range(n2):
        if propagate:
            acc = 0.0
            for j in range(n2):
                acc += Ad[i, j] * x[j]
            for j in range(n):
                acc += Bd[i, j] * e1_held[j]
            if with_f:
                for j in range(n):
                    acc += Fd[i, j] * f_held[j]
            x_out[i] = acc
        else:
            x_out[i] = x[i]
    for i in range(n):
        e1[i] = q_meas[i] - qd[i]
        q_hat[i] = x_out[i] + qd[i]
        v_hat[i] = x_out[n + i] + qd_d[i]


@njit(cache=True)
def backward_difference(q_meas, prev, dt, out):
    """``out = (q_k − q_{k−1}) / dt``, then ``prev ← q_k``."""
    for i in range(q_meas.size):
        out[i] = (q_meas[i] - prev[i]) / dt
        prev[i] = q_meas[i]


@njit(cache=True)
def levant_update(z0, z1, held, k0, k1, h, substeps):
    r"""Levant's differentiator over one sample against the held measurement f, in place:
    ``substeps`` explicit-Euler steps of :math:`\dot z_0 = -k_1 |z_0 - f|^{1/2}
    \mathrm{sgn}(z_0 - f) + z_1`, :math:`\dot z_1 = -k_0\,\mathrm{sgn}(z_0 - f)`."""
    for _ in range(substeps):
        for i in range(z0.size):
            d = z0[i] - held[i]
            sg = 1.0 if d > 0 else (-1.0 if d < 0 else 0.0)
            nz0 = z0[i] + h * (-k1[i] * math.sqrt(abs(d)) * sg + z1[i])
            z1[i] = z1[i] - h * k0[i] * sg
            z0[i] = nz0


@njit(cache=True)
def velocity_source(vel, flags, qm, v, dt, vd0, prev, x, Ad, Bd, held, Fd, f_held, qd, qd_d,
                    z0, z1, lev_k0, lev_k1, lev_h, lev_sub, x_out, e1, qh, vh):
    """One sample of the velocity source ``vel`` (0 measured, 1 backward difference, 2 the
    linear observer (9), 4 the same with its model's acceleration (26), 3 Levant), in place on
    its state, into ``qh, vh``. ``flags[1]`` says the source has seen a sample, ``flags[2]``
    that (26)'s acceleration term is held. The fused loop and the compiled real-time step run
    this same function."""
    n = qm.size
    if vel == 0:
        for i in range(n):
            qh[i] = qm[i]
            vh[i] = v[i]
    elif vel == 1:  # backward difference; the first sample gives the initial velocity
        if flags[1] == 0:
            for i in range(n):
                vh[i] = vd0[i]
                prev[i] = qm[i]
        else:
            backward_difference(qm, prev, dt, vh)
        for i in range(n):
            qh[i] = qm[i]
        flags[1] = 1
    elif vel == 2 or vel == 4:  # linear observer (9) [+ the model's acceleration (26)]
        propagate_and_read(x, Ad, Bd, held, Fd, f_held, flags[1] == 1, flags[2] == 1, qm, qd,
                           qd_d, x_out, e1, qh, vh)
        for i in range(2 * n):
            x[i] = x_out[i]
        for i in range(n):
            held[i] = e1[i]
        flags[1] = 1
    else:  # Levant, Euler substeps against the held measurement
        if flags[1] == 1:
            levant_update(z0, z1, held, lev_k0, lev_k1, lev_h, lev_sub)
        for i in range(n):
            held[i] = qm[i]
            qh[i] = z0[i]
            vh[i] = z1[i]
        flags[1] = 1
