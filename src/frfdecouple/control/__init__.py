"""Control layer: SISO loop design and the stability certificate on arrays.

Between :mod:`~frfdecouple.interaction` and :mod:`~frfdecouple.decoupling`:
it knows nothing of decoupling objects, so the robust search can score
candidates by their loops (``criterion="loops"``) and the analysis layer's
:func:`~frfdecouple.design_loops` / :func:`~frfdecouple.check_loops` call it.
"""

from ._certificate import (
    CERTIFICATE_ROUNDING,
    LoopsScore,
    certificate_high_closure,
    certificate_low_closure,
    certificate_radius,
    dc_rise,
    interaction_rises_below,
    loops_score,
)
from ._nyquist import (
    LOW_SLOPE_TOL,
    MAX_LOOP_PHASE_STEP_DEG,
    MAX_PHASE_STEP_DEG,
    UNRESOLVED_LOOP_FLOOR,
    Winding,
    first_order_low,
    high_slope,
    low_slope,
    mu_upper_bound,
    octave_index,
    siso_windings,
    spectral_radius,
    unresolved_loop,
    winding,
)
from ._siso import (
    COHERENCE_MIN,
    CROSSOVER_TOL,
    DC_ZERO_SLOPE,
    INTEGRATOR_FRACTION,
    ROLLOFF_CHOICES,
    ROLLOFF_FACTOR,
    ChannelDesigns,
    SISOController,
    _bandwidths,  # noqa: F401 (for design_loops)
    _check_design_args,  # noqa: F401
    _zoh_delay,  # noqa: F401
    check_loops_bandwidth,
    design_channels,
    trusted_bins,
)

__all__ = [
    "CERTIFICATE_ROUNDING",
    "COHERENCE_MIN",
    "CROSSOVER_TOL",
    "DC_ZERO_SLOPE",
    "INTEGRATOR_FRACTION",
    "LOW_SLOPE_TOL",
    "MAX_LOOP_PHASE_STEP_DEG",
    "MAX_PHASE_STEP_DEG",
    "ROLLOFF_CHOICES",
    "ROLLOFF_FACTOR",
    "UNRESOLVED_LOOP_FLOOR",
    "ChannelDesigns",
    "LoopsScore",
    "SISOController",
    "Winding",
    "certificate_high_closure",
    "certificate_low_closure",
    "certificate_radius",
    "check_loops_bandwidth",
    "dc_rise",
    "design_channels",
    "first_order_low",
    "high_slope",
    "interaction_rises_below",
    "loops_score",
    "low_slope",
    "mu_upper_bound",
    "octave_index",
    "siso_windings",
    "spectral_radius",
    "trusted_bins",
    "unresolved_loop",
    "winding",
]
