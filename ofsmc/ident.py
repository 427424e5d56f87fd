r"""Identify a robot's inertial parameters from logged runs.

The regressor that drives adaptation also identifies: with ``q̇, q̈`` estimated offline,
``τ = Y(q, q̇, q̇, q̈) θ`` at every sample (the Slotine–Li regressor with ``q̇_r = q̇``,
``q̈_r = q̈`` is the inverse-dynamics regressor), and stacking the samples gives a linear
least-squares problem.

1. **Data**: ofsmc result files (the measured ``q_meas`` and the commanded torque ``tau`` — what
   a user logs on a real arm) or CSV files of ``t, q_1…q_n, τ_1…τ_n``. Each file must be of
   the robot being identified (its joint names, from the result's metadata or the CSV header).
2. **Derivatives**: a zero-phase low-pass (4th-order Butterworth by ``scipy.signal.filtfilt``,
   forward and backward, no lag) on q and τ alike, then fourth-order central differences for q̇
   and q̈; the
   torque is first moved half a sample back (the mean of neighbours: a held torque lags by
   dt/2); the filter's edge transients are cut and the samples decimated to ~10× the cutoff.
3. **Base parameters** (``params="base"``): weighted least squares, weights 1/σ_j per joint from
   a first ordinary solution's residuals; the report gives the stacked regressor's condition
   number, the residual RMS per joint, each parameter's standard deviation
   ``σ_k = sqrt((AᵀA)⁻¹)_kk`` of the weighted problem, and which bodies the unconstrained
   ``full`` solution (minimum-norm change from the URDF's values) leaves non-physical.
4. **Physically consistent full parameters** (``consistent=True``): every body's pseudo-inertia
   is ``J = L Lᵀ`` with L lower-triangular and ``exp`` on its diagonal (a log-Cholesky map in
   the manner of Rucker & Wensing 2022: any 10 numbers give a positive definite J), solved by
   ``scipy.optimize.least_squares`` from the URDF's values, with a small pull (1e-3 of the
   data's weight) towards them for the directions the data cannot see.
"""

from __future__ import annotations

import csv
import json
import logging
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ofsmc._validation import FloatArray
from ofsmc.errors import IdentificationError

logger = logging.getLogger(__name__)

__all__ = ["Identification", "IdentificationError", "identify", "load_log", "predict_torque"]


@dataclass
class Log:
    """One logged run: uniform times ``t`` [s], positions ``q`` [rad], torques ``tau`` [N·m]."""

    path: str
    t: FloatArray
    q: FloatArray
    tau: FloatArray


def _check_kinematics(path: Path, signature, robot, what: str) -> None:
    from ofsmc.robot.model import same_kinematics

    if signature is None:
        logger.warning("%s: records no kinematics (written by an older ofsmc): checked against "
                    "%s by its joint names only", path, robot.name)
        return
    if not same_kinematics(signature, robot):
        raise IdentificationError(
            f"{path}: {what} moves unlike {robot.name} ({robot.source.urdf}): the joints share "
            f"names but not their placements or axes (e.g. ur3 and ur5); give the robot it "
            "was made with (--robot)")


def load_log(path: str | Path, robot) -> Log:
    """A result file (``.npz``) or CSV of ``robot``, checked.

    A result file must be of ``robot`` by its kinematics (:meth:`~ofsmc.Robot.
    kinematic_signature`, not only its joint names) and must not have diverged. A CSV must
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
        _check_kinematics(path, res.meta.get("kinematics"), robot,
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
        out = Log(str(path), t.astype(float), q.astype(float), tau.astype(float))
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
    ``|e| ≤ 3 · max|M⁻¹τ| dt²/2`` (M at the log's mean posture, the factor for the posture and
    the velocity terms), plus :data:`OUTLIER_SIGMAS` robust σ of the noise and the encoder's
    step. A sample beyond that is an outlier.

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
    try:
        minv = np.linalg.inv(robot.mass_matrix(np.median(q, axis=0)))
        accel = np.max(np.abs(log.tau @ minv.T), axis=0)
    except (np.linalg.LinAlgError, ValueError):
        accel = np.full(q.shape[1], np.inf)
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
            f"neighbours, where the torques allow at most {limit[j]:.2g}): remove or repair "
            "them before identifying (they would bias every parameter)")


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
    difference. Above :data:`MAX_NOISE_SHARE` the regressor's q̈ is mostly noise: the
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


#: the parameters-file version this ofsmc writes (1: 0.2's, without the kinematics)
PARAMETERS_VERSION = 2


@dataclass
class Identification:
    """What :func:`identify` found (JSON: :meth:`to_dict`, :meth:`save`)."""

    robot: str
    params: str
    names: list[str]
    theta: FloatArray
    std: FloatArray | None
    condition_number: float
    residual_rms: FloatArray
    samples: int
    nonphysical_bodies: list[str]
    joint_names: list[str]
    consistent: bool = False
    pi: FloatArray | None = None
    min_pseudo_inertia_eig: list[float] = field(default_factory=list)
    joint_terms: tuple[str, ...] = ()
    kinematics: list[float] = field(default_factory=list)
    noise_share: list[float] = field(default_factory=list)
    effective_samples: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        from ofsmc._json import json_plain

        return json_plain({
            "format": "ofsmc-parameters", "version": PARAMETERS_VERSION, "robot": self.robot,
            "params": self.params, "consistent": self.consistent, "names": self.names,
            "theta": self.theta.tolist(), "std": None if self.std is None else self.std.tolist(),
            "pi": None if self.pi is None else self.pi.tolist(),
            "joint_names": self.joint_names, "joint_terms": list(self.joint_terms),
            "condition_number": self.condition_number,
            "residual_rms": self.residual_rms.tolist(), "samples": self.samples,
            "effective_samples": self.effective_samples, "noise_share": self.noise_share,
            "kinematics": self.kinematics,
            "nonphysical_bodies": self.nonphysical_bodies,
            "min_pseudo_inertia_eig": self.min_pseudo_inertia_eig})

    def save(self, path: str | Path) -> Path:
        from ofsmc._files import atomic_write

        text = json.dumps(self.to_dict(), indent=1)
        return atomic_write(Path(path), lambda fh: fh.write(text.encode()))


def _stack(robot, logs: list[Log], cutoff: float, held: bool = True
           ) -> tuple[FloatArray, FloatArray]:
    """The full regressor (with the joint terms' columns: friction ``diag(q̇)``,
    ``diag(tanh(q̇/0.01))``, armature ``diag(q̈)``) and τ, stacked."""
    Ys, taus = [], []
    par = robot.parameterization
    for log in logs:
        q, v, a, tau = filtered(log, cutoff, held)
        for k in range(q.shape[0]):
            Ys.append(par.regressor(robot.full_regressor(q[k], v[k], v[k], a[k]), v[k], a[k]))
            taus.append(tau[k])
    return np.vstack(Ys), np.concatenate(taus)


def identify(files, robot, *, params: str = "base", consistent: bool = False,
             cutoff: float = 10.0, prior_weight: float = 1e-3, held: bool = True
             ) -> Identification:
    """Identify ``robot``'s parameters from logged runs (see the module's description).

    Args:
        files: result files (``.npz``) or CSV files of ``robot``.
        robot: a :class:`~ofsmc.Robot` (its URDF values are the prior; load it with
            ``friction=True`` / ``armature=True`` to identify those columns too).
        params: ``"base"`` (the identifiable combinations) or ``"full"``.
        consistent: solve for the full parameters with every body physically consistent.
        cutoff: the low-pass cutoff [Hz] of the zero-phase filter.
        held: the logged torque was held over each sample (a digital controller's command,
            ofsmc's results); ``False`` for torques measured at the sample instants.

    Raises:
        IdentificationError: a file from another robot, too few samples, or a regressor that
            does not excite every parameter asked for (the message names them).
    """
    from ofsmc.robot.pseudo_inertia import NONPHYSICAL, min_eigenvalues

    if params not in ("base", "full"):
        raise IdentificationError(f"params={params!r}: expected 'base' or 'full'")
    files = [files] if isinstance(files, str | Path) else list(files)
    if not files:
        raise IdentificationError("no files to identify from")
    logs = [load_log(f, robot) for f in files]
    shares = _check_logs(logs, robot, cutoff)
    terms = robot.parameterization.joint_terms
    full_robot = _as_kind(robot, "full")
    Yf, tau = _stack(full_robot, logs, cutoff, held)
    nb = full_robot.pi.size // 10
    pf = full_robot.parameterization
    theta_urdf = full_robot.theta  # π and the joint terms
    body_names = [full_robot.joint_names[b] for b in range(nb)]
    nv = robot.nv
    if params == "full" and not consistent:
        A = Yf
        names = list(pf.names)
        P = np.eye(A.shape[1])
    else:  # base (the consistent solution's report too: what the data can identify)
        P, pb = _base_map(robot)
        A = Yf @ P
        names = list(pb.names)
    rows = A.shape[0]
    n_eff = sum(effective_samples(lg, cutoff) for lg in logs)
    need = MIN_EFFECTIVE_PER_PARAMETER * A.shape[1]
    if rows < 2 * A.shape[1] or n_eff * nv < need:
        raise IdentificationError(
            f"{rows // nv} samples after filtering, {n_eff:.3g} of them independent at the "
            f"{cutoff:g} Hz cutoff, give {n_eff * nv:.3g} independent equations for "
            f"{A.shape[1]} parameters; need at least {need:g} (longer or more runs)")
    scale = np.linalg.norm(A, axis=0)
    scale[scale <= 1e-10 * scale.max()] = 1.0  # a column of rounding noise stays ~0
    s = np.linalg.svd(A / scale, compute_uv=False)
    cond = float(s[0] / s[-1]) if s[-1] > 0 else math.inf
    if not (params == "full" and not consistent) and s[-1] < 1e-8 * s[0]:
        _, _, Vt = np.linalg.svd(A / scale)
        weak = Vt[-1]
        worst = [names[i] for i in np.argsort(-np.abs(weak))[:3]]
        raise IdentificationError(
            f"the stacked regressor is rank-deficient (condition number {cond:.3g}): the runs "
            f"do not excite {', '.join(worst)} (a combination of them); use a richer reference "
            "(ofsmc run --reference excitation)")
    # ---- weighted least squares (two steps: the residual per joint sets the weights)
    w = np.ones(rows)
    for _ in range(2):
        x, *_ = np.linalg.lstsq(A * w[:, None], tau * w, rcond=None)
        res = (A @ x - tau).reshape(-1, nv)
        sig = np.sqrt(np.mean(res * res, axis=0))
        sig[sig == 0] = 1.0
        w = np.tile(1.0 / sig, rows // nv)
    rms = np.sqrt(np.mean(((A @ x - tau).reshape(-1, nv)) ** 2, axis=0))
    Aw = A * w[:, None]
    std = None
    if np.linalg.matrix_rank(Aw) == Aw.shape[1]:
        std = np.sqrt(np.diag(np.linalg.inv(Aw.T @ Aw)))
    # ---- which bodies the unconstrained full solution leaves non-physical
    d, *_ = np.linalg.lstsq(Yf * w[:, None], (tau - Yf @ theta_urdf) * w, rcond=None)
    pi_free = (theta_urdf + d)[: 10 * nb]
    eig = np.empty((1, nb))
    min_eigenvalues(np.ascontiguousarray(pi_free.reshape(1, nb, 10)), eig)
    bad = [body_names[b] for b in range(nb) if eig[0, b] < NONPHYSICAL]
    out = Identification(robot.name, params, names, x, std, cond, rms, rows // nv, bad,
                         list(robot.joint_names), joint_terms=tuple(terms),
                         kinematics=robot.kinematic_signature(), noise_share=shares.tolist(),
                         effective_samples=float(n_eff))
    if params == "full" and not consistent:
        out.pi = pi_free
    if consistent:
        _consistent(out, Yf, tau, w, theta_urdf, nb, prior_weight)
        out.names = list(pf.names)
        out.params = "full"
    return out


def _check_logs(logs: list[Log], robot, cutoff: float) -> FloatArray:
    """Refuse logs that would give a confident wrong answer: the same data twice (it would
    shrink every σ by √2 and add nothing), outliers, and a cutoff at which the position noise
    dominates q̈.

    Raises:
        IdentificationError: naming the file and what is wrong, with what would do.
    """
    import hashlib

    seen: dict[str, str] = {}
    worst = np.zeros(robot.nv)
    for lg in logs:
        digest = hashlib.sha256(b"".join(np.ascontiguousarray(x, dtype=float).tobytes()
                                         for x in (lg.t, lg.q, lg.tau))).hexdigest()
        if digest in seen:
            raise IdentificationError(
                f"{lg.path} holds the same samples as {seen[digest]}: a log given twice adds "
                "no information but would shrink every σ; give each run once")
        seen[digest] = lg.path
        check_outliers(lg, robot)
        share = noise_share(lg, cutoff, robot)
        if np.max(share) > MAX_NOISE_SHARE:
            j = int(np.argmax(share))
            # the noise reaching q̈ grows as cutoff^2.5
            better = cutoff * (0.5 * MAX_NOISE_SHARE / float(share[j])) ** 0.4
            raise IdentificationError(
                f"{lg.path}: at the {cutoff:g} Hz cutoff the position noise reaches q̈ so "
                f"strongly that it would explain {share[j]:.0%} of joint "
                f"{robot.joint_names[j]}'s torque (at most {MAX_NOISE_SHARE:.0%}): the "
                f"solution would shrink towards zero; lower --cutoff (about {better:.2g} Hz)")
        worst = np.maximum(worst, share)
    return worst


def _consistent(out: Identification, Yf, tau, w, theta_urdf, nb, prior_weight) -> None:
    """Full parameters with every J = L Lᵀ (log-Cholesky), least squares from the URDF's."""
    import scipy.optimize

    from ofsmc.robot.pseudo_inertia import min_eigenvalues, pi_from_pseudo, pseudo_inertia

    rest = theta_urdf[10 * nb:]
    tril = np.tril_indices(4)
    diag = np.array([k for k, (i, j) in enumerate(zip(*tril, strict=True)) if i == j])

    def to_pi(z):
        pi = np.empty(10 * nb)
        for b in range(nb):
            L = np.zeros((4, 4))
            zb = z[10 * b:10 * b + 10].copy()
            zb[diag] = np.exp(zb[diag])
            L[tril] = zb
            pi_from_pseudo(L @ L.T, pi[10 * b:10 * b + 10])
        return np.concatenate([pi, z[10 * nb:]])

    z0 = []
    J = np.empty((4, 4))
    for b in range(nb):
        pseudo_inertia(np.ascontiguousarray(theta_urdf[10 * b:10 * b + 10]), J)
        L = np.linalg.cholesky(J + 1e-9 * np.trace(J) * np.eye(4))
        zb = L[tril].copy()
        zb[diag] = np.log(zb[diag])
        z0.append(zb)
    z0 = np.concatenate([*z0, rest])
    scale = np.maximum(np.abs(theta_urdf), 1e-3 * np.abs(theta_urdf).max())
    lam = math.sqrt(prior_weight * Yf.shape[0])

    def residual(z):
        th = to_pi(z)
        return np.concatenate([(Yf @ th - tau) * w, lam * (th - theta_urdf) / scale])

    Yw = Yf * w[:, None]

    def jacobian(z):  # ∂π/∂z by central differences of the (cheap) map, the rest exact
        D = np.empty((z.size, z.size))
        for k in range(z.size):
            h = 1e-7 * max(1.0, abs(z[k]))
            zp, zm = z.copy(), z.copy()
            zp[k] += h
            zm[k] -= h
            D[:, k] = (to_pi(zp) - to_pi(zm)) / (2 * h)
        return np.vstack([Yw @ D, lam * D / scale[:, None]])

    sol = scipy.optimize.least_squares(residual, z0, jac=jacobian, method="trf",
                                       x_scale="jac", max_nfev=100, xtol=1e-12, ftol=1e-12)
    th = to_pi(sol.x)
    eig = np.empty((1, nb))
    min_eigenvalues(np.ascontiguousarray(th[: 10 * nb].reshape(1, nb, 10)), eig)
    out.theta = th
    out.pi = th[: 10 * nb]
    out.std = None
    out.consistent = True
    out.min_pseudo_inertia_eig = eig[0].tolist()
    out.residual_rms = np.sqrt(np.mean(((Yf @ th - tau).reshape(-1, out.residual_rms.size))
                                       ** 2, axis=0))


def predict_torque(ident: Identification, robot, log: Log, cutoff: float = 10.0
                   ) -> tuple[FloatArray, FloatArray]:
    """``(τ predicted, τ logged)`` on another run (filtered alike): the held-out check."""
    Yf, tau = _stack(_as_kind(robot, "full"), [log], cutoff)
    theta = ident.theta if ident.params == "full" else _base_map(robot)[0] @ ident.theta
    return (Yf @ theta).reshape(-1, robot.nv), tau.reshape(-1, robot.nv)


def _as_kind(robot, kind: str):
    """``robot`` with the ``full`` or ``base`` parameterization (its joint terms kept)."""
    par = robot.parameterization
    return robot if par.kind == kind else \
        robot.with_parameterization(kind, joint_terms=par.joint_terms)


def _base_map(robot):
    """``(P, base parameterization)``: the full θ (π and the joint terms) of base θ, ``P θ``."""
    pf, pb = _as_kind(robot, "full").parameterization, _as_kind(robot, "base").parameterization
    P = np.zeros((pf.size, pb.size))
    P[: pf.inertial_size, : pb.inertial_size] = pb.P
    P[pf.inertial_size:, pb.inertial_size:] = np.eye(pb.size - pb.inertial_size)
    return P, pb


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


def read_parameters(path: str | Path) -> dict[str, Any]:
    """A parameters file written by :meth:`Identification.save`, checked: its format and
    version, and that ``theta``, ``pi`` (or null), ``names`` and ``joint_names`` have the
    types and lengths they must (the robot is checked by :func:`parameters_pi`).

    Raises:
        IdentificationError: naming the file and the field.
    """
    path = Path(path)
    try:
        data = json.loads(path.read_bytes().decode("utf-8"))
    except (OSError, ValueError) as err:
        raise IdentificationError(f"{path}: not a parameters file ({err})") from None
    if not isinstance(data, dict) or data.get("format") != "ofsmc-parameters":
        raise IdentificationError(f"{path}: not an ofsmc parameters file (format "
                                  "'ofsmc-parameters', from ofsmc identify --out)")
    version = data.get("version")
    if isinstance(version, bool) or version not in range(1, PARAMETERS_VERSION + 1):
        raise IdentificationError(f"{path}: parameters version {version!r}; this ofsmc reads "
                                  f"versions 1 to {PARAMETERS_VERSION}")

    def numbers(name: str, *, optional: bool = False) -> None:
        value = data.get(name)
        if value is None and optional:
            return
        if not isinstance(value, list) or not value or not all(
                isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)
                for x in value):
            raise IdentificationError(f"{path}: {name} must be a list of finite numbers"
                                      + (" or null" if optional else ""))

    numbers("theta")
    numbers("pi", optional=True)
    if version >= 2:
        numbers("kinematics")
    for name in ("names", "joint_names"):
        value = data.get(name)
        if not isinstance(value, list) or not all(isinstance(x, str) for x in value):
            raise IdentificationError(f"{path}: {name} must be a list of names")
    if len(data["names"]) != len(data["theta"]):
        raise IdentificationError(f"{path}: {len(data['theta'])} values in theta for "
                                  f"{len(data['names'])} names")
    data["_path"] = str(path)
    return data


def parameters_pi(data: dict, robot) -> FloatArray:
    """The full π of a parameters file for ``robot`` (its kinematics must match; a version-1
    file, which has none, by its joint names): the identified full parameters, or the base
    ones mapped through the base parameterization (a representative π, physical or not).

    Raises:
        IdentificationError: the file is of another robot, or its π or θ is of another size.
    """
    where = data.get("_path", "the parameters")
    if list(data.get("joint_names") or []) != list(robot.joint_names):
        raise IdentificationError(
            f"{where}: the parameters are of {data.get('robot')!r} (joints "
            f"{data.get('joint_names')}), not of {robot.name} ({list(robot.joint_names)})")
    _check_kinematics(Path(where), data.get("kinematics"), robot,
                      f"the robot the parameters were identified on ({data.get('robot')!r})")
    nb = robot.pi.size // 10
    if data.get("pi") is not None:
        pi = np.asarray(data["pi"], dtype=float)
        if pi.shape != (10 * nb,):
            raise IdentificationError(f"{where}: pi has {pi.size} values; {robot.name} has "
                                      f"{nb} bodies (10 each: {10 * nb})")
        return pi
    base = robot.with_parameterization("base")
    theta = np.asarray(data["theta"], dtype=float)
    size = base.parameterization.inertial_size
    if theta.size < size:
        raise IdentificationError(f"{where}: theta has {theta.size} values; {robot.name}'s "
                                  f"base parameters are {size}")
    return base.parameterization.pi(np.concatenate(
        [theta[:size], np.zeros(base.parameterization.size - size)]))


def parameters_theta(data: dict, robot) -> FloatArray:
    """``robot``'s θ from a parameters file: the inertial part from the file's π in
    ``robot``'s parameterization, and each joint term (friction, armature) of ``robot`` that
    the file identified; the others keep ``robot``'s values."""
    par = robot.parameterization
    theta = np.array(robot.theta, dtype=float)
    theta[: par.inertial_size] = par.theta_of(parameters_pi(data, robot))
    found = dict(zip(data.get("names") or [], data.get("theta") or [], strict=False))
    for i in range(par.inertial_size, par.size):
        if par.names[i] in found:
            theta[i] = float(found[par.names[i]])
    return theta


def write_urdf(robot, pi: FloatArray, out: str | Path) -> Path:
    """A copy of ``robot``'s URDF with every moving body's ``<inertial>`` set from ``pi`` (the
    links Pinocchio merged into a body get zero mass, their share being in the body's).

    The copy keeps the original's comments and XML namespaces, and its mesh files are
    rewritten as absolute paths (``package://`` resolved through the robot's package folders,
    relative ones through the original's folder), so that the copy loads and replays from
    any folder.

    Raises:
        IdentificationError: ``pi`` is not 10 finite numbers per body of ``robot``, or a
            body of it is not physical (a URDF cannot hold it).
    """
    import xml.etree.ElementTree as ET

    from ofsmc._files import atomic_write
    from ofsmc.robot.pseudo_inertia import NONPHYSICAL, min_eigenvalues

    nb = robot.pi.size // 10
    try:
        pi = np.asarray(pi, dtype=float)
    except (TypeError, ValueError):
        raise IdentificationError("pi must be numbers (10 per body)") from None
    if pi.shape != (10 * nb,) or not np.all(np.isfinite(pi)):
        raise IdentificationError(f"pi must be {10 * nb} finite numbers ({nb} bodies of "
                                  f"{robot.name}, 10 each); got shape {pi.shape}"
                                  + ("" if pi.shape != (10 * nb,) else " with non-finite "
                                     "values"))
    eig = np.empty((1, nb))
    min_eigenvalues(np.ascontiguousarray(pi.reshape(1, nb, 10)), eig)
    if np.any(eig < NONPHYSICAL):
        bad = [robot.joint_names[b] for b in range(nb) if eig[0, b] < NONPHYSICAL]
        raise IdentificationError(f"bodies of {', '.join(bad)} are not physical: identify "
                                  "with --consistent to write a URDF")
    source = robot.source
    for _, (prefix, uri) in ET.iterparse(source.urdf, events=("start-ns",)):
        ET.register_namespace(prefix, uri)  # written back with the file's own prefixes
    parser = ET.XMLParser(target=ET.TreeBuilder(insert_comments=True))
    root = ET.parse(source.urdf, parser=parser).getroot()
    for mesh in root.iter("mesh"):
        found = _mesh_file(mesh.get("filename") or "", source)
        if found is not None:
            mesh.set("filename", str(found))
    joints = root.findall("joint")  # not a <transmission>'s
    child_of = {j.get("name"): j.find("child").get("link") for j in joints}
    parent_of = {j.find("child").get("link"): j.find("parent").get("link") for j in joints}
    moving = {child_of[name]: b for b, name in enumerate(robot.joint_names)}
    fixed_to = {}
    for link in root.findall("link"):  # links fixed to a moving body's link
        name, cur = link.get("name"), link.get("name")
        while cur not in moving and cur in parent_of:
            joint = next(j for j in joints if j.find("child").get("link") == cur)
            if joint.get("type") != "fixed" and joint.get("name") not in robot.locked:
                break
            cur = parent_of[cur]
        if cur in moving and name != cur:
            fixed_to[name] = cur
    for link in root.findall("link"):
        name = link.get("name")
        if name not in moving and name not in fixed_to:
            continue
        inertial = link.find("inertial")
        if inertial is None:
            inertial = ET.SubElement(link, "inertial")
        for child in list(inertial):
            inertial.remove(child)
        if name in fixed_to:
            m, c, ic = 0.0, np.zeros(3), np.zeros((3, 3))
        else:
            p = pi[10 * moving[name]:10 * moving[name] + 10]
            m, c = float(p[0]), p[1:4] / p[0]
            io = np.array([[p[4], p[5], p[7]], [p[5], p[6], p[8]], [p[7], p[8], p[9]]])
            ic = io - m * (c @ c * np.eye(3) - np.outer(c, c))
        def num(x) -> str:
            return repr(float(x))

        ET.SubElement(inertial, "origin", xyz=" ".join(num(x) for x in c), rpy="0 0 0")
        ET.SubElement(inertial, "mass", value=num(m))
        ET.SubElement(inertial, "inertia", ixx=num(ic[0, 0]), ixy=num(ic[0, 1]),
                      ixz=num(ic[0, 2]), iyy=num(ic[1, 1]), iyz=num(ic[1, 2]),
                      izz=num(ic[2, 2]))
    text = '<?xml version="1.0"?>\n' + ET.tostring(root, encoding="unicode")
    return atomic_write(Path(out), lambda fh: fh.write(text.encode()))


def _mesh_file(filename: str, source) -> Path | None:
    """The file a URDF's mesh ``filename`` names (``package://``, ``file://``, absolute or
    relative to the URDF), or ``None`` if it is not found."""
    if filename.startswith("package://"):
        rest = filename[len("package://"):]
        pkg, _, sub = rest.partition("/")
        for folder in map(Path, source.package_dirs):
            for cand in (folder / rest, folder / sub if folder.name == pkg else None):
                if cand is not None and cand.is_file():
                    return cand.resolve()
        return None
    path = Path(filename[len("file://"):] if filename.startswith("file://") else filename)
    if not path.is_absolute():
        path = Path(source.urdf).parent / path
    return path.resolve() if path.is_file() else None
