"""Interaction measures of a MIMO FRF, per frequency, and their summary over a band.

Every measure takes an :class:`~frfdecouple.FRF` ``H[out, in, freq]`` (or a
python-control ``FrequencyResponseData``) and returns one value (or vector)
per frequency, frequency last. See
[method, section 6](../../../docs/method.md#6-interaction-measures).
"""

from __future__ import annotations

import contextlib
import math
import warnings
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from .._errors import warn
from .._linalg import _balanced, perron_root_unchecked, relative_gain_stack
from .._scaling import pow2_equilibrate, pow2_unit
from ..data import FRF, _check_band, _coerce_frf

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
]

#: Keys of :attr:`InteractionSummary.stats`, in display order, with a description.
MEASURES: dict[str, str] = {
    "interaction_bound": "rho(|E|), Perron root of the interaction (scaling invariant)",
    "gershgorin_row": "worst row Gershgorin ratio sum_j!=i |G_ij| / |G_ii|",
    "gershgorin_column": "worst column Gershgorin ratio sum_i!=j |G_ij| / |G_jj|",
    "rga_number": "RGA number sum |Lambda - I|",
    "offdiagonal_energy": "||G - diag G||_F / ||diag G||_F",
}


# -- helpers -----------------------------------------------------------------
def _frf(frf: Any) -> FRF:
    return _coerce_frf(frf)


def _require_square(frf: FRF, what: str) -> None:
    if frf.n_out != frf.n_in:
        raise ValueError(
            f"{what} needs a square plant (n_out == n_in), got n_out={frf.n_out}, "
            f"n_in={frf.n_in}; decouple it to r channels first, or use rga() / "
            "offdiagonal_energy(), which accept non-square FRFs"
        )


def _stack(frf: FRF) -> np.ndarray:
    """``H`` with frequency first: ``(n_freq, n_out, n_in)``."""
    return np.moveaxis(np.asarray(frf.H), 2, 0)


def _diag(frf: FRF) -> np.ndarray:
    """``|G_ii|``, shape ``(min(n_out, n_in), n_freq)``."""
    r = min(frf.n_out, frf.n_in)
    return np.abs(np.stack([frf.H[i, i] for i in range(r)]))


def _zero_diag_message(frf: FRF, diag: np.ndarray, what: str) -> str | None:
    """The warning text for zero diagonal entries (``diag``: ``|G_ii|`` or the entries
    ``G_ii`` themselves, ``(r, n_freq)``; only where they are zero is read), else ``None``."""
    zero = diag == 0
    if not zero.any():
        return None
    loops, freqs = np.nonzero(zero)
    k = int(freqs[0])
    i = int(loops[0])
    return (
        f"{what}: diagonal element ({frf.outputs[i]}, {frf.inputs[i]}) is zero at "
        f"{frf.freq[k]:g} Hz ({int(np.any(zero, axis=0).sum())} frequency/ies with a zero "
        "diagonal element in all); the measure is inf there"
    )


def _warn_zero(frf: FRF, diag: np.ndarray, what: str, quiet: bool) -> None:
    msg = _zero_diag_message(frf, diag, what)
    if msg is not None and not quiet:
        warn(msg, stacklevel=4)


def _overflow_message(frf: FRF, what: str) -> str | None:
    """The warning text for the frequencies with a non-zero diagonal at which a ratio
    ``|G_ij| / |G_jj|`` overflows float64 (``rho(|E|)`` is ``inf`` there, as at a zero
    diagonal element), else ``None``. A pass over the whole stack: called only once an
    ``inf`` has been seen."""
    n = frf.n_out
    mag = np.abs(np.asarray(frf.H))
    idx = np.arange(n)
    diag = mag[idx, idx]  # (n, n_freq), a copy
    ok = np.all(diag > 0, axis=0)
    if not ok.any():
        return None
    with np.errstate(over="ignore"):
        E = mag[:, :, ok] / diag[None, :, ok]
    over = np.isinf(E)  # finite / positive: inf only by overflow (the diagonal is 1)
    hit = over.any(axis=(0, 1))
    if not hit.any():
        return None
    f = int(np.flatnonzero(hit)[0])
    i, j = (int(v) for v in np.argwhere(over[:, :, f])[0])
    k = int(np.flatnonzero(ok)[f])
    return (
        f"{what}: the ratio |G_ij| / |G_jj| of ({frf.outputs[i]}, {frf.inputs[j]}) to "
        f"({frf.outputs[j]}, {frf.inputs[j]}) overflows float64 at {frf.freq[k]:g} Hz "
        f"({int(hit.sum())} frequency/ies with an overflowing ratio in all); the measure is "
        "inf there, as at a zero diagonal element"
    )


# -- measures ------------------------------------------------------------------
def rga(frf: Any) -> np.ndarray:
    """Relative gain array per frequency.

    ``Lambda(G) = G * (G^-1)^T`` (element-wise product), or with the
    Moore-Penrose pseudo-inverse ``G^+`` in place of ``G^-1`` when the plant
    is not square.

    Parameters
    ----------
    frf : FRF or control.FrequencyResponseData
        Plant ``H[out, in, freq]``.

    Returns
    -------
    ndarray, shape (n_out, n_in, n_freq), complex
        The RGA at each frequency (show ``np.abs`` of it). For a square plant
        every row and column sums to 1. For a non-square plant only the
        ``min(n_out, n_in)`` sums over the longer dimension are 1 (each row of
        a wide plant, each column of a tall one; and only when ``G`` has full
        rank).
        At a frequency where a square ``G`` is singular (smallest singular
        value below ``n * eps`` times the largest, also once its rows and
        columns are scaled by powers of two to largest entries near 1, a
        scaling the RGA does not depend on) the RGA is undefined: that slice
        is NaN and a ``DecouplingWarning`` is issued.

    Raises
    ------
    TypeError
        When ``frf`` is neither an :class:`FRF` nor a python-control
        ``FrequencyResponseData``.

    References
    ----------
    E. H. Bristol, "On a new measure of interaction for multivariable process
    control", IEEE Trans. Automatic Control 11(1), 1966.
    S. Skogestad and I. Postlethwaite, *Multivariable Feedback Control*,
    2nd ed., Wiley 2005, section 3.4.

    Examples
    --------
    >>> import numpy as np
    >>> from frfdecouple import FRF, rga
    >>> G = np.array([[1.0, 0.5], [0.5, 1.0]])[:, :, None] * np.ones(3)
    >>> np.round(rga(FRF([1.0, 2.0, 3.0], G))[:, :, 0].real, 4)
    array([[ 1.3333, -0.3333],
           [-0.3333,  1.3333]])
    """
    frf = _frf(frf)
    G = _stack(frf)
    out = np.full(G.shape, np.nan + 0j, dtype=np.complex128)
    if frf.n_out == frf.n_in:
        out, ok = relative_gain_stack(G)  # one batched solve; NaN where G is singular
        # a regular plant whose inverse left the float64 range (entries near or below the
        # smallest normal number: an overflowing inverse gave NaN, subnormal pivots wrong
        # digits) is computed again from its equilibrated copy, as a badly scaled one
        ok &= _rga_in_range(G, out)
        if not ok.all():  # singular, or only badly scaled: channels in units far apart
            _rga_equilibrated(G, out, ok)
        if not ok.all():
            k = int(np.argmin(ok))
            warn(
                f"rga: the plant is singular at {int((~ok).sum())} frequency/ies (first "
                f"{frf.freq[k]:g} Hz); the RGA is undefined (NaN) there",
                stacklevel=3,
            )
    else:
        with np.errstate(all="ignore"):  # a plant near the float64 limits: handled below
            pinv = np.linalg.pinv(G)
            out = G * np.swapaxes(pinv, 1, 2)
        fine = _rga_in_range(G, out)
        if not fine.all():
            # ``Lambda(c G) = Lambda(G)`` for a scalar ``c``: the frequencies whose plant is
            # near the float64 limits (a subnormal plant's pseudo-inverse overflowed, with
            # numpy's RuntimeWarnings, to NaN) from the plant scaled by a power of two to a
            # largest entry near 1, which is exact; the others keep their bits
            bad = np.flatnonzero(~fine)
            Gb = G[bad] / pow2_unit(G[bad].reshape(bad.size, -1), axis=1)[:, None, None]
            with np.errstate(all="ignore"):
                out[bad] = Gb * np.swapaxes(np.linalg.pinv(Gb), 1, 2)
    return np.moveaxis(out, 0, 2)


#: Largest entry of a plant at one frequency below which its RGA is taken from the
#: equilibrated copy (:func:`_rga_equilibrated`): the inverse's entries, about the reciprocal
#: of the plant's, then reach the top of the float64 range and LAPACK's pivots the
#: subnormal numbers (``1e-308 G`` had an RGA of wrong digits, ``1e-310 G`` a NaN one).
_RGA_LOW = 2.0**-960


def _rga_in_range(G: np.ndarray, out: np.ndarray) -> np.ndarray:
    """Mask of the frequencies of ``G`` ``(n_freq, n, n)`` whose plain RGA ``out`` is finite
    and whose largest entry is at least :data:`_RGA_LOW` (every frequency of ordinary data:
    their RGA keeps its bits)."""
    with np.errstate(invalid="ignore"):
        fine = np.isfinite(out).all(axis=(1, 2)) & (np.abs(G).max(axis=(1, 2)) >= _RGA_LOW)
    return np.asarray(fine)


def _rga_equilibrated(G: np.ndarray, out: np.ndarray, ok: np.ndarray) -> None:
    """The RGA at the frequencies ``~ok`` of ``G`` ``(n_freq, n, n)`` from its rows, then its
    columns, scaled by powers of two to largest entries near 1, written into ``out`` and
    ``ok`` where that copy is regular.

    ``Lambda(D1 G D2) = Lambda(G)`` for any nonsingular diagonal ``D1``, ``D2``, but the
    singularity test of :func:`frfdecouple._linalg.relative_gain_stack` (smallest singular
    value against the largest) is not invariant: a diagonal plant ``diag(1, 1e-20)``, whose
    RGA is the identity, counted as singular. The scaling is exact; only the frequencies
    that the test refused are computed again (the others keep their bits).
    """
    bad = np.flatnonzero(~ok)
    Gb, _, _ = pow2_equilibrate(G[bad])  # rows, then columns
    lam, regular = relative_gain_stack(Gb)
    regular &= np.isfinite(lam).all(axis=(1, 2))
    if regular.any():
        out[bad[regular]] = lam[regular]
        ok[bad[regular]] = True


def rga_number(frf: Any) -> np.ndarray:
    """RGA number ``sum_ij |Lambda_ij - I_ij|`` per frequency (square plants).

    Parameters
    ----------
    frf : FRF or control.FrequencyResponseData
        Square plant ``H[out, in, freq]``.

    Returns
    -------
    ndarray, shape (n_freq,)
        0 for a diagonal (or triangular) plant; NaN where the plant is
        singular (see :func:`rga`).

    Raises
    ------
    ValueError
        For a non-square plant.
    TypeError
        When ``frf`` is neither an :class:`FRF` nor a python-control
        ``FrequencyResponseData``.

    References
    ----------
    S. Skogestad and I. Postlethwaite, *Multivariable Feedback Control*,
    2nd ed., Wiley 2005, section 3.4 (RGA number).

    Examples
    --------
    >>> import numpy as np
    >>> from frfdecouple import FRF, rga_number
    >>> G = np.array([[1.0, 0.0], [0.3, 2.0]])[:, :, None] * np.ones(2)
    >>> rga_number(FRF([1.0, 2.0], G))
    array([0., 0.])
    """
    frf = _frf(frf)
    _require_square(frf, "rga_number")
    L = rga(frf)
    eye = np.eye(frf.n_out)[:, :, None]
    return np.asarray(np.sum(np.abs(L - eye), axis=(0, 1)), dtype=float)


def _gershgorin(frf: FRF, axis: str, quiet: bool) -> np.ndarray:
    if axis not in ("row", "column"):
        raise ValueError(f"axis must be 'row' or 'column', got {axis!r}")
    _require_square(frf, "gershgorin_ratio")
    mag = np.abs(np.asarray(frf.H))
    diag = _diag(frf)
    mag[np.arange(frf.n_out), np.arange(frf.n_out)] = 0.0  # off-diagonal part only
    with np.errstate(over="ignore"):  # a sum of finite entries above the float64 range
        off = mag.sum(axis=1 if axis == "row" else 0)  # (n, n_freq)
    if not off.max(initial=0.0) < np.inf:
        # three entries of 1e308 gave the ratio 2 as inf (and numpy's "overflow encountered
        # in reduce"): those frequencies from magnitudes divided by a power of two near
        # their largest (exact); a ratio that still overflows is inf as documented
        bad = np.flatnonzero(np.isinf(off).any(axis=0))
        sub = mag[:, :, bad]
        ax = 1 if axis == "row" else 0
        unit = pow2_unit(sub, axis=ax)  # (n, k): per row (column) and frequency
        d = diag[:, bad]
        off_u = (sub / np.expand_dims(unit, ax)).sum(axis=ax)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            fix = np.where(d > 0, off_u / np.where(d > 0, d / unit, 1.0), np.inf)
    else:
        bad, fix = None, None
    _warn_zero(frf, diag, f"gershgorin_ratio(axis={axis!r})", quiet)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):  # overflow: inf
        ratio = np.where(diag > 0, off / np.where(diag > 0, diag, 1.0), np.inf)
    if bad is not None:
        ratio[:, bad] = fix
    return np.asarray(ratio, dtype=float)


def gershgorin_ratio(frf: Any, axis: Literal["row", "column"] = "row") -> np.ndarray:
    """Gershgorin (dominance) ratios per loop and frequency (square plants).

    Row ``i``: ``sum_{j != i} |G_ij| / |G_ii|``; column ``j``:
    ``sum_{i != j} |G_ij| / |G_jj|``. The plant is diagonally dominant where
    every ratio is below 1.

    Parameters
    ----------
    frf : FRF or control.FrequencyResponseData
        Square plant ``H[out, in, freq]``.
    axis : {"row", "column"}
        Row (output) or column (input) dominance.

    Returns
    -------
    ndarray, shape (n, n_freq)
        ``inf`` (with a ``DecouplingWarning``) where the diagonal element is 0;
        ``inf`` also where a ratio overflows float64 (an off-diagonal sum
        above about ``1.8e308`` times the diagonal element).

    Raises
    ------
    ValueError
        For a non-square plant or an unknown ``axis``.
    TypeError
        When ``frf`` is neither an :class:`FRF` nor a python-control
        ``FrequencyResponseData``.

    Notes
    -----
    These ratios change when a single channel is rescaled, so a comparison
    of decouplers by them depends on an arbitrary scaling convention; compare
    by :func:`interaction_bound`, which does not.

    References
    ----------
    H. H. Rosenbrock, *Computer-Aided Control System Design*, Academic Press
    1974 (diagonal dominance, Gershgorin bands).

    Examples
    --------
    >>> import numpy as np
    >>> from frfdecouple import FRF, gershgorin_ratio
    >>> G = np.array([[2.0, 1.0], [0.5, 1.0]])[:, :, None]
    >>> gershgorin_ratio(FRF([1.0], G), axis="row")[:, 0]
    array([0.5, 0.5])
    >>> gershgorin_ratio(FRF([1.0], G), axis="column")[:, 0]
    array([0.25, 1.  ])
    """
    return _gershgorin(_frf(frf), axis, quiet=False)


def _interaction_matrices(frf: FRF) -> tuple[np.ndarray, np.ndarray]:
    """``|E|`` of the frequencies with a non-zero diagonal, frequency first, and that mask.

    ``|E_ij| = |G_ij| / |G_jj|`` with a zero diagonal, shape ``(n_ok, n, n)``, C-contiguous
    (one pass for the magnitudes, one for the division); ``inf`` where a ratio overflows
    (:func:`_perron_of` gives those matrices ``inf``).
    """
    n = frf.n_out
    mag = np.empty((frf.n_freq, n, n))
    np.abs(_stack(frf), out=mag)
    idx = np.arange(n)
    diag = mag[:, idx, idx]  # (n_freq, n), a copy
    ok = np.all(diag > 0, axis=1)
    if not ok.all():
        mag, diag = mag[ok], diag[ok]
    with np.errstate(over="ignore"):  # a ratio above the float64 range: inf
        mag /= diag[:, None, :]
    mag[:, idx, idx] = 0.0
    return mag, ok


def _perron_of(E: np.ndarray) -> np.ndarray:
    """``rho(|E|)`` of a stack of interaction matrices ``(k, n, n)``, C-contiguous, entries
    nonnegative and finite or ``inf``: ``inf`` for a matrix with an ``inf`` entry (a ratio
    that overflows float64; the convention of a zero diagonal element)."""
    n = E.shape[-1]
    if n == 1:
        return np.zeros(E.shape[0])
    if n == 2:
        return _sqrt_product(E[:, 0, 1], E[:, 1, 0])
    # the maxima perron_root would take for its scaling, read here for the inf entries too
    top = E.max(axis=(1, 2)) if E.size else np.zeros(E.shape[0])
    if top.size == 0 or top.max() < np.inf:  # batched, Collatz-Wielandt bounds to PERRON_RTOL
        return _finite_roots(E, top)
    fin = top < np.inf
    out = np.full(E.shape[0], np.inf)
    if fin.any():
        out[fin] = _finite_roots(E[fin], top[fin])
    return out


#: Spread (largest over smallest positive entry) of an interaction matrix ``|E|`` above
#: which its Perron root is taken from a balanced copy (:func:`_finite_roots`). Below it
#: the products of the power steps stay normal numbers (an entry times an iterate of at
#: least ``1e-150``, about ``2^-498``, on the scale of the largest entry).
_RHO_WIDE = 2.0**500


def _finite_roots(E: np.ndarray, top: np.ndarray) -> np.ndarray:
    """``rho(|E|)`` of finite interaction matrices ``(k, n, n)``, ``n >= 3``, with their
    largest entries ``top``.

    A matrix whose positive entries span more than :data:`_RHO_WIDE` (channels in units some
    1e150 apart: ``|E_ij| = |G_ij| / |G_jj|`` then spans their square) is first balanced
    by an exact diagonal similarity of powers of two (:func:`_balanced`), which leaves its
    eigenvalues unchanged: scaled by its largest entry, such a matrix loses its small
    entries below the float64 range, and with them cycles whose products decide the root
    (a fully coupled plant got a root of 0). The others are computed as they are (the
    same roots as before, bit for bit).
    """
    wide = _wide_matrices(E, top)
    if wide is None:
        return perron_root_unchecked(E, top)
    out = np.empty(E.shape[0])
    plain = ~wide
    if plain.any():
        out[plain] = perron_root_unchecked(np.ascontiguousarray(E[plain]), top[plain])
    B, s = _balanced(E[wide])
    out[wide] = np.ldexp(perron_root_unchecked(B, B.max(axis=(1, 2))), s)
    return out


def _wide_matrices(E: np.ndarray, top: np.ndarray) -> np.ndarray | None:
    """Mask of the matrices of ``E`` ``(k, n, n)`` (nonnegative, finite, zero diagonal,
    largest entries ``top``) whose positive entries span more than :data:`_RHO_WIDE`, or
    ``None`` when there are none (usually, found by one reduction when no off-diagonal
    entry is zero). ``E`` is the caller's own stack: its diagonal is set aside in place
    for the reduction and restored."""
    if E.shape[0] == 0:
        return None
    idx = np.arange(E.shape[-1])
    E[:, idx, idx] = np.inf  # left out of the minimum below (restored to 0 after it)
    low = E.min(axis=(1, 2))  # the smallest off-diagonal entry of each matrix
    zero = low == 0
    if zero.any():  # the smallest positive one where some entry is zero
        Z = E[zero]
        low[zero] = np.where(Z > 0, Z, np.inf).min(axis=(1, 2))
    E[:, idx, idx] = 0.0
    with np.errstate(over="ignore"):
        wide = top > low * _RHO_WIDE  # low inf (no positive entry): False
    return wide if wide.any() else None


#: The smallest normal float64: a product of two ratios below it has lost digits.
_TINY = float(np.finfo(float).tiny)


def _sqrt_product(e01: np.ndarray, e10: np.ndarray) -> np.ndarray:
    """``rho(|E|) = sqrt(|E_01| |E_10|)`` of 2x2 interaction matrices; ``inf`` where an
    entry is ``inf`` (an overflowing ratio), also when the other one is 0 (``inf * 0``).

    Where the product of two finite positive ratios leaves the float64 range (both near
    ``1e200``, or both near ``1e-200``: it would overflow to ``inf`` or lose its digits
    below the normal range) the root is ``sqrt(e01) sqrt(e10)`` instead; elsewhere the
    plain product's root, as before.
    """
    with np.errstate(invalid="ignore", over="ignore", under="ignore"):
        prod = e01 * e10
        rho = np.sqrt(prod)
    if not (prod.size == 0 or (prod.min() >= _TINY and prod.max() < np.inf)):
        fix = (((prod < _TINY) & (e01 > 0) & (e10 > 0))
               | ((prod == np.inf) & (e01 < np.inf) & (e10 < np.inf)))
        if fix.any():
            rho[fix] = np.sqrt(e01[fix]) * np.sqrt(e10[fix])
    nan = np.isnan(rho)
    if nan.any():
        rho[nan] = np.inf
    return rho


def _rho_exact(frf: FRF) -> np.ndarray:
    """``rho(|E|)`` at every frequency of a square FRF (``inf`` at a zero diagonal element
    or an overflowing ratio), each root computed exactly."""
    if frf.n_out <= 2:  # the closed forms (the same values; ratios below the normal range)
        return _rho_small(frf)
    E, ok = _interaction_matrices(frf)
    out = np.full(frf.n_freq, np.inf)
    if E.shape[0]:
        out[ok] = _perron_of(E)
    return out


def _interaction_bound(frf: FRF, quiet: bool) -> np.ndarray:
    _require_square(frf, "interaction_bound")
    if not quiet:
        _warn_zero(frf, _diag(frf), "interaction_bound", quiet)
    out = _rho_exact(frf)
    if not quiet and not out.max(initial=0.0) < np.inf:
        msg = _overflow_message(frf, "interaction_bound")
        if msg is not None:
            warn(msg, stacklevel=4)
    return out


def _rescaled(x: np.ndarray) -> np.ndarray:
    """Each column of positive iterates scaled to a largest entry of 1 (none below 1e-150:
    the Collatz-Wielandt bounds hold for any positive vector)."""
    x = x / x.max(axis=0)
    np.maximum(x, 1e-150, out=x)
    return x


def _diagonal_masks(diag: np.ndarray) -> tuple[np.ndarray, bool, np.ndarray | None]:
    """The frequencies whose diagonal ``diag`` ``(n, n_freq)`` has no zero entry, whether
    that is every frequency, and (``None`` when every entry is at least
    :data:`_RHO_DIAG_MIN`: usually, found by one comparison for both) those of them with an
    entry below it."""
    safe = np.all(diag >= _RHO_DIAG_MIN, axis=0)
    if safe.all():
        return safe, True, None
    ok = np.all(diag > 0, axis=0)
    return ok, bool(ok.all()), ok & ~safe


def _magnitude_stack(frf: FRF | None, *, ratio: bool = False, out: np.ndarray | None = None,
                     filled: bool = False
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray, float | None,
                                np.ndarray | None, bool]:
    """``|G|`` with a zero diagonal, frequency last ``(n, n, n_freq)`` C-contiguous, the
    diagonal ``|G_jj|`` ``(n, n_freq)`` (1 where a diagonal entry is zero), the mask of
    the frequencies with a non-zero diagonal (``|G|`` is zero at the others) and, for
    ``ratio=True`` when every diagonal entry is non-zero, the largest
    ``|G_ij| / max(|G_ii|, |G_jj|)`` (``i != j``), else ``None``.

    ``|E| = |G| diag(|G_jj|)^-1``: the power steps of :func:`_shrinking_bounds` divide the
    iterate (``n`` values a frequency) instead of the stack (a pass saved), and
    ``|E|`` at a few frequencies is these magnitudes divided as
    :func:`_interaction_matrices` divides them (the same entries). ``out``: an
    ``(n, n, n_freq)`` float array (a view into a larger stack) to write ``|G|`` into;
    ``filled``: ``out`` already holds ``np.abs(frf.H)`` (formed with the plant, see
    :func:`frfdecouple.decoupling._result.transform_stack`), so the pass is not repeated.
    ``frf`` may be ``None`` when ``out`` holds the magnitudes (``filled``): everything
    here is read from them (see :func:`_rho_stats_magnitudes`).
    The fifth item: the row sums of ``|E|`` ``(n, n_freq)`` when computed on the way
    (large plants, :func:`_magnitude_rows`), else ``None``. The last: whether a frequency
    with a non-zero diagonal has an entry below :data:`_RHO_DIAG_MIN` (found with the mask,
    by one comparison; always ``False`` with row sums, which mark those frequencies
    ``inf`` instead), for :func:`_shrinking_bounds`.
    """
    if frf is None:
        if out is None or not filled:
            raise ValueError("internal error: magnitudes without their FRF must be filled in")
        mag = out
    else:
        mag = np.empty(frf.H.shape) if out is None else out
    n = mag.shape[0]
    if mag.size >= _ROW_PASS_MIN:
        return (*_magnitude_rows(frf, mag, ratio=ratio, filled=filled), False)
    if not filled:
        np.abs(frf.H, out=mag)  # type: ignore[union-attr]
    idx = np.arange(n)
    diag = mag[idx, idx]  # (n, n_freq), a copy
    ok, every, tiny = _diagonal_masks(diag)
    small = tiny is not None and bool(tiny.any())
    if not every:
        diag[:, ~ok] = 1.0
        mag[:, :, ~ok] = 0.0
    mag[idx, idx] = 0.0
    top = None
    if ratio and every:  # bounds per row and frequency, then the few exact divisions
        with np.errstate(over="ignore"):  # a ratio above the float64 range: inf
            top = _largest_ratio(mag, diag, mag.max(axis=1) / diag)
    return mag, diag, ok, top, None, small


#: Entries of ``H`` from which :func:`_magnitude_stack` works one output row at a time
#: (:func:`_magnitude_rows`): rows of large plants stay in cache between the steps.
_ROW_PASS_MIN = 2**20


def _magnitude_rows(frf: FRF | None, mag: np.ndarray, *, ratio: bool,
                    filled: bool = False
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, float | None, np.ndarray]:
    """:func:`_magnitude_stack` one output row at a time, with the row sums of ``|E|``.

    Each row of magnitudes is formed, measured for the off-diagonal ratio, its diagonal
    zeroed and its ``|E|`` row sums taken (the power step from ones of
    :func:`_shrinking_bounds`) while it is in cache: one pass over ``H`` instead of four.
    The same magnitudes and ratio as the whole-stack passes (the same operations on the
    same numbers). ``filled``: ``mag`` already holds ``np.abs(frf.H)``; then ``frf`` may be
    ``None`` (the diagonal is read from ``mag``: ``np.abs`` of a value does not depend on
    where it sits in an array, so the same numbers as ``np.abs(frf.H[idx, idx])``).

    The ratio is found row by row too (:func:`_row_ratio`): the exact ratios of a row are
    divided out, in cache, only at the frequencies whose bound reaches the largest ratio
    found so far; the largest of them is the largest of all the divisions.

    A ratio ``|G_ij| / |G_jj|`` that overflows float64 makes that frequency's row sums
    ``inf`` (or NaN: ``inf * 0``), and they are set to ``inf`` where a diagonal entry is
    below :data:`_RHO_DIAG_MIN`: :func:`_shrinking_bounds` leaves those frequencies to the
    exact roots.
    """
    n = mag.shape[0]
    idx = np.arange(n)
    # (n, n_freq): the diagonal of |H| (a copy, taken before the rows' diagonals are zeroed)
    diag = mag[idx, idx] if filled else np.abs(frf.H[idx, idx])  # type: ignore[union-attr]
    ok, every, tiny = _diagonal_masks(diag)
    top = 0.0 if ratio and every else None
    ref = diag
    if not every:
        diag[:, ~ok] = 1.0
    with np.errstate(over="ignore"):  # 1 / |G_jj| of a subnormal entry: inf
        y = 1.0 / diag
    rows = np.empty(diag.shape)
    # the ratios of _row_ratio: inf where one overflows float64 (einsum does not warn)
    with np.errstate(over="ignore") if top is not None else contextlib.nullcontext():
        for i in range(n):
            m = mag[i]
            if not filled:
                np.abs(frf.H[i], out=m)  # type: ignore[union-attr]
            if not every:
                m[:, ~ok] = 0.0
            m[i] = 0.0
            if top is not None:
                top = _row_ratio(m, ref, i, top)
            np.einsum("jf,jf->f", m, y, out=rows[i])
    if tiny is not None and tiny.any():  # marked for _shrinking_bounds: no power steps there
        rows[:, tiny] = np.inf
    return mag, diag, ok, top, rows


def _row_ratio(m: np.ndarray, d: np.ndarray, i: int, top: float) -> float:
    """``max(top, max_j |G_ij| / max(|G_ii|, |G_jj|))`` over ``j != i`` and the frequencies,
    from row ``i`` of ``|G|`` (``m``, ``(n, n_freq)``, zero diagonal) and the diagonal ``d``.

    ``max_j |G_ij| / |G_ii|`` bounds the row's ratios at each frequency from above (rounding
    is monotone); the exact ratio at the largest bound raises ``top``, and only the
    frequencies whose bound reaches ``top`` are divided out (the divisions of
    :func:`_largest_ratio`, on the same numbers). A frequency left out holds no ratio above
    ``top``: the running maximum over the rows is the largest ratio of the stack.
    """
    ub = m.max(axis=0) / d[i]
    f = int(ub.argmax())
    j = int(m[:, f].argmax())
    top = max(top, float(m[j, f] / max(d[i, f], d[j, f])))
    F = np.flatnonzero(ub >= top)
    if F.size:
        q = m[:, F] / np.maximum(d[i, F][None, :], d[:, F])
        top = max(top, float(q.max()))
    return top


def _largest_ratio(mag: np.ndarray, d: np.ndarray, ub: np.ndarray) -> float:
    """``max |G_ij| / max(|G_ii|, |G_jj|)`` (``i != j``) from ``|G|`` with a zero diagonal,
    its diagonal ``d`` and upper bounds ``ub[i, f] >= max_j`` of row ``i``'s ratios.

    The exact ratio of the largest entry of each row at its largest bound is a lower bound;
    only the rows and frequencies whose bound reaches it are divided out (the same
    divisions as the whole stack: the same maximum).
    """
    n = mag.shape[0]
    f_star = ub.argmax(axis=1)
    rows = np.arange(n)
    cols = mag[rows, :, f_star]  # (n, n): row i of |G| at its frequency f_star[i]
    j_star = cols.argmax(axis=1)
    low = float(np.max(cols[rows, j_star] / np.maximum(d[rows, f_star], d[j_star, f_star])))
    ii, ff = np.nonzero(ub >= low)
    q = mag[ii, :, ff] / np.maximum(d[ii, ff][:, None], d[:, ff].T)  # (k, n)
    return max(low, float(q.max()))


def _shrinking_bounds(mag: np.ndarray, d: np.ndarray, ok: np.ndarray,
                      need: Callable[[np.ndarray, np.ndarray], np.ndarray],
                      first: np.ndarray | None = None, check_from: int = 2,
                      few: int | None = None, small_d: bool = False
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Collatz-Wielandt bounds ``lower <= rho(|E|) <= upper`` per frequency, by shifted power
    steps on the frequencies still undecided only, and the margin of their rounding.

    ``|E| = mag diag(d)^-1`` (:func:`_magnitude_stack`). The shifted power steps of
    :func:`frfdecouple._linalg.perron_bounds` with the frequency axis last
    (``x <- (|E| / s + I) x`` from ones, ``s`` :data:`_RHO_SHIFT` times the sum of the
    bounds), with ``need(lower - margin, upper + margin)`` (a mask over all frequencies)
    after each step: the working stack is cut down to the frequencies it keeps once they
    are at most half of it, so later steps cost what is left. Any positive iterate gives
    rigorous bounds, so the steps only decide which frequencies need an exact root, never
    its value. ``inf`` bounds at the frequencies with a zero diagonal; ``margin`` is
    :data:`_RHO_BOUND_MARGIN` times the largest row sum of ``|E|``. ``first``: those row
    sums ``(n, n_freq)`` when already known (the first step). ``check_from``: the first
    step after which ``need`` is asked (each look costs a few passes over the frequencies,
    cheap against a step on a large stack, not on a small one). The steps stop once at
    most ``few`` (default :data:`_RHO_EXACT_FEW`) frequencies are undecided.

    A frequency whose largest row sum of ``|E|`` (the first upper bound) is not below
    :data:`_RHO_STEP_MAX` (a ratio that overflows float64 makes it ``inf``), or whose
    diagonal holds an entry below :data:`_RHO_DIAG_MIN`, leaves the steps after the first
    with the bounds ``[0, inf]`` and margin 0: a later step's ``|E| x`` or ``x / |G_jj|``
    could overflow there. Such frequencies always reach the exact roots, where ``|E|`` with
    an ``inf`` entry gives ``inf`` (:func:`_perron_of`). They are found from the first upper
    bound, which the margin reads too, and from the diagonal when ``small_d`` says that one
    of its entries is that small (the mask of :func:`_magnitude_stack`); ``first`` marks
    them by ``inf`` row sums instead (:func:`_magnitude_rows`).
    """
    few = _RHO_EXACT_FEW if few is None else few
    n, _, N = mag.shape
    lower = np.zeros(N)
    upper = np.full(N, np.inf)
    lower[~ok] = np.inf
    margin = np.zeros(N)
    act = None if ok.all() else np.flatnonzero(ok)
    M, D = (mag, d) if act is None else (mag.take(act, axis=2), d[:, act])
    x = np.ones(D.shape)
    tiny = np.finfo(float).tiny
    if first is not None:
        first = first if act is None else first[:, act]
    elif small_d:  # the first step's 1 / |G_jj| may overflow: inf, without numpy's warning
        with np.errstate(over="ignore"):
            first = np.einsum("ijf,jf->if", M, x / D)
    best, stall = N + 1, 0
    # a small stack looks every other step while far from ``few`` (a look costs about a
    # step there); a large one after every step (a step costs many looks)
    small = mag.size <= _RHO_SHARED_MAX
    next_look = 0
    for k in range(_RHO_MAX_STEPS + 1):
        if k == 0 and first is not None:
            Ax = first
        else:
            Ax = np.einsum("ijf,jf->if", M, x / D)  # |E| x
        ratio = Ax / x
        lo_k, up_k = ratio.min(axis=0), ratio.max(axis=0)
        if act is None:
            np.maximum(lower, lo_k, out=lower)
            np.minimum(upper, up_k, out=upper)
            lo, up = lower, upper
        else:
            lo = lower[act] = np.maximum(lower[act], lo_k)
            up = upper[act] = np.minimum(upper[act], up_k)
        if k == 0:  # x = 1: up_k is the largest row sum (Ax / 1 is Ax), >= rho
            if small_d or not up_k.max(initial=0.0) < _RHO_STEP_MAX:  # (NaN compares false)
                bad = ~(up_k < _RHO_STEP_MAX)
                if small_d:
                    bad |= D.min(axis=0) < _RHO_DIAG_MIN
                at = np.flatnonzero(bad) if act is None else act[bad]
                lower[at], upper[at] = 0.0, np.inf  # left to the exact roots
                sel = ~bad
                act = np.flatnonzero(sel) if act is None else act[sel]
                M, D, x, Ax = np.compress(sel, M, axis=2), D[:, sel], x[:, sel], Ax[:, sel]
                up_k, lo, up = up_k[sel], lower[act], upper[act]
            rows = up_k * _RHO_BOUND_MARGIN
            if act is None:
                margin = rows
            else:
                margin[act] = rows
        if k == _RHO_MAX_STEPS:
            break
        look = k >= check_from and k >= next_look
        if look:
            keep = need(lower - margin, upper + margin)
            count = int(np.count_nonzero(keep))
            stall = 0 if count < best else stall + 1
            best = min(best, count)
            if count <= few or stall >= _RHO_STALL:
                break
            if small and count > _RHO_SKIP_ABOVE * few:  # far from few: the next look
                next_look = k + 2                        # would not stop the steps
        shift = np.maximum(_RHO_SHIFT * (up + lo), tiny)
        Ax /= shift
        x = Ax + x
        if k % 4 == 3:  # now and then: a step multiplies x by at most 1 + max(E x / x) / s
            x = _rescaled(x)
        size = N if act is None else act.size
        if look and count <= size // 2:  # compact: copying pays now
            sel = keep if act is None else keep[act]
            pos = np.flatnonzero(sel)
            act = pos if act is None else act[pos]
            # a boolean compress along the last axis: the same entries as ``take`` (measured
            # on 32x32 x 10^4: about a third of its time, which gathers one entry at a time)
            M, D, x = np.compress(sel, M, axis=2), D[:, pos], x[:, pos]
    return lower, upper, margin


#: The shift of the power steps of :func:`_shrinking_bounds` as a fraction of the sum of the
#: bounds: ``x <- (E / s + I) x`` with ``s = 0.1 (lower + upper)``, about ``rho / 5``.
#: Any ``s > 0`` converges on periodic matrices (``|lambda + s| < rho + s`` for every
#: other eigenvalue on the spectral circle); a small one converges faster on the
#: interaction matrices of plants (measured on planted 8x8 and 32x32 plants, raw and
#: decoupled: at most a third of the frequencies left open after 2 steps, 4 % after 4).
_RHO_SHIFT = 0.1
#: Power steps of the Perron bounds at most (see :func:`_shrinking_bounds`); they stop
#: earlier once at most :data:`_RHO_EXACT_FEW` frequencies are undecided, or after
#: :data:`_RHO_STALL` steps that decide none.
_RHO_MAX_STEPS = 27
#: Steps without a newly decided frequency after which the bounds stop.
_RHO_STALL = 4
#: Power steps on every frequency of a small stack before the first look at which are
#: decided (the first steps decide few: on planted 8x8 and 32x32 plants, raw and
#: decoupled, at most a third of the frequencies are left open after 2 steps, 4 % after
#: 4). Large stacks look after every step.
_RHO_FIRST_CHECK = 2
#: Undecided frequencies few enough to compute their roots exactly at once.
_RHO_EXACT_FEW = 16
#: Undecided frequencies, in multiples of the few of :func:`_shrinking_bounds`, above which a
#: small stack skips its next look (on planted 8x8 plants, raw and decoupled, the count
#: falls by about 2.5 a step: from above 4 times the few, one step does not reach it).
_RHO_SKIP_ABOVE = 4
#: Largest first upper bound (row sum of ``|E|``), and reciprocal of the smallest diagonal
#: entry ``|G_jj|``, with which a frequency takes the power steps of
#: :func:`_shrinking_bounds`; beyond them ``|E| x`` or ``x / |G_jj|`` could overflow float64
#: (a step multiplies the iterate by at most ``1 + 1 / 0.1``, and four steps separate its
#: rescalings: a margin of ``2^124``), and the frequency is left to the exact roots.
_RHO_STEP_MAX = 2.0**900
#: Smallest diagonal entry ``|G_jj|`` with which a frequency takes those power steps.
_RHO_DIAG_MIN = 1.0 / _RHO_STEP_MAX
#: Relative (to the largest row sum) widening of those bounds: the exact roots are
#: midpoints of bounds within ``PERRON_RTOL``, or eigenvalues from ``eigvals``, and stay
#: inside the widened interval.
_RHO_BOUND_MARGIN = 1e-8


def _undecided(lower: np.ndarray, upper: np.ndarray, ranks: set[int],
               lo_s: np.ndarray | None = None, up_s: np.ndarray | None = None) -> np.ndarray:
    """Mask of the values whose interval can hold the order statistic of one of ``ranks``."""
    lo_s = np.sort(lower) if lo_s is None else lo_s
    up_s = np.sort(upper) if up_s is None else up_s
    need = np.zeros(lower.size, dtype=bool)
    for a, b in _merged_windows(lo_s, up_s, ranks):
        need |= (upper >= a) & (lower <= b)
    return need


def _merged_windows(lo_s: np.ndarray, up_s: np.ndarray, ranks: set[int]
                    ) -> list[tuple[float, float]]:
    """The windows ``[lo_s[k], up_s[k]]`` of ``ranks``, overlapping ones merged.

    Both ends grow with ``k`` (sorted bounds), so overlapping windows form one interval, and
    an interval ``[lower, upper]`` meets their union exactly when it meets the merged window:
    the same mask as testing each rank (adjacent ranks, the two of a median, overlap).
    """
    out: list[tuple[float, float]] = []
    for k in sorted(ranks):
        a, b = float(lo_s[k]), float(up_s[k])
        if out and a <= out[-1][1]:
            out[-1] = (out[-1][0], max(out[-1][1], b))
        else:
            out.append((a, b))
    return out


def _order_stats(lower: np.ndarray, upper: np.ndarray, ranks: set[int],
                 exact: Callable[[np.ndarray], np.ndarray]) -> dict[int, float]:
    """Order statistics of values known to lie in ``[lower, upper]``, exact ones computed
    only where an interval can reach a wanted rank.

    For rank ``k`` the ``k``-th smallest value lies in ``[sort(lower)[k], sort(upper)[k]]``:
    values whose interval misses it are counted below or above it without being computed.
    ``exact(idx)`` returns the values of the indices ``idx``.
    """
    lo_s, up_s = np.sort(lower), np.sort(upper)
    need = _undecided(lower, upper, ranks, lo_s, up_s)
    values = np.full(lower.size, np.nan)
    idx = np.flatnonzero(need)
    if idx.size:
        values[idx] = exact(idx)
    return _ranked(values, lower, upper, ranks, lo_s, up_s)


def _ranked(values: np.ndarray, lower: np.ndarray, upper: np.ndarray, ranks: set[int],
            lo_s: np.ndarray, up_s: np.ndarray) -> dict[int, float]:
    """The order statistics of :func:`_order_stats` from ``values`` known (exact) at every
    index whose interval meets a wanted rank's window, and the sorted bounds ``lo_s``,
    ``up_s``: the values below a window are counted, the window's own are sorted."""
    out: dict[int, float] = {}
    for k in ranks:
        below = int(np.count_nonzero(upper < lo_s[k]))
        cand = (upper >= lo_s[k]) & (lower <= up_s[k])
        out[k] = float(np.sort(values[cand])[k - below])
    return out


def _rho_small(frf: FRF) -> np.ndarray:
    """``rho(|E|)`` per frequency for ``n <= 2`` (closed forms, frequency last; ``inf`` where
    a diagonal element is zero or a ratio overflows): the values of
    :func:`_interaction_bound`."""
    mag = np.abs(frf.H)
    if frf.n_out == 1:
        return np.where(mag[0, 0] > 0, 0.0, np.inf)
    d0, d1 = mag[0, 0], mag[1, 1]
    ok = (d0 > 0) & (d1 > 0)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore", under="ignore"):
        e01 = mag[0, 1] / d1
        e10 = mag[1, 0] / d0
        # an overflowing ratio: inf (and inf * 0, NaN, is inf too), as at a zero diagonal
        rho = np.where(ok, _sqrt_product(e01, e10), np.inf)
        # a ratio that fell below the normal range (|G_01| = 1e-300 over |G_11| = 1e300)
        # lost its digits, or all of them: rho was 0 where it is 1e-300 for |E_10| = 1.
        # There the root from the square roots of the magnitudes, each in range
        lost = ok & (((e01 < _TINY) & (mag[0, 1] > 0)) | ((e10 < _TINY) & (mag[1, 0] > 0)))
        if lost.any():
            r = np.sqrt(mag[:, :, lost])
            rho[lost] = (r[0, 1] / r[1, 1]) * (r[1, 0] / r[0, 0])
    return rho


def _rho_stats_magnitudes(mag: np.ndarray) -> MeasureStats:
    """The median and 90th percentile (``max`` NaN) of ``rho(|E|)`` from ``|G|`` alone.

    ``mag``: ``np.abs(G)`` of a square stack ``G`` ``(n, n, n_freq)``, C-contiguous float64,
    handed over (written over), with ``n >= 3``, more than 64 frequencies and at least
    :data:`_ROW_PASS_MIN` entries (:func:`_magnitude_rows_usable`). The same numbers as
    ``_rho_stats(FRF(f, G), tail=False)`` (the same operations on the same magnitudes: the
    row pass of :func:`_magnitude_rows`, the power steps and the exact roots), without
    ``G`` itself: a caller that needs only these statistics need not keep the complex
    stack (twice the memory of the magnitudes) while the bounds are tightened.
    """
    if not _magnitude_rows_usable(mag.shape):
        raise ValueError(f"internal error: magnitudes of shape {mag.shape} need the FRF path")
    return _rho_stats_many([None], tail=False, ratio=[False], mags=[mag])[0][0]


def _magnitude_rows_usable(shape: tuple[int, ...]) -> bool:
    """Whether :func:`_rho_stats_magnitudes` takes a stack of this shape (square, ``n >= 3``,
    more than 64 frequencies, at least :data:`_ROW_PASS_MIN` entries)."""
    return (len(shape) == 3 and shape[0] == shape[1] and shape[0] >= 3 and shape[2] > 64
            and shape[0] * shape[1] * shape[2] >= _ROW_PASS_MIN)


def _rho_stats(frf: FRF, *, tail: bool = True) -> tuple[MeasureStats, float]:
    """``MeasureStats`` of ``rho(|E|)`` and the fraction below 1 (see :func:`_rho_stats_ratio`)."""
    stats, frac, _ = _rho_stats_ratio(frf, tail=tail)
    return stats, frac


def _rho_stats_ratio(frf: FRF, *, tail: bool = True, ratio: bool = False
                     ) -> tuple[MeasureStats, float, float | None]:
    """``MeasureStats`` of ``rho(|E|)`` and the fraction below 1, with exact roots only
    where they decide a statistic; with ``ratio=True`` also the largest off-diagonal to
    diagonal ratio of ``frf`` from the same magnitudes (``None`` when it is not computed:
    a zero diagonal entry, ``n <= 2`` or few frequencies).

    The same numbers as ``MeasureStats.of(_interaction_bound(frf))`` and
    ``mean(rho < 1)``: cheap Collatz-Wielandt bounds for every frequency, tightened by
    further rounds on the frequencies whose bounds can reach the median's, the 90th
    percentile's or the maximum's rank, or straddle 1, then
    :func:`frfdecouple._linalg.perron_root` for the few still undecided (see
    :class:`_RhoBounds`). ``tail=False``: the median and 90th percentile only (``max``
    and the fraction NaN).
    """
    return _rho_stats_many([frf], tail=tail, ratio=[ratio])[0]


def _rho_stats_many(frfs: Sequence[FRF | None], *, tail: bool = True, ratio: list[bool],
                    mags: list[np.ndarray | None] | None = None
                    ) -> list[tuple[MeasureStats, float, float | None]]:
    """:func:`_rho_stats_ratio` of several square FRFs, the exact Perron roots of all of
    them in one batched call per matrix size (each root is the one the FRF alone gets).

    ``mags``: per FRF ``np.abs(frf.H)`` when already formed (C-contiguous float64, handed
    over: it is written over), else ``None``. An FRF given as ``None`` is known by its
    magnitudes alone (:func:`_rho_stats_magnitudes`).
    """
    mags = [None] * len(frfs) if mags is None else mags
    states = [_RhoBounds(f, tail=tail, ratio=r, mag=m)
              for f, r, m in zip(frfs, ratio, mags, strict=True)]
    live = [st for st in states if st.done is None]
    # small stacks of one size share their power steps (one call a step for all of them:
    # the per-call cost dominates there); large ones go one at a time, one magnitude
    # stack alive at a time
    groups: list[list[_RhoBounds]] = []
    for n in dict.fromkeys(st.n for st in live):
        same = [st for st in live if st.n == n]
        if n * n * sum(st.N for st in same) <= _RHO_SHARED_MAX:
            groups.append(same)
        else:
            groups.extend([st] for st in same)
    open_ = []
    spare: np.ndarray | None = None  # the last plant's magnitude stack, written over next
    for group in groups:
        one = (len(group) == 1 and group[0].given is None and spare is not None
               and spare.shape == group[0].shape)
        _group_bounds(group, spare if one else None)
        spare = group[0].mag if len(group) == 1 else None
        for st in group:
            idx = st.wanted()
            open_.append((st, idx, st.matrices(idx)))
            del st.mag, st.first
    for n in {st.n for st, _, _ in open_}:
        batch = [(st, idx, mats) for st, idx, mats in open_ if st.n == n and idx.size]
        if not batch:
            continue
        roots = _perron_of(np.concatenate([mats for _, _, mats in batch], axis=0))
        at = 0
        for st, idx, _ in batch:
            st.known[idx] = roots[at:at + idx.size]
            at += idx.size
    return [st.done if st.done is not None else st.finish() for st in states]


#: Largest number of magnitudes (``n^2`` times the frequencies, summed over the FRFs)
#: whose Perron bounds are computed in one shared stack (:func:`_rho_stats_many`).
_RHO_SHARED_MAX = 2**17


def _group_bounds(group: list[_RhoBounds], out: np.ndarray | None = None) -> None:
    """:func:`_shrinking_bounds` of FRFs of one size in one stack, frequencies side by side
    (one call a step for all of them; the bounds differ from those each gets alone, where
    the steps stop elsewhere, but they decide the same exact roots)."""
    if len(group) == 1:  # ``out``: a stack of its shape to write the magnitudes into
        st = group[0]
        st.fill(out)
        st.set_bounds(*_shrinking_bounds(st.mag, st.d, st.ok, st._need, st.first,
                                         _RHO_FIRST_CHECK if st.first is None else 0,
                                         small_d=st.small))
        return
    n = group[0].n
    cuts = np.cumsum([0] + [st.N for st in group])
    mag = np.empty((n, n, int(cuts[-1])))
    for st, a, b in zip(group, cuts[:-1], cuts[1:], strict=True):
        st.fill(mag[:, :, a:b])
    d = np.concatenate([st.d for st in group], axis=1)
    ok = np.concatenate([st.ok for st in group])

    def need(lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
        return np.concatenate([st._need(lower[a:b], upper[a:b])
                               for st, a, b in zip(group, cuts[:-1], cuts[1:], strict=True)])

    lower, upper, margin = _shrinking_bounds(mag, d, ok, need, check_from=_RHO_FIRST_CHECK,
                                             few=_RHO_EXACT_FEW * len(group),
                                             small_d=any(st.small for st in group))
    for st, a, b in zip(group, cuts[:-1], cuts[1:], strict=True):
        st.set_bounds(lower[a:b], upper[a:b], margin[a:b])


class _RhoBounds:
    """Collatz-Wielandt bounds on ``rho(|E|)`` of one FRF, tightened where they can decide
    a statistic, and the statistics once the exact roots of :meth:`wanted` are known.

    ``done`` holds the finished result of the small cases (``n <= 2``: closed forms; at
    most 64 frequencies: every root exactly), else ``None``.
    """

    def __init__(self, frf: FRF | None, *, tail: bool, ratio: bool,
                 mag: np.ndarray | None = None) -> None:
        # frf None: the magnitudes alone (see _rho_stats_magnitudes)
        if frf is None and mag is None:
            raise ValueError("internal error: Perron bounds need an FRF or its magnitudes")
        shape = self.shape = mag.shape if frf is None else frf.H.shape  # type: ignore[union-attr]
        N = self.N = shape[2]
        n = self.n = shape[0]
        self.tail = tail
        self.done: tuple[MeasureStats, float, float | None] | None = None
        if frf is not None and (n <= 2 or N <= 64):
            rho = _rho_small(frf) if n <= 2 else _rho_exact(frf)
            self.done = (MeasureStats.of(rho), float(np.mean(rho < 1.0)), None)
            return
        self.frf, self.ratio, self.given = frf, ratio, mag
        self.ranks = ({*_quantile_ranks(N, 0.5), *_quantile_ranks(N, 0.9)}
                      | ({N - 1} if tail else set()))

    def fill(self, out: np.ndarray | None = None) -> None:
        """The magnitudes (:func:`_magnitude_stack`, into ``out`` when given; from the
        magnitudes handed to the constructor when there are some)."""
        given, self.given = self.given, None
        filled = given is not None
        if given is not None:
            if out is None:
                out = given
            else:
                np.copyto(out, given)
        self.mag, self.d, self.ok, self.top, self.first, self.small = _magnitude_stack(
            self.frf, ratio=self.ratio, out=out, filled=filled)

    def set_bounds(self, lower: np.ndarray, upper: np.ndarray, margin: np.ndarray) -> None:
        """Keep the bounds of :func:`_shrinking_bounds`, widened by their margin."""
        # >= rho, and the scale of the rounding of the bounds and of the exact roots
        self.lower = lower - margin
        self.upper = upper + margin
        self.known = np.full(self.N, np.nan)
        self.known[~self.ok] = np.inf

    def _need(self, lower: np.ndarray, upper: np.ndarray, lo_s: np.ndarray | None = None,
              up_s: np.ndarray | None = None) -> np.ndarray:
        """Mask of the frequencies whose bounds (margins included) can reach a wanted rank
        or straddle 1 (``tail``), among those with a non-zero diagonal (``lo_s``, ``up_s``:
        the sorted bounds when already known)."""
        need = _undecided(lower, upper, self.ranks, lo_s, up_s)
        if self.tail:
            need |= (upper >= 1.0) & (lower < 1.0)
        need &= self.ok
        return need

    def wanted(self) -> np.ndarray:
        """The frequencies (non-zero diagonal) whose bounds can reach a wanted rank, or
        straddle 1 (``tail``): their exact roots decide the statistics."""
        lo_s = np.sort(self.lower)
        if lo_s.size and np.isnan(lo_s[-1]):
            # NaN bounds (sorted last): a power step overflowed, which _RHO_STEP_MAX should
            # prevent; those frequencies are left to the exact roots
            sick = np.isnan(self.lower)
            self.lower[sick], self.upper[sick] = 0.0, np.inf
            lo_s = np.sort(self.lower)
        self.sorted = lo_s, np.sort(self.upper)  # for finish() too
        return np.flatnonzero(self._need(self.lower, self.upper, *self.sorted))

    def matrices(self, idx: np.ndarray) -> np.ndarray:
        """``|E|`` at the frequencies ``idx``, ``(k, n, n)`` C-contiguous (frequency first,
        as :func:`_interaction_matrices` lays them out, by the same divisions: the same
        roots)."""
        with np.errstate(over="ignore"):  # a ratio above the float64 range: inf
            E = self.mag.take(idx, axis=2) / self.d[None, :, idx]
        return np.ascontiguousarray(np.moveaxis(E, 2, 0))

    def finish(self) -> tuple[MeasureStats, float, float | None]:
        """The statistics, the exact roots of :meth:`wanted` in ``known``."""
        N, lower, upper, known = self.N, self.lower, self.upper, self.known
        # the exact values of wanted() (``known``: every frequency whose interval meets a
        # rank's window holds its root, or inf at a zero diagonal) and the sorted bounds
        # wanted() took: _order_stats's statistics without sorting again
        got = _ranked(known, lower, upper, self.ranks, *self.sorted)
        stats = MeasureStats(median=_quantile_ranked(got, N, 0.5),
                             p90=_quantile_ranked(got, N, 0.9),
                             max=got[N - 1] if self.tail else math.nan)
        if not self.tail:
            return stats, math.nan, self.top
        sure = int(np.count_nonzero(upper < 1.0))
        open_ = np.flatnonzero((upper >= 1.0) & (lower < 1.0))
        n_below = sure + int(np.count_nonzero(known[open_] < 1.0))
        return stats, n_below / N, self.top


def interaction_bound(frf: Any) -> np.ndarray:
    """Perron root ``rho(|E|)`` of the interaction matrix per frequency (square plants).

    ``E = (G - diag G) diag(G)^-1``; ``rho(|E|)`` is the spectral radius of
    its element-wise magnitude. It bounds the structured singular value
    ``mu(E)`` (diagonal structure) from above, is invariant under any diagonal
    scaling of inputs and outputs and equals the smallest worst-case
    Gershgorin ratio achievable by such scaling. ``rho(|E|) < 1`` means
    generalised diagonal dominance. For 2x2 it is
    ``sqrt(|g12 g21| / |g11 g22|)``.

    Parameters
    ----------
    frf : FRF or control.FrequencyResponseData
        Square plant ``H[out, in, freq]``.

    Returns
    -------
    ndarray, shape (n_freq,)
        ``inf`` (with a ``DecouplingWarning``) where a diagonal element is 0,
        and likewise where a ratio ``|G_ij| / |G_jj|`` overflows float64
        (above about ``1.8e308``, for example ``|G_ij| = 1e300`` over
        ``|G_jj| = 1e-300``): ``|E|`` has no finite entry to take there, so
        the frequency counts as one without a usable diagonal.

    Raises
    ------
    ValueError
        For a non-square plant.
    TypeError
        When ``frf`` is neither an :class:`FRF` nor a python-control
        ``FrequencyResponseData``.

    Notes
    -----
    Computed for all frequencies at once by shifted power iteration and Noda steps
    with Collatz-Wielandt bounds (``frfdecouple._linalg.perron_root``), to a relative
    tolerance of ``1e-12``; closed form for 2x2.

    References
    ----------
    P. Grosdidier and M. Morari, "Interaction measures for systems under
    decentralized control", Automatica 22(3), 1986.
    S. Skogestad and I. Postlethwaite, *Multivariable Feedback Control*,
    2nd ed., Wiley 2005, section 10.6 (generalised diagonal dominance).

    Examples
    --------
    >>> import numpy as np
    >>> from frfdecouple import FRF, interaction_bound
    >>> G = np.array([[2.0, 0.5], [0.2, 1.0]])[:, :, None]
    >>> interaction_bound(FRF([1.0], G))  # sqrt(0.5 * 0.2 / (2 * 1))
    array([0.2236068])
    """
    return _interaction_bound(_frf(frf), quiet=False)


def _offdiagonal_energy(frf: FRF, quiet: bool) -> np.ndarray:
    # C order whatever the layout the FRF was built from (a Fortran-ordered or frequency-
    # first H): the sums over (out, in) below then add in one order, so the ratio is the
    # same bits for every layout (a no-op for the C-contiguous H of ordinary data)
    raw = np.abs(np.ascontiguousarray(frf.H))
    # a power of two near each frequency's largest entry (exact: the squares neither overflow
    # nor underflow). One unit for the whole grid, as before, left the squares of a
    # frequency some 1e155 below the grid's largest entry subnormal (a relative error of 5e-8
    # at 1e-158); on data whose frequencies lie within about 1e150 of each other the two
    # units give the same bits
    mag = raw / pow2_unit(raw.reshape(-1, raw.shape[2]), axis=0)
    mag2 = mag**2
    idx = np.arange(min(frf.n_out, frf.n_in))
    diag = mag[idx, idx]
    mag2[idx, idx] = 0.0  # off-diagonal part only
    off = np.sqrt(mag2.sum(axis=(0, 1)))
    dn = np.sqrt(np.sum(diag**2, axis=0))
    zero = dn == 0
    lost = None
    if zero.any():  # a zero diagonal, or one whose squares underflow on the common unit
        lost = np.flatnonzero(zero & np.any(raw[idx, idx] > 0, axis=0))
        zero[lost] = False
    if not quiet and np.any(zero):
        k = int(np.argmax(zero))
        warn(
            f"offdiagonal_energy: every diagonal element is zero at {frf.freq[k]:g} Hz "
            f"({int(zero.sum())} frequency/ies); the measure is inf there",
            stacklevel=3,
        )
    with np.errstate(divide="ignore", invalid="ignore"):
        out = np.where(dn > 0, off / np.where(dn > 0, dn, 1.0), np.inf)
    if lost is not None and lost.size:
        out[lost] = _energy_ratio(raw[:, :, lost], idx)
    return out


def _energy_ratio(mag: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """``||G - diag G||_F / ||diag G||_F`` from ``|G|`` ``(n_out, n_in, k)`` with a non-zero
    diagonal at each frequency, the two norms on units of their own per frequency: for the
    frequencies whose diagonal the plant's common unit lets underflow (an entry of another
    frequency, or an off-diagonal one, some 1e150 times larger). ``inf`` where the ratio
    overflows float64."""
    d = mag[idx, idx]  # (r, k), a copy
    off = mag.copy()
    off[idx, idx] = 0.0
    off = off.reshape(-1, off.shape[2])  # (n_out n_in, k)
    ud, uo = pow2_unit(d, axis=0), pow2_unit(off, axis=0)
    dn = np.sqrt(np.sum((d / ud) ** 2, axis=0))
    on = np.sqrt(np.sum((off / uo) ** 2, axis=0))
    shift = np.frexp(uo)[1] - np.frexp(ud)[1]  # the units' ratio as a power of two
    with np.errstate(over="ignore", under="ignore"):
        return np.asarray(np.ldexp(on / dn, shift))


def offdiagonal_energy(frf: Any) -> np.ndarray:
    """Off-diagonal energy ``||G - diag G||_F / ||diag G||_F`` per frequency.

    Parameters
    ----------
    frf : FRF or control.FrequencyResponseData
        Plant ``H[out, in, freq]``; for a non-square plant ``diag G`` is the
        leading diagonal ``G_ii``, ``i < min(n_out, n_in)``.

    Returns
    -------
    ndarray, shape (n_freq,)
        ``inf`` (with a ``DecouplingWarning``) where the whole diagonal is 0;
        ``inf`` also where the ratio overflows float64 (above about
        ``1.8e308``).

    Raises
    ------
    TypeError
        When ``frf`` is neither an :class:`FRF` nor a python-control
        ``FrequencyResponseData``.

    Examples
    --------
    >>> import numpy as np
    >>> from frfdecouple import FRF, offdiagonal_energy
    >>> G = np.array([[3.0, 1.0], [1.0, 4.0]])[:, :, None]
    >>> offdiagonal_energy(FRF([1.0], G))  # sqrt(2) / 5
    array([0.28284271])
    """
    return _offdiagonal_energy(_frf(frf), quiet=False)


# -- summary -----------------------------------------------------------------
def _quantile(values: np.ndarray, q: float) -> float:
    """Linear-interpolation quantile that handles ``inf`` (NaN values are ignored)."""
    v = np.sort(values[~np.isnan(values)])
    if v.size == 0:
        return float("nan")
    return _quantile_ranked({k: float(v[k]) for k in _quantile_ranks(v.size, q)}, v.size, q)


def _quantile_ranks(n: int, q: float) -> tuple[int, int]:
    lo = int(math.floor(q * (n - 1)))
    return lo, min(lo + 1, n - 1)


def _quantile_ranked(sorted_at: Mapping[int, float], n: int, q: float) -> float:
    """:func:`_quantile` from the order statistics it needs (``sorted_at[k]``)."""
    pos = q * (n - 1)
    lo = int(math.floor(pos))
    hi = min(lo + 1, n - 1)
    t = pos - lo
    a, b = float(sorted_at[lo]), float(sorted_at[hi])
    if t == 0 or a == b:
        return a
    if not np.isfinite(b):
        return b
    return a + (b - a) * t


@dataclass(frozen=True)
class MeasureStats:
    """Median, 90th percentile and maximum of one measure over a band.

    NaN values (frequencies where the measure is undefined) are ignored; an
    ``inf`` (a zero diagonal element, or a ratio to it that overflows float64)
    is kept, so a ``max`` of ``inf`` says the band contains such a frequency.

    Attributes
    ----------
    median, p90 : float
        The 50th and 90th percentiles over the band's frequencies, interpolated
        linearly between order statistics (``numpy.percentile``'s default
        method; an ``inf`` neighbour gives ``inf``).
    max : float
        The largest value (``inf`` included).
    """

    median: float
    p90: float
    max: float

    @classmethod
    def of(cls, values: np.ndarray) -> MeasureStats:
        """Statistics of a 1-D array of per-frequency values."""
        v = np.asarray(values, dtype=float).ravel()
        finite_or_inf = v[~np.isnan(v)]
        mx = float(np.max(finite_or_inf)) if finite_or_inf.size else float("nan")
        return cls(median=_quantile(v, 0.5), p90=_quantile(v, 0.9), max=mx)

    def to_dict(self) -> dict[str, float | str]:
        """JSON-serialisable dictionary (non-finite values as the strings ``"inf"``, ``"nan"``)."""
        return {k: _json_float(getattr(self, k)) for k in ("median", "p90", "max")}


def _json_float(x: float) -> float | str:
    return float(x) if np.isfinite(x) else str(float(x))


@dataclass(frozen=True)
class InteractionSummary:
    """Interaction of a square plant over a frequency band.

    Attributes
    ----------
    stats : mapping of str to MeasureStats
        Read-only; keyed by ``"interaction_bound"`` (``rho(|E|)``), ``"gershgorin_row"``
        and ``"gershgorin_column"`` (per frequency, the worst row / column
        ratio), ``"rga_number"`` and ``"offdiagonal_energy"``; see
        :data:`MEASURES`. ``rho(|E|)`` is computed with the summary, the other
        measures when first read.
    dominant_fraction : float
        Fraction of the band's frequencies with ``rho(|E|) < 1``
        (generalised diagonal dominance).
    band : tuple of float or None
        The band in Hz (edges inclusive); ``None``: all frequencies.
    n_freq : int
        Number of frequencies in the band.
    freq_range : tuple of float
        Lowest and highest frequency of the data inside the band (Hz).
    """

    stats: Mapping[str, MeasureStats]
    dominant_fraction: float
    band: tuple[float, float] | None
    n_freq: int
    freq_range: tuple[float, float] = field(default=(float("nan"), float("nan")))

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable dictionary (non-finite values as strings)."""
        return {
            "band": None if self.band is None else [float(self.band[0]), float(self.band[1])],
            "n_freq": int(self.n_freq),
            "freq_range": [float(self.freq_range[0]), float(self.freq_range[1])],
            "dominant_fraction": _json_float(self.dominant_fraction),
            "stats": {k: v.to_dict() for k, v in self.stats.items()},
        }

    def table(self) -> str:
        """The statistics as an aligned text table, one row per measure."""
        width = max(len(k) for k in self.stats)
        lines = [f"{'measure':<{width}}  {'median':>10}  {'p90':>10}  {'max':>10}"]
        for key, st in self.stats.items():
            lines.append(
                f"{key:<{width}}  {st.median:>10.4g}  {st.p90:>10.4g}  {st.max:>10.4g}"
            )
        return "\n".join(lines)

    def summary(self) -> str:
        """A readable report: the band, the dominant fraction and :meth:`table`.

        Examples
        --------
        >>> from frfdecouple import interaction_summary
        >>> from frfdecouple.examples import paper_example
        >>> text = interaction_summary(paper_example(n_freq=200).frf).summary()
        >>> text.splitlines()[0].startswith("Interaction summary over all frequencies")
        True
        """
        return str(self)

    def __str__(self) -> str:
        if self.band is None:
            where = "all frequencies"
        else:
            where = f"band {self.band[0]:g}-{self.band[1]:g} Hz"
        head = (
            f"Interaction summary over {where} ({self.n_freq} frequencies, "
            f"{self.freq_range[0]:g}-{self.freq_range[1]:g} Hz)\n"
            f"generalised diagonal dominance (rho(|E|) < 1) at "
            f"{100 * self.dominant_fraction:.1f}% of the frequencies\n"
        )
        return head + self.table()


def interaction_summary(
    frf: Any, band: tuple[float, float] | None = None, *, _quiet: bool = False
) -> InteractionSummary:
    """Median, 90th percentile and maximum of each interaction measure over a band.

    Parameters
    ----------
    frf : FRF or control.FrequencyResponseData
        Square plant ``H[out, in, freq]``.
    band : (float, float), optional
        Band in Hz, edges inclusive; default all frequencies.

    Returns
    -------
    InteractionSummary

    Raises
    ------
    ValueError
        For a non-square plant (the scaling-invariant measures need a diagonal
        to pair each output with one input; use :func:`rga` or
        :func:`offdiagonal_energy` per frequency, or decouple to ``r``
        channels first), or a band holding no frequency of the data.
    TypeError
        When ``frf`` is neither an :class:`FRF` nor a python-control
        ``FrequencyResponseData``, or ``band`` is not a pair of numbers.

    Notes
    -----
    A zero diagonal element makes the diagonal-based measures ``inf`` at that
    frequency: one ``DecouplingWarning`` names the first such frequency.
    ``rho(|E|)`` is ``inf`` too where a ratio ``|G_ij| / |G_jj|`` overflows
    float64 (another ``DecouplingWarning`` names the first such frequency),
    so such a frequency counts as one above 1 in ``dominant_fraction``.
    Frequencies where the plant is singular give a NaN RGA number, which is
    left out of its statistics.

    Examples
    --------
    >>> import numpy as np
    >>> from frfdecouple import FRF, interaction_summary
    >>> f = np.linspace(1.0, 10.0, 10)
    >>> G = np.array([[2.0, 0.5], [0.2, 1.0]])[:, :, None] * np.ones(10)
    >>> s = interaction_summary(FRF(f, G), band=(2.0, 8.0))
    >>> s.n_freq, round(s.stats["interaction_bound"].median, 4), s.dominant_fraction
    (7, 0.2236, 1.0)
    """
    frf = _frf(frf)
    _require_square(frf, "interaction_summary")
    if band is not None:
        band = _check_band(frf, band)
    summary, _ = _summary_ratio(frf, band, quiet=_quiet, stacklevel=4)
    return summary


def _summary_ratio(frf: FRF, band: tuple[float, float] | None, *, quiet: bool = True,
                   ratio: bool = False, stacklevel: int = 3
                   ) -> tuple[InteractionSummary, float | None]:
    """:func:`interaction_summary` of a square FRF and a checked band; ``ratio=True``: also
    the largest off-diagonal to diagonal ratio of the whole grid from the same magnitudes,
    when the band holds every frequency (``None`` when not computed)."""
    return _summaries_ratio([frf], band, quiet=quiet, ratio=[ratio],
                            stacklevel=stacklevel + 1)[0]


def _summaries_ratio(frfs: list[FRF], band: tuple[float, float] | None, *, quiet: bool = True,
                     ratio: list[bool], stacklevel: int = 3,
                     mags: list[np.ndarray | None] | None = None
                     ) -> list[tuple[InteractionSummary, float | None]]:
    """:func:`_summary_ratio` of several square FRFs on the same band, their exact Perron
    roots computed together (:func:`_rho_stats_many`). ``mags``: per FRF ``np.abs(frf.H)``
    on its whole grid when already formed (handed over; used when the band is the grid)."""
    mags = [None] * len(frfs) if mags is None else mags
    subs, wholes = [], []
    for frf in frfs:
        if band is not None:
            mask = frf.band_mask(band[0], band[1])
            whole = bool(mask.all())
            sub = frf if whole else frf.select(mask)
        else:
            whole, sub = True, frf
        if not quiet:  # the message only to warn: a quiet summary does not form it
            # the diagonal entries themselves: a complex entry is zero exactly where its
            # modulus is (the mask of _diag, without the moduli of the diagonal)
            idx = np.arange(min(sub.n_out, sub.n_in))
            msg = _zero_diag_message(sub, sub.H[idx, idx], "interaction_summary")
            if msg is not None:
                warn(msg, stacklevel=stacklevel)
        subs.append(sub)
        wholes.append(whole)
    got = _rho_stats_many(subs, ratio=[r and w for r, w in zip(ratio, wholes, strict=True)],
                          mags=[m if w else None for m, w in zip(mags, wholes, strict=True)])
    out = []
    for frf, sub, (rho_stats, dominant, top) in zip(frfs, subs, got, strict=True):
        if not quiet and not rho_stats.max < np.inf:  # an inf: a zero diagonal, or overflow
            msg = _overflow_message(sub, "interaction_summary")
            if msg is not None:
                warn(msg, stacklevel=stacklevel)
        summary = InteractionSummary(
            stats=_SummaryStats(rho_stats, frf, band),
            dominant_fraction=dominant,
            band=band,
            n_freq=int(sub.n_freq),
            freq_range=(float(sub.freq[0]), float(sub.freq[-1])),
        )
        out.append((summary, top))
    return out


def _other_stats(frf: FRF, band: tuple[float, float] | None) -> dict[str, MeasureStats]:
    """The statistics of every measure but ``rho(|E|)`` over the band (warnings silenced)."""
    sub = frf if band is None else frf.select(frf.band_mask(band[0], band[1]))
    g_row = _gershgorin(sub, "row", quiet=True)
    g_col = _gershgorin(sub, "column", quiet=True)
    energy = _offdiagonal_energy(sub, quiet=True)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rnum = rga_number(sub)
    return {
        "gershgorin_row": MeasureStats.of(np.max(g_row, axis=0)),
        "gershgorin_column": MeasureStats.of(np.max(g_col, axis=0)),
        "rga_number": MeasureStats.of(rnum),
        "offdiagonal_energy": MeasureStats.of(energy),
    }


class _SummaryStats(Mapping[str, MeasureStats]):
    """:attr:`InteractionSummary.stats`: ``rho(|E|)`` computed at once, the other measures
    on first access (then kept).

    A read-only mapping with the keys of :data:`MEASURES` in their order; it compares equal
    to the plain dictionary of the same statistics and pickles as one. What a decoupling
    reports (the median and 90th percentile of ``rho(|E|)`` and the warnings on them) is
    eager; the RGA number (a batched inverse per frequency), the Gershgorin ratios and the
    off-diagonal energy are computed when first read.
    """

    __slots__ = ("_rho", "_frf", "_band", "_done")

    def __init__(self, rho: MeasureStats, frf: FRF, band: tuple[float, float] | None) -> None:
        self._rho = rho
        self._frf = frf
        self._band = band
        self._done: dict[str, MeasureStats] | None = None

    def _all(self) -> dict[str, MeasureStats]:
        if self._done is None:
            other = _other_stats(self._frf, self._band)
            self._done = {k: self._rho if k == "interaction_bound" else other[k]
                          for k in MEASURES}
        return self._done

    def __getitem__(self, key: str) -> MeasureStats:
        if key == "interaction_bound":
            return self._rho
        return self._all()[key]

    def __iter__(self) -> Iterator[str]:
        return iter(MEASURES)

    def __len__(self) -> int:
        return len(MEASURES)

    def __contains__(self, key: object) -> bool:
        return key in MEASURES

    def __repr__(self) -> str:
        return repr(self._all())

    def __reduce__(self) -> tuple[Any, ...]:
        return (dict, (dict(self._all()),))
