r"""The real-time step of the sliding-mode family as one compiled call.

:meth:`SlidingModeController.step <ofsmc.control.SlidingModeController.step>` runs here when the
robot's tree compiles and the velocity source is one the fused loop knows (measured, backward
difference, the linear observer (9), Levant). One call checks the sample (time order, finite and
plausible q and q̇), evaluates the reference (compiled for
:class:`~ofsmc.reference.Sinusoid` and :class:`~ofsmc.reference.FilteredSquareWave`, else the
caller's), runs the velocity source and the law — the same compiled functions as the fused loop
(:func:`~ofsmc.observers.kernels.velocity_source`, :func:`~ofsmc.control.law.sliding_law`) —
saturates, and commits the new state only if it is finite: the sample is a transaction on a
scratch copy, so a refused sample leaves θ̂ and the observer exactly as they were.

Why one call: a numba call unpacks each argument (≈ 70 ns per array), and the law takes ~50;
so every constant lives in one float and one int buffer (``F``, ``I``: the arrays laid end to end
with a table of offsets at the head of ``I``), the state in ``X`` (floats) and ``XI`` (flags), the
workspace in ``W``, and the kernel slices them back into the arrays the shared functions take.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np
from numba import njit

from ofsmc.control.kernels import clip_into
from ofsmc.control.law import CompiledLaw, sliding_law
from ofsmc.dynamics import tree as T
from ofsmc.observers.kernels import velocity_source
from ofsmc.reference import _filtered_square, _sinusoid

__all__ = ["RealtimeStep", "observer_start", "realtime_step_for"]

# slots of F (floats), in order
_F_SLOTS = ("axis", "rot", "pos", "g", "p_val", "pi0", "arm_known", "lam", "kfb", "ksw",
            "inv_phi", "gamma", "lo", "hi", "inv_delta", "floor", "ceil", "tau_max", "Ad", "Bd",
            "Fd", "lev_k0", "lev_k1", "ref", "zero", "nog", "scalars", "gamma_b")
# slots of I (ints), after the offset table
_I_SLOTS = ("parent", "kind", "p_ptr", "p_row", "terms", "scalars", "blocks")
_NF, _NI = len(_F_SLOTS), len(_I_SLOTS)
# the int scalars
_N, _P, _P_IN, _ADAPTIVE, _PROJECT, _LIMIT, _OF, _VEL, _LEV_SUB, _REF = range(10)
# return codes of the kernel (0: the sample was taken)
BAD_TIME, TIME_ORDER, BAD_Q, BAD_V, NONFINITE = 1, 2, 3, 4, 5


def observer_start(vel: int, q0: np.ndarray, v_obs0: np.ndarray, qd0: np.ndarray,
                   qd_d0: np.ndarray) -> dict[str, np.ndarray]:
    """The velocity source's state at reset, as :func:`velocity_source` takes it (the
    Python observers' ``reset``: the linear observer at ê = (q0 − q_d, v0 − q̇_d), Levant at
    (q0, v0), the difference's first sample giving v0)."""
    nv = q0.size
    x = np.zeros(2 * nv)
    if vel in (2, 4):
        x = np.concatenate([q0 - qd0, v_obs0 - qd_d0])
    return {"x": x, "held": np.zeros(2 * nv), "prev": np.zeros(nv), "z0": q0.copy(),
            "z1": v_obs0.copy(), "vd0": v_obs0.copy()}


def _velocity_code(observer) -> int | None:
    from ofsmc.observers import (
        BackwardDifference,
        LevantDifferentiator,
        LinearObserver,
        ModelBasedObserver,
    )

    if observer is None:
        return 0
    if isinstance(observer, ModelBasedObserver):
        return None  # needs the torque fed back and its own model's tree
    if isinstance(observer, BackwardDifference):
        return 1
    if isinstance(observer, LinearObserver):
        return 2
    if isinstance(observer, LevantDifferentiator) and observer.config.substeps >= 1:
        return 3
    return None


def realtime_step_for(controller) -> RealtimeStep | None:
    """The compiled step of a :class:`~ofsmc.control.SlidingModeController`, or ``None`` when
    its tree does not compile or its velocity source has no compiled form."""
    from ofsmc.dynamics import TreeUnsupported

    vel = _velocity_code(controller.observer)
    if vel is None:
        return None
    try:
        return RealtimeStep(controller, vel)
    except TreeUnsupported:
        return None


def _pack(slots: tuple[str, ...], arrays: dict, dtype) -> tuple[np.ndarray, list[int]]:
    parts, table, at = [], [], 0
    for name in slots:
        a = np.ascontiguousarray(arrays[name], dtype=dtype).ravel()
        parts.append(a)
        table += [at, a.size]
        at += a.size
    return np.concatenate(parts), table


class RealtimeStep:
    """The buffers of one controller's compiled step (built once; :meth:`reset` per run)."""

    def __init__(self, controller, vel: int) -> None:
        robot = controller.robot
        law = CompiledLaw(robot, controller.adaptation)  # raises TreeUnsupported
        n = robot.nv
        obs = controller.observer
        lam, kfb, ksw, phi = controller.gains.vectors(n)
        parent, kind, axis, rot, pos, g = law.tree
        p_ptr, p_row, p_val, pi0, p_in, terms, arm_known = law.param
        gamma, lo, hi, inv_delta, floor, ceil, project, blocks, gamma_b = law.box
        p = controller.theta_hat.size
        z2 = np.zeros((2 * n, n))
        ref_code, ref = controller.reference.compiled()
        lev = obs.gains() if vel == 3 else (np.zeros(n), np.zeros(n), 0.0, 0)
        f = {"axis": axis, "rot": rot, "pos": pos, "g": g, "p_val": p_val, "pi0": pi0,
             "arm_known": arm_known, "lam": lam, "kfb": kfb, "ksw": ksw, "inv_phi": 1.0 / phi,
             "gamma": gamma, "lo": lo, "hi": hi, "inv_delta": inv_delta, "floor": floor,
             "ceil": ceil, "tau_max": controller.limit.tau_max,
             "Ad": obs.Ad if vel == 2 else np.zeros((2 * n, 2 * n)),
             "Bd": obs.Bd if vel == 2 else z2, "Fd": obs.Fd if vel == 2 else z2,
             "lev_k0": lev[0], "lev_k1": lev[1], "ref": ref, "zero": np.zeros(n),
             "nog": np.zeros(3), "scalars": [controller.dt, float(lev[2])],
             "gamma_b": gamma_b}
        i = {"parent": parent, "kind": kind, "p_ptr": p_ptr, "p_row": p_row, "terms": terms,
             "scalars": [n, p, p_in, law.adaptive, project, controller.limit.active,
                         controller.output_feedback, vel, int(lev[3]), ref_code],
             "blocks": blocks}
        self.F, ftable = _pack(_F_SLOTS, f, float)
        ints, itable = _pack(_I_SLOTS, i, np.int64)
        head = 2 * (_NF + _NI)
        itable = [o + head if k % 2 == 0 else o for k, o in enumerate(itable)]
        self.I = np.concatenate([np.array(ftable + itable, dtype=np.int64), ints])
        self.n, self.p, self.vel = n, p, vel
        self.pi_size = pi0.size
        self.ref_code = ref_code
        self.X = np.zeros(_state_size(n, p))
        self.XI = np.zeros(4, dtype=np.int64)
        self.W = np.zeros(_work_size(n, p, pi0.size))
        self.out = np.zeros(8 * n + p)
        self.empty = np.zeros(0)
        self.kernel = realtime_step
        names = ["tau", "tau_cmd", "S", "q_d", "qd_d", "qdd_d", "q_hat", "v_hat"]
        self._slices = {k: slice(j * n, (j + 1) * n) for j, k in enumerate(names)}
        self._slices["theta_hat"] = slice(8 * n, 8 * n + p)
        self.keys = tuple(k for k in ["q_d", "qd_d", "qdd_d", "q_hat", "v_hat", "S",
                                      "theta_hat", "tau_cmd", "tau"]
                          if vel != 0 or k not in ("q_hat", "v_hat"))

    def reset(self, q0: np.ndarray, v_obs0: np.ndarray, ref0: tuple, t0: float,
              theta: np.ndarray) -> None:
        """Start at ``t0`` with θ̂ = ``theta`` and the velocity source at ``(q0, v_obs0)``."""
        n, p = self.n, self.p
        st = observer_start(self.vel, q0, v_obs0, ref0[0], ref0[1])
        self.X[:] = np.concatenate([[t0, t0], theta, st["x"], st["held"], st["prev"], st["z0"],
                                    st["z1"], st["vd0"]])
        assert self.X.size == _state_size(n, p)
        self.XI[:] = 0
        self.out = np.zeros(self.out.size)

    @property
    def theta(self) -> np.ndarray:
        return self.X[2:2 + self.p]

    def sync_observer(self, obs) -> None:
        """Write the compiled velocity source's state into the Python observer ``obs`` (so
        that reading it after compiled steps tells the truth)."""
        n, o = self.n, 2 + self.p
        x, held = self.X[o:o + 2 * n], self.X[o + 2 * n:o + 3 * n]
        prev, z0, z1 = (self.X[o + 4 * n + k * n:o + 5 * n + k * n] for k in range(3))
        started = self.XI[1] != 0
        if self.vel == 1:
            obs._prev = prev.copy() if started else None
        elif self.vel == 2:
            obs._x = x.copy()
            obs._e1_held = held.copy() if started else None
        elif self.vel == 3:
            obs._z0, obs._z1 = z0.copy(), z1.copy()
            obs._held = held.copy() if started else None

    @property
    def signals(self) -> _Signals:
        return _Signals(self)


class _Signals(Mapping):
    """The last step's signals as views of its output buffer (each step writes a new one)."""

    def __init__(self, rt: RealtimeStep) -> None:
        self._rt = rt

    def __getitem__(self, name: str) -> np.ndarray:
        if name not in self._rt.keys:
            raise KeyError(name)
        return self._rt.out[self._rt._slices[name]]

    def __iter__(self):
        return iter(self._rt.keys)

    def __len__(self) -> int:
        return len(self._rt.keys)


def _state_size(n: int, p: int) -> int:
    return 2 + p + 2 * n + 2 * n + 4 * n


def _work_size(n: int, p: int, npi: int) -> int:
    return _state_size(n, p) + 9 * n + 3 * n + 4 * n + 2 * npi + n + 2 * p + 24 * n + 2 * n \
        + 2 * n + n + n + n


@njit(cache=True, inline="always")
def _fs(F, I, k):
    o = I[2 * k]
    return F[o:o + I[2 * k + 1]]


@njit(cache=True, inline="always")
def _is(I, k):
    o = I[2 * (_NF + k)]
    return I[o:o + I[2 * (_NF + k) + 1]]


@njit(cache=True)
def realtime_step(t, qm, vm, max_q, max_v, F, I, X, XI, W, out):
    """One sample; returns 0 when taken (``out`` filled, ``X``/``XI`` advanced), else the
    reason it was refused with nothing changed: :data:`BAD_TIME` (t not finite),
    :data:`TIME_ORDER`, :data:`BAD_Q`, :data:`BAD_V` (not finite or beyond ``max_q`` /
    ``max_v``), :data:`NONFINITE` (the torque or the new state is not finite)."""
    si = _is(I, 5)
    n, p, p_in = si[_N], si[_P], si[_P_IN]
    adaptive, project, limit_on = si[_ADAPTIVE] != 0, si[_PROJECT] != 0, si[_LIMIT] != 0
    output_feedback, vel, lev_sub, ref_code = si[_OF] != 0, si[_VEL], si[_LEV_SUB], si[_REF]
    # ------------------------------------------------------------------ the sample's checks
    if not math.isfinite(t):
        return BAD_TIME
    if XI[3] == 0:
        if not t >= X[0]:
            return TIME_ORDER
    elif not t > X[1]:
        return TIME_ORDER
    for i in range(n):
        if not abs(qm[i]) <= max_q:  # also NaN
            return BAD_Q
    for i in range(vm.size):
        if not abs(vm[i]) <= max_v:
            return BAD_V
    if vel == 0 and vm.size != n:
        return BAD_V
    # ------------------------------------------------------------------ constants
    sf = _fs(F, I, 26)
    dt, lev_h = sf[0], sf[1]
    axis, rot, pos = _fs(F, I, 0).reshape((n, 3)), _fs(F, I, 1).reshape((n, 3, 3)), \
        _fs(F, I, 2).reshape((n, 3))
    g, p_val, pi0, arm_known = _fs(F, I, 3), _fs(F, I, 4), _fs(F, I, 5), _fs(F, I, 6)
    lam, kfb, ksw, inv_phi = _fs(F, I, 7), _fs(F, I, 8), _fs(F, I, 9), _fs(F, I, 10)
    gamma, lo, hi, inv_delta = _fs(F, I, 11), _fs(F, I, 12), _fs(F, I, 13), _fs(F, I, 14)
    floor, ceil, tau_max = _fs(F, I, 15), _fs(F, I, 16), _fs(F, I, 17)
    Ad = _fs(F, I, 18).reshape((2 * n, 2 * n))
    Bd, Fd = _fs(F, I, 19).reshape((2 * n, n)), _fs(F, I, 20).reshape((2 * n, n))
    k0, k1, ref, zero, nog = _fs(F, I, 21), _fs(F, I, 22), _fs(F, I, 23), _fs(F, I, 24), \
        _fs(F, I, 25)
    parent, kind, p_ptr, p_row, terms = _is(I, 0), _is(I, 1), _is(I, 2), _is(I, 3), _is(I, 4)
    blocks = _is(I, 6).reshape((-1, 2))
    gamma_b = _fs(F, I, 27)
    # ------------------------------------------------------------------ outputs, reference
    tau, tau_cmd, S = out[0:n], out[n:2 * n], out[2 * n:3 * n]
    qd, qd_d, qdd_d = out[3 * n:4 * n], out[4 * n:5 * n], out[5 * n:6 * n]
    qh, vh, theta_used = out[6 * n:7 * n], out[7 * n:8 * n], out[8 * n:8 * n + p]
    if ref_code == 1:
        _sinusoid(t, ref[0:n], ref[n:2 * n], ref[2 * n:3 * n], ref[3 * n:4 * n],
                  ref[4 * n:5 * n], ref[5 * n:6 * n], qd, qd_d, qdd_d)
    elif ref_code == 2:
        _filtered_square(t, ref[0], ref[1], ref[2:2 + n], ref[2 + n:2 + 2 * n], qd, qd_d,
                         qdd_d)
    # ------------------------------------------------------------------ state on a scratch copy
    ns = X.size
    Xs = W[0:ns]
    for j in range(ns):
        Xs[j] = X[j]
    flags = np.empty(4, dtype=np.int64)
    for j in range(4):
        flags[j] = XI[j]
    o = 2
    theta = Xs[o:o + p]
    o += p
    x, held = Xs[o:o + 2 * n], Xs[o + 2 * n:o + 4 * n]
    o += 4 * n
    prev, z0, z1, vd0 = Xs[o:o + n], Xs[o + n:o + 2 * n], Xs[o + 2 * n:o + 3 * n], \
        Xs[o + 3 * n:o + 4 * n]
    # workspace
    w = ns
    R = W[w:w + 9 * n].reshape((n, 3, 3))
    w += 9 * n
    Pm = W[w:w + 3 * n].reshape((n, 3))
    w += 3 * n
    vr, ar, w1, w2 = W[w:w + n], W[w + n:w + 2 * n], W[w + 2 * n:w + 3 * n], \
        W[w + 3 * n:w + 4 * n]
    w += 4 * n
    npi = pi0.size
    pi_hat, gfull = W[w:w + npi], W[w + npi:w + 2 * npi]
    w += 2 * npi
    model_tau = W[w:w + n]
    w += n
    grad, new_theta = W[w:w + p], W[w + p:w + 2 * p]
    w += 2 * p
    Vw = W[w:w + 6 * n].reshape((n, 6))
    Aw = W[w + 6 * n:w + 12 * n].reshape((n, 6))
    Fw = W[w + 12 * n:w + 18 * n].reshape((n, 6))
    Xw = W[w + 18 * n:w + 24 * n].reshape((n, 6))
    w += 24 * n
    ww, tw = W[w:w + n], W[w + n:w + 2 * n]
    w += 2 * n
    x_out = W[w:w + 2 * n]
    w += 2 * n
    e1 = W[w:w + n]
    # ------------------------------------------------------------------ velocity source, law
    velocity_source(vel, flags, qm, vm, dt, vd0, prev, x, Ad, Bd, held, Fd, zero, qd, qd_d, z0,
                    z1, k0, k1, lev_h, lev_sub, x_out, e1, qh, vh)
    qu = qh if output_feedback else qm
    for c in range(p):
        theta_used[c] = theta[c]
    T.joint_transforms(parent, kind, axis, rot, pos, qm, R, Pm)
    sliding_law(parent, kind, axis, R, Pm, g, qu, vh, qd, qd_d, qdd_d, lam, kfb, ksw, inv_phi,
                p_ptr, p_row, p_val, pi0, p_in, terms, arm_known, theta, adaptive, gamma, lo, hi,
                inv_delta, floor, ceil, project, blocks, gamma_b, dt, S, tau_cmd, new_theta, vr,
                ar, w1, w2,
                pi_hat, model_tau, gfull, grad, Vw, Aw, Fw, Xw, ww, tw, zero, nog)
    if adaptive:
        for c in range(p):
            theta[c] = new_theta[c]
    # ------------------------------------------------------------------ commit if finite
    for i in range(n):
        if not math.isfinite(tau_cmd[i]):
            return NONFINITE
    for j in range(2, ns):
        if not math.isfinite(Xs[j]):
            return NONFINITE
    if limit_on:
        clip_into(tau_cmd, tau_max, tau)
    else:
        for i in range(n):
            tau[i] = tau_cmd[i]
    Xs[1] = t
    flags[3] = 1
    for j in range(ns):
        X[j] = Xs[j]
    for j in range(4):
        XI[j] = flags[j]
    return 0
