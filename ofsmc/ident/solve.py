"""The least-squares solutions: base parameters (weighted), the full ones, and the physically
consistent full parameters; the held-out prediction."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ofsmc._validation import FloatArray
from ofsmc.errors import IdentificationError
from ofsmc.ident.logs import (
    MAX_NOISE_SHARE,
    MIN_EFFECTIVE_PER_PARAMETER,
    Log,
    check_outliers,
    effective_samples,
    filtered,
    load_log,
    noise_share,
)
from ofsmc.robot.params_file import PARAMETERS_FORMAT, PARAMETERS_VERSION

__all__ = ["Identification", "identify", "predict_torque"]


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
            "format": PARAMETERS_FORMAT, "version": PARAMETERS_VERSION, "robot": self.robot,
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


