"""Channels in units far apart: the power-of-two scalings that balance a plant whose rows
or columns spread widely (see
[method, section 3](../../../docs/method.md#channels-in-units-far-apart)), read alike by
:func:`~frfdecouple.decouple`, :func:`~frfdecouple.apply`, the robust search and the block
and sets decouplings."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..data import FRF
from ..preprocessing import equilibrate

__all__ = ["UNIT_SPREAD_MAX", "UNIT_PROBE", "unit_probe", "unit_scalings_of"]

#: Spread (largest over smallest, a power of two) of the exact power-of-two scalings that
#: balance the rows, or the columns, of the plant's magnitudes above which :func:`decouple`
#: fits the balanced plant instead of the plant in its units (see :func:`_unit_scalings`).
#: Every example plant of the project spreads over at most ``2^4``. Between ``2^8`` and
#: ``2^20`` (the threshold until session 14): an exact 4 x 4 plant with channels ``10^2.5``
#: and ``10^4`` apart (six seeds each), fitted in the data's units, kept a median
#: ``rho(|E|)`` of 7.8e-14 to 1.1e-11, fitted balanced 8e-15 to 6e-13; with noise of 1e-3
#: and 1e-2 relative to each channel the two fits' medians differ by a percent either way
#: (six seeds): the balanced fit does not depend on the units.
UNIT_SPREAD_MAX = 2.0**8
#: Frequencies of the band (evenly spaced) from which :func:`_unit_scalings` estimates the
#: scalings: only their order of magnitude matters.
UNIT_PROBE = 64


def _band_slice(frf: FRF, band: tuple[float, float] | None) -> slice:
    """The frequencies of ``band`` (edges inclusive; all for ``None``) as a slice.

    The grid is strictly increasing, so a band is a contiguous range: a slice gives views
    (C-contiguous along frequency), where a boolean mask copies.
    """
    if band is None:
        return slice(None)
    lo, hi = int(np.searchsorted(frf.freq, band[0], side="left")), int(
        np.searchsorted(frf.freq, band[1], side="right"))
    return slice(lo, hi)


def unit_probe(frf: FRF, band: tuple[float, float] | None) -> np.ndarray:
    """``H`` at :data:`UNIT_PROBE` evenly spaced frequencies of the band (all when fewer),
    the samples :func:`unit_scalings_of` reads."""
    sel = _band_slice(frf, band)
    nb = len(range(*sel.indices(frf.n_freq)))
    idx = np.unique(np.linspace(0, nb - 1, min(nb, UNIT_PROBE)).round().astype(int))
    return frf.H[:, :, sel][:, :, idx]


def _unit_scalings(frf: FRF, band: tuple[float, float] | None
                   ) -> tuple[np.ndarray, np.ndarray] | None:
    """:func:`unit_scalings_of` the plant on its :func:`unit_probe` of the band."""
    return unit_scalings_of([unit_probe(frf, band)])


def unit_scalings_of(stacks: Sequence[np.ndarray]) -> tuple[np.ndarray, np.ndarray] | None:
    """Powers of two ``(d_out, d_in)`` balancing a plant whose channels are in units far
    apart, or ``None`` (usually).

    ``stacks``: samples ``(n_out, n_in, k)`` of the plant (of several sets of the same
    channels: their frequencies side by side). The scalings of
    :func:`frfdecouple.preprocessing.equilibrate`, rounded to powers of two (exact to apply
    and undo), when the rows' or the columns' spread more than :data:`UNIT_SPREAD_MAX`. The
    least-squares fit in the data's units then all but ignores the small channels (they
    weigh ``spread^-2`` in the objective): measured on an exact 3 x 3 plant with outputs
    scaled ``1, 10^-e, 10^(e/2)`` (a spread of ``10^(1.5 e)``), the decoupled plant's median
    ``rho(|E|)`` fitted in the data's units was 5e-14 at ``e = 0``, 6.9e-13 at ``e = 3``,
    4.5e-12 at ``e = 4``, 1e-8 at ``e = 6``, 1e-4 at ``e = 9`` and 2.4 (no decoupling) at
    ``e = 10``; fitted balanced, below 1e-14 at every ``e`` from 4 to 40. Every example
    plant of the project spreads over at most ``2^4``, far below the threshold (their fits
    keep their bits).
    """
    probe = np.concatenate(list(stacks), axis=2)
    return None if _units_near(probe) else _units_solved(probe)


def _units_solved(probe: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """:func:`unit_scalings_of` by the scalings' solve (without :func:`_units_near`'s
    shortcut)."""
    d_out, d_in = equilibrate(probe)
    e_out, e_in = np.rint(np.log2(d_out)), np.rint(np.log2(d_in))
    if max(np.ptp(e_out), np.ptp(e_in)) <= np.log2(UNIT_SPREAD_MAX):
        return None
    # centred, so that the balanced plant stays near the data's own magnitudes
    e_out -= np.rint(np.median(e_out))
    e_in -= np.rint(np.median(e_in))
    return np.ldexp(1.0, e_out.astype(int)), np.ldexp(1.0, e_in.astype(int))


def _units_near(probe: np.ndarray) -> bool:
    """True when :func:`unit_scalings_of` is sure to return ``None`` without solving for the
    scalings: every entry's RMS magnitude ``M_ij`` over the probe is positive, in the range
    where its squares are exact to rounding, and the largest over the smallest is at most
    ``UNIT_SPREAD_MAX / 2^0.5``.

    With every ``M_ij > 0`` the minimum-norm least squares of
    :func:`~frfdecouple.preprocessing.equilibrate` gives ``log d_out_i = c - mean_j log M_ij``
    (and so for ``d_in``), so the rows' and the columns' ``log2`` scalings spread over at
    most ``log2(max M / min M)``; rounded to integers, over at most that plus one, which is
    within ``log2(UNIT_SPREAD_MAX)`` here with half a binade to spare for the solve's
    rounding. The full solve (a pseudo-inverse of ``n_out n_in`` equations: 29 ms on
    64 x 64) then only runs for plants whose entries spread more.
    """
    with np.errstate(all="ignore"):
        M = np.sqrt(np.mean(np.abs(probe) ** 2, axis=2))
    lo, hi = M.min(initial=np.inf), M.max(initial=0.0)
    return bool(lo > 2.0**-500 and hi < 2.0**500
                and np.log2(hi / lo) <= np.log2(UNIT_SPREAD_MAX) - 0.5)


def _unit_notes(units: tuple[np.ndarray, np.ndarray] | None) -> tuple[str, ...]:
    """The note of a fit of a plant balanced by :func:`_unit_scalings` (none without)."""
    if units is None:
        return ()
    d_out, d_in = units
    spread = max(float(d_out.max() / d_out.min()), float(d_in.max() / d_in.min()))
    return (f"the channels are in units far apart (their balancing scalings spread over "
            f"2^{int(np.log2(spread))}, more than 2^{int(np.log2(UNIT_SPREAD_MAX))}): the "
            "decomposition was fitted to the plant with its rows and columns scaled by exact "
            "powers of two to balance them, and Ty, Tu mapped back; rel_error is in the "
            "data's units",)
