"""Plots (matplotlib) and visual replay (meshcat)."""

from ofsmc.viz.plots import plot_run, save_figure

__all__ = ["plot_run", "save_figure"]
