r"""The momentum form's regressors on the compiled tree (composite adaptation's prediction
model; Pinocchio's reference is :mod:`ofsmc.robot.momentum`).

``Y_p(q, q̇)``, the regressor of ``p = M(q) q̇`` (the Slotine–Li regressor ``Y(q, 0, 0, q̇)``
without gravity), and ``Y_h(q, q̇)``, the regressor of ``h = −C(q, q̇)ᵀ q̇ + g(q)``, from one
forward pass (:func:`momentum_regressors_kin`). ``(Cᵀq̇)_i = ∂T/∂q_i`` (the kinetic energy's
gradient: the Christoffel symbols' first and third terms cancel), exactly: with body
velocities ``V_b`` in body frames, joint i moves every body b of its subtree by ``∂V_b/∂q_i =
X_{b←i} (V_i × S_i)`` (motion cross product; ``X_{b←i}`` the motion transform from frame i to
b), so

.. math:: (C^T \dot q)_i = \sum_{b \in \text{subtree}(i)} V_b^T\, I_b\, X_{b←i}(V_i × S_i),

bilinear in the body's inertia — each term's regressor is ``∂/∂π_b ⟨V_b, I(π_b) Z⟩``
(``ofsmc.dynamics.tree._grad_add``). O(n²) per sample.

Joint terms (armature's ``diag(q̇)`` in ``Y_p``, friction's in ``Y_h``) are the caller's.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ofsmc._validation import FloatArray
from ofsmc.dynamics.tree import _cross, _forward, _grad_add, _to_child, joint_transforms

__all__ = ["momentum_regressors", "momentum_regressors_kin", "momentum_regressors_ws"]


@njit(cache=True)
def momentum_regressors_kin(parent, kind, axis, R, P, g, v, Yp, Yh):
    """``Yp``, ``Yh`` (each ``(n, 10 n)``) on precomputed joint transforms, from one forward
    pass: with ``U_{b,i} = X_{b←i} S_i`` (joint i's motion seen from body b) a torque
    ``τ_i = Σ_{b ∈ subtree(i)} ⟨U_{b,i}, f_b⟩``, so ``M q̇``'s row is ``Σ ∂⟨U, I_b V_b⟩`` (no
    velocity products: ``a = q̇``, ``v = 0``), gravity's ``Σ ∂⟨U, I_b A^g_b⟩`` (A^g the
    base's −g carried out), and Cᵀq̇'s ``Σ ∂⟨V_b, I_b Z_{b,i}⟩`` with ``Z = X_{b←i}(V_i × S_i)``
    (module description)."""
    n = parent.size
    momentum_regressors_ws(parent, kind, axis, R, P, g, v, Yp, Yh, np.zeros((7, n, 6)),
                           np.zeros(n), np.zeros(3))


@njit(cache=True, inline="always")
def momentum_regressors_ws(parent, kind, axis, R, P, g, v, Yp, Yh, ws, zeros, no_gravity):
    """:func:`momentum_regressors_kin` on a workspace ``ws`` ``(7, n, 6)`` and the zero
    vectors ``zeros`` ``(n,)``, ``no_gravity`` ``(3,)`` (nothing allocated)."""
    n = parent.size
    V, A, V0, Ag, U, Z = ws[0], ws[1], ws[2], ws[3], ws[4], ws[5]
    inside = ws[6, :, 0]
    _forward(parent, kind, axis, R, P, v, zeros, no_gravity, V, A)
    _forward(parent, kind, axis, R, P, zeros, zeros, g, V0, Ag)
    Yp[:, :] = 0.0
    Yh[:, :] = 0.0
    for i in range(n):
        ax0, ax1, ax2 = axis[i, 0], axis[i, 1], axis[i, 2]
        if kind[i] == 0:  # S = (a, 0): V × S = (ω × a, v × a)
            U[i, 0], U[i, 1], U[i, 2], U[i, 3], U[i, 4], U[i, 5] = ax0, ax1, ax2, 0.0, 0.0, 0.0
            z0, z1, z2 = _cross(V[i, 0], V[i, 1], V[i, 2], ax0, ax1, ax2)
            z3, z4, z5 = _cross(V[i, 3], V[i, 4], V[i, 5], ax0, ax1, ax2)
        else:  # S = (0, a): V × S = (0, ω × a)
            U[i, 0], U[i, 1], U[i, 2], U[i, 3], U[i, 4], U[i, 5] = 0.0, 0.0, 0.0, ax0, ax1, ax2
            z0 = z1 = z2 = 0.0
            z3, z4, z5 = _cross(V[i, 0], V[i, 1], V[i, 2], ax0, ax1, ax2)
        Z[i, 0], Z[i, 1], Z[i, 2], Z[i, 3], Z[i, 4], Z[i, 5] = z0, z1, z2, z3, z4, z5
        inside[:] = 0.0
        inside[i] = 1.0
        for b in range(i, n):
            if b > i:
                p = parent[b]
                if p < 0 or inside[p] == 0.0:
                    continue
                inside[b] = 1.0
                (U[b, 0], U[b, 1], U[b, 2], U[b, 3], U[b, 4], U[b, 5]) = _to_child(
                    R, P, b, U[p, 0], U[p, 1], U[p, 2], U[p, 3], U[p, 4], U[p, 5])
                (Z[b, 0], Z[b, 1], Z[b, 2], Z[b, 3], Z[b, 4], Z[b, 5]) = _to_child(
                    R, P, b, Z[p, 0], Z[p, 1], Z[p, 2], Z[p, 3], Z[p, 4], Z[p, 5])
            u0, u1, u2, u3, u4, u5 = U[b, 0], U[b, 1], U[b, 2], U[b, 3], U[b, 4], U[b, 5]
            _grad_add(Yp[i], b, 1.0, u0, u1, u2, u3, u4, u5, V[b, 0], V[b, 1], V[b, 2],
                      V[b, 3], V[b, 4], V[b, 5])
            _grad_add(Yh[i], b, 1.0, u0, u1, u2, u3, u4, u5, Ag[b, 0], Ag[b, 1], Ag[b, 2],
                      Ag[b, 3], Ag[b, 4], Ag[b, 5])
            _grad_add(Yh[i], b, -1.0, V[b, 0], V[b, 1], V[b, 2], V[b, 3], V[b, 4], V[b, 5],
                      Z[b, 0], Z[b, 1], Z[b, 2], Z[b, 3], Z[b, 4], Z[b, 5])


def momentum_regressors(tree, q, v) -> tuple[FloatArray, FloatArray]:
    """``(Y_p, Y_h)`` of a :class:`~ofsmc.dynamics.tree.CompiledTree` at joint angles ``q`` and
    rates ``v``: ``Y_p π = M(q) q̇`` and ``Y_h π = −C(q, q̇)ᵀ q̇ + g(q)`` (no armature, no
    friction), each ``(n, 10 n)``."""
    n = tree.n
    R, P = np.empty((n, 3, 3)), np.empty((n, 3))
    joint_transforms(tree.parent, tree.kind, tree.axis, tree.rot, tree.pos,
                     np.ascontiguousarray(q, dtype=float), R, P)
    Yp, Yh = np.empty((n, 10 * n)), np.empty((n, 10 * n))
    momentum_regressors_kin(tree.parent, tree.kind, tree.axis, R, P, tree.gravity,
                            np.ascontiguousarray(v, dtype=float), Yp, Yh)
    return Yp, Yh
