r"""The sliding-mode observer (27), the paper's comparison, n-link form, in the reading that
reproduces Figs 7–11 (SPEC §2, §6):

.. math::

    \dot{\hat q}_1 &= \hat q_2 - \gamma_{1o}\tilde e - \lambda_{1o}\,\mathrm{sgn}(\tilde e), \\
    \dot{\hat q}_2 &= -\lambda_{2o}\,\mathrm{sgn}(\tilde e)
        + W\,(\hat s - \lambda_{1o}\,\mathrm{sgn}(\tilde e)) + v, \qquad
    v = -\psi\,\mathrm{sgn}(\tilde e),

with :math:`\tilde e = \hat q_1 - q` (the paper's sign), :math:`\hat s = (\hat q_2 - \dot q_d) +
\Lambda(q - q_d)`, :math:`W = -(\hat M(q)\Lambda + \hat C(q, \dot q_r) + \mathcal K)` (given by the
controller, which owns θ̂) and
:math:`\psi = \alpha_1|\hat q_2|^2 + 2\alpha_1|\hat q_2|\lambda_{1o} + \lambda_{1o}^2 + \alpha_2 +
\alpha_3|\tau|`.

Two signs differ from the printed text, which keeps them as options (named scenarios):

- ``model_sign=-1`` is the printed :math:`-W(\hat s - \lambda_{1o}\mathrm{sgn}\,\tilde e)`. With it
  the observer does not copy the closed loop under (28) (−Wŝ is positive feedback on q̂2) and the
  loop escapes at the first reference switch at 1 ms.
- ``compensation="printed"`` is the printed :math:`v = +\psi\,\mathrm{sgn}(\tilde e)`: ψ bounds
  |q̈|, so the term that dominates it must oppose the error like :math:`-\lambda_{2o}\mathrm{sgn}`;
  pushed the other way the observer escapes within a tenth of a second.
  ``compensation="off"`` drops v (it is still computed and logged, so its discontinuity shows).

Discontinuous, so integrated by explicit Euler at the sample period, as a fixed-step Simulink
model would.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ofsmc._validation import FloatArray, require_positive
from ofsmc.errors import ConfigError
from ofsmc.observers.base import Observer, ReferenceSample, zeros_if_none

__all__ = ["COMPENSATIONS", "SlidingModeObserver", "SlidingModeObserverConfig", "smo_psi"]

#: how the compensation v enters (27): opposing the error (pinned), the printed sign, or not at all
COMPENSATIONS = ("oppose", "printed", "off")


@dataclass(frozen=True)
class SlidingModeObserverConfig:
    """Gains of (27) (paper, Figs 7–11: γ1o = 2, λ1o = 0.1, λ2o = 5, α = (2, 2, 1)) and the
    reading of its two disputed signs (defaults: the pinned reading of SPEC §2).

    Attributes:
        gamma1o, lambda1o, lambda2o: observer gains (> 0).
        alpha1, alpha2, alpha3: the bound ψ's coefficients (≥ 0).
        compensation: ``"oppose"`` (v = −ψ sgn ẽ, pinned), ``"printed"`` (v = +ψ sgn ẽ) or
            ``"off"``.
        model_sign: +1 for the pinned ``+W(ŝ − λ1o sgn ẽ)``, −1 for the printed ``−W(...)``.
    """

    gamma1o: float = 2.0
    lambda1o: float = 0.1
    lambda2o: float = 5.0
    alpha1: float = 2.0
    alpha2: float = 2.0
    alpha3: float = 1.0
    compensation: str = "oppose"
    model_sign: float = 1.0

    def __post_init__(self) -> None:
        for name in ("gamma1o", "lambda1o", "lambda2o"):
            require_positive(name, getattr(self, name))
        for name in ("alpha1", "alpha2", "alpha3"):
            if not getattr(self, name) >= 0:
                raise ConfigError(f"{name}={getattr(self, name)} must be ≥ 0")
        if self.compensation not in COMPENSATIONS:
            raise ConfigError(f"compensation={self.compensation!r} must be one of "
                              f"{', '.join(COMPENSATIONS)}")
        if self.model_sign not in (1.0, -1.0):
            raise ConfigError(f"model_sign={self.model_sign} must be +1 (pinned) or -1 (printed)")

    @property
    def v_sign(self) -> float:
        """The sign with which ψ sgn(ẽ) enters dq̂2/dt (0 when off)."""
        return {"oppose": -1.0, "printed": 1.0, "off": 0.0}[self.compensation]


def smo_psi(config: SlidingModeObserverConfig, q2: FloatArray, tau: FloatArray) -> float:
    r""":math:`\psi = \alpha_1\|\hat q_2\|^2 + 2\alpha_1\|\hat q_2\|\lambda_{1o} + \lambda_{1o}^2
    + \alpha_2 + \alpha_3\|\tau\|` (eq. 27's bound on the unknown acceleration terms)."""
    c = config
    n2 = float(np.linalg.norm(q2))
    return (c.alpha1 * n2 * n2 + 2 * c.alpha1 * n2 * c.lambda1o + c.lambda1o**2 + c.alpha2
            + c.alpha3 * float(np.linalg.norm(tau)))


class SlidingModeObserver(Observer):
    """Observer (27). The controller gives ``W`` and ŝ (:meth:`set_model`) before
    :meth:`input`; the controller's sliding variables are the single place ŝ is computed."""

    needs_torque = True
    log_state = True

    def __init__(self, nv: int, dt: float, config: SlidingModeObserverConfig | None = None
                 ) -> None:
        super().__init__(nv, dt)
        self.config = config or SlidingModeObserverConfig()
        self.W = np.zeros((nv, nv))
        self.s_hat = np.zeros(nv)
        self.v_comp = np.zeros(nv)
        self.e_tilde = np.zeros(nv)

    def _reset(self, q0: FloatArray, v0: FloatArray | None = None,
               ref: ReferenceSample | None = None) -> None:
        self.q1 = np.asarray(q0, dtype=float).copy()
        self.q2 = zeros_if_none(v0, self.nv)
        self.e_tilde = np.zeros(self.nv)

    def _update(
        self, q_meas: FloatArray, ref: ReferenceSample | None = None
    ) -> tuple[FloatArray, FloatArray]:
        self.e_tilde = self.q1 - q_meas
        return self.q1.copy(), self.q2.copy()

    @property
    def sgn(self) -> FloatArray:
        """sgn(ẽ) at this sample."""
        return np.sign(self.e_tilde)

    def set_model(self, W: FloatArray, s_hat: FloatArray) -> None:
        """The controller's W (n × n) and ŝ at this sample."""
        self.W = W
        self.s_hat = s_hat

    def input(self, tau: FloatArray) -> None:
        c = self.config
        sgn = self.sgn
        # v is always computed (and logged); its sign says how it enters
        self.v_comp = (-1.0 if c.compensation != "printed" else 1.0) * smo_psi(
            c, self.q2, tau) * sgn
        dq1 = self.q2 - c.gamma1o * self.e_tilde - c.lambda1o * sgn
        dq2 = -c.lambda2o * sgn + c.model_sign * (self.W @ (self.s_hat - c.lambda1o * sgn))
        if c.compensation != "off":
            dq2 = dq2 + self.v_comp
        self.q1 = self.q1 + self.dt * dq1
        self.q2 = self.q2 + self.dt * dq2

    def state(self) -> dict[str, FloatArray]:
        return {"e_tilde": self.e_tilde.copy(), "v_comp": self.v_comp.copy()}

    def state_arrays(self) -> tuple[FloatArray, ...]:
        return (self.q1, self.q2)
