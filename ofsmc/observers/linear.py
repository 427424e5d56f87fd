r"""The model-free linear high-gain observer (9) and the model-based observer (26).

Both work per joint in error coordinates :math:`e_1 = q - q_d`, fed by the measured :math:`e_1`:

.. math::

    \dot{\hat e}_1 = \hat e_2 + \frac{H_1}{\epsilon}(e_1 - \hat e_1), \qquad
    \dot{\hat e}_2 = \frac{H_2}{\epsilon^2}(e_1 - \hat e_1) \; [+\, f]

which is linear time-invariant, so it is discretized exactly: with the measurement held over a
sample (zero-order hold), :math:`x_{k+1} = A_d x_k + B_d e_{1,k} + F_d f_k` with
:math:`[A_d\; B_d\; F_d]` from one matrix exponential. The estimate returned at sample k is the
continuous observer's state at :math:`t_k`, driven by the held measurements before it. The
update runs as one compiled kernel (:mod:`ofsmc.observers.kernels`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from ofsmc._validation import FloatArray, broadcast_vector, require_positive
from ofsmc.errors import ConfigError
from ofsmc.observers.base import (
    Observer,
    ReferenceSample,
    VelocityForm,
    compiled_start,
    zeros_if_none,
)
from ofsmc.observers.kernels import LINEAR, MODEL_BASED, propagate_and_read

__all__ = ["LinearObserver", "LinearObserverConfig", "ModelBasedObserver", "discretize"]


@dataclass(frozen=True)
class LinearObserverConfig:
    """Gains of observer (9).

    Attributes:
        H1, H2: gains (scalar or per joint); ``A_o = [[-H1, 1], [-H2, 0]]`` is Hurwitz iff both
            are > 0.
        epsilon: small parameter ε > 0 [s]; the observer's natural frequency is √H2 / ε [rad/s].
    """

    H1: float | tuple[float, ...] = 1.0
    H2: float | tuple[float, ...] = 1.0
    epsilon: float = 0.01

    def __post_init__(self) -> None:
        require_positive("epsilon", self.epsilon)
        for name in ("H1", "H2"):
            value = np.asarray(getattr(self, name), dtype=float)
            if not np.all(value > 0):
                raise ConfigError(
                    f"{name}={getattr(self, name)} must be > 0 so that A_o = [[-H1, 1], [-H2, 0]] "
                    "is Hurwitz"
                )

    def natural_frequency(self, nv: int) -> FloatArray:
        """√H2 / ε per joint [rad/s]."""
        return np.sqrt(broadcast_vector("H2", self.H2, nv)) / self.epsilon

    def continuous_matrices(self, nv: int) -> tuple[FloatArray, FloatArray, FloatArray]:
        """``(A, B, F)`` of the per-joint-interleaved state ``[ê1_1, ê2_1, ê1_2, ...]``."""
        with np.errstate(over="ignore", divide="ignore"):  # ε so small it overflows: inf,
            h1 = broadcast_vector("H1", self.H1, nv) / self.epsilon  # refused by discretize
            h2 = broadcast_vector("H2", self.H2, nv) / self.epsilon**2
        A = np.zeros((2 * nv, 2 * nv))
        B = np.zeros((2 * nv, nv))
        F = np.zeros((2 * nv, nv))
        for j in range(nv):
            A[2 * j : 2 * j + 2, 2 * j : 2 * j + 2] = [[-h1[j], 1.0], [-h2[j], 0.0]]
            B[2 * j : 2 * j + 2, j] = [h1[j], h2[j]]
            F[2 * j + 1, j] = 1.0
        return A, B, F


def discretize(A: FloatArray, B: FloatArray, dt: float) -> tuple[FloatArray, FloatArray]:
    """Exact zero-order-hold discretization: ``expm([[A, B], [0, 0]] dt)``.

    Raises:
        ConfigError: the matrix exponential is not finite (gains so large, e.g. ε = 1e-300,
            that ``A dt`` overflows).
    """
    n, m = B.shape
    big = np.zeros((n + m, n + m))
    big[:n, :n] = A
    big[:n, n:] = B
    e = None
    with np.errstate(all="ignore"):
        if np.all(np.isfinite(big * dt)):
            try:
                e = scipy.linalg.expm(big * dt)
            except (np.linalg.LinAlgError, ValueError, OverflowError):
                e = None
    if e is None or not np.all(np.isfinite(e)):
        raise ConfigError(
            f"the observer cannot be discretized at dt={dt:g} s: its gains times dt reach "
            f"{np.max(np.abs(big)) * dt:.3g} and the matrix exponential overflows; raise "
            "epsilon or lower H1, H2 (its natural frequency √H2/ε must stay well below "
            "1e100 rad/s)")
    return e[:n, :n], e[:n, n:]


class LinearObserver(Observer):
    """Model-free linear observer (9), exact ZOH discretization at the sample period."""

    def __init__(self, nv: int, dt: float, config: LinearObserverConfig | None = None) -> None:
        super().__init__(nv, dt)
        require_positive("dt", dt)
        self.config = config or LinearObserverConfig()
        A, B, F = self.config.continuous_matrices(nv)
        self.A, self.B, self.F = A, B, F
        Ad, BFd = discretize(A, np.hstack([B, F]), dt)
        # Reorder to state [ê1 (nv), ê2 (nv)] so the estimates are contiguous slices.
        perm = np.concatenate([np.arange(0, 2 * nv, 2), np.arange(1, 2 * nv, 2)])
        self.Ad = Ad[np.ix_(perm, perm)]
        self.Bd = BFd[perm, :nv]
        self.Fd = BFd[perm, nv:]
        self.Ad, self.Bd, self.Fd = (np.ascontiguousarray(m) for m in (self.Ad, self.Bd, self.Fd))
        self._x = np.zeros(2 * nv)
        self._zero = np.zeros(nv)
        self._e1_held: FloatArray | None = None
        self._f_held: FloatArray | None = None
        self._last: tuple = (None, None, None)

    def _reset(self, q0: FloatArray, v0: FloatArray | None = None,
              ref: ReferenceSample | None = None) -> None:
        q0 = np.asarray(q0, dtype=float)
        v0 = zeros_if_none(v0, self.nv)
        if ref is not None:
            q0, v0 = q0 - ref.q, v0 - ref.qd
        self._x = np.concatenate([q0, v0])
        self._e1_held = None
        self._f_held = None

    def _update(
        self, q_meas: FloatArray, ref: ReferenceSample | None = None
    ) -> tuple[FloatArray, FloatArray]:
        held, f_held = self._e1_held, self._f_held
        if ref is None:
            qd = qd_d = self._zero
        else:
            qd, qd_d = ref.q, ref.qd
        n = self.nv
        x, e1, q_hat, v_hat = np.empty(2 * n), np.empty(n), np.empty(n), np.empty(n)
        propagate_and_read(
            self._x, self.Ad, self.Bd, self._zero if held is None else held, self.Fd,
            self._zero if f_held is None else f_held, held is not None, f_held is not None,
            np.ascontiguousarray(q_meas, dtype=float), qd, qd_d, x, e1, q_hat, v_hat)
        self._x, self._e1_held = x, e1
        self._last = (q_hat, v_hat, ref)
        return q_hat, v_hat

    def state_arrays(self) -> tuple[FloatArray, ...]:
        return tuple(x for x in (self._x, self._e1_held, self._f_held) if x is not None)

    @property
    def e_hat(self) -> tuple[FloatArray, FloatArray]:
        """The error-coordinate estimates ``(ê1, ê2)`` (copies)."""
        return self._x[: self.nv].copy(), self._x[self.nv :].copy()

    def state(self) -> dict[str, FloatArray]:
        e1, e2 = self.e_hat
        return {"e1_hat": e1, "e2_hat": e2}

    def compiled_form(self) -> VelocityForm:
        return VelocityForm(LINEAR, {"Ad": self.Ad, "Bd": self.Bd, "Fd": self.Fd})

    def compiled_start(self, q0: FloatArray, v0: FloatArray, ref: ReferenceSample
                       ) -> dict[str, FloatArray]:
        """ê(0) = (q0 − q_d(t0), v0 − q̇_d(t0)), as :meth:`~ofsmc.observers.Observer.reset`
        starts."""
        st = compiled_start(q0, v0)
        st["x"] = np.concatenate([q0 - ref.q, v0 - ref.qd])
        return st

    def load_compiled(self, state, started: bool, f_ready: bool) -> None:
        n = self.nv
        self._x = state.x.copy()
        self._e1_held = state.held[:n].copy() if started else None
        self._f_held = state.held[n:].copy() if f_ready else None


class ModelBasedObserver(LinearObserver):
    r"""Nonlinear model-based observer (26): observer (9) plus the model's acceleration,

    .. math:: f = \hat M^{-1}(\hat q)\,[\tau - \hat C(\hat q, \hat{\dot q})\hat{\dot q}
              - \hat g(\hat q)] - \ddot q_d,

    with the observer's own fixed model (``model``, e.g. ``robot.with_theta(θ̂_obs)``), one
    forward-dynamics call per sample, held over the sample like the measurement.
    """

    needs_torque = True

    def __init__(self, model, dt: float, config: LinearObserverConfig | None = None) -> None:
        super().__init__(model.nv, dt, config)
        self.model = model

    def compiled_form(self) -> VelocityForm:
        """(9)'s matrices and its own model's compiled tree (raises
        :class:`~ofsmc.errors.TreeUnsupported` when that model does not compile)."""
        tree = self.model.compiled_tree()
        form = super().compiled_form()
        form.arrays.update(model=(tree.parent, tree.kind, tree.axis, tree.rot, tree.pos,
                                  tree.gravity), pi=tree.pi, armature=tree.armature)
        return VelocityForm(MODEL_BASED, form.arrays)

    def input(self, tau: FloatArray) -> None:
        q_hat, v_hat, ref = self._last
        acc = self.model.forward_dynamics(q_hat, v_hat, tau)
        self._f_held = acc if ref is None else acc - ref.qdd
