"""Compiled (numba) updates of the velocity sources (the NumPy form costs ~4 µs), and their
compiled form: the codes (defined here only), the named tuples of their constants and state,
and :func:`velocity_source`, the one function the compiled control sample calls.

A new velocity source touches its own module (its ``compiled_form``, ``compiled_start`` and
``load_compiled``), this one (its code and branch) and the controllers' registry."""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

__all__ = ["DIFFERENCE", "LEVANT", "LINEAR", "MEASURED", "MODEL_BASED", "VelocityConstants",
           "VelocityState", "backward_difference", "levant_update", "propagate_and_read",
           "velocity_source"]

#: the velocity sources' codes
MEASURED, DIFFERENCE, LINEAR, LEVANT, MODEL_BASED = 0, 1, 2, 3, 4
#: the velocity source's flags (slots of the compiled sample's int state)
STARTED, F_READY = 0, 1


class VelocityConstants(NamedTuple):
    """A velocity source's constants: ``code``; the exact discretization ``Ad, Bd, Fd`` of
    (9)/(26); Levant's gains ``k0, k1``, substep ``h`` and ``substeps``. What a code does not
    read is a zero placeholder. ((26)'s own model, used after the law, is read from the
    sample's buffers only when the code is :data:`MODEL_BASED`.)"""

    code: int
    Ad: np.ndarray
    Bd: np.ndarray
    Fd: np.ndarray
    k0: np.ndarray
    k1: np.ndarray
    h: float
    substeps: int


class VelocityState(NamedTuple):
    """A velocity source's state (views of the sample's state buffer): the observer's ``x =
    [ê1, ê2]``; ``held`` (2n: the held ê1 or measurement, then (26)'s held acceleration);
    the difference's ``prev``; Levant's ``z0, z1``; the initial velocity ``vd0``."""

    x: np.ndarray
    held: np.ndarray
    prev: np.ndarray
    z0: np.ndarray
    z1: np.ndarray
    vd0: np.ndarray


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


@njit(cache=True, inline="always")
def velocity_source(vc, vs, flags, qm, vm, dt, qd, qd_d, x_out, e1, qh, vh):
    """One sample of the velocity source ``vc`` (:class:`VelocityConstants`: its code and
    arrays) in place on its state ``vs`` (:class:`VelocityState`), into ``qh, vh``.
    ``flags[STARTED]`` says the source has seen a sample, ``flags[F_READY]`` that (26)'s
    acceleration term is held (``vs.held[n:]``). The one compiled control sample runs this,
    so the real-time step and the fused loop run the same code."""
    n = qm.size
    code = vc.code
    if code == MEASURED:
        for i in range(n):
            qh[i] = qm[i]
            vh[i] = vm[i]
    elif code == DIFFERENCE:  # the first sample gives the initial velocity
        if flags[STARTED] == 0:
            for i in range(n):
                vh[i] = vs.vd0[i]
                vs.prev[i] = qm[i]
        else:
            backward_difference(qm, vs.prev, dt, vh)
        for i in range(n):
            qh[i] = qm[i]
        flags[STARTED] = 1
    elif code == LINEAR or code == MODEL_BASED:  # (9) [+ the model's acceleration (26)]
        held = vs.held
        propagate_and_read(vs.x, vc.Ad, vc.Bd, held, vc.Fd, held[n:], flags[STARTED] == 1,
                           flags[F_READY] == 1, qm, qd, qd_d, x_out, e1, qh, vh)
        for i in range(2 * n):
            vs.x[i] = x_out[i]
        for i in range(n):
            held[i] = e1[i]
        flags[STARTED] = 1
    else:  # Levant, Euler substeps against the held measurement
        if flags[STARTED] == 1:
            levant_update(vs.z0, vs.z1, vs.held, vc.k0, vc.k1, vc.h, vc.substeps)
        for i in range(n):
            vs.held[i] = qm[i]
            qh[i] = vs.z0[i]
            vh[i] = vs.z1[i]
        flags[STARTED] = 1
