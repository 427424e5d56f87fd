"""ofsmc on a real robot's interface: any controller of the registry as the 1 kHz torque loop
of a Franka arm (Panda, FR3) through libfranka (``pip install 'ofsmc[franka]'``), or of ofsmc's
own simulator of it for a dry run.

.. code-block:: python

    from ofsmc.franka import connect, franka_scenario, run_franka

    robot, model = connect("172.16.0.2")                 # the robot's URDF, its load, a link
    scn = franka_scenario(model, robot.read().q, controller="aofbsmc", duration=5.0)
    result = run_franka(scn, robot, model)              # moves to the start, then 1 kHz torque
    result.save("franka.npz")

See ``docs/franka.md`` ("On a real Franka") before pointing it at hardware.
"""

from __future__ import annotations

from pathlib import Path

from ofsmc.franka.backends import (
    REALTIME,
    FrankaState,
    LibfrankaRobot,
    SimulatedFranka,
    is_loopback,
)
from ofsmc.franka.franky import franky_sim, franky_sim_command
from ofsmc.franka.loop import (
    CYCLE,
    FRANKA_SETTINGS,
    FrankaConfig,
    StartMotion,
    TorqueShaper,
    check_reference,
    cycle_statistics,
    run_franka,
)
from ofsmc.franka.model import (
    EndEffector,
    FrankaModel,
    end_effector_urdf,
    franka_model,
    written_load,
)
from ofsmc.franka.protocol import fetch_robot_urdf

__all__ = ["CYCLE", "DEFAULT_AMPLITUDE", "FRANKA_SETTINGS", "REALTIME", "EndEffector",
           "FrankaConfig", "FrankaModel", "FrankaState", "LibfrankaRobot", "SimulatedFranka",
           "StartMotion", "TorqueShaper", "check_reference", "connect", "cycle_statistics",
           "end_effector_urdf", "fetch_robot_urdf", "franka_model", "franka_scenario",
           "franky_sim", "franky_sim_command", "is_loopback", "run_franka",
           "with_robot_reference"]

#: [rad] the default reference's amplitude on a robot (a simulation's per-robot default is
#: up to 0.5 rad on every joint at once: too much for a first run on hardware)
DEFAULT_AMPLITUDE = 0.2


def connect(host: str | None = None, *, urdf: str | Path | None = None, dry_run: bool = False,
            realtime: str = "auto", folder: Path | None = None, rotor: bool = False
            ) -> tuple[LibfrankaRobot | SimulatedFranka, FrankaModel]:
    """The robot to drive and its model.

    Args:
        host: the robot's IP address (or a protocol-level simulator's, e.g. franky-sim's
            ``127.0.0.1``). Its URDF (``GetRobotModel``), its end-effector load and its pose
            are read from it.
        urdf: a URDF file to use instead of the one the robot serves.
        dry_run: drive ofsmc's own simulator of the robot (:class:`SimulatedFranka`) instead:
            with a ``host``, on the robot's model, load and pose, without moving it; without
            one, on ``urdf`` (no load, starting mid-range).
        realtime: libfranka's real-time mode (:class:`LibfrankaRobot`).
        folder: where the model's file is written (default: ofsmc's cache).
        rotor: add each joint's reflected rotor inertia (the URDF's ``motor_inertia`` ×
            ``gear_ratio²``) to the model as armature (:func:`franka_model`).

    Raises:
        RobotInterfaceError: no robot at ``host``, or it serves no model (give ``urdf``).
        ConfigError: neither ``host`` nor (for a dry run) ``urdf``.
    """
    from ofsmc.errors import ConfigError

    if host is None and not (dry_run and urdf is not None):
        raise ConfigError("give the robot's address (--host IP), or --dry-run with --urdf "
                          "FILE for ofsmc's simulator of a robot not connected")
    text = source = None
    if urdf is not None:
        path = Path(urdf)
        try:
            text = path.read_text()
        except OSError as err:
            from ofsmc.errors import RobotLoadError

            raise RobotLoadError(f"cannot read the URDF {path}: {err}") from err
        source = str(path)
    if host is None:  # the load the file carries (an ofsmc-written model has one)
        load = written_load(text, source) or EndEffector()
        model = franka_model(text, load, source, folder=folder, rotor=rotor)
        return SimulatedFranka(model), model
    if text is None:
        text, source = fetch_robot_urdf(host), f"served by {host}"
    # a dry run only reads the robot: no control loop, so no real-time requirement by default
    real = LibfrankaRobot(host, "ignore" if dry_run and realtime == "auto" else realtime)
    state = real.read()
    load = EndEffector(mass=state.m_total, com=tuple(state.F_x_Ctotal),
                       inertia=tuple(state.I_total))
    model = franka_model(text, load, source, gravity=state.gravity, folder=folder,
                         rotor=rotor)
    if dry_run:
        real.close()
        return SimulatedFranka(model, q0=state.q), model
    return real, model


def franka_scenario(model: FrankaModel, q_now, *, controller: str = "aofbsmc",
                    duration: float | None = None, params: str | None = None):
    """The default scenario on the robot (the per-robot defaults of ``ofsmc run``, see
    :func:`ofsmc.scenarios.default_scenario`), its reference centred on the robot's present
    pose ``q_now`` [rad] with an amplitude of :data:`DEFAULT_AMPLITUDE`; settings the user
    gave (:func:`ofsmc.scenarios.override`) are applied to it by the caller."""
    from ofsmc.scenarios import default_scenario

    scn = default_scenario(str(model.urdf), controller, params=params)
    scn = with_robot_reference(scn, q_now)
    if duration is not None:
        from ofsmc.scenarios import override

        scn = override(scn, "sim.duration", float(duration))
    return scn


def with_robot_reference(scn, q_now):
    """``scn`` with the reference's offset at ``q_now`` and the amplitude
    :data:`DEFAULT_AMPLITUDE`, where the user did not set them."""
    from dataclasses import replace

    ref = scn.reference
    if ref.kind == "excitation":
        return scn
    if "reference.offset" not in scn.fixed and "reference" not in scn.fixed:
        ref = replace(ref, offset=tuple(float(x) for x in q_now))
    if "reference.amplitude" not in scn.fixed and "reference" not in scn.fixed:
        ref = replace(ref, amplitude=DEFAULT_AMPLITUDE)
    return replace(scn, reference=ref)
