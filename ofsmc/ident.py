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
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ofsmc._validation import FloatArray
from ofsmc.errors import OfsmcError

__all__ = ["Identification", "IdentificationError", "identify", "load_log", "predict_torque"]


class IdentificationError(OfsmcError, ValueError):
    """The data cannot identify what was asked (wrong robot, too few samples, not excited)."""


@dataclass
class Log:
    """One logged run: uniform times ``t`` [s], positions ``q`` [rad], torques ``tau`` [N·m]."""

    path: str
    t: FloatArray
    q: FloatArray
    tau: FloatArray


def load_log(path: str | Path, robot) -> Log:
    """A result file (``.npz``) or CSV of ``robot``.

    Raises:
        IdentificationError: the file is from another robot, or its columns do not fit.
    """
    path = Path(path)
    names = list(robot.joint_names)
    if path.suffix == ".npz":
        from ofsmc.sim import load_result

        res = load_result(path)
        theirs = list(res.meta.get("joint_names") or [])
        if theirs != names:
            raise IdentificationError(
                f"{path}: the run is of {res.meta.get('robot')!r} with joints {theirs}, not of "
                f"{robot.name} ({names}); identify each robot from its own runs")
        return Log(str(path), np.asarray(res.signals["t"], float),
                   np.asarray(res.signals["q_meas"], float), np.asarray(res.signals["tau"], float))
    with path.open(newline="") as fh:
        rows = list(csv.reader(fh))
    if not rows:
        raise IdentificationError(f"{path}: empty file")
    header, body = rows[0], rows[1:]
    n = robot.nv
    try:
        float(header[0])
        body, header = rows, None
    except ValueError:
        expect = ["t", *(f"q_{j}" for j in names), *(f"tau_{j}" for j in names)]
        if [h.strip() for h in header] != expect:
            raise IdentificationError(
                f"{path}: the header {header} is not {robot.name}'s; expected "
                f"{', '.join(expect)}") from None
    data = np.array(body, dtype=float)
    if data.ndim != 2 or data.shape[1] != 1 + 2 * n:
        raise IdentificationError(f"{path}: expected {1 + 2 * n} columns (t, {n} q, {n} τ) for "
                                  f"{robot.name}, found {data.shape[1] if data.ndim == 2 else 0}")
    return Log(str(path), data[:, 0], data[:, 1:1 + n], data[:, 1 + n:])


def filtered(log: Log, cutoff: float, held: bool = True
             ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """``(q, q̇, q̈, τ)`` at the kept samples: zero-phase low-pass, central differences, edges
    cut, decimated."""
    import scipy.signal

    t = log.t
    if t.size < 50:
        raise IdentificationError(f"{log.path}: {t.size} samples; need at least 50")
    dt = float(np.median(np.diff(t)))
    if not np.allclose(np.diff(t), dt, rtol=1e-6, atol=1e-9):
        raise IdentificationError(f"{log.path}: the samples are not uniform in time")
    fs = 1.0 / dt
    if not 0 < cutoff < 0.5 * fs:
        raise IdentificationError(f"cutoff {cutoff} Hz must be in (0, {0.5 * fs:g}) Hz")
    b, a = scipy.signal.butter(4, cutoff / (0.5 * fs))
    q = scipy.signal.filtfilt(b, a, log.q, axis=0)
    # a sampled torque is held over the sample that follows (zero-order hold): as a signal it
    # lags by half a sample; averaging neighbours puts it at the samples' times
    tau = log.tau.copy()
    if held:
        tau[1:] = 0.5 * (log.tau[1:] + log.tau[:-1])
    tau = scipy.signal.filtfilt(b, a, tau, axis=0)
    v, acc = _derivatives(q, dt)
    edge = min(t.size // 4, int(10 * fs / cutoff))  # the filter's start-up: ~1e-10 after
    step = max(1, int(fs / (10 * cutoff)))
    keep = slice(edge, t.size - edge, step)
    return q[keep], v[keep], acc[keep], tau[keep]


def _derivatives(q: FloatArray, dt: float) -> tuple[FloatArray, FloatArray]:
    """q̇ and q̈ by fourth-order central differences (the two samples at each end by the
    second-order ones; the filter's edges are cut anyway)."""
    v, a = np.gradient(q, dt, axis=0), np.gradient(np.gradient(q, dt, axis=0), dt, axis=0)
    m2, m1, p1, p2 = q[:-4], q[1:-3], q[3:-1], q[4:]
    v[2:-2] = (m2 - 8.0 * m1 + 8.0 * p1 - p2) / (12.0 * dt)
    a[2:-2] = (-m2 + 16.0 * m1 - 30.0 * q[2:-2] + 16.0 * p1 - p2) / (12.0 * dt * dt)
    return v, a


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

    def to_dict(self) -> dict[str, Any]:
        from ofsmc._json import json_plain

        return json_plain({
            "format": "ofsmc-parameters", "version": 1, "robot": self.robot,
            "params": self.params, "consistent": self.consistent, "names": self.names,
            "theta": self.theta.tolist(), "std": None if self.std is None else self.std.tolist(),
            "pi": None if self.pi is None else self.pi.tolist(),
            "joint_names": self.joint_names, "joint_terms": list(self.joint_terms),
            "condition_number": self.condition_number,
            "residual_rms": self.residual_rms.tolist(), "samples": self.samples,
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
    if rows < 2 * A.shape[1]:
        raise IdentificationError(
            f"{rows // nv} samples after filtering give {rows} equations for {A.shape[1]} "
            f"parameters; need at least {2 * A.shape[1]} equations (longer or more runs)")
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
                         list(robot.joint_names), joint_terms=tuple(terms))
    if params == "full" and not consistent:
        out.pi = pi_free
    if consistent:
        _consistent(out, Yf, tau, w, theta_urdf, nb, prior_weight)
        out.names = list(pf.names)
        out.params = "full"
    return out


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
    """A parameters file written by :meth:`Identification.save` (checked)."""
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError) as err:
        raise IdentificationError(f"{path}: not a parameters file ({err})") from None
    if not isinstance(data, dict) or data.get("format") != "ofsmc-parameters":
        raise IdentificationError(f"{path}: not an ofsmc parameters file (format "
                                  "'ofsmc-parameters', from ofsmc identify --out)")
    return data


def parameters_pi(data: dict, robot) -> FloatArray:
    """The full π of a parameters file for ``robot`` (its joints must match): the identified
    full parameters, or the base ones mapped through the base parameterization (a
    representative π, physical or not)."""
    if list(data.get("joint_names") or []) != list(robot.joint_names):
        raise IdentificationError(
            f"the parameters are of {data.get('robot')!r} (joints {data.get('joint_names')}), "
            f"not of {robot.name} ({list(robot.joint_names)})")
    if data.get("pi") is not None:
        return np.asarray(data["pi"], dtype=float)
    base = robot.with_parameterization("base")
    theta = np.asarray(data["theta"], dtype=float)[: base.parameterization.inertial_size]
    return base.parameterization.pi(np.concatenate(
        [theta, np.zeros(base.parameterization.size - theta.size)]))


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

    Raises:
        IdentificationError: a body of ``pi`` is not physical (a URDF cannot hold it).
    """
    import xml.etree.ElementTree as ET

    from ofsmc._files import atomic_write
    from ofsmc.robot.pseudo_inertia import NONPHYSICAL, min_eigenvalues

    nb = pi.size // 10
    eig = np.empty((1, nb))
    min_eigenvalues(np.ascontiguousarray(pi.reshape(1, nb, 10)), eig)
    if np.any(eig < NONPHYSICAL):
        bad = [robot.joint_names[b] for b in range(nb) if eig[0, b] < NONPHYSICAL]
        raise IdentificationError(f"bodies of {', '.join(bad)} are not physical: identify "
                                  "with --consistent to write a URDF")
    tree = ET.parse(robot.source.urdf)
    root = tree.getroot()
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
    text = ET.tostring(root, encoding="unicode")
    return atomic_write(Path(out), lambda fh: fh.write(text.encode()))
