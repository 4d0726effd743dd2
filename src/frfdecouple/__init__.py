"""frfdecouple: static decoupling of MIMO systems from measured FRFs by tensor decomposition.

Conventions: ``H[out, in, freq]``; frequencies in Hz (``omega`` in rad/s only
where python-control wants it); real ``Ty`` ``(n_out, r)``, ``Tu``
``(r, n_in)``; the decoupled plant is ``pinv(Ty) H pinv(Tu)``.

The public API is the names in ``__all__``; everything else is private.
"""

from __future__ import annotations

from ._version import __version__

# -- data and I/O -------------------------------------------------------------
from ._errors import DecouplingWarning
from .data import FRF, estimate_frf, estimate_frf_periodic
from .io import export_transforms, load, load_transforms, save

# -- preprocessing ------------------------------------------------------------
from .preprocessing import Butterworth, weighting_strategies

# -- solver -------------------------------------------------------------------
from .solver import BTDResult, CPDResult, btd, cpd

# -- interaction measures -----------------------------------------------------
from .interaction import (
    InteractionSummary,
    MeasureStats,
    block_interaction_bound,
    gershgorin_ratio,
    interaction_bound,
    interaction_summary,
    offblock_energy,
    offdiagonal_energy,
    rga,
    rga_number,
)

# -- decoupling ---------------------------------------------------------------
from .decoupling import (
    BlockDecoupling,
    BlockDiagnostics,
    BlockSuggestion,
    Decoupling,
    Diagnostics,
    LoadedBlockDecoupling,
    LoadedDecoupling,
    SetStatistics,
    RobustResult,
    apply,
    apply_blocks,
    decouple,
    decouple_blocks,
    load_block_decoupling,
    load_decoupling,
    real_approximation,
    robust_decouple,
    static_decouple,
    suggest_blocks,
    svd_decouple,
)

# -- analysis -----------------------------------------------------------------
from .analysis import Comparison, ComparisonRow, CouplingExperiment, compare, coupling_experiment
from .analysis import (
    BandwidthScan,
    LoopCheck,
    LoopDesign,
    SISOController,
    check_loops,
    design_loops,
    max_certified_bandwidth,
)
from .analysis import (
    BatchItem,
    BatchResult,
    RobustSetsResult,
    SetComparison,
    SetDecoupling,
    compare_sets,
    decouple_many,
    decouple_sets,
    robust_decouple_sets,
)

# -- presentation -------------------------------------------------------------
from .presentation import (
    BodeMatrixPlot,
    InteractionMapPlot,
    InteractionPlot,
    plot_block_bode,
    plot_bode_matrix,
    plot_interaction,
    plot_interaction_map,
    render_report,
    report,
    write_report,
)
from .presentation import LoopsPlot, plot_loops
from .presentation import plot_sets

from . import examples  # noqa: E402  (subpackage with the bundled examples)

__all__ = [
    "__version__",
    "FRF",
    "estimate_frf",
    "estimate_frf_periodic",
    "load",
    "save",
    "load_decoupling",
    "LoadedDecoupling",
    "SetStatistics",
    "export_transforms",
    "load_transforms",
    "DecouplingWarning",
    "Butterworth",
    "weighting_strategies",
    "CPDResult",
    "cpd",
    "BTDResult",
    "btd",
    "BlockDecoupling",
    "BlockDiagnostics",
    "decouple_blocks",
    "apply_blocks",
    "BlockSuggestion",
    "suggest_blocks",
    "block_interaction_bound",
    "offblock_energy",
    "LoadedBlockDecoupling",
    "load_block_decoupling",
    "Decoupling",
    "Diagnostics",
    "apply",
    "decouple",
    "real_approximation",
    "static_decouple",
    "svd_decouple",
    "robust_decouple",
    "RobustResult",
    "rga",
    "rga_number",
    "gershgorin_ratio",
    "interaction_bound",
    "offdiagonal_energy",
    "interaction_summary",
    "InteractionSummary",
    "MeasureStats",
    "compare",
    "Comparison",
    "ComparisonRow",
    "coupling_experiment",
    "CouplingExperiment",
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
    "plot_sets",
    "BodeMatrixPlot",
    "plot_bode_matrix",
    "plot_interaction",
    "InteractionPlot",
    "plot_interaction_map",
    "InteractionMapPlot",
    "plot_block_bode",
    "plot_loops",
    "LoopsPlot",
    "report",
    "render_report",
    "write_report",
    "examples",
]
