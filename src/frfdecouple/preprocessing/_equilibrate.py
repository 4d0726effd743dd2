"""Channel equilibration: diagonal scalings that make a plant independent of its channels' units."""

from __future__ import annotations

from typing import Any

import numpy as np

from .._errors import check_finite
from .._scaling import pow2_unit

__all__ = ["equilibrate"]

#: Root mean squares of magnitudes in ``(_RMS_SAFE_MIN, _RMS_SAFE_MAX)`` (or 0) come from
#: squares that neither overflow nor reach the subnormal range; others are recomputed
#: scaled (:func:`equilibrate`).
#: (float64 scalars: a Python float was cast to the dtype of float32 or float16 data, which
#: overflowed with a RuntimeWarning)
_RMS_SAFE_MIN = np.float64(2.0**-500)
_RMS_SAFE_MAX = np.float64(2.0**500)


def equilibrate(H: Any) -> tuple[np.ndarray, np.ndarray]:
    """Diagonal scalings ``(d_out, d_in)`` making ``log`` RMS magnitudes balanced.

    With ``M_ij`` the RMS of ``|H_ij|`` over the last axis, ``a = log d_out``
    and ``b = log d_in`` are the minimum-norm least-squares solution of
    ``log M_ij + a_i + b_j = 0`` over the non-zero entries. The equilibrated
    plant ``diag(d_out) H diag(d_in)`` is then the same (to rounding) for ``H``
    and for ``S1 H S2`` with any positive diagonal ``S1``, ``S2`` (the additive
    log-model absorbs them exactly). The scalings are not rounded to powers of
    two.

    Parameters
    ----------
    H : ndarray, shape (n_out, n_in, n_freq)
        The plant, frequency last (complex or real).

    Returns
    -------
    d_out : ndarray, shape (n_out,)
    d_in : ndarray, shape (n_in,)
        Positive scalings (ones for an all-zero plant).

    Raises
    ------
    TypeError
        For ``H`` that is not numeric.
    ValueError
        For ``H`` that is not 3-D, has an empty axis, holds NaN/Inf or an entry whose
        magnitude exceeds the float range, or whose balancing scalings are no floats
        (entries some 600 decades apart).

    Examples
    --------
    >>> import numpy as np
    >>> from frfdecouple.preprocessing import equilibrate
    >>> H = np.array([[1.0, 100.0], [0.01, 1.0]])[:, :, None] * np.ones(4)
    >>> d_out, d_in = equilibrate(H)
    >>> np.round(np.abs(d_out[:, None] * H[:, :, 0] * d_in[None, :]), 6)
    array([[1., 1.],
           [1., 1.]])
    """
    H = _checked_plant(H)
    n_out, n_in = H.shape[:2]
    mag = np.abs(H)
    with np.errstate(over="ignore", under="ignore"):
        M = np.sqrt(np.mean(mag**2, axis=2))
    low = ~(M > _RMS_SAFE_MIN)  # small, or 0 (an all-zero entry is 0 either way)
    if not np.all(M < _RMS_SAFE_MAX) or (low.any() and np.any(mag[low])):
        # squares beyond the float range (|H| above about 1e154, or below 1e-151 where they
        # lose digits or vanish): each entry's RMS over an exact power of two near its
        # largest magnitude (exact scaling: the same value the squares would give)
        if not np.all(np.isfinite(mag)):
            # finite parts, infinite modulus (both parts near 1.7e308): NaN scalings and an
            # "invalid value" RuntimeWarning followed
            i, j, k = (int(v) for v in np.argwhere(~np.isfinite(mag))[0])
            raise ValueError(
                f"H[{i}, {j}, {k}] = {H[i, j, k]!r} has a magnitude beyond the float range "
                "(above 1.8e308); scale H down before use"
            )
        unit = pow2_unit(mag.astype(np.float64, copy=False), axis=2)  # (exp2 of float32)
        M = np.sqrt(np.mean((mag / unit[:, :, None]) ** 2, axis=2)) * unit
    pos = np.argwhere(M > 0)
    if pos.size == 0:
        return np.ones(n_out), np.ones(n_in)
    D = np.zeros((len(pos), n_out + n_in))
    D[np.arange(len(pos)), pos[:, 0]] = 1.0
    D[np.arange(len(pos)), n_out + pos[:, 1]] = 1.0
    y = -np.log(M[pos[:, 0], pos[:, 1]])
    # the additive model has a null direction (a_i + c, b_j - c); numpy's default cut-off
    # (1e-15 of the largest singular value) can keep its rounding (2e-15 relative at 64 x 64)
    # and blow the solution up to exp overflow: cut at max(D.shape) eps, as lstsq does
    x = np.linalg.pinv(D, rcond=max(D.shape) * np.finfo(float).eps) @ y
    with np.errstate(over="ignore", under="ignore"):
        d_out, d_in = np.exp(x[:n_out]), np.exp(x[n_out:])
    if not (np.all(np.isfinite(d_out) & (d_out > 0)) and np.all(np.isfinite(d_in) & (d_in > 0))):
        # entries more than about 1e600 apart: the balancing factors themselves (e^733 and
        # beyond) are no floats; exp overflowed with a RuntimeWarning to inf (or to 0)
        raise ValueError(
            "equilibrate: the scalings that balance H lie beyond the float range (factors up "
            f"to e^{np.max(np.abs(x)):.0f}: its RMS magnitudes span "
            f"{np.log10(M[M > 0].max()) - np.log10(M[M > 0].min()):.0f} decades); rescale its "
            "channels to comparable units first"
        )
    return d_out, d_in


def _checked_plant(H: Any) -> np.ndarray:
    """``H`` as an array, checked: numeric, 3-D ``(n_out, n_in, n_freq)`` with no empty axis,
    finite (a NaN gave scalings of one, an Inf NaN scalings, a list or a 2-D array an
    AttributeError or AxisError). Not converted: real and complex data keep their dtype."""
    try:
        arr = np.asarray(H)
    except Exception as exc:  # pragma: no cover - numpy raises many types
        raise TypeError(f"H must be array-like of numbers, got {type(H).__name__}") from exc
    if arr.dtype == object or not (np.issubdtype(arr.dtype, np.number)
                                   or np.issubdtype(arr.dtype, np.bool_)):
        raise TypeError(f"H must be numeric, got an array of dtype {arr.dtype}")
    if arr.ndim != 3:
        raise ValueError(f"H must be 3-D with shape (n_out, n_in, n_freq), got {arr.ndim}-D "
                         f"shape {arr.shape}")
    if min(arr.shape) < 1:
        raise ValueError(f"H must not have an empty axis, got shape {arr.shape}")
    check_finite(arr, "H")
    return arr
