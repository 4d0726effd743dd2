"""Named residual-weighting strategies for the CPD fit (``decouple(..., weights="name")``).

A weight per entry ``W[i, j, k]`` multiplies the residual ``H - Ty S Tu`` of
entry ``(i, j)`` at frequency ``k`` (real and imaginary parts alike), which
turns the fit into a weighted least-squares CPD (see
[method, section 3](../../../docs/method.md#3-preprocessing)).
A weight that is the same for every entry of a frequency slice is absorbed
by the SISO channels and only changes which frequencies dominate; a weight
that differs between entries changes which entries dominate.

Every strategy returns finite, non-negative weights of the shape of ``H``;
their overall scale is irrelevant to the fit (they are normalised to a
median of 1 over the non-zero weights, so printed numbers are comparable).
They combine with the per-frequency ``weighting`` (Butterworth etc.) and the
integrator removal of :func:`frfdecouple.decouple` by multiplication.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from .._errors import check_real
from .._scaling import pow2_unit_outside
from ..data import FRF
from ._weighting import frequency_weight

__all__ = [
    "strategy_weights",
    "weighting_strategies",
    "applicable_strategies",
    "slice_weighting",
    "STRATEGIES",
    "RELATIVE_WINDOW",
    "RELATIVE_FLOOR",
    "STD_FLOOR",
    "COHERENCE_MAX",
]

#: Half-width in octaves of the smoothing window of the ``"relative"`` strategy.
RELATIVE_WINDOW = 1.0 / 12.0
#: Floor of the ``"relative"`` strategy, relative to the RMS entry magnitude of the slice.
RELATIVE_FLOOR = 0.1
#: Floor of the ``"std"`` strategy, relative to the median positive ``std``.
STD_FLOOR = 1e-3
#: Largest squared coherence used by the ``"coherence"`` strategy (caps the SNR at
#: ``COHERENCE_MAX / (1 - COHERENCE_MAX)``).
COHERENCE_MAX = 1.0 - 1e-4

#: A floor whose product with the scale it is relative to overflows.
_FLOOR_TOO_LARGE = ("floor = {fl:g} times {of} overflows the float range (every weight would be "
                    "1 / inf = 0); choose a smaller floor")

#: The strategies: name -> one-line description (display order).
STRATEGIES: dict[str, str] = {
    "none": "all ones: the published, unweighted CPD",
    "slice": "each frequency slice divided by its Frobenius norm (every frequency counts equally)",
    "relative": "each entry divided by its own magnitude, smoothed over frequency, with a floor",
    "std": "1 / std: maximum likelihood for Gaussian noise (needs frf.std)",
    "coherence": "sqrt(SNR) of each output from its coherence over the output row's magnitude "
                 "(needs frf.coherence)",
}


def weighting_strategies() -> tuple[str, ...]:
    """Names of the residual-weighting strategies, in display order.

    ``"none"``, ``"slice"``, ``"relative"``, ``"std"``, ``"coherence"``; see
    :func:`strategy_weights` for each one's definition, rationale and source.

    Examples
    --------
    >>> from frfdecouple import weighting_strategies
    >>> weighting_strategies()
    ('none', 'slice', 'relative', 'std', 'coherence')
    """
    return tuple(STRATEGIES)


def applicable_strategies(frf: FRF) -> tuple[str, ...]:
    """The strategies the data support (``"std"`` needs ``std``, ``"coherence"`` ``coherence``).

    Raises ``TypeError`` for ``frf`` that is not an FRF.
    """
    if not isinstance(frf, FRF):  # (an AttributeError on .std)
        raise TypeError(f"frf must be an FRF, got {type(frf).__name__}")
    out = []
    for name in STRATEGIES:
        if name == "std" and frf.std is None:
            continue
        if name == "coherence" and frf.coherence is None:
            continue
        out.append(name)
    return tuple(out)


def _smooth_log(freq: np.ndarray, values: np.ndarray, half_octaves: float) -> np.ndarray:
    """Centred moving average over ``[f 2^-h, f 2^h]`` along the last axis (window in octaves).

    Frequencies at or below 0 Hz are not smoothed (they have no octave); the
    window is truncated at the ends of the grid. Implemented with cumulative
    sums, ``O(n_freq)``.
    """
    f = np.asarray(freq, dtype=float)
    pos = f > 0
    if half_octaves <= 0 or not pos.any():
        return np.array(values, dtype=float, copy=True)
    every = bool(pos.all())  # the usual grid: no copy of the values, no scatter of the result
    fp = f if every else f[pos]
    vp = np.asarray(values, dtype=float) if every else values[..., pos]
    # a window wider than the float range (2^1024, about 308 decades either side) is the
    # whole grid: 2.0 ** 1e300 raised OverflowError
    factor = 2.0 ** half_octaves if half_octaves < 1024 else np.inf
    with np.errstate(over="ignore"):
        lo = np.searchsorted(fp, fp / factor, side="left")
        hi = np.searchsorted(fp, fp * factor, side="right")
    # the running sums after a leading zero, summed in place (the same sums in the same order)
    csum = np.empty(vp.shape[:-1] + (vp.shape[-1] + 1,))
    csum[..., 0] = 0.0
    np.cumsum(vp, axis=-1, out=csum[..., 1:])
    smooth = np.take(csum, hi, axis=-1)
    smooth -= np.take(csum, lo, axis=-1)
    smooth /= hi - lo
    if every:
        return smooth
    out = np.array(values, dtype=float, copy=True)
    out[..., pos] = smooth
    return out


def _magnitudes(H: np.ndarray) -> np.ndarray:
    """``|H|``, divided by an exact power of two when its largest entry leaves the safe range
    (:func:`frfdecouple._scaling.pow2_unit_outside`; data inside keep their bits).

    Every strategy read from the magnitudes (``"slice"``, ``"relative"``, ``"coherence"``)
    is normalised to the median of its weights, so it does not depend on a common scale of
    ``|H|``; their squares overflowed for data in units of 1e300 and underflowed to zero
    weights for data in units of 1e-300.
    """
    mag = np.abs(H)
    unit = pow2_unit_outside(float(mag.max()) if mag.size else 0.0)
    return mag if unit == 1.0 else mag / unit


#: Norms below this (0 included) may come from squares that lost digits or vanished: they
#: are recomputed over an exact power of two (:func:`_rescued`).
_SQUARES_MIN = 2.0**-500
#: Per-slice scales (a slice or row norm, a floor) at least this give weights ``1 / scale``
#: that are floats; below it the weights are checked (:func:`_refuse_beyond_range`).
_SCALE_MIN = 2.0**-1000


def _rescued(x: np.ndarray, norm: np.ndarray, axis: tuple[int, ...] | int,
             mean: bool = False) -> np.ndarray:
    """``norm`` (``sqrt`` of the sum, or the ``mean``, of ``x**2`` over ``axis``) with its
    values below :data:`_SQUARES_MIN` recomputed over the power of two nearest each group's
    largest entry, so they neither lose digits nor vanish (a slice 1e-170 below the largest
    of its plant had norm 0 and weight 0). Values above keep their bits (not touched)."""
    small = ~(norm >= _SQUARES_MIN)
    if not small.any():
        return norm
    top = np.max(x, axis=axis, keepdims=True)
    unit = np.where(top > 0, np.exp2(np.clip(np.round(np.log2(np.where(top > 0, top, 1.0))),
                                             -1000, 1000)), 1.0)
    sq = (x / unit) ** 2
    red = np.mean(sq, axis=axis) if mean else np.sum(sq, axis=axis)
    new = np.sqrt(red) * np.squeeze(unit, axis=axis)
    out = np.array(norm, dtype=float, copy=True)
    out[small] = new[small]
    return out


def _refuse_beyond_range(name: str, frf: FRF, zero: np.ndarray, W: np.ndarray) -> None:
    """Refuse weights that are no floats: ``W`` (per slice, per row or per entry, frequency
    last) not finite, or a frequency slice (``zero`` of shape ``(n_freq,)``) or an output row
    of one (``(n_out, n_freq)``) of zero scale that holds data. Its magnitudes then lie more
    than the float range below the largest of the plant, and its weight ``1 / |H|`` came
    out 0 (that data silently unweighted) or inf with an overflow RuntimeWarning. All-zero
    slices and rows keep their documented weight 0. Called only where a scale was below
    :data:`_SCALE_MIN`: ordinary data are not looked at twice."""
    bad = ~np.isfinite(W)
    k_bad = np.flatnonzero(np.any(bad, axis=tuple(range(bad.ndim - 1)))) if bad.ndim > 1 \
        else np.flatnonzero(bad)
    if k_bad.size == 0 and zero.any():
        H = np.asarray(frf.H)
        if zero.ndim == 1:
            data = np.zeros(zero.shape, dtype=bool)
            data[zero] = np.any(H[:, :, zero] != 0, axis=(0, 1))
        else:
            data = zero & np.any(H != 0, axis=1)
        k_bad = np.flatnonzero(np.any(data, axis=0) if data.ndim > 1 else data)
    if k_bad.size:
        k = int(k_bad[0])
        H = np.asarray(frf.H)
        part = np.maximum(np.abs(H.real), np.abs(H.imag))  # (|H| of 1e308 + 1e308j is inf)
        here = part[:, :, k][part[:, :, k] > 0]
        where = ("its neighbours lie far" if here.size == 0 else  # (smoothed into a zero slice)
                 f"an entry lies {np.log10(float(part.max())) - np.log10(float(here.min())):.0f}"
                 " decades")
        raise ValueError(
            f"weighting strategy {name!r}: |H| spans too many decades for its weights (at "
            f"{float(frf.freq[k]):g} Hz {where} below the largest; "
            "the weights 1 / |H| are formed in one "
            "scale, which holds about 300 decades); band the data (frf.band(...)), rescale "
            "its channels, or use 'none'"
        )


def _slice_weights(mag: np.ndarray) -> np.ndarray:
    """The ``"slice"`` weight of every frequency, ``(n_freq,)``, from ``|H|``, normalised.

    Normalised to the median of the positive weights, as :func:`_normalised` normalises
    them broadcast to every entry: each weight repeated ``n_out n_in`` times has the same
    two middle values, so the same median and bit for bit the same weights.
    """
    norm = _slice_norms(mag)
    return _slice_weights_of(norm)


def _checked_slice_weights(frf: FRF, mag: np.ndarray) -> np.ndarray:
    """:func:`_slice_weights` of ``frf`` (``mag`` its :func:`_magnitudes`), refused where a
    slice's norm is too small for its weight to be a float (:func:`_refuse_beyond_range`)."""
    norm = _slice_norms(mag)
    w = _slice_weights_of(norm)
    if not np.all(norm >= _SCALE_MIN):
        _refuse_beyond_range("slice", frf, norm == 0, w)
    return w


def _slice_norms(mag: np.ndarray) -> np.ndarray:
    """The Frobenius norm of every frequency slice of ``|H|``, ``(n_freq,)`` (small ones
    :func:`_rescued`)."""
    return _rescued(mag, np.asarray(np.sqrt(np.sum(mag**2, axis=(0, 1)))), (0, 1))


def _slice_weights_of(norm: np.ndarray) -> np.ndarray:
    """:func:`_slice_weights` from the slice norms (not finite for a norm near the smallest
    floats: see :func:`_refuse_beyond_range`)."""
    with np.errstate(divide="ignore", over="ignore", invalid="ignore"):
        w = np.where(norm > 0, 1.0 / np.where(norm > 0, norm, 1.0), 0.0)
    pos = w[w > 0]
    if pos.size:
        w = w / float(np.median(pos))
    return np.ascontiguousarray(w, dtype=np.float64)


def _normalised(W: np.ndarray, in_place: bool = False) -> np.ndarray:
    """``W`` divided by the median of its positive entries (unchanged when none is).

    ``in_place``: ``W`` is a C-contiguous float64 array of the caller's own, divided in place
    (the same quotients; the median is that of the same positive entries, selected in their
    copy).
    """
    pos = W[W > 0]
    if pos.size:
        med = float(np.median(pos, overwrite_input=True))
        if in_place and W.dtype == np.float64 and W.flags.c_contiguous:
            W /= med
            return W
        W = W / med
    return np.ascontiguousarray(W, dtype=np.float64)


def strategy_weights(
    frf: FRF,
    name: str,
    *,
    window: float = RELATIVE_WINDOW,
    floor: float | None = None,
) -> np.ndarray:
    """Residual weights ``(n_out, n_in, n_freq)`` of a named strategy.

    Parameters
    ----------
    frf : FRF
        The FRF to be fitted.
    name : str
        One of :func:`weighting_strategies`:

        ``"none"``
            All ones: the published, unweighted least-squares CPD. Large
            entries (resonances, the rigid-body low-frequency range) dominate
            the fit.
        ``"slice"``
            ``W[:, :, k] = 1 / ||H[:, :, k]||_F`` (0 for an all-zero slice).
            A scalar per frequency, so it is absorbed by the SISO channels
            for exactly decouplable data; on real data it makes every
            frequency count equally instead of letting a few resonance
            peaks decide the transforms (the normalisation of each slice
            used for multi-frequency joint diagonalisation, e.g. Cardoso and
            Souloumiac, SIAM J. Matrix Anal. Appl. 17(1), 1996).
        ``"relative"``
            ``W[i, j, k] = 1 / max(m_ij(f_k), floor * rms(f_k))`` where
            ``m_ij`` is ``|H_ij|`` averaged over a window of ``window``
            octaves either side of each frequency (default 1/12 octave, a
            window one sixth of an octave wide: narrow enough to follow a
            resolution) and ``rms(f_k)`` is the RMS entry magnitude of the
            smoothed slice; ``floor`` defaults to :data:`RELATIVE_FLOOR`
            (0.1), so an entry much smaller than its slice (a near-zero
            coupling term, a diagonal element through an anti-resonance)
            gets at most ten times the weight of a typical entry and cannot
            explode. The residual is then (close to) a relative error per
            entry: small couplings count as much as the large diagonal
            terms, which is what a dominance measure such as ``rho(|E|)``
            rewards. Relative (logarithmic) error criteria for FRF fitting:
            R. Pintelon and J. Schoukens, *System Identification: A
            Frequency Domain Approach*, 2nd ed., Wiley-IEEE 2012, section
            9.13 (logarithmic least squares).
        ``"std"``
            ``W = 1 / max(std, floor * median(std > 0))`` with ``floor``
            default :data:`STD_FLOOR` (1e-3): for independent circular
            complex Gaussian errors of known standard deviation the
            maximum-likelihood estimate is this weighted least-squares fit
            (Pintelon and Schoukens 2012, chapter 7 and section 9.2). The
            floor keeps an entry reported as noise-free from taking all the
            weight. Needs ``frf.std`` (for example from
            :func:`frfdecouple.estimate_frf`).
        ``"coherence"``
            ``W[i, j, k] = sqrt(g_i / (1 - g_i)) / ||H[i, :, k]||`` with
            ``g_i = min(coherence[i, k], 1 - 1e-4)``, the multiple coherence
            of output ``i``. ``g / (1 - g)`` is the signal-to-noise ratio of
            that output (coherent over non-coherent output power), and the
            normalised random error of an H1 estimate is
            ``sqrt(1 - g) / sqrt(2 n_d g)`` (J. S. Bendat and A. G. Piersol,
            *Random Data: Analysis and Measurement Procedures*, 4th ed.,
            Wiley 2010, sections 9.2.4 and 9.3.4). With uncorrelated inputs
            of equal spectra the coherent power of output ``i`` is
            proportional to ``||H[i, :, k]||^2``, so this weight is
            proportional to ``1 / std`` of the entries of row ``i``: the
            maximum-likelihood weighting estimated from the coherence alone.
            Needs ``frf.coherence``.
    window : float
        Half-width in octaves of the ``"relative"`` smoothing (``>= 0``; 0
        disables smoothing).
    floor : float, optional
        Floor of ``"relative"`` (default :data:`RELATIVE_FLOOR`) or ``"std"``
        (default :data:`STD_FLOOR`), ``> 0``.

    Returns
    -------
    ndarray, shape (n_out, n_in, n_freq)
        Finite, non-negative weights with a median of 1 over the positive
        weights.

    Raises
    ------
    ValueError
        For an unknown name (the message lists the names), ``"std"`` without
        ``frf.std`` (or with ``std`` zero everywhere), ``"coherence"``
        without ``frf.coherence``, or a bad ``window`` / ``floor``.

    Examples
    --------
    >>> import numpy as np
    >>> from frfdecouple import FRF
    >>> from frfdecouple.preprocessing._strategies import strategy_weights
    >>> f = np.array([1.0, 2.0])
    >>> H = np.stack([np.eye(2), 2 * np.eye(2)], axis=2)
    >>> np.round(strategy_weights(FRF(f, H), "slice")[0, 0], 3)
    array([1.333, 0.667])
    """
    if not isinstance(frf, FRF):
        raise TypeError(f"frf must be an FRF, got {type(frf).__name__}")
    if not isinstance(name, str):
        raise TypeError(f"the strategy name must be a string, got {type(name).__name__}")
    if name not in STRATEGIES:
        raise ValueError(
            f"unknown weighting strategy {name!r}; allowed: {', '.join(STRATEGIES)}"
        )
    window = check_real(window, "window", nonnegative=True)
    if floor is not None:
        floor = check_real(floor, "floor", positive=True)
    H = np.asarray(frf.H)
    mag = _magnitudes(H)
    if name == "none":
        return np.ones(H.shape)
    if name == "slice":
        return np.broadcast_to(_checked_slice_weights(frf, mag), H.shape).copy()
    if name == "relative":
        fl = RELATIVE_FLOOR if floor is None else floor
        m = _smooth_log(frf.freq, mag, window)
        del mag
        rms = _rescued(m, np.sqrt(np.mean(m**2, axis=(0, 1))), (0, 1), mean=True)
        with np.errstate(over="ignore"):
            fl_rms = fl * rms
        if not np.all(np.isfinite(fl_rms)):  # (a RuntimeWarning, then weights 1 / inf = 0)
            raise ValueError(_FLOOR_TOO_LARGE.format(fl=fl, of="the slices' rms magnitude"))
        # every weight is at most 1 / (fl rms) of its slice: a float unless fl rms is tiny
        tiny = not np.all(fl_rms >= _SCALE_MIN)
        # the same operations as 1 / max(m, floor rms) where positive, 0 elsewhere, in place
        # of the smoothed magnitudes (a new array) and into one output: bit for bit the
        # weights of the where/where/divide formula, three passes over the data fewer
        den = np.maximum(m, fl_rms, out=m)
        W = np.zeros_like(den)
        with np.errstate(over="ignore"):
            np.divide(1.0, den, out=W, where=den > 0)
        del den, m
        if not tiny:
            return _normalised(W, in_place=True)
        with np.errstate(over="ignore", invalid="ignore"):
            W = _normalised(W, in_place=True)
        _refuse_beyond_range(name, frf, rms == 0, W)
        return W
    if name == "std":
        if frf.std is None:
            raise ValueError(
                "weighting strategy 'std' needs the FRF's standard deviations (frf.std is None); "
                "estimate the FRF with estimate_frf(), pass FRF(..., std=...), or choose another "
                f"strategy: {', '.join(n for n in STRATEGIES if n != 'std')}"
            )
        fl = STD_FLOOR if floor is None else floor
        s = np.asarray(frf.std, dtype=float)
        # over an exact power of two when the largest std leaves the safe range (the
        # weights are normalised to their median, so the same weights): a std of 1e-320
        # gave 1 / 1e-320 = inf weights
        unit = pow2_unit_outside(float(s.max()) if s.size else 0.0)
        if unit != 1.0:
            s = s / unit
        pos = s[s > 0]
        if pos.size == 0:
            raise ValueError(
                "weighting strategy 'std' needs a positive std somewhere; frf.std is zero "
                "everywhere (noise-free data): use 'none' or 'relative'"
            )
        fl_med = fl * float(np.median(pos))
        if not math.isfinite(fl_med):  # (every weight 1 / inf = 0, silently)
            raise ValueError(_FLOOR_TOO_LARGE.format(fl=fl, of="the median std"))
        return _normalised(1.0 / np.maximum(s, fl_med))
    # coherence
    if frf.coherence is None:
        raise ValueError(
            "weighting strategy 'coherence' needs the FRF's multiple coherence (frf.coherence is "
            "None); estimate the FRF with estimate_frf(), pass FRF(..., coherence=...), or choose "
            f"another strategy: {', '.join(n for n in STRATEGIES if n != 'coherence')}"
        )
    g = np.clip(np.asarray(frf.coherence, dtype=float), 0.0, COHERENCE_MAX)
    snr = np.sqrt(g / (1.0 - g))  # (n_out, n_freq)
    row = _rescued(mag, np.sqrt(np.sum(mag**2, axis=1)), 1)  # (n_out, n_freq)
    # the weights are at most COHERENCE_MAX-capped sqrt(SNR) <= 100 over the row norm
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        w = np.where(row > 0, snr / np.where(row > 0, row, 1.0), 0.0)
    if np.all(row >= _SCALE_MIN):  # weights at most 100 / row: floats
        return _normalised(np.broadcast_to(w[:, None, :], H.shape).copy())
    with np.errstate(over="ignore", invalid="ignore"):
        W = _normalised(np.broadcast_to(w[:, None, :], H.shape).copy())
    _refuse_beyond_range(name, frf, row == 0, W)
    return W



def slice_weighting(frf: FRF, base: Callable[[np.ndarray], Any] | None
                    ) -> Callable[[np.ndarray], np.ndarray]:
    """The ``"slice"`` strategy as a per-frequency weighting ``f_hz -> weight``.

    The same weights as ``strategy_weights(frf, "slice")`` (one per frequency
    of ``frf``, looked up at the nearest grid frequency at or above ``f``),
    times the per-frequency weighting ``base``; a per-frequency weighting
    keeps the weighted fit compressible, unlike per-entry weights.

    Raises ``TypeError`` for ``frf`` that is not an FRF or ``base`` that is neither None
    nor callable (checked here, not when the fit first calls the weighting).
    """
    if not isinstance(frf, FRF):  # (an AttributeError on .H)
        raise TypeError(f"frf must be an FRF, got {type(frf).__name__}")
    if base is not None and not callable(base):
        raise TypeError(f"base must be None, a Butterworth(...) or a callable f_hz -> weight, "
                        f"got {type(base).__name__}")
    # the weights of strategy_weights(frf, "slice") without broadcasting them to every entry
    w = _checked_slice_weights(frf, _magnitudes(np.asarray(frf.H)))
    freq = np.asarray(frf.freq)

    def weighting(f: np.ndarray) -> np.ndarray:
        idx = np.clip(np.searchsorted(freq, f), 0, freq.size - 1)
        return frequency_weight(np.asarray(f, float), base) * w[idx]

    return weighting
