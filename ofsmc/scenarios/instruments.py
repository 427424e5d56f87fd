"""The instruments of IDIM-IV (:func:`ofsmc.ident.identify` with ``method="iv"``): a logged
run's experiment simulated again on a plant with the current estimate.

A result file records its scenario (reference, controller and its gains, torque limits,
initial state, period, duration); ``closed_loop_instruments`` rebuilds it, replaces the
plant by the estimate (a Pinocchio plant with the estimate's inertias, friction and armature),
switches the noise off, and returns the simulated positions and torques on the log's times. The
regressor built from them is correlated with the measured one and not with its noise — what IV
needs (Janot, Vandanjon & Gautier, IEEE TCST 2014).
"""

from __future__ import annotations

import dataclasses

from ofsmc.errors import ConfigError, IdentificationError
from ofsmc.ident.logs import Log
from ofsmc.scenarios.base import Scenario, build
from ofsmc.sim import NoiseConfig, simulate

__all__ = ["closed_loop_instruments"]


def closed_loop_instruments():
    """``instruments(log, plant) → Log``: ``log``'s scenario simulated on ``plant`` (a
    :class:`~ofsmc.robot.Robot` with the current estimate) without noise.

    Raises (when called):
        IdentificationError: the log is a CSV (it records no experiment to re-run), its
            scenario cannot be rebuilt, or the simulated loop diverges or ends early.
    """

    def instruments(log: Log, plant) -> Log:
        scenario = (log.meta or {}).get("scenario")
        if not isinstance(scenario, dict):
            raise IdentificationError(
                f"{log.path}: IV simulates the run's closed loop again, and this log records "
                "no experiment (a CSV, or a result written without its scenario): identify it "
                "with method 'ls', or log the run with ofsmc run")
        try:
            scn = Scenario.from_dict(scenario)
            scn = dataclasses.replace(
                scn, plant=dataclasses.replace(scn.plant, engine="pinocchio", damping=0.0,
                                               armature=0.0, frictionloss=0.0),
                sim=dataclasses.replace(scn.sim, noise=NoiseConfig()))
            _, controller, sim = build(scn)
        except ConfigError as err:
            raise IdentificationError(f"{log.path}: its scenario cannot be rebuilt for IV "
                                      f"({err})") from None
        res = simulate(plant, controller, sim)
        t = res.signals["t"]
        if res.status != "ok" or t.size != log.t.size:
            raise IdentificationError(
                f"{log.path}: the closed loop simulated with the current estimate "
                f"{res.status} at t = {res.t_end:.4g} s ({res.message or 'ended early'}): the "
                "estimate is too far from the arm for instruments; identify with method 'ls'")
        return Log(f"{log.path} (simulated)", t, res.signals["q"], res.signals["tau"], None)

    return instruments
