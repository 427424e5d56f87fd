"""Rigid-body dynamics compiled from the loaded Pinocchio model (see :mod:`ofsmc.dynamics.tree`)."""

from ofsmc.dynamics.tree import CompiledTree, TreeUnsupported, compile_tree

__all__ = ["CompiledTree", "TreeUnsupported", "compile_tree"]
