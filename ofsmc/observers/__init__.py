"""Velocity observers: linear high-gain (9), model-based (26), sliding-mode (27), and
model-free differentiators (backward difference, Levant)."""

from ofsmc.observers.base import Observer, ReferenceSample
from ofsmc.observers.differentiators import BackwardDifference, LevantConfig, LevantDifferentiator
from ofsmc.observers.linear import (
    LinearObserver,
    LinearObserverConfig,
    ModelBasedObserver,
    discretize,
)
from ofsmc.observers.sliding_mode import SlidingModeObserver, SlidingModeObserverConfig

__all__ = [
    "BackwardDifference",
    "LevantConfig",
    "LevantDifferentiator",
    "LinearObserver",
    "LinearObserverConfig",
    "ModelBasedObserver",
    "Observer",
    "ReferenceSample",
    "SlidingModeObserver",
    "SlidingModeObserverConfig",
    "discretize",
]
