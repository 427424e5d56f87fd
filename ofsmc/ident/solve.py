"""The least-squares solutions: base parameters (weighted), the full ones, and the physically
consistent full parameters; the held-out prediction."""

from __future__ import annotations

import itertools
import json
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ofsmc._validation import FloatArray
from ofsmc.errors import IdentificationError
from ofsmc.ident.logs import (
    MAX_HIGH_FREQUENCY,
    MAX_NOISE_SHARE,
    MIN_EFFECTIVE_PER_PARAMETER,
    Log,
    _design,
    _kept,
    check_outliers,
    effective_samples,
    filtered,
    high_frequency,
    load_log,
    noise_share,
)
from ofsmc.ident.uncertainty import hac_covariance, hausman_test, scores
from ofsmc.robot.params_file import PARAMETERS_FORMAT, PARAMETERS_VERSION

__all__ = ["DEFAULT_HOLDOUT", "METHODS", "Identification", "Instruments", "identify",
           "predict_torque"]


#: the held-out share of each log by default (its last samples)
DEFAULT_HOLDOUT = 0.2
#: IV stops when no parameter moves by more than this share of its σ (or after the limit:
#: the instruments of a sliding-mode loop are re-simulated each time, and the estimate then
#: wanders by a few tenths of σ from one iteration to the next, which the report shows)
IV_TOLERANCE = 0.1
IV_MAX_ITERATIONS = 10
#: rows slower than this [rad/s] are left out where Coulomb friction is identified
DEFAULT_MIN_SPEED = 0.05
#: rows whose residual from the first solution exceeds this many robust σ are left out
OUTLIER_RESIDUAL = 6.0
#: λ of the consistent solution when there are no held-out data to choose it on
DEFAULT_WEIGHT = 1e-3
METHODS = ("ls", "iv")
PRIORS = ("urdf", "box")


@dataclass
class Identification:
    """What :func:`identify` found (JSON: :meth:`~ofsmc.ident.Identification.to_dict`,
    :meth:`~ofsmc.ident.Identification.save`).

    ``std`` is the calibrated σ (the HAC sandwich of :mod:`ofsmc.ident.uncertainty`; for IV,
    IV's), ``std_classical`` the σ that treats the rows as independent, ``effective_samples``
    the samples divided by the median variance inflation between the two. ``heldout_rms`` is
    the residual on the data kept out of the fit (``None`` without held-out data).
    """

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
    method: str = "ls"
    std_classical: FloatArray | None = None
    bandwidth: int = 0
    heldout_rms: FloatArray | None = None
    heldout_samples: int = 0
    heldout: str = ""
    theta_ls: FloatArray | None = None
    std_ls: FloatArray | None = None
    iterations: int = 0
    hausman: dict | None = None
    base_names: list[str] = field(default_factory=list)
    base_theta: FloatArray | None = None
    base_std: FloatArray | None = None
    prior: str = ""
    weight: float | None = None
    weights_tried: list[list[float]] = field(default_factory=list)
    moved: dict | None = None
    unseen: dict | None = None
    unexplained: float = 0.0
    bursts: float = 0.0
    slow: float = 0.0
    min_speed: float = 0.0
    base_std_classical: FloatArray | None = None
    iv_moves: list[float] = field(default_factory=list)
    iv_converged: bool | None = None

    def to_dict(self) -> dict[str, Any]:
        from ofsmc._json import json_plain

        def arr(x):
            return None if x is None else np.asarray(x).tolist()

        return json_plain({
            "format": PARAMETERS_FORMAT, "version": PARAMETERS_VERSION, "robot": self.robot,
            "params": self.params, "consistent": self.consistent, "method": self.method,
            "names": self.names, "theta": arr(self.theta), "std": arr(self.std),
            "std_classical": arr(self.std_classical), "pi": arr(self.pi),
            "joint_names": self.joint_names, "joint_terms": list(self.joint_terms),
            "condition_number": self.condition_number,
            "residual_rms": arr(self.residual_rms), "heldout_rms": arr(self.heldout_rms),
            "heldout": self.heldout, "heldout_samples": self.heldout_samples,
            "samples": self.samples, "effective_samples": self.effective_samples,
            "bandwidth": self.bandwidth, "noise_share": self.noise_share,
            "theta_ls": arr(self.theta_ls), "std_ls": arr(self.std_ls),
            "iterations": self.iterations, "hausman": self.hausman,
            "base_names": self.base_names, "base_theta": arr(self.base_theta),
            "base_std": arr(self.base_std), "prior": self.prior, "weight": self.weight,
            "weights_tried": self.weights_tried, "moved": self.moved, "unseen": self.unseen,
            "unexplained": self.unexplained, "bursts": self.bursts, "slow": self.slow,
            "min_speed": self.min_speed, "base_std_classical": arr(self.base_std_classical),
            "iv_moves": self.iv_moves,
            "iv_converged": self.iv_converged,
            "kinematics": self.kinematics, "nonphysical_bodies": self.nonphysical_bodies,
            "min_pseudo_inertia_eig": self.min_pseudo_inertia_eig})

    def save(self, path: str | Path) -> Path:
        from ofsmc._files import atomic_write

        text = json.dumps(self.to_dict(), indent=1)
        return atomic_write(Path(path), lambda fh: fh.write(text.encode()))


def _stack(robot, logs: list[Log], cutoff: float, held: bool = True
           ) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The full regressor (with the joint terms' columns: friction ``diag(q̇)``,
    ``diag(tanh(q̇/0.01))``, armature ``diag(q̈)``), τ and each row's joint speed |q̇_j|,
    stacked."""
    Ys, taus, speeds = [], [], []
    par = robot.parameterization
    for log in logs:
        q, v, a, tau = filtered(log, cutoff, held)
        for k in range(q.shape[0]):
            Ys.append(par.regressor(robot.full_regressor(q[k], v[k], v[k], a[k]), v[k], a[k]))
        taus.append(tau.ravel())
        speeds.append(np.abs(v).ravel())
    return np.vstack(Ys), np.concatenate(taus), np.concatenate(speeds)


#: a closed-loop simulator for IV: ``instruments(log, plant) → Log`` re-runs ``log``'s
#: experiment on ``plant`` (a Robot with the current estimate) without noise
Instruments = Callable[[Log, Any], Log]


def identify(files, robot, *, params: str = "base", consistent: bool = False,
             cutoff: float = 10.0, held: bool = True, method: str = "ls",
             instruments: Instruments | None = None, holdout: float = DEFAULT_HOLDOUT,
             validate=(), prior: str | Any | None = None, weight: float | None = None,
             min_speed: float | None = None) -> Identification:
    """Identify ``robot``'s parameters from logged runs (see the package's description).

    Args:
        files: result files (``.npz``) or CSV files of ``robot``.
        robot: a :class:`~ofsmc.robot.Robot` (load it with ``friction=True`` / ``armature=True`` to
            identify those columns too; they regroup with the bodies' inertias where the
            torques see only the sum).
        params: ``"base"`` (the identifiable combinations) or ``"full"``.
        consistent: solve for the full parameters with every body physically consistent,
            regularized towards ``prior`` by the log-det divergence.
        cutoff: the low-pass cutoff [Hz] of the zero-phase filter.
        held: the logged torque was held over each sample (a digital controller's command,
            ofsmc's results); ``False`` for torques measured at the sample instants.
        method: ``"ls"`` (weighted least squares) or ``"iv"`` (IDIM-IV: instruments from
            the closed loop simulated with the current estimate, iterated; with the
            Durbin–Wu–Hausman test against least squares). IV needs ``instruments``
            (:func:`ofsmc.scenarios.closed_loop_instruments` re-runs a result file's
            scenario).
        holdout: the share of each log (its last samples) kept out of the fit for
            validation (0: none); ignored when ``validate`` is given.
        validate: files kept out of the fit instead (their held-out residual is reported).
        prior: of the consistent solution (default ``"urdf"``; refused without
            ``consistent``): ``"urdf"`` (the robot's values), ``"box"`` (each
            body a uniform cube of half its mass,
            :func:`~ofsmc.robot.pseudo_inertia.box_guess`), a parameters file's dict
            (:func:`~ofsmc.ident.read_parameters`) or
            the full parameters (10 per body, then the joint terms).
        weight: the divergence's weight λ; ``None`` chooses it on the held-out data.
        min_speed: rows of a joint moving slower than this [rad/s] get no weight (default
            0.05 where Coulomb friction is identified, else 0): near a reversal the smoothed
            sign is not how a joint's dry friction behaves.

    Raises:
        IdentificationError: a file from another robot, too few samples, a regressor that
            does not excite every parameter asked for (the message names them), an option
            that cannot apply.
    """
    from ofsmc.robot.pseudo_inertia import NONPHYSICAL, min_eigenvalues

    if params not in ("base", "full"):
        raise IdentificationError(f"params={params!r}: expected 'base' or 'full'")
    if method not in METHODS:
        raise IdentificationError(f"method={method!r}: expected one of {', '.join(METHODS)}")
    if method == "iv" and instruments is None:
        raise IdentificationError(
            "method='iv' needs the closed loop to simulate its instruments: pass "
            "instruments=ofsmc.scenarios.closed_loop_instruments() (the CLI does)")
    if method == "iv" and params == "full" and not consistent:
        raise IdentificationError(
            "method='iv' estimates identifiable parameters: params='full' has directions no "
            "data can see (use params='base', or consistent=True)")
    for name, value in (("prior", prior), ("weight", weight)):
        if value is not None and not consistent:
            raise IdentificationError(f"{name} shapes the consistent solution only: give "
                                      "consistent=True (--consistent)")
    if not (isinstance(holdout, int | float) and 0 <= holdout < 0.9):
        raise IdentificationError(f"holdout={holdout!r}: expected a share in [0, 0.9)")
    if weight is not None and not (isinstance(weight, int | float) and weight > 0
                                   and math.isfinite(weight)):
        raise IdentificationError(f"weight={weight!r}: expected a number > 0")
    files = [files] if isinstance(files, str | Path) else list(files)
    if not files:
        raise IdentificationError("no files to identify from")
    validate = [validate] if isinstance(validate, str | Path) else list(validate)
    logs = [load_log(f, robot) for f in files]
    held_logs = [load_log(f, robot) for f in validate]
    shares = _check_logs(logs + held_logs, robot, cutoff)
    if validate:
        train_logs, where = logs, "the files " + ", ".join(str(f) for f in validate)
    elif holdout > 0:
        pairs = [lg.split(holdout) for lg in logs]
        train_logs, held_logs = [a for a, _ in pairs], [b for _, b in pairs]
        where = f"the last {holdout:.0%} of each log"
    else:
        train_logs, held_logs, where = logs, [], ""
    terms = robot.parameterization.joint_terms
    full_robot = _as_kind(robot, "full")
    Yf, tau, speed = _stack(full_robot, train_logs, cutoff, held)
    nb = full_robot.pi.size // 10
    theta_urdf = full_robot.theta  # π and the joint terms
    body_names = [full_robot.joint_names[b] for b in range(nb)]
    nv = robot.nv
    pbase = _extended_base(full_robot)
    Pb, Rb, base_names = pbase.P, pbase.regroup, pbase.names
    if params == "full" and not consistent:
        P, names = np.eye(Yf.shape[1]), list(full_robot.parameterization.names)
    else:  # base (the consistent solution's data term too: what the data can identify)
        P, names = Pb, list(base_names)
    A = Yf @ P
    rows = A.shape[0]
    n_eff = sum(effective_samples(lg, cutoff) for lg in train_logs)
    need = MIN_EFFECTIVE_PER_PARAMETER * A.shape[1]
    if rows < 2 * A.shape[1] or n_eff * nv < need:
        raise IdentificationError(
            f"{rows // nv} samples after filtering, {n_eff:.3g} of them independent at the "
            f"{cutoff:g} Hz cutoff, give {n_eff * nv:.3g} independent equations for "
            f"{A.shape[1]} parameters; need at least {need:g} (longer or more runs"
            + (", or a smaller holdout)" if held_logs and not validate else ")"))
    for lg in held_logs:
        n_held = lg.t.size
        fs = 1.0 / float(np.median(np.diff(lg.t))) if n_held > 1 else 1.0
        if n_held < 50 or _kept(n_held, fs, cutoff).start * 2 >= n_held - 8:
            raise IdentificationError(
                f"{lg.path}: {n_held} samples are too few to validate on at the {cutoff:g} Hz "
                "cutoff (the filter's edges take them): longer logs, a larger holdout, "
                "validate files, or holdout 0 (no validation)")
        _design(lg, cutoff)  # uniform in time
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
    # rows of a joint slower than min_speed carry no weight where Coulomb friction is
    # identified: its sign model is wrong near a reversal (a real joint sticks; MuJoCo's
    # friction loss is a soft constraint), and those rows would bias F_c and F_v
    if min_speed is None:
        min_speed = DEFAULT_MIN_SPEED if "coulomb" in terms else 0.0
    if not (isinstance(min_speed, int | float) and 0 <= min_speed < math.inf):
        raise IdentificationError(f"min_speed={min_speed!r}: expected a speed ≥ 0 [rad/s]")
    mask = (speed >= min_speed).astype(float)
    slow = float(1.0 - np.mean(mask))
    # samples in a burst the low-pass cannot follow (high_frequency) carry no weight either
    burst = np.concatenate([high_frequency(lg, cutoff) for lg in train_logs]) \
        > MAX_HIGH_FREQUENCY
    mask *= np.repeat(~burst, nv)
    kept_rows = mask.reshape(-1, nv).sum(axis=0)
    if np.any(kept_rows < 0.1 * (rows // nv)):
        j = int(np.argmin(kept_rows))
        raise IdentificationError(
            f"joint {robot.joint_names[j]} moves faster than min_speed = {min_speed:g} rad/s "
            f"in only {kept_rows[j] / (rows // nv):.0%} of the samples (at least 10 % are "
            "needed): a lower min_speed, or a reference that moves the joint")
    # weighted least squares: the residual per joint sets the weights; rows the rigid-body
    # model cannot explain (beyond OUTLIER_RESIDUAL robust σ of the first solution's residual:
    # a burst of chattering, a collision) are left out and counted
    w = mask.copy()
    speed_mask = mask.copy()
    for step in range(3):
        x, *_ = np.linalg.lstsq(A * w[:, None], tau * w, rcond=None)
        e_all = (A @ x - tau).reshape(-1, nv)
        if step == 0:
            kept = speed_mask.reshape(-1, nv) > 0
            robust = np.array([1.4826 * np.median(np.abs(c[k] - np.median(c[k])))
                               if k.any() else 0.0 for c, k in zip(e_all.T, kept.T,
                                                                   strict=True)])
            outlier = np.abs(e_all) > OUTLIER_RESIDUAL * np.maximum(robust, 1e-300)
            mask = speed_mask * ~outlier.ravel()
            kept_rows = mask.reshape(-1, nv).sum(axis=0)
        res = e_all * mask.reshape(-1, nv)
        sig = np.sqrt(np.sum(res * res, axis=0) / np.maximum(kept_rows, 1))
        sig[sig == 0] = 1.0
        w_joint = 1.0 / sig
        w = np.tile(w_joint, rows // nv) * mask
    unexplained = float(np.sum(speed_mask * (1 - mask)) / max(1.0, float(np.sum(speed_mask))))
    bursts = float(np.mean(burst))
    w2 = w * w
    out_std = cov = std_classical = None
    L = 0
    identifiable = not (params == "full" and not consistent)
    if identifiable:
        cov, std_classical, L = _covariance(A, A, tau, x, w2, nv, _blocks(train_logs, cutoff),
                                            _filter_lags(train_logs, cutoff))
        out_std = np.sqrt(np.diag(cov))
    inflation = (float(np.median(out_std ** 2 / np.maximum(std_classical, 1e-300) ** 2))
                 if identifiable else None)
    ident_extra: dict[str, Any] = {}
    if method == "iv":
        x_ls, cov_ls = x, cov
        x, cov, std_classical, L, iterations, moves = _iv(
            x_ls, cov_ls, A, tau, w2, P, pbase, full_robot, logs, train_logs, validate,
            holdout, cutoff, held, instruments)
        out_std = np.sqrt(np.diag(cov))
        test = hausman_test(x, cov, x_ls, cov_ls)
        ident_extra = {"theta_ls": x_ls, "std_ls": np.sqrt(np.diag(cov_ls)),
                       "iterations": iterations, "hausman": test.as_dict(),
                       "iv_moves": moves, "iv_converged": moves[-1] < IV_TOLERANCE}
    rms = np.sqrt(np.sum((((A @ x - tau) * mask).reshape(-1, nv)) ** 2, axis=0)
                  / np.maximum(kept_rows, 1))
    # ---- which bodies the unconstrained full solution leaves non-physical
    d, *_ = np.linalg.lstsq(Yf * w[:, None], (tau - Yf @ theta_urdf) * w, rcond=None)
    pi_free = (theta_urdf + d)[: 10 * nb]
    eig = np.empty((1, nb))
    min_eigenvalues(np.ascontiguousarray(pi_free.reshape(1, nb, 10)), eig)
    bad = [body_names[b] for b in range(nb) if eig[0, b] < NONPHYSICAL]
    out = Identification(robot.name, params, names, x, out_std, cond, rms, rows // nv, bad,
                         list(robot.joint_names), joint_terms=tuple(terms),
                         kinematics=robot.kinematic_signature(), noise_share=shares.tolist(),
                         effective_samples=float(rows // nv / inflation) if inflation
                         else float(n_eff), method=method, std_classical=std_classical,
                         bandwidth=L, heldout=where, unexplained=unexplained, bursts=bursts,
                         slow=slow, min_speed=float(min_speed), **ident_extra)
    if params == "full" and not consistent:
        out.pi = pi_free
    elif not consistent:  # a representative (physical or not) that gives the same torques
        out.pi = (pbase.pi0 + Pb @ x)[: 10 * nb]
    Yh = th = None
    if held_logs:
        Yh, th, speed_h = _stack(full_robot, held_logs, cutoff, held)
        out.heldout_samples = th.size // nv
    if consistent:
        x0, label = _prior("urdf" if prior is None else prior, full_robot, robot)
        x0, moved_in = _inside(x0, nb, body_names)
        if moved_in:
            label += (f" ({', '.join(moved_in)} at the cone's edge — a point mass, a rod — "
                      "moved inside by 1e-6 of its trace)")
        mask_h = None if Yh is None else (speed_h >= min_speed).astype(float) * np.repeat(
            np.concatenate([high_frequency(lg, cutoff) for lg in held_logs])
            <= MAX_HIGH_FREQUENCY, nv)
        _consistent(out, x, cov, Rb, x0, nb, Yh, th, mask_h, w_joint, weight, terms, nv, L)
        out.prior = label
        out.base_names, out.base_theta, out.base_std = list(base_names), x, out_std
        out.base_std_classical = std_classical
        out.names = list(full_robot.parameterization.names)
        out.params = "full"
        out.unseen = _unseen(Rb, body_names, out.names)
        out.residual_rms = np.sqrt(np.sum((((Yf @ out.theta - tau) * mask).reshape(-1, nv))
                                          ** 2, axis=0) / np.maximum(kept_rows, 1))
    if held_logs:
        theta_full = out.theta if out.params == "full" else Pb @ out.theta
        out.heldout_rms = np.sqrt(np.mean(((Yh @ theta_full - th).reshape(-1, nv)) ** 2,
                                          axis=0))
    return out


def _blocks(logs: list[Log], cutoff: float) -> list[int]:
    """The kept samples of each log (the HAC's lags stay within one)."""
    out = []
    for lg in logs:
        dt = float(np.median(np.diff(lg.t)))
        out.append(len(range(*_kept(lg.t.size, 1.0 / dt, cutoff).indices(lg.t.size))))
    return out


def _filter_lags(logs: list[Log], cutoff: float) -> float:
    """Kept samples over which the filter correlates the residuals: ``fs / (2 f_c)`` raw
    samples over the decimation step."""
    dt = float(np.median(np.diff(logs[0].t)))
    fs = 1.0 / dt
    return (fs / (2.0 * cutoff)) / max(1, int(fs / (10 * cutoff)))


def _covariance(Z, A, tau, x, w2, nv, sizes, floor):
    """``(HAC covariance, classical σ, bandwidth)`` of ``x = (ZᵀWA)⁻¹ZᵀWy`` (the bandwidth
    at least ``floor`` lags)."""
    e = tau - A @ x
    g = scores(Z, w2, e, nv)
    bounds = np.cumsum([0, *sizes])
    blocks = [g[a:b] for a, b in itertools.pairwise(bounds)]
    B = (Z * w2[:, None]).T @ A
    cov, L = hac_covariance(B, blocks, floor)
    dof = max(1, int(np.count_nonzero(w2)) - A.shape[1])
    sigma2 = float(np.sum(w2 * e * e)) / dof
    Binv = np.linalg.inv(B)
    classical = np.sqrt(np.maximum(np.diag(sigma2 * Binv @ ((Z * w2[:, None]).T @ Z)
                                           @ Binv.T), 0.0))
    return cov, classical, L


def _iv(x, cov, A, tau, w2, P, pbase, full_robot, logs, train_logs, validate, holdout,
        cutoff, held, instruments):
    """IDIM-IV (Janot, Vandanjon & Gautier 2014): the instruments Z are the regressor of the
    closed loop simulated with the current estimate; ``θ ← (ZᵀWA)⁻¹ ZᵀWy`` until no
    parameter moves by more than :data:`IV_TOLERANCE` of its σ."""
    nv = full_robot.nv
    sizes, floor = _blocks(train_logs, cutoff), _filter_lags(train_logs, cutoff)
    from ofsmc.ident.consistent import solve_regularized

    prior = np.asarray(full_robot.theta, dtype=float)
    nb = full_robot.pi.size // 10
    R = pbase.regroup
    phys, moves = None, []
    for it in range(1, IV_MAX_ITERATIONS + 1):  # noqa: B007
        # the plant of the instruments: a physical arm with the current estimate's torques
        # (the representative nearest the URDF can have a mass matrix that is not positive
        # definite, and its closed loop then diverges): the log-det-regularized solution
        # around the estimate with its covariance, a small weight (warm-started from the
        # last iteration's)
        Si = np.linalg.inv(cov)
        Si = 0.5 * (Si + Si.T)
        H = R.T @ Si @ R
        phys = solve_regularized(H, R.T @ Si @ x, float(x @ Si @ x), prior, nb, 1e-2,
                                 start=phys).x
        plant = full_robot.with_theta(phys, check=False)
        sims = [instruments(lg, plant) for lg in logs]
        if not validate and holdout > 0:
            sims = [sm.split(holdout)[0] for sm in sims]
        for sm, lg in zip(sims, train_logs, strict=True):
            if sm.t.shape != lg.t.shape or not np.allclose(sm.t, lg.t, atol=1e-9):
                raise IdentificationError(
                    f"{lg.path}: the simulated closed loop has {sm.t.size} samples where the "
                    f"log has {lg.t.size}: the instruments must be on the log's times")
        Yz, _, _ = _stack(full_robot, sims, cutoff, held)
        Z = Yz @ P
        B = (Z * w2[:, None]).T @ A
        x_new = np.linalg.solve(B, (Z * w2[:, None]).T @ tau)
        cov, classical, L = _covariance(Z, A, tau, x_new, w2, nv, sizes, floor)
        moved = float(np.max(np.abs(x_new - x) / np.maximum(np.sqrt(np.diag(cov)), 1e-300)))
        moves.append(moved)
        x = x_new
        if moved < IV_TOLERANCE:
            break
    return x, cov, classical, L, it, moves


def _inside(x0: FloatArray, nb: int, body_names: list[str]) -> tuple[FloatArray, list[str]]:
    """The prior with every body on the cone's edge (a singular pseudo-inertia: a point mass
    like the paper's links, a rod, a plate) moved just inside, ``J + 1e-6 tr(J) 1`` — the
    log-det divergence needs J⁰ ≻ 0. A body clearly outside (λ_min < −1e-9 tr J) is refused.

    Raises:
        IdentificationError: naming the bodies that are not physical.
    """
    from ofsmc.robot.pseudo_inertia import pi_from_pseudo, pseudo_inertia

    x0 = x0.copy()
    moved, bad = [], []
    J = np.empty((4, 4))
    for k in range(nb):
        pseudo_inertia(np.ascontiguousarray(x0[10 * k:10 * k + 10]), J)
        tr = float(np.trace(J))
        low = float(np.linalg.eigvalsh(J)[0])
        if not tr > 0 or low < -1e-9 * tr:
            bad.append(body_names[k])
        elif low < 1e-6 * tr:
            out = np.empty(10)
            pi_from_pseudo(J + 1e-6 * tr * np.eye(4), out)
            x0[10 * k:10 * k + 10] = out
            moved.append(body_names[k])
    if bad:
        raise IdentificationError(
            f"the prior's bodies {', '.join(bad)} are not physical (their pseudo-inertia has a "
            "negative eigenvalue): a log-det prior must be physical; give --prior box or a "
            "physical parameters file")
    return x0, moved


def _prior(prior, full_robot, robot) -> tuple[FloatArray, str]:
    """The prior's full parameters and joint terms, and its label."""
    nb = full_robot.pi.size // 10
    x0 = np.array(full_robot.theta, dtype=float)
    if isinstance(prior, str):
        if prior == "urdf":
            return x0, "urdf"
        if prior == "box":
            from ofsmc.robot.pseudo_inertia import box_guess

            x0[: 10 * nb] = box_guess(full_robot.with_parameterization("full"))[: 10 * nb]
            return x0, "box (half of each mass, a uniform cube at its centre)"
        raise IdentificationError(f"prior={prior!r}: expected 'urdf', 'box', a parameters "
                                  "file's contents or the full parameters")
    if isinstance(prior, dict):
        from ofsmc.robot.params_file import parameters_pi

        x0[: 10 * nb] = parameters_pi(prior, robot)
        found = dict(zip(prior.get("names") or [], prior.get("theta") or [], strict=False))
        names = full_robot.parameterization.names
        for i in range(10 * nb, x0.size):
            if names[i] in found:
                x0[i] = float(found[names[i]])
        return x0, f"the parameters file {prior.get('_path', '')}".strip()
    arr = np.asarray(prior, dtype=float)
    if arr.shape != x0.shape or not np.all(np.isfinite(arr)):
        raise IdentificationError(f"prior: {arr.size} values; {robot.name} with its joint "
                                  f"terms has {x0.size} (10 per body, then the joint terms)")
    return arr.copy(), "given"


def _consistent(out: Identification, theta_b, cov_b, R, x0, nb, Yh, th, mask_h, w_joint,
                weight, terms, nv, block) -> None:
    """Full parameters with every body physical (:mod:`ofsmc.ident.consistent`): the data
    term is the base estimate with its calibrated covariance, ``½ (R x − θ̂)ᵀ Σ⁻¹ (R x − θ̂)``
    (the same minimum as the weighted residual's, in units of σ), the regularizer the log-det
    divergence to the prior, its weight chosen on the held-out data."""
    from ofsmc.ident.consistent import (
        JOINT_FLOOR,
        choose_weight,
        divergences,
        solve_regularized,
    )
    from ofsmc.robot.pseudo_inertia import min_eigenvalues

    Si = np.linalg.inv(cov_b)
    Si = 0.5 * (Si + Si.T)
    H = R.T @ Si @ R
    b = R.T @ Si @ theta_b
    c = float(theta_b @ Si @ theta_b)
    floors = np.repeat([JOINT_FLOOR[t] for t in terms], nv) if terms else np.zeros(0)
    scale = np.maximum(np.abs(x0[10 * nb:]), floors)
    wrow = None if Yh is None else np.tile(w_joint, Yh.shape[0] // nv) * mask_h

    def heldout(x):
        return np.sum(((wrow * (Yh @ x - th)) ** 2).reshape(-1, nv), axis=1)

    if weight is None and Yh is not None:
        sol, tried = choose_weight(H, b, c, x0, nb, heldout, scale=scale, block=max(1, block))
        out.weights_tried = [[lam, score] for lam, score in tried]
    else:
        sol = solve_regularized(H, b, c, x0, nb, DEFAULT_WEIGHT if weight is None else weight,
                                scale=scale)
    th_x = sol.x
    eig = np.empty((1, nb))
    min_eigenvalues(np.ascontiguousarray(th_x[: 10 * nb].reshape(1, nb, 10)), eig)
    out.theta = th_x
    out.pi = th_x[: 10 * nb]
    out.std = None
    out.std_classical = None
    out.consistent = True
    out.weight = sol.weight
    out.min_pseudo_inertia_eig = eig[0].tolist()
    m, m0 = th_x[: 10 * nb: 10], x0[: 10 * nb: 10]
    out.moved = {"divergence": divergences(th_x, x0, nb).tolist(),
                 "mass_change": ((m - m0) / np.maximum(np.abs(m0), 1e-12)).tolist(),
                 "base_misfit_sigma": float(np.sqrt(max(0.0, 2.0 * sol.data)
                                                    / max(1, theta_b.size))),
                 "converged": bool(sol.converged), "newton_iterations": int(sol.iterations)}


def _unseen(R, body_names, names) -> dict:
    """What the data cannot see: the regressor's null space (``R x = 0``: directions no torque
    depends on), its dimension, and per body the share of its mass (a unit change of it) that
    lies there — that much of the mass is the prior's, not the data's."""
    _, s, Vt = np.linalg.svd(R)
    rank = int(np.sum(s > 1e-9 * s[0]))
    N = Vt[rank:]
    nb = len(body_names)
    share = [float(np.linalg.norm(N[:, 10 * b])) for b in range(nb)]
    return {"dimension": int(N.shape[0]), "of": int(R.shape[1]),
            "mass_share_unseen": dict(zip(body_names, share, strict=True))}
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


def predict_torque(ident: Identification, robot, log: Log, cutoff: float = 10.0
                   ) -> tuple[FloatArray, FloatArray]:
    """``(τ predicted, τ logged)`` on another run (filtered alike): the held-out check."""
    Yf, tau, _ = _stack(_as_kind(robot, "full"), [log], cutoff)
    full = _as_kind(robot, "full")
    theta = ident.theta if ident.params == "full" else _extended_base(full).P @ ident.theta
    return (Yf @ theta).reshape(-1, robot.nv), tau.reshape(-1, robot.nv)


def _as_kind(robot, kind: str):
    """``robot`` with the ``full`` or ``base`` parameterization (its joint terms kept)."""
    par = robot.parameterization
    return robot if par.kind == kind else \
        robot.with_parameterization(kind, joint_terms=par.joint_terms)


def _extended_base(full_robot):
    """The base parameterization of the full parameters *and* the joint terms together: an
    armature's column ``diag(q̈)`` is, on a joint whose body turns about that axis only, the
    body's inertia about the axis (the first joint of every arm), so the two regroup; friction
    regroups with nothing. ``P`` maps base θ to the full parameters and joint terms
    (``Y_ext P θ`` = the torques), ``regroup`` (R) is ``θ = R x``, ``pi0 + P θ`` the
    representative nearest the URDF's values. Cached on ``full_robot``."""
    from ofsmc.robot.params import base

    cached = full_robot.__dict__.get("_ident_extended_base")
    if cached is not None:
        return cached
    par = full_robot.parameterization

    def sample(rng):
        q = full_robot.random_configuration(rng)
        v, a = rng.standard_normal(full_robot.nv), rng.standard_normal(full_robot.nv)
        return par.regressor(full_robot.full_regressor(q, v, v, a), v, a)

    nb = full_robot.pi.size // 10
    out = base(np.asarray(full_robot.theta, dtype=float), list(full_robot.joint_names[:nb]),
               sample, names=tuple(par.names))
    full_robot.__dict__["_ident_extended_base"] = out
    return out
