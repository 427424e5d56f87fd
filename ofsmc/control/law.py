r"""The control laws on the compiled dynamics: the sliding-mode family (3), (15)–(17), (8),
(21)–(22), computed torque and PD+ — what the one compiled control sample
(:mod:`ofsmc.control.sample`) runs, so the real-time step and the fused loop run this code.

.. math::

    S = e_2 + \lambda e_1,\quad \dot q_r = \dot q_d - \lambda e_1,\quad
    \ddot q_r = \ddot q_d - \lambda e_2,\qquad
    \tau = Y\hat\theta + \text{known} - \mathcal K S - K\,\mathrm{sat}(S/\phi),\qquad
    \hat\theta^+ = \hat\theta + \Delta t\,\mathrm{Proj}(\hat\theta, -\Gamma Y^T S),

with :math:`Y\hat\theta + \text{known} = M(\hat\pi) \ddot q_r + C(\hat\pi; q, \dot q)\dot q_r +
g(\hat\pi)` for :math:`\hat\pi = \pi_0 + P\hat\theta` (plus the joint terms' columns), and
:math:`Y^T S = P^T Y_{\text{full}}^T S` from the same two forward passes
(``ofsmc.dynamics.tree.slotine_li_and_gradient_ws``): Y is never formed. Computed torque
is :math:`\hat M(q)(\ddot q_d - K_d e_2 - K_p e_1) + \hat C(q, \dot q)\dot q + \hat g`, PD+
:math:`\hat M \ddot q_d + \hat C(q, \dot q)\dot q_d + \hat g - K_p e_1 - K_d e_2`.

A controller hands over its law as a :class:`LawForm` (``compiled_form()``); the sample packs
it into its buffers and unpacks it into the named tuples below.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numba import njit

from ofsmc.control.adaptation import NO_ADAPTATION, AdaptArrays, adaptation_update
from ofsmc.control.composite import NO_PREDICTION, Prediction, prediction_gradient
from ofsmc.control.kernels import sliding_pre, smc_feedback
from ofsmc.dynamics import tree as T
from ofsmc.robot.params import COULOMB_VELOCITY

__all__ = ["COMPUTED_TORQUE", "PD_PLUS", "SLIDING", "Gains", "LawConstants", "LawForm",
           "LawWork", "Parameterization", "Tree", "compressed_columns", "control_law",
           "parameter_arrays"]

#: the laws' codes (defined here only)
SLIDING, COMPUTED_TORQUE, PD_PLUS = 0, 1, 2
#: the joint terms of θ, in the compiled law's codes
TERM_CODES = {"viscous": 0, "coulomb": 1, "armature": 2}


class Tree(NamedTuple):
    """A compiled tree's kinematics and gravity (:class:`~ofsmc.dynamics.CompiledTree`)."""

    parent: np.ndarray
    kind: np.ndarray
    axis: np.ndarray
    rot: np.ndarray
    pos: np.ndarray
    g: np.ndarray


class Gains(NamedTuple):
    """λ, 𝒦, K, 1/φ per joint (the sliding laws) and K_p, K_d (computed torque, PD+)."""

    lam: np.ndarray
    kfb: np.ndarray
    ksw: np.ndarray
    inv_phi: np.ndarray
    kp: np.ndarray
    kd: np.ndarray


class Parameterization(NamedTuple):
    """θ ↦ π̂ = π0 + Pθ: P's inertial columns compressed (``ptr, row, val``), ``p_in`` of
    them; the joint terms' codes (their columns follow, n each); the armature no θ carries
    (for computed torque and PD+: the model's; θ is empty)."""

    ptr: np.ndarray
    row: np.ndarray
    val: np.ndarray
    pi0: np.ndarray
    p_in: int
    terms: np.ndarray
    arm_known: np.ndarray


class LawConstants(NamedTuple):
    """One law's constants: its ``code``, the model's tree, gains, parameterization and
    adaptation and its prediction term (the composite laws; :mod:`ofsmc.control.composite`),
    the torque limit, output feedback, and the control period ``dt``."""

    code: int
    tree: Tree
    gains: Gains
    param: Parameterization
    adapt: AdaptArrays
    pred: Prediction
    tau_max: np.ndarray
    limit: bool
    output_feedback: bool
    dt: float


class LawWork(NamedTuple):
    """The law's workspace: joint transforms ``R, Pm``; ``q̇_r, q̈_r``; π̂ and ``Y_fullᵀS``;
    the model torque; ``Yᵀ S`` and the next θ̂; the tree's pass workspace ``passes = (V, A,
    F, X, w, t1, zero, nog)``; the prediction term's state (views of the sample's scratch
    state: a refused sample leaves it as it was) and workspace."""

    R: np.ndarray
    Pm: np.ndarray
    vr: np.ndarray
    ar: np.ndarray
    pi_hat: np.ndarray
    gfull: np.ndarray
    model_tau: np.ndarray
    grad: np.ndarray
    new_theta: np.ndarray
    passes: tuple
    pst: tuple
    pw: tuple


@dataclass(frozen=True)
class LawForm:
    """What a controller hands over to the compiled sample: the law's ``code``, its
    ``gains`` (:class:`Gains` names), ``param`` (:class:`Parameterization` names), its
    adaptation's compiled form and θ̂(0) (size 0 without θ), and the composite laws'
    prediction term (:data:`~ofsmc.control.composite.NO_PREDICTION` for the others)."""

    code: int
    gains: dict
    param: dict
    adapt: AdaptArrays
    theta0: np.ndarray
    pred: Prediction = NO_PREDICTION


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


def parameter_arrays(robot) -> dict:
    """The :class:`Parameterization` of ``robot``'s θ (raises
    :class:`~ofsmc.errors.TreeUnsupported` when its tree does not compile)."""
    robot.compiled_tree()
    par = robot.parameterization
    ptr, row, val = compressed_columns(np.ascontiguousarray(par.P[:, :par.inertial_size]))
    known = robot.known_armature()
    return {"ptr": ptr, "row": row, "val": val, "pi0": np.ascontiguousarray(par.pi0, float),
            "p_in": int(par.inertial_size),
            "terms": np.array([TERM_CODES[t] for t in par.joint_terms], dtype=np.int64),
            "arm_known": np.zeros(robot.nv) if known is None else known}


def model_arrays(robot) -> dict:
    """The fixed model of computed torque and PD+ as a :class:`Parameterization` with no θ:
    π̂ = the model's π, its armature known."""
    tree = robot.compiled_tree()
    return {"ptr": np.zeros(1, dtype=np.int64), "row": np.zeros(0, dtype=np.int64),
            "val": np.zeros(0), "pi0": tree.pi, "p_in": 0,
            "terms": np.zeros(0, dtype=np.int64), "arm_known": tree.armature}


@njit(cache=True, inline="always")
def control_law(lc, w, qm, qu, vh, qd, qd_d, qdd_d, theta, S, tau_cmd):
    """One sample of the law ``lc`` (:class:`LawConstants`) on the joint transforms in
    ``w.R, w.Pm`` (at the measured ``qm``): the torque before saturation into ``tau_cmd``;
    for the sliding laws also S and, when adaptive, the next θ̂ into ``w.new_theta``."""
    n = qm.size
    kin = (lc.tree.parent, lc.tree.kind, lc.tree.axis, w.R, w.Pm)
    gn = lc.gains
    if lc.code == SLIDING:
        _sliding(lc, w, kin, qu, vh, qd, qd_d, qdd_d, theta, S, tau_cmd)
    elif lc.code == PD_PLUS:  # M̂ q̈_d + Ĉ(q, q̇) q̇_d + ĝ − K_p e1 − K_d e2
        for i in range(n):
            w.vr[i] = qd_d[i]
            w.ar[i] = qdd_d[i]
        T.slotine_li_ws(kin, lc.param.pi0, lc.tree.g, vh, w.vr, w.ar, w.model_tau,
                        _two_passes(w.passes))
        for i in range(n):
            tau_cmd[i] = w.model_tau[i] + lc.param.arm_known[i] * w.ar[i] \
                - gn.kp[i] * (qu[i] - qd[i]) - gn.kd[i] * (vh[i] - qd_d[i])
    else:  # computed torque: M̂(q)(q̈_d − K_d e2 − K_p e1) + Ĉ(q, q̇)q̇ + ĝ
        for i in range(n):
            w.ar[i] = qdd_d[i] - gn.kd[i] * (vh[i] - qd_d[i]) - gn.kp[i] * (qu[i] - qd[i])
        ps = w.passes
        T.rnea_ws(kin, lc.param.pi0, lc.tree.g, vh, w.ar, tau_cmd, (ps[0], ps[1], ps[2]))
        for i in range(n):
            tau_cmd[i] += lc.param.arm_known[i] * w.ar[i]


@njit(cache=True, inline="always")
def _two_passes(ws):
    """:func:`~ofsmc.dynamics.tree.slotine_li_ws`'s workspace ``(V, A, F, w, t1)`` of the
    gradient form's ``(V, A, F, X, w, t1, zero, nog)``."""
    return ws[0], ws[1], ws[2], ws[4], ws[5]


@njit(cache=True, inline="always")
def _sliding(lc, w, kin, qu, vh, qd, qd_d, qdd_d, theta, S, tau_cmd):
    n = qu.size
    pr, gn = lc.param, lc.gains
    adaptive = lc.adapt.law != NO_ADAPTATION
    nterm = pr.terms.size
    vr, ar, pi_hat, model_tau = w.vr, w.ar, w.pi_hat, w.model_tau
    sliding_pre(qu, vh, qd, qd_d, qdd_d, gn.lam, S, vr, ar)
    for j in range(pr.pi0.size):
        pi_hat[j] = pr.pi0[j]
    for c in range(pr.p_in):
        th = theta[c]
        for e in range(pr.ptr[c], pr.ptr[c + 1]):
            pi_hat[pr.row[e]] += pr.val[e] * th
    if adaptive:  # the torque and Y_fullᵀ S from the same two forward passes
        T.slotine_li_and_gradient_ws(kin, pi_hat, lc.tree.g, vh, vr, ar, S, model_tau,
                                     w.gfull, w.passes)
    else:
        T.slotine_li_ws(kin, pi_hat, lc.tree.g, vh, vr, ar, model_tau, _two_passes(w.passes))
    for t_ in range(nterm):
        for i in range(n):
            th = theta[pr.p_in + t_ * n + i]
            if pr.terms[t_] == 0:
                model_tau[i] += th * vh[i]
            elif pr.terms[t_] == 1:
                model_tau[i] += th * math.tanh(vh[i] / COULOMB_VELOCITY)
            else:
                model_tau[i] += th * ar[i]
    for i in range(n):
        model_tau[i] += pr.arm_known[i] * ar[i]
    smc_feedback(model_tau, S, gn.kfb, gn.ksw, gn.inv_phi, tau_cmd)
    if not adaptive:
        return
    grad = w.grad
    for c in range(pr.p_in):
        acc = 0.0
        for e in range(pr.ptr[c], pr.ptr[c + 1]):
            acc += pr.val[e] * w.gfull[pr.row[e]]
        grad[c] = acc
    for t_ in range(nterm):
        for i in range(n):
            if pr.terms[t_] == 0:
                xx = vh[i]
            elif pr.terms[t_] == 1:
                xx = math.tanh(vh[i] / COULOMB_VELOCITY)
            else:
                xx = ar[i]
            grad[pr.p_in + t_ * n + i] = xx * S[i]
    if lc.pred.coef.size:  # composite: − W_fᵀ R ε joins Yᵀ S
        prediction_gradient(kin, lc.tree.g, pr, vh, theta, lc.pred, w.pst, w.pw,
                            lc.adapt.gamma, lc.dt, grad)
    adaptation_update(theta, grad, lc.adapt, lc.dt, w.new_theta)
