"""Analysis of finished (or running) runs: learning curves and exploration heatmaps."""

from explab.analysis.heatmaps import plot_heatmap, plot_heatmaps
from explab.analysis.plots import group_runs, plot_curves

__all__ = ["group_runs", "plot_curves", "plot_heatmap", "plot_heatmaps"]
