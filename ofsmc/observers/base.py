"""The observer interface: ``reset`` once, ``update`` at every sample."""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from ofsmc._validation import FloatArray, as_vector
from ofsmc.errors import ConfigError, MeasurementError

__all__ = ["Observer", "ReferenceSample", "VelocityForm", "compiled_start"]


class VelocityForm(NamedTuple):
    """What a velocity source hands over to the compiled control sample: its code
    (:mod:`ofsmc.observers.kernels`) and the arrays it reads (names of
    :class:`~ofsmc.observers.kernels.VelocityConstants`; the rest are placeholders)."""

    code: int
    arrays: dict


def compiled_start(q0: FloatArray, v0: FloatArray) -> dict[str, FloatArray]:
    """The compiled state of a velocity source at reset (the names of
    :class:`~ofsmc.observers.kernels.VelocityState`): Levant at ``(q0, v0)``, the difference's
    first sample giving ``v0``, the rest zero."""
    n = q0.size
    return {"x": np.zeros(2 * n), "held": np.zeros(2 * n), "prev": np.zeros(n),
            "z0": q0.copy(), "z1": v0.copy(), "vd0": v0.copy()}


class ReferenceSample(NamedTuple):
    """The desired trajectory at one sample: ``q_d`` [rad], ``qd_d`` [rad/s], ``qdd_d`` [rad/s²].

    A NamedTuple rather than a frozen dataclass: it is built at every control sample.
    """

    q: FloatArray
    qd: FloatArray
    qdd: FloatArray


class Observer(ABC):
    """Estimates joint positions and velocities from sampled position measurements.

    Subclasses implement ``_reset`` and ``_update``; the public
    :meth:`~ofsmc.observers.Observer.reset` and
    :meth:`~ofsmc.observers.Observer.update` check their inputs once, so the arithmetic never sees
    an unchecked size.
    ``update`` is called once per control sample with the measured position (and the reference,
    for observers in error coordinates);
    it returns ``(q̂, q̂̇)`` at that sample. Observers that use the torque (``needs_torque``)
    receive the torque commanded for the coming sample through :meth:`input`.

    Attributes:
        nv: number of joints.
        dt: sample period [s].
        needs_torque: whether :meth:`~ofsmc.observers.Observer.update` uses ``tau``.
    """

    needs_torque: bool = False
    #: whether :meth:`state` holds more than (q̂, q̂̇) and should be logged every sample
    log_state: bool = False

    def __init__(self, nv: int, dt: float) -> None:
        self.nv = nv
        self.dt = dt

    def reset(self, q0: ArrayLike, v0: ArrayLike | None = None,
              ref: ReferenceSample | None = None) -> None:
        """Start from position ``q0`` [rad] and velocity ``v0`` [rad/s] (default 0); must come
        before the first :meth:`~ofsmc.observers.Observer.update`."""
        q0 = as_vector("q0", q0, self.nv, error=MeasurementError)
        v0 = None if v0 is None else as_vector("v0", v0, self.nv, error=MeasurementError)
        self._reset(q0.copy(), None if v0 is None else v0.copy(), ref)
        self._ready = True

    def update(
        self, q_meas: ArrayLike, ref: ReferenceSample | None = None
    ) -> tuple[FloatArray, FloatArray]:
        """Take the measurement at this sample (a finite vector of length ``nv``); return
        ``(q̂, q̂̇)``."""
        if not getattr(self, "_ready", False):
            raise ConfigError(f"{type(self).__name__}: call reset(q0) before the first update()")
        return self._update(as_vector("q_meas", q_meas, self.nv, error=MeasurementError), ref)

    def state_arrays(self) -> tuple[FloatArray, ...]:
        """The arrays that carry the observer's state from one sample to the next (what a
        non-finite step would poison); subclasses list theirs."""
        return ()

    def update_trusted(self, q_meas: FloatArray, ref: ReferenceSample | None = None
                       ) -> tuple[FloatArray, FloatArray]:
        """:meth:`~ofsmc.observers.Observer.update` for a caller that has already checked
        ``q_meas`` (a finite float64
        vector of length ``nv``) and called :meth:`~ofsmc.observers.Observer.reset`: the
        controller's step."""
        return self._update(q_meas, ref)

    def is_finite(self) -> bool:
        """Whether the observer's state is finite (checked after each controller step; a state
        beyond 1e154 counts as non-finite: it overflows the check's square)."""
        for value in self.state_arrays():
            if value is not None and not math.isfinite(float(value.ravel() @ value.ravel())):
                return False
        return True

    @abstractmethod
    def _reset(self, q0: FloatArray, v0: FloatArray | None,
               ref: ReferenceSample | None) -> None:
        """Set the initial state (``q0``, ``v0`` checked copies)."""

    @abstractmethod
    def _update(self, q_meas: FloatArray, ref: ReferenceSample | None
                ) -> tuple[FloatArray, FloatArray]:
        """The update with a checked measurement."""

    # ---------------------------------------------------------------- the compiled form

    def compiled_form(self) -> VelocityForm:
        """The source's compiled form (:class:`~ofsmc.observers.base.VelocityForm`).

        Raises:
            NoCompiledForm: this source runs only in Python (its controller steps in Python).
        """
        from ofsmc.errors import NoCompiledForm

        raise NoCompiledForm(f"the velocity source {type(self).__name__} has no compiled form")

    def compiled_start(self, q0: FloatArray, v0: FloatArray, ref: ReferenceSample
                       ) -> dict[str, FloatArray]:
        """Its compiled state at :meth:`~ofsmc.observers.Observer.reset` with ``(q0, v0)`` and the
        reference at t0 (the
        same start as :meth:`~ofsmc.observers.Observer.reset`)."""
        return compiled_start(q0, v0)

    def load_compiled(self, state, started: bool, f_ready: bool) -> None:  # noqa: B027
        """Take the compiled sample's state (a
        :class:`~ofsmc.observers.kernels.VelocityState` of views; ``started``: it has seen a
        sample; ``f_ready``: (26)'s acceleration is held), so that reading the observer after
        compiled steps tells the truth."""

    def input(self, tau: FloatArray) -> None:  # noqa: B027 - optional hook
        """The torque [N·m] held over the coming sample (used by model-based observers)."""

    def state(self) -> dict[str, FloatArray]:
        """Internal states for logging (copies)."""
        return {}


def zeros_if_none(v: FloatArray | None, n: int) -> FloatArray:
    return np.zeros(n) if v is None else np.asarray(v, dtype=float).copy()
