r"""Desired trajectories: ``ref(t) -> (q_d, q̇_d, q̈_d)``, each of shape ``(nv,)``.

All derivatives are exact (closed form or spline derivatives), never numerical differences.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass, field

import numpy as np
from numba import njit
from numpy.typing import ArrayLike

from ofsmc._validation import FloatArray, broadcast_vector, require_positive
from ofsmc.errors import ConfigError, ShapeError

__all__ = [
    "Constant",
    "FilteredSquareWave",
    "FourierSeries",
    "MinimumJerk",
    "Reference",
    "SampledTrajectory",
    "Sinusoid",
    "SumOfSines",
    "reference_at",
]

#: the codes of :meth:`Reference.compiled` (defined here only)
NOT_COMPILED, SINUSOID, FILTERED_SQUARE, HARMONICS = 0, 1, 2, 3


class Reference(ABC):
    """A desired joint trajectory of ``nv`` joints."""

    nv: int

    @abstractmethod
    def __call__(self, t: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        """``(q_d, q̇_d, q̈_d)`` at time ``t`` [s]: [rad], [rad/s], [rad/s²]."""

    def compiled(self) -> tuple[int, FloatArray]:
        """``(code, parameters)`` of this reference's compiled form in the compiled control
        sample (:mod:`ofsmc.control.sample`, evaluated by :func:`reference_at`):
        :data:`~ofsmc.reference.SINUSOID`, :data:`~ofsmc.reference.FILTERED_SQUARE`,
        :data:`~ofsmc.reference.HARMONICS` (sums of sines, Fourier);
        :data:`~ofsmc.reference.NOT_COMPILED` means none, and the step calls the reference from
        Python
        (~40 µs a sample for a NumPy one, against ~0.2 µs compiled)."""
        return NOT_COMPILED, np.zeros(0)

    def sample(self, times: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Stack the reference at ``times``: three arrays of shape ``(len(times), nv)``."""
        rows = [self(float(t)) for t in np.asarray(times, dtype=float)]
        return tuple(np.array([r[i] for r in rows]) for i in range(3))  # type: ignore[return-value]

    def check_limits(self, robot, duration: float, *, dt: float = 0.01) -> None:
        """Raise :class:`~ofsmc.errors.ConfigError` if the trajectory leaves the robot's position
        or velocity
        limits within ``[0, duration]``; the message names the joint, the time and the values."""
        if robot.nv != self.nv:
            raise ShapeError(f"reference has {self.nv} joints but {robot.name} has {robot.nv}")
        times = np.arange(0.0, duration + 0.5 * dt, dt)
        q, v, _ = self.sample(times)
        for arr, lo, hi, what in (
            (q, robot.position_lower, robot.position_upper, "position"),
            (v, -robot.velocity_limit, robot.velocity_limit, "velocity"),
        ):
            bad = (arr < lo) | (arr > hi)
            if bad.any():
                k, j = np.argwhere(bad)[0]
                raise ConfigError(
                    f"reference leaves the {what} limits of joint {robot.joint_names[j]!r} at "
                    f"t={times[k]:.3f} s: {arr[k, j]:.4g} not in [{lo[j]:.4g}, {hi[j]:.4g}]"
                )


@dataclass(frozen=True)
class Constant(Reference):
    """Hold ``q`` (set-point regulation)."""

    q: FloatArray

    def __post_init__(self) -> None:
        object.__setattr__(self, "q", np.atleast_1d(np.asarray(self.q, dtype=float)))
        object.__setattr__(self, "nv", self.q.size)

    def __call__(self, t: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        z = np.zeros(self.nv)
        return self.q.copy(), z, z.copy()


@dataclass(frozen=True)
class FilteredSquareWave(Reference):
    r"""A square wave through a critically damped 2nd-order filter (the paper's reference).

    The input switches between ``offset + amplitude`` and ``offset − amplitude`` every half
    ``period``, starting high at ``t = 0``; the filter :math:`\omega_n^2 / (s + \omega_n)^2` starts
    at rest at ``offset``. With the step response
    :math:`s(\tau) = 1 - (1 + \omega\tau)e^{-\omega\tau}` and the input's
    jumps :math:`\Delta u_k` at :math:`t_k`, exactly

    .. math::

        q_d(t) = u(t) - \sum_k \Delta u_k (1 + \omega\tau_k) e^{-\omega\tau_k},\quad
        \dot q_d = \sum_k \Delta u_k \omega^2 \tau_k e^{-\omega\tau_k},\quad
        \ddot q_d = \sum_k \Delta u_k \omega^2 (1 - \omega\tau_k) e^{-\omega\tau_k}

    with :math:`\tau_k = t - t_k`.

    Attributes:
        nv: number of joints.
        amplitude: [rad], scalar or per joint (paper: 1).
        period: [s] (paper: 8).
        omega_n: filter bandwidth [rad/s] (paper: 2).
        offset: centre of the wave [rad], scalar or per joint.
    """

    nv: int
    amplitude: float | FloatArray = 1.0
    period: float = 8.0
    omega_n: float = 2.0
    offset: float | FloatArray = 0.0
    _amp: FloatArray = field(init=False, repr=False)
    _off: FloatArray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        require_positive("period", self.period)
        require_positive("omega_n", self.omega_n)
        if self.nv < 1:
            raise ConfigError(f"nv={self.nv} must be ≥ 1")
        object.__setattr__(self, "_amp", broadcast_vector("amplitude", self.amplitude, self.nv))
        object.__setattr__(self, "_off", broadcast_vector("offset", self.offset, self.nv))

    def __call__(self, t: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        n = self.nv
        q, qd, qdd = np.empty(n), np.empty(n), np.empty(n)
        _filtered_square(float(t), self.omega_n, 0.5 * self.period, self._amp, self._off,
                         q, qd, qdd)
        return q, qd, qdd

    def compiled(self) -> tuple[int, FloatArray]:
        return FILTERED_SQUARE, np.concatenate([[self.omega_n, 0.5 * self.period], self._amp,
                                                self._off])

    def sample(self, times: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        times = np.ascontiguousarray(times, dtype=float)
        Q, QD, QDD = (np.empty((times.size, self.nv)) for _ in range(3))
        _filtered_square_many(times, self.omega_n, 0.5 * self.period, self._amp, self._off,
                              Q, QD, QDD)
        return Q, QD, QDD


@njit(cache=True)
def _filtered_square(t, w, half, amp, off, q, qd, qdd):
    n_jumps = math.floor(t / half) + 1 if t >= 0 else 0
    level = 1.0 if n_jumps % 2 == 1 else -1.0  # input level now (in units of amplitude)
    if n_jumps == 0:
        level = 0.0
    pos = level
    vel = 0.0
    acc = 0.0
    # Only jumps with ωτ < 60 contribute anything representable next to the O(1) terms
    # ((1 + ωτ) e^{−ωτ} < 1e-24 beyond); older ones are dropped (the cost of a sample is then
    # a handful of exponentials, however long the run).
    first = max(0, n_jumps - 1 - int(60.0 / (w * half)) - 1)
    for k in range(first, n_jumps):
        du = 1.0 if k == 0 else (-2.0 if k % 2 == 1 else 2.0)
        tau = t - k * half
        decay = math.exp(-w * tau)
        pos -= du * (1.0 + w * tau) * decay
        vel += du * w * w * tau * decay
        acc += du * w * w * (1.0 - w * tau) * decay
    for i in range(amp.size):
        q[i] = off[i] + amp[i] * pos
        qd[i] = amp[i] * vel
        qdd[i] = amp[i] * acc


@njit(cache=True)
def _filtered_square_many(times, w, half, amp, off, Q, QD, QDD):
    """:func:`_filtered_square` at every time (the same arithmetic, row by row)."""
    for k in range(times.size):
        _filtered_square(times[k], w, half, amp, off, Q[k], QD[k], QDD[k])


@dataclass(frozen=True)
class Sinusoid(Reference):
    """``q_d = offset + amplitude · sin(2π f t + phase)`` per joint."""

    nv: int
    amplitude: float | FloatArray = 0.5
    frequency: float | FloatArray = 0.25
    phase: float | FloatArray = 0.0
    offset: float | FloatArray = 0.0

    def __post_init__(self) -> None:
        for name in ("amplitude", "frequency", "phase", "offset"):
            object.__setattr__(self, name, broadcast_vector(name, getattr(self, name), self.nv))
        require_positive("frequency", self.frequency)
        w = 2.0 * np.pi * self.frequency
        object.__setattr__(self, "_w", w)
        object.__setattr__(self, "_aw", self.amplitude * w)
        object.__setattr__(self, "_neg_aww", -self.amplitude * w * w)

    def __call__(self, t: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        n = self.nv
        q, qd, qdd = np.empty(n), np.empty(n), np.empty(n)
        _sinusoid(float(t), self._w, self.phase, self.offset, self.amplitude, self._aw,
                  self._neg_aww, q, qd, qdd)
        return q, qd, qdd

    def compiled(self) -> tuple[int, FloatArray]:
        return SINUSOID, np.concatenate([self._w, self.phase, self.offset, self.amplitude,
                                         self._aw, self._neg_aww])

    def sample(self, times: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        times = np.ascontiguousarray(times, dtype=float)
        Q, QD, QDD = (np.empty((times.size, self.nv)) for _ in range(3))
        for k in range(times.size):  # the kernel fills row k
            _sinusoid(times[k], self._w, self.phase, self.offset, self.amplitude, self._aw,
                      self._neg_aww, Q[k], QD[k], QDD[k])
        return Q, QD, QDD


def _sample_compiled(reference, times: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``reference.sample(times)`` by its compiled form, row by row: the fused loop's table
    and the real-time step's sample are the same numbers, bit for bit."""
    code, ref = reference.compiled()
    times = np.ascontiguousarray(times, dtype=float).ravel()
    Q, QD, QDD = (np.empty((times.size, reference.nv)) for _ in range(3))
    _sample_rows(code, ref, times, Q, QD, QDD)
    return Q, QD, QDD


@njit(cache=True)
def _sample_rows(code, ref, times, Q, QD, QDD):
    for k in range(times.size):
        reference_at(code, ref, times[k], Q[k], QD[k], QDD[k])


@njit(cache=True)
def reference_at(code, ref, t, q, qd, qdd):
    """The compiled reference ``(code, ref)`` of :meth:`Reference.compiled` at ``t`` into
    ``q, qd, qdd`` (nothing for :data:`~ofsmc.reference.NOT_COMPILED`: the caller has filled
    them)."""
    n = q.size
    if code == SINUSOID:
        _sinusoid(t, ref[0:n], ref[n:2 * n], ref[2 * n:3 * n], ref[3 * n:4 * n],
                  ref[4 * n:5 * n], ref[5 * n:6 * n], q, qd, qdd)
    elif code == FILTERED_SQUARE:
        _filtered_square(t, ref[0], ref[1], ref[2:2 + n], ref[2 + n:2 + 2 * n], q, qd, qdd)
    elif code == HARMONICS:
        k = (ref.size - n) // (4 * n)
        m = n * k
        _harmonics(t, ref[:n], ref[n:n + m], ref[n + m:n + 2 * m], ref[n + 2 * m:n + 3 * m],
                   ref[n + 3 * m:], k, q, qd, qdd)


@njit(cache=True)
def _harmonics(t, offset, w, phase, alpha, beta, k, q, qd, qdd):
    r"""A sum of harmonics per joint at t (w, phase, alpha, beta: (n, K) row-major):
    :math:`q_i = c_i + \sum_j \alpha_{ij} \sin\phi_{ij} + \beta_{ij} \cos\phi_{ij}`,
    :math:`\phi_{ij} = \omega_{ij} t + \varphi_{ij}`, and its exact derivatives —
    :class:`SumOfSines` (β = 0) and :class:`FourierSeries` (α = a/ω, β = −b/ω, φ = 0)."""
    for i in range(q.size):
        sq = 0.0
        sv = 0.0
        sa = 0.0
        for j in range(k):
            e = i * k + j
            arg = w[e] * t + phase[e]
            sn, cs = math.sin(arg), math.cos(arg)
            x = alpha[e] * sn + beta[e] * cs
            sq += x
            sv += w[e] * (alpha[e] * cs - beta[e] * sn)
            sa += w[e] * w[e] * x
        q[i] = offset[i] + sq
        qd[i] = sv
        qdd[i] = -sa


@njit(cache=True)
def _sinusoid(t, w, phase, offset, amp, aw, neg_aww, q, qd, qdd):
    for i in range(q.size):
        arg = w[i] * t + phase[i]
        s = math.sin(arg)
        q[i] = offset[i] + amp[i] * s
        qd[i] = aw[i] * math.cos(arg)
        qdd[i] = neg_aww[i] * s


#: the harmonics of :class:`SumOfSines`: multiples of the base frequency (incommensurate, so
#: no two joints' or harmonics' frequencies coincide)
EXCITING_MULTIPLES = (1.0, 1.618034, 2.414214, 3.302776)


@dataclass(frozen=True)
class SumOfSines(Reference):
    r"""A persistently exciting reference: per joint i, a sum of sines

    .. math:: q_{d,i}(t) = c_i + \frac{A_i}{K} \sum_{k=1}^{K} \sin(\omega_{ik} t + \varphi_{ik}),
              \qquad \omega_{ik} = 2\pi f_0\, m_k (1 + 0.13\, i),

    with the multiples ``m_k`` of :data:`~ofsmc.reference.EXCITING_MULTIPLES` and phases ``φ_ik =
    2π(0.37 i +
    0.21 k)``: every joint moves at K distinct, incommensurate frequencies, different from the
    other joints', so the regressor along the run excites every identifiable parameter
    (adaptation converges to the truth). ``|q_d − c| ≤ A`` at all times: with the per-robot
    amplitude (≤ 20 % of each joint's range around its middle) the reference stays inside the
    joint limits.
    """

    nv: int
    amplitude: float | FloatArray = 0.3
    offset: float | FloatArray = 0.0
    frequency: float = 0.1

    def __post_init__(self) -> None:
        require_positive("frequency", self.frequency)
        object.__setattr__(self, "amplitude", broadcast_vector("amplitude", self.amplitude,
                                                               self.nv))
        object.__setattr__(self, "offset", broadcast_vector("offset", self.offset, self.nv))
        i = np.arange(self.nv)[:, None]
        k = np.arange(len(EXCITING_MULTIPLES))[None, :]
        w = 2 * np.pi * self.frequency * np.asarray(EXCITING_MULTIPLES)[None, :] * (1 + 0.13 * i)
        object.__setattr__(self, "_w", w)
        object.__setattr__(self, "_phase", 2 * np.pi * (0.37 * i + 0.21 * k))
        object.__setattr__(self, "_a", self.amplitude[:, None] / w.shape[1])

    def __call__(self, t: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        Q, QD, QDD = self.sample(np.array([float(t)]))
        return Q[0], QD[0], QDD[0]

    @staticmethod
    def speed_per_amplitude(nv: int, frequency: float) -> FloatArray:
        """Per joint, the bound ``|q̇_d,i| ≤ A_i · mean_k ω_ik`` divided by ``A_i`` [1/s] (the
        sines peak together at worst): an amplitude below ``v / this`` keeps ``|q̇_d| ≤ v``."""
        w = 2 * np.pi * frequency * np.asarray(EXCITING_MULTIPLES)[None, :] * (
            1 + 0.13 * np.arange(nv)[:, None])
        return w.mean(axis=1)

    def compiled(self) -> tuple[int, FloatArray]:
        a = np.broadcast_to(self._a, self._w.shape)  # (n, 1): the amplitude per joint
        return HARMONICS, np.concatenate([self.offset, self._w.ravel(), self._phase.ravel(),
                                          a.ravel(), np.zeros(self._w.size)])

    def sample(self, times: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        return _sample_compiled(self, times)


@dataclass(frozen=True)
class MinimumJerk(Reference):
    """A quintic (minimum-jerk) move from ``start`` to ``goal`` over ``[t0, t0 + duration]``,
    held before and after, with zero velocity and acceleration at both ends."""

    start: FloatArray
    goal: FloatArray
    duration: float = 2.0
    t0: float = 0.0

    def __post_init__(self) -> None:
        start = np.atleast_1d(np.asarray(self.start, dtype=float))
        object.__setattr__(self, "start", start)
        object.__setattr__(self, "goal", broadcast_vector("goal", self.goal, start.size))
        object.__setattr__(self, "nv", start.size)
        require_positive("duration", self.duration)

    def __call__(self, t: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        T = self.duration
        s = min(max((t - self.t0) / T, 0.0), 1.0)
        p = 10 * s**3 - 15 * s**4 + 6 * s**5
        inside = 0.0 < s < 1.0
        dp = (30 * s**2 - 60 * s**3 + 30 * s**4) / T if inside else 0.0
        ddp = (60 * s - 180 * s**2 + 120 * s**3) / T**2 if inside else 0.0
        d = self.goal - self.start
        return self.start + p * d, dp * d, ddp * d


class SampledTrajectory(Reference):
    """A trajectory through samples ``(times[k], positions[k])``: a C² cubic spline whose
    derivatives give q̇_d and q̈_d; held at the ends."""

    def __init__(self, times: ArrayLike, positions: ArrayLike, *, bc_type: str = "clamped"):
        from scipy.interpolate import CubicSpline

        t = np.asarray(times, dtype=float)
        q = np.asarray(positions, dtype=float)
        if q.ndim == 1:
            q = q[:, None]
        if t.ndim != 1 or q.shape[0] != t.size or t.size < 2:
            raise ShapeError(
                f"expected times (K,) and positions (K, nv) with K ≥ 2 but found {t.shape} and "
                f"{np.asarray(positions).shape}"
            )
        if np.any(np.diff(t) <= 0):
            raise ConfigError("times must be strictly increasing")
        self.nv = q.shape[1]
        self._t0, self._t1 = float(t[0]), float(t[-1])
        self._spline = CubicSpline(t, q, axis=0, bc_type=bc_type)
        self._d1 = self._spline.derivative(1)
        self._d2 = self._spline.derivative(2)

    def __call__(self, t: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        if t <= self._t0 or t >= self._t1:
            tc = min(max(t, self._t0), self._t1)
            return self._spline(tc), np.zeros(self.nv), np.zeros(self.nv)
        return self._spline(t), self._d1(t), self._d2(t)


@dataclass(frozen=True)
class FourierSeries(Reference):
    r"""A finite Fourier series per joint (Swevers et al. 1997), period ``1/frequency``:

    .. math:: q_i(t) = c_i + \sum_{l=1}^{L} \frac{a_{il}}{\omega l}\sin(\omega l t)
              - \frac{b_{il}}{\omega l}\cos(\omega l t), \qquad \omega = 2\pi f,

    so that ``q̇_i = Σ a_il cos(ωlt) + b_il sin(ωlt)``. The identification's excitation
    trajectory (:func:`ofsmc.ident.excitation_trajectory`) is one.
    """

    center: FloatArray
    a: FloatArray
    b: FloatArray
    frequency: float = 0.1

    def __post_init__(self) -> None:
        require_positive("frequency", self.frequency)
        a, b = np.atleast_2d(np.asarray(self.a, float)), np.atleast_2d(np.asarray(self.b, float))
        center = np.asarray(self.center, float).ravel()
        if a.shape != b.shape or a.shape[0] != center.size:
            raise ConfigError(f"Fourier coefficients a {a.shape} and b {b.shape} must be "
                              f"(joints, harmonics) with {center.size} joints")
        object.__setattr__(self, "a", a)
        object.__setattr__(self, "b", b)
        object.__setattr__(self, "center", center)
        object.__setattr__(self, "nv", center.size)
        object.__setattr__(self, "_w", 2 * np.pi * self.frequency
                           * np.arange(1, a.shape[1] + 1)[None, :])

    def __call__(self, t: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        Q, QD, QDD = self.sample(np.array([float(t)]))
        return Q[0], QD[0], QDD[0]

    def compiled(self) -> tuple[int, FloatArray]:
        w = np.broadcast_to(self._w, self.a.shape)
        return HARMONICS, np.concatenate([self.center, w.ravel(), np.zeros(w.size),
                                          (self.a / w).ravel(), (-self.b / w).ravel()])

    def sample(self, times: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        return _sample_compiled(self, times)
