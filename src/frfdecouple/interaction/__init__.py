"""Interaction layer: interaction measures of a MIMO FRF per frequency and over a band.

Below ``decoupling``, which scores its candidates by these measures (see
:func:`criterion_values`).
"""

from ._blocks import block_interaction_bound, offblock_energy
from ._criterion import criterion_stats, criterion_values
from ._measures import (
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

__all__ = [
    "rga",
    "rga_number",
    "gershgorin_ratio",
    "interaction_bound",
    "offdiagonal_energy",
    "interaction_summary",
    "InteractionSummary",
    "MeasureStats",
    "MEASURES",
    "criterion_values",
    "criterion_stats",
    "block_interaction_bound",
    "offblock_energy",
]
