r"""The fused closed loop: the whole run in compiled code, on dynamics compiled from the loaded
Pinocchio model (:mod:`ofsmc.dynamics.tree`).

One compiled call runs a chunk of samples — sensor (the same seeded noise draws as the Pinocchio
path, quantization, delay), velocity source (true, backward difference, Levant, the linear
observer (9) exactly discretized, or with its model's acceleration (26)), the law (SMC (3), ASMC
(15)–(17), OFBSMC (8), AOFBSMC (21)–(22), computed torque or PD+), torque saturation, RK4 plant
with joint friction, logging and the divergence check — and Python only loops over chunks (about
1 % of the run each, at least 1000 samples), so the progress bar and Ctrl-C still work. The laws
are the same compiled functions the real-time :meth:`Controller.step
<ofsmc.control.Controller.step>` runs (:mod:`ofsmc.control.kernels`,
:mod:`ofsmc.observers.kernels`); only the dynamics differ (compiled RNEA instead of Pinocchio's
calls), and they are checked against Pinocchio when the loop is built.

Which controllers run here: :func:`fused_support` says, with the reason when not. The sliding-
mode observer's controller (27)–(28) stays on the Pinocchio path (its step is Python around
compiled parts: W from the compiled tree, :meth:`~ofsmc.control.SMOAdaptiveController.W`); it
is the paper's two-link comparison, not a sweep's workhorse. The model-based observer (26) runs
here, on its own model's compiled tree.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numba
import numpy as np
from numba import njit

from ofsmc.control.kernels import clip_into
from ofsmc.control.law import CompiledLaw, compressed_columns, no_adaptation_box, sliding_law
from ofsmc.dynamics import tree as T
from ofsmc.observers.kernels import velocity_source
from ofsmc.robot.params import COULOMB_VELOCITY
from ofsmc.sim.kernels import combine, stage

__all__ = ["FusedPlan", "fused_args", "fused_support", "plan_fused", "run_fused",
           "timed_chunks", "timed_chunks_many"]

#: velocity sources of the fused loop
_VEL = {"true": 0, "difference": 1, "linear": 2, "levant": 3}


def fused_support(controller) -> str:
    """``""`` when the fused loop runs ``controller``, else the reason it does not."""
    from ofsmc.control.computed_torque import ComputedTorqueController
    from ofsmc.control.smc import SlidingModeController
    from ofsmc.observers import (
        BackwardDifference,
        LevantDifferentiator,
        LinearObserver,
        ModelBasedObserver,
    )

    if isinstance(controller, ComputedTorqueController):
        pass
    elif not isinstance(controller, SlidingModeController):
        return f"{controller.name} (the sliding-mode observer (27)–(28)) runs on the Pinocchio path"
    obs = controller.observer
    if isinstance(obs, ModelBasedObserver):
        from ofsmc.dynamics import TreeUnsupported

        try:
            obs.model.compiled_tree()
        except TreeUnsupported as err:
            return f"the model-based observer's model: {err}"
    elif obs is not None and not isinstance(obs, LinearObserver | BackwardDifference |
                                          LevantDifferentiator):
        return f"the velocity source {type(obs).__name__} runs on the Pinocchio path"
    if isinstance(obs, LevantDifferentiator) and obs.config.substeps < 1:
        return "Levant without substeps"
    return ""


@dataclass
class FusedPlan:
    """Everything the compiled loop needs, as arrays (built once per run)."""

    arrays: dict
    nv: int
    p: int


def plan_fused(plant, controller, cfg, sensor, q0, v0) -> FusedPlan:
    """Compile the trees and gather the controller's and plant's numbers.

    Raises:
        ofsmc.dynamics.TreeUnsupported: a joint the compiled tree does not know, or a mismatch
            with Pinocchio at the check.
    """
    from ofsmc.control.computed_torque import ComputedTorqueController
    from ofsmc.observers import (
        BackwardDifference,
        LevantDifferentiator,
        LinearObserver,
        ModelBasedObserver,
    )

    plant_robot = plant.robot
    plant_tree = plant_robot.compiled_tree()
    ctl_robot = controller.robot
    ctl_tree = ctl_robot.compiled_tree()
    nv = plant_robot.nv
    z = np.zeros(nv)
    obs = controller.observer
    a: dict = {}
    a["parent"], a["kind"], a["axis"] = plant_tree.parent, plant_tree.kind, plant_tree.axis
    a["rot"], a["pos"], a["g"] = plant_tree.rot, plant_tree.pos, plant_tree.gravity
    a["plant_pi"], a["plant_arm"] = plant_tree.pi, plant_tree.armature
    a["damp"], a["coul"], a["fric"] = plant.damping, plant.coulomb, plant.friction
    a["ctl_arm"] = ctl_tree.armature
    is_ct = isinstance(controller, ComputedTorqueController)
    a["law"] = (1 if controller.variant == "ct" else 2) if is_ct else 0
    a["ct_pi"] = ctl_tree.pi
    if is_ct:  # no θ̂: a one-entry dummy in the sliding law's slots
        a["kp"], a["kd"] = controller.gains_pd()
        a["lam"] = a["kfb"] = a["ksw"] = a["inv_phi"] = z
        theta, adaptive = np.zeros(1), False
        param = (*compressed_columns(np.zeros((10 * nv, 1))), ctl_tree.pi, 1,
                 np.zeros(0, dtype=np.int64), z)
        box = no_adaptation_box(1)
    else:  # the same arrays the real-time step's compiled law takes
        law = CompiledLaw(ctl_robot, controller.adaptation)
        a["kp"] = a["kd"] = z
        theta = np.ascontiguousarray(controller.theta_hat, dtype=float).copy()
        gains = controller.gains.vectors(nv)
        a["lam"], a["kfb"], a["ksw"] = gains[0], gains[1], gains[2]
        a["inv_phi"] = 1.0 / gains[3]
        adaptive, param, box = law.adaptive, law.param, law.box
    (a["p_ptr"], a["p_row"], a["p_val"], a["pi0"], a["p_in"], a["terms"],
     a["arm_known"]) = param
    (a["gamma"], a["lo"], a["hi"], a["inv_delta"], a["floor"], a["ceil"], a["project"],
     a["blocks"], a["gamma_b"]) = box
    p = theta.size
    a["adaptive"] = adaptive
    a["tau_max"] = controller.limit.tau_max
    a["limit_on"] = controller.limit.active
    a["output_feedback"] = bool(controller.output_feedback)
    # velocity source
    if obs is None:
        a["vel"] = 0
    elif isinstance(obs, BackwardDifference):
        a["vel"] = 1
    elif isinstance(obs, ModelBasedObserver):  # (26): (9) plus the observer model's acceleration
        a["vel"] = 4
    elif isinstance(obs, LinearObserver):
        a["vel"] = 2
    elif isinstance(obs, LevantDifferentiator):
        a["vel"] = 3
    obs_tree = obs.model.compiled_tree() if isinstance(obs, ModelBasedObserver) else ctl_tree
    a["obs_pi"], a["obs_arm"] = obs_tree.pi, obs_tree.armature
    a["Ad"] = obs.Ad if isinstance(obs, LinearObserver) else np.zeros((2 * nv, 2 * nv))
    a["Bd"] = obs.Bd if isinstance(obs, LinearObserver) else np.zeros((2 * nv, nv))
    a["Fd"] = obs.Fd if isinstance(obs, LinearObserver) else np.zeros((2 * nv, nv))
    if isinstance(obs, LevantDifferentiator):
        k0, k1, h, sub = obs.gains()
        a["lev_k0"], a["lev_k1"], a["lev_h"], a["lev_sub"] = k0, k1, h, sub
    else:
        a["lev_k0"] = a["lev_k1"] = z
        a["lev_h"], a["lev_sub"] = 0.0, 0
    # sensors: the same draws as the Pinocchio path's Sensor
    n = cfg.samples
    a["w_q"] = sensor.w_q if sensor.w_q is not None else np.zeros((0, nv))
    a["w_tau"] = sensor.w_tau if sensor.w_tau is not None else np.zeros((0, nv))
    res = sensor.resolution
    a["res"] = 0.0 if res is None else float(res)
    a["delay"] = int(cfg.noise.delay)
    # the reference at every sample
    a["QD"], a["QDD"], a["QDDD"] = reference_table(controller.reference, n, cfg.dt)
    a["dt"], a["h"], a["substeps"] = cfg.dt, cfg.dt / cfg.substeps, int(cfg.substeps)
    a["qmax2"], a["vmax2"] = cfg.max_position ** 2, cfg.max_velocity ** 2
    a["max_meas"] = float(controller.max_position)
    # state
    st = {"q": q0.copy(), "v": v0.copy(), "theta": theta, "x": np.zeros(2 * nv),
          "held": np.zeros(2 * nv), "prev": np.zeros(nv), "z0": q0.copy(), "z1": np.zeros(nv),
          "buf": np.zeros((a["delay"] + 1, nv)), "flags": np.zeros(4, dtype=np.int64)}
    ref0 = (a["QD"][0], a["QDD"][0])
    v_obs0 = ref0[1].copy() if cfg.v0 is None else v0.copy()
    if a["vel"] in (2, 4):  # the linear observer (9) and the model-based one (26): ê(0)
        st["x"] = np.concatenate([q0 - ref0[0], v_obs0 - ref0[1]])
    st["z1"] = v_obs0.copy()
    st["vd0"] = v_obs0.copy()
    a["state"] = st
    return FusedPlan(a, nv, p)


def reference_table(reference, n: int, dt: float) -> tuple[np.ndarray, ...]:
    """``(q_d, q̇_d, q̈_d)`` at the ``n`` samples ``k dt`` (contiguous ``(n, nv)`` arrays)."""
    return tuple(np.ascontiguousarray(x) for x in reference.sample(np.arange(n) * dt))


def fused_args(plan: FusedPlan, logs: dict) -> tuple:
    """The arguments of the compiled loop after ``(k0, k1)``: the plan's arrays, its state and
    the log buffers (one tuple, also the item of a batch)."""
    a, st = plan.arrays, plan.arrays["state"]
    return (a["parent"], a["kind"], a["axis"], a["rot"], a["pos"], a["g"], a["plant_pi"],
        a["plant_arm"], a["damp"], a["coul"], a["fric"], a["ctl_arm"], a["law"], a["kp"],
        a["kd"], a["ct_pi"], a["p_ptr"], a["p_row"], a["p_val"], a["pi0"], a["p_in"],
        a["terms"], a["arm_known"], a["lam"],
        a["kfb"], a["ksw"], a["inv_phi"], a["adaptive"], a["gamma"], a["lo"], a["hi"],
        a["inv_delta"], a["floor"], a["ceil"], a["project"], a["blocks"], a["gamma_b"],
        a["tau_max"], a["limit_on"],
        a["output_feedback"], a["vel"], a["Ad"], a["Bd"], a["Fd"], a["lev_k0"], a["lev_k1"],
        a["lev_h"], a["lev_sub"], a["obs_pi"], a["obs_arm"], a["w_q"], a["w_tau"], a["res"],
        a["delay"], a["QD"],
        a["QDD"], a["QDDD"], a["dt"], a["h"], a["substeps"], a["qmax2"], a["vmax2"],
        a["max_meas"], st["q"], st["v"], st["theta"], st["x"], st["held"], st["prev"],
        st["z0"], st["z1"], st["buf"], st["flags"], st["vd0"], logs["q"], logs["v"],
        logs["q_meas"], logs["tau_applied"], logs["tau_cmd"], logs["tau"], logs["S"],
        logs["theta_hat"], logs["q_hat"], logs["v_hat"])


def run_fused(plan: FusedPlan, logs: dict, k0: int, k1: int) -> tuple[int, int]:
    """Run samples ``[k0, k1)``; return ``(status, k_done)`` (status 0 ok, 1 state out of
    bounds, 2 a rejected sample)."""
    return _chunk(k0, k1, *fused_args(plan, logs))


def timed_chunks(plan: FusedPlan, logs: dict, n: int, progress=None):
    """Run the whole loop in chunks; returns ``(status, k_done, wall)``, or raises
    ``KeyboardInterrupt`` with ``.k_done`` set (the samples before it are logged)."""
    codes, k_done, wall = timed_chunks_many([plan], [logs], [n], progress)
    return int(codes[0]), int(k_done[0]), wall


def timed_chunks_many(plans: list[FusedPlan], logs: list[dict], ns: list[int], progress=None):
    """Several loops side by side: each chunk is **one** compiled call that advances every
    unfinished loop by up to ``every`` samples (:func:`_chunk_many`), so a batch of a sweep's
    rows pays the call's unpacking once per chunk, not once per row. Returns ``(codes, k_done,
    wall)`` as arrays per loop, or raises ``KeyboardInterrupt`` with ``.k_done`` (a list)."""
    m = len(plans)
    n_arr = np.asarray(ns, dtype=np.int64)
    codes, k_done = np.zeros(m, dtype=np.int64), np.zeros(m, dtype=np.int64)
    # chunks of ~1 % of the longest run but at least 1000 samples
    every = max(1000, int(n_arr.max()) // 100) if m else 1000
    total = int(n_arr.sum())
    if m == 1:
        # one loop: its kernel directly. A typed list's methods are compiled in every process
        # (numba does not cache them: ~1 s, and a Ctrl-C during a compilation is lost)
        args = fused_args(plans[0], logs[0])

        def advance(limit: int) -> None:
            if codes[0] == 0 and k_done[0] < n_arr[0]:
                codes[0], k_done[0] = _chunk(int(k_done[0]), min(limit, int(n_arr[0])), *args)
    else:
        groups: dict = {}  # a typed list per argument signature (a typed list holds one type)
        for i, (plan, lg) in enumerate(zip(plans, logs, strict=True)):
            args = fused_args(plan, lg)
            key = str(numba.typeof(args))
            groups.setdefault(key, ([], numba.typed.List()))
            groups[key][0].append(i)
            groups[key][1].append(args)

        def advance(limit: int) -> None:
            for idx, lst in groups.values():
                sel = np.asarray(idx)
                c, k = codes[sel].copy(), k_done[sel].copy()
                _chunk_many(lst, limit, n_arr[sel], c, k)
                codes[sel], k_done[sel] = c, k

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
        err.wall = time.perf_counter() - wall0  # type: ignore[attr-defined]
        raise
    return codes, k_done, time.perf_counter() - wall0


@njit(cache=True)
def _chunk_many(args, limit, n, codes, k_done):
    """Advance each loop of the batch to sample ``min(limit, n[i])`` unless it has stopped."""
    for i in range(len(args)):
        if codes[i] != 0 or k_done[i] >= n[i]:
            continue
        code, k = _chunk(k_done[i], min(limit, n[i]), *args[i])
        codes[i] = code
        k_done[i] = k


@njit(cache=True)
def _accel(parent, kind, axis, rot, pos, g, pi, arm, damp, coul, fric, q, v, tau, out, ws):
    """The plant's acceleration under the held torque minus its joint friction."""
    R, P, net, V, C, Pa, U, IA, X, D, u, Ia, tmp, pa, Acc = ws
    n = q.size
    for i in range(n):
        net[i] = tau[i]
        if fric:
            net[i] -= damp[i] * v[i] + coul[i] * math.tanh(v[i] / COULOMB_VELOCITY)
    T.joint_transforms(parent, kind, axis, rot, pos, q, R, P)
    T.aba_ws(parent, kind, axis, R, P, pi, g, arm, v, net, out, V, C, Pa, U, IA, X, D, u, Ia,
             tmp, pa, Acc)


@njit(cache=True)
def _chunk(k0, k1, parent, kind, axis, rot, pos, g, plant_pi, plant_arm, damp, coul, fric,
           ctl_arm, law, kp, kd, ct_pi, p_ptr, p_row, p_val, pi0, p_in, terms, arm_known, lam,
           kfb, ksw, inv_phi,
           adaptive, gamma, lo, hi, inv_delta, floor, ceil, project, blocks, gamma_b, tau_max,
           limit_on,
           output_feedback, vel, Ad, Bd, Fd, lev_k0, lev_k1, lev_h, lev_sub, obs_pi, obs_arm,
           w_q, w_tau, res,
           delay, QD, QDD, QDDD, dt, h, substeps, qmax2, vmax2, max_meas, q, v, theta, x, held,
           prev, z0, z1, buf, flags, vd0, L_q, L_v, L_qm, L_ta, L_tcmd, L_tau, L_S, L_th, L_qh,
           L_vh):
    n = q.size
    p = theta.size
    R, Pm = np.empty((n, 3, 3)), np.empty((n, 3))
    qm, qh, vh, S, vr, ar, w1, w2 = (np.empty(n), np.empty(n), np.empty(n), np.empty(n),
                                     np.empty(n), np.empty(n), np.empty(n), np.empty(n))
    model_tau, tau_cmd, tau, ta = np.empty(n), np.empty(n), np.empty(n), np.empty(n)
    pi_hat = np.empty(pi0.size)
    gfull = np.empty(pi0.size)
    grad = np.empty(p)
    new_theta = np.empty(p)
    x_out, e1 = np.empty(2 * n), np.empty(n)
    qs, vs = np.empty(n), np.empty(n)
    a1, a2, a3, a4 = np.empty(n), np.empty(n), np.empty(n), np.empty(n)
    q2, v2, q3, v3, q4, v4 = (np.empty(n), np.empty(n), np.empty(n), np.empty(n), np.empty(n),
                              np.empty(n))
    zero = np.zeros(n)
    nog = np.zeros(3)
    f_held = held[n:] if held.size > n else np.zeros(n)  # (26)'s held acceleration term
    # workspaces: the dynamics allocate nothing per sample
    ws = (np.empty((n, 3, 3)), np.empty((n, 3)), np.empty(n), np.empty((n, 6)),
          np.empty((n, 6)), np.empty((n, 6)), np.empty((n, 6)), np.empty((n, 6, 6)),
          np.empty((n, 6, 6)), np.empty(n), np.empty(n), np.empty((6, 6)), np.empty((6, 6)),
          np.empty(6), np.empty((n, 6)))
    Vw, Aw, Fw, Xw = np.empty((n, 6)), np.empty((n, 6)), np.empty((n, 6)), np.empty((n, 6))
    ww, tw = np.empty(n), np.empty(n)
    # the parameterization's P by columns (its nonzeros only: masses, payload and full are
    # selections or scalings of π's entries)
    for k in range(k0, k1):
        qd, qd_d, qdd_d = QD[k], QDD[k], QDDD[k]
        # -------------------------------------------------- sensor
        for i in range(n):
            y = q[i]
            if w_q.shape[0] > 0:
                y = y + w_q[k, i]
            if res > 0.0:
                y = np.round(y / res) * res
            qm[i] = y
        if delay > 0:  # ring buffer of the last delay + 1 samples; flags[0] = samples seen
            slot = flags[0] % (delay + 1)
            for i in range(n):
                buf[slot, i] = qm[i]
            seen = flags[0] + 1
            flags[0] = seen
            oldest = (seen - 1 - delay) if seen > delay else 0
            oslot = oldest % (delay + 1)
            for i in range(n):
                qm[i] = buf[oslot, i]
        bad = False
        for i in range(n):
            if not (abs(qm[i]) <= max_meas):
                bad = True
        if bad:
            return 2, k
        # -------------------------------------------------- velocity source
        velocity_source(vel, flags, qm, v, dt, vd0, prev, x, Ad, Bd, held, Fd, f_held, qd, qd_d,
                        z0, z1, lev_k0, lev_k1, lev_h, lev_sub, x_out, e1, qh, vh)
        qu = qh if output_feedback else qm
        # -------------------------------------------------- the law
        T.joint_transforms(parent, kind, axis, rot, pos, qm, R, Pm)
        if law == 0:
            for c in range(p):
                L_th[k, c] = theta[c]
            sliding_law(parent, kind, axis, R, Pm, g, qu, vh, qd, qd_d, qdd_d, lam, kfb, ksw,
                        inv_phi, p_ptr, p_row, p_val, pi0, p_in, terms, arm_known, theta,
                        adaptive, gamma, lo, hi, inv_delta, floor, ceil, project, blocks, gamma_b,
                        dt, S, tau_cmd, new_theta, vr, ar, w1, w2, pi_hat, model_tau, gfull, grad,
                        Vw, Aw, Fw, Xw, ww, tw, zero, nog)
            for i in range(n):
                L_S[k, i] = S[i]
        elif law == 2:  # PD+: M̂ q̈_d + Ĉ(q, q̇) q̇_d + ĝ − K_p e1 − K_d e2
            for i in range(n):
                vr[i] = qd_d[i]
                ar[i] = qdd_d[i]
            T.slotine_li_ws(parent, kind, axis, R, Pm, ct_pi, g, vh, vr, ar, model_tau, Vw, Aw,
                            Fw, ww, tw)
            for i in range(n):
                tau_cmd[i] = model_tau[i] + ctl_arm[i] * ar[i] - kp[i] * (qu[i] - qd[i]) \
                    - kd[i] * (vh[i] - qd_d[i])
        else:  # computed torque: M̂(q)(q̈_d − K_d e2 − K_p e1) + Ĉ(q, q̇)q̇ + ĝ
            for i in range(n):
                ar[i] = qdd_d[i] - kd[i] * (vh[i] - qd_d[i]) - kp[i] * (qu[i] - qd[i])
            T.rnea_kin(parent, kind, axis, R, Pm, ct_pi, g, vh, ar, tau_cmd)
            for i in range(n):
                tau_cmd[i] += ctl_arm[i] * ar[i]
        finite = True
        for i in range(n):
            if not math.isfinite(tau_cmd[i]):
                finite = False
        if law == 0 and adaptive:
            for c in range(p):
                if not math.isfinite(new_theta[c]):
                    finite = False
        if not finite:  # refused: θ̂ keeps its last finite value (the log up to k is kept)
            return 2, k
        if law == 0 and adaptive:
            for c in range(p):
                theta[c] = new_theta[c]
        if limit_on:
            clip_into(tau_cmd, tau_max, tau)
        else:
            for i in range(n):
                tau[i] = tau_cmd[i]
        for i in range(n):
            ta[i] = tau[i] + (w_tau[k, i] if w_tau.shape[0] > 0 else 0.0)
            L_q[k, i] = q[i]
            L_v[k, i] = v[i]
            L_qm[k, i] = qm[i]
            L_ta[k, i] = ta[i]
            L_tcmd[k, i] = tau_cmd[i]
            L_tau[k, i] = tau[i]
            if vel != 0:
                L_qh[k, i] = qh[i]
                L_vh[k, i] = vh[i]
        if vel == 4:  # (26): the observer model's acceleration under τ, held over the sample
            _accel(parent, kind, axis, rot, pos, g, obs_pi, obs_arm, damp, coul, False, qh, vh,
                   tau, f_held, ws)
            for i in range(n):
                f_held[i] -= qdd_d[i]
            flags[2] = 1
        # -------------------------------------------------- plant: RK4 substeps
        for _ in range(substeps):  # RK4, the same stage arithmetic as the Pinocchio path
            hh = 0.5 * h
            _accel(parent, kind, axis, rot, pos, g, plant_pi, plant_arm, damp, coul, fric, q,
                   v, ta, a1, ws)
            stage(q, v, v, a1, hh, q2, v2)
            _accel(parent, kind, axis, rot, pos, g, plant_pi, plant_arm, damp, coul, fric, q2,
                   v2, ta, a2, ws)
            stage(q, v, v2, a2, hh, q3, v3)
            _accel(parent, kind, axis, rot, pos, g, plant_pi, plant_arm, damp, coul, fric, q3,
                   v3, ta, a3, ws)
            stage(q, v, v3, a3, h, q4, v4)
            _accel(parent, kind, axis, rot, pos, g, plant_pi, plant_arm, damp, coul, fric, q4,
                   v4, ta, a4, ws)
            combine(q, v, v2, v3, v4, a1, a2, a3, a4, h, qs, vs)
            for i in range(n):
                q[i] = qs[i]
                v[i] = vs[i]
        qq = 0.0
        vv = 0.0
        for i in range(n):
            qq += q[i] * q[i]
            vv += v[i] * v[i]
        if not (qq <= qmax2 and vv <= vmax2):
            return 1, k + 1
    return 0, k1
