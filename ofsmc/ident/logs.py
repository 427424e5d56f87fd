"""The logs identification reads, and their checks: result files and CSVs of the robot
(by its kinematics), times, outliers, the filter, the noise floor and the effective samples."""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ofsmc._validation import FloatArray
from ofsmc.errors import IdentificationError
from ofsmc.robot.params_file import (
    check_kinematics,
)

__all__ = ["MAX_CUTOFF_RATIO", "MAX_HIGH_FREQUENCY", "MAX_NOISE_SHARE",
           "MIN_EFFECTIVE_PER_PARAMETER", "OUTLIER_SIGMAS", "Log", "check_outliers",
           "effective_samples", "filtered", "high_frequency", "load_log", "noise_share"]


@dataclass
class Log:
    """One logged run: uniform times ``t`` [s], positions ``q`` [rad], torques ``tau`` [N·m];
    a result file's metadata (``meta``: its scenario, which IV re-simulates), ``None`` for a
    CSV."""

    path: str
    t: FloatArray
    q: FloatArray
    tau: FloatArray
    meta: dict | None = None

    def split(self, fraction: float) -> tuple[Log, Log]:
        """``(first, last)``: the log cut where its last ``fraction`` of samples begins (the
        held-out segment of the fit)."""
        import dataclasses

        k = self.t.size - round(fraction * self.t.size)
        head = dataclasses.replace(self, t=self.t[:k], q=self.q[:k], tau=self.tau[:k])
        tail = dataclasses.replace(self, path=f"{self.path} (held-out last {fraction:.0%})",
                                   t=self.t[k:], q=self.q[k:], tau=self.tau[k:])
        return head, tail


def load_log(path: str | Path, robot) -> Log:
    """A result file (``.npz``) or CSV of ``robot``, checked.

    A result file must be of ``robot`` by its kinematics (
    :meth:`~ofsmc.robot.Robot.kinematic_signature`, not only its joint names) and must not have
    diverged. A CSV must
    start with the header ``t, q_<joint>…, tau_<joint>…`` naming ``robot``'s joints (a CSV
    carries no kinematics: its header is all that says whose it is), every cell a finite
    number, every row as long as the header, ``t`` strictly increasing.

    Raises:
        IdentificationError: the file is missing, unreadable, from another robot, diverged,
            or its columns or values do not fit (the message names the row or column).
    """
    path = Path(path)
    names = list(robot.joint_names)
    if not path.is_file():
        raise IdentificationError(f"{path}: no such file" if not path.exists() else
                                  f"{path}: not a file")
    if path.suffix == ".npz":
        from ofsmc.errors import ResultFileError
        from ofsmc.sim import load_result

        try:
            res = load_result(path)
        except ResultFileError as err:
            raise IdentificationError(str(err)) from None
        theirs = list(res.meta.get("joint_names") or [])
        if theirs != names:
            raise IdentificationError(
                f"{path}: the run is of {res.meta.get('robot')!r} with joints {theirs}, not of "
                f"{robot.name} ({names}); identify each robot from its own runs")
        check_kinematics(path, res.meta.get("kinematics"), robot,
                          f"the run's robot ({res.meta.get('robot')!r})")
        if res.status == "diverged":
            raise IdentificationError(
                f"{path}: the run diverged at t = {res.t_end:.4g} s "
                f"({res.message or 'status diverged'}); its last samples are not the robot's "
                "dynamics: identify from runs that stayed bounded")
        missing = [k for k in ("t", "q_meas", "tau") if k not in res.signals]
        if missing:
            raise IdentificationError(f"{path}: the result has no {', '.join(missing)} (the "
                                      "times, the measured positions and the torques)")
        t, q, tau = (np.asarray(res.signals[k]) for k in ("t", "q_meas", "tau"))
        n = t.size
        if q.shape != (n, robot.nv) or tau.shape != (n, robot.nv):
            raise IdentificationError(f"{path}: q_meas {q.shape} and tau {tau.shape} do not "
                                      f"fit {n} samples of {robot.nv} joints")
        for name, arr in (("t", t), ("q_meas", q), ("tau", tau)):
            if not np.isrealobj(arr) or not np.all(np.isfinite(arr)):
                raise IdentificationError(f"{path}: {name} holds non-finite or complex values")
        out = Log(str(path), t.astype(float), q.astype(float), tau.astype(float), res.meta)
    else:
        out = _load_csv(path, robot)
    _check_times(out)
    return out


def _load_csv(path: Path, robot) -> Log:
    names = list(robot.joint_names)
    n = robot.nv
    expect = ["t", *(f"q_{j}" for j in names), *(f"tau_{j}" for j in names)]
    try:
        with path.open(newline="", encoding="utf-8") as fh:
            rows = list(csv.reader(fh))
    except (OSError, UnicodeDecodeError, csv.Error) as err:
        raise IdentificationError(f"{path}: not a CSV text file ({err}); expected a header "
                                  f"{','.join(expect)} and rows of numbers") from None
    rows = [r for r in rows if r and any(c.strip() for c in r)]
    if not rows:
        raise IdentificationError(f"{path}: empty file")
    header, body = [h.strip() for h in rows[0]], rows[1:]
    try:
        [float(h) for h in header]
    except ValueError:
        pass
    else:
        raise IdentificationError(
            f"{path}: no header: a CSV must name its joints, so that a log of another robot "
            f"is not taken for {robot.name}'s; expected the first line {','.join(expect)}")
    if header != expect:
        raise IdentificationError(
            f"{path}: the header {header} is not {robot.name}'s; expected {', '.join(expect)}")
    data = np.empty((len(body), len(expect)))
    for i, row in enumerate(body):
        if len(row) != len(expect):
            raise IdentificationError(f"{path}: row {i + 2} has {len(row)} cells; expected "
                                      f"{len(expect)} (t, {n} q, {n} τ)")
        for j, cell in enumerate(row):
            try:
                x = float(cell)
            except ValueError:
                x = math.nan
            if not math.isfinite(x):
                raise IdentificationError(f"{path}: row {i + 2}, column {expect[j]}: {cell!r} "
                                          "is not a finite number")
            data[i, j] = x
    return Log(str(path), data[:, 0], data[:, 1:1 + n], data[:, 1 + n:])


def _check_times(log: Log) -> None:
    dt = np.diff(log.t)
    if log.t.size > 1 and not np.all(dt > 0):
        k = int(np.argmax(dt <= 0))
        raise IdentificationError(f"{log.path}: t does not increase at sample {k + 1} (t = "
                                  f"{log.t[k]:.6g} then {log.t[k + 1]:.6g} s)")


#: a position sample this many robust σ off its neighbours' curve is an outlier
OUTLIER_SIGMAS = 30.0
#: the position noise that reaches q̈ through the filter may be at most this share of q̈
MAX_NOISE_SHARE = 0.35
#: effective (independent) samples per parameter a fit needs at least
MIN_EFFECTIVE_PER_PARAMETER = 5.0


def _robust_sigma(x: FloatArray) -> FloatArray:
    """1.4826 · median |x − median x| per column (σ of Gaussian data; outliers do not move
    it)."""
    med = np.median(x, axis=0)
    return 1.4826 * np.median(np.abs(x - med), axis=0)


def check_outliers(log: Log, robot) -> None:
    """Refuse a position log with isolated glitches (an encoder's lost count, a corrupt
    sample). A sample's offset from its neighbours' midpoint, ``e_k = q_k − (q_{k−1} +
    q_{k+1})/2 = −q̈ dt²/2``, is bounded for a real arm by what its torques can accelerate:
    ``|e| ≤ 3 · (|M⁻¹τ| + |M⁻¹g|) dt²/2`` with M where the arm is
    (``_acceleration_bound``; the factor for the velocity terms), plus
    :data:`~ofsmc.ident.logs.OUTLIER_SIGMAS` robust σ of the noise and the encoder's step. A sample
    beyond that
    is an outlier.

    Raises:
        IdentificationError: naming how many, the joint, the time and the size of the worst.
    """
    q, t = log.q, log.t
    if q.shape[0] < 8:
        return
    dt = float(np.median(np.diff(t)))
    e = q[1:-1] - 0.5 * (q[:-2] + q[2:])
    sig = _robust_sigma(e)
    step = np.array([np.min(np.abs(c[c != 0])) if np.any(c != 0) else 0.0
                     for c in np.diff(q, axis=0).T])
    accel = _acceleration_bound(log, robot)[1:-1]
    limit = 1.5 * accel * dt * dt + OUTLIER_SIGMAS * sig + 4.0 * step + 1e-12
    bad = np.abs(e) > limit
    if np.any(bad):
        k, j = np.unravel_index(np.argmax(np.abs(e) / limit), e.shape)
        # a glitch at k moves e at k − 1, k, k + 1 (by −g/2, g, −g/2): count the peaks
        mag = np.abs(e) / limit
        peak = bad & (mag >= np.vstack([mag[:1], mag[:-1]])) & (
            mag >= np.vstack([mag[1:], mag[-1:]]))
        count = int(peak.any(axis=1).sum())
        raise IdentificationError(
            f"{log.path}: {count} position sample(s) are outliers, the worst of joint "
            f"{robot.joint_names[j]} at t = {t[k + 1]:.6g} s ({e[k, j]:+.3g} rad off its "
            f"neighbours, where the torques allow at most {limit[k, j]:.2g}): remove or repair "
            "them before identifying (they would bias every parameter)")


def _acceleration_bound(log: Log, robot, every: int = 10, reach: int = 3) -> FloatArray:
    """Per sample and joint, a bound on |q̈| the logged torques allow: ``|M⁻¹| τ_peak +
    |M⁻¹ g|`` at the posture of every ``every``-th sample (τ_peak the largest |τ| of the
    samples up to the next evaluated one; M where the arm is — a saturated joint of an
    outstretched arm accelerates an order of magnitude more than at the log's median
    posture), its largest over ``reach`` evaluated neighbours on each side, times 3 for the
    velocity terms. ``inf`` where M cannot be inverted."""
    n, nv = log.q.shape
    idx = np.arange(0, n, every)
    peak = np.maximum.reduceat(np.abs(log.tau), idx, axis=0)
    local = np.empty((idx.size, nv))
    for i, k in enumerate(idx):
        try:
            minv = np.linalg.inv(robot.mass_matrix(log.q[k]))
            local[i] = np.abs(minv) @ peak[i] + np.abs(minv @ robot.gravity(log.q[k]))
        except (np.linalg.LinAlgError, ValueError):
            local[i] = np.inf
    wide = local.copy()
    for r in range(1, reach + 1):
        wide[r:] = np.maximum(wide[r:], local[:-r])
        wide[:-r] = np.maximum(wide[:-r], local[r:])
    return 3.0 * np.repeat(wide, every, axis=0)[:n]


def _design(log: Log, cutoff: float):
    """``(dt, b, a)``: the log's period and its low-pass filter, checked."""
    import scipy.signal

    t = log.t
    if t.size < 50:
        raise IdentificationError(f"{log.path}: {t.size} samples; need at least 50")
    dt = float(np.median(np.diff(t)))
    if not np.allclose(np.diff(t), dt, rtol=1e-6, atol=1e-9):
        raise IdentificationError(f"{log.path}: the samples are not uniform in time")
    fs = 1.0 / dt
    if not (isinstance(cutoff, int | float) and 0 < cutoff <= fs / MAX_CUTOFF_RATIO):
        raise IdentificationError(
            f"cutoff {cutoff} Hz must be in (0, {fs / MAX_CUTOFF_RATIO:g}] Hz for samples at "
            f"{fs:g} Hz: nearer the Nyquist frequency ({0.5 * fs:g} Hz) the differences that "
            "give q̇ and q̈ are wrong and the noise passes")
    b, a = scipy.signal.butter(4, cutoff / (0.5 * fs))
    return dt, b, a


def filtered(log: Log, cutoff: float, held: bool = True
             ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """``(q, q̇, q̈, τ)`` at the kept samples: zero-phase low-pass, central differences, edges
    cut, decimated."""
    import scipy.signal

    t = log.t
    dt, b, a = _design(log, cutoff)
    fs = 1.0 / dt
    q = scipy.signal.filtfilt(b, a, log.q, axis=0)
    # a sampled torque is held over the sample that follows (zero-order hold): as a signal it
    # lags by half a sample; averaging neighbours puts it at the samples' times
    tau = log.tau.copy()
    if held:
        tau[1:] = 0.5 * (log.tau[1:] + log.tau[:-1])
    tau = scipy.signal.filtfilt(b, a, tau, axis=0)
    v, acc = _derivatives(q, dt)
    keep = _kept(t.size, fs, cutoff)
    return q[keep], v[keep], acc[keep], tau[keep]


def high_frequency(log: Log, cutoff: float) -> FloatArray:
    """Per kept sample, the largest over the joints of the raw torque's content above the
    cutoff (``|τ − low-pass τ|``, its RMS over a cutoff period around the sample) in units of
    that joint's median level (at least 0.1 % of its RMS torque). A burst of chattering or a
    sample-rate oscillation of the loop puts energy where the low-pass cannot follow it, and
    the regressor of the filtered signals no longer equals the filtered torque (the dynamics
    are nonlinear in q and q̇): those samples are left out of the fit
    (:data:`~ofsmc.ident.logs.MAX_HIGH_FREQUENCY`)."""
    import scipy.ndimage
    import scipy.signal

    dt, b, a = _design(log, cutoff)
    fs = 1.0 / dt
    hf = log.tau - scipy.signal.filtfilt(b, a, log.tau, axis=0)
    width = max(3, int(fs / cutoff))
    rms = np.sqrt(np.maximum(scipy.ndimage.uniform_filter1d(hf * hf, width, axis=0,
                                                          mode="nearest"), 0.0))
    level = np.median(rms, axis=0)
    # content below 0.1 % of the joint's RMS torque is never a burst (noise-free logs)
    floor = 1e-3 * np.sqrt(np.mean(log.tau ** 2, axis=0)) + 1e-300
    ratio = rms / np.maximum(level, floor)
    return ratio[_kept(log.t.size, fs, cutoff)].max(axis=1)


#: samples whose raw torque carries more than this many times its median content above the
#: cutoff are left out of the fit (a burst the low-pass cannot follow)
MAX_HIGH_FREQUENCY = 10.0


def _kept(n: int, fs: float, cutoff: float) -> slice:
    edge = min(n // 4, int(10 * fs / cutoff))  # the filter's start-up: ~1e-10 after
    step = max(1, int(fs / (10 * cutoff)))
    return slice(edge, n - edge, step)


#: the cutoff may be at most the sampling rate over this
MAX_CUTOFF_RATIO = 8.0


def effective_samples(log: Log, cutoff: float) -> float:
    """Independent samples a filtered log holds: its kept span times twice the cutoff (the
    samples of a signal limited to ``cutoff`` are independent at most at that rate; the
    decimated ones, 10 per cutoff period, are correlated)."""
    dt = float(np.median(np.diff(log.t)))
    keep = _kept(log.t.size, 1.0 / dt, cutoff)
    span = (len(range(*keep.indices(log.t.size))) * keep.step) * dt
    return min(span * 2.0 * cutoff, len(range(*keep.indices(log.t.size))))


def noise_share(log: Log, cutoff: float, robot) -> FloatArray:
    """Per joint, the share of the torque that the position noise reaching q̈ would explain:
    ``‖M (σ_q̈)‖_j / RMS(τ_j)`` with σ_q the noise of the raw positions (robust σ of their third
    difference / √20) and σ_q̈ = σ_q times the noise gain of the filter and the second
    difference. Above :data:`~ofsmc.ident.logs.MAX_NOISE_SHARE` the regressor's q̈ is mostly noise:
    the
    solution shrinks towards zero (errors in variables) while its σ stays small."""
    import scipy.signal

    dt, b, a = _design(log, cutoff)
    sigma_q = _robust_sigma(np.diff(log.q, n=3, axis=0)) / math.sqrt(20.0)
    n = int(40 * (1.0 / dt) / cutoff) + 64
    impulse = np.zeros(n)
    impulse[n // 2] = 1.0
    _, acc = _derivatives(scipy.signal.filtfilt(b, a, impulse), dt)
    gain = float(np.sqrt(np.sum(acc[8:-8] ** 2)))
    M = robot.mass_matrix(np.mean(log.q, axis=0))
    tau_noise = np.sqrt((M * M) @ (sigma_q * gain) ** 2)
    keep = _kept(log.t.size, 1.0 / dt, cutoff)
    rms = np.sqrt(np.mean(log.tau[keep] ** 2, axis=0))
    return tau_noise / np.maximum(rms, 1e-300)


def _derivatives(q: FloatArray, dt: float) -> tuple[FloatArray, FloatArray]:
    """q̇ and q̈ by fourth-order central differences (the two samples at each end by the
    second-order ones; the filter's edges are cut anyway)."""
    v, a = np.gradient(q, dt, axis=0), np.gradient(np.gradient(q, dt, axis=0), dt, axis=0)
    m2, m1, p1, p2 = q[:-4], q[1:-3], q[3:-1], q[4:]
    v[2:-2] = (m2 - 8.0 * m1 + 8.0 * p1 - p2) / (12.0 * dt)
    a[2:-2] = (-m2 + 16.0 * m1 - 30.0 * q[2:-2] + 16.0 * p1 - p2) / (12.0 * dt * dt)
    return v, a


