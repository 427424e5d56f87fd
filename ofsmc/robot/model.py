r"""The :class:`Robot`: M(q), the Christoffel C(q, q̇), g(q) and the Slotine–Li regressor.

All joint vectors have size ``nv`` (one angle per revolute or continuous joint). Pinocchio's
configuration has ``nq ≠ nv`` for continuous joints (cos, sin); that conversion is internal.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from ofsmc._validation import FloatArray, as_vector
from ofsmc.errors import RobotModelError
from ofsmc.robot import params as _params
from ofsmc.robot.kernels import all_finite4, polarization
from ofsmc.robot.params import Parameterization
from ofsmc.robot.sources import RobotSource

__all__ = ["Robot"]

log = logging.getLogger(__name__)

_F64 = np.dtype(np.float64)
#: the pinocchio.Model field holding each joint term of θ
_MODEL_FIELD = {"viscous": "damping", "coulomb": "friction", "armature": "armature"}


def same_kinematics(signature, robot) -> bool:
    """Whether a recorded :meth:`~ofsmc.robot.Robot.kinematic_signature` is ``robot``'s (to 1e-9 m
    and
    1e-9 in each rotation entry: the same URDF numbers, loaded anywhere)."""
    mine = np.asarray(robot.kinematic_signature())
    try:
        theirs = np.asarray(signature, dtype=float)
    except (TypeError, ValueError):
        return False
    return theirs.shape == mine.shape and bool(np.allclose(theirs, mine, rtol=1e-9, atol=1e-9))


def inertial_parameters(model: pin.Model) -> FloatArray:
    """Stack ``Inertia.toDynamicParameters()`` of every moving body: shape ``(10 N,)``."""
    return np.concatenate(
        [model.inertias[j].toDynamicParameters() for j in range(1, model.njoints)]
    )


def set_inertial_parameters(model: pin.Model, pi: FloatArray) -> None:
    """Write ``pi`` (shape ``(10 N,)``) into the model's body inertias."""
    for j in range(1, model.njoints):
        block = pi[10 * (j - 1) : 10 * j]
        if block[0] == 0.0:  # FromDynamicParameters divides by the mass
            if np.any(block[1:4] != 0.0):
                raise RobotModelError(
                    f"joint {model.names[j]!r}: zero mass with a non-zero first moment "
                    f"{block[1:4]} cannot be a rigid body"
                )
            ixx, ixy, iyy, ixz, iyz, izz = block[4:]
            rot = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
            model.inertias[j] = pin.Inertia(0.0, np.zeros(3), rot)
            continue
        model.inertias[j] = pin.Inertia.FromDynamicParameters(block)


def check_physical(model: pin.Model, *, what: str = "model") -> None:
    """Reject a body with non-positive mass or a rotational inertia breaking the triangle rule.

    A model must be physically consistent for forward dynamics (and the adaptation bounds built
    on it) to mean anything, so ofsmc refuses such bodies rather than warning.

    Raises:
        RobotModelError: naming the joint whose child body is invalid and the numbers.
    """
    for j in range(1, model.njoints):
        inertia = model.inertias[j]
        name = model.names[j]
        if not inertia.mass > 0:
            raise RobotModelError(
                f"{what}: the body moved by joint {name!r} has mass {inertia.mass:g} kg; "
                "expected a mass > 0 (give the link an <inertial> with positive mass)"
            )
        moments = np.sort(np.linalg.eigvalsh(inertia.inertia))
        tol = 1e-9 * max(1.0, float(moments[-1]))
        if moments[0] < -tol or moments[0] + moments[1] < moments[2] - tol:
            raise RobotModelError(
                f"{what}: the body moved by joint {name!r} has principal moments "
                f"{np.array2string(moments, precision=6)} kg·m², which break the triangle "
                "inequality I1 + I2 ≥ I3 (not a physical rigid body)"
            )


def repair_inertias(model: pin.Model, *, what: str = "model") -> list[dict]:
    r"""Move every body whose rotational inertia is not physical to the nearest one that is.

    Rule: the inertia about the centre of mass :math:`I_c = R\,\mathrm{diag}(\lambda)R^T`
    keeps its axes R, its mass and its centre of mass; the principal moments λ are replaced by
    their Euclidean projection onto :math:`\{\lambda_1 + \lambda_2 \ge \lambda_3,\
    \lambda \ge 0\}` (sorted λ). For a triangle deficit :math:`d = \lambda_3 - \lambda_1 -
    \lambda_2 > 0` that is :math:`\lambda_{1,2} \mathrel{+}= d/3`, :math:`\lambda_3
    \mathrel{-}= d/3`: the smallest change of :math:`I_c` in the Frobenius norm. Bodies with
    mass ≤ 0 are not repaired (they are refused by :func:`check_physical`).

    Returns:
        One entry per changed body (its joint, the moments before and after [kg·m²], and the
        relative change ``‖ΔI_c‖ / ‖I_c‖``), each also logged as a warning.
    """
    changes = []
    for j in range(1, model.njoints):
        inertia = model.inertias[j]
        if not inertia.mass > 0:
            continue
        lam, R = np.linalg.eigh(inertia.inertia)
        tol = 1e-9 * max(1.0, float(np.max(np.abs(lam))))
        if lam[0] >= -tol and lam[0] + lam[1] >= lam[2] - tol:
            continue
        new = _project_moments(lam)
        before = np.array(inertia.inertia, dtype=float, copy=True)
        fixed = (R * new) @ R.T
        fixed = 0.5 * (fixed + fixed.T)
        rel = float(np.linalg.norm(fixed - before) / np.linalg.norm(before))
        model.inertias[j] = pin.Inertia(float(inertia.mass), np.array(inertia.lever), fixed)
        changes.append({"joint": model.names[j], "moments_before": lam.tolist(),
                        "moments_after": new.tolist(), "relative_change": rel})
        log.warning("%s: repaired the inertia of the body moved by joint %r: principal moments "
                    "%s → %s kg·m² (%.2f %% change)", what, model.names[j],
                    np.array2string(lam, precision=6), np.array2string(new, precision=6),
                    100 * rel)
    return changes


def _project_moments(lam: FloatArray) -> FloatArray:
    """Euclidean projection of sorted moments onto ``λ1 + λ2 ≥ λ3, λ ≥ 0`` (a small convex
    QP, solved by alternating projections onto the two convex sets, which converge to their
    intersection's nearest point through Dykstra's corrections)."""
    x = np.asarray(lam, dtype=float).copy()
    n = np.array([1.0, 1.0, -1.0]) / np.sqrt(3.0)
    p = np.zeros(3)
    q = np.zeros(3)
    for _ in range(200):
        y = x + p
        d = float(n @ y)
        x_half = y - min(d, 0.0) * n  # onto the half-space n·λ ≥ 0
        p = y - x_half
        z = x_half + q
        x_new = np.maximum(z, 0.0)  # onto λ ≥ 0
        q = z - x_new
        if np.allclose(x_new, x, rtol=0, atol=1e-15):
            x = x_new
            break
        x = x_new
    # land inside the cone (not on its boundary within rounding)
    x = np.maximum(x, 0.0)
    s = np.sort(x)
    if s[0] + s[1] < s[2]:
        x[np.argmax(x)] = s[0] + s[1]
    return x


class Robot:
    """A fixed-base arm: dynamics, regressor, limits and a parameterization.

    Build it with :func:`ofsmc.robot.load_robot`. Every public method checks shapes and returns new
    arrays; the methods starting with ``_`` skip the checks for the control loop.

    Attributes:
        name: robot name.
        source: where it was loaded from.
        model: the Pinocchio model (locked joints removed).
        nv: number of joints.
        joint_names: one name per joint.
        parameterization: the affine map ``π = π0 + P θ``.
        theta: the loaded model's parameters in that parameterization, shape ``(p,)``.
    """

    def __init__(
        self,
        model: pin.Model,
        source: RobotSource,
        *,
        params: str | Parameterization = "full",
        payload_body: str | None = None,
        lock: dict[str, float] | None = None,
        base_seed: int = 0,
        visual_factory: Callable[[], Any] | None = None,
        joint_terms: tuple[str, ...] = (),
    ) -> None:
        self.model = model
        self.data = model.createData()
        self.source = source
        self.name = source.name
        self.locked = dict(lock or {})
        self.nv = int(model.nv)
        self.nq = int(model.nq)
        self.joint_names: tuple[str, ...] = tuple(model.names[j] for j in range(1, model.njoints))
        #: bodies whose inertia ``load_robot(..., inertia="repair")`` changed
        self.inertia_repairs: list[dict] = []
        self._visual_factory = visual_factory
        self._visual: Any = None
        self._collision: Any = None
        self._neutral = pin.neutral(model)
        # A gravity-free twin for the 2-call Slotine–Li polarization (see _full_regressor).
        self._model_nog = model.copy()
        self._model_nog.gravity = pin.Motion.Zero()
        self._data_nog = self._model_nog.createData()
        self._zeros = np.zeros(self.nv)
        self._w1, self._w2 = np.empty(self.nv), np.empty(self.nv)  # scratch of the regressor
        self._lower = np.tril_indices(self.nv, -1)
        self._config_is_angles = self.nq == self.nv
        self._read_limits()
        self.pi = inertial_parameters(model)
        if isinstance(params, Parameterization):
            self.parameterization = params
        else:
            par = self._make_parameterization(params, payload_body, base_seed)
            bad = [t for t in joint_terms if t not in _params.JOINT_TERMS]
            if bad:
                from ofsmc.errors import ConfigError

                raise ConfigError(f"joint terms {bad} are unknown; expected some of "
                                  f"{', '.join(_params.JOINT_TERMS)}")
            if joint_terms:
                par = par.with_joint_terms(joint_terms, self.joint_names)
            self.parameterization = par
        self.theta = np.concatenate(
            [self.parameterization.theta_of(self.pi)]
            + [self._joint_value(t) for t in self.parameterization.joint_terms])
        # armature that no θ entry carries: crba/rnea count it, the inertial regressor does not
        self._armature_known = (
            np.asarray(model.armature, dtype=float).copy()
            if "armature" not in self.parameterization.joint_terms
            and np.any(np.asarray(model.armature) != 0) else None)

    def _joint_value(self, term: str) -> FloatArray:
        return np.asarray(getattr(self.model, _MODEL_FIELD[term]), dtype=float).copy()

    def friction_torque(self, v: ArrayLike) -> FloatArray:
        """The model's joint friction ``F_v v + F_c tanh(v / 0.01)`` [N·m] (URDF ``<dynamics>``
        damping and friction, or the estimated values), shape ``(nv,)``."""
        v = as_vector("v", v, self.nv)
        return (np.asarray(self.model.damping) * v
                + np.asarray(self.model.friction) * _params.coulomb_sign(v))

    # ----------------------------------------------------------------------------------------
    # construction helpers

    def _read_limits(self) -> None:
        m = self.model
        lower = np.full(self.nv, -np.inf)
        upper = np.full(self.nv, np.inf)
        for j in range(1, m.njoints):
            joint = m.joints[j]
            if joint.nq == joint.nv == 1:
                lo, hi = m.lowerPositionLimit[joint.idx_q], m.upperPositionLimit[joint.idx_q]
                if lo < hi:
                    lower[joint.idx_v], upper[joint.idx_v] = lo, hi
        self.position_lower: FloatArray = lower
        self.position_upper: FloatArray = upper
        vel = np.asarray(m.velocityLimit, dtype=float).copy()
        eff = np.asarray(m.effortLimit, dtype=float).copy()
        vel[~(vel > 0)] = np.inf
        eff[~(eff > 0)] = np.inf
        self.velocity_limit: FloatArray = vel
        self.effort_limit: FloatArray = eff

    def _make_parameterization(
        self, kind: str, payload_body: str | None, base_seed: int
    ) -> Parameterization:
        bodies = list(self.joint_names)
        if kind == "full":
            return _params.full(self.pi, bodies)
        if kind == "masses":
            return _params.masses(self.pi, bodies)
        if kind == "payload":
            return _params.payload(self.pi, bodies, payload_body)
        if kind == "base":
            return _params.base(self.pi, bodies, self._random_id_regressor, seed=base_seed)
        from ofsmc.errors import ConfigError

        raise ConfigError(
            f"params={kind!r} is not a parameterization; expected one of "
            f"{', '.join(_params.PARAMETERIZATIONS)}"
        )

    def _random_id_regressor(self, rng: np.random.Generator) -> FloatArray:
        q = self.random_configuration(rng)
        v = rng.standard_normal(self.nv)
        a = rng.standard_normal(self.nv)
        return pin.computeJointTorqueRegressor(self.model, self.data, self._to_pin(q), v, a).copy()

    # ----------------------------------------------------------------------------------------
    # configuration

    def _to_pin(self, q: FloatArray) -> FloatArray:
        if self._config_is_angles:
            return q
        return pin.integrate(self.model, self._neutral, q)

    def configuration(self, q: ArrayLike) -> FloatArray:
        """Pinocchio's configuration vector (size ``nq``) for joint angles ``q`` (size ``nv``)."""
        return np.array(self._to_pin(as_vector("q", q, self.nv)))

    def angles(self, q_pin: ArrayLike) -> FloatArray:
        """Joint angles (size ``nv``) from a Pinocchio configuration (size ``nq``)."""
        q_pin = as_vector("q_pin", q_pin, self.nq)
        if self._config_is_angles:
            return q_pin.copy()
        return pin.difference(self.model, self._neutral, q_pin)

    def random_configuration(self, rng: np.random.Generator) -> FloatArray:
        """A configuration drawn uniformly within the joint limits (±π where unlimited)."""
        lo = np.where(np.isfinite(self.position_lower), self.position_lower, -np.pi)
        hi = np.where(np.isfinite(self.position_upper), self.position_upper, np.pi)
        return rng.uniform(lo, hi)

    def posture(self) -> FloatArray:
        """A reference posture: the middle of the joint range, 0 where unlimited."""
        lo, hi = self.position_lower, self.position_upper
        finite = np.isfinite(lo) & np.isfinite(hi)
        return np.where(finite, 0.5 * (np.where(finite, lo, 0.0) + np.where(finite, hi, 0.0)), 0.0)

    # ----------------------------------------------------------------------------------------
    # dynamics (public, checked)

    def mass_matrix(self, q: ArrayLike) -> FloatArray:
        """Joint-space inertia M(q), shape ``(nv, nv)``, symmetric [kg·m² or kg]."""
        return self._mass_matrix(as_vector("q", q, self.nv))

    def coriolis_matrix(self, q: ArrayLike, v: ArrayLike) -> FloatArray:
        """Christoffel Coriolis matrix C(q, v), shape ``(nv, nv)``; ``Ṁ − 2C`` is skew."""
        return self._coriolis(as_vector("q", q, self.nv), as_vector("v", v, self.nv))

    def gravity(self, q: ArrayLike) -> FloatArray:
        """Generalized gravity g(q), shape ``(nv,)`` [N·m or N]."""
        q = as_vector("q", q, self.nv)
        return pin.computeGeneralizedGravity(self.model, self.data, self._to_pin(q)).copy()

    def regressor(self, q: ArrayLike, v: ArrayLike, v_r: ArrayLike, a_r: ArrayLike) -> FloatArray:
        r"""Slotine–Li regressor of the parameterization, shape ``(nv, p)``.

        .. math:: Y(q, v, v_r, a_r)\,\theta + \text{known} = M(q) a_r + C(q, v) v_r + g(q)
        """
        q, v, v_r, a_r = self._check4(q, v, v_r, a_r)
        return self.parameterization.regressor(self._full_regressor(q, v, v_r, a_r), v, a_r)

    def full_regressor(
        self, q: ArrayLike, v: ArrayLike, v_r: ArrayLike, a_r: ArrayLike
    ) -> FloatArray:
        """Slotine–Li regressor on all 10 N inertial parameters π, shape ``(nv, 10 N)``."""
        return self._full_regressor(*self._check4(q, v, v_r, a_r))

    def known_torque(
        self, q: ArrayLike, v: ArrayLike, v_r: ArrayLike, a_r: ArrayLike
    ) -> FloatArray:
        """The part of ``M a_r + C(q, v) v_r + g`` not carried by θ: ``Y_full π0``, ``(nv,)``."""
        q, v, v_r, a_r = self._check4(q, v, v_r, a_r)
        known = self._regressor_and_known(q, v, v_r, a_r)[1]
        return np.zeros(self.nv) if known is None else known

    def compiled_tree(self):
        """The kinematic tree as arrays for the compiled dynamics, checked against Pinocchio
        at seeded random states on first use (cached).

        Raises:
            ofsmc.errors.TreeUnsupported: a joint type it does not know, or a mismatch.
        """
        cached = self.__dict__.get("_tree")
        if cached is None:
            from ofsmc.dynamics import compile_tree

            try:
                cached = compile_tree(self)
                cached.check(self)
            except Exception as err:  # remembered: the check is not repeated
                self.__dict__["_tree"] = err
                raise
            self.__dict__["_tree"] = cached
        if isinstance(cached, Exception):
            raise cached
        return cached

    def known_armature(self) -> FloatArray | None:
        """Armature [kg·m²] per joint that no θ entry carries (``None`` when none): it is part
        of the known torque ``I_a a_r``."""
        return None if self._armature_known is None else self._armature_known.copy()

    def regressor_and_known(
        self, q: ArrayLike, v: ArrayLike, v_r: ArrayLike, a_r: ArrayLike
    ) -> tuple[FloatArray, FloatArray]:
        """``(regressor, known_torque)`` of one state from one regressor evaluation:
        ``Y θ + known = M a_r + C(q, v) v_r + g``."""
        q, v, v_r, a_r = self._check4(q, v, v_r, a_r)
        Y, known = self._regressor_and_known(q, v, v_r, a_r)
        return Y, (np.zeros(self.nv) if known is None else known)

    def slotine_li_torque(
        self, q: ArrayLike, v: ArrayLike, v_r: ArrayLike, a_r: ArrayLike
    ) -> FloatArray:
        """``M(q) a_r + C(q, v) v_r + g(q)`` with the robot's own parameters, ``(nv,)``."""
        return self._slotine_li_torque(*self._check4(q, v, v_r, a_r))

    def forward_dynamics(self, q: ArrayLike, v: ArrayLike, tau: ArrayLike) -> FloatArray:
        """Joint accelerations ``M⁻¹(τ − C v − g)`` by ``pin.aba``, shape ``(nv,)``."""
        q = as_vector("q", q, self.nv)
        return self._forward_dynamics(q, as_vector("v", v, self.nv), as_vector("tau", tau, self.nv))

    def inverse_dynamics(self, q: ArrayLike, v: ArrayLike, a: ArrayLike) -> FloatArray:
        """Torques ``M a + C v + g`` by ``pin.rnea``, shape ``(nv,)``."""
        q = as_vector("q", q, self.nv)
        v, a = as_vector("v", v, self.nv), as_vector("a", a, self.nv)
        return pin.rnea(self.model, self.data, self._to_pin(q), v, a).copy()

    # ----------------------------------------------------------------------------------------
    # dynamics (internal, unchecked)

    def _vec(self, name: str, x: ArrayLike) -> FloatArray:
        # Fast path for the common case (a finite float64 vector of the right size); anything
        # else goes through the full check, which names the argument.
        if (
            type(x) is np.ndarray and x.dtype == np.float64 and x.shape == (self.nv,)
            and math.isfinite(x.dot(x))
        ):
            return x
        return as_vector(name, x, self.nv)

    def _check4(self, q: ArrayLike, v: ArrayLike, v_r: ArrayLike, a_r: ArrayLike) -> tuple:
        shape = (self.nv,)
        f64 = _F64
        try:  # one combined fast check; the slow path names the offending argument
            if (
                q.shape == v.shape == v_r.shape == a_r.shape == shape  # type: ignore[union-attr]
                and q.dtype == f64 and v.dtype == f64  # type: ignore[union-attr]
                and v_r.dtype == f64 and a_r.dtype == f64  # type: ignore[union-attr]
                and all_finite4(q, v, v_r, a_r)
            ):
                return q, v, v_r, a_r
        except (AttributeError, TypeError, ValueError):
            pass
        vec = self._vec
        return vec("q", q), vec("v", v), vec("v_r", v_r), vec("a_r", a_r)

    def _mass_matrix(self, q: FloatArray) -> FloatArray:
        m = pin.crba(self.model, self.data, self._to_pin(q))  # upper triangle only
        m[self._lower] = m.T[self._lower]
        return m

    def _coriolis(self, q: FloatArray, v: FloatArray) -> FloatArray:
        return pin.computeCoriolisMatrix(self.model, self.data, self._to_pin(q), v).copy()

    def _full_regressor(
        self, q: FloatArray, v: FloatArray, v_r: FloatArray, a_r: FloatArray
    ) -> FloatArray:
        # Polarization of the Christoffel form B(a, b) = C(q, a) b, symmetric in (a, b):
        # B(w1, w1) − B(w2, w2) = B(v, v_r) for w1 = (v + v_r)/2, w2 = (v − v_r)/2, so
        #   Y = Y_id(q, w1, a_r) − Y_id⁰(q, w2, 0),
        # with Y_id⁰ the gravity-free model's (so that g is counted once). Two calls, one subtract.
        w1, w2 = self._w1, self._w2
        polarization(v, v_r, w1, w2)
        qp = q if self._config_is_angles else self._to_pin(q)
        y = pin.computeJointTorqueRegressor(self.model, self.data, qp, w1, a_r)
        y -= pin.computeJointTorqueRegressor(self._model_nog, self._data_nog, qp, w2, self._zeros)
        return y.reshape(self.nv, -1)  # a 1-joint arm's (1, 10) comes back from Boost as (10,)

    def _regressor_and_known(
        self, q: FloatArray, v: FloatArray, v_r: FloatArray, a_r: FloatArray
    ) -> tuple[FloatArray, FloatArray | None]:
        y_full = self._full_regressor(q, v, v_r, a_r)
        return self.parameterization.regressor(y_full, v, a_r), self._known(y_full, a_r)

    def _known(self, y_full: FloatArray, a_r: FloatArray) -> FloatArray | None:
        """The torque no θ entry carries (``None`` when it is zero)."""
        par = self.parameterization
        known = y_full @ par.pi0 if par.has_known_part else None
        if self._armature_known is not None:
            known = self._armature_known * a_r + (0.0 if known is None else known)
        return known

    def _slotine_li_torque(
        self, q: FloatArray, v: FloatArray, v_r: FloatArray, a_r: FloatArray
    ) -> FloatArray:
        qp = self._to_pin(q)
        w1 = 0.5 * (v + v_r)
        w2 = w1 - v_r
        tau = pin.rnea(self.model, self.data, qp, w1, a_r).copy()
        tau -= pin.rnea(self._model_nog, self._data_nog, qp, w2, self._zeros)
        return tau

    def _forward_dynamics(self, q: FloatArray, v: FloatArray, tau: FloatArray) -> FloatArray:
        return pin.aba(self.model, self.data, self._to_pin(q), v, tau).copy()

    # ----------------------------------------------------------------------------------------
    # other parameters

    def kinematic_signature(self) -> list[float]:
        """The robot's kinematics as numbers: every joint's placement (translation and
        rotation) in the world at two fixed configurations (0 and 0.5 on every joint). Two
        robots with the same signature move alike, whatever their inertias: result and
        parameters files carry it, so a log or parameters of ``ur3`` are not taken for
        ``ur5``'s although their joints share names (``same_kinematics``)."""
        data = pin.Data(self.model)
        out: list[float] = []
        for x in (0.0, 0.5):
            pin.forwardKinematics(self.model, data, self.configuration(np.full(self.nv, x)))
            for i in range(1, self.model.njoints):
                m = data.oMi[i]
                out += [*m.translation.tolist(), *m.rotation.ravel().tolist()]
        return out

    def with_theta(self, theta: ArrayLike, *, check: bool = True) -> Robot:
        """The same robot with its inertias set from ``π = π0 + P θ``.

        Used for the plant's truth versus a controller's or an observer's estimate. The
        parameterization (P, π0) is shared, so θ means the same on both robots.

        Raises:
            RobotModelError: when ``check`` and a body becomes non-physical.
        """
        theta = as_vector("theta", theta, self.parameterization.size)
        model = self.model.copy()
        set_inertial_parameters(model, self.parameterization.pi(theta))
        for term, values in self.parameterization.joint_values(theta).items():
            setattr(model, _MODEL_FIELD[term], np.asarray(values, dtype=float))
        if check:
            check_physical(model, what=f"{self.name} with theta={np.array2string(theta, 4)}")
        other = Robot(
            model, self.source, params=self.parameterization, lock=self.locked,
            visual_factory=self._visual_factory,
        )
        other.theta = theta.copy()
        return other

    def with_payload(self, mass: float) -> Robot:
        """The same robot with ``mass`` [kg] added at the last body's centre of mass (a payload
        the controller's model does not know; θ keeps its meaning)."""
        from ofsmc._validation import require_positive

        require_positive("payload mass", mass)
        model = self.model.copy()
        j = model.njoints - 1
        inertia = model.inertias[j]
        model.inertias[j] = inertia + pin.Inertia(float(mass), inertia.lever, np.zeros((3, 3)))
        return Robot(model, self.source, params=self.parameterization, lock=self.locked,
                     visual_factory=self._visual_factory)

    @property
    def config_is_angles(self) -> bool:
        """Whether Pinocchio's configuration is the joint angles themselves (nq = nv; not with
        continuous joints, whose configuration is (cos, sin))."""
        return self._config_is_angles

    def with_parameterization(
        self, params: str, *, payload_body: str | None = None, base_seed: int = 0,
        joint_terms: tuple[str, ...] = (),
    ) -> Robot:
        """The same robot estimated through another parameterization."""
        return Robot(
            self.model.copy(), self.source, params=params, payload_body=payload_body,
            lock=self.locked, base_seed=base_seed, visual_factory=self._visual_factory,
            joint_terms=joint_terms,
        )

    @property
    def visual_model(self) -> Any:
        """Pinocchio ``GeometryModel`` of the visual meshes (built on first use)."""
        if self._visual is None:
            if self._visual_factory is None:
                raise RobotModelError(f"{self.name}: no visual model is available")
            self._visual = self._visual_factory()
        return self._visual

    @property
    def collision_model(self) -> Any:
        """Pinocchio ``GeometryModel`` of the collision shapes (often lighter meshes)."""
        if self._collision is None:
            if self._visual_factory is None:
                raise RobotModelError(f"{self.name}: no collision model is available")
            self._collision = self._visual_factory(pin.GeometryType.COLLISION)
        return self._collision

    def end_effector_frame(self) -> str:
        """Name of the frame at the end of the chain (the last body's last frame)."""
        last_joint = self.model.njoints - 1
        best = None
        for i, frame in enumerate(self.model.frames):
            if frame.parentJoint == last_joint:
                best = i
        if best is None:
            return self.model.frames[-1].name
        return self.model.frames[best].name

    def __repr__(self) -> str:
        return (
            f"Robot({self.name!r}, nv={self.nv}, params={self.parameterization.kind!r}, "
            f"p={self.parameterization.size})"
        )
