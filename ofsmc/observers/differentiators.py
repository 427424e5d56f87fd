r"""Velocity from sampled positions without a model: backward difference and Levant's robust
exact differentiator (super-twisting).

Levant's first-order differentiator of a signal f with :math:`|\ddot f| \le L`:

.. math::

    \dot z_0 = -\lambda_1 L^{1/2} |z_0 - f|^{1/2}\,\mathrm{sgn}(z_0 - f) + z_1, \qquad
    \dot z_1 = -\lambda_0 L\,\mathrm{sgn}(z_0 - f),

with :math:`\lambda_1 = 1.5,\ \lambda_0 = 1.1`. It converges in finite time on noise-free
signals (to :math:`O(L\,\Delta t)` when sampled), and its error under noise of size ε is
:math:`O(\sqrt{L\varepsilon})`. Integrated by explicit Euler, one step per sample by default
(more substeps against a held, staircase measurement only add lag).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ofsmc._validation import FloatArray, broadcast_vector, require_positive
from ofsmc.observers.base import Observer, ReferenceSample, VelocityForm, zeros_if_none
from ofsmc.observers.kernels import DIFFERENCE, LEVANT, backward_difference, levant_update

__all__ = ["BackwardDifference", "LevantConfig", "LevantDifferentiator"]


class BackwardDifference(Observer):
    """``v̂_k = (q_k − q_{k−1}) / dt``; the position estimate is the measurement itself.

    This is what the paper's noisy ASMC uses: noise of σ on q gives ~√2 σ / dt on v̂.
    """

    def _reset(self, q0: FloatArray, v0: FloatArray | None = None,
              ref: ReferenceSample | None = None) -> None:
        self._prev: FloatArray | None = None
        self._v0 = zeros_if_none(v0, self.nv)

    def state_arrays(self) -> tuple[FloatArray, ...]:
        return (self._v0,) if self._prev is None else (self._prev, self._v0)

    def _update(
        self, q_meas: FloatArray, ref: ReferenceSample | None = None
    ) -> tuple[FloatArray, FloatArray]:
        if self._prev is None:
            v, prev = self._v0, q_meas.copy()
        else:
            v, prev = np.empty(self.nv), self._prev.copy()
            backward_difference(q_meas, prev, self.dt, v)
        self._prev = prev
        return q_meas.copy(), v

    def compiled_form(self) -> VelocityForm:
        return VelocityForm(DIFFERENCE, {})

    def load_compiled(self, state, started: bool, f_ready: bool) -> None:
        self._prev = state.prev.copy() if started else None


@dataclass(frozen=True)
class LevantConfig:
    """Levant differentiator gains.

    Attributes:
        L: bound on |q̈| per joint [rad/s²] (scalar or per joint).
        lambda0, lambda1: the standard 1.1 and 1.5.
        substeps: Euler substeps per sample.
    """

    L: float | tuple[float, ...] = 50.0
    lambda0: float = 1.1
    lambda1: float = 1.5
    substeps: int = 1

    def __post_init__(self) -> None:
        require_positive("L", self.L)
        require_positive("lambda0", self.lambda0)
        require_positive("lambda1", self.lambda1)
        require_positive("substeps", self.substeps)


class LevantDifferentiator(Observer):
    """Robust exact (super-twisting) differentiator, one per joint, on the measured position."""

    def __init__(self, nv: int, dt: float, config: LevantConfig | None = None) -> None:
        super().__init__(nv, dt)
        require_positive("dt", dt)
        self.config = config or LevantConfig()
        L = broadcast_vector("L", self.config.L, nv)
        self._k1 = self.config.lambda1 * np.sqrt(L)
        self._k0 = self.config.lambda0 * L
        self._h = dt / self.config.substeps
        self._z0 = np.zeros(nv)
        self._z1 = np.zeros(nv)
        self._started = False

    def gains(self) -> tuple[FloatArray, FloatArray, float, int]:
        """``(λ0 L, λ1 √L, h, substeps)`` of the Euler update."""
        return self._k0.copy(), self._k1.copy(), self._h, int(self.config.substeps)

    def _reset(self, q0: FloatArray, v0: FloatArray | None = None,
              ref: ReferenceSample | None = None) -> None:
        self._z0 = np.asarray(q0, dtype=float).copy()
        self._z1 = zeros_if_none(v0, self.nv)
        self._held: FloatArray | None = None

    def _update(
        self, q_meas: FloatArray, ref: ReferenceSample | None = None
    ) -> tuple[FloatArray, FloatArray]:
        if self._held is not None:  # propagate over the last sample with the held measurement
            z0, z1 = self._z0.copy(), self._z1.copy()  # new arrays: the state is never mutated
            levant_update(z0, z1, self._held, self._k0, self._k1, self._h,
                          int(self.config.substeps))
            self._z0, self._z1 = z0, z1
        self._held = np.asarray(q_meas, dtype=float).copy()
        return self._z0.copy(), self._z1.copy()

    def state(self) -> dict[str, FloatArray]:
        return {"z0": self._z0.copy(), "z1": self._z1.copy()}

    def compiled_form(self) -> VelocityForm:
        k0, k1, h, substeps = self.gains()
        return VelocityForm(LEVANT, {"k0": k0, "k1": k1, "h": h, "substeps": substeps})

    def load_compiled(self, state, started: bool, f_ready: bool) -> None:
        self._z0, self._z1 = state.z0.copy(), state.z1.copy()
        self._held = state.held[:self.nv].copy() if started else None

    def state_arrays(self) -> tuple[FloatArray, ...]:
        return (self._z0, self._z1) if self._held is None else (self._z0, self._z1, self._held)
