"""frfdecouple: static decoupling of MIMO systems from measured FRFs by tensor decomposition.

Conventions: ``H[out, in, freq]``; frequencies in Hz (``omega`` in rad/s only
where python-control wants it); real ``Ty`` ``(n_out, r)``, ``Tu``
``(r, n_in)``; the decoupled plant is ``pinv(Ty) H pinv(Tu)``.

The public API is the names in ``__all__``; everything else is private.
"""

from __future__ import annotations

__version__ = "0.1.0"

# -- data and I/O -------------------------------------------------------------
from ._errors import DecouplingWarning
from .data._frf import FRF
from .data._estimate import estimate_frf, estimate_frf_periodic
from .io._load import load, save
from .io._results import LoadedDecoupling, export_transforms, load_decoupling, load_transforms

# -- preprocessing ------------------------------------------------------------
from .preprocessing._weighting import Butterworth
from .preprocessing._strategies import weighting_strategies

# -- solver -------------------------------------------------------------------
from .solver._cpd import CPDResult, cpd

# -- decoupling ---------------------------------------------------------------
from .decoupling._result import Decoupling, Diagnostics, apply
from .decoupling._tensor import decouple
from .decoupling._classical import real_approximation, static_decouple, svd_decouple
from .decoupling._robust import RobustResult, robust_decouple

# -- analysis -----------------------------------------------------------------
from .analysis._interaction import (
    InteractionSummary,
    MeasureStats,
    gershgorin_ratio,
    interaction_bound,
    interaction_summary,
    offdiagonal_energy,
    rga,
    rga_number,
)
from .analysis._compare import Comparison, ComparisonRow, compare
from .analysis._experiment import CouplingExperiment, coupling_experiment
from .analysis._sets import SetDecoupling, decouple_sets
from .analysis._sets_search import (RobustSetsResult, SetComparison, compare_sets,
                                    robust_decouple_sets)
from .analysis._batch import BatchItem, BatchResult, decouple_many

# -- presentation -------------------------------------------------------------
from .presentation._bode import BodeMatrixPlot, plot_bode_matrix
from .presentation._interaction_plot import InteractionPlot, plot_interaction
from .presentation._sets_plot import plot_sets
from .presentation._report import render_report, report, write_report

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
    "export_transforms",
    "load_transforms",
    "DecouplingWarning",
    "Butterworth",
    "weighting_strategies",
    "CPDResult",
    "cpd",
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
    "report",
    "render_report",
    "write_report",
    "examples",
]
