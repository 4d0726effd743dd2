"""An interaction measure by name, per frequency: the criterion a decoupler is scored by."""

from __future__ import annotations

import warnings

import numpy as np

from ..data import FRF, _coerce_frf
from ._measures import (
    MEASURES,
    MeasureStats,
    _gershgorin,
    _interaction_bound,
    _offdiagonal_energy,
    _rho_stats,
    rga_number,
)

__all__ = ["criterion_values", "criterion_stats", "criterion_band_stats"]


def criterion_values(frf: FRF, criterion: str) -> np.ndarray:
    """Per-frequency values of a criterion on a square plant (the keys of ``MEASURES``).

    ``"gershgorin_row"`` / ``"gershgorin_column"`` are the worst row / column
    ratio at each frequency, as in :func:`frfdecouple.interaction_summary`.
    No warning is issued for a zero diagonal element (the value is ``inf``
    there) or a singular plant (the RGA number is NaN there).

    Examples
    --------
    >>> import numpy as np
    >>> from frfdecouple import FRF
    >>> from frfdecouple.interaction import criterion_values
    >>> G = np.array([[2.0, 0.5], [0.2, 1.0]])[:, :, None] * np.ones(3)
    >>> np.round(criterion_values(FRF([1.0, 2.0, 3.0], G), "gershgorin_row"), 3)
    array([0.25, 0.25, 0.25])
    """
    frf = _coerce_frf(frf)  # (an array raised AttributeError: 'ndarray' has no 'n_out')
    if criterion == "interaction_bound":
        return _interaction_bound(frf, quiet=True)
    if criterion == "gershgorin_row":
        return np.asarray(np.max(_gershgorin(frf, "row", quiet=True), axis=0))
    if criterion == "gershgorin_column":
        return np.asarray(np.max(_gershgorin(frf, "column", quiet=True), axis=0))
    if criterion == "offdiagonal_energy":
        return _offdiagonal_energy(frf, quiet=True)
    if criterion == "rga_number":
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return rga_number(frf)
    raise ValueError(f"criterion must be one of {list(MEASURES)}, got {criterion!r}")


def criterion_stats(values: np.ndarray) -> tuple[float, float]:
    """Median and 90th percentile of per-frequency criterion values (as ``MeasureStats``)."""
    s = MeasureStats.of(values)
    return s.median, s.p90



def criterion_band_stats(frf: FRF, criterion: str) -> tuple[float, float]:
    """``criterion_stats(criterion_values(frf, criterion))``, computed cheaply.

    For ``"interaction_bound"`` the exact Perron roots are computed only at the
    frequencies whose Collatz-Wielandt bounds can reach the median's or the 90th
    percentile's rank (the same two numbers); the other criteria are cheap already.

    Examples
    --------
    >>> import numpy as np
    >>> from frfdecouple import FRF
    >>> from frfdecouple.interaction import criterion_band_stats
    >>> G = np.array([[2.0, 0.5], [0.2, 1.0]])[:, :, None] * np.ones(3)
    >>> [round(v, 4) for v in criterion_band_stats(FRF([1.0, 2.0, 3.0], G), "interaction_bound")]
    [0.2236, 0.2236]
    """
    frf = _coerce_frf(frf)
    if criterion == "interaction_bound" and frf.n_out == frf.n_in:
        s, _ = _rho_stats(frf, tail=False)
        return s.median, s.p90
    return criterion_stats(criterion_values(frf, criterion))
