"""Compiled (numba) stage arithmetic of the plant's integrators (RK4, the explicit midpoint
rule, semi-implicit Euler), shared by the Pinocchio path (accelerations from ``pin.aba``) and
the fused loop (from the compiled articulated-body pass): the same arithmetic on both.

Outputs are written into arrays the caller allocates: returning new arrays from a kernel costs
more than allocating them in NumPy.
"""

from __future__ import annotations

import math

from numba import njit

__all__ = ["INTEGRATORS", "combine", "euler_update", "midpoint_update", "stage"]

#: the plant's integrators, by name: (accelerations per step, order); code = position
INTEGRATORS = {"rk4": (4, 4), "rk2": (2, 2), "euler": (1, 1)}


@njit(cache=True)
def stage(q, v, vk, ak, c, qo, vo):
    """``qo, vo = q + c·vk, v + c·ak``: the state at which the next RK4 stage is evaluated."""
    for i in range(q.size):
        qo[i] = q[i] + c * vk[i]
        vo[i] = v[i] + c * ak[i]


@njit(cache=True)
def combine(q, v, v2, v3, v4, a1, a2, a3, a4, h, qo, vo):
    """The RK4 update of ``(q, v)`` from the four stages (stage velocities v, v2, v3, v4)."""
    h6 = h / 6.0
    for i in range(q.size):
        qo[i] = q[i] + h6 * (v[i] + 2.0 * (v2[i] + v3[i]) + v4[i])
        vo[i] = v[i] + h6 * (a1[i] + 2.0 * (a2[i] + a3[i]) + a4[i])


@njit(cache=True)
def midpoint_update(q, v, v2, a2, h, qo, vo):
    """The explicit midpoint rule (RK2) from its midpoint stage ``(v2, a2)`` (at
    :func:`stage` ``(q, v, v, a1, h/2)``): ``qo, vo = q + h·v2, v + h·a2``."""
    for i in range(q.size):
        qo[i] = q[i] + h * v2[i]
        vo[i] = v[i] + h * a2[i]


@njit(cache=True)
def euler_update(q, v, a1, h, qo, vo):
    """Semi-implicit (symplectic) Euler, MuJoCo's default: ``vo = v + h·a1``, then ``qo = q +
    h·vo`` with the new velocity."""
    for i in range(q.size):
        vo[i] = v[i] + h * a1[i]
        qo[i] = q[i] + h * vo[i]


@njit(cache=True)
def minus_friction(tau, v, damping, coulomb, v_scale, out):
    """``out = τ − F_v v − F_c tanh(v / v_scale)``: the torque left after joint friction."""
    for i in range(tau.size):
        out[i] = tau[i] - damping[i] * v[i] - coulomb[i] * math.tanh(v[i] / v_scale)
