"""Analysis layer: the comparison of decouplers and the coupling experiment.

The interaction measures moved to :mod:`frfdecouple.interaction` (below the
decoupling layer, which scores by them); they stay importable from here.
"""

from ..interaction import (
    MEASURES,
    InteractionSummary,
    MeasureStats,
    gershgorin_ratio,
    interaction_bound,
    interaction_summary,
    offdiagonal_energy,
    rga,
    rga_number,
)
from ._compare import METHODS, Comparison, ComparisonRow, compare, register_method
from ._experiment import PAPER_L, PAPER_R, CouplingExperiment, coupling_experiment

__all__ = [
    "compare",
    "Comparison",
    "ComparisonRow",
    "METHODS",
    "register_method",
    "coupling_experiment",
    "CouplingExperiment",
    "PAPER_L",
    "PAPER_R",
    # the interaction measures, from frfdecouple.interaction
    "rga",
    "rga_number",
    "gershgorin_ratio",
    "interaction_bound",
    "offdiagonal_energy",
    "interaction_summary",
    "InteractionSummary",
    "MeasureStats",
    "MEASURES",
]
