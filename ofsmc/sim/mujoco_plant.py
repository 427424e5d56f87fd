r"""MuJoCo as a second plant: the same arm integrated by another engine, with the effects the
controller's model leaves out (joint damping, rotor armature, friction loss).

The plant reads the robot's URDF with MuJoCo's own parser (``fusestatic="false"``, visuals and
collisions stripped, contacts off): the kinematic tree, joint types, axes and placements are
MuJoCo's reading of the file. Locked joints are welded at their positions (the body pose
composed with the joint's motion, the joint deleted), and every moving body's inertia is set to
the plant robot's (its truth: the URDF's, or ``with_theta``/payload/repaired values; the links
Pinocchio merged into a body carry zero mass in MuJoCo, their inertia being in the body's).
At build, with every extra effect off, MuJoCo's mass matrix and bias ``C(q, q̇)q̇ + g(q)`` are
compared with Pinocchio's at seeded states (relative 1e-9), and a difference names the first
joint whose row differs. Then the effects of :class:`PlantConfig` are switched on.

Integration: MuJoCo's RK4 (default) or its semi-implicit Euler (``SimConfig.integrator``) with
``dt / substeps`` per step, the torque in ``qfrc_applied`` held over the sample (zero-order
hold, as for the Pinocchio plant).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ofsmc._validation import FloatArray
from ofsmc.errors import ConfigError, PlantMismatchError
from ofsmc.robot.params import COULOMB_VELOCITY

__all__ = ["ENGINES", "MUJOCO_INTEGRATORS", "MujocoPlant", "PlantConfig", "PlantMismatchError",
           "mujoco_version"]

#: the integrators of :class:`~ofsmc.sim.SimConfig` MuJoCo has (its names)
MUJOCO_INTEGRATORS = {"rk4": "mjINT_RK4", "euler": "mjINT_EULER"}

ENGINES = ("pinocchio", "mujoco")
#: principal moments below this [kg·m²] are raised to it in MuJoCo, which refuses massless
#: inertia (the paper's point masses); 1e-12 changes M by ~1e-13 relative
INERTIA_FLOOR = 1e-12
#: the build check's tolerance (relative, Frobenius norms)
AGREEMENT = 1e-9

_INSTALL = ("plant 'mujoco' needs MuJoCo, an optional extra: pip install 'ofsmc[mujoco]' "
            "(or pip install mujoco)")


def _import_mujoco():
    try:
        import mujoco
    except ImportError as err:
        raise ConfigError(_INSTALL) from err
    return mujoco


def mujoco_version() -> str | None:
    """MuJoCo's version, or ``None`` when it is not installed."""
    try:
        import mujoco
    except ImportError:
        return None
    return str(mujoco.__version__)


EffectValue = float | tuple[float, ...] | str


@dataclass(frozen=True)
class PlantConfig:
    """Which engine integrates the arm, and what it adds to the robot's model.

    Attributes:
        engine: ``"pinocchio"`` (``pin.aba``, or the fused loop's compiled tree) or
            ``"mujoco"``.
        damping: viscous joint damping [N·m·s/rad]: a scalar, one value per joint, or
            ``"urdf"`` (the URDF's ``<dynamics damping>``). MuJoCo only.
        armature: rotor inertia added to each joint's diagonal of M [kg·m²] (scalar or per
            joint). MuJoCo only.
        frictionloss: MuJoCo's dry joint friction [N·m] (scalar, per joint or ``"urdf"``:
            ``<dynamics friction>``). MuJoCo only.
    """

    engine: str = "pinocchio"
    damping: EffectValue = 0.0
    armature: float | tuple[float, ...] = 0.0
    frictionloss: EffectValue = 0.0

    def __post_init__(self) -> None:
        if self.engine not in ENGINES:
            raise ConfigError(f"plant engine {self.engine!r} is unknown; expected one of "
                              f"{', '.join(ENGINES)}")
        for name in ("damping", "armature", "frictionloss"):
            value = getattr(self, name)
            if isinstance(value, str):
                if value != "urdf" or name == "armature":
                    allowed = "a value ≥ 0 per joint" + ("" if name == "armature"
                                                        else " or 'urdf'")
                    raise ConfigError(f"plant.{name}={value!r}: expected {allowed}")
                continue
            arr = np.asarray(value, dtype=float)
            if arr.ndim > 1 or not np.all(np.isfinite(arr)) or np.any(arr < 0):
                raise ConfigError(f"plant.{name}={value!r}: expected finite values ≥ 0 (a "
                                  "scalar or one per joint)")
        if self.engine == "pinocchio" and self.has_effects:
            raise ConfigError(
                "plant.damping/armature/frictionloss are MuJoCo's effects: use engine='mujoco' "
                "(the Pinocchio plant applies the robot's own friction with --friction)")

    @property
    def has_effects(self) -> bool:
        return any(isinstance(v, str) or np.any(np.asarray(v, dtype=float) != 0)
                   for v in (self.damping, self.armature, self.frictionloss))

    def effects(self, robot) -> dict[str, FloatArray]:
        """Per-joint ``damping``, ``armature``, ``frictionloss`` for ``robot``."""
        from ofsmc._validation import broadcast_vector

        out = {}
        for name, field in (("damping", "damping"), ("armature", None),
                            ("frictionloss", "friction")):
            value = getattr(self, name)
            if isinstance(value, str):  # "urdf": Pinocchio read the file's <dynamics>
                out[name] = np.asarray(getattr(robot.model, field), dtype=float).copy()
            else:
                out[name] = broadcast_vector(f"plant.{name}", value, robot.nv)
        return out

    def as_dict(self) -> dict[str, Any]:
        return {"engine": self.engine, "damping": _plain(self.damping),
                "armature": _plain(self.armature), "frictionloss": _plain(self.frictionloss)}


def _plain(value):
    return value if isinstance(value, str | float | int) else [float(x) for x in value]


def as_plant_config(plant) -> PlantConfig:
    """``None``, an engine name or a :class:`PlantConfig` as a :class:`PlantConfig`."""
    if plant is None:
        return PlantConfig()
    if isinstance(plant, str):
        return PlantConfig(engine=plant)
    if isinstance(plant, PlantConfig):
        return plant
    raise ConfigError(f"plant={plant!r}: expected 'pinocchio', 'mujoco' or a PlantConfig")


def joint_friction(robot) -> tuple[FloatArray, FloatArray]:
    """``(F_v, F_c)`` per joint that a plant applies for ``robot``: its ``<dynamics>`` (or
    ``with_theta``'s) values when it was loaded with the friction terms, else zeros (as the
    Pinocchio plant, :class:`~ofsmc.sim.Plant`)."""
    if not robot.parameterization.has_friction:
        return np.zeros(robot.nv), np.zeros(robot.nv)
    return (np.asarray(robot.model.damping, dtype=float).copy(),
            np.asarray(robot.model.friction, dtype=float).copy())


def _strip(text: str) -> str:
    """The URDF as MuJoCo reads it here: comments, visuals, collisions and any ``<mujoco>``
    block removed (by the XML tree, not by pattern: a commented-out ``<visual>`` is a
    comment), our compiler options added."""
    import xml.etree.ElementTree as ET

    try:
        root = ET.fromstring(text.encode())
    except ET.ParseError as err:
        raise PlantMismatchError(f"MuJoCo's reading: the URDF is not well-formed XML ({err})"
                                 ) from None
    for parent in list(root.iter()):
        for child in list(parent):
            if child.tag in ("visual", "collision", "mujoco"):
                parent.remove(child)
    ET.SubElement(root, "mujoco").append(ET.Element("compiler", {
        "discardvisual": "true", "fusestatic": "false", "balanceinertia": "false",
        "inertiafromgeom": "false"}))
    return ET.tostring(root, encoding="unicode")


class MujocoPlant:
    """The robot integrated by MuJoCo (see the module's description).

    Args:
        robot: the plant robot (its inertias are the truth MuJoCo gets).
        config: :class:`PlantConfig` with ``engine="mujoco"``.
        dt: control period [s]; substeps: MuJoCo steps per sample (timestep ``dt/substeps``).
        integrator: ``"rk4"`` (default) or ``"euler"`` (MuJoCo's semi-implicit Euler, with
            its damping implicit); :data:`~ofsmc.sim.mujoco_plant.MUJOCO_INTEGRATORS`.

    Raises:
        ConfigError: MuJoCo is not installed, or it has no such integrator (``"rk2"``).
        PlantMismatchError: MuJoCo's M or bias differs from Pinocchio's at the check.
    """

    engine = "mujoco"

    def __init__(self, robot, config: PlantConfig, dt: float, substeps: int = 1,
                 integrator: str = "rk4") -> None:
        if integrator not in MUJOCO_INTEGRATORS:
            raise ConfigError(f"integrator={integrator!r}: the MuJoCo plant integrates with "
                              f"{' or '.join(MUJOCO_INTEGRATORS)} (MuJoCo has no "
                              f"{integrator}); use the Pinocchio plant for it")
        mujoco = _import_mujoco()
        self.integrator = integrator
        self._mj = mujoco
        self.robot = robot
        self.nv = robot.nv
        self.config = config
        self.dt, self.substeps = float(dt), int(substeps)
        try:
            spec = mujoco.MjSpec.from_string(_strip(Path(robot.source.urdf).read_text()))
        except ValueError as err:
            raise PlantMismatchError(f"MuJoCo cannot read {robot.source.urdf}: {err}") from None
        self._weld_locked(spec)
        self.inertia_floored = self._set_inertias(spec)
        spec.option.gravity = np.asarray(robot.model.gravity.linear, dtype=float)
        spec.option.integrator = getattr(mujoco.mjtIntegrator,
                                         MUJOCO_INTEGRATORS[integrator])
        spec.option.timestep = self.dt / self.substeps
        spec.option.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
        arm0 = np.asarray(robot.model.armature, dtype=float)  # part of the truth
        for name in robot.joint_names:
            j = spec.joint(name)
            j.limited = mujoco.mjtLimited.mjLIMITED_FALSE  # the Pinocchio plant has no stops
            j.damping = np.zeros_like(np.atleast_1d(j.damping))
            j.frictionloss = 0.0
            j.armature = 0.0
        self._spec = spec
        model = spec.compile()
        ids = [model.joint(name).id for name in robot.joint_names]
        self._qadr = np.array([model.jnt_qposadr[i] for i in ids])
        self._dadr = np.array([model.jnt_dofadr[i] for i in ids])
        if model.nv != self.nv:
            raise PlantMismatchError(f"MuJoCo reads {model.nv} moving joints in "
                                     f"{robot.source.urdf}, Pinocchio {self.nv}")
        for k, d in enumerate(self._dadr):
            model.dof_armature[d] = arm0[k]
        self.model, self.data = model, mujoco.MjData(model)
        self.agreement = self._check()
        fx = config.effects(robot)
        # the robot's own joint friction (loaded with friction=True: the controller's θ has
        # it), as the Pinocchio plant applies it: F_v q̇ as MuJoCo's damping (a passive force
        # of every RK4 stage, like the Pinocchio plant's), F_c tanh(q̇/0.01) by the passive
        # callback (MuJoCo's frictionloss is another law)
        viscous, coulomb = joint_friction(robot)
        if (np.any(viscous) or np.any(coulomb)) and (np.any(fx["damping"])
                                                     or np.any(fx["frictionloss"])):
            raise ConfigError(
                "the robot's joint friction (--friction) and plant.damping/plant.frictionloss "
                "would both act on the MuJoCo plant: give one (--friction applies the URDF's "
                "<dynamics> as the Pinocchio plant does)")
        fx["damping"] = fx["damping"] + viscous
        fx["coulomb"] = coulomb
        self.effects = fx
        self._coulomb = coulomb if np.any(coulomb) else None
        for k, d in enumerate(self._dadr):
            model.dof_damping[d] = fx["damping"][k]
            model.dof_armature[d] = arm0[k] + fx["armature"][k]
            model.dof_frictionloss[d] = fx["frictionloss"][k]

    # -------------------------------------------------------------------------------- build
    def _weld_locked(self, spec) -> None:
        mujoco = self._mj
        locked = set(self.robot.locked)
        for eq in list(spec.equalities):  # a <mimic> of a locked joint: locked with it
            if eq.name1 in locked or eq.name2 in locked:
                spec.delete(eq)
        for name, value in self.robot.locked.items():
            j = spec.joint(name)
            if j is None:
                raise PlantMismatchError(f"MuJoCo does not read the locked joint {name!r}")
            body = j.parent
            qb = np.asarray(body.quat, dtype=float)
            pb = np.asarray(body.pos, dtype=float)
            axis = np.asarray(j.axis, dtype=float)
            axis = axis / np.linalg.norm(axis)
            jp = np.asarray(j.pos, dtype=float)
            rot_b = np.empty(9)
            mujoco.mju_quat2Mat(rot_b, qb)
            rot_b = rot_b.reshape(3, 3)
            if j.type == mujoco.mjtJoint.mjJNT_SLIDE:
                body.pos = pb + rot_b @ (axis * float(value))
            elif j.type == mujoco.mjtJoint.mjJNT_HINGE:
                qj = np.empty(4)
                mujoco.mju_axisAngle2Quat(qj, axis, float(value))
                rj = np.empty(9)
                mujoco.mju_quat2Mat(rj, qj)
                qn = np.empty(4)
                mujoco.mju_mulQuat(qn, qb, qj)
                body.quat = qn
                body.pos = pb + rot_b @ (jp - rj.reshape(3, 3) @ jp)
            else:
                raise PlantMismatchError(f"locked joint {name!r}: MuJoCo joint type {j.type} "
                                         "cannot be welded here")
            spec.delete(j)

    def _set_inertias(self, spec) -> list[str]:
        """Each moving body gets the plant robot's inertia; the links merged into it, none."""
        robot = self.robot
        model = robot.model
        owner = {name: k + 1 for k, name in enumerate(robot.joint_names)}
        floored = []
        for body in spec.bodies:
            if body.name == "world":
                continue
            joints = [j.name for j in body.joints]
            if joints and joints[0] in owner:
                inertia = model.inertias[owner[joints[0]]]
                rot = np.array(inertia.inertia, dtype=float)
                low = np.linalg.eigvalsh(rot).min()
                if low < INERTIA_FLOOR:
                    rot = rot + (INERTIA_FLOOR - min(low, 0.0)) * np.eye(3)
                    floored.append(body.name)
                body.mass = float(inertia.mass)
                body.ipos = np.asarray(inertia.lever, dtype=float)
                # Pinocchio's rotational inertia is about the COM in the body's frame: no
                # rotated principal frame (the URDF's <inertial rpy> is in `rot` already)
                body.iquat = [1.0, 0.0, 0.0, 0.0]
                body.fullinertia = [rot[0, 0], rot[1, 1], rot[2, 2], rot[0, 1], rot[0, 2],
                                    rot[1, 2]]
            else:
                body.mass = 0.0
                body.ipos = np.zeros(3)
                body.inertia = np.zeros(3)
                body.iquat = [1.0, 0.0, 0.0, 0.0]
                body.fullinertia = [np.nan] * 6  # unset: the diagonal form above
            body.explicitinertial = True
        return floored

    def _check(self, states: int = 5, seed: int = 0) -> dict[str, float]:
        """M and C q̇ + g against Pinocchio at seeded states; the worst relative errors."""
        import pinocchio as pin

        robot, mujoco = self.robot, self._mj
        rng = np.random.default_rng(seed)
        worst_m = worst_b = 0.0
        full = np.zeros((self.nv, self.nv))
        for _ in range(states):
            q = robot.random_configuration(rng)
            v = rng.standard_normal(self.nv)
            self._set_state(q, v)
            mujoco.mj_forward(self.model, self.data)
            mujoco.mj_fullM(self.model, self.data, full)
            m_mj = full[np.ix_(self._dadr, self._dadr)]
            b_mj = self.data.qfrc_bias[self._dadr]
            m_pin = robot.mass_matrix(q)
            b_pin = pin.rnea(robot.model, robot.data, robot.configuration(q), v,
                             np.zeros(self.nv))
            em = np.linalg.norm(m_mj - m_pin) / np.linalg.norm(m_pin)
            # relative to the bias, or (where it nearly vanishes: an axis along gravity, a
            # state near rest) to what its terms are made of, ‖M‖ (1 + ‖q̇‖²) — rounding
            # noise of a vanishing bias is no mismatch
            scale = max(np.linalg.norm(b_pin), np.linalg.norm(m_pin) * (1.0 + v @ v))
            eb = np.linalg.norm(b_mj - b_pin) / scale
            if em > AGREEMENT or eb > AGREEMENT:
                raise PlantMismatchError(
                    f"{robot.name}: MuJoCo's reading of {robot.source.urdf} differs from "
                    f"Pinocchio's at q={np.array2string(q, precision=3)}: mass matrix "
                    f"{em:.2e}, bias {eb:.2e} relative (tolerance {AGREEMENT:g}); "
                    + self._locate(q))
            worst_m, worst_b = max(worst_m, em), max(worst_b, eb)
        return {"mass_matrix": worst_m, "bias": worst_b}

    def _locate(self, q: FloatArray) -> str:
        """Where the two readings part, at ``q`` (MuJoCo's state already set there): the first
        joint, in chain order, whose world axis or anchor differs, else the first body whose
        mass or centre of mass does."""
        import pinocchio as pin

        robot, model, data = self.robot, self.model, self.data
        pm, pd = robot.model, robot.data
        qp = robot.configuration(q)
        pin.computeJointJacobians(pm, pd, qp)
        pin.updateFramePlacements(pm, pd)
        jac = pin.getJointJacobian  # world frame, columns of the joints' motion
        for name in robot.joint_names:
            jid = pm.getJointId(name)
            full = np.asarray(jac(pm, pd, jid, pin.ReferenceFrame.WORLD)).reshape(6, -1)
            col = full[:, pm.joints[jid].idx_v]  # (a 1-DoF model's 6×1 comes back flat)
            ang, lin = col[3:], col[:3]
            axis_pin = ang if np.linalg.norm(ang) > 0.5 else lin
            mj = model.joint(name).id
            axis_mj = data.xaxis[mj]
            anchor_pin = pd.oMi[jid].translation
            anchor_mj = data.xanchor[mj]
            if np.linalg.norm(axis_pin - axis_mj) > 1e-9 or \
                    np.linalg.norm(anchor_pin - anchor_mj) > 1e-9:
                return (f"the first joint that differs is {name!r}: world axis "
                        f"{np.array2string(axis_mj, precision=4)} in MuJoCo, "
                        f"{np.array2string(axis_pin, precision=4)} in Pinocchio; anchor "
                        f"{np.array2string(anchor_mj, precision=4)} vs "
                        f"{np.array2string(anchor_pin, precision=4)} m")
        for name in robot.joint_names:
            jid = pm.getJointId(name)
            body = model.jnt_bodyid[model.joint(name).id]
            inertia = pm.inertias[jid]
            com_pin = pd.oMi[jid].act(inertia.lever)
            if abs(model.body_mass[body] - inertia.mass) > 1e-9 * inertia.mass or \
                    np.linalg.norm(data.xipos[body] - com_pin) > 1e-9:
                return (f"the first body that differs is {model.body(body).name!r} (joint "
                        f"{name!r}): mass {model.body_mass[body]:.6g} vs {inertia.mass:.6g} kg")
        return "joints and bodies agree one by one: check the gravity and the inertias"

    # -------------------------------------------------------------------------------- run
    def _set_state(self, q: FloatArray, v: FloatArray) -> None:
        self.data.qpos[self._qadr] = q
        self.data.qvel[self._dadr] = v

    def advance(self, q: FloatArray, v: FloatArray, tau: FloatArray, dt: float,
                substeps: int) -> tuple[FloatArray, FloatArray]:
        """The state after one sample of ``dt`` with ``tau`` held (``substeps`` MuJoCo
        steps)."""
        data, model, step = self.data, self.model, self._mj.mj_step
        self._set_state(q, v)
        data.qfrc_applied[self._dadr] = tau
        if self._coulomb is None:
            for _ in range(substeps):
                step(model, data)
        else:
            mujoco = self._mj
            dadr, fc = self._dadr, self._coulomb

            def coulomb(m, d) -> None:  # every stage: − F_c tanh(q̇ / 0.01)
                d.qfrc_passive[dadr] -= fc * np.tanh(d.qvel[dadr] / COULOMB_VELOCITY)

            previous = mujoco.get_mjcb_passive()
            mujoco.set_mjcb_passive(coulomb)
            try:
                for _ in range(substeps):
                    step(model, data)
            finally:
                mujoco.set_mjcb_passive(previous)
        return data.qpos[self._qadr].copy(), data.qvel[self._dadr].copy()

    def describe(self) -> dict[str, Any]:
        """What the result files record of this plant."""
        return {"engine": "mujoco", "version": mujoco_version(),
                "integrator": {"rk4": "RK4", "euler": "semi-implicit Euler"}[self.integrator],
                "timestep": self.model.opt.timestep,
                "effects": {k: [float(x) for x in v] for k, v in self.effects.items()},
                "config": self.config.as_dict(),
                "agreement": self.agreement, "inertia_floored": self.inertia_floored}
