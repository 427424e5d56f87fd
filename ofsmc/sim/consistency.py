"""Physical consistency of a run's estimate, and its distance to the truth, over time.

From the logged θ̂ (any adaptive law, any parameterization that gives bodies: ``full``,
``payload``, ``masses``, ``base``), every sample's π̂ = π0 + P θ̂ gives each body's pseudo-inertia
(:mod:`ofsmc.robot.pseudo_inertia`); the run logs

- ``pseudo_inertia_min_eig`` (samples, bodies): its smallest eigenvalue [kg·m²], < 0 where the
  body is not physical (:data:`~ofsmc.robot.pseudo_inertia.NONPHYSICAL`);
- ``body_mass_error``, ``body_com_error``, ``body_inertia_error`` (samples, bodies): the
  estimate's error in mass [kg], centre of mass [m] and rotational inertia about it [kg·m²];
- ``param_distance`` (samples,): the distance in the law's own metric — ½ θ̃ᵀΓ⁻¹θ̃ for the
  gradient law, Σ d_ψ(J‖Ĵ)/γ for log-det — the parameter term of V.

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
    if plant_robot.parameterization is par:
        out["param_distance"] = np.asarray(adaptation.divergence(plant_robot.theta, theta_hat),
                                           dtype=float)
    return out
