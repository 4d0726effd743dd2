"""Data layer: the FRF container, FRF estimation from time records.

``_coerce_frf`` (an FRF or a python-control ``FrequencyResponseData`` to an
:class:`FRF`) and ``_check_band`` (a band in Hz checked against the data)
are the boundary checks every layer above uses; they are not part of the
user-facing API.
"""

from ._estimate import estimate_frf, estimate_frf_periodic
from ._frf import FRF
from ._frf import _check_band as _check_band
from ._frf import _coerce_frf as _coerce_frf

__all__ = ["FRF", "estimate_frf", "estimate_frf_periodic"]
