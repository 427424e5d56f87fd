"""Compiled (numba) update of the discrete linear observers (the NumPy form costs ~4 µs)."""

from __future__ import annotations

from numba import njit

__all__ = ["propagate_and_read"]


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
