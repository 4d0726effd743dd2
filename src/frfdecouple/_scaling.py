"""Exact power-of-two scaling, shared by every layer that forms sums of squares."""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["pow2_unit", "pow2_unit_outside", "pow2_equilibrate", "SAFE_EXP"]

#: Magnitudes in ``[2^-SAFE_EXP, 2^SAFE_EXP]`` are safe for the sums of squares over the
#: entries of the arrays this project forms (squares within ``2^+-500``): the callers of
#: :func:`pow2_unit_outside` work on them as given.
SAFE_EXP = 250


def pow2_unit(a: np.ndarray, axis: int | None = None) -> Any:
    """The power of two nearest ``max |a|`` (over ``axis``; 1 where it is zero or empty).

    Dividing by it is exact and brings the data to magnitude about 1, so sums of
    squares neither overflow nor underflow whatever the units. The exponent is
    clipped to [-1000, 1000] so that the unit and its reciprocal are normal
    numbers. A float for ``axis=None``, else an array without that axis.

    Examples
    --------
    >>> import numpy as np
    >>> pow2_unit(np.array([3.0, -5.0]))
    4.0
    >>> pow2_unit(np.array([[1.0, 5.0], [0.0, 0.0]]), axis=1).tolist()
    [4.0, 1.0]
    """
    a = np.asarray(a)
    if a.size == 0:
        return 1.0 if axis is None else np.ones(np.delete(a.shape, axis))
    top = np.max(np.abs(a), axis=axis)
    pos = top > 0
    expo = np.where(pos, np.round(np.log2(np.where(pos, top, 1.0))), 0.0)
    unit = np.exp2(np.clip(expo, -1000, 1000))
    return float(unit) if axis is None else unit


def pow2_unit_outside(top: float, exp: float = SAFE_EXP) -> float:
    """1 when the largest magnitude ``top`` lies in ``[2^-exp, 2^exp]`` (or is 0 or not
    finite), else :func:`pow2_unit` of it: the unit that brings data outside the safe range
    near magnitude 1, while data inside keep their bits (no division at all).

    Examples
    --------
    >>> pow2_unit_outside(3.0), pow2_unit_outside(0.0), pow2_unit_outside(3.0e300) == 2.0**998
    (1.0, 1.0, True)
    """
    if top == 0.0 or not np.isfinite(top) or 2.0**-exp <= top <= 2.0**exp:
        return 1.0
    return float(pow2_unit(np.float64(top)))



def pow2_equilibrate(M: np.ndarray, *, columns_first: bool = False
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``M`` (a matrix, or a stack ``(..., n, m)``) with its rows, then its columns, divided by
    the powers of two nearest their largest magnitudes (:func:`pow2_unit`; ``columns_first``:
    the columns, then the rows): ``(Ms, dr, dc)``, ``Ms = M / dr[..., :, None] / dc[..., None,
    :]`` exactly, so ``M = diag(dr) Ms diag(dc)``. Largest entries of every row and column
    near 1 for a matrix whose rows and columns are in units apart: the scaling that tests
    of regularity by singular values, and inverses, are made on.

    Examples
    --------
    >>> import numpy as np
    >>> Ms, dr, dc = pow2_equilibrate(np.array([[1.0, 2.0], [3e8, 5e8]]))
    >>> bool(np.abs(Ms).max() <= 2), dr.tolist() == [2.0, 2.0**29]
    (True, True)
    """
    if columns_first:
        dc = pow2_unit(M, axis=-2)
        Mc = M / dc[..., None, :]
        dr = pow2_unit(Mc, axis=-1)
        return Mc / dr[..., :, None], dr, dc
    dr = pow2_unit(M, axis=-1)
    Mr = M / dr[..., :, None]
    dc = pow2_unit(Mr, axis=-2)
    return Mr / dc[..., None, :], dr, dc
