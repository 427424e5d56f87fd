"""An exciting trajectory for identification: a Fourier series per joint within the robot's
limits, its coefficients chosen for a well-conditioned regressor."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ofsmc._validation import FloatArray

__all__ = ["DEFAULT_ACCELERATION", "EXCITATION_FREQUENCY", "EXCITATION_HARMONICS",
           "EXCITATION_SAMPLES", "Excitation", "excitation_trajectory"]


#: the excitation's defaults: harmonics, base frequency [Hz], samples per period in the
#: objective, the acceleration bound where the URDF has none [rad/s²]
EXCITATION_HARMONICS = 5
EXCITATION_FREQUENCY = 0.1
EXCITATION_SAMPLES = 60
DEFAULT_ACCELERATION = 10.0


@dataclass
class Excitation:
    """An optimized excitation trajectory and what it was measured at."""

    reference: Any
    condition_number: float
    random_condition_number: float
    limits: dict[str, FloatArray]


def _limits(robot) -> dict[str, FloatArray]:
    lo, hi = robot.position_lower, robot.position_upper
    finite = np.isfinite(lo) & np.isfinite(hi)
    center = np.where(finite, 0.5 * (np.where(finite, lo, 0) + np.where(finite, hi, 0)),
                      robot.posture())
    half = np.where(finite, 0.45 * (np.where(finite, hi, 0) - np.where(finite, lo, 0)), 1.5)
    half = np.minimum(half, 1.5)
    vel = np.where(np.isfinite(robot.velocity_limit), 0.8 * robot.velocity_limit, 3.0)
    return {"center": center, "position": half, "velocity": vel,
            "acceleration": np.full(robot.nv, DEFAULT_ACCELERATION)}


def _fit_to_limits(ab: FloatArray, lim: dict, w: FloatArray, t: FloatArray, n: int
                   ) -> FloatArray:
    """Scale the coefficients so the trajectory meets every limit (the largest ratio is 1),
    checked on a grid 20× finer than the objective's samples."""
    from ofsmc.reference import FourierSeries

    a, b = ab[: ab.size // 2].reshape(n, -1), ab[ab.size // 2:].reshape(n, -1)
    ref = FourierSeries(lim["center"], a, b, frequency=w)
    q, v, acc = ref.sample(np.linspace(0.0, 1.0 / w, 20 * t.size + 1))
    ratio = max(float(np.max(np.abs(q - lim["center"]) / lim["position"])),
                float(np.max(np.abs(v) / lim["velocity"])),
                float(np.max(np.abs(acc) / lim["acceleration"])))
    return ab / (ratio * (1 + 1e-9)) if ratio > 0 else ab


def _condition(robot, ab: FloatArray, lim: dict, f: float, t: FloatArray) -> float:
    from ofsmc.reference import FourierSeries

    n = robot.nv
    a, b = ab[: ab.size // 2].reshape(n, -1), ab[ab.size // 2:].reshape(n, -1)
    q, v, acc = FourierSeries(lim["center"], a, b, frequency=f).sample(t)
    P = robot.parameterization.P
    A = np.vstack([robot.full_regressor(q[k], v[k], v[k], acc[k]) for k in range(t.size)]) @ P
    scale = np.linalg.norm(A, axis=0)
    scale[scale <= 1e-10 * scale.max()] = 1.0
    s = np.linalg.svd(A / scale, compute_uv=False)
    return float(s[0] / s[-1]) if s[-1] > 0 else 1e300


def excitation_trajectory(robot, *, seed: int = 0, harmonics: int = EXCITATION_HARMONICS,
                          frequency: float = EXCITATION_FREQUENCY, iterations: int = 25
                          ) -> Excitation:
    """A Fourier-series trajectory optimized for the condition number of the stacked base
    regressor (Swevers et al. 1997), within position (90 % of each joint's range around its
    middle), velocity (80 % of the URDF's limit) and acceleration (10 rad/s²) limits.

    A seeded random start is scaled to the limits; L-BFGS-B then lowers the condition number
    of the column-normalized base regressor over one period, every candidate being scaled back
    inside the limits (so the result meets them by construction). ``robot`` must have
    ``params="base"``.
    """
    import scipy.optimize

    if robot.parameterization.kind != "base":
        robot = robot.with_parameterization("base")
    lim = _limits(robot)
    n = robot.nv
    t = np.arange(EXCITATION_SAMPLES) / (EXCITATION_SAMPLES * frequency)
    rng = np.random.default_rng(seed)
    x0 = _fit_to_limits(rng.standard_normal(2 * n * harmonics), lim, frequency, t, n)
    start = _condition(robot, x0, lim, frequency, t)

    def objective(x):
        return math.log(_condition(robot, _fit_to_limits(x, lim, frequency, t, n), lim,
                                   frequency, t))

    sol = scipy.optimize.minimize(objective, x0, method="L-BFGS-B",
                                  options={"maxiter": iterations, "maxfun": 40 * iterations})
    best = _fit_to_limits(sol.x, lim, frequency, t, n)
    from ofsmc.reference import FourierSeries

    a, b = best[: best.size // 2].reshape(n, -1), best[best.size // 2:].reshape(n, -1)
    ref = FourierSeries(lim["center"], a, b, frequency=frequency)
    return Excitation(ref, _condition(robot, best, lim, frequency, t), start, lim)


