"""Decoupling layer: the tensor method, classical decouplers, the robust search, result types."""

from ._blocks import (
    BlockDecoupling,
    BlockDiagnostics,
    LoadedBlockDecoupling,
    apply_blocks,
    decouple_blocks,
    load_block_decoupling,
)
from ._candidates import SearchState
from ._classical import real_approximation, static_decouple, svd_decouple
from ._loaded import LoadedDecoupling, SetStatistics, load_decoupling
from ._result import COND_WARN, PROPORTIONAL_COS, Decoupling, Diagnostics, apply, normalise
from ._robust import DECOUPLE_OPTION_KEYS, IDENTITY_NOTE, robust_decouple
from ._robust_result import Candidate, RobustResult
from ._suggest import BLOCK_GAIN, BlockCandidate, BlockSuggestion, suggest_blocks
from ._tensor import SOLVERS, decouple, solver_options

__all__ = [
    "decouple",
    "SOLVERS",
    "solver_options",
    "Decoupling",
    "Diagnostics",
    "apply",
    "normalise",
    "COND_WARN",
    "PROPORTIONAL_COS",
    "real_approximation",
    "static_decouple",
    "svd_decouple",
    "robust_decouple",
    "RobustResult",
    "Candidate",
    "SearchState",
    "DECOUPLE_OPTION_KEYS",
    "IDENTITY_NOTE",
    "LoadedDecoupling",
    "SetStatistics",
    "load_decoupling",
    "decouple_blocks",
    "apply_blocks",
    "BlockDecoupling",
    "BlockDiagnostics",
    "LoadedBlockDecoupling",
    "load_block_decoupling",
    "suggest_blocks",
    "BlockSuggestion",
    "BlockCandidate",
    "BLOCK_GAIN",
]
