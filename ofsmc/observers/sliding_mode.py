r"""The sliding-mode observer (27), the paper's comparison, n-link form.

.. math::

    \dot{\hat q}_1 &= \hat q_2 - \Lambda_{1o}\tilde e - \delta_{1o}\,\mathrm{sgn}(\tilde e), \\
    \dot{\hat q}_2 &= -\delta_{2o}\,\mathrm{sgn}(\tilde e) - W\hat s + W\delta_{1o}\,
        \mathrm{sgn}(\tilde e) + v,

with :math:`\tilde e = \hat q_1 - q`, :math:`\hat s = (\hat q_2 - \dot q_d) + \Lambda(q - q_d)`,
:math:`W = -(\hat M(q)\Lambda + \hat C(q, \dot q_r) + \mathcal K)` (given by the controller, which
owns θ̂), and the compensation :math:`v = \psi\,\mathrm{sgn}(\tilde e)`,
:math:`\psi = \alpha_1|\hat q_2|^2 + 2\alpha_1|\hat q_2|\lambda_{1o} + \lambda_{1o}^2 + \alpha_2
+ \alpha_3|\tau|`, which can be switched off (the paper reports the loop escapes with it); v is
computed and logged either way, so its discontinuity can be seen.
Discontinuous, so integrated by explicit Euler at the sample period, as a fixed-step Simulink
model would.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ofsmc._validation import FloatArray, require_positive
from ofsmc.errors import ConfigError
from ofsmc.observers.base import Observer, ReferenceSample, zeros_if_none

__all__ = ["SlidingModeObserver", "SlidingModeObserverConfig"]


@dataclass(frozen=True)
class SlidingModeObserverConfig:
    """Gains of (27) (paper, Figs 7–11: γ1o = 2, λ1o = 0.1, λ2o = 5, α = (2, 2, 1))."""

    gamma1o: float = 2.0
    lambda1o: float = 0.1
    lambda2o: float = 5.0
    alpha1: float = 2.0
    alpha2: float = 2.0
    alpha3: float = 1.0
    compensation: bool = False

    def __post_init__(self) -> None:
        for name in ("gamma1o", "lambda1o", "lambda2o"):
            require_positive(name, getattr(self, name))
        for name in ("alpha1", "alpha2", "alpha3"):
            if getattr(self, name) < 0:
                raise ConfigError(f"{name}={getattr(self, name)} must be ≥ 0")


class SlidingModeObserver(Observer):
    """Observer (27). The controller sets :attr:`W` and ``Lambda`` before :meth:`input`."""

    needs_torque = True
    log_state = True

    def __init__(self, nv: int, dt: float, lam: FloatArray,
                 config: SlidingModeObserverConfig | None = None) -> None:
        super().__init__(nv, dt)
        self.config = config or SlidingModeObserverConfig()
        self.lam = np.asarray(lam, dtype=float)
        self.W = np.zeros((nv, nv))
        self.v_comp = np.zeros(nv)
        self.e_tilde = np.zeros(nv)

    def _reset(self, q0: FloatArray, v0: FloatArray | None = None,
              ref: ReferenceSample | None = None) -> None:
        self.q1 = np.asarray(q0, dtype=float).copy()
        self.q2 = zeros_if_none(v0, self.nv)
        self._q = self.q1.copy()
        self._ref: ReferenceSample | None = ref

    def _update(
        self, q_meas: FloatArray, ref: ReferenceSample | None = None
    ) -> tuple[FloatArray, FloatArray]:
        self._q = np.asarray(q_meas, dtype=float).copy()
        self._ref = ref
        self.e_tilde = self.q1 - self._q
        return self.q1.copy(), self.q2.copy()

    def s_hat(self) -> FloatArray:
        ref = self._ref
        qd, qdd = (np.zeros(self.nv), np.zeros(self.nv)) if ref is None else (ref.q, ref.qd)
        return (self.q2 - qdd) + self.lam * (self._q - qd)

    def input(self, tau: FloatArray) -> None:
        c = self.config
        sgn = np.sign(self.e_tilde)
        s_hat = self.s_hat()
        # v is always computed (and logged); it enters the observer only with compensation
        n2 = float(np.linalg.norm(self.q2))
        psi = (c.alpha1 * n2 * n2 + 2 * c.alpha1 * n2 * c.lambda1o + c.lambda1o**2
               + c.alpha2 + c.alpha3 * float(np.linalg.norm(tau)))
        self.v_comp = psi * sgn
        dq1 = self.q2 - c.gamma1o * self.e_tilde - c.lambda1o * sgn
        dq2 = -c.lambda2o * sgn - self.W @ s_hat + self.W @ (c.lambda1o * sgn)
        if c.compensation:
            dq2 = dq2 + self.v_comp
        self.q1 = self.q1 + self.dt * dq1
        self.q2 = self.q2 + self.dt * dq2

    def state(self) -> dict[str, FloatArray]:
        return {"e_tilde": self.e_tilde.copy(), "v_comp": self.v_comp.copy()}
