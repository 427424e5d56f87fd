r"""Per-robot defaults, so that one command works on any arm without hand tuning.

**Reference.** The paper's filtered square wave (period 8 s, ω_n = 2 rad/s) on every joint around
the middle of its range (0 for unlimited joints), with amplitude
:math:`A_i = \min(0.5,\ 0.2\,(u_i - l_i),\ 0.5\,e\,\dot q_{\max,i} / (2\omega_n))` so that the
trajectory stays well inside the position limits and peaks at half the velocity limit (the
filtered jump of 2A peaks at :math:`2A\omega_n/e`).

**Gains, scaled to the inertia.** Joint i gets the gains of a unit-inertia loop times
:math:`m_i = 1/(\bar M^{-1})_{ii}`, the inertia it feels when the other joints move freely at the
reference posture: :math:`\mathcal K_i = 12.5\,m_i`, :math:`K_i = 1.5\,m_i` (the paper's
K/𝒦 = 15/125), φ = 0.7 rad/s, λ = 5 rad/s. On the paper's robot this gives 𝒦 = (125, 25). With
:math:`\bar M_{ii}` instead, a coupled arm (Panda's joints 1 and 3 at the mid posture) would get a
loop of thousands of rad/s in its light direction; with :math:`m_i` the fastest mode of
:math:`M^{-1}\mathcal K` stays within a few times 12.5 rad/s. If the design check still finds the
loop faster than 40 rad/s over the reference, 𝒦 and K are scaled down to 40 rad/s, so that the
observer (ε = 0.01, H1 = H2 = 1: 100 rad/s) stays 2.5× faster than the loop it feeds.
Adaptation on ``masses``: Γ_i = θ_i [kg] (the paper's Γ = 10 for 10 kg) in the box
[0.1 θ_i, 3 θ_i] with δ_i = 0.05 θ_i; on other parameterizations Γ_i = 0.1 ·
max(|θ_i|, 0.01·max|θ|) with the box θ ± (|θ| + 0.1·max|θ|); friction and armature entries:
Γ = 1 in [0, max(3x, 1)]. Torque limits are the URDF's.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ofsmc.control import AdaptationConfig, ControllerSpec, SMCGains

__all__ = ["AUTO_FIELDS", "auto_spec", "default_amplitude_offset"]

OMEGA_S = 12.5      # [rad/s] per unit of effective inertia
SWITCH = 1.5        # [rad/s²] per unit of effective inertia
MAX_LOOP = 40.0     # [rad/s] fastest loop mode allowed with the default observer


def default_amplitude_offset(robot, omega_n: float = 2.0) -> tuple[np.ndarray, np.ndarray]:
    """Amplitude [rad] and offset [rad] of the default reference (see the module docstring)."""
    lo, hi = robot.position_lower, robot.position_upper
    finite = np.isfinite(lo) & np.isfinite(hi)
    span = np.where(finite, np.where(finite, hi, 0.0) - np.where(finite, lo, 0.0), np.inf)
    vel = robot.velocity_limit
    amp = np.minimum(0.5, 0.2 * span)
    amp = np.minimum(amp, np.where(np.isfinite(vel), 0.5 * math.e * vel / (2 * omega_n), np.inf))
    return amp, robot.posture()


#: the controller fields (dotted, below the spec) that the per-robot defaults fill
AUTO_FIELDS = ("gains.lam", "gains.k_feedback", "gains.k_switch", "gains.phi",
               "adaptation.gamma", "adaptation.lower", "adaptation.upper", "adaptation.delta",
               "smo_k_feedback")


def _user_set(spec: ControllerSpec, path: str, keep) -> bool:
    """Whether the user chose ``path`` of ``spec``: named in ``keep`` (itself or its group), or
    different from the field's default (a spec built in Python with its own gains)."""
    group, _, leaf = path.rpartition(".")
    if path in keep or (group and group in keep):
        return True
    if not group:
        default = ControllerSpec.__dataclass_fields__[leaf].default
        return getattr(spec, leaf) != default
    default = {"gains": SMCGains(), "adaptation": AdaptationConfig()}[group]
    return getattr(getattr(spec, group), leaf) != getattr(default, leaf)


def auto_spec(robot, spec: ControllerSpec, ref_spec, keep=()) -> tuple[ControllerSpec,
                                                                       np.ndarray, np.ndarray]:
    """The controller spec with gains and adaptation scaled to ``robot``, and the default
    reference amplitude and offset.

    What the user set wins: a field of :data:`~ofsmc.scenarios.defaults.AUTO_FIELDS` named in
    ``keep`` (dotted paths
    below the spec, e.g. ``"adaptation.gamma"`` or the group ``"gains"``), or one whose value
    differs from its dataclass default, is kept as given; the others get the robot's values.
    """
    import scipy.linalg

    keep = frozenset(keep)
    amp, offset = default_amplitude_offset(robot, ref_spec.omega_n)
    m_eff = 1.0 / np.diag(np.linalg.inv(robot.mass_matrix(offset)))
    phi = 0.7
    gain = np.diag((OMEGA_S + SWITCH / phi) * m_eff)
    loop = max(float(scipy.linalg.eigh(gain, robot.mass_matrix(offset + s * amp),
                                       eigvals_only=True)[-1]) for s in (-1.0, -0.5, 0, 0.5, 1.0))
    loop_scale = min(1.0, MAX_LOOP / loop)
    auto = {"gains.lam": 5.0, "gains.k_feedback": tuple(loop_scale * OMEGA_S * m_eff),
            "gains.k_switch": tuple(loop_scale * SWITCH * m_eff), "gains.phi": phi}
    par = robot.parameterization
    theta = np.asarray(robot.theta[: par.inertial_size], dtype=float)
    if par.kind == "masses":
        gamma, lower, upper = theta, 0.1 * theta, 3.0 * theta
        delta = 0.05 * theta
    else:
        scale = np.maximum(np.abs(theta), 0.01 * np.abs(theta).max())
        width = np.abs(theta) + 0.1 * np.abs(theta).max()
        gamma, lower, upper, delta = 0.1 * scale, theta - width, theta + width, 0.05 * width
    # joint terms (friction, armature): Γ = 1, in [0, max(3 x, 1)]
    extra = np.asarray(robot.theta[par.inertial_size:], dtype=float)
    top = np.maximum(3.0 * extra, 1.0)
    auto.update({
        "adaptation.gamma": tuple(np.concatenate([gamma, np.ones(extra.size)])),
        "adaptation.lower": tuple(np.concatenate([lower, np.zeros(extra.size)])),
        "adaptation.upper": tuple(np.concatenate([upper, top])),
        "adaptation.delta": tuple(np.concatenate([delta, 0.05 * top])),
        "smo_k_feedback": tuple(loop_scale * OMEGA_S * m_eff)})
    chosen = {path: value for path, value in auto.items() if not _user_set(spec, path, keep)}
    groups: dict[str, dict] = {"gains": {}, "adaptation": {}}
    top_level = {}
    for path, value in chosen.items():
        group, _, leaf = path.rpartition(".")
        (groups[group] if group else top_level)[leaf] = value
    # the spec's law and projection choice are kept, and every field the user set
    gains = dataclasses.replace(spec.gains, **groups["gains"])
    adaptation = dataclasses.replace(spec.adaptation or AdaptationConfig(), **groups["adaptation"])
    out = dataclasses.replace(spec, gains=gains, adaptation=adaptation, **top_level)
    return out, amp, offset
