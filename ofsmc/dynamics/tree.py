r"""The kinematic tree of a loaded Pinocchio model as plain arrays, and the compiled (numba)
rigid-body algorithms that run on them.

Pinocchio stays the model and the reference: :func:`~ofsmc.dynamics.compile_tree` reads the joint
placements,
joint types and axes, and the 10 inertial parameters per body out of a ``pin.Model``, and
:meth:`~ofsmc.dynamics.CompiledTree.check` compares every algorithm here with Pinocchio at seeded
random states.
The arrays are what the fused closed loop (:mod:`ofsmc.sim.fused`) runs on: no Python call, and
no Pinocchio call, per step.

Conventions (spatial algebra in each joint's frame, Featherstone's order): a motion is
:math:`(\omega, v)` with v the velocity of the point at the frame's origin, a force
:math:`(n, f)`. Joint i's frame is its parent's, moved by the placement :math:`(R_p, p)` and the
joint's own motion (a rotation about its axis, or a translation along it). A body's parameters
are Pinocchio's :math:`\pi = [m, mc_x, mc_y, mc_z, I_{xx}, I_{xy}, I_{yy}, I_{xz}, I_{yz},
I_{zz}]` with the rotational inertia about the frame's origin; the body force is linear in π:

.. math:: f_i = I(\pi_i) A_i + V_i \times^* I(\pi_i) V_i,

so RNEA runs directly on π (the controller's estimate π̂ = π0 + P θ̂ as well as the truth), and

- the Slotine–Li torque :math:`M a_r + C(q, v) v_r + g = 2\,\mathrm{RNEA}(q, (v+v_r)/\sqrt8,
  a_r) - \mathrm{RNEA}(q, (v-v_r)/2, a_r)` (polarization of the symmetric Christoffel form,
  SPEC §1): Y θ̂ without forming Y;
- :math:`Y_{\text{full}}^T S` by the same two passes: :math:`S^T \tau = \sum_i \xi_i^T f_i`
  with :math:`\xi_i` body i's velocity for joint rates S, and :math:`\xi^T f(\pi)` is linear in
  π, so its gradient per body is :math:`G(\xi_i, A_i) + G(\xi_i \times V_i, V_i)` with
  :math:`G(x, y) = \partial_\pi \langle x, I(\pi) y\rangle`: the adaptation's
  :math:`Y^T S = P^T Y_{\text{full}}^T S` without forming Y either (Niemeyer & Slotine's
  recursive form of the regressor product);
- M(q) by unit-acceleration passes (n ≤ 7 joints), forward dynamics by the articulated-body
  algorithm (what the loop runs, ~2.5 µs on Panda) and, independently, by a Cholesky solve of
  :math:`M a = \tau - b(q, v)` (the two are checked against each other and Pinocchio).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from ofsmc._validation import FloatArray
from ofsmc.dense import cholesky_into
from ofsmc.errors import TreeUnsupported

__all__ = ["CompiledTree", "TreeUnsupported", "compile_tree"]

log = logging.getLogger(__name__)

#: joint kinds of the compiled tree
REVOLUTE, PRISMATIC = 0, 1
_AXES = {"X": (1.0, 0.0, 0.0), "Y": (0.0, 1.0, 0.0), "Z": (0.0, 0.0, 1.0)}


@dataclass(frozen=True)
class CompiledTree:
    """A fixed-base tree of 1-DoF joints as arrays (shapes with n = nv joints).

    Attributes:
        parent: ``(n,)`` parent joint index (−1 for the base).
        kind: ``(n,)`` REVOLUTE (0) or PRISMATIC (1).
        axis: ``(n, 3)`` unit joint axis in the joint frame.
        rot, pos: ``(n, 3, 3)``, ``(n, 3)`` placement of each joint in its parent's frame.
        pi: ``(10 n,)`` the model's inertial parameters (Pinocchio's order, about each origin).
        gravity: ``(3,)`` [m/s²] in the base frame.
        armature: ``(n,)`` rotor inertia added to M's diagonal (as crba and aba do).
    """

    parent: np.ndarray
    kind: np.ndarray
    axis: np.ndarray
    rot: np.ndarray
    pos: np.ndarray
    pi: np.ndarray
    gravity: np.ndarray
    armature: np.ndarray

    @property
    def n(self) -> int:
        return int(self.parent.size)

    # ------------------------------------------------------------------ Python entry points

    def _pi(self, pi) -> np.ndarray:
        return self.pi if pi is None else np.ascontiguousarray(pi, dtype=float)

    def _at(self, q) -> tuple:
        """The tree's arrays with the joint transforms at ``q``: the ``*_kin`` functions' head."""
        R, P = np.empty((self.n, 3, 3)), np.empty((self.n, 3))
        joint_transforms(self.parent, self.kind, self.axis, self.rot, self.pos, _vec(q), R, P)
        return self.parent, self.kind, self.axis, R, P

    def rnea(self, q, v, a, pi=None, gravity: bool = True) -> FloatArray:
        """``M a + C(q, v) v + g`` with parameters ``pi`` (default the model's)."""
        out = np.empty(self.n)
        g = self.gravity if gravity else np.zeros(3)
        rnea_kin(*self._at(q), self._pi(pi), g, _vec(v), _vec(a), out)
        return out + self.armature * np.asarray(a, dtype=float)

    def mass_matrix(self, q, pi=None) -> FloatArray:
        M = np.empty((self.n, self.n))
        mass_matrix_kin(*self._at(q), self._pi(pi), self.armature, M)
        return M

    def forward_dynamics(self, q, v, tau, pi=None) -> FloatArray:
        """Joint accelerations by the articulated-body algorithm (what the fused loop runs)."""
        out = np.empty(self.n)
        aba_kin(*self._at(q), self._pi(pi), self.gravity, self.armature, _vec(v), _vec(tau),
                out)
        return out

    def forward_dynamics_cholesky(self, q, v, tau, pi=None) -> FloatArray:
        """Joint accelerations by a Cholesky solve of M a = τ − b (a second, independent way)."""
        out = np.empty(self.n)
        forward_dynamics_kin(*self._at(q), self._pi(pi), self.gravity, self.armature, _vec(v),
                             _vec(tau), out)
        return out

    def slotine_li(self, q, v, vr, ar, pi=None) -> FloatArray:
        """``M a_r + C(q, v) v_r + g`` (armature excluded: it is a joint term)."""
        out = np.empty(self.n)
        slotine_li_kin(*self._at(q), self._pi(pi), self.gravity, _vec(v), _vec(vr), _vec(ar),
                       out)
        return out

    def regressor_transpose(self, q, v, vr, ar, s) -> FloatArray:
        """``Y_full(q, v, v_r, a_r)ᵀ s``, shape ``(10 n,)``."""
        out = np.empty(10 * self.n)
        regressor_transpose_kin(*self._at(q), self.gravity, _vec(v), _vec(vr), _vec(ar),
                                _vec(s), out)
        return out

    # ------------------------------------------------------------------ the check at load

    def check(self, robot, *, states: int = 8, seed: int = 0, rtol: float = 1e-10) -> None:
        """Compare M, the bias, forward dynamics, the Slotine–Li torque and ``Y_fullᵀ s`` with
        Pinocchio at ``states`` seeded random states.

        Raises:
            TreeUnsupported: naming the quantity and the relative error.
        """
        import pinocchio as pin

        rng = np.random.default_rng(seed)
        model, data = robot.model, robot.model.createData()
        for _ in range(states):
            q = robot.random_configuration(rng)
            v, vr, ar, s = rng.standard_normal((4, self.n))
            qp = robot.configuration(q)
            M_pin = pin.crba(model, data, qp)
            M_pin = np.triu(M_pin) + np.triu(M_pin, 1).T
            b_pin = pin.rnea(model, data, qp, v, np.zeros(self.n))
            tau = rng.standard_normal(self.n) * (1.0 + np.abs(b_pin))
            Y = robot.full_regressor(q, v, vr, ar)
            pairs = (
                ("M", self.mass_matrix(q), M_pin),
                ("bias", self.rnea(q, v, np.zeros(self.n)), b_pin),
                ("forward dynamics", self.forward_dynamics(q, v, tau),
                 pin.aba(model, data, qp, v, tau)),
                ("Y θ", self.slotine_li(q, v, vr, ar), Y @ self.pi),
                ("Yᵀ s", self.regressor_transpose(q, v, vr, ar, s), Y.T @ s),
            )
            for what, mine, ref in pairs:
                err = float(np.max(np.abs(mine - ref)))
                scale = max(1.0, float(np.max(np.abs(ref))))
                if not err <= rtol * scale:
                    raise TreeUnsupported(
                        f"compiled {what} differs from Pinocchio's by {err:.3g} (relative "
                        f"{err / scale:.3g} > {rtol:g})")


def _vec(x) -> np.ndarray:
    return np.ascontiguousarray(x, dtype=float)


def compile_tree(robot) -> CompiledTree:
    """The arrays of ``robot``'s Pinocchio model.

    Raises:
        TreeUnsupported: a joint type other than revolute/continuous/prismatic (any axis), or
            more than one degree of freedom per joint.
    """
    model = robot.model
    n = model.njoints - 1
    parent = np.empty(n, dtype=np.int64)
    kind = np.empty(n, dtype=np.int64)
    axis = np.zeros((n, 3))
    rot = np.empty((n, 3, 3))
    pos = np.empty((n, 3))
    for j in range(1, model.njoints):
        joint = model.joints[j]
        name = joint.shortname()
        if joint.nv != 1 or joint.idx_v != j - 1:
            raise TreeUnsupported(f"joint {model.names[j]!r} ({name}) is not a 1-DoF joint in "
                                  "order")
        body = name.removeprefix("JointModel")
        if body in ("RX", "RY", "RZ", "RUBX", "RUBY", "RUBZ"):
            kind[j - 1], axis[j - 1] = REVOLUTE, _AXES[body[-1]]
        elif body in ("PX", "PY", "PZ"):
            kind[j - 1], axis[j - 1] = PRISMATIC, _AXES[body[-1]]
        elif body in ("RevoluteUnaligned", "RevoluteUnboundedUnaligned"):
            kind[j - 1], axis[j - 1] = REVOLUTE, _motion_subspace(joint)[3:]
        elif body == "PrismaticUnaligned":
            kind[j - 1], axis[j - 1] = PRISMATIC, _motion_subspace(joint)[:3]
        else:
            raise TreeUnsupported(f"joint {model.names[j]!r} is a {name}, which the compiled "
                                  "tree does not know")
        axis[j - 1] /= np.linalg.norm(axis[j - 1])
        parent[j - 1] = int(model.parents[j]) - 1
        placement = model.jointPlacements[j]
        rot[j - 1] = placement.rotation
        pos[j - 1] = placement.translation
    pi = np.concatenate([model.inertias[j].toDynamicParameters() for j in range(1, n + 1)])
    return CompiledTree(parent, kind, axis, rot, pos, pi,
                        np.asarray(model.gravity.linear, dtype=float).copy(),
                        np.asarray(model.armature, dtype=float).copy())


def _motion_subspace(joint) -> np.ndarray:
    """The joint's motion subspace S (6,) in its frame, Pinocchio's order (linear, angular)
    (not every joint model exposes its axis; every one computes S)."""
    data = joint.createData()
    q = np.zeros(joint.nq)
    if joint.nq == 2:  # unbounded: (cos, sin)
        q[0] = 1.0
    joint.calc(data, q)
    return np.asarray(data.S, dtype=float).reshape(6)


# ---------------------------------------------------------------------- compiled algorithms

@njit(cache=True, inline="always")
def _cross(a0, a1, a2, b0, b1, b2):
    return a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0


@njit(cache=True)
def joint_transforms(parent, kind, axis, rot, pos, q, R, P):
    """``R[i]``, ``P[i]``: orientation and origin of joint frame i in its parent's frame."""
    n = parent.size
    for i in range(n):
        ax, ay, az = axis[i, 0], axis[i, 1], axis[i, 2]
        if kind[i] == 0:  # rotation by q about the axis (Rodrigues)
            c, s = math.cos(q[i]), math.sin(q[i])
            t = 1.0 - c
            j00, j01, j02 = c + ax * ax * t, ax * ay * t - az * s, ax * az * t + ay * s
            j10, j11, j12 = ay * ax * t + az * s, c + ay * ay * t, ay * az * t - ax * s
            j20, j21, j22 = az * ax * t - ay * s, az * ay * t + ax * s, c + az * az * t
            for r in range(3):
                r0, r1, r2 = rot[i, r, 0], rot[i, r, 1], rot[i, r, 2]
                R[i, r, 0] = r0 * j00 + r1 * j10 + r2 * j20
                R[i, r, 1] = r0 * j01 + r1 * j11 + r2 * j21
                R[i, r, 2] = r0 * j02 + r1 * j12 + r2 * j22
                P[i, r] = pos[i, r]
        else:  # translation by q along the axis
            for r in range(3):
                for k in range(3):
                    R[i, r, k] = rot[i, r, k]
                P[i, r] = pos[i, r] + q[i] * (rot[i, r, 0] * ax + rot[i, r, 1] * ay
                                              + rot[i, r, 2] * az)


@njit(cache=False)  # internal: compiled with its caller (see _numba_cache)
def _forward(parent, kind, axis, R, P, w, a, g, V, A):
    """Body velocities ``V[i] = (ω, v)`` and accelerations for joint rates w, accelerations a,
    base acceleration (0, −g) (so that gravity enters as an acceleration)."""
    n = parent.size
    for i in range(n):
        p = parent[i]
        if p < 0:
            w0 = w1 = w2 = 0.0
            v0 = v1 = v2 = 0.0
            aw0 = aw1 = aw2 = 0.0
            al0, al1, al2 = -g[0], -g[1], -g[2]
        else:
            w0, w1, w2 = V[p, 0], V[p, 1], V[p, 2]
            v0, v1, v2 = V[p, 3], V[p, 4], V[p, 5]
            aw0, aw1, aw2 = A[p, 0], A[p, 1], A[p, 2]
            al0, al1, al2 = A[p, 3], A[p, 4], A[p, 5]
        # to the child frame: ω' = Rᵀω, v' = Rᵀ(v + ω × p)
        c0, c1, c2 = _cross(w0, w1, w2, P[i, 0], P[i, 1], P[i, 2])
        d0, d1, d2 = _cross(aw0, aw1, aw2, P[i, 0], P[i, 1], P[i, 2])
        tv0, tv1, tv2 = v0 + c0, v1 + c1, v2 + c2
        ta0, ta1, ta2 = al0 + d0, al1 + d1, al2 + d2
        for k in range(3):
            V[i, k] = R[i, 0, k] * w0 + R[i, 1, k] * w1 + R[i, 2, k] * w2
            V[i, 3 + k] = R[i, 0, k] * tv0 + R[i, 1, k] * tv1 + R[i, 2, k] * tv2
            A[i, k] = R[i, 0, k] * aw0 + R[i, 1, k] * aw1 + R[i, 2, k] * aw2
            A[i, 3 + k] = R[i, 0, k] * ta0 + R[i, 1, k] * ta1 + R[i, 2, k] * ta2
        # joint motion S·w and the velocity-product term V × (S w)
        sx, sy, sz = axis[i, 0], axis[i, 1], axis[i, 2]
        if kind[i] == 0:
            s0, s1, s2, s3, s4, s5 = sx, sy, sz, 0.0, 0.0, 0.0
        else:
            s0, s1, s2, s3, s4, s5 = 0.0, 0.0, 0.0, sx, sy, sz
        # A += V_parent_in_child × (S w) + S a, with V the body velocity before adding S w
        m0, m1, m2 = s0 * w[i], s1 * w[i], s2 * w[i]
        l0, l1, l2 = s3 * w[i], s4 * w[i], s5 * w[i]
        x0, x1, x2 = _cross(V[i, 0], V[i, 1], V[i, 2], m0, m1, m2)
        y0, y1, y2 = _cross(V[i, 0], V[i, 1], V[i, 2], l0, l1, l2)
        z0, z1, z2 = _cross(V[i, 3], V[i, 4], V[i, 5], m0, m1, m2)
        A[i, 0] += x0 + s0 * a[i]
        A[i, 1] += x1 + s1 * a[i]
        A[i, 2] += x2 + s2 * a[i]
        A[i, 3] += y0 + z0 + s3 * a[i]
        A[i, 4] += y1 + z1 + s4 * a[i]
        A[i, 5] += y2 + z2 + s5 * a[i]
        V[i, 0] += m0
        V[i, 1] += m1
        V[i, 2] += m2
        V[i, 3] += l0
        V[i, 4] += l1
        V[i, 5] += l2


@njit(cache=True, inline="always")
def _inertia_times(pi, b, x0, x1, x2, y0, y1, y2):
    """``I(π_b) (x, y)`` for motion (x = ω, y = v): (Ī x + h × y, m y − h × x)."""
    o = 10 * b
    m, hx, hy, hz = pi[o], pi[o + 1], pi[o + 2], pi[o + 3]
    ixx, ixy, iyy, ixz, iyz, izz = pi[o + 4], pi[o + 5], pi[o + 6], pi[o + 7], pi[o + 8], \
        pi[o + 9]
    c0, c1, c2 = _cross(hx, hy, hz, y0, y1, y2)
    d0, d1, d2 = _cross(hx, hy, hz, x0, x1, x2)
    n0 = ixx * x0 + ixy * x1 + ixz * x2 + c0
    n1 = ixy * x0 + iyy * x1 + iyz * x2 + c1
    n2 = ixz * x0 + iyz * x1 + izz * x2 + c2
    return n0, n1, n2, m * y0 - d0, m * y1 - d1, m * y2 - d2


@njit(cache=False)  # internal: compiled with its caller (see _numba_cache)
def _backward(parent, kind, axis, R, P, pi, V, A, F, out):
    """Body forces and joint torques of the forward pass's V, A."""
    n = parent.size
    for i in range(n):
        n0, n1, n2, f0, f1, f2 = _inertia_times(pi, i, A[i, 0], A[i, 1], A[i, 2], A[i, 3],
                                                A[i, 4], A[i, 5])
        h0, h1, h2, k0, k1, k2 = _inertia_times(pi, i, V[i, 0], V[i, 1], V[i, 2], V[i, 3],
                                                V[i, 4], V[i, 5])
        # V ×* (h, k) = (ω × h + v × k, ω × k)
        a0, a1, a2 = _cross(V[i, 0], V[i, 1], V[i, 2], h0, h1, h2)
        b0, b1, b2 = _cross(V[i, 3], V[i, 4], V[i, 5], k0, k1, k2)
        e0, e1, e2 = _cross(V[i, 0], V[i, 1], V[i, 2], k0, k1, k2)
        F[i, 0] = n0 + a0 + b0
        F[i, 1] = n1 + a1 + b1
        F[i, 2] = n2 + a2 + b2
        F[i, 3] = f0 + e0
        F[i, 4] = f1 + e1
        F[i, 5] = f2 + e2
    for i in range(n - 1, -1, -1):
        if kind[i] == 0:
            out[i] = axis[i, 0] * F[i, 0] + axis[i, 1] * F[i, 1] + axis[i, 2] * F[i, 2]
        else:
            out[i] = axis[i, 0] * F[i, 3] + axis[i, 1] * F[i, 4] + axis[i, 2] * F[i, 5]
        p = parent[i]
        if p >= 0:  # to the parent frame: f' = R f, n' = R n + p × (R f)
            rf0 = R[i, 0, 0] * F[i, 3] + R[i, 0, 1] * F[i, 4] + R[i, 0, 2] * F[i, 5]
            rf1 = R[i, 1, 0] * F[i, 3] + R[i, 1, 1] * F[i, 4] + R[i, 1, 2] * F[i, 5]
            rf2 = R[i, 2, 0] * F[i, 3] + R[i, 2, 1] * F[i, 4] + R[i, 2, 2] * F[i, 5]
            rn0 = R[i, 0, 0] * F[i, 0] + R[i, 0, 1] * F[i, 1] + R[i, 0, 2] * F[i, 2]
            rn1 = R[i, 1, 0] * F[i, 0] + R[i, 1, 1] * F[i, 1] + R[i, 1, 2] * F[i, 2]
            rn2 = R[i, 2, 0] * F[i, 0] + R[i, 2, 1] * F[i, 1] + R[i, 2, 2] * F[i, 2]
            c0, c1, c2 = _cross(P[i, 0], P[i, 1], P[i, 2], rf0, rf1, rf2)
            F[p, 0] += rn0 + c0
            F[p, 1] += rn1 + c1
            F[p, 2] += rn2 + c2
            F[p, 3] += rf0
            F[p, 4] += rf1
            F[p, 5] += rf2



@njit(cache=True)
def rnea_kin(parent, kind, axis, R, P, pi, g, w, a, out):
    """RNEA on precomputed joint transforms (armature not included)."""
    n = parent.size
    rnea_ws((parent, kind, axis, R, P), pi, g, w, a, out,
            (np.empty((n, 6)), np.empty((n, 6)), np.empty((n, 6))))


@njit(cache=False)  # internal: compiled with its caller (see _numba_cache)
def rnea_ws(kin, pi, g, w, a, out, ws):
    """:func:`rnea_kin` on ``kin = (parent, kind, axis, R, P)`` in the caller's workspace
    ``ws = (V, A, F)`` (no allocation: the loop's form)."""
    parent, kind, axis, R, P = kin
    V, A, F = ws
    _forward(parent, kind, axis, R, P, w, a, g, V, A)
    _backward(parent, kind, axis, R, P, pi, V, A, F, out)


@njit(cache=True)
def slotine_li_kin(parent, kind, axis, R, P, pi, g, v, vr, ar, out):
    r"""``M a_r + C(q, v) v_r + g`` on precomputed joint transforms: two RNEA passes,
    :math:`2\,\mathrm{RNEA}((v+v_r)/\sqrt8, a_r) - \mathrm{RNEA}((v-v_r)/2, a_r)`."""
    n = parent.size
    slotine_li_ws((parent, kind, axis, R, P), pi, g, v, vr, ar, out,
                  (np.empty((n, 6)), np.empty((n, 6)), np.empty((n, 6)), np.empty(n),
                   np.empty(n)))


@njit(cache=False)  # internal: compiled with its caller (see _numba_cache)
def slotine_li_ws(kin, pi, g, v, vr, ar, out, ws):
    """:func:`slotine_li_kin` on ``kin = (parent, kind, axis, R, P)`` in the caller's
    workspace ``ws = (V, A, F, w, t1)`` (no allocation: the loop's form)."""
    parent, kind, axis, R, P = kin
    V, A, F, w, t1 = ws
    n = parent.size
    k = 1.0 / math.sqrt(8.0)
    for i in range(n):
        w[i] = (v[i] + vr[i]) * k
    _forward(parent, kind, axis, R, P, w, ar, g, V, A)
    _backward(parent, kind, axis, R, P, pi, V, A, F, t1)
    for i in range(n):
        w[i] = 0.5 * (v[i] - vr[i])
    _forward(parent, kind, axis, R, P, w, ar, g, V, A)
    _backward(parent, kind, axis, R, P, pi, V, A, F, out)
    for i in range(n):
        out[i] = 2.0 * t1[i] - out[i]



@njit(cache=True, inline="always")
def _grad_add(out, b, c, x0, x1, x2, y0, y1, y2, ya0, ya1, ya2, yl0, yl1, yl2):
    """``out[10 b:] += c · ∂/∂π ⟨(x, y), I(π) (ya, yl)⟩`` for motions (x = ω, y = v)."""
    o = 10 * b
    out[o] += c * (y0 * yl0 + y1 * yl1 + y2 * yl2)
    # h: yl × x − ya × y
    p0, p1, p2 = _cross(yl0, yl1, yl2, x0, x1, x2)
    r0, r1, r2 = _cross(ya0, ya1, ya2, y0, y1, y2)
    out[o + 1] += c * (p0 - r0)
    out[o + 2] += c * (p1 - r1)
    out[o + 3] += c * (p2 - r2)
    out[o + 4] += c * x0 * ya0
    out[o + 5] += c * (x0 * ya1 + x1 * ya0)
    out[o + 6] += c * x1 * ya1
    out[o + 7] += c * (x0 * ya2 + x2 * ya0)
    out[o + 8] += c * (x1 * ya2 + x2 * ya1)
    out[o + 9] += c * x2 * ya2


@njit(cache=True)
def regressor_transpose_kin(parent, kind, axis, R, P, g, v, vr, ar, s, out):
    r""":math:`Y_{\text{full}}(q, v, v_r, a_r)^T s` on precomputed joint transforms (the
    gradient half of :func:`slotine_li_and_gradient_ws`; its torque, here with π = 0, is
    dropped)."""
    n = parent.size
    slotine_li_and_gradient_ws((parent, kind, axis, R, P), np.zeros(10 * n), g, v, vr, ar, s,
                               np.empty(n), out,
                               (np.empty((n, 6)), np.empty((n, 6)), np.empty((n, 6)),
                                np.empty((n, 6)), np.empty(n), np.empty(n), np.zeros(n),
                                np.zeros(3)))


@njit(cache=False)  # internal: compiled with its caller (see _numba_cache)
def _grad_pass(out, c, X, V, A):
    """``out += c · ∂/∂π ξᵀ f(π)`` for one pass's body motions (V, A) and rates' velocities X."""
    for i in range(X.shape[0]):
        x0, x1, x2, x3, x4, x5 = X[i, 0], X[i, 1], X[i, 2], X[i, 3], X[i, 4], X[i, 5]
        _grad_add(out, i, c, x0, x1, x2, x3, x4, x5, A[i, 0], A[i, 1], A[i, 2], A[i, 3],
                  A[i, 4], A[i, 5])
        # ζ = ξ × V (motion cross): (ξω × Vω, ξω × Vv + ξv × Vω)
        z0, z1, z2 = _cross(x0, x1, x2, V[i, 0], V[i, 1], V[i, 2])
        u0, u1, u2 = _cross(x0, x1, x2, V[i, 3], V[i, 4], V[i, 5])
        t0, t1_, t2 = _cross(x3, x4, x5, V[i, 0], V[i, 1], V[i, 2])
        _grad_add(out, i, c, z0, z1, z2, u0 + t0, u1 + t1_, u2 + t2, V[i, 0], V[i, 1],
                  V[i, 2], V[i, 3], V[i, 4], V[i, 5])


@njit(cache=False)  # internal: compiled with its caller (see _numba_cache)
def slotine_li_and_gradient_ws(kin, pi, g, v, vr, ar, s, tau, grad, ws):
    """The Slotine–Li torque (with parameters π) and ``Y_fullᵀ s`` from the same two polarized
    forward passes (the adaptive laws need both at every sample), on ``kin = (parent, kind,
    axis, R, P)`` in ``ws = (V, A, F, X, w, t1, zero, nog)`` (``zero``, ``nog``: zeros of n
    and 3)."""
    parent, kind, axis, R, P = kin
    V, A, F, X, w, t1, zero, nog = ws
    n = parent.size
    _forward(parent, kind, axis, R, P, s, zero, nog, X, A)  # ξ: body velocities of rates s
    for j in range(10 * n):
        grad[j] = 0.0
    k = 1.0 / math.sqrt(8.0)
    for rep in range(2):
        for i in range(n):
            w[i] = (v[i] + vr[i]) * k if rep == 0 else 0.5 * (v[i] - vr[i])
        _forward(parent, kind, axis, R, P, w, ar, g, V, A)
        _backward(parent, kind, axis, R, P, pi, V, A, F, t1 if rep == 0 else tau)
        _grad_pass(grad, 2.0 if rep == 0 else -1.0, X, V, A)
    for i in range(n):
        tau[i] = 2.0 * t1[i] - tau[i]


@njit(cache=True)
def mass_matrix_kin(parent, kind, axis, R, P, pi, armature, M):
    n = parent.size
    V, A, F = np.empty((n, 6)), np.empty((n, 6)), np.empty((n, 6))
    zero = np.zeros(n)
    e = np.zeros(n)
    col = np.empty(n)
    nog = np.zeros(3)
    for j in range(n):
        e[j] = 1.0
        _forward(parent, kind, axis, R, P, zero, e, nog, V, A)
        _backward(parent, kind, axis, R, P, pi, V, A, F, col)
        for i in range(n):
            M[i, j] = col[i]
        M[j, j] += armature[j]
        e[j] = 0.0
    for i in range(n):  # exact symmetry
        for j in range(i + 1, n):
            x = 0.5 * (M[i, j] + M[j, i])
            M[i, j] = x
            M[j, i] = x



@njit(cache=True)
def cholesky_solve(M, b, out):
    """``out = M⁻¹ b`` for symmetric positive definite M (in place on a copy)."""
    n = b.size
    L = np.empty((n, n))
    cholesky_into(M, L)
    y = np.empty(n)
    for i in range(n):
        acc = b[i]
        for k in range(i):
            acc -= L[i, k] * y[k]
        y[i] = acc / L[i, i]
    for i in range(n - 1, -1, -1):
        acc = y[i]
        for k in range(i + 1, n):
            acc -= L[k, i] * out[k]
        out[i] = acc / L[i, i]


@njit(cache=True)
def forward_dynamics_kin(parent, kind, axis, R, P, pi, g, armature, v, tau, out):
    n = parent.size
    M = np.empty((n, n))
    mass_matrix_kin(parent, kind, axis, R, P, pi, armature, M)
    V, A, F = np.empty((n, 6)), np.empty((n, 6)), np.empty((n, 6))
    bias = np.empty(n)
    _forward(parent, kind, axis, R, P, v, np.zeros(n), g, V, A)
    _backward(parent, kind, axis, R, P, pi, V, A, F, bias)
    rhs = np.empty(n)
    for i in range(n):
        rhs[i] = tau[i] - bias[i]
    cholesky_solve(M, rhs, out)



@njit(cache=False)  # internal: compiled with its caller (see _numba_cache)
def _spatial_inertia(pi, b, out):
    """6×6 inertia of body b in its frame, motion order (ω, v)."""
    o = 10 * b
    m, hx, hy, hz = pi[o], pi[o + 1], pi[o + 2], pi[o + 3]
    out[0, 0], out[0, 1], out[0, 2] = pi[o + 4], pi[o + 5], pi[o + 7]
    out[1, 0], out[1, 1], out[1, 2] = pi[o + 5], pi[o + 6], pi[o + 8]
    out[2, 0], out[2, 1], out[2, 2] = pi[o + 7], pi[o + 8], pi[o + 9]
    # [h]× in the (ω, v) block and its transpose below
    out[0, 3], out[0, 4], out[0, 5] = 0.0, -hz, hy
    out[1, 3], out[1, 4], out[1, 5] = hz, 0.0, -hx
    out[2, 3], out[2, 4], out[2, 5] = -hy, hx, 0.0
    out[3, 0], out[3, 1], out[3, 2] = 0.0, hz, -hy
    out[4, 0], out[4, 1], out[4, 2] = -hz, 0.0, hx
    out[5, 0], out[5, 1], out[5, 2] = hy, -hx, 0.0
    for r in range(3):
        for c in range(3):
            out[3 + r, 3 + c] = m if r == c else 0.0


@njit(cache=True)
def aba_kin(parent, kind, axis, R, P, pi, g, armature, v, tau, out):
    r"""Forward dynamics :math:`\ddot q = M^{-1}(\tau - C\dot q - g)` by the articulated-body
    algorithm (Featherstone), on precomputed joint transforms; armature on M's diagonal."""
    aba_ws((parent, kind, axis, R, P), pi, g, armature, v, tau, out, aba_workspace(parent.size))


@njit(cache=True)
def aba_workspace(n):
    """The workspace of :func:`aba_ws` for n joints: ``(V, C, Pa, U, IA, X, D, u, Ia, tmp,
    pa, Acc)``."""
    return (np.empty((n, 6)), np.empty((n, 6)), np.empty((n, 6)), np.empty((n, 6)),
            np.empty((n, 6, 6)), np.empty((n, 6, 6)), np.empty(n), np.empty(n),
            np.empty((6, 6)), np.empty((6, 6)), np.empty(6), np.empty((n, 6)))


@njit(cache=True, inline="always")
def _to_child(R, P, i, w0, w1, w2, v0, v1, v2):
    """A parent-frame motion (ω, v) in joint i's frame: (Rᵀω, Rᵀ(v + ω × p))."""
    c0, c1, c2 = _cross(w0, w1, w2, P[i, 0], P[i, 1], P[i, 2])
    t0, t1, t2 = v0 + c0, v1 + c1, v2 + c2
    return (R[i, 0, 0] * w0 + R[i, 1, 0] * w1 + R[i, 2, 0] * w2,
            R[i, 0, 1] * w0 + R[i, 1, 1] * w1 + R[i, 2, 1] * w2,
            R[i, 0, 2] * w0 + R[i, 1, 2] * w1 + R[i, 2, 2] * w2,
            R[i, 0, 0] * t0 + R[i, 1, 0] * t1 + R[i, 2, 0] * t2,
            R[i, 0, 1] * t0 + R[i, 1, 1] * t1 + R[i, 2, 1] * t2,
            R[i, 0, 2] * t0 + R[i, 1, 2] * t1 + R[i, 2, 2] * t2)


@njit(cache=False, inline="always")  # internal: compiled with its caller (see _numba_cache)
def aba_ws(kin, pi, g, armature, v, tau, out, ws):
    """:func:`aba_kin` on ``kin = (parent, kind, axis, R, P)`` in the caller's workspace
    ``ws`` (:func:`aba_workspace`; no allocation: the loop's form).

    The articulated inertias move to the parent by 3×3 blocks: with X the motion transform
    (R, p) and Ia = [[A, B], [Bᵀ, C]], XᵀIaX = [[A' + [p]×B'ᵀ − T[p]×, T], [Tᵀ, C']] where
    A' = R A Rᵀ (likewise B', C') and T = B' + [p]×C'. (``X`` and ``tmp`` are scratch.)"""
    parent, kind, axis, R, P = kin
    V, C, Pa, U, IA, X, D, u, Ia, tmp, pa, Acc = ws
    n = parent.size
    S6 = X[0]
    for i in range(n):
        p = parent[i]
        if p >= 0:
            w0, w1, w2, l0, l1, l2 = _to_child(R, P, i, V[p, 0], V[p, 1], V[p, 2], V[p, 3],
                                               V[p, 4], V[p, 5])
        else:
            w0 = w1 = w2 = l0 = l1 = l2 = 0.0
        sx, sy, sz = axis[i, 0] * v[i], axis[i, 1] * v[i], axis[i, 2] * v[i]
        if kind[i] == 0:
            x0, x1, x2 = _cross(w0, w1, w2, sx, sy, sz)
            z0, z1, z2 = _cross(l0, l1, l2, sx, sy, sz)
            C[i, 0], C[i, 1], C[i, 2], C[i, 3], C[i, 4], C[i, 5] = x0, x1, x2, z0, z1, z2
            w0, w1, w2 = w0 + sx, w1 + sy, w2 + sz
        else:
            y0, y1, y2 = _cross(w0, w1, w2, sx, sy, sz)
            C[i, 0], C[i, 1], C[i, 2], C[i, 3], C[i, 4], C[i, 5] = 0.0, 0.0, 0.0, y0, y1, y2
            l0, l1, l2 = l0 + sx, l1 + sy, l2 + sz
        V[i, 0], V[i, 1], V[i, 2], V[i, 3], V[i, 4], V[i, 5] = w0, w1, w2, l0, l1, l2
        _spatial_inertia(pi, i, IA[i])
        h0, h1, h2, k0, k1, k2 = _inertia_times(pi, i, w0, w1, w2, l0, l1, l2)
        a0, a1, a2 = _cross(w0, w1, w2, h0, h1, h2)
        b0, b1, b2 = _cross(l0, l1, l2, k0, k1, k2)
        e0, e1, e2 = _cross(w0, w1, w2, k0, k1, k2)
        Pa[i, 0], Pa[i, 1], Pa[i, 2] = a0 + b0, a1 + b1, a2 + b2
        Pa[i, 3], Pa[i, 4], Pa[i, 5] = e0, e1, e2
    for i in range(n - 1, -1, -1):
        off = 0 if kind[i] == 0 else 3
        ax0, ax1, ax2 = axis[i, 0], axis[i, 1], axis[i, 2]
        for r in range(6):
            U[i, r] = IA[i, r, off] * ax0 + IA[i, r, off + 1] * ax1 + IA[i, r, off + 2] * ax2
        D[i] = U[i, off] * ax0 + U[i, off + 1] * ax1 + U[i, off + 2] * ax2 + armature[i]
        u[i] = tau[i] - (Pa[i, off] * ax0 + Pa[i, off + 1] * ax1 + Pa[i, off + 2] * ax2)
        p = parent[i]
        if p < 0:
            continue
        inv = 1.0 / D[i]
        for r in range(6):
            for c in range(r, 6):
                x = IA[i, r, c] - U[i, r] * U[i, c] * inv
                Ia[r, c] = x
                Ia[c, r] = x
        for r in range(6):
            acc = Pa[i, r] + U[i, r] * u[i] * inv
            for c in range(6):
                acc += Ia[r, c] * C[i, c]
            pa[r] = acc
        # blocks rotated to the parent's axes: A' = R A Rᵀ etc. (tmp rows 0–2: R·block)
        for blk in range(3):
            r0 = 0 if blk == 0 else (0 if blk == 1 else 3)
            c0 = 0 if blk == 0 else 3
            for r in range(3):
                for c in range(3):
                    tmp[r, c] = R[i, r, 0] * Ia[r0, c0 + c] + R[i, r, 1] * Ia[r0 + 1, c0 + c] \
                        + R[i, r, 2] * Ia[r0 + 2, c0 + c]
            for r in range(3):
                for c in range(3):
                    S6[(3 if blk == 2 else 0) + r, (0 if blk == 0 else 3) + c] = \
                        tmp[r, 0] * R[i, c, 0] + tmp[r, 1] * R[i, c, 1] + \
                        tmp[r, 2] * R[i, c, 2]
        # S6 holds A' (top left), B' (top right), C' (bottom right); T = B' + [p]×C'
        px, py, pz = P[i, 0], P[i, 1], P[i, 2]
        for c in range(3):
            c0_, c1_, c2_ = S6[3, 3 + c], S6[4, 3 + c], S6[5, 3 + c]  # column c of C'
            k0_, k1_, k2_ = _cross(px, py, pz, c0_, c1_, c2_)
            tmp[0, c] = S6[0, 3 + c] + k0_
            tmp[1, c] = S6[1, 3 + c] + k1_
            tmp[2, c] = S6[2, 3 + c] + k2_
        # [p]×B'ᵀ: column c is p × (row c of B'); [p]× itself: column c is p × e_c
        for c in range(3):
            k0_, k1_, k2_ = _cross(px, py, pz, S6[c, 3], S6[c, 4], S6[c, 5])
            tmp[3, c], tmp[4, c], tmp[5, c] = k0_, k1_, k2_
        pxm = ((0.0, -pz, py), (pz, 0.0, -px), (-py, px, 0.0))
        for r in range(3):
            for c in range(3):
                tk = tmp[r, 0] * pxm[0][c] + tmp[r, 1] * pxm[1][c] + tmp[r, 2] * pxm[2][c]
                IA[p, r, c] += S6[r, c] + tmp[3 + r, c] - tk
                IA[p, r, 3 + c] += tmp[r, c]
                IA[p, 3 + c, r] += tmp[r, c]
                IA[p, 3 + r, 3 + c] += S6[3 + r, 3 + c]
        # pA_p += Xᵀ pa = (R n + p × R f, R f)
        rf0 = R[i, 0, 0] * pa[3] + R[i, 0, 1] * pa[4] + R[i, 0, 2] * pa[5]
        rf1 = R[i, 1, 0] * pa[3] + R[i, 1, 1] * pa[4] + R[i, 1, 2] * pa[5]
        rf2 = R[i, 2, 0] * pa[3] + R[i, 2, 1] * pa[4] + R[i, 2, 2] * pa[5]
        m0, m1, m2 = _cross(px, py, pz, rf0, rf1, rf2)
        Pa[p, 0] += R[i, 0, 0] * pa[0] + R[i, 0, 1] * pa[1] + R[i, 0, 2] * pa[2] + m0
        Pa[p, 1] += R[i, 1, 0] * pa[0] + R[i, 1, 1] * pa[1] + R[i, 1, 2] * pa[2] + m1
        Pa[p, 2] += R[i, 2, 0] * pa[0] + R[i, 2, 1] * pa[1] + R[i, 2, 2] * pa[2] + m2
        Pa[p, 3] += rf0
        Pa[p, 4] += rf1
        Pa[p, 5] += rf2
    for i in range(n):
        p = parent[i]
        if p >= 0:
            b0, b1, b2, b3, b4, b5 = _to_child(R, P, i, Acc[p, 0], Acc[p, 1], Acc[p, 2],
                                               Acc[p, 3], Acc[p, 4], Acc[p, 5])
        else:  # base acceleration (0, −g)
            b0, b1, b2, b3, b4, b5 = _to_child(R, P, i, 0.0, 0.0, 0.0, -g[0], -g[1], -g[2])
        Acc[i, 0], Acc[i, 1], Acc[i, 2] = b0 + C[i, 0], b1 + C[i, 1], b2 + C[i, 2]
        Acc[i, 3], Acc[i, 4], Acc[i, 5] = b3 + C[i, 3], b4 + C[i, 4], b5 + C[i, 5]
        off = 0 if kind[i] == 0 else 3
        ua = 0.0
        for r in range(6):
            ua += U[i, r] * Acc[i, r]
        qdd = (u[i] - ua) / D[i]
        out[i] = qdd
        Acc[i, off] += axis[i, 0] * qdd
        Acc[i, off + 1] += axis[i, 1] * qdd
        Acc[i, off + 2] += axis[i, 2] * qdd



@njit(cache=True, nogil=True)
def quadratic_mass_form(parent, kind, axis, rot, pos, pi, armature, Q, S, out):
    """``out[k] = S_kᵀ M(q_k) S_k`` (one RNEA pass per row: ``M s = RNEA(q, 0, s)`` without
    gravity)."""
    n = parent.size
    R, P = np.empty((n, 3, 3)), np.empty((n, 3))
    zero = np.zeros(n)
    nog = np.zeros(3)
    ms = np.empty(n)
    for k in range(Q.shape[0]):
        joint_transforms(parent, kind, axis, rot, pos, Q[k], R, P)
        rnea_kin(parent, kind, axis, R, P, pi, nog, zero, S[k], ms)
        acc = 0.0
        for i in range(n):
            acc += S[k, i] * (ms[i] + armature[i] * S[k, i])
        out[k] = acc
