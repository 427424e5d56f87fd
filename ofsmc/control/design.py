r"""A design check: is the velocity observer fast enough for the loop, and sane at the period?

The sliding-mode loop's velocity bandwidth is estimated as the fastest mode of
:math:`\hat M(q)\dot S = -(\mathcal K + K/\phi) S` over the reference,

.. math:: \omega_c = \max_{q \in \text{reference}}
          \lambda_{\max}\big(\hat M(q)^{-1}\,\mathrm{diag}(\mathcal K_i + K_i/\phi_i)\big),

which is :math:`(\mathcal K + K/\phi)/\lambda_{\min}(\hat M)` when the gains are equal on every
joint (the paper's case) and is not fooled by per-joint gains on a coupled arm.

the linear observer's as its natural frequency :math:`\omega_o = \sqrt{H_2}/\epsilon`. The check
warns when :math:`\omega_o < \text{margin}\cdot\omega_c` (the observer is slower than the loop it
feeds: on the paper's robot with ε = 0.05 the loop oscillates or diverges), when the exact
discretization at the control period is not stable, and when :math:`\omega_o\,dt` or
:math:`\omega_c\,dt` exceeds 0.5 (the period is too long for the dynamics it must sample).
"""

from __future__ import annotations

import logging
import warnings
from dataclasses import dataclass, field

import numpy as np

from ofsmc.control.smc import SMCGains
from ofsmc.observers.linear import LinearObserverConfig, discretize
from ofsmc.reference import Reference

__all__ = ["DesignReport", "DesignWarning", "design_check"]

log = logging.getLogger(__name__)


class DesignWarning(UserWarning):
    """A controller/observer design that is likely to perform badly or go unstable."""


@dataclass(frozen=True)
class DesignReport:
    """Numbers of the design check; ``warnings`` is empty when the design passes.

    Attributes:
        velocity_bandwidth: ω_c [rad/s].
        min_inertia_eigenvalue: smallest λ_min(M̂) over the reference [kg·m²].
        observer_bandwidth: ω_o [rad/s] (slowest joint), or ``None`` without an observer.
        observer_spectral_radius: of the discrete observer matrix at dt.
        dt: control period [s].
    """

    velocity_bandwidth: float
    min_inertia_eigenvalue: float
    observer_bandwidth: float | None
    observer_spectral_radius: float | None
    dt: float
    warnings: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.warnings

    def as_dict(self) -> dict:
        return {
            "velocity_bandwidth": self.velocity_bandwidth,
            "min_inertia_eigenvalue": self.min_inertia_eigenvalue,
            "observer_bandwidth": self.observer_bandwidth,
            "observer_spectral_radius": self.observer_spectral_radius,
            "dt": self.dt,
            "warnings": list(self.warnings),
        }


def design_check(robot, gains: SMCGains, reference: Reference, dt: float,
                 observer: LinearObserverConfig | None = None, *, duration: float = 20.0,
                 samples: int = 400, margin: float = 1.0, warn: bool = True) -> DesignReport:
    """Estimate the loop's and the observer's bandwidths and warn (``DesignWarning``) with the
    numbers when the observer is too slow or unstable at period ``dt`` [s]."""
    nv = robot.nv
    _, kfb, ksw, phi = gains.vectors(nv)
    import scipy.linalg

    times = np.linspace(0.0, duration, samples)
    qd, _, _ = reference.sample(times)
    gain = np.diag(kfb + ksw / phi)
    lam_min, wc = np.inf, 0.0
    for q in qd:
        M = robot.mass_matrix(q)
        lam_min = min(lam_min, float(np.linalg.eigvalsh(M)[0]))
        wc = max(wc, float(scipy.linalg.eigh(gain, M, eigvals_only=True)[-1]))
    msgs = []
    wo = rho = None
    if observer is not None:
        wo = float(np.min(observer.natural_frequency(nv)))
        A, B, _ = observer.continuous_matrices(nv)
        Ad, _ = discretize(A, B, dt)
        rho = float(np.max(np.abs(np.linalg.eigvals(Ad))))
        if wo < margin * wc:
            msgs.append(
                f"observer too slow: its bandwidth √H2/ε = {wo:.1f} rad/s is below the velocity "
                f"loop's λ_max(M⁻¹(𝒦 + K/φ)) = {wc:.1f} rad/s (λ_min(M) = {lam_min:.3g}); "
                f"decrease ε below {observer.epsilon * wo / (margin * wc):.3g}"
            )
        if rho >= 1.0:
            msgs.append(f"observer unstable at dt = {dt:g} s: spectral radius {rho:.4f} ≥ 1")
        if wo * dt > 0.5:
            msgs.append(
                f"observer too fast for the period: ω_o·dt = {wo * dt:.2f} > 0.5 "
                f"(ω_o = {wo:.1f} rad/s, dt = {dt:g} s)"
            )
    if wc * dt > 0.5:
        msgs.append(
            f"velocity loop too fast for the period: ω_c·dt = {wc * dt:.2f} > 0.5 "
            f"(ω_c = {wc:.1f} rad/s, dt = {dt:g} s)"
        )
    report = DesignReport(wc, lam_min, wo, rho, dt, msgs)
    for m in msgs:
        if warn:
            warnings.warn(m, DesignWarning, stacklevel=2)
        else:
            log.info(m)
    return report
