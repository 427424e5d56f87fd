r"""The dynamics through the momentum, and the filtered torque model of composite adaptation
(Slotine & Li, Automatica 1989) — Pinocchio's, the reference.

With the generalized momentum ``p = M(q) q̇`` and the Christoffel C (``Ṁ = C + Cᵀ``),

.. math:: τ = \dot p - C(q, \dot q)^T \dot q + g(q) \;(+\; τ_{friction}(\dot q)),

and both ``p`` and ``h = −Cᵀq̇ + g`` (with friction) are linear in θ, with regressors of q and q̇
only:

- ``Y_p(q, q̇) = Y(q, 0, 0, q̇) − Y(q, 0, 0, 0)`` (the Slotine–Li regressor's argument order
  (q, q̇, q̇_r, q̈_r): ``M(q) q̇``), armature's column ``diag(q̇)``;
- ``Y_h(q, q̇)``: ``(Cᵀq̇)_i = ½ q̇ᵀ (∂M/∂q_i) q̇ = ∂T/∂q_i`` is not a Slotine–Li regressor; being
  linear in π, each column is ``h(π_ref + e_k) − h(π_ref)`` of Pinocchio's
  ``computeCoriolisMatrix`` and ``computeGeneralizedGravity`` on a copy of the model (exact up
  to rounding: h is linear in π, so the unit step is no approximation), the friction columns
  ``diag(q̇)``, ``diag(tanh(q̇/0.01))``.

A stable first-order filter ``W(s) = λ_f/(s + λ_f)`` removes the acceleration: ``W(s)·s = λ_f(1
− W(s))``, so ``τ_f = W[τ] = W_f θ`` with ``W_f = λ_f (Y_p − W[Y_p]) + W[Y_h]`` — no q̈.
:class:`PredictionFilter` discretizes W exactly for a held sample (zero-order hold, as the
linear observer's), starts its states consistently at the first sample (``W[Y_p]`` at
``Y_p(q₀, q̇₀)``, ``W[Y_h]`` and ``W[τ]`` at 0) and gives the prediction error
``ε = τ_f − W_f θ̂``.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from ofsmc._validation import FloatArray, as_vector
from ofsmc.errors import ConfigError

__all__ = ["PredictionFilter", "bias_regressor", "momentum_regressor", "regressors"]


def momentum_regressor(robot, q, v) -> FloatArray:
    """``Y_p(q, q̇)`` of ``robot``'s parameterization: ``Y_p θ = M(q) q̇`` (+ the known part's
    momentum, which a ``payload`` parameterization carries in π0), shape ``(nv, p)``."""
    q = as_vector("q", q, robot.nv)
    v = as_vector("v", v, robot.nv)
    zero = np.zeros(robot.nv)
    full = robot.full_regressor(q, zero, zero, v) - robot.full_regressor(q, zero, zero, zero)
    return robot.parameterization.regressor(full, np.zeros(robot.nv), v) * _joint_mask(
        robot, "momentum")


def bias_regressor(robot, q, v) -> FloatArray:
    """``Y_h(q, q̇)`` of ``robot``'s parameterization: ``Y_h θ = −C(q, q̇)ᵀ q̇ + g(q)`` plus the
    joint friction θ carries, shape ``(nv, p)`` (see the module's description)."""
    q = as_vector("q", q, robot.nv)
    v = as_vector("v", v, robot.nv)
    model = robot.model.copy()
    data = model.createData()
    qp = robot.configuration(q)
    nb = robot.pi.size // 10

    def h_of(pi):
        from ofsmc.robot.model import set_inertial_parameters

        set_inertial_parameters(model, pi)
        C = pin.computeCoriolisMatrix(model, data, qp, v)
        return -C.T @ v + pin.computeGeneralizedGravity(model, data, qp)

    ref = np.asarray(robot.pi, dtype=float).copy()
    ref[::10] = np.maximum(ref[::10], 1.0)  # a body of mass > 0 to step from
    h_ref = h_of(ref)
    full = np.empty((robot.nv, 10 * nb))
    for k in range(10 * nb):
        step = ref.copy()
        step[k] += 1.0
        full[:, k] = h_of(step) - h_ref
    y = robot.parameterization.regressor(full, v, np.zeros(robot.nv))
    return y * _joint_mask(robot, "bias")


def regressors(robot, q, v, tree=None) -> tuple[FloatArray, FloatArray]:
    """``(Y_p, Y_h)`` of ``robot``'s parameterization at ``(q, q̇)``: by the compiled tree's
    passes when ``tree`` is given (:func:`ofsmc.dynamics.momentum.momentum_regressors`,
    exact, tested against the Pinocchio forms here), else by Pinocchio."""
    if tree is None:
        return momentum_regressor(robot, q, v), bias_regressor(robot, q, v)
    from ofsmc.dynamics.momentum import momentum_regressors

    q = as_vector("q", q, robot.nv)
    v = as_vector("v", v, robot.nv)
    full_p, full_h = momentum_regressors(tree, q, v)
    par, zero = robot.parameterization, np.zeros(robot.nv)
    return (par.regressor(full_p, zero, v) * _joint_mask(robot, "momentum"),
            par.regressor(full_h, v, zero) * _joint_mask(robot, "bias"))


def _joint_mask(robot, part: str) -> FloatArray:
    """1 for the columns that belong to ``part``: the inertial ones in both; armature in the
    momentum only (``I_a q̇`` is momentum, it adds nothing to Cᵀq̇ or g), friction in the bias
    only."""
    par = robot.parameterization
    mask = np.ones(par.size)
    start = par.inertial_size
    for term in par.joint_terms:
        keep = (term == "armature") == (part == "momentum")
        mask[start:start + robot.nv] = 1.0 if keep else 0.0
        start += robot.nv
    return mask


class PredictionFilter:
    """The filtered torque model ``τ_f = W_f θ`` along a run (module description).

    Args:
        robot: the model whose parameterization θ is.
        bandwidth: λ_f [rad/s] of ``W(s) = λ_f/(s + λ_f)``.
        dt: the sample period [s] (the filter is exact for signals held over it).
    """

    def __init__(self, robot, bandwidth: float, dt: float) -> None:
        if not (isinstance(bandwidth, int | float) and math.isfinite(bandwidth)
                and bandwidth > 0):
            raise ConfigError(f"prediction filter bandwidth {bandwidth!r}: expected > 0 rad/s")
        if not (isinstance(dt, int | float) and math.isfinite(dt) and dt > 0):
            raise ConfigError(f"prediction filter dt {dt!r}: expected > 0 s")
        self.robot = robot
        self.bandwidth = float(bandwidth)
        self.dt = float(dt)
        self.decay = math.exp(-self.bandwidth * self.dt)
        self._p = self._h = self._tau = None
        from ofsmc.errors import TreeUnsupported

        try:  # the compiled tree's passes where the arm has one (Pinocchio's otherwise)
            self._tree = robot.compiled_tree() if robot.config_is_angles else None
        except TreeUnsupported:
            self._tree = None

    def start(self, q, v) -> None:
        """States at the first sample: ``W[Y_p] = Y_p(q₀, q̇₀)``, ``W[Y_h] = 0``, ``W[τ] = 0``."""
        self._p = regressors(self.robot, q, v, self._tree)[0]
        self._h = np.zeros_like(self._p)
        self._tau = np.zeros(self.robot.nv)

    def update(self, q, v, tau) -> tuple[FloatArray, FloatArray]:
        """``(W_f, τ_f)`` at this sample, then the states advance with ``(Y_p, Y_h, τ)`` held
        over the next period."""
        if self._p is None:
            self.start(q, v)
        yp, yh = regressors(self.robot, q, v, self._tree)
        tau = as_vector("tau", tau, self.robot.nv)
        w_f = self.bandwidth * (yp - self._p) + self._h
        tau_f = self._tau.copy()
        a, b = self.decay, 1.0 - self.decay
        self._p = a * self._p + b * yp
        self._h = a * self._h + b * yh
        self._tau = a * self._tau + b * tau
        return w_f, tau_f

    def prediction_error(self, theta, w_f, tau_f) -> FloatArray:
        """``ε = τ_f − W_f θ``."""
        return tau_f - w_f @ as_vector("theta", theta, self.robot.parameterization.size)
