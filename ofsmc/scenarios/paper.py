"""The paper's experiments (§4), with the values pinned in SPEC §4, as named scenarios.

Every value stated by the paper is kept; the unstated ones are SPEC §4's (λ = 5, true θ = (10,
10), τ_max = 300 N·m, noise σ_q = 1e-3 rad and σ_τ = 0.5 N·m held per 1 ms sample, q(0) = q_d(0)
= 0). The one stated value that cannot work, ε = 0.05 for Figs 4–5, is replaced by ε = 0.01; the
``eps-0.05`` scenarios keep the paper's value to show why.
"""

from __future__ import annotations

from dataclasses import replace

from ofsmc.control import AdaptationConfig, ControllerSpec, SMCGains
from ofsmc.observers import LinearObserverConfig, SlidingModeObserverConfig
from ofsmc.scenarios.base import ReferenceSpec, Scenario
from ofsmc.sim import NoiseConfig, SimConfig

__all__ = ["FIGURES", "PAPER_NOISE", "PAPER_SCENARIOS", "SMO_READINGS"]

PAPER_NOISE = NoiseConfig(sigma_q=1e-3, sigma_tau=0.5)
_GAINS = SMCGains(lam=5.0, k_feedback=125.0, k_switch=15.0, phi=0.7)
_ADAPT = AdaptationConfig(gamma=10.0, lower=-10.0, upper=10.0, delta=0.5)
_OBS = LinearObserverConfig(H1=1.0, H2=1.0, epsilon=0.01)
_SIM = SimConfig(duration=20.0, dt=1e-3, substeps=1, seed=0)
_REF = ReferenceSpec(kind="square", amplitude=1.0, offset=0.0, period=8.0, omega_n=2.0)


def _paper(name: str, description: str, controller: ControllerSpec, *,
           noise: NoiseConfig | None = None, theta_true=(10.0, 10.0), **sim) -> Scenario:
    return Scenario(
        name=name, description=description, robot="two_link_planar", params="masses",
        reference=_REF, controller=controller, theta_true=theta_true,
        sim=replace(_SIM, noise=noise or NoiseConfig(), **sim),
    )


def _asmc(**kw) -> ControllerSpec:
    base = {"name": "asmc", "velocity": "true", "gains": _GAINS, "adaptation": _ADAPT,
            "theta_hat": (0.0, 0.0), "tau_max": 300.0}
    base.update(kw)
    return ControllerSpec(**base)


def _aofbsmc(**kw) -> ControllerSpec:
    base = {"name": "aofbsmc", "gains": _GAINS, "adaptation": _ADAPT, "observer": _OBS,
            "theta_hat": (0.0, 0.0), "tau_max": 300.0}
    base.update(kw)
    return ControllerSpec(**base)


_FIG3 = _paper(
    "fig3", "ASMC on the backward difference of the noisy position, θ̂(0) = (2, 2), Γ = I",
    _asmc(velocity="difference", theta_hat=(2.0, 2.0),
          adaptation=replace(_ADAPT, gamma=1.0)), noise=PAPER_NOISE)

_OBS6 = LinearObserverConfig(H1=20.0, H2=20.0, epsilon=0.1)
_SMO = _paper(
    "fig7", "SMO-ASMC (27)–(28), pinned reading: +W(ŝ − λ1o sgn ẽ), v = −ψ sgn ẽ, "
    "reconstructed adaptation",
    ControllerSpec(name="smo-asmc", theta_hat=(1.0, 2.0), smo_k_feedback=(25.0, 30.0),
                   smo_lam=0.5, smo_eta=3.0, tau_max=300.0,
                   smo=SlidingModeObserverConfig(gamma1o=2.0, lambda1o=0.1, lambda2o=5.0,
                                                 alpha1=2.0, alpha2=2.0, alpha3=1.0,
                                                 compensation="oppose", model_sign=1.0)),
    theta_true=(1.0, 2.0))


def _smo_variant(name: str, description: str, *, dt: float = 1e-3, duration: float = 20.0,
                 switch: float = 0.0, **smo) -> Scenario:
    spec = replace(_SMO.controller, smo_switch=switch,
                   smo=replace(_SMO.controller.smo, **smo))
    return replace(_SMO, name=name, description=description, controller=spec,
                   sim=replace(_SMO.sim, dt=dt, duration=duration))


#: the SMO experiment's readings: the pinned one with the escape term, and the printed ones
#: (SPEC §2, §6), each at 1 ms and at 0.1 ms (10 s: the fine runs are 10× the samples)
SMO_READINGS = {
    "smo-escape": ("pinned reading with −K sgn(ŝ), K = 15, added to (28) (claim 6e)",
                   {"switch": 15.0}),
    "smo-printed-w": ("printed −W(ŝ − λ1o sgn ẽ) with v = −ψ sgn ẽ",
                      {"model_sign": -1.0}),
    "smo-printed-w-nov": ("printed −W(ŝ − λ1o sgn ẽ) without v (the first reading of 0.1)",
                          {"model_sign": -1.0, "compensation": "off"}),
    "smo-printed-v": ("pinned W with the printed v = +ψ sgn ẽ injected",
                      {"compensation": "printed"}),
}


def _smo_scenarios() -> dict[str, Scenario]:
    out = {}
    for name, (text, kw) in SMO_READINGS.items():
        out[name] = _smo_variant(name, f"SMO-ASMC, {text}, 1 ms", **kw)
        if name != "smo-escape":
            out[f"{name}-fine"] = _smo_variant(f"{name}-fine", f"SMO-ASMC, {text}, 0.1 ms, 10 s",
                                               dt=1e-4, duration=10.0, **kw)
    return out


PAPER_SCENARIOS: dict[str, Scenario] = {
    "fig1": _paper("fig1", "ASMC, true velocity, no noise, θ̂(0) = (0, 0)", _asmc()),
    "fig2": replace(_FIG3, name="fig2", description="The disturbance levels of Figs 3 and 5"),
    "fig3": _FIG3,
    "fig4": _paper("fig4", "AOFBSMC (linear observer, ε = 0.01), no noise", _aofbsmc()),
    "fig5": _paper("fig5", "AOFBSMC (linear observer, ε = 0.01) with noise", _aofbsmc(),
                   noise=PAPER_NOISE),
    "fig6": _paper("fig6", "AOFBSMC with the linear observer (9), H = 20, ε = 0.1",
                   _aofbsmc(observer=_OBS6)),
    "fig6-model-4": _paper("fig6-model-4", "AOFBSMC with the model-based observer (26), "
                           "θ̂_obs = θ − 4", _aofbsmc(observer=_OBS6, observer_model="model",
                                                     theta_observer=(6.0, 6.0))),
    "fig6-model-0": _paper("fig6-model-0", "AOFBSMC with the model-based observer (26), "
                           "θ̂_obs = θ", _aofbsmc(observer=_OBS6, observer_model="model",
                                                theta_observer=(10.0, 10.0))),
    **{f"fig{k}": replace(_SMO, name=f"fig{k}") for k in range(7, 12)},
    "smo-fine": replace(_SMO, name="smo-fine", description="SMO-ASMC, pinned reading, 0.1 ms, "
                        "10 s", sim=replace(_SMO.sim, dt=1e-4, duration=10.0)),
    **_smo_scenarios(),
    "eps-0.05": _paper("eps-0.05", "AOFBSMC with the paper's ε = 0.05, τ_max = 300 N·m",
                       _aofbsmc(observer=replace(_OBS, epsilon=0.05))),
    "eps-0.05-nolimit": _paper(
        "eps-0.05-nolimit", "AOFBSMC with the paper's ε = 0.05 and no torque limit",
        _aofbsmc(observer=replace(_OBS, epsilon=0.05), tau_max=float("inf"))),
    "eps-0.01": _paper("eps-0.01", "AOFBSMC with ε = 0.01 (the pinned value)", _aofbsmc()),
}

#: figure → the scenarios it draws
FIGURES: dict[str, tuple[str, ...]] = {
    "fig1": ("fig1",), "fig2": ("fig3",), "fig3": ("fig3",), "fig4": ("fig4",),
    "fig5": ("fig5",), "fig6": ("fig6", "fig6-model-4", "fig6-model-0"),
    **{f"fig{k}": ("fig7",) for k in range(7, 12)},
}
