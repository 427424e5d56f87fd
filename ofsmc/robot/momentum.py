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
:class:`PredictionFilter` discretizes W exactly for the torque held over a period
(zero-order hold, as the linear observer's) and for ``Y_p``, ``Y_h`` linear between samples
(first-order hold: second order in the period, where a hold of the sample would leave a bias
of ``½ λ_f Δt`` of the torque), starts its states consistently at the first sample (``W[Y_p]``
at ``Y_p(q₀, q̇₀)``, ``W[Y_h]`` and ``W[τ]`` at 0) and gives the prediction error
``ε = τ_f − W_f θ̂``. The composite laws (:mod:`ofsmc.control.composite`) run the same sample
(:func:`filter_sample`, :func:`filter_torque`) compiled.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from ofsmc._validation import FloatArray, as_vector
from ofsmc.errors import ConfigError

__all__ = ["PredictionFilter", "bias_regressor", "filter_coefficients", "filter_sample",
           "filter_torque", "momentum_regressor", "regressors"]


def _full_regressors(robot, q, v) -> tuple[FloatArray, FloatArray]:
    """Pinocchio's ``(Y_p, Y_h)`` of the full inertial parameters π (module description)."""
    zero = np.zeros(robot.nv)
    full_p = robot.full_regressor(q, zero, zero, v) - robot.full_regressor(q, zero, zero, zero)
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
    full_h = np.empty((robot.nv, 10 * nb))
    for k in range(10 * nb):
        step = ref.copy()
        step[k] += 1.0
        full_h[:, k] = h_of(step) - h_ref
    return full_p, full_h


def momentum_regressor(robot, q, v) -> FloatArray:
    """``Y_p(q, q̇)`` of ``robot``'s parameterization: ``Y_p θ = M(q) q̇`` less the known part's
    momentum (:func:`regressors` with ``known=True`` gives it), shape ``(nv, p)``."""
    return regressors(robot, q, v)[0]


def bias_regressor(robot, q, v) -> FloatArray:
    """``Y_h(q, q̇)`` of ``robot``'s parameterization: ``Y_h θ = −C(q, q̇)ᵀ q̇ + g(q)`` plus the
    joint friction θ carries, less the known part's, shape ``(nv, p)`` (see the module's
    description)."""
    return regressors(robot, q, v)[1]


def regressors(robot, q, v, tree=None, known: bool = False) -> tuple[FloatArray, FloatArray]:
    """``(Y_p, Y_h)`` of ``robot``'s parameterization at ``(q, q̇)``: by the compiled tree's
    passes when ``tree`` is given (:func:`ofsmc.dynamics.momentum.momentum_regressors`,
    exact, tested against the Pinocchio forms here), else by Pinocchio. With ``known``, each
    has one more column: the part of ``p`` and ``h`` no θ carries (``π0``'s, e.g. the arm of a
    ``payload`` parameterization, and the known armature's ``I_a q̇``), so that
    ``[Y | y_known] [θ; 1]`` is the whole ``p`` or ``h``."""
    q = as_vector("q", q, robot.nv)
    v = as_vector("v", v, robot.nv)
    if tree is None:
        full_p, full_h = _full_regressors(robot, q, v)
    else:
        from ofsmc.dynamics.momentum import momentum_regressors

        full_p, full_h = momentum_regressors(tree, q, v)
    par, zero = robot.parameterization, np.zeros(robot.nv)
    yp = par.regressor(full_p, zero, v) * _joint_mask(robot, "momentum")
    yh = par.regressor(full_h, v, zero) * _joint_mask(robot, "bias")
    if not known:
        return yp, yh
    arm = robot.known_armature()
    kp = full_p @ par.pi0 + (0.0 if arm is None else arm * v)
    return np.column_stack([yp, kp]), np.column_stack([yh, full_h @ par.pi0])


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


def filter_coefficients(bandwidth: float, dt: float) -> tuple[float, float, float]:
    r"""``(a, b0, b1)`` of ``W(s) = λ_f/(s + λ_f)`` over one period for a signal that is linear
    between its samples (first-order hold): ``x_k = a x_{k−1} + b0 u_{k−1} + b1 u_k`` with
    ``a = e^{−λ_f Δt}``, ``b1 = 1 − (1 − a)/(λ_f Δt)``, ``b0 = (1 − a)/(λ_f Δt) − a`` (exact:
    the convolution of the exponential with the linear interpolant). A held signal (the
    torque) takes the zero-order hold ``x_k = a x_{k−1} + (1 − a) u_{k−1}``."""
    x = bandwidth * dt
    a = math.exp(-x)
    # (1 − a)/x by its series where the subtraction would lose digits
    r = -math.expm1(-x) / x if x > 1e-8 else 1.0 - 0.5 * x
    return a, r - a, 1.0 - r


def filter_sample(state, yp: FloatArray, yh: FloatArray, coef) -> tuple:
    r"""One sample of the filtered model: ``(W_f, τ_f, state')`` from the regressors
    ``yp, yh`` at this sample (``(n, c)``, c columns) and the state ``(G_p, G_h, τ_f)`` left by
    the previous sample (``None``: this is the first). ``coef = (a, b0, b1, λ_f)``.

    The states hold the hold's pending part ``G = a F + b0 u`` (then ``F_k = G_{k−1} + b1
    u_k`` needs no stored ``u_{k−1}``); they start consistently (``F_p = Y_p``, ``F_h = 0``,
    ``τ_f = 0``), and ``W_f = λ_f (Y_p − F_p) + F_h``. ``state'`` still needs this sample's
    applied torque (:func:`filter_torque`)."""
    a, b0, b1, lam = coef
    if state is None:
        state = ((1.0 - b1) * yp, -b1 * yh, np.zeros(yp.shape[0]))  # F_p = Y_p, F_h = 0
    gp, gh, tau_f = state
    fp, fh = gp + b1 * yp, gh + b1 * yh
    w_f = lam * (yp - fp) + fh
    return w_f, tau_f, (a * fp + b0 * yp, a * fh + b0 * yh, tau_f)


def filter_torque(state, tau: FloatArray, a: float) -> tuple:
    """The state after the sample's torque ``tau`` (held over the period: zero-order hold)."""
    gp, gh, tau_f = state
    return gp, gh, a * tau_f + (1.0 - a) * tau


class PredictionFilter:
    """The filtered torque model ``τ_f = W_f θ`` along a run (module description), exact for
    the torque held over each period and, to second order in the period, for ``Y_p``, ``Y_h``
    (first-order hold between samples: :func:`filter_coefficients`).

    Args:
        robot: the model whose parameterization θ is.
        bandwidth: λ_f [rad/s] of ``W(s) = λ_f/(s + λ_f)``.
        dt: the sample period [s].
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
        self.coef = (*filter_coefficients(self.bandwidth, self.dt), self.bandwidth)
        self._state = None
        from ofsmc.errors import TreeUnsupported

        try:  # the compiled tree's passes where the arm has one (Pinocchio's otherwise)
            self._tree = robot.compiled_tree() if robot.config_is_angles else None
        except TreeUnsupported:
            self._tree = None

    def start(self, q=None, v=None) -> None:
        """Forget the run: the next :meth:`update` starts the states (``F_p = Y_p(q₀, q̇₀)``,
        ``F_h = 0``, ``τ_f = 0``)."""
        self._state = None

    def update(self, q, v, tau) -> tuple[FloatArray, FloatArray]:
        """``(W_f, τ_f − w_known)`` at this sample (``w_known``: the filtered torque of the part
        no θ carries, so that ``ε = τ_f − W_f θ``), then the states advance with ``tau`` held
        over the next period."""
        yp, yh = regressors(self.robot, q, v, self._tree, known=True)
        tau = as_vector("tau", tau, self.robot.nv)
        w_f, tau_f, state = filter_sample(self._state, yp, yh, self.coef)
        self._state = filter_torque(state, tau, self.coef[0])
        return w_f[:, :-1], tau_f - w_f[:, -1]

    def prediction_error(self, theta, w_f, tau_f) -> FloatArray:
        """``ε = τ_f − W_f θ``."""
        return tau_f - w_f @ as_vector("theta", theta, self.robot.parameterization.size)
