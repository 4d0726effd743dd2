"""Moved to :mod:`frfdecouple.interaction`; this module keeps the old import path working."""

from ..interaction._measures import *  # noqa: F403
from ..interaction._measures import (  # noqa: F401
    MEASURES,
    InteractionSummary,
    MeasureStats,
    _diag,
    _frf,
    _gershgorin,
    _interaction_bound,
    _offdiagonal_energy,
    _require_square,
    _zero_diag_message,
    gershgorin_ratio,
    interaction_bound,
    interaction_summary,
    offdiagonal_energy,
    rga,
    rga_number,
)
