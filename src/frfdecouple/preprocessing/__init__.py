"""Preprocessing layer: integrator removal, frequency weighting, stacking, residual-weighting
strategies and channel equilibration."""

from ._equilibrate import equilibrate
from ._strategies import (
    STRATEGIES,
    applicable_strategies,
    slice_weighting,
    strategy_weights,
    weighting_strategies,
)
from ._weighting import (
    Butterworth,
    frequency_weight,
    integrator_factor,
    stack_real_imag,
    unstack_real_imag,
)

__all__ = [
    "Butterworth",
    "frequency_weight",
    "integrator_factor",
    "stack_real_imag",
    "unstack_real_imag",
    "weighting_strategies",
    "applicable_strategies",
    "strategy_weights",
    "slice_weighting",
    "STRATEGIES",
    "equilibrate",
]
