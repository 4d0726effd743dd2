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
from ._batch import BatchItem, BatchResult, decouple_many
from ._compare import METHODS, Comparison, ComparisonRow, compare, register_method
from ._experiment import PAPER_L, PAPER_R, CouplingExperiment, coupling_experiment
from ._loops_check import LoopCheck, check_loops
from ._loops_design import LoopDesign, SISOController, design_loops
from ._loops_scan import BandwidthScan, max_certified_bandwidth
from ._sets import SetDecoupling, decouple_sets
from ._sets_search import RobustSetsResult, SetComparison, compare_sets, robust_decouple_sets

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
    "design_loops",
    "LoopDesign",
    "SISOController",
    "check_loops",
    "LoopCheck",
    "max_certified_bandwidth",
    "BandwidthScan",
    "decouple_sets",
    "SetDecoupling",
    "compare_sets",
    "SetComparison",
    "robust_decouple_sets",
    "RobustSetsResult",
    "decouple_many",
    "BatchResult",
    "BatchItem",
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
