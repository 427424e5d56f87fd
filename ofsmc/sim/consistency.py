"""Physical consistency of a run's estimate, and its distance to the truth, over time.

From the logged θ̂ (any adaptive law, any parameterization that gives bodies: ``full``,
``payload``, ``masses``, ``base``), every sample's π̂ = π0 + P θ̂ gives each body's pseudo-inertia
(:mod:`ofsmc.robot.pseudo_inertia`); the run logs

- ``pseudo_inertia_min_eig`` (samples, bodies): its smallest eigenvalue [kg·m²], < 0 where the
  body is not physical (:data:`~ofsmc.robot.pseudo_inertia.NONPHYSICAL`);
- ``body_mass_error``, ``body_com_error``, ``body_inertia_error`` (samples, bodies): the
  estimate's error in mass [kg], centre of mass [m] and rotational inertia about it [kg·m²];
- ``param_error`` (samples,): ``‖π̂ − π‖ / ‖π‖``, the Euclidean distance of the full parameters
  (relative), and ``log_det_distance`` (samples,): ``Σ_b d_ψ(J_b ‖ Ĵ_b)``, the log-det
  divergence summed over bodies (inf where a body is not physical; not logged when the truth
  itself has a body on the cone's boundary, e.g. a point mass) — the two geometries'
  distances to the truth, whatever the law;
- ``param_distance`` (samples,): the distance in the law's own metric — ½ θ̃ᵀΓ⁻¹θ̃ for the
  gradient law, Σ d_ψ(J‖Ĵ)/γ for log-det — the parameter term of V;
- ``base_error`` (samples,): ``‖R(π̂ − π)‖ / ‖R π‖``, the relative error of the *base*
  parameters (R the regrouping of ``ofsmc.robot.params.base``): only they can converge —
  a fixed-base arm's full parameters have directions no motion excites;
- ``prediction_error`` (samples,): the RMS torque error of π̂ over a fixed stretch of the
  reference (its first 10 s, 200 samples, inverse dynamics at q_d, q̇_d, q̈_d) relative to the
  true model's RMS torque there: ``sqrt(π̃ᵀ G π̃ / πᵀ G π)`` with the stretch's Gram matrix
  ``G = ΦᵀΦ`` (every sample costs a 10N-square product, not 200 regressors).

The metrics (:func:`~ofsmc.sim.compute_metrics`) add ``min_pseudo_inertia_eig`` (smallest over
bodies and time) and ``nonphysical_samples`` (samples at which any body is non-physical).
"""

from __future__ import annotations

import numpy as np

from ofsmc._validation import FloatArray

__all__ = ["consistency_signals"]


def consistency_signals(plant_robot, controller, theta_hat: FloatArray) -> dict[str, FloatArray]:
    """The signals above for a log of θ̂ (empty without adaptation or θ̂)."""
    from ofsmc.robot.pseudo_inertia import body_errors, min_eigenvalues

    adaptation = getattr(controller, "adaptation", None)
    if adaptation is None or theta_hat.size == 0:
        return {}
    par = controller.robot.parameterization
    nb = par.pi0.size // 10
    Th = np.ascontiguousarray(theta_hat[:, : par.inertial_size])
    PI = np.ascontiguousarray((par.pi0[None, :] + Th @ par.P.T).reshape(-1, nb, 10))
    out: dict[str, FloatArray] = {}
    eig = np.empty(PI.shape[:2])
    if par.kind == "masses":  # J_i = θ_i J̄_i: its extreme eigenvalues scale (no eigvalsh)
        bar = np.empty((1, nb))
        ref = np.ascontiguousarray(par.P.T.reshape(nb, nb, 10).sum(axis=0)[None])
        min_eigenvalues(ref, bar)
        top = np.empty((1, nb))
        min_eigenvalues(-ref, top)
        eig = np.where(Th > 0, Th * bar, -Th * top)
    else:
        min_eigenvalues(PI, eig)
    out["pseudo_inertia_min_eig"] = eig
    truth = np.ascontiguousarray(plant_robot.pi.reshape(nb, 10))
    if plant_robot.pi.size == par.pi0.size:
        mass, com, inertia = (np.empty(PI.shape[:2]) for _ in range(3))
        body_errors(PI, truth, mass, com, inertia)
        out.update(body_mass_error=mass, body_com_error=com, body_inertia_error=inertia)
        out.update(_distances(PI, truth))
        out.update(_convergence(plant_robot, controller, PI.reshape(PI.shape[0], -1)))
    if plant_robot.parameterization is par:
        out["param_distance"] = np.asarray(adaptation.divergence(plant_robot.theta, theta_hat),
                                           dtype=float)
    return out


def _distances(PI: FloatArray, truth: FloatArray) -> dict[str, FloatArray]:
    """``param_error`` and ``log_det_distance`` over the run (module description)."""
    from ofsmc.robot.pseudo_inertia import divergence_rows, min_eigenvalues

    flat = PI.reshape(PI.shape[0], -1)
    pi = truth.ravel()
    euclid = np.linalg.norm(flat - pi[None, :], axis=1) / max(float(np.linalg.norm(pi)), 1e-300)
    logdet = np.zeros(PI.shape[0])
    d = np.empty(PI.shape[0])
    low = np.empty((1, PI.shape[1]))
    min_eigenvalues(np.ascontiguousarray(truth[None]), low)
    if not np.all(low > 0):  # a truth on the cone's boundary (a massless or repaired body)
        return {"param_error": euclid}  # no log-det distance to it: not logged
    for b in range(PI.shape[1]):
        divergence_rows(np.ascontiguousarray(truth[b]), np.ascontiguousarray(PI[:, b]), d)
        logdet += d
    return {"param_error": euclid, "log_det_distance": logdet}


_REGROUPS: dict[tuple, FloatArray] = {}


def _regroup(robot) -> FloatArray:
    """The base parameters' regrouping of ``robot`` (``ofsmc.robot.params.base``), once
    per kinematics and gravity in a process (it costs ~3 ms, a run's finish a few)."""
    key = (tuple(robot.kinematic_signature()), tuple(np.asarray(robot.model.gravity.linear)))
    if key not in _REGROUPS:
        if len(_REGROUPS) > 64:
            _REGROUPS.clear()
        _REGROUPS[key] = robot.with_parameterization("base").parameterization.regroup
    return _REGROUPS[key]


#: the stretch of the reference the prediction error is measured on: [0, 10] s, 200 samples
PREDICTION_STRETCH = (10.0, 200)


def _convergence(plant_robot, controller, PI: FloatArray) -> dict[str, FloatArray]:
    """``base_error`` and ``prediction_error`` over the run (module description)."""
    pi = np.asarray(plant_robot.pi, dtype=float)
    D = PI - pi[None, :]
    R = _regroup(plant_robot)
    base = R @ pi
    out = {"base_error": np.linalg.norm(D @ R.T, axis=1) / max(float(np.linalg.norm(base)),
                                                                1e-300)}
    reference = getattr(controller, "reference", None)
    if reference is None:
        return out
    span, count = PREDICTION_STRETCH
    t = np.linspace(0.0, span, count)
    try:
        qd, vd, ad = reference.sample(t)
    except (TypeError, ValueError, AttributeError):
        return out
    Phi = np.vstack([plant_robot.full_regressor(qd[k], vd[k], vd[k], ad[k])
                     for k in range(count)])
    G = Phi.T @ Phi
    scale = float(pi @ G @ pi)
    if scale > 0:
        # row by row dᵀ G d as one matrix product (an einsum of this shape is 10× slower)
        out["prediction_error"] = np.sqrt(np.maximum(np.sum((D @ G) * D, axis=1), 0.0)
                                          / scale)
    return out
