"""Presentation layer: plots and reports (matplotlib imported lazily)."""

from ._bode import BodeMatrixPlot, plot_bode_matrix
from ._interaction_plot import INTERACTION_PLOT_MEASURES, InteractionPlot, plot_interaction
from ._loops_plot import LoopsPlot, plot_loops
from ._report import render_report, report, write_report

__all__ = ["BodeMatrixPlot", "plot_bode_matrix", "InteractionPlot", "plot_interaction",
           "INTERACTION_PLOT_MEASURES", "render_report", "report", "write_report",
           "LoopsPlot", "plot_loops"]
