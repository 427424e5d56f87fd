"""The observer interface: ``reset`` once, ``update`` at every sample."""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import NamedTuple

import numpy as np

from ofsmc._validation import FloatArray

__all__ = ["Observer", "ReferenceSample"]


class ReferenceSample(NamedTuple):
    """The desired trajectory at one sample: ``q_d`` [rad], ``qd_d`` [rad/s], ``qdd_d`` [rad/s²].

    A NamedTuple rather than a frozen dataclass: it is built at every control sample.
    """

    q: FloatArray
    qd: FloatArray
    qdd: FloatArray


class Observer(ABC):
    """Estimates joint positions and velocities from sampled position measurements.

    Subclasses implement :meth:`reset` and :meth:`update`. ``update`` is called once per control
    sample with the measured position (and the reference, for observers in error coordinates);
    it returns ``(q̂, q̂̇)`` at that sample. Observers that use the torque (``needs_torque``)
    receive the torque commanded for the coming sample through :meth:`input`.

    Attributes:
        nv: number of joints.
        dt: sample period [s].
        needs_torque: whether :meth:`update` uses ``tau``.
    """

    needs_torque: bool = False
    #: whether :meth:`state` holds more than (q̂, q̂̇) and should be logged every sample
    log_state: bool = False

    def __init__(self, nv: int, dt: float) -> None:
        self.nv = nv
        self.dt = dt

    @abstractmethod
    def reset(self, q0: FloatArray, v0: FloatArray | None = None,
              ref: ReferenceSample | None = None) -> None:
        """Start from position ``q0`` [rad] and velocity ``v0`` [rad/s] (default 0)."""

    @abstractmethod
    def update(
        self, q_meas: FloatArray, ref: ReferenceSample | None = None
    ) -> tuple[FloatArray, FloatArray]:
        """Take the measurement at this sample; return ``(q̂, q̂̇)``."""

    def input(self, tau: FloatArray) -> None:  # noqa: B027 - optional hook
        """The torque [N·m] held over the coming sample (used by model-based observers)."""

    def state(self) -> dict[str, FloatArray]:
        """Internal states for logging (copies)."""
        return {}


def zeros_if_none(v: FloatArray | None, n: int) -> FloatArray:
    return np.zeros(n) if v is None else np.asarray(v, dtype=float).copy()
