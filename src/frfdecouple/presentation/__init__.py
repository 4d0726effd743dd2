"""Presentation layer: plots and reports (matplotlib imported lazily)."""

from ._blocks import plot_block_bode
from ._bode import BodeMatrixPlot, plot_bode_matrix
from ._interaction_map import (
    INTERACTION_MAP_STATISTICS,
    InteractionMapPlot,
    interaction_map,
    plot_interaction_map,
)
from ._interaction_plot import INTERACTION_PLOT_MEASURES, InteractionPlot, plot_interaction
from ._loops_plot import LoopsPlot, plot_loops
from ._report import REPORT_BODE_MAX_CHANNELS, render_report, report, write_report
from ._sets_plot import plot_sets

__all__ = ["BodeMatrixPlot", "plot_bode_matrix", "InteractionPlot", "plot_interaction",
           "INTERACTION_PLOT_MEASURES", "render_report", "report", "write_report",
           "plot_block_bode", "LoopsPlot", "plot_loops", "plot_sets", "InteractionMapPlot",
           "plot_interaction_map", "interaction_map", "INTERACTION_MAP_STATISTICS",
           "REPORT_BODE_MAX_CHANNELS"]
