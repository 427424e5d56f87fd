r"""The fused closed loop: the whole run in compiled code, on dynamics compiled from the loaded
Pinocchio model (:mod:`ofsmc.dynamics.tree`).

One compiled call runs a chunk of samples — sensor (the same seeded noise draws as the Pinocchio
path, quantization, delay), velocity source (true, backward difference, Levant, the linear
observer (9) exactly discretized, or with its model's acceleration (26)), the law (SMC (3), ASMC
(15)–(17), OFBSMC (8), AOFBSMC (21)–(22), computed torque or PD+), torque saturation, the plant
(RK4, the midpoint rule or semi-implicit Euler)
with joint friction, logging and the divergence check — and Python only loops over chunks (about
1 % of the run each, at least 1000 samples), so the progress bar and Ctrl-C still work. The laws
are the one compiled control sample the real-time :meth:`Controller.step
<ofsmc.control.Controller.step>` runs (:func:`ofsmc.control.sample.control_sample`, on the
controller's own buffers): only the plant differs (compiled ABA instead of Pinocchio's calls),
and the compiled dynamics are checked against Pinocchio when the loop is built.

Which controllers run here: those whose parts hand over a compiled form
(:func:`fused_support` says, with the reason when not). The sliding-mode observer's controller
(27)–(28) stays on the Pinocchio path (its step is Python around compiled parts: W from the
compiled tree, :meth:`~ofsmc.control.SMOAdaptiveController.W`); it is the paper's two-link
comparison, not a sweep's workhorse.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numba import njit

from ofsmc.control.law import Tree
from ofsmc.control.sample import CompiledSample, compiled_support, control_sample, unpack
from ofsmc.dynamics import tree as T
from ofsmc.observers.base import ReferenceSample
from ofsmc.observers.kernels import MEASURED
from ofsmc.robot.params import COULOMB_VELOCITY
from ofsmc.sim.actuation import actuator_update
from ofsmc.sim.kernels import INTEGRATORS, combine, euler_update, midpoint_update, stage

__all__ = ["FusedPlan", "Logs", "fused_args", "fused_support", "plan_fused", "run_fused",
           "timed_chunks", "timed_chunks_many"]


def fused_support(controller) -> str:
    """``""`` when the fused loop runs ``controller``, else the reason it does not (a part
    without a compiled form)."""
    return compiled_support(controller)


class Plant(NamedTuple):
    """The plant's compiled tree, parameters, armature and joint friction."""

    tree: Tree
    pi: np.ndarray
    armature: np.ndarray
    damping: np.ndarray
    coulomb: np.ndarray
    friction: bool


class Effects(NamedTuple):
    """The actuators and disturbances of a run (the Pinocchio path's
    :class:`~ofsmc.sim.actuation.Actuation`): the lag's gains, rate limit per sample and
    state, the external torque of every sample (0 rows: none), the plant's parameters from
    sample ``k_payload`` on. A run without any is given ``None`` instead: the loop is then
    compiled without them (numba drops the branches), at no cost per sample."""

    actuator: bool
    alpha: np.ndarray
    rate_dt: np.ndarray
    state: np.ndarray
    w_ext: np.ndarray
    pi_after: np.ndarray
    k_payload: int


class Sensing(NamedTuple):
    """The sensor's draws (the Pinocchio path's :class:`~ofsmc.sim.Sensor`, the same seeded
    noise), its resolution and delay [samples], and whether the controller reads q̇."""

    w_q: np.ndarray
    w_tau: np.ndarray
    resolution: float
    delay: int
    reads_velocity: bool


class Run(NamedTuple):
    """The reference at every sample, the period, the integrator's step, substeps and code
    (its position in :data:`~ofsmc.sim.kernels.INTEGRATORS`: 0 RK4, 1 midpoint, 2 Euler),
    the bounds."""

    QD: np.ndarray
    QDD: np.ndarray
    QDDD: np.ndarray
    dt: float
    h: float
    substeps: int
    qmax2: float
    vmax2: float
    integrator: int


class PlantState(NamedTuple):
    """q, q̇, the delay's ring buffer and the number of samples it has seen."""

    q: np.ndarray
    v: np.ndarray
    ring: np.ndarray
    seen: np.ndarray


class Logs(NamedTuple):
    """The log buffers, one row per sample (zero rows: not logged)."""

    q: np.ndarray
    v: np.ndarray
    q_meas: np.ndarray
    tau_applied: np.ndarray
    tau_cmd: np.ndarray
    tau: np.ndarray
    S: np.ndarray
    theta_hat: np.ndarray
    q_hat: np.ndarray
    v_hat: np.ndarray
    tau_ext: np.ndarray


@dataclass
class FusedPlan:
    """Everything the compiled loop needs, as arrays (built once per run): the plant's, the
    controller's compiled sample (its own buffers, reset at the run's start) and its limits."""

    plant: Plant
    sensing: Sensing
    run: Run
    state: PlantState
    sample: CompiledSample
    limits: np.ndarray
    nv: int
    p: int
    effects: Effects | None = None


def plan_fused(plant, controller, cfg, sensor, q0, v0, actuation=None) -> FusedPlan:
    """Compile the trees and gather the controller's and plant's numbers.

    Raises:
        ofsmc.errors.NoCompiledForm: a part without a compiled form, a joint the compiled
            tree does not know, or a mismatch with Pinocchio at the check.
    """
    from ofsmc.sim.actuation import Actuation

    tree = plant.robot.compiled_tree()
    nv = plant.robot.nv
    if actuation is None:
        actuation = Actuation(cfg.actuator, cfg.disturbance, nv, cfg.samples, cfg.dt, cfg.seed)
    effects = None
    if actuation.active or actuation.w_ext.shape[0] or actuation.k_payload < cfg.samples:
        pi_after = tree.pi
        if actuation.k_payload < cfg.samples:
            pi_after = plant.robot.with_payload(cfg.disturbance.payload).compiled_tree().pi
        effects = Effects(bool(actuation.active), actuation.alpha, actuation.rate_dt,
                          actuation.state, actuation.w_ext, pi_after, int(actuation.k_payload))
    sample = CompiledSample(controller)
    ref0 = controller.reference(0.0)
    v_obs0 = ref0[1].copy() if cfg.v0 is None else v0.copy()
    theta = getattr(controller, "theta_hat", np.zeros(0))
    sample.reset(q0.copy(), v_obs0, ReferenceSample(*ref0), 0.0, theta)
    n = cfg.samples
    res = sensor.resolution
    QD, QDD, QDDD = reference_table(controller.reference, n, cfg.dt)
    delay = int(cfg.noise.delay)
    return FusedPlan(
        plant=Plant(Tree(tree.parent, tree.kind, tree.axis, tree.rot, tree.pos, tree.gravity),
                    tree.pi if effects is None else tree.pi.copy(),  # a payload writes it
                    tree.armature, plant.damping, plant.coulomb, bool(plant.friction)),
        sensing=Sensing(sensor.w_q if sensor.w_q is not None else np.zeros((0, nv)),
                        sensor.w_tau if sensor.w_tau is not None else np.zeros((0, nv)),
                        0.0 if res is None else float(res), delay,
                        sample.vel == MEASURED),
        run=Run(QD, QDD, QDDD, cfg.dt, cfg.dt / cfg.substeps, int(cfg.substeps),
                cfg.max_position ** 2, cfg.max_velocity ** 2,
                list(INTEGRATORS).index(cfg.integrator)),
        state=PlantState(q0.copy(), v0.copy(), np.zeros((delay + 1, nv)),
                         np.zeros(1, dtype=np.int64)),
        sample=sample, limits=controller.limits, nv=nv, p=sample.p, effects=effects)


def reference_table(reference, n: int, dt: float) -> tuple[np.ndarray, ...]:
    """``(q_d, q̇_d, q̈_d)`` at the ``n`` samples ``k dt`` (contiguous ``(n, nv)`` arrays)."""
    return tuple(np.ascontiguousarray(x) for x in reference.sample(np.arange(n) * dt))


def fused_args(plan: FusedPlan, logs: dict) -> tuple:
    """The arguments of the compiled loop after ``(k0, k1)`` (one tuple, also the item of a
    batch)."""
    cs = plan.sample
    return (plan.plant, plan.sensing, plan.run, plan.state,
            (cs.F, cs.I, cs.X, cs.XI, cs.W, cs.out), plan.limits,
            Logs(*(logs[k] for k in Logs._fields)), plan.effects)


def run_fused(plan: FusedPlan, logs: dict, k0: int, k1: int) -> tuple[int, int]:
    """Run samples ``[k0, k1)``; return ``(status, k_done)`` (status 0 ok, 1 state out of
    bounds, 2 a rejected sample)."""
    return _chunk(k0, k1, *fused_args(plan, logs))


def timed_chunks(plan: FusedPlan, logs: dict, n: int, progress=None):
    """Run the whole loop in chunks; returns ``(status, k_done, wall)``, or raises
    ``KeyboardInterrupt`` with ``.k_done`` set (the samples before it are logged)."""
    codes, k_done, wall = timed_chunks_many([plan], [logs], [n], progress)
    return int(codes[0]), int(k_done[0]), wall


def timed_chunks_many(plans: list[FusedPlan], logs: list[dict], ns: list[int], progress=None,
                      threads: int = 1):
    """Several loops side by side, chunk by chunk: each chunk advances every unfinished loop
    by up to ``every`` samples, one compiled call per loop (entering one costs ~12 µs, 0.1 % of
    a chunk of 1000 samples; a numba typed list of the loops would save that but costs ~1 s of
    compilation in every process, since numba does not cache its methods). With ``threads``
    > 1 the loops of a chunk run on that many threads (the compiled loop releases the GIL):
    each loop's arithmetic is its own, so the results are those of one thread, bit for bit.
    Returns ``(codes, k_done, wall)`` as arrays per loop, or raises ``KeyboardInterrupt`` with
    ``.k_done`` (a list) once the chunks in flight have ended."""
    m = len(plans)
    n_arr = np.asarray(ns, dtype=np.int64)
    codes, k_done = np.zeros(m, dtype=np.int64), np.zeros(m, dtype=np.int64)
    # chunks of ~1 % of the longest run but at least 1000 samples
    every = max(1000, int(n_arr.max()) // 100) if m else 1000
    total = int(n_arr.sum())
    args = [fused_args(plan, lg) for plan, lg in zip(plans, logs, strict=True)]
    pool = None
    if threads > 1 and m > 1:
        from concurrent.futures import ThreadPoolExecutor

        pool = ThreadPoolExecutor(min(threads, m), thread_name_prefix="ofsmc-loop")

    def one(i: int, limit: int) -> None:
        codes[i], k_done[i] = _chunk(int(k_done[i]), min(limit, int(n_arr[i])), *args[i])

    def advance(limit: int) -> None:
        active = [i for i in range(m) if codes[i] == 0 and k_done[i] < n_arr[i]]
        if pool is None or len(active) < 2:
            for i in active:
                one(i, limit)
            return
        futures = [pool.submit(one, i, limit) for i in active]
        try:
            for f in futures:
                f.result()
        except KeyboardInterrupt:
            from concurrent.futures import wait

            from ofsmc._signals import deferred_interrupts

            with deferred_interrupts("the chunks in flight"):  # their k_done must be final
                wait(futures)
            raise

    from ofsmc._signals import raise_if_interrupted

    wall0 = time.perf_counter()
    try:
        advance(1)  # the first call may compile or load
        wall0 = time.perf_counter()
        limit = 1
        while np.any((codes == 0) & (k_done < n_arr)):
            raise_if_interrupted("the next chunk")  # one a library swallowed stops here
            limit += every
            advance(limit)
            if progress is not None:
                progress(int(np.minimum(k_done, n_arr).sum()), total)
    except KeyboardInterrupt as err:
        err.k_done = k_done.tolist() if m > 1 else int(k_done[0])  # type: ignore[attr-defined]
        err.codes = codes.tolist()  # type: ignore[attr-defined]  # a loop that ended is not
        err.wall = time.perf_counter() - wall0  # type: ignore[attr-defined]  # interrupted
        raise
    finally:
        if pool is not None:
            pool.shutdown(wait=True)
    return codes, k_done, time.perf_counter() - wall0


@njit(cache=False, inline="always")  # internal: compiled with its caller (see _numba_cache)
def _accel(pl, q, v, tau, out, R, P, net, ws):
    """The plant's acceleration under the held torque minus its joint friction."""
    tr = pl.tree
    T.joint_transforms(tr.parent, tr.kind, tr.axis, tr.rot, tr.pos, q, R, P)
    held = tau
    if pl.friction:
        for i in range(q.size):
            net[i] = tau[i] - (pl.damping[i] * v[i]
                               + pl.coulomb[i] * math.tanh(v[i] / COULOMB_VELOCITY))
        held = net
    T.aba_ws((tr.parent, tr.kind, tr.axis, R, P), pl.pi, tr.g, pl.armature, v, held, out, ws)


@njit(cache=False, inline="always")  # internal: compiled with its caller (see _numba_cache)
def _plant_step(pl, code, q, v, ta, h, Qs, Vs, As, R, P, net, ws):
    """One step of the plant's integrator (``code``: 0 RK4, 1 the midpoint rule, 2
    semi-implicit Euler) of ``(q, v)`` in place with ``ta`` held: the Pinocchio path's stage
    arithmetic (:mod:`ofsmc.sim.kernels`), its accelerations from one call site (one inlined
    copy of the dynamics)."""
    n = q.size
    stages = 4 if code == 0 else (2 if code == 1 else 1)
    for i in range(n):
        Qs[0, i] = q[i]
        Vs[0, i] = v[i]
    for st in range(stages):
        _accel(pl, Qs[st], Vs[st], ta, As[st], R, P, net, ws)
        if st < stages - 1:
            c = h if st == 2 else 0.5 * h
            stage(q, v, Vs[st], As[st], c, Qs[st + 1], Vs[st + 1])
    if code == 0:
        combine(q, v, Vs[1], Vs[2], Vs[3], As[0], As[1], As[2], As[3], h, Qs[0], Vs[0])
    elif code == 1:
        midpoint_update(q, v, Vs[1], As[1], h, Qs[0], Vs[0])
    else:
        euler_update(q, v, As[0], h, Qs[0], Vs[0])
    for i in range(n):
        q[i] = Qs[0, i]
        v[i] = Vs[0, i]


@njit(cache=True, nogil=True)
def _chunk(k0, k1, pl, se, run, st, ctl, lim, L, eff):
    """Samples ``[k0, k1)``: sensor → the compiled control sample → logs → RK4 plant."""
    F, I, X, XI, W, out = ctl
    c, s, w, o = unpack(F, I, X, XI, W, out)
    q, v = st.q, st.v
    n = q.size
    qm, ta = np.empty(n), np.empty(n)
    Qs, Vs, As = np.empty((4, n)), np.empty((4, n)), np.empty((4, n))  # RK4's stages
    R, P, net = np.empty((n, 3, 3)), np.empty((n, 3)), np.empty(n)
    ws = T.aba_workspace(n)  # the plant's: the dynamics allocate nothing per sample
    none = np.zeros(0)
    delay = se.delay
    for k in range(k0, k1):
        # -------------------------------------------------- sensor
        for i in range(n):
            y = q[i]
            if se.w_q.shape[0] > 0:
                y = y + se.w_q[k, i]
            if se.resolution > 0.0:
                y = np.round(y / se.resolution) * se.resolution
            qm[i] = y
        if delay > 0:  # ring buffer of the last delay + 1 samples
            slot = st.seen[0] % (delay + 1)
            for i in range(n):
                st.ring[slot, i] = qm[i]
            seen = st.seen[0] + 1
            st.seen[0] = seen
            oslot = ((seen - 1 - delay) if seen > delay else 0) % (delay + 1)
            for i in range(n):
                qm[i] = st.ring[oslot, i]
        # -------------------------------------------------- the control sample
        for i in range(n):
            o.q_d[i] = run.QD[k, i]
            o.qd_d[i] = run.QDD[k, i]
            o.qdd_d[i] = run.QDDD[k, i]
        code = control_sample(k * run.dt, math.nan, qm, v if se.reads_velocity else none, lim,
                              True, c, s, w, o)
        if code != 0:  # refused: θ̂ keeps its last value (the log up to k is kept)
            return 2, k
        # -------------------------------------------------- logs
        for c_ in range(L.theta_hat.shape[1] if L.theta_hat.shape[0] > 0 else 0):
            L.theta_hat[k, c_] = o.theta[c_]
        for i in range(n):
            ta[i] = o.tau[i] + (se.w_tau[k, i] if se.w_tau.shape[0] > 0 else 0.0)
        if eff is not None:  # the actuators, a payload that arrives (else compiled out)
            if eff.actuator:
                actuator_update(eff.state, ta, eff.alpha, eff.rate_dt, ta)
            if k == eff.k_payload:  # the plan's own copy of π: the truth from now on
                for j in range(pl.pi.size):
                    pl.pi[j] = eff.pi_after[j]
        for i in range(n):
            L.q[k, i] = q[i]
            L.v[k, i] = v[i]
            L.q_meas[k, i] = qm[i]
            L.tau_applied[k, i] = ta[i]
            L.tau_cmd[k, i] = o.tau_cmd[i]
            L.tau[k, i] = o.tau[i]
            if L.S.shape[0] > 0:
                L.S[k, i] = o.S[i]
            if L.q_hat.shape[0] > 0:
                L.q_hat[k, i] = o.q_hat[i]
                L.v_hat[k, i] = o.v_hat[i]
        if eff is not None and eff.w_ext.shape[0] > 0:  # the external torque joins (logged)
            for i in range(n):
                L.tau_ext[k, i] = eff.w_ext[k, i]
                ta[i] += eff.w_ext[k, i]
        # -------------------------------------------------- plant: the integrator's substeps
        h = run.h
        for _ in range(run.substeps):
            _plant_step(pl, run.integrator, q, v, ta, h, Qs, Vs, As, R, P, net, ws)
        qq = 0.0
        vv = 0.0
        for i in range(n):
            qq += q[i] * q[i]
            vv += v[i] * v[i]
        if not (qq <= run.qmax2 and vv <= run.vmax2):
            return 1, k + 1
    return 0, k1
