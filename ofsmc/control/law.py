r"""The sliding-mode laws (3), (15)–(17), (8), (21)–(22) as one compiled function on the compiled
dynamics: what the fused loop runs at every sample and what :meth:`Controller.step
<ofsmc.control.Controller.step>` runs when the robot's tree compiles.

.. math::

    S = e_2 + \lambda e_1,\quad \dot q_r = \dot q_d - \lambda e_1,\quad
    \ddot q_r = \ddot q_d - \lambda e_2,\qquad
    \tau = Y\hat\theta + \text{known} - \mathcal K S - K\,\mathrm{sat}(S/\phi),\qquad
    \hat\theta^+ = \hat\theta + \Delta t\,\mathrm{Proj}(\hat\theta, -\Gamma Y^T S),

with :math:`Y\hat\theta + \text{known} = M(\hat\pi) \ddot q_r + C(\hat\pi; q, \dot q)\dot q_r +
g(\hat\pi)` for :math:`\hat\pi = \pi_0 + P\hat\theta` (plus the joint terms' columns), and
:math:`Y^T S = P^T Y_{\text{full}}^T S` from the same two forward passes
(:func:`ofsmc.dynamics.tree.slotine_li_and_gradient_ws`): Y is never formed.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ofsmc.control.kernels import adaptation_update, sliding_pre, smc_feedback
from ofsmc.dynamics import tree as T
from ofsmc.robot.params import COULOMB_VELOCITY

__all__ = ["CompiledLaw", "compiled_law", "compressed_columns", "sliding_law", "sliding_law_at"]

#: the joint terms of θ, in the compiled law's codes
TERM_CODES = {"viscous": 0, "coulomb": 1, "armature": 2}


def compressed_columns(P: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """P in compressed columns: ``(ptr, row, value)`` of its nonzeros (masses, payload and
    full are selections or scalings of π's entries: a handful per column)."""
    ptr, rows, vals = [0], [], []
    for c in range(P.shape[1]):
        nz = np.flatnonzero(P[:, c])
        rows.extend(nz.tolist())
        vals.extend(P[nz, c].tolist())
        ptr.append(len(rows))
    return (np.array(ptr, dtype=np.int64), np.array(rows, dtype=np.int64),
            np.array(vals, dtype=float))


class CompiledLaw:
    """The arrays :func:`sliding_law_at` takes for one controller's robot and adaptation."""

    def __init__(self, robot, adaptation) -> None:
        tree = robot.compiled_tree()
        par = robot.parameterization
        p = par.size
        self.tree = (tree.parent, tree.kind, tree.axis, tree.rot, tree.pos, tree.gravity)
        known = robot.known_armature()
        self.param = (*compressed_columns(np.ascontiguousarray(par.P[:, :par.inertial_size])),
                      np.ascontiguousarray(par.pi0, dtype=float), int(par.inertial_size),
                      np.array([TERM_CODES[t] for t in par.joint_terms], dtype=np.int64),
                      np.zeros(robot.nv) if known is None else known)
        self.adaptive = adaptation is not None
        if self.adaptive:
            lo, hi, inv_delta, floor, ceil, project, blocks, gamma_b = adaptation.box()
            self.box = (adaptation.gamma, lo, hi, inv_delta, floor, ceil, bool(project),
                        blocks, gamma_b)
        else:
            self.box = no_adaptation_box(p)


def no_adaptation_box(p: int) -> tuple:
    """The adaptation arguments of a law without adaptation (never read)."""
    from ofsmc.control.shared import NO_BLOCKS

    one = np.ones(p)
    return (one, -one, one, one, -one, one, False, NO_BLOCKS, np.zeros(0))


def compiled_law(robot, adaptation) -> CompiledLaw | None:
    """The compiled law for ``robot``, or ``None`` when its tree does not compile."""
    from ofsmc.dynamics import TreeUnsupported

    try:
        return CompiledLaw(robot, adaptation)
    except TreeUnsupported:
        return None


@njit(cache=True)
def sliding_law(parent, kind, axis, R, Pm, g, qu, vh, qd, qd_d, qdd_d, lam, kfb, ksw, inv_phi,
                p_ptr, p_row, p_val, pi0, p_in, terms, arm_known, theta, adaptive, gamma, lo, hi,
                inv_delta, floor, ceil, project, blocks, gamma_b, dt, S, tau_cmd, new_theta, vr,
                ar, w1, w2, pi_hat, model_tau, gfull, grad, Vw, Aw, Fw, Xw, ww, tw, zero, nog):
    """One sample of the law on joint transforms ``R, Pm`` at the measured q: writes S, the
    torque before saturation and (when ``adaptive``) the next θ̂ into ``new_theta``."""
    n = qu.size
    nterm = terms.size
    sliding_pre(qu, vh, qd, qd_d, qdd_d, lam, S, vr, ar, w1, w2)
    for j in range(pi0.size):
        pi_hat[j] = pi0[j]
    for c in range(p_in):
        th = theta[c]
        for e in range(p_ptr[c], p_ptr[c + 1]):
            pi_hat[p_row[e]] += p_val[e] * th
    if adaptive:  # the torque and Y_fullᵀ S from the same two forward passes
        T.slotine_li_and_gradient_ws(parent, kind, axis, R, Pm, pi_hat, g, vh, vr, ar, S,
                                     model_tau, gfull, Vw, Aw, Fw, Xw, ww, tw, zero, nog)
    else:
        T.slotine_li_ws(parent, kind, axis, R, Pm, pi_hat, g, vh, vr, ar, model_tau, Vw, Aw,
                        Fw, ww, tw)
    for t_ in range(nterm):
        for i in range(n):
            th = theta[p_in + t_ * n + i]
            if terms[t_] == 0:
                model_tau[i] += th * vh[i]
            elif terms[t_] == 1:
                model_tau[i] += th * math.tanh(vh[i] / COULOMB_VELOCITY)
            else:
                model_tau[i] += th * ar[i]
    for i in range(n):
        model_tau[i] += arm_known[i] * ar[i]
    smc_feedback(model_tau, S, kfb, ksw, inv_phi, tau_cmd)
    if not adaptive:
        return
    for c in range(p_in):
        acc = 0.0
        for e in range(p_ptr[c], p_ptr[c + 1]):
            acc += p_val[e] * gfull[p_row[e]]
        grad[c] = acc
    for t_ in range(nterm):
        for i in range(n):
            if terms[t_] == 0:
                xx = vh[i]
            elif terms[t_] == 1:
                xx = math.tanh(vh[i] / COULOMB_VELOCITY)
            else:
                xx = ar[i]
            grad[p_in + t_ * n + i] = xx * S[i]
    adaptation_update(theta, grad, gamma, lo, hi, inv_delta, floor, ceil, dt, project, blocks,
                      gamma_b, new_theta)


@njit(cache=True)
def sliding_law_at(parent, kind, axis, rot, pos, g, qm, qu, vh, qd, qd_d, qdd_d, lam, kfb, ksw,
                   inv_phi, p_ptr, p_row, p_val, pi0, p_in, terms, arm_known, theta, adaptive,
                   gamma, lo, hi, inv_delta, floor, ceil, project, blocks, gamma_b, dt, S,
                   tau_cmd, new_theta):
    """:func:`sliding_law` at the measured position ``qm`` with its own workspace (the
    real-time step's entry point)."""
    n = qm.size
    R, Pm = np.empty((n, 3, 3)), np.empty((n, 3))
    T.joint_transforms(parent, kind, axis, rot, pos, qm, R, Pm)
    sliding_law(parent, kind, axis, R, Pm, g, qu, vh, qd, qd_d, qdd_d, lam, kfb, ksw, inv_phi,
                p_ptr, p_row, p_val, pi0, p_in, terms, arm_known, theta, adaptive, gamma, lo, hi,
                inv_delta, floor, ceil, project, blocks, gamma_b, dt, S, tau_cmd, new_theta,
                np.empty(n),
                np.empty(n), np.empty(n), np.empty(n), np.empty(pi0.size), np.empty(n),
                np.empty(pi0.size), np.empty(theta.size), np.empty((n, 6)), np.empty((n, 6)),
                np.empty((n, 6)), np.empty((n, 6)), np.empty(n), np.empty(n), np.zeros(n),
                np.zeros(3))
