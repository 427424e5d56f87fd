r"""What happens between the controller's torque and the arm: actuator dynamics, and torques
and payloads the controller does not know about.

**Actuators** (:class:`ActuatorConfig`). The torque the motors apply follows the command (after
saturation and torque noise) through a first-order lag of time constant :math:`T_a` with a
torque rate limit :math:`R`, discretized at the control period :math:`\Delta` (the command is
held over it, so the lag's exact solution at the samples is)

.. math:: \tau_a[k] = \tau_a[k-1] + \mathrm{clip}\big((1 - e^{-\Delta/T_a})
          (\tau_c[k] - \tau_a[k-1]),\ \pm R\Delta\big),

and :math:`\tau_a[k]` is held over sample k: a held step of the command reaches
:math:`1 - e^{-(k+1)\Delta/T_a}` of itself after k + 1 samples, a rate-limited one climbs
:math:`R\Delta` per sample. :math:`T_a = 0` and :math:`R = \infty` is no actuator at all (the
command itself, bit for bit). The actuator starts at rest (:math:`\tau_a[-1] = 0`).

**Disturbances** (:class:`DisturbanceConfig`): scheduled external joint torques added to the
applied torque — *impulses* (an angular impulse :math:`J` [N·m·s] delivered over one sample:
:math:`J/\Delta` held for it, so the joint's momentum gains exactly :math:`J` more than it
would have) and *steps* (a torque held for ``step_duration``) at seeded random times in
``[start, end]``, with seeded random signs — and a **payload change**: at ``payload_time`` the
plant's last body gains ``payload`` kg at its centre of mass (the truth changes, the
controller's model does not). The draws come from the run's seed (a third stream beside the
sensor's two: adding disturbances leaves the noise draws as they were).

Both paths run the same arithmetic (:func:`actuator_update` is compiled and shared), and the
result's ``meta["actuation"]`` records the settings and every event.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from ofsmc._validation import FloatArray, broadcast_vector
from ofsmc.errors import ConfigError

__all__ = ["Actuation", "ActuatorConfig", "DisturbanceConfig", "actuator_update"]


def _per_joint(name: str, value) -> None:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        arr = np.array([np.nan])
    ok = (arr.ndim <= 1 and arr.size > 0 and bool(np.all(np.isfinite(arr)))
          and bool(np.all(arr >= 0)))
    if not ok:
        raise ConfigError(f"{name}={value!r}: expected finite values ≥ 0, a scalar or one "
                          "per joint")


@dataclass(frozen=True)
class ActuatorConfig:
    """The actuators' torque response (module description).

    Attributes:
        time_constant: T_a [s] of the first-order lag (0: none); scalar or per joint.
        rate_limit: R, the largest |dτ/dt| [N·m/s] (``None``: none); scalar or per joint.
    """

    time_constant: float | tuple[float, ...] = 0.0
    rate_limit: float | tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        _per_joint("actuator.time_constant", self.time_constant)
        if self.rate_limit is not None:
            _per_joint("actuator.rate_limit", self.rate_limit)
            if np.any(np.asarray(self.rate_limit, dtype=float) == 0):
                raise ConfigError(f"actuator.rate_limit={self.rate_limit!r}: a rate limit of "
                                  "0 applies no torque at all; expected > 0 (None: none)")

    @property
    def active(self) -> bool:
        return bool(np.any(np.asarray(self.time_constant, dtype=float) > 0)
                    or self.rate_limit is not None)

    def as_dict(self) -> dict:
        return {"time_constant": _plain(self.time_constant),
                "rate_limit": None if self.rate_limit is None else _plain(self.rate_limit)}


@dataclass(frozen=True)
class DisturbanceConfig:
    """External torques and a payload change the controller is not told about (module
    description).

    Attributes:
        impulses: how many impulses, at seeded random times in ``[start, end]``.
        impulse: their angular impulse per joint [N·m·s] (scalar or per joint; each joint's
            sign drawn at random per event).
        steps: how many torque steps, at seeded random times in ``[start, end]``.
        step: their torque per joint [N·m] (scalar or per joint, random signs).
        step_duration: how long each step is held [s].
        payload: mass [kg] added to the last body at ``payload_time`` (0: none).
        payload_time: when the payload arrives [s].
        start, end: the window of the random times [s] (``end`` None: the run's end).
    """

    impulses: int = 0
    impulse: float | tuple[float, ...] = 0.0
    steps: int = 0
    step: float | tuple[float, ...] = 0.0
    step_duration: float = 0.2
    payload: float = 0.0
    payload_time: float = 0.0
    start: float = 1.0
    end: float | None = None

    def __post_init__(self) -> None:
        for name in ("impulses", "steps"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 0:
                raise ConfigError(f"disturbance.{name}={value!r}: expected a whole number ≥ 0")
        _per_joint("disturbance.impulse", self.impulse)
        _per_joint("disturbance.step", self.step)
        for name in ("step_duration", "payload", "payload_time", "start"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and not isinstance(value, bool)
                    and math.isfinite(value) and value >= 0):
                raise ConfigError(f"disturbance.{name}={value!r}: expected a finite value ≥ 0")
        if self.end is not None and not (math.isfinite(self.end) and self.end > self.start):
            raise ConfigError(f"disturbance.end={self.end!r}: expected > start={self.start}")

    @property
    def active(self) -> bool:
        return bool(self.impulses or self.steps or self.payload > 0)

    def as_dict(self) -> dict:
        return {"impulses": int(self.impulses), "impulse": _plain(self.impulse),
                "steps": int(self.steps), "step": _plain(self.step),
                "step_duration": self.step_duration, "payload": self.payload,
                "payload_time": self.payload_time, "start": self.start, "end": self.end}


def _plain(x):
    arr = np.asarray(x, dtype=float)
    return float(arr) if arr.ndim == 0 else arr.tolist()


class Actuation:
    """A run's actuators and disturbances, drawn before the loop (seeded): the lag's
    coefficients, the external torque of every sample (``w_ext``, ``(n, nv)`` or empty) and
    the sample from which the payload is on (``k_payload``, ``n`` when never)."""

    def __init__(self, actuator: ActuatorConfig, disturbance: DisturbanceConfig, nv: int,
                 n_samples: int, dt: float, seed: int) -> None:
        self.actuator, self.disturbance = actuator, disturbance
        self.nv, self.n, self.dt = nv, n_samples, dt
        T = broadcast_vector("actuator.time_constant", actuator.time_constant, nv)
        R = np.asarray(math.inf if actuator.rate_limit is None else actuator.rate_limit,
                       dtype=float)  # inf: no limit
        R = np.full(nv, float(R)) if R.ndim == 0 else R.copy()
        if R.shape != (nv,):
            raise ConfigError(f"actuator.rate_limit={actuator.rate_limit!r}: expected a scalar "
                              f"or {nv} values (one per joint)")
        with np.errstate(divide="ignore", over="ignore"):
            #: the lag's gain per sample, 1 − e^{−Δ/T} (1: no lag)
            self.alpha = np.where(T > 0, -np.expm1(-dt / np.where(T > 0, T, 1.0)), 1.0)
        #: the largest change per sample [N·m] (inf: no limit)
        self.rate_dt = R * dt
        self.active = actuator.active
        self.state = np.zeros(nv)  # τ_a[k − 1]: at rest
        self.events: list[dict] = []
        self.w_ext = self._external(seed)
        d = disturbance
        self.k_payload = (min(n_samples, math.ceil(d.payload_time / dt - 1e-9))
                          if d.payload > 0 else n_samples)

    def _external(self, seed: int) -> FloatArray:
        d, n, dt, nv = self.disturbance, self.n, self.dt, self.nv
        if not (d.impulses or d.steps):
            return np.zeros((0, nv))
        rng = np.random.default_rng(np.random.SeedSequence(seed).spawn(3)[2])
        end = n * dt if d.end is None else min(d.end, n * dt)
        w = np.zeros((n, nv))
        jmag = broadcast_vector("disturbance.impulse", d.impulse, nv)
        smag = broadcast_vector("disturbance.step", d.step, nv)
        for kind, count in (("impulse", d.impulses), ("step", d.steps)):
            for _ in range(count):
                t = float(rng.uniform(d.start, max(end, d.start)))
                sign = rng.choice((-1.0, 1.0), size=nv)
                k0 = min(n - 1, round(t / dt))
                if kind == "impulse":
                    w[k0] += sign * jmag / dt  # J over one sample
                    value = (sign * jmag).tolist()
                else:
                    k1 = min(n, k0 + max(1, round(d.step_duration / dt)))
                    w[k0:k1] += sign * smag
                    value = (sign * smag).tolist()
                self.events.append({"kind": kind, "t": round(k0 * dt, 12), "value": value})
        self.events.sort(key=lambda e: e["t"])
        return w

    def apply(self, k: int, tau: FloatArray) -> FloatArray:
        """The motors' torque over sample ``k`` for the command ``tau`` (advances the actuator
        state; the command itself when there is no actuator)."""
        if not self.active:
            return tau
        out = np.empty(self.nv)
        actuator_update(self.state, np.ascontiguousarray(tau, dtype=float), self.alpha,
                        self.rate_dt, out)
        return out

    def external(self, k: int) -> FloatArray | None:
        """The external torque over sample ``k`` (``None``: none in this run)."""
        return self.w_ext[k] if self.w_ext.shape[0] else None

    def describe(self) -> dict:
        """What the result files record (``meta["actuation"]``)."""
        return {"actuator": self.actuator.as_dict(), "disturbance": self.disturbance.as_dict(),
                "events": self.events,
                "payload_sample": None if self.k_payload >= self.n else int(self.k_payload)}


@njit(cache=True)
def actuator_update(state, cmd, alpha, rate_dt, out):
    """One sample of the actuators (module description): ``out = state = τ_a[k]`` from
    ``state = τ_a[k − 1]`` and the command ``cmd``."""
    for i in range(cmd.size):
        if alpha[i] == 1.0 and rate_dt[i] == math.inf:  # this joint has no actuator model
            state[i] = cmd[i]
            out[i] = cmd[i]
            continue
        step = alpha[i] * (cmd[i] - state[i])
        if step > rate_dt[i]:
            step = rate_dt[i]
        elif step < -rate_dt[i]:
            step = -rate_dt[i]
        state[i] = state[i] + step
        out[i] = state[i]
