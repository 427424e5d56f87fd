r"""The SMO-based adaptive output-feedback controller (27)–(28), the paper's comparison, in the
reading that reproduces Figs 7–11 (SPEC §2):

.. math::

    \tau = Y(q, \hat q_2, \dot q_r, \ddot q_r)\hat\theta - \mathcal K \hat s\;
           [-\,K\,\mathrm{sgn}(\hat s)], \quad
    \hat s = (\hat q_2 - \dot q_d) + \Lambda(q - q_d), \quad
    \dot q_r = \dot q_d - \Lambda(q - q_d), \quad
    \ddot q_r = \ddot q_d - \Lambda(\hat q_2 - \dot q_d),

the sliding variables of :func:`ofsmc.control.kernels.sliding_pre` with the measured q and the
observer's q̂2 (the same kernel every sliding-mode controller runs). The projection-free
adaptation uses the paper's reconstruction of the unknown s and q̈_r from the observer's switching
term (section 4), through the same gradient law as ASMC (16) without projection:

.. math::

    \dot{\hat\theta} = -\eta\,Y^T(q, \hat q_2, \dot q_r,
        \ddot q_r + \lambda_{1o}\Lambda\,\mathrm{sgn}(\tilde e))\,
        (\hat s - \lambda_{1o}\,\mathrm{sgn}(\tilde e)).

With the controller's own regressor and ŝ instead (``reconstruct=False``) θ̂1 does not drift.
The observer's :math:`W = -(\hat M(q)\Lambda + \hat C(q, \dot q_r) + \mathcal K)` is the n-link
form of the paper's printed 2×2 entries (their Coriolis part differs from the Christoffel Ĉ with
negligible effect), built from θ̂ through the regressor, so θ̂ need not be physical. The escape
experiment of claim 6e adds the discontinuous term ``−K sgn(ŝ)`` (``switching_gain=K``).
"""

from __future__ import annotations

import numpy as np

from ofsmc._validation import FloatArray, as_vector, broadcast_vector, require_positive
from ofsmc.control import kernels
from ofsmc.control.adaptation import GradientAdaptation
from ofsmc.control.base import Controller
from ofsmc.errors import ConfigError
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
        observer: :class:`~ofsmc.observers.SlidingModeObserverConfig`.
        switching_gain: K ≥ 0 of the discontinuous term −K sgn(ŝ) added to (28) (0: none).
        reconstruct: adapt with the paper's reconstructed s and q̈_r (True) or with the
            controller's own ŝ and regressor (False).
    """

    name = "smo-asmc"

    def __init__(self, robot, reference: Reference, dt: float, *,
                 k_feedback=(25.0, 30.0), lam=0.5, eta=3.0,
                 theta_hat: FloatArray | None = None,
                 observer: SlidingModeObserverConfig | None = None, tau_max=None,
                 switching_gain: float = 0.0, reconstruct: bool = True) -> None:
        require_positive("k_feedback", k_feedback)
        require_positive("lam", lam)
        require_positive("eta", eta)
        if not switching_gain >= 0:
            raise ConfigError(f"switching_gain={switching_gain} must be ≥ 0")
        nv, p = robot.nv, robot.parameterization.size
        self._kfb = broadcast_vector("k_feedback", k_feedback, nv)
        self.lam = broadcast_vector("lam", lam, nv)
        self.adaptation = GradientAdaptation(broadcast_vector("eta", eta, p), None)
        self.switching_gain = float(switching_gain)
        self.reconstruct = bool(reconstruct)
        smo = SlidingModeObserver(nv, dt, observer)
        super().__init__(robot, reference, dt, observer=smo, output_feedback=False,
                         tau_max=tau_max)
        self.smo = smo
        self.theta0 = robot.theta.copy() if theta_hat is None else as_vector(
            "theta_hat", theta_hat, p)
        self.theta_hat = self.theta0.copy()
        self._eye = np.eye(nv)
        self._zero = np.zeros(nv)
        self._no_switch = np.zeros(nv)
        self._ones = np.ones(nv)

    def reset(self, q0: FloatArray, v0: FloatArray | None = None, t0: float = 0.0) -> None:
        super().reset(q0, v0, t0)
        self.theta_hat = self.theta0.copy()

    def W(self, q: FloatArray, vr: FloatArray) -> FloatArray:
        """−(M̂(q)Λ + Ĉ(q, q̇_r) + 𝒦) with M̂, Ĉ of π̂ = π(θ̂) (linear in π, so θ̂ need not be
        physical): on the robot's compiled tree, M̂ by the composite-rigid-body pass and Ĉ's
        columns ``Ĉ(q, q̇_r) e_j`` by gravity-free Slotine–Li passes; where the tree does not
        compile or θ adapts the armature, through the regressor (:meth:`W_regressor`, the
        reference it is tested against)."""
        tree = self._compiled_tree()
        if tree is None:
            return self.W_regressor(q, vr)
        return self._W_on(tree, tree._at(q), self.robot.parameterization.pi(self.theta_hat),
                          vr)

    def _W_on(self, tree, head, pi, vr):
        """W on the tree's joint transforms ``head`` at q, with parameters ``pi``."""
        from ofsmc.dynamics.tree import mass_matrix_kin, slotine_li_kin

        n = self.robot.nv
        M = np.empty((n, n))
        mass_matrix_kin(*head, pi, tree.armature, M)
        W = np.empty((n, n))
        col, z, g0 = np.empty(n), self._zero, self._g0
        for j in range(n):
            slotine_li_kin(*head, pi, g0, vr, self._eye[j], z, col)
            W[:, j] = -(M[:, j] * self.lam[j] + col)
        W -= np.diag(self._kfb)
        return W

    def _compiled_tree(self):
        tree = self.__dict__.get("_tree")
        if tree is None:
            from ofsmc.dynamics import TreeUnsupported

            tree = False
            if "armature" not in self.robot.parameterization.joint_terms:
                try:
                    tree = self.robot.compiled_tree()
                except TreeUnsupported:  # a joint the tree does not know: the regressor form
                    tree = False
            self.__dict__["_tree"] = tree
            self._g0 = np.zeros(3)
        return tree or None

    def W_regressor(self, q: FloatArray, vr: FloatArray) -> FloatArray:
        """W column by column through the regressor and θ̂ (``Y(q, 0, 0, e_j)θ̂ − Y(q, 0, 0,
        0)θ̂ = M̂ e_j``, ``Y(q, q̇_r, e_j, 0)θ̂ − Y(q, q̇_r, 0, 0)θ̂ = Ĉ(q, q̇_r) e_j``; friction
        columns cancel in the differences)."""
        r, th, z = self.robot, self.theta_hat, self._zero

        def torque(v, vr_, ar):
            Y, known = r.regressor_and_known(q, v, vr_, ar)
            return Y @ th + known

        g = torque(z, z, z)
        c0 = torque(vr, z, z)
        W = np.empty((r.nv, r.nv))
        for j in range(r.nv):
            e = self._eye[j]
            W[:, j] = -((torque(z, z, e) - g) * self.lam[j] + (torque(vr, e, z) - c0))
        W -= np.diag(self._kfb)
        return W

    def _control(self, t: float, q_meas: FloatArray, q: FloatArray, v: FloatArray,
                 qd: FloatArray, qd_d: FloatArray, qdd_d: FloatArray) -> FloatArray:
        """(28) and its adaptation. On the compiled tree (θ without joint terms), with
        π̂ = π(θ̂): the model torque ``Y θ̂ + known`` by one Slotine–Li pass (plus the known
        armature), W on the same joint transforms, and the adaptation's ``Yᵀ s`` by the
        regressor-transpose pass (``Y_θᵀ s = Pᵀ Y_πᵀ s``); else through the regressor — the
        same numbers to rounding (tested)."""
        smo, n = self.smo, q_meas.size
        q2 = v  # the observer's velocity estimate
        s_hat, vr, ar = (np.empty(n) for _ in range(3))
        kernels.sliding_pre(q_meas, q2, qd, qd_d, qdd_d, self.lam, s_hat, vr, ar)
        tree, par, tau = self._fast_tree(), self.robot.parameterization, np.empty(n)
        if tree is not None:
            from ofsmc.dynamics.tree import regressor_transpose_kin, slotine_li_kin

            head = tree._at(q_meas)
            pi = par.pi0 + par.P @ self.theta_hat[: par.inertial_size]  # θ̂ checked already
            model = np.empty(n)
            slotine_li_kin(*head, pi, tree.gravity, q2, vr, ar, model)
            model += tree.armature * ar
            kernels.smc_feedback(model, s_hat, self._kfb, self._no_switch, self._ones, tau)
            W = self._W_on(tree, head, pi, vr)
        else:
            Y, known = self.robot.regressor_and_known(q_meas, q2, vr, ar)
            kernels.smc_torque(Y, self.theta_hat, known, s_hat, self._kfb, self._no_switch,
                               self._ones, tau)
            W = self.W(q_meas, vr)
        if self.switching_gain:
            tau -= self.switching_gain * np.sign(s_hat)
        smo.set_model(W, s_hat)
        sgn = smo.sgn
        lam1o = smo.config.lambda1o
        if self.reconstruct:  # the paper's s = ŝ − λ1o sgn ẽ and [q̈]_r = q̈_r + λ1o Λ sgn ẽ
            ar_adapt, s_adapt = ar + lam1o * self.lam * sgn, s_hat - lam1o * sgn
        else:
            ar_adapt, s_adapt = ar, s_hat
        self.signals["S"] = s_hat
        self.signals["theta_hat"] = self.theta_hat
        if tree is not None:
            g_pi = np.empty(10 * n)
            regressor_transpose_kin(*head, tree.gravity, q2, vr, ar_adapt, s_adapt, g_pi)
            self.theta_hat = self.adaptation.step_g(self.theta_hat, par.P.T @ g_pi, self.dt)
        else:
            Y_adapt = self.robot.regressor(q_meas, q2, vr, ar_adapt) if self.reconstruct else Y
            self.theta_hat = self.adaptation.step(self.theta_hat, Y_adapt, s_adapt, self.dt)
        return tau

    def _fast_tree(self):
        """The compiled tree when the whole law can run on it (θ without joint terms: their
        regressor columns are not the tree's), else ``None``."""
        if self.robot.parameterization.joint_terms:
            return None
        return self._compiled_tree()
