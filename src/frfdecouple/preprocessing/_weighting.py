"""Per-frequency weightings and the real stacked tensor.

See [method, section 2](../../../docs/method.md#2-the-model) and
[section 3](../../../docs/method.md#3-preprocessing).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from .._errors import as_complex_array, as_float_array, check_finite, check_int, check_real

__all__ = ["Butterworth", "frequency_weight", "integrator_factor", "stack_real_imag",
           "unstack_real_imag"]


@dataclass(frozen=True)
class Butterworth:
    """Analogue Butterworth band-pass weighting ``|B(j 2 pi f)|``.

    The paper (tensor decoupling of MIMO FRFs, IFAC SYSID 2016, section 5.2)
    weights each frequency of the AVIS data by an order-5 band-pass from
    0.5 Hz to 60 Hz, aiming the fit at the band around the intended
    crossover. A scalar weight per frequency is absorbed by the SISO FRFs, so
    it changes which frequencies the fit listens to, not the exact model.

    Parameters
    ----------
    order : int
        Filter order, 1 to 20 (scipy.signal.butter's band-pass has ``2 order``
        poles).
    low, high : float
        Pass-band edges in Hz, ``0 < low < high``. Edges beyond the data are
        fine.

    Examples
    --------
    >>> from frfdecouple import Butterworth
    >>> w = Butterworth(order=5, low=0.5, high=60.0)
    >>> [round(float(v), 4) for v in w([0.05, 5.0, 600.0])]
    [0.0, 1.0, 0.0]
    """

    order: int = 5
    low: float = 0.5
    high: float = 60.0

    def __post_init__(self) -> None:
        check_int(self.order, "Butterworth order", minimum=1, maximum=20)
        lo = check_real(self.low, "Butterworth low edge")
        hi = check_real(self.high, "Butterworth high edge")
        if lo <= 0:
            raise ValueError(f"Butterworth edges must be positive (Hz), got low={lo:g}")
        if hi <= lo:
            raise ValueError(
                f"Butterworth edges must satisfy 0 < low < high (Hz), got low={lo:g}, high={hi:g}"
            )

    def __call__(self, freq: Any) -> np.ndarray:
        """Weight (magnitude of the band-pass response) at ``freq`` Hz."""
        from scipy import signal  # imported here: scipy.signal is slow to import

        f = as_float_array(freq, "freq")  # ("could not convert string to float: 'a'")
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            try:
                z, p, k = signal.butter(self.order, [2 * np.pi * self.low, 2 * np.pi * self.high],
                                        btype="bandpass", analog=True, output="zpk")
                _, h = signal.freqs_zpk(z, p, k, worN=2 * np.pi * np.atleast_1d(f))
                w = np.abs(h).reshape(f.shape)
            except OverflowError:  # the gain bw^order of edges near 1e60 Hz and beyond
                w = np.full(f.shape, np.nan)
            bad = ~np.isfinite(w)
            if bad.any():
                # the products over the 2 order zeros and poles overflowed (order 20 over
                # many decades: NaN in the pass band): the same magnitude in closed form
                w[bad] = self._closed_form(f[bad])
        return w

    def _closed_form(self, f: np.ndarray) -> np.ndarray:
        """``1 / sqrt(1 + W^(2 order))`` with ``W = (f^2 - f0^2) / (f bw)``, ``f0^2 = low
        high``, ``bw = high - low``: the low-pass prototype under the band-pass transform
        that scipy.signal.butter applies, evaluated without the products that overflow."""
        f0 = np.sqrt(self.low) * np.sqrt(self.high)
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            W = np.abs(f / f0 - f0 / f) * (f0 / (self.high - self.low))
            return 1.0 / np.sqrt(1.0 + W ** (2 * self.order))


def frequency_weight(freq: np.ndarray, weighting: Butterworth | Callable[[np.ndarray], Any] | None,
                     ) -> np.ndarray:
    """Evaluate a per-frequency weighting on ``freq``; validated real non-negative ``(n_freq,)``.

    A complex weight counts by its magnitude (as ``decouple(weighting=...)`` documents); a
    scalar is broadcast to every frequency. Raises ``TypeError`` for a weighting that is not
    callable or returns no numbers, ``ValueError`` for an empty ``freq``, a return of
    another shape, NaN/Inf, negative weights, or weights that are zero everywhere.
    """
    freq = as_float_array(freq, "freq")  # a list raised AttributeError ('shape')
    if weighting is None:
        return np.ones_like(freq)
    if not callable(weighting):
        raise TypeError(
            f"weighting must be a Butterworth(...) or a callable f_hz -> weight, got "
            f"{type(weighting).__name__}"
        )
    if freq.size == 0:  # (the message below named freq[0]: an IndexError)
        raise ValueError("freq must not be empty: a weighting weights the frequencies of data")
    ret = weighting(freq)
    w = np.asarray(ret)
    if w.dtype == object or not (np.issubdtype(w.dtype, np.number)
                                 or np.issubdtype(w.dtype, np.bool_)):
        # None became NaN weights ("non-finite"), an object array "got shape (n,)" for
        # shape (n,)
        what = type(ret).__name__ + (f" of dtype {w.dtype}" if isinstance(ret, np.ndarray)
                                     else "")
        raise TypeError(f"weighting must return real numbers, one weight per frequency, got "
                        f"{what}")
    if np.iscomplexobj(w):
        w = np.abs(w)
    try:
        w = np.broadcast_to(w.astype(float), freq.shape)
    except (ValueError, TypeError):
        raise ValueError(
            f"weighting must return one real weight per frequency (shape {freq.shape}), got "
            f"shape {np.shape(w)}"
        ) from None
    check_finite(w, "weighting(freq)")
    if np.any(w < 0):
        raise ValueError("weighting must return non-negative weights")
    if not np.any(w > 0):
        raise ValueError(
            f"weighting gives zero weight to every frequency in {freq[0]:g}-{freq[-1]:g} Hz; its "
            "pass band weights no data: move its edges into the data range"
        )
    if isinstance(weighting, Butterworth) and not np.any(
            (freq >= weighting.low) & (freq <= weighting.high)):
        # the roll-off is never exactly zero: test the pass band itself
        raise ValueError(
            f"Butterworth pass band {weighting.low:g}-{weighting.high:g} Hz weights no data: "
            f"no frequency of {freq[0]:g}-{freq[-1]:g} Hz lies in it; move its edges into the "
            "data range (edges beyond the data are fine)"
        )
    return np.array(w, dtype=float)


def integrator_factor(freq: np.ndarray, p: int) -> np.ndarray:
    """``(j 2 pi f)^p`` per frequency (integrator removal for ``p > 0``).

    A 0 Hz bin gets factor 0 for ``p > 0`` (it then carries no weight in the
    fit); ``p < 0`` with a 0 Hz bin is an error, and so is a factor beyond the float
    range (inf, or 0 at a frequency above 0 Hz: frequencies near 1e77 Hz or 1e-78 Hz
    for ``|p| = 4``). Raises ``ValueError`` then, and for NaN/Inf frequencies.
    """
    p = check_int(p, "integrator", minimum=-4, maximum=4)
    freq = as_float_array(freq, "freq")  # a list raised "can't multiply sequence by complex"
    check_finite(freq, "freq")
    s = 2j * np.pi * freq
    if p < 0 and np.any(freq == 0):
        raise ValueError(
            f"integrator={p} divides by (j 2 pi f)^{-p}, undefined at the 0 Hz bin; drop it "
            "(frf.band(...)) or use integrator >= 0"
        )
    if p == 0:
        return np.ones_like(s)
    with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
        out = s**p
    lost = ~np.isfinite(out) | ((out == 0) & (freq != 0))
    if lost.any():
        # frequencies near 1e77 Hz and beyond for p = 4 (or near 1e-78 Hz for p = -4): the
        # factor is no float (it overflowed with a RuntimeWarning to inf or NaN); near
        # 1e-78 Hz for p = 4 it underflowed to 0, the weight of the 0 Hz bin, silently
        bad = float(freq.ravel()[np.argmax(lost)])
        raise ValueError(
            f"integrator={p}: (j 2 pi f)^{p} leaves the float range at f = {bad:g} Hz; use a "
            "smaller |integrator| or express the frequencies in other units"
        )
    return out


def stack_real_imag(H: Any) -> np.ndarray:
    """``concat(Re H, Im H)`` along the last (frequency) axis: a real tensor.

    Real matrices commute with taking real and imaginary parts, so a real CPD
    of the stacked tensor gives real ``Ty``, ``Tu`` that diagonalise complex
    ``H`` (see [method, section 2](../../../docs/method.md#2-the-model)).
    """
    h = as_complex_array(H, "H")
    if h.ndim == 0:
        raise ValueError("H must have a frequency axis (its last), got a 0-d scalar")
    if h.ndim >= 1 and h.dtype == np.complex128 and h.strides[-1] == h.itemsize:
        # one strided copy: each (Re, Im) pair of the data read once, into both halves
        # (the concatenation of the two parts reads the data twice); the same values
        n = h.shape[-1]
        out = np.empty(h.shape[:-1] + (2 * n,))
        pairs = h.view(np.float64).reshape(h.shape + (2,))
        np.copyto(out.reshape(h.shape[:-1] + (2, n)), np.moveaxis(pairs, -1, -2))
        return out
    return np.concatenate([h.real, h.imag], axis=-1)


def unstack_real_imag(C: np.ndarray, n_freq: int) -> np.ndarray:
    """Undo the stacking on a frequency factor: ``(2 n_freq, r)`` -> complex ``(n_freq, r)``.

    Exact: ``unstack_real_imag`` of the stacked parts gives every bit of the complex values
    back (signed zeros and non-finite parts included).
    """
    n_freq = check_int(n_freq, "n_freq", minimum=0)
    C = as_float_array(C, "C")
    if C.ndim == 0 or C.shape[0] != 2 * n_freq:
        raise ValueError(f"C must have 2 n_freq = {2 * n_freq} rows (the real parts, then the "
                         f"imaginary parts), got shape {C.shape}")
    # the parts written as they are: C[:n] + 1j * C[n:] formed 1j * C[n:] as a complex
    # product, which turned an infinite imaginary part into a NaN real part (0 * inf) and
    # lost the sign of a zero, so the round trip with stack_real_imag was not exact
    out = np.empty(C[:n_freq].shape, dtype=np.complex128)
    out.real = C[:n_freq]
    out.imag = C[n_freq:2 * n_freq]
    return out
