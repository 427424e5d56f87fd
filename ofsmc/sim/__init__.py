"""Closed-loop simulation, measurement and actuation models, results and metrics."""

from ofsmc.sim.actuation import ActuatorConfig, DisturbanceConfig
from ofsmc.sim.loop import Plant, SimConfig, simulate, simulate_many
from ofsmc.sim.metrics import compute_metrics
from ofsmc.sim.mujoco_plant import ENGINES, MujocoPlant, PlantConfig, PlantMismatchError
from ofsmc.sim.result import Result, load_result
from ofsmc.sim.sensors import NoiseConfig, Sensor

__all__ = ["ENGINES", "ActuatorConfig", "DisturbanceConfig", "MujocoPlant", "NoiseConfig",
           "Plant", "PlantConfig", "PlantMismatchError", "Result", "Sensor", "SimConfig",
           "compute_metrics", "load_result", "simulate", "simulate_many"]
