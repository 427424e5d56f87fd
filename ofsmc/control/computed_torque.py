r"""Model-based baselines: computed torque and PD+.

- computed torque: :math:`\tau = \hat M(q)(\ddot q_d - K_d e_2 - K_p e_1) + \hat C(q, \dot q)\dot q
  + \hat g(q)`, one ``rnea`` call; with :math:`K_p = \omega^2`, :math:`K_d = 2\omega` the error
  dynamics are critically damped at ω when the model is exact.
- PD+: :math:`\tau = \hat M \ddot q_d + \hat C(q, \dot q)\dot q_d + \hat g - K_p e_1 - K_d e_2`.
"""

from __future__ import annotations

import numpy as np

from ofsmc._validation import FloatArray, broadcast_vector, require_positive
from ofsmc.control.base import Controller
from ofsmc.errors import ConfigError
from ofsmc.observers.base import Observer
from ofsmc.reference import Reference

__all__ = ["ComputedTorqueController"]


class ComputedTorqueController(Controller):
    """Computed torque (``variant="ct"``, gain ``omega`` [rad/s]) or PD+ (``variant="pd+"``,
    gains ``kp`` [N·m/rad], ``kd`` [N·m·s/rad]) on the controller's model ``robot``."""

    name = "ct"

    def __init__(self, robot, reference: Reference, dt: float, *, omega=20.0, kp=None, kd=None,
                 variant: str = "ct", observer: Observer | None = None, tau_max=None) -> None:
        super().__init__(robot, reference, dt, observer=observer, output_feedback=False,
                         tau_max=tau_max)
        if variant not in ("ct", "pd+"):
            raise ConfigError(f"variant={variant!r} must be 'ct' or 'pd+'")
        self.variant = variant
        nv = robot.nv
        if variant == "ct":
            require_positive("omega", omega)
            w = broadcast_vector("omega", omega, nv)
            self._kp, self._kd = w * w, 2.0 * w
        else:
            if kp is None or kd is None:
                raise ConfigError("variant='pd+' needs kp and kd")
            require_positive("kp", kp)
            require_positive("kd", kd)
            self._kp, self._kd = broadcast_vector("kp", kp, nv), broadcast_vector("kd", kd, nv)
        self.name = "ct" if variant == "ct" else "pd+"

    def gains_pd(self) -> tuple[FloatArray, FloatArray]:
        """``(K_p, K_d)`` per joint (ω², 2ω for computed torque)."""
        return self._kp.copy(), self._kd.copy()

    def compiled_form(self):
        """The law on the model's compiled tree (raises
        :class:`~ofsmc.errors.TreeUnsupported` when it does not compile)."""
        from ofsmc.control.adaptation import no_adaptation
        from ofsmc.control.law import COMPUTED_TORQUE, PD_PLUS, LawForm, model_arrays

        code = COMPUTED_TORQUE if self.variant == "ct" else PD_PLUS
        return LawForm(code, {"kp": self._kp, "kd": self._kd}, model_arrays(self.robot),
                       no_adaptation(0), np.zeros(0))

    def _control(self, t: float, q_meas: FloatArray, q: FloatArray, v: FloatArray,
                 qd: FloatArray, qd_d: FloatArray, qdd_d: FloatArray) -> FloatArray:
        e1, e2 = q - qd, v - qd_d
        r = self.robot
        if self.variant == "ct":
            a = qdd_d - self._kd * e2 - self._kp * e1
            tau = r.inverse_dynamics(q_meas, v, a)
        else:
            tau = r.slotine_li_torque(q_meas, v, qd_d, qdd_d) - self._kp * e1 - self._kd * e2
        return np.asarray(tau)
