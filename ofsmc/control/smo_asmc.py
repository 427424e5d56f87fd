r"""The SMO-based adaptive output-feedback controller (27)–(28), the paper's comparison.

.. math::

    \tau = Y(q, \hat q_2, \dot q_r, \ddot q_r)\hat\theta - \mathcal K \hat s, \quad
    \dot q_r = \dot q_d - \Lambda(q - q_d), \quad
    \ddot q_r = \ddot q_d - \Lambda(\hat q_2 - \dot q_d),

with the projection-free law :math:`\dot{\hat\theta} = -\eta\, Y^T s`, where (paper)
:math:`s = \hat s - \lambda_{1o}\,\mathrm{sgn}(\tilde e)`, and the observer's
:math:`W = -(\hat M(q)\Lambda + \hat C(q, \dot q_r) + \mathcal K)` built from θ̂ through the
regressor (θ̂ need not be physical).
"""

from __future__ import annotations

import numpy as np

from ofsmc._validation import FloatArray, as_vector, broadcast_vector, require_positive
from ofsmc.control.base import Controller
from ofsmc.observers.sliding_mode import SlidingModeObserver, SlidingModeObserverConfig
from ofsmc.reference import Reference

__all__ = ["SMOAdaptiveController"]


class SMOAdaptiveController(Controller):
    """Controller (28) with observer (27) (paper Figs 7–11: 𝒦 = diag(25, 30), Λs = 0.5, η = 3).

    Args:
        k_feedback: 𝒦 per joint [N·m·s/rad].
        lam: Λs per joint [1/s].
        eta: adaptation gain η (Γ⁻¹ in the paper's notation), scalar or per parameter.
        theta_hat: initial estimate (default the robot's θ).
        observer: :class:`SlidingModeObserverConfig`.
    """

    name = "smo-asmc"

    def __init__(self, robot, reference: Reference, dt: float, *,
                 k_feedback=(25.0, 30.0), lam=0.5, eta=3.0,
                 theta_hat: FloatArray | None = None,
                 observer: SlidingModeObserverConfig | None = None, tau_max=None) -> None:
        require_positive("k_feedback", k_feedback)
        require_positive("lam", lam)
        require_positive("eta", eta)
        nv, p = robot.nv, robot.parameterization.size
        self._kfb = broadcast_vector("k_feedback", k_feedback, nv)
        self._lam = broadcast_vector("lam", lam, nv)
        self._eta = broadcast_vector("eta", eta, p)
        smo = SlidingModeObserver(nv, dt, self._lam, observer)
        super().__init__(robot, reference, dt, observer=smo, output_feedback=False,
                         tau_max=tau_max)
        self.smo = smo
        self.theta0 = robot.theta.copy() if theta_hat is None else as_vector(
            "theta_hat", theta_hat, p)
        self.theta_hat = self.theta0.copy()
        self._eye = np.eye(nv)
        self._zero = np.zeros(nv)

    def reset(self, q0: FloatArray, v0: FloatArray | None = None, t0: float = 0.0) -> None:
        super().reset(q0, v0, t0)
        self.theta_hat = self.theta0.copy()

    def _W(self, q: FloatArray, vr: FloatArray) -> FloatArray:
        """−(M̂(q)Λ + Ĉ(q, q̇_r) + 𝒦), column by column through the regressor and θ̂
        (``Y(q, 0, 0, e_j)θ̂ − Y(q, 0, 0, 0)θ̂ = M̂ e_j``, ``Y(q, q̇_r, e_j, 0)θ̂ −
        Y(q, q̇_r, 0, 0)θ̂ = Ĉ(q, q̇_r) e_j``; friction columns cancel in the differences)."""
        r, th, z = self.robot, self.theta_hat, self._zero

        def torque(v, vr_, ar):
            Y, known = r._regressor_and_known(q, v, vr_, ar)
            return Y @ th + (0.0 if known is None else known)

        g = torque(z, z, z)
        c0 = torque(vr, z, z)
        W = np.empty((r.nv, r.nv))
        for j in range(r.nv):
            e = self._eye[j]
            m_col = torque(z, z, e) - g
            c_col = torque(vr, e, z) - c0
            W[:, j] = -(m_col * self._lam[j] + c_col)
        W -= np.diag(self._kfb)
        return W

    def _control(self, t: float, q_meas: FloatArray, q: FloatArray, v: FloatArray,
                 qd: FloatArray, qd_d: FloatArray, qdd_d: FloatArray) -> FloatArray:
        smo = self.smo
        q2 = v  # the observer's velocity estimate
        e1 = q_meas - qd
        vr = qd_d - self._lam * e1
        ar = qdd_d - self._lam * (q2 - qd_d)
        s_hat = (q2 - qd_d) + self._lam * e1
        Y, known = self.robot._regressor_and_known(q_meas, q2, vr, ar)
        tau = Y @ self.theta_hat - self._kfb * s_hat
        if known is not None:
            tau += known
        smo.W = self._W(q_meas, vr)
        s_adapt = s_hat - smo.config.lambda1o * np.sign(smo.e_tilde)
        self.signals["S"] = s_hat
        self.signals["theta_hat"] = self.theta_hat
        self.theta_hat = self.theta_hat - self.dt * self._eta * (s_adapt @ Y)
        return tau
