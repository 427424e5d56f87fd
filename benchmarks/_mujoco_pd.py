"""The MuJoCo side of the benchmarks: the model ofsmc's MuJoCo plant builds from a URDF (the
same locked joints, no contacts) and the PD gains a plain MuJoCo loop runs with (scaled to
the effective inertia, the rule of ofsmc's defaults)."""

from __future__ import annotations

import numpy as np

_MODELS: dict = {}


def ofsmc_model(robot: str):
    """The MjModel of ``robot`` as :class:`ofsmc.sim.MujocoPlant` builds it (once per
    process; callers set its timestep and integrator)."""
    if robot not in _MODELS:
        from ofsmc.robot import load_robot
        from ofsmc.sim import MujocoPlant, PlantConfig

        _MODELS[robot] = MujocoPlant(load_robot(robot), PlantConfig(engine="mujoco"),
                                     1e-3).model
    return _MODELS[robot]


def pd_gains(model) -> tuple[np.ndarray, np.ndarray]:
    """``(k_p, k_d) = (100, 20) / diag(M⁻¹)`` at the model's reference pose."""
    import mujoco

    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    nv = model.nv
    full = np.zeros((nv, nv))
    try:
        mujoco.mj_fullM(model, data, full)
    except TypeError:  # MuJoCo ≥ 4: mj_fullM(m, dst, M)
        mujoco.mj_fullM(model, full, data.qM)
    m_eff = 1.0 / np.diag(np.linalg.inv(full))
    return 100.0 * m_eff, 20.0 * m_eff
