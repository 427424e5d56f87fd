r"""Identify a robot's inertial parameters from logged runs.

The regressor that drives adaptation also identifies: with ``q̇, q̈`` estimated offline,
``τ = Y(q, q̇, q̇, q̈) θ`` at every sample (the Slotine–Li regressor with ``q̇_r = q̇``,
``q̈_r = q̈`` is the inverse-dynamics regressor), and stacking the samples gives a linear
least-squares problem.

1. **Data**: ofsmc result files (the measured ``q_meas`` and the commanded torque ``tau`` — what
   a user logs on a real arm) or CSV files of ``t, q_1…q_n, τ_1…τ_n``. Each file must be of
   the robot being identified (its joint names, from the result's metadata or the CSV header).
2. **Derivatives**: a zero-phase low-pass (4th-order Butterworth by ``scipy.signal.filtfilt``,
   forward and backward, no lag) on q and τ alike, then fourth-order central differences for q̇
   and q̈; the
   torque is first moved half a sample back (the mean of neighbours: a held torque lags by
   dt/2); the filter's edge transients are cut and the samples decimated to ~10× the cutoff.
3. **Base parameters** (``params="base"``): weighted least squares, weights 1/σ_j per joint from
   a first ordinary solution's residuals, over the base parameters of the bodies *and* the joint
   terms together (an armature regroups with its body's inertia about the axis). Rows of a joint
   slower than ``min_speed`` (where Coulomb friction is identified) and rows the rigid-body model
   cannot explain (6 robust σ) are left out. σ is the HAC sandwich
   (:mod:`ofsmc.ident.uncertainty`), not the classical σ̂²(AᵀA)⁻¹ that treats filtered, decimated
   rows as independent. ``method="iv"`` iterates IDIM-IV with instruments from the closed loop
   simulated with the estimate and reports the Durbin–Wu–Hausman test against least squares.
4. **Physically consistent full parameters** (``consistent=True``): the base estimate and its
   covariance as the data term, regularized by the log-det divergence of every body's
   pseudo-inertia to a prior (URDF, box guess or a parameters file), its weight chosen on the
   held-out data (:mod:`ofsmc.ident.consistent`): physical by construction, and a wrong prior
   decides only what the data cannot see.
5. **Held-out validation** by default: the last 20 % of each log (or ``validate`` files) is kept
   out of the fit; its residual is reported beside the training one.
"""

from __future__ import annotations

from ofsmc.errors import IdentificationError
from ofsmc.ident.excitation import Excitation, excitation_trajectory
from ofsmc.ident.logs import (
    MAX_CUTOFF_RATIO,
    MAX_HIGH_FREQUENCY,
    MAX_NOISE_SHARE,
    MIN_EFFECTIVE_PER_PARAMETER,
    OUTLIER_SIGMAS,
    Log,
    check_outliers,
    effective_samples,
    filtered,
    high_frequency,
    load_log,
    noise_share,
)
from ofsmc.ident.solve import METHODS, Identification, identify, predict_torque
from ofsmc.ident.uncertainty import Hausman, hausman_test
from ofsmc.ident.urdf import write_urdf
from ofsmc.robot.params_file import (
    PARAMETERS_VERSION,
    parameters_pi,
    parameters_theta,
    read_parameters,
)

__all__ = ["MAX_CUTOFF_RATIO", "MAX_HIGH_FREQUENCY", "MAX_NOISE_SHARE", "METHODS",
           "MIN_EFFECTIVE_PER_PARAMETER", "OUTLIER_SIGMAS", "PARAMETERS_VERSION", "Excitation",
           "Hausman", "Identification", "IdentificationError", "Log", "check_outliers",
           "effective_samples", "excitation_trajectory", "filtered", "hausman_test",
           "high_frequency", "identify", "load_log", "noise_share", "parameters_pi",
           "parameters_theta", "predict_torque", "read_parameters", "write_urdf"]
