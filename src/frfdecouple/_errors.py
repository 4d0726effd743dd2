"""Warning classes and small validation helpers shared by every layer."""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np

__all__ = ["DecouplingWarning", "warn"]


class DecouplingWarning(UserWarning):
    """A result was computed but deserves the user's attention.

    Issued for nearly proportional SISO channels (the CPD is then close to
    non-unique), a fit that did not converge, transforms so ill-conditioned
    that they amplify sensor noise or actuator effort, and decoupled plants
    that are less diagonally dominant than the raw plant.
    """


def warn(message: str, stacklevel: int = 3) -> None:
    """Issue ``message`` as a :class:`DecouplingWarning`."""
    warnings.warn(message, DecouplingWarning, stacklevel=stacklevel)


def as_float_array(value: Any, name: str) -> np.ndarray:
    """Convert ``value`` to a float64 array, raising ``TypeError`` naming ``name``."""
    try:
        arr = np.asarray(value)
    except Exception as exc:  # pragma: no cover - numpy raises many types
        raise TypeError(
            f"{name} must be array-like of numbers, got {type(value).__name__}"
        ) from exc
    if arr.dtype == object or not (
        np.issubdtype(arr.dtype, np.number) or np.issubdtype(arr.dtype, np.bool_)
    ):
        raise TypeError(f"{name} must be numeric, got an array of dtype {arr.dtype}")
    if np.iscomplexobj(arr):
        raise TypeError(f"{name} must be real, got a complex array")
    return arr.astype(np.float64, copy=False)


def as_complex_array(value: Any, name: str) -> np.ndarray:
    """Convert ``value`` to a complex128 array, raising ``TypeError`` naming ``name``."""
    try:
        arr = np.asarray(value)
    except Exception as exc:  # pragma: no cover
        raise TypeError(
            f"{name} must be array-like of numbers, got {type(value).__name__}"
        ) from exc
    if arr.dtype == object or not (
        np.issubdtype(arr.dtype, np.number) or np.issubdtype(arr.dtype, np.bool_)
    ):
        raise TypeError(f"{name} must be numeric, got an array of dtype {arr.dtype}")
    return arr.astype(np.complex128, copy=False)


def check_finite(arr: np.ndarray, name: str) -> None:
    """Raise ``ValueError`` when ``arr`` holds NaN or Inf, saying how many and where."""
    bad = ~np.isfinite(arr)
    if bad.any():
        first = tuple(int(i) for i in np.argwhere(bad)[0])
        raise ValueError(
            f"{name} contains {int(bad.sum())} non-finite value(s) (NaN or Inf), first at index "
            f"{first}; remove or interpolate them before use"
        )


def check_bool(value: Any, name: str) -> bool:
    """``value`` as a bool; ``TypeError`` naming ``name`` for anything but a (numpy) bool
    (``"no"`` or 1 would pass for true)."""
    if not isinstance(value, (bool, np.bool_)):
        raise TypeError(f"{name} must be True or False, got {value!r}")
    return bool(value)


def check_int(value: Any, name: str, *, minimum: int | None = None,
              maximum: int | None = None) -> int:
    """Validate an integer option (bool rejected) within ``[minimum, maximum]``."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise TypeError(f"{name} must be an integer, got {value!r} ({type(value).__name__})")
    value = int(value)
    if minimum is not None and value < minimum:
        raise ValueError(f"{name} must be >= {minimum}, got {value}")
    if maximum is not None and value > maximum:
        raise ValueError(f"{name} must be <= {maximum}, got {value}")
    return value


def check_real(value: Any, name: str, *, positive: bool = False,
               nonnegative: bool = False) -> float:
    """Validate a finite real scalar option."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise TypeError(f"{name} must be a real number, got {value!r} ({type(value).__name__})")
    value = float(value)
    if not np.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value}")
    if positive and value <= 0:
        raise ValueError(f"{name} must be > 0, got {value}")
    if nonnegative and value < 0:
        raise ValueError(f"{name} must be >= 0, got {value}")
    return value
