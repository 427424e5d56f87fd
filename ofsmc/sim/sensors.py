"""Measurement and actuation models: band-limited white noise, quantization, delay.

Noise is "band-limited white noise as Simulink makes it": a Gaussian drawn once per sample and
held over it, standard deviation σ (noise power σ²·Ts). All draws come from one seeded generator,
made before the loop, so a seed gives bit-identical runs.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from ofsmc._validation import FloatArray, broadcast_vector
from ofsmc.errors import ConfigError

__all__ = ["NoiseConfig", "Sensor"]


@dataclass(frozen=True)
class NoiseConfig:
    """Measurement and input disturbances.

    Attributes:
        sigma_q: standard deviation of the position noise [rad] (scalar or per joint).
        sigma_tau: standard deviation of the torque noise added to the applied torque [N·m].
        counts_per_rev: encoder resolution (counts per revolution); ``None`` for none.
        delay: measurement delay [samples] (the controller sees q from ``delay`` samples ago).
    """

    sigma_q: float | tuple[float, ...] = 0.0
    sigma_tau: float | tuple[float, ...] = 0.0
    counts_per_rev: int | None = None
    delay: int = 0

    def __post_init__(self) -> None:
        from ofsmc._validation import as_numbers

        for name in ("sigma_q", "sigma_tau"):
            arr = as_numbers(name, getattr(self, name))
            if not np.all(np.isfinite(arr)) or np.any(arr < 0):
                raise ConfigError(f"{name}={getattr(self, name)} must be ≥ 0 and finite")
        if self.counts_per_rev is not None:
            c = self.counts_per_rev
            if not _whole(c) or c <= 0:
                raise ConfigError(f"counts_per_rev={c!r} must be > 0 (a whole number)")
        if not _whole(self.delay) or self.delay < 0:
            raise ConfigError(f"delay={self.delay!r} must be a whole number of samples ≥ 0")

    @property
    def is_noisy(self) -> bool:
        return bool(np.any(np.asarray(self.sigma_q) > 0) or np.any(np.asarray(self.sigma_tau) > 0))

    def as_dict(self) -> dict:
        return {"sigma_q": _plain(self.sigma_q), "sigma_tau": _plain(self.sigma_tau),
                "counts_per_rev": self.counts_per_rev, "delay": self.delay}


def _whole(x) -> bool:
    return (isinstance(x, int | np.integer | float | np.floating) and not isinstance(x, bool)
            and math.isfinite(x) and int(x) == x)


def _plain(x):
    arr = np.asarray(x, dtype=float)
    return float(arr) if arr.ndim == 0 else arr.tolist()


class Sensor:
    """Draws every noise sample of a run up front and applies quantization and delay."""

    def __init__(self, config: NoiseConfig, nv: int, n_samples: int, seed: int) -> None:
        self.config = config
        seq_q, seq_tau = np.random.SeedSequence(seed).spawn(2)
        sq = broadcast_vector("sigma_q", config.sigma_q, nv)
        st = broadcast_vector("sigma_tau", config.sigma_tau, nv)
        self.w_q = np.random.default_rng(seq_q).standard_normal((n_samples, nv)) * sq \
            if np.any(sq > 0) else None
        self.w_tau = np.random.default_rng(seq_tau).standard_normal((n_samples, nv)) * st \
            if np.any(st > 0) else None
        self._res = None if config.counts_per_rev is None else 2 * np.pi / config.counts_per_rev
        self._buffer: deque[FloatArray] = deque()

    @property
    def resolution(self) -> float | None:
        """Encoder resolution [rad] (``None``: not quantized)."""
        return self._res

    def measure(self, k: int, q: FloatArray) -> FloatArray:
        """The position the controller receives at sample ``k`` for true position ``q``."""
        y = q + self.w_q[k] if self.w_q is not None else q.copy()
        if self._res is not None:
            y = np.round(y / self._res) * self._res
        delay = self.config.delay
        if delay:
            self._buffer.append(y)
            if len(self._buffer) > delay:
                return self._buffer.popleft()
            return self._buffer[0]
        return y

    def actuate(self, k: int, tau: FloatArray) -> FloatArray:
        """The torque reaching the plant over sample ``k`` for commanded ``tau``."""
        if self.w_tau is None:
            return tau
        return tau + self.w_tau[k]
