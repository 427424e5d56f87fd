r"""Parameterizations: what the adaptive law estimates.

Every parameterization is affine in Pinocchio's inertial parameters :math:`\pi` (10 per moving body,
``[m, m c_x, m c_y, m c_z, I_xx, I_xy, I_yy, I_xz, I_yz, I_zz]``):

.. math::

    \pi = \pi_0 + P \theta, \qquad Y(q, \dot q, \dot q_r, \ddot q_r)\,\pi
        = Y_{\text{full}} P\,\theta + Y_{\text{full}}\,\pi_0 ,

so the controller's regressor is :math:`Y_{\text{full}} P` and its known part
:math:`Y_{\text{full}} \pi_0` (zero for ``full``, ``masses`` and ``base``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ofsmc._validation import FloatArray, as_vector
from ofsmc.errors import ConfigError

__all__ = ["COULOMB_VELOCITY", "JOINT_TERMS", "PARAMETERIZATIONS", "PI_NAMES",
           "Parameterization", "coulomb_sign"]

PI_NAMES = ("m", "mcx", "mcy", "mcz", "Ixx", "Ixy", "Iyy", "Ixz", "Iyz", "Izz")
PARAMETERIZATIONS = ("full", "masses", "payload", "base")
#: optional per-joint columns: viscous friction F_v [N·m·s/rad], Coulomb friction F_c [N·m],
#: rotor armature I_a [kg·m²]
JOINT_TERMS = ("viscous", "coulomb", "armature")
#: velocity scale of the smoothed Coulomb sign, tanh(v / COULOMB_VELOCITY) [rad/s]
COULOMB_VELOCITY = 1e-2


def coulomb_sign(v: FloatArray) -> FloatArray:
    """The smoothed sign of Coulomb friction, ``tanh(v / 0.01 rad/s)`` (smooth for RK4)."""
    return np.tanh(v / COULOMB_VELOCITY)


@dataclass(frozen=True, eq=False)
class Parameterization:
    r"""An affine map :math:`\pi = \pi_0 + P\theta` from the estimate :math:`\theta` to π.

    Attributes:
        kind: ``full``, ``masses``, ``payload`` or ``base``.
        names: one name per entry of :math:`\theta`.
        P: ``(10 N, p)`` matrix.
        pi0: ``(10 N,)`` known parameters.
        columns: when ``P`` only selects columns of the identity, their indices (fast path).
        has_known_part: whether :math:`Y \pi_0` must be added to the torque (``payload`` only).
        joint_terms: optional per-joint parameters appended to θ after the inertial ones, in
            the order of :data:`~ofsmc.robot.params.JOINT_TERMS`: ``viscous`` (column ``diag(v)``),
            ``coulomb``
            (``diag(tanh(v/0.01))``), ``armature`` (``diag(a_r)``).
        regroup: for ``base``, the matrix R of ``θ = R π`` (the regrouping the torques see:
            ``θ = π₁ + K π₂``); ``None`` when θ follows from π by least squares through P.
    """

    kind: str
    names: tuple[str, ...]
    P: FloatArray
    pi0: FloatArray
    columns: np.ndarray | None
    has_known_part: bool
    joint_terms: tuple[str, ...] = ()
    regroup: FloatArray | None = None

    @property
    def size(self) -> int:
        """Number of estimated parameters p (inertial and joint terms)."""
        return len(self.names)

    @property
    def inertial_size(self) -> int:
        """Number of inertial entries of θ (they come first)."""
        return self.P.shape[1]

    def with_joint_terms(self, terms, joint_names) -> Parameterization:
        """This parameterization with per-joint ``terms`` (a subset of
        :data:`~ofsmc.robot.params.JOINT_TERMS`)."""
        import dataclasses

        terms = tuple(t for t in JOINT_TERMS if t in terms)
        suffix = {"viscous": "Fv", "coulomb": "Fc", "armature": "Ia"}
        extra = tuple(f"{j}.{suffix[t]}" for t in terms for j in joint_names)
        return dataclasses.replace(self, names=self.names[: self.inertial_size] + extra,
                                   joint_terms=terms)

    def regressor(self, y_full: FloatArray, v: FloatArray, a_r: FloatArray) -> FloatArray:
        """The controller's regressor: :meth:`reduce` of ``y_full`` and the joint-term columns
        at velocity ``v`` [rad/s] and reference acceleration ``a_r`` [rad/s²]."""
        y = self.reduce(y_full)
        if not self.joint_terms:
            return y
        cols = [y]
        for term in self.joint_terms:
            x = v if term == "viscous" else coulomb_sign(v) if term == "coulomb" else a_r
            cols.append(np.diag(x))
        return np.hstack(cols)

    def reduce(self, y_full: FloatArray) -> FloatArray:
        """The parameterization's regressor ``Y_full P`` from the full ``(nv, 10 N)`` one."""
        if self.kind == "full":
            return y_full
        if self.columns is not None:
            return y_full[:, self.columns]
        return y_full @ self.P

    def pi(self, theta: FloatArray) -> FloatArray:
        """Full inertial parameters for ``theta``: ``pi0 + P theta`` (inertial part of θ)."""
        theta = as_vector("theta", theta, self.size)
        return self.pi0 + self.P @ theta[: self.inertial_size]

    @property
    def has_friction(self) -> bool:
        """Whether θ carries joint friction (then a plant applies the robot's own)."""
        return "viscous" in self.joint_terms or "coulomb" in self.joint_terms

    def joint_values(self, theta: FloatArray) -> dict[str, FloatArray]:
        """The joint-term parts of θ by name (``viscous``, ``coulomb``, ``armature``)."""
        out, start = {}, self.inertial_size
        nv = (self.size - start) // max(1, len(self.joint_terms))
        for term in self.joint_terms:
            out[term] = np.asarray(theta[start : start + nv], dtype=float)
            start += nv
        return out

    def theta_of(self, pi: FloatArray) -> FloatArray:
        """The θ that reproduces ``pi``'s torques: the regrouping for ``base``, else least
        squares through ``P``."""
        if self.regroup is not None:
            return self.regroup @ pi
        theta, *_ = np.linalg.lstsq(self.P, pi - self.pi0, rcond=None)
        return theta


def full(pi: FloatArray, body_names: list[str]) -> Parameterization:
    """θ = π: all 10 parameters of every moving body."""
    n = pi.size
    names = tuple(f"{b}.{p}" for b in body_names for p in PI_NAMES)
    return Parameterization("full", names, np.eye(n), np.zeros(n), np.arange(n), False)


def masses(pi: FloatArray, body_names: list[str]) -> Parameterization:
    """One mass per body, ``π_i = θ_i · π̄_i`` with ``π̄_i = π_i / m_i`` fixed."""
    nb = len(body_names)
    P = np.zeros((pi.size, nb))
    for i in range(nb):
        block = pi[10 * i : 10 * i + 10]
        if block[0] <= 0:
            raise ConfigError(
                f"params='masses' needs a positive mass on every body; {body_names[i]} has "
                f"m={block[0]:g}"
            )
        P[10 * i : 10 * i + 10, i] = block / block[0]
    names = tuple(f"{b}.m" for b in body_names)
    return Parameterization("masses", names, P, np.zeros(pi.size), None, False)


def payload(pi: FloatArray, body_names: list[str], body: str | None) -> Parameterization:
    """The 10 parameters of one body (default: the last); the others are known."""
    name = body_names[-1] if body is None else body
    if name not in body_names:
        raise ConfigError(
            f"payload body {name!r} is not a moving body; expected one of {', '.join(body_names)}"
        )
    k = body_names.index(name)
    cols = np.arange(10 * k, 10 * k + 10)
    P = np.zeros((pi.size, 10))
    P[cols, np.arange(10)] = 1.0
    pi0 = pi.copy()
    pi0[cols] = 0.0
    names = tuple(f"{name}.{p}" for p in PI_NAMES)
    return Parameterization("payload", names, P, pi0, cols, True)


def base(
    pi: FloatArray,
    body_names: list[str],
    sample_regressor: Callable[[np.random.Generator], FloatArray],
    *,
    samples: int = 40,
    seed: int = 0,
    rtol: float = 1e-8,
    names: tuple[str, ...] | None = None,
) -> Parameterization:
    r"""Identifiable combinations by QR with column pivoting of stacked regressors.

    ``pi`` and the sampled regressor's columns may go beyond the bodies' 10 each (identification
    adds the joint terms' columns, so an armature regroups with its body's inertia about the
    axis); ``names`` then names every column.

    With :math:`W \Pi = Q [R_{11}\; R_{12}]`, the independent columns :math:`\pi_1` carry the
    base parameters :math:`\theta = \pi_1 + R_{11}^{-1}R_{12}\,\pi_2`. The map back is
    :math:`\pi = \pi_{\text{nom}} + E_1(\theta - \theta_{\text{nom}})`, so a θ near the loaded
    model's gives a model near it, and :math:`Y_{\text{full}}\pi_0 = 0`.
    """
    import scipy.linalg

    rng = np.random.default_rng(seed)
    W = np.vstack([sample_regressor(rng) for _ in range(samples)])
    scale = np.linalg.norm(W, axis=0)
    # a column that is rounding noise (Panda: a link's COM along its own joint's axis, ~1e-15)
    # must not be scaled up into an "independent" parameter: it is no parameter at all
    unseen = scale <= 1e-10 * scale.max()
    W[:, unseen] = 0.0
    scale[unseen] = 1.0
    _, R, perm = scipy.linalg.qr(W / scale, mode="economic", pivoting=True)
    diag = np.abs(np.diag(R))
    rank = int(np.sum(diag > rtol * diag[0]))
    independent = np.sort(perm[:rank])
    dependent = np.setdiff1d(np.arange(pi.size), independent)
    # Express the dependent columns through the independent ones: W2 = W1 K.
    W1, W2 = W[:, independent], W[:, dependent]
    K = np.linalg.lstsq(W1, W2, rcond=None)[0] if dependent.size else np.zeros((rank, 0))
    theta_nom = pi[independent] + K @ pi[dependent]
    P = np.zeros((pi.size, rank))
    P[independent, np.arange(rank)] = 1.0
    pi0 = pi - P @ theta_nom
    all_names = list(names) if names is not None else [
        f"{b}.{p}" for b in body_names for p in PI_NAMES]
    names = tuple(all_names[i] + ("+" if _has_mix(K, j) else "") for j, i in enumerate(independent))
    R = np.zeros((rank, pi.size))
    R[np.arange(rank), independent] = 1.0
    if dependent.size:
        R[:, dependent] = K
    return Parameterization("base", names, P, pi0, independent, False, regroup=R)


def _has_mix(K: FloatArray, row: int) -> bool:
    return bool(K.size) and bool(np.any(np.abs(K[row]) > 1e-9))
