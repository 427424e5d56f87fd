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
   a first ordinary solution's residuals; the report gives the stacked regressor's condition
   number, the residual RMS per joint, each parameter's standard deviation
   ``σ_k = sqrt((AᵀA)⁻¹)_kk`` of the weighted problem, and which bodies the unconstrained
   ``full`` solution (minimum-norm change from the URDF's values) leaves non-physical.
4. **Physically consistent full parameters** (``consistent=True``): every body's pseudo-inertia
   is ``J = L Lᵀ`` with L lower-triangular and ``exp`` on its diagonal (a log-Cholesky map in
   the manner of Rucker & Wensing 2022: any 10 numbers give a positive definite J), solved by
   ``scipy.optimize.least_squares`` from the URDF's values, with a small pull (1e-3 of the
   data's weight) towards them for the directions the data cannot see.
"""

from __future__ import annotations

from ofsmc.errors import IdentificationError
from ofsmc.ident.excitation import Excitation, excitation_trajectory
from ofsmc.ident.logs import (
    MAX_CUTOFF_RATIO,
    MAX_NOISE_SHARE,
    MIN_EFFECTIVE_PER_PARAMETER,
    OUTLIER_SIGMAS,
    Log,
    check_outliers,
    effective_samples,
    filtered,
    load_log,
    noise_share,
)
from ofsmc.ident.solve import Identification, identify, predict_torque
from ofsmc.ident.urdf import write_urdf
from ofsmc.robot.params_file import (
    PARAMETERS_VERSION,
    parameters_pi,
    parameters_theta,
    read_parameters,
)

__all__ = ["MAX_CUTOFF_RATIO", "MAX_NOISE_SHARE", "MIN_EFFECTIVE_PER_PARAMETER",
           "OUTLIER_SIGMAS", "PARAMETERS_VERSION", "Excitation", "Identification",
           "IdentificationError", "Log", "check_outliers", "effective_samples",
           "excitation_trajectory", "filtered", "identify", "load_log", "noise_share",
           "parameters_pi", "parameters_theta", "predict_torque", "read_parameters",
           "write_urdf"]
