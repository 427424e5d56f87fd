r"""The one compiled control sample: what :meth:`Controller.update
<ofsmc.control.Controller.update>` / :meth:`~ofsmc.control.Controller.step` run in real time and
what the fused loop (:mod:`ofsmc.sim.fused`) runs at every sample — the same function, so the
two cannot disagree.

One sample is: **checks** (time order, the period, finite and plausible q and q̇) →
**reference** (compiled for :class:`~ofsmc.reference.Sinusoid` and
:class:`~ofsmc.reference.FilteredSquareWave`, else given by the caller) → **velocity source**
(:func:`~ofsmc.observers.kernels.velocity_source`) → **law** (
:func:`~ofsmc.control.law.control_law`) → **commit if finite** → **clip** (and, for the model-based
observer (26), its
model's acceleration under the applied torque). The sample is a transaction on a scratch copy
of the state: a refused sample leaves θ̂ and the observer exactly as they were.

**The layout.** Python enters compiled code cheaply with a few flat buffers (≈ 0.9 µs for
eleven arrays; a named tuple costs ≈ 10 µs to enter), and inside compiled code named tuples
cost nothing. So the parts' arrays live end to end in ``F`` (float constants), ``I`` (int
constants), ``X`` (float state), ``XI`` (flags), ``W`` (workspace) and ``out`` (the sample's
signals), whose slots are *named* by the tables below: the slot numbers (:data:`SLOT`) and the
buffer sizes are generated from them, and one table of offsets at the head of ``I`` locates
every slot. :func:`unpack` turns the buffers into named tuples of views once —
per call of the real-time step, per chunk of the fused loop.

**The parts hand over their compiled form**, nobody asks their class: the controller its
:class:`~ofsmc.control.law.LawForm` (``compiled_form()``), the velocity source its
:class:`~ofsmc.observers.base.VelocityForm` and start state, the adaptation law its
:class:`~ofsmc.control.adaptation.AdaptArrays`, the reference its ``compiled()``.
"""

from __future__ import annotations

import math
from collections import namedtuple
from collections.abc import Mapping
from typing import NamedTuple

import numpy as np
from numba import njit

from ofsmc.control.adaptation import NO_ADAPTATION, AdaptArrays
from ofsmc.control.composite import (
    Prediction,
    PredictionState,
    PredictionWork,
    prediction_torque,
)
from ofsmc.control.kernels import clip_into
from ofsmc.control.law import (
    SLIDING,
    Gains,
    LawConstants,
    LawWork,
    Parameterization,
    Tree,
    control_law,
)
from ofsmc.dynamics import tree as T
from ofsmc.observers.base import ReferenceSample, VelocityForm, compiled_start
from ofsmc.observers.kernels import (
    F_READY,
    MEASURED,
    MODEL_BASED,
    STARTED,
    VelocityConstants,
    VelocityState,
    velocity_source,
)
from ofsmc.reference import reference_at

__all__ = ["BAD_PERIOD", "BAD_Q", "BAD_TIME", "BAD_V", "NONFINITE", "SLOT", "TIME_ORDER",
           "CompiledSample", "Out", "compiled_support", "control_sample", "step_kernel",
           "unpack"]

# ---------------------------------------------------------------------- the named layout
# a slot's shape from the dimensions: n joints, p parameters, m = π's size, and for the
# composite laws' prediction term c = p + 1, mc = m and pw = 42 n (its regressors' workspace),
# all 0 without it (mc also when θ is π: the full regressors go into θ's columns); "*" sized by
# what the part hands over (checked against nothing but itself)
_N, _P, _M, _C, _MC = "n", "p", "m", "c", "mc"
#: float constants
F_SLOTS = {
    "axis": (_N, 3), "rot": (_N, 3, 3), "pos": (_N, 3), "g": (3,),                  # tree
    "lam": (_N,), "kfb": (_N,), "ksw": (_N,), "inv_phi": (_N,), "kp": (_N,), "kd": (_N,),
    "val": "*", "pi0": (_M,), "arm_known": (_N,),                                   # θ ↦ π̂
    "gamma": (_P,), "lo": (_P,), "hi": (_P,), "inv_delta": (_P,), "floor": (_P,),
    "ceil": (_P,), "gamma_b": "*",                                                  # adaptation
    "tau_max": (_N,),
    "Ad": (2, _N, 2, _N), "Bd": (2, _N, _N), "Fd": (2, _N, _N), "k0": (_N,), "k1": (_N,),
    "o_axis": (_N, 3), "o_rot": (_N, 3, 3), "o_pos": (_N, 3), "o_g": (3,), "o_pi": "*",
    "o_arm": (_N,),                                                                 # velocity
    "ref": "*", "p_coef": "*", "p_weight": "*",                                    # composite
    "scalars": (2,),
}
#: the float scalars (slot ``scalars`` of F)
F_SCALARS = ("dt", "h")
#: int constants
I_SLOTS = {"parent": (_N,), "kind": (_N,), "ptr": "*", "row": "*", "terms": "*",
           "blocks": "*", "o_parent": (_N,), "o_kind": (_N,), "scalars": "*"}
#: the int scalars (slot ``scalars`` of I)
I_SCALARS = ("n", "p", "m", "p_in", "law", "adapt", "limit", "output_feedback", "vel",
             "substeps", "ref")
#: the float state
X_SLOTS = {"t": (2,), "theta": (_P,), "x": (2, _N), "held": (2, _N), "prev": (_N,),
           "z0": (_N,), "z1": (_N,), "vd0": (_N,),
           "p_gp": (_N, _C), "p_gh": (_N, _C), "p_tau": (_N,), "p_ready": (1,)}
#: the flags: committed, then their scratch copy
XI_FLAGS = ("started", "f_ready", "stepped")
#: the workspace (``Xs``: the state's scratch copy)
W_SLOTS = {
    "Xs": ("X",), "R": (_N, 3, 3), "Pm": (_N, 3), "vr": (_N,), "ar": (_N,), "pi_hat": (_M,),
    "gfull": (_M,), "model_tau": (_N,), "grad": (_P,), "new_theta": (_P,),
    "V": (_N, 6), "A": (_N, 6), "F": (_N, 6), "Xp": (_N, 6), "w": (_N,), "t1": (_N,),
    "zero": (_N,), "nog": (3,), "x_out": (2, _N), "e1": (_N,),
    # (26): its model's transforms and articulated-body workspace
    "aR": (_N, 3, 3), "aP": (_N, 3), "aV": (_N, 6), "aC": (_N, 6), "aPa": (_N, 6),
    "aU": (_N, 6), "aIA": (_N, 6, 6), "aX": (_N, 6, 6), "aD": (_N,), "au": (_N,),
    "aIa": (6, 6), "atmp": (6, 6), "apa": (6,), "aAcc": (_N, 6),
    # the composite laws' prediction term
    "p_yfp": (_N, _MC), "p_yfh": (_N, _MC), "p_yp": (_N, _C), "p_yh": (_N, _C),
    "p_wf": (_N, _C), "p_eps": (_N,), "p_mw": ("pw",), "p_z": (_N,),
}
#: the sample's signals
OUT_SLOTS = {"tau": (_N,), "tau_cmd": (_N,), "S": (_N,), "q_d": (_N,), "qd_d": (_N,),
             "qdd_d": (_N,), "q_hat": (_N,), "v_hat": (_N,), "theta": (_P,)}

_LAYOUTS = (("F", F_SLOTS), ("I", I_SLOTS), ("X", X_SLOTS), ("W", W_SLOTS),
            ("out", OUT_SLOTS))
_ALL = [(buf, name) for buf, table in _LAYOUTS for name in table]
#: every slot's number in the offset table (``SLOT.F_axis``, ``SLOT.W_R``, ...)
SLOT = namedtuple("Slots", [f"{b}_{k}" for b, k in _ALL])(*range(len(_ALL)))
FS = namedtuple("FloatScalars", F_SCALARS)(*range(len(F_SCALARS)))
IS = namedtuple("IntScalars", I_SCALARS)(*range(len(I_SCALARS)))
#: the flags' slots in ``XI`` (the scratch copy follows at ``+ len(XI_FLAGS)``)
FLAG = namedtuple("Flags", XI_FLAGS)(*range(len(XI_FLAGS)))
assert (FLAG.started, FLAG.f_ready) == (STARTED, F_READY)  # the velocity source's own
_HEAD = 2 * len(_ALL)

# return codes of the sample (0: taken)
BAD_TIME, TIME_ORDER, BAD_Q, BAD_V, NONFINITE, BAD_PERIOD = 1, 2, 3, 4, 5, 6


def _size(shape, dims: dict) -> int:
    out = 1
    for d in shape:
        out *= dims[d] if isinstance(d, str) else d
    return out


class Out(NamedTuple):
    """The sample's signals (views of ``out``)."""

    tau: np.ndarray
    tau_cmd: np.ndarray
    S: np.ndarray
    q_d: np.ndarray
    qd_d: np.ndarray
    qdd_d: np.ndarray
    q_hat: np.ndarray
    v_hat: np.ndarray
    theta: np.ndarray


class State(NamedTuple):
    """The committed state ``X``, ``XI`` and the scratch views the sample works on."""

    X: np.ndarray
    XI: np.ndarray
    Xs: np.ndarray
    theta: np.ndarray
    vel: VelocityState


class Work(NamedTuple):
    """The law's workspace and the velocity source's update's (``W``: the whole buffer, for
    the slots only a branch reads)."""

    law: LawWork
    x_out: np.ndarray
    e1: np.ndarray
    W: np.ndarray


class Constants(NamedTuple):
    """The law's and the velocity source's constants, the compiled reference, and the
    constant buffers themselves (for the slots only a branch reads: each view made costs a
    reference count, so the sample makes only those it uses)."""

    law: LawConstants
    vel: VelocityConstants
    ref_code: int
    ref: np.ndarray
    F: np.ndarray
    I: np.ndarray


# ---------------------------------------------------------------------- compiled
@njit(cache=True, inline="always")
def _v(buf, I, k):
    o = I[2 * k]
    return buf[o:o + I[2 * k + 1]]


@njit(cache=True, inline="always")  # inlined: its views' reference counts can be pruned
def unpack(F, I, X, XI, W, out):
    """The buffers as named tuples of views: ``(Constants, State, Work, Out)``."""
    si = _v(I, I, SLOT.I_scalars)
    sf = _v(F, I, SLOT.F_scalars)
    n = si[IS.n]
    tree = Tree(_v(I, I, SLOT.I_parent), _v(I, I, SLOT.I_kind),
                _v(F, I, SLOT.F_axis).reshape((n, 3)), _v(F, I, SLOT.F_rot).reshape((n, 3, 3)),
                _v(F, I, SLOT.F_pos).reshape((n, 3)), _v(F, I, SLOT.F_g))
    gains = Gains(_v(F, I, SLOT.F_lam), _v(F, I, SLOT.F_kfb), _v(F, I, SLOT.F_ksw),
                  _v(F, I, SLOT.F_inv_phi), _v(F, I, SLOT.F_kp), _v(F, I, SLOT.F_kd))
    param = Parameterization(_v(I, I, SLOT.I_ptr), _v(I, I, SLOT.I_row), _v(F, I, SLOT.F_val),
                             _v(F, I, SLOT.F_pi0), si[IS.p_in], _v(I, I, SLOT.I_terms),
                             _v(F, I, SLOT.F_arm_known))
    adapt = AdaptArrays(si[IS.adapt], _v(F, I, SLOT.F_gamma), _v(F, I, SLOT.F_lo),
                        _v(F, I, SLOT.F_hi), _v(F, I, SLOT.F_inv_delta),
                        _v(F, I, SLOT.F_floor), _v(F, I, SLOT.F_ceil),
                        _v(I, I, SLOT.I_blocks).reshape((-1, 2)), _v(F, I, SLOT.F_gamma_b))
    pred = Prediction(_v(F, I, SLOT.F_p_coef), _v(F, I, SLOT.F_p_weight))
    law = LawConstants(si[IS.law], tree, gains, param, adapt, pred, _v(F, I, SLOT.F_tau_max),
                       si[IS.limit] != 0, si[IS.output_feedback] != 0, sf[FS.dt])
    vel = VelocityConstants(si[IS.vel], _v(F, I, SLOT.F_Ad).reshape((2 * n, 2 * n)),
                            _v(F, I, SLOT.F_Bd).reshape((2 * n, n)),
                            _v(F, I, SLOT.F_Fd).reshape((2 * n, n)), _v(F, I, SLOT.F_k0),
                            _v(F, I, SLOT.F_k1), sf[FS.h], si[IS.substeps])
    consts = Constants(law, vel, si[IS.ref], _v(F, I, SLOT.F_ref), F, I)
    Xs = _v(W, I, SLOT.W_Xs)
    vs = VelocityState(_v(Xs, I, SLOT.X_x), _v(Xs, I, SLOT.X_held), _v(Xs, I, SLOT.X_prev),
                       _v(Xs, I, SLOT.X_z0), _v(Xs, I, SLOT.X_z1), _v(Xs, I, SLOT.X_vd0))
    state = State(X, XI, Xs, _v(Xs, I, SLOT.X_theta), vs)
    passes = (_v(W, I, SLOT.W_V).reshape((n, 6)), _v(W, I, SLOT.W_A).reshape((n, 6)),
              _v(W, I, SLOT.W_F).reshape((n, 6)), _v(W, I, SLOT.W_Xp).reshape((n, 6)),
              _v(W, I, SLOT.W_w), _v(W, I, SLOT.W_t1), _v(W, I, SLOT.W_zero),
              _v(W, I, SLOT.W_nog))
    pc = _v(W, I, SLOT.W_p_yp).size // n
    pm = _v(W, I, SLOT.W_p_yfp).size // n
    pst = PredictionState(_v(Xs, I, SLOT.X_p_gp).reshape((n, pc)),
                          _v(Xs, I, SLOT.X_p_gh).reshape((n, pc)), _v(Xs, I, SLOT.X_p_tau),
                          _v(Xs, I, SLOT.X_p_ready))
    pw = PredictionWork(_v(W, I, SLOT.W_p_yfp).reshape((n, pm)),
                        _v(W, I, SLOT.W_p_yfh).reshape((n, pm)),
                        _v(W, I, SLOT.W_p_yp).reshape((n, pc)),
                        _v(W, I, SLOT.W_p_yh).reshape((n, pc)),
                        _v(W, I, SLOT.W_p_wf).reshape((n, pc)), _v(W, I, SLOT.W_p_eps),
                        _v(W, I, SLOT.W_p_mw).reshape((-1, n, 6)), _v(W, I, SLOT.W_zero),
                        _v(W, I, SLOT.W_nog), _v(W, I, SLOT.W_p_z))
    lw = LawWork(_v(W, I, SLOT.W_R).reshape((n, 3, 3)), _v(W, I, SLOT.W_Pm).reshape((n, 3)),
                 _v(W, I, SLOT.W_vr), _v(W, I, SLOT.W_ar), _v(W, I, SLOT.W_pi_hat),
                 _v(W, I, SLOT.W_gfull), _v(W, I, SLOT.W_model_tau), _v(W, I, SLOT.W_grad),
                 _v(W, I, SLOT.W_new_theta), passes, pst, pw)
    work = Work(lw, _v(W, I, SLOT.W_x_out), _v(W, I, SLOT.W_e1), W)
    o = Out(_v(out, I, SLOT.out_tau), _v(out, I, SLOT.out_tau_cmd), _v(out, I, SLOT.out_S),
            _v(out, I, SLOT.out_q_d), _v(out, I, SLOT.out_qd_d), _v(out, I, SLOT.out_qdd_d),
            _v(out, I, SLOT.out_q_hat), _v(out, I, SLOT.out_v_hat),
            _v(out, I, SLOT.out_theta))
    return consts, state, work, o


@njit(cache=True, inline="always")
def control_sample(t, period, qm, vm, lim, ref_given, c, s, w, o):
    """One sample (the module's docstring); ``lim = (max |q|, max |q̇|, max |period/dt − 1|)``,
    ``period`` NaN when not checked, ``ref_given`` when the caller wrote the reference into
    ``o``. Returns 0 when taken (``o`` filled, the state advanced), else the reason it was
    refused with the state untouched: ``BAD_TIME``, ``TIME_ORDER``,
    ``BAD_PERIOD``, ``BAD_Q``, ``BAD_V``, ``NONFINITE``."""
    n = qm.size
    lc, X, XI = c.law, s.X, s.XI
    nf = 3  # the flags; their scratch copy follows
    # ------------------------------------------------------------------ the sample's checks
    if not math.isfinite(t):
        return BAD_TIME
    if XI[FLAG.stepped] == 0:
        if not t >= X[0]:
            return TIME_ORDER
    elif not t > X[1]:
        return TIME_ORDER
    if not math.isnan(period) and not abs(period - lc.dt) <= lim[2] * lc.dt:
        return BAD_PERIOD
    for i in range(n):
        if not abs(qm[i]) <= lim[0]:  # also NaN
            return BAD_Q
    for i in range(vm.size):
        if not abs(vm[i]) <= lim[1]:
            return BAD_V
    if c.vel.code == MEASURED and vm.size != n:
        return BAD_V
    # ------------------------------------------------------------------ reference, scratch state
    if not ref_given:
        reference_at(c.ref_code, c.ref, t, o.q_d, o.qd_d, o.qdd_d)
    Xs = s.Xs
    for j in range(X.size):
        Xs[j] = X[j]
    flags = XI[nf:]
    for j in range(nf):
        flags[j] = XI[j]
    # ------------------------------------------------------------------ velocity source, law
    velocity_source(c.vel, s.vel, flags, qm, vm, lc.dt, o.q_d, o.qd_d, w.x_out, w.e1, o.q_hat,
                    o.v_hat)
    qu = o.q_hat if lc.output_feedback else qm
    theta = s.theta
    for k in range(theta.size):
        o.theta[k] = theta[k]
    tr = lc.tree
    T.joint_transforms(tr.parent, tr.kind, tr.axis, tr.rot, tr.pos, qm, w.law.R, w.law.Pm)
    control_law(lc, w.law, qm, qu, o.v_hat, o.q_d, o.qd_d, o.qdd_d, theta, o.S, o.tau_cmd)
    # ------------------------------------------------------------------ commit if finite, clip
    for i in range(n):
        if not math.isfinite(o.tau_cmd[i]):
            return NONFINITE
    if lc.adapt.law != NO_ADAPTATION:
        for k in range(theta.size):
            theta[k] = w.law.new_theta[k]
    if lc.limit:
        clip_into(o.tau_cmd, lc.tau_max, o.tau)
    else:
        for i in range(n):
            o.tau[i] = o.tau_cmd[i]
    if lc.pred.coef.size:  # the composite laws' torque filter: the torque applied, held
        prediction_torque(lc.pred, w.law.pst, o.tau)
    if c.vel.code == MODEL_BASED:  # (26): its model's acceleration under τ, held a sample
        _model_acceleration(c.F, c.I, w.W, o, s.vel.held[n:])
        flags[FLAG.f_ready] = 1
    for j in range(2, Xs.size):
        if not math.isfinite(Xs[j]):
            return NONFINITE
    Xs[1] = t
    flags[FLAG.stepped] = 1
    for j in range(X.size):
        X[j] = Xs[j]
    for j in range(nf):
        XI[j] = flags[j]
    return 0


@njit(cache=False)  # internal: compiled with its caller (see ofsmc._numba_cache)
def _model_acceleration(F, I, W, o, f):
    """``f = M̂⁻¹(q̂)(τ − Ĉ(q̂, q̂̇)q̂̇ − ĝ(q̂)) − q̈_d`` on the observer's own model (26) (its
    slots ``o_*`` of F and I, its workspace ``a*`` of W)."""
    n = f.size
    parent, kind = _v(I, I, SLOT.I_o_parent), _v(I, I, SLOT.I_o_kind)
    axis = _v(F, I, SLOT.F_o_axis).reshape((n, 3))
    R, P = _v(W, I, SLOT.W_aR).reshape((n, 3, 3)), _v(W, I, SLOT.W_aP).reshape((n, 3))
    T.joint_transforms(parent, kind, axis, _v(F, I, SLOT.F_o_rot).reshape((n, 3, 3)),
                       _v(F, I, SLOT.F_o_pos).reshape((n, 3)), o.q_hat, R, P)
    ws = (_v(W, I, SLOT.W_aV).reshape((n, 6)), _v(W, I, SLOT.W_aC).reshape((n, 6)),
          _v(W, I, SLOT.W_aPa).reshape((n, 6)), _v(W, I, SLOT.W_aU).reshape((n, 6)),
          _v(W, I, SLOT.W_aIA).reshape((n, 6, 6)), _v(W, I, SLOT.W_aX).reshape((n, 6, 6)),
          _v(W, I, SLOT.W_aD), _v(W, I, SLOT.W_au), _v(W, I, SLOT.W_aIa).reshape((6, 6)),
          _v(W, I, SLOT.W_atmp).reshape((6, 6)), _v(W, I, SLOT.W_apa),
          _v(W, I, SLOT.W_aAcc).reshape((n, 6)))
    T.aba_ws((parent, kind, axis, R, P), _v(F, I, SLOT.F_o_pi), _v(F, I, SLOT.F_o_g),
             _v(F, I, SLOT.F_o_arm), o.v_hat, o.tau, f, ws)
    for i in range(n):
        f[i] -= o.qdd_d[i]


@njit(cache=True)
def step_kernel(t, period, qm, vm, lim, F, I, X, XI, W, out):
    """The real-time entry: :func:`unpack` then :func:`control_sample` (the reference computed
    here when it compiles, else the caller wrote it into ``out``)."""
    c, s, w, o = unpack(F, I, X, XI, W, out)
    return control_sample(t, period, qm, vm, lim, c.ref_code == 0, c, s, w, o)


@njit(cache=True)
def law_kernel(F, I, X, XI, W, out, qm, qu, vh, theta):
    """The law alone on the sample's buffers (the ``"kernels"`` step mode: the observer in
    Python): the reference read from ``out``, S and the torque into ``out``, the next θ̂ into
    the workspace's ``new_theta``."""
    c, _, w, o = unpack(F, I, X, XI, W, out)
    tr = c.law.tree
    T.joint_transforms(tr.parent, tr.kind, tr.axis, tr.rot, tr.pos, qm, w.law.R, w.law.Pm)
    control_law(c.law, w.law, qm, qu, vh, o.q_d, o.qd_d, o.qdd_d, theta, o.S, o.tau_cmd)


# ---------------------------------------------------------------------- Python side
def compiled_support(controller) -> str:
    """``""`` when ``controller`` has a compiled sample, else the reason it has none."""
    from ofsmc.errors import NoCompiledForm

    try:
        controller.compiled_form()
        if controller.observer is not None:
            controller.observer.compiled_form()
    except NoCompiledForm as err:
        return str(err)
    return ""


def _pack(layout: str, table: dict, arrays: dict, dims: dict, dtype) -> list[np.ndarray]:
    parts = []
    for name, shape in table.items():
        a = np.ascontiguousarray(arrays[name], dtype=dtype).ravel()
        if shape != "*" and a.size != _size(shape, dims):
            raise AssertionError(f"slot {layout}.{name}: {a.size} values, the layout says "
                                 f"{shape} = {_size(shape, dims)}")
        parts.append(a)
    return parts


class CompiledSample:
    """One controller's compiled sample: its buffers (built once; :meth:`reset` per run).

    Raises:
        NoCompiledForm: the controller or its velocity source has no compiled form (the
            reason says which; :class:`~ofsmc.errors.TreeUnsupported` is one).
    """

    def __init__(self, controller, law_only: bool = False) -> None:
        form = controller.compiled_form()
        obs = None if law_only else controller.observer
        vform = VelocityForm(MEASURED, {}) if obs is None else obs.compiled_form()
        self.observer = obs
        robot = controller.robot
        tree = robot.compiled_tree()
        n, p = robot.nv, form.theta0.size
        ref_code, ref = controller.reference.compiled()
        va = vform.arrays
        model = va.get("model", (tree.parent, tree.kind, tree.axis, tree.rot, tree.pos,
                                 tree.gravity))
        z, z2 = np.zeros(n), np.zeros((2 * n, n))
        gains = {"kp": z, "kd": z, "lam": z, "kfb": z, "ksw": z, "inv_phi": z, **form.gains}
        pr, ad = form.param, form.adapt
        floats = {"axis": tree.axis, "rot": tree.rot, "pos": tree.pos, "g": tree.gravity,
                  **gains, "val": pr["val"], "pi0": pr["pi0"], "arm_known": pr["arm_known"],
                  "gamma": ad.gamma, "lo": ad.lo, "hi": ad.hi, "inv_delta": ad.inv_delta,
                  "floor": ad.floor, "ceil": ad.ceil, "gamma_b": ad.gamma_b,
                  "tau_max": controller.limit.tau_max,
                  "Ad": va.get("Ad", np.zeros((2 * n, 2 * n))), "Bd": va.get("Bd", z2),
                  "Fd": va.get("Fd", z2), "k0": va.get("k0", z), "k1": va.get("k1", z),
                  "o_axis": model[2], "o_rot": model[3], "o_pos": model[4], "o_g": model[5],
                  "o_pi": va.get("pi", np.zeros(0)), "o_arm": va.get("armature", z),
                  "ref": ref, "p_coef": form.pred.coef, "p_weight": form.pred.weight,
                  "scalars": [controller.dt, float(va.get("h", 0.0))]}
        scalars = {"n": n, "p": p, "m": pr["pi0"].size, "p_in": pr["p_in"], "law": form.code,
                   "adapt": ad.law, "limit": controller.limit.active,
                   "output_feedback": controller.output_feedback, "vel": vform.code,
                   "substeps": int(va.get("substeps", 0)), "ref": ref_code}
        ints = {"parent": tree.parent, "kind": tree.kind, "ptr": pr["ptr"], "row": pr["row"],
                "terms": pr["terms"], "blocks": ad.blocks, "o_parent": model[0],
                "o_kind": model[1], "scalars": [scalars[k] for k in I_SCALARS]}
        composite = form.pred.coef.size > 0
        dims = {"n": n, "p": p, "m": pr["pi0"].size, "c": p + 1 if composite else 0,
                "mc": pr["pi0"].size if composite and not form.pred.coef[4] else 0,
                "pw": 7 * n * 6 if composite else 0}
        dims["X"] = sum(_size(shape, dims) for shape in X_SLOTS.values())
        fparts = _pack("F", F_SLOTS, floats, dims, float)
        iparts = _pack("I", I_SLOTS, ints, dims, np.int64)
        sizes = ([a.size for a in fparts] + [a.size for a in iparts]
                 + [_size(shape, dims) for table in (X_SLOTS, W_SLOTS, OUT_SLOTS)
                    for shape in table.values()])
        table: list[int] = []
        at = dict.fromkeys((b for b, _ in _LAYOUTS), 0)
        at["I"] = _HEAD  # the offset table heads I
        for (buf, _), size in zip(_ALL, sizes, strict=True):
            table += [at[buf], size]
            at[buf] += size
        self.F = np.concatenate(fparts)
        self.I = np.concatenate([np.array(table, dtype=np.int64), *iparts])
        self.X = np.zeros(at["X"])
        self.XI = np.zeros(2 * len(XI_FLAGS), dtype=np.int64)
        self.W = np.zeros(at["W"])
        self.out_size = at["out"]
        self.n, self.p, self.vel, self.ref_code = n, p, vform.code, ref_code
        self.theta0 = form.theta0
        self._slices = self._slot_slices(table)
        self.keys = tuple(k for k in ("q_d", "qd_d", "qdd_d", "q_hat", "v_hat", "S",
                                      "theta_hat", "tau_cmd", "tau")
                          if (vform.code != MEASURED or k not in ("q_hat", "v_hat"))
                          and (form.code == SLIDING or k not in ("S", "theta_hat")))
        self.out = np.zeros(self.out_size)

    @staticmethod
    def _slot_slices(table: list[int]) -> dict[str, slice]:
        out = {}
        for k, (buf, name) in enumerate(_ALL):
            if buf in ("X", "W", "out"):
                out[f"{buf}_{name}"] = slice(table[2 * k], table[2 * k] + table[2 * k + 1])
        return out

    def state_view(self, name: str) -> np.ndarray:
        """A named slot of the committed state (``theta``, ``x``, ``held``, ...)."""
        return self.X[self._slices[f"X_{name}"]]

    def scratch_view(self, name: str) -> np.ndarray:
        """A named slot of the state's scratch copy (what the law alone works on)."""
        return self.W[self._slices["W_Xs"]][self._slices[f"X_{name}"]]

    def load_prediction(self, state) -> None:
        """The ``"kernels"`` step's composite filter state into the scratch state
        (``None``: not started), as ``(gp, gh, tau_f)`` of
        :func:`~ofsmc.robot.momentum.filter_sample`."""
        if state is None:
            self.scratch_view("p_ready")[:] = 0.0
            return
        for name, x in zip(("p_gp", "p_gh", "p_tau"), state, strict=True):
            self.scratch_view(name)[:] = x.ravel()
        self.scratch_view("p_ready")[:] = 1.0

    def saved_prediction(self) -> tuple:
        """The scratch state's composite filter as new arrays ``(gp, gh, tau_f)``."""
        n = self.n
        return (self.scratch_view("p_gp").reshape(n, -1).copy(),
                self.scratch_view("p_gh").reshape(n, -1).copy(),
                self.scratch_view("p_tau").copy())

    def work_view(self, name: str) -> np.ndarray:
        """A named slot of the workspace (``new_theta``, ...)."""
        return self.W[self._slices[f"W_{name}"]]

    def signal(self, out: np.ndarray, name: str) -> np.ndarray:
        """A named signal of an ``out`` buffer (``theta_hat`` is the slot ``theta``)."""
        return out[self._slices["out_" + ("theta" if name == "theta_hat" else name)]]

    def reset(self, q0: np.ndarray, v0: np.ndarray, ref0: ReferenceSample, t0: float,
              theta: np.ndarray) -> None:
        """Start at ``t0`` with θ̂ = ``theta`` and the velocity source at ``(q0, v0)`` (its
        own :meth:`~ofsmc.observers.Observer.compiled_start`: the same start as its
        ``reset``)."""
        st = (compiled_start(q0, v0) if self.observer is None
              else self.observer.compiled_start(q0, v0, ref0))
        self.X[:] = 0.0
        self.state_view("t")[:] = t0
        self.state_view("theta")[:] = theta
        for name in ("x", "held", "prev", "z0", "z1", "vd0"):
            self.state_view(name)[:] = st[name]
        self.XI[:] = 0
        self.out = np.zeros(self.out_size)

    @property
    def theta(self) -> np.ndarray:
        return self.state_view("theta")

    @property
    def stepped(self) -> bool:
        return bool(self.XI[FLAG.stepped])

    @property
    def t_last(self) -> float:
        return float(self.X[1])

    def sync_observer(self) -> None:
        """Write the compiled velocity source's state into the Python observer (so that
        reading it after compiled steps tells the truth)."""
        if self.observer is None:
            return
        vs = VelocityState(*(self.state_view(k).copy() for k in VelocityState._fields))
        self.observer.load_compiled(vs, bool(self.XI[FLAG.started]),
                                    bool(self.XI[FLAG.f_ready]))

    def signals(self, current) -> _Signals:
        """The signals of the last step, read through ``current()`` (its output buffer)."""
        return _Signals(self, current)


class _Signals(Mapping):
    """The last step's signals as views of its output buffer (read at each access: a mapping
    kept over a run reads each step's)."""

    def __init__(self, cs: CompiledSample, current) -> None:
        self._cs, self._current = cs, current

    def __getitem__(self, name: str) -> np.ndarray:
        if name not in self._cs.keys:
            raise KeyError(name)
        return self._cs.signal(self._current(), name)

    def __iter__(self):
        return iter(self._cs.keys)

    def __len__(self) -> int:
        return len(self._cs.keys)
