"""Solver layer: a generic real rank-r CPD and block term decomposition (no control engineering)."""

from ._als import weighted_sweep_bytes
from ._btd import BTDResult, btd
from ._cpd import CPDResult, blas_threads_for, cpd
from ._diagnostics import congruence, core_consistency, khatri_rao, reconstruct
from ._gn import DENSE_MAX_PARAMS, STRUCTURED_DENSE_MAX_PARAMS

__all__ = ["cpd", "CPDResult", "btd", "BTDResult", "blas_threads_for", "core_consistency",
           "congruence", "khatri_rao", "reconstruct", "DENSE_MAX_PARAMS",
           "STRUCTURED_DENSE_MAX_PARAMS", "weighted_sweep_bytes"]
