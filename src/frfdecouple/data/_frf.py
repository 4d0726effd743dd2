"""The :class:`FRF` container: a measured MIMO frequency response function."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from .._errors import as_complex_array, as_float_array, check_finite, check_real
from .._html import block, table

__all__ = ["FRF"]


def _readonly(arr: np.ndarray) -> np.ndarray:
    arr = np.array(arr, copy=True)
    arr.setflags(write=False)
    return arr


def _names(value: Sequence[str] | None, n: int, name: str, default: str) -> tuple[str, ...]:
    if value is None:
        return tuple(f"{default}{i + 1}" for i in range(n))
    if isinstance(value, (str, bytes)):
        raise TypeError(
            f"{name} must be a sequence of {n} strings, got the single "
            f"{'string' if isinstance(value, str) else 'bytes object'} {value!r}"
        )
    try:
        names = tuple(value)
    except TypeError:  # not iterable: say which argument, not "'int' object is not iterable"
        raise TypeError(
            f"{name} must be a sequence of {n} strings, got {value!r} ({type(value).__name__})"
        ) from None
    if len(names) != n:
        raise ValueError(
            f"{name} must have {n} names (one per {default}), got {len(names)}: {names!r}"
        )
    for item in names:
        if not isinstance(item, str):
            raise TypeError(f"{name} must contain strings, got {item!r} ({type(item).__name__})")
    # plain str (a numpy str_ would show as np.str_('a') in the repr and in messages)
    names = tuple(str(item) for item in names)
    if len(set(names)) != len(names):
        raise ValueError(f"{name} must be unique, got {names!r}")
    return names


class FRF:
    """A MIMO frequency response function ``H[out, in, freq]``.

    Immutable: the arrays are copied on construction and made read-only.

    Parameters
    ----------
    freq : array_like, shape (n_freq,)
        Frequencies in Hz: finite, non-negative, strictly increasing. A 0 Hz
        bin is allowed (integrator removal then weights it by zero and log
        plots leave it out).
    H : array_like, shape (n_out, n_in, n_freq)
        Complex frequency response, output first, input second, frequency last
        (python-control's MIMO convention).
    inputs, outputs : sequence of str, optional
        Signal names; default ``u1, u2, ...`` and ``y1, y2, ...``.
    std : array_like, shape (n_out, n_in, n_freq), optional
        Standard deviation of the random error of each complex entry,
        ``sqrt(E|H_est - E[H_est]|^2)`` (same units as ``H``), non-negative.
    coherence : array_like, shape (n_out, n_freq), optional
        Multiple coherence of each output, in [0, 1].

    Examples
    --------
    >>> import numpy as np
    >>> from frfdecouple import FRF
    >>> f = np.linspace(1.0, 10.0, 5)
    >>> frf = FRF(f, np.ones((2, 3, 5), dtype=complex))
    >>> frf.n_out, frf.n_in, frf.n_freq
    (2, 3, 5)
    >>> frf.band(2.0, 8.0).freq
    array([3.25, 5.5 , 7.75])
    """

    __slots__ = ("_freq", "_H", "_inputs", "_outputs", "_std", "_coherence")

    def __init__(
        self,
        freq: Any,
        H: Any,
        *,
        inputs: Sequence[str] | None = None,
        outputs: Sequence[str] | None = None,
        std: Any = None,
        coherence: Any = None,
    ) -> None:
        f = as_float_array(freq, "freq")
        if f.ndim != 1:
            raise ValueError(f"freq must be 1-D (n_freq,), got an array of shape {f.shape}")
        if f.size == 0:
            raise ValueError("freq is empty: an FRF needs at least one frequency")
        check_finite(f, "freq")
        if np.any(f < 0):
            raise ValueError(
                f"freq must be non-negative (Hz), got {int((f < 0).sum())} negative value(s), "
                f"the smallest {f.min():g} Hz"
            )
        d = np.diff(f)
        if np.any(d <= 0):
            k = int(np.argmax(d <= 0))
            kind = "duplicate" if d[k] == 0 else "decreasing"
            raise ValueError(
                f"freq must be strictly increasing, got {kind} frequencies at indices {k} and "
                f"{k + 1} ({f[k]:g} Hz, {f[k + 1]:g} Hz); sort them and drop duplicates"
            )
        h = as_complex_array(H, "H")
        if h.ndim != 3:
            hint = (
                " (a 2-D array is ambiguous: it could be one input or one output, or one "
                "frequency; reshape it to (n_out, n_in, n_freq) explicitly, e.g. H[:, None, :] "
                "for a single input)"
                if h.ndim == 2
                else ""
            )
            raise ValueError(
                f"H must be 3-D with shape (n_out, n_in, n_freq), got {h.ndim}-D shape "
                f"{h.shape}{hint}"
            )
        if h.shape[2] != f.size:
            raise ValueError(
                f"H has {h.shape[2]} frequencies on its last axis but freq has {f.size}; "
                f"H must be (n_out, n_in, n_freq)"
            )
        if h.shape[0] == 0 or h.shape[1] == 0:
            raise ValueError(f"H must have at least one output and one input, got shape {h.shape}")
        check_finite(h, "H")
        n_out, n_in, n_freq = h.shape
        self._inputs = _names(inputs, n_in, "inputs", "u")
        self._outputs = _names(outputs, n_out, "outputs", "y")
        if std is not None:
            s = as_float_array(std, "std")
            if s.shape != h.shape:
                raise ValueError(f"std must have the shape of H {h.shape}, got {s.shape}")
            check_finite(s, "std")
            if np.any(s < 0):
                raise ValueError("std must be non-negative (it is a standard deviation)")
            std = _readonly(s)
        if coherence is not None:
            c = as_float_array(coherence, "coherence")
            if c.shape != (n_out, n_freq):
                raise ValueError(
                    f"coherence must have shape (n_out, n_freq) = {(n_out, n_freq)}, got {c.shape}"
                )
            check_finite(c, "coherence")
            if np.any(c < -1e-12) or np.any(c > 1 + 1e-9):
                raise ValueError("coherence must lie in [0, 1]")
            coherence = _readonly(np.clip(c, 0.0, 1.0))
        self._freq = _readonly(f + 0.0)  # + 0.0: a -0.0 Hz bin is 0 Hz (shown as -0 Hz)
        self._H = _readonly(h)
        self._std = std
        self._coherence = coherence

    @classmethod
    def _trusted(cls, freq: np.ndarray, H: np.ndarray, *, inputs: tuple[str, ...],
                 outputs: tuple[str, ...], std: np.ndarray | None = None,
                 coherence: np.ndarray | None = None) -> FRF:
        """An FRF from arrays already checked (internal paths only): no copy, no validation.

        ``freq`` float64 and ``H`` complex128 of matching shapes, ``inputs`` / ``outputs``
        tuples of the right lengths, derived from an FRF that passed ``__init__`` (a subset,
        a product with real matrices). The arrays are made read-only in place: the caller
        hands them over and must not write to them afterwards.
        """
        obj = object.__new__(cls)
        for arr in (freq, H, std, coherence):
            if arr is not None and arr.flags.writeable:
                arr.setflags(write=False)
        for name, value in (("_freq", freq), ("_H", H), ("_inputs", inputs),
                            ("_outputs", outputs), ("_std", std), ("_coherence", coherence)):
            object.__setattr__(obj, name, value)
        return obj

    # -- read-only attributes -------------------------------------------------
    @property
    def freq(self) -> np.ndarray:
        """Frequencies in Hz, shape ``(n_freq,)``."""
        return self._freq

    @property
    def H(self) -> np.ndarray:
        """Complex response, shape ``(n_out, n_in, n_freq)``."""
        return self._H

    @property
    def inputs(self) -> tuple[str, ...]:
        """Input (actuator) names."""
        return self._inputs

    @property
    def outputs(self) -> tuple[str, ...]:
        """Output (sensor) names."""
        return self._outputs

    @property
    def std(self) -> np.ndarray | None:
        """Standard deviation of each entry's random error, or ``None``."""
        return self._std

    @property
    def coherence(self) -> np.ndarray | None:
        """Multiple coherence per output ``(n_out, n_freq)``, or ``None``."""
        return self._coherence

    @property
    def n_out(self) -> int:
        """Number of outputs."""
        return int(self._H.shape[0])

    @property
    def n_in(self) -> int:
        """Number of inputs."""
        return int(self._H.shape[1])

    @property
    def n_freq(self) -> int:
        """Number of frequencies."""
        return int(self._H.shape[2])

    @property
    def omega(self) -> np.ndarray:
        """Angular frequencies in rad/s, ``2 pi freq``."""
        return 2.0 * np.pi * self._freq

    def __setattr__(self, name: str, value: Any) -> None:
        if hasattr(self, "_coherence"):
            raise AttributeError("FRF is immutable; build a new one with FRF(...) or replace()")
        object.__setattr__(self, name, value)

    def __delattr__(self, name: str) -> None:
        raise AttributeError("FRF is immutable; build a new one with FRF(...) or replace()")

    def __reduce__(self) -> tuple[Any, ...]:
        # pickle and copy.deepcopy rebuild through the trusted constructor, which makes the
        # new arrays read-only (the default slot state gave a copy with writeable arrays)
        return (_restore_frf, (self._freq, self._H, self._inputs, self._outputs, self._std,
                               self._coherence))

    def __repr__(self) -> str:
        extra = []
        if self._std is not None:
            extra.append("std")
        if self._coherence is not None:
            extra.append("coherence")
        more = f", with {' and '.join(extra)}" if extra else ""
        return (
            f"FRF({self.n_out} outputs x {self.n_in} inputs, {self.n_freq} frequencies "
            f"{self._freq[0]:g}-{self._freq[-1]:g} Hz{more}; outputs={list(self._outputs)}, "
            f"inputs={list(self._inputs)})"
        )

    def _repr_html_(self) -> str:
        """Notebook display: shape, frequency grid, signal names, what else it carries."""
        names = ", ".join
        rows = [
            ["shape", f"{self.n_out} outputs x {self.n_in} inputs"],
            ["frequencies", f"{self.n_freq}, {self._freq[0]:g}-{self._freq[-1]:g} Hz"],
            ["outputs", names(self._outputs)],
            ["inputs", names(self._inputs)],
            ["std", "yes" if self._std is not None else "no"],
            ["coherence", "yes" if self._coherence is not None else "no"],
        ]
        return block("FRF H[out, in, freq]", table(rows, numeric_from=2))

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, FRF):
            return NotImplemented
        def same(a: np.ndarray | None, b: np.ndarray | None) -> bool:
            if a is None or b is None:
                return a is b
            return a.shape == b.shape and bool(np.array_equal(a, b))
        return (
            same(self._freq, other._freq) and same(self._H, other._H)
            and self._inputs == other._inputs and self._outputs == other._outputs
            and same(self._std, other._std) and same(self._coherence, other._coherence)
        )

    __hash__ = None  # type: ignore[assignment]

    # -- derived FRFs -----------------------------------------------------------
    def band_mask(self, low: float, high: float) -> np.ndarray:
        """Boolean mask of the frequencies in ``[low, high]`` Hz (edges inclusive)."""
        low = check_real(low, "low", nonnegative=True)
        high = check_real(high, "high", nonnegative=True)
        if high < low:
            raise ValueError(
                f"band edges must satisfy low <= high, got low={low:.12g}, high={high:.12g} Hz"
            )
        return (self._freq >= low) & (self._freq <= high)

    def band(self, low: float, high: float) -> FRF:
        """Return the sub-band ``low <= freq <= high`` (Hz, edges inclusive).

        Raises ``ValueError`` when no frequency of the data lies in the band.
        """
        mask = self.band_mask(low, high)
        if not mask.any():
            raise ValueError(
                f"band ({low:.12g}, {high:.12g}) Hz contains no frequency of the data, which spans "
                f"{self._freq[0]:g}-{self._freq[-1]:g} Hz"
            )
        return self.select(mask)

    def select(self, index: Any) -> FRF:
        """Return the FRF at the frequencies selected by a boolean mask or index array.

        Raises ``TypeError`` for an index that is neither a boolean mask nor a 1-D array
        of integer positions, ``IndexError`` for a mask of the wrong length or a position
        outside ``-n_freq .. n_freq - 1``, and ``ValueError`` (from :class:`FRF`) for an
        empty selection or positions out of order.
        """
        idx = np.asarray(index)
        if idx.dtype == bool:
            if idx.shape != self._freq.shape:
                raise IndexError(f"index: a boolean mask must have one entry per frequency "
                                 f"{self._freq.shape}, got shape {idx.shape}")
        elif idx.ndim != 1 or not (np.issubdtype(idx.dtype, np.integer) or idx.size == 0):
            raise TypeError(f"index must be a boolean mask or a 1-D array of integer "
                            f"positions, got {idx.ndim}-D {idx.dtype} {index!r}")
        elif idx.size and not (-self.n_freq <= idx.min() and idx.max() < self.n_freq):
            bad = idx[(idx < -self.n_freq) | (idx >= self.n_freq)][0]
            raise IndexError(f"index: position {int(bad)} is outside the {self.n_freq} "
                             f"frequencies (0 .. {self.n_freq - 1}, or negative from the end)")
        else:
            idx = idx.astype(np.intp, copy=False)
        freq, H = self._freq[idx], self._H[:, :, idx]
        std = None if self._std is None else self._std[:, :, idx]
        coherence = None if self._coherence is None else self._coherence[:, idx]
        # a mask or a sorted index array picks a sorted subset of checked data: checked data
        # (copied once by the indexing); anything else is checked as new
        ordered = (idx.dtype == bool and idx.shape == self._freq.shape) or (
            idx.ndim == 1 and np.issubdtype(idx.dtype, np.integer)
            and bool(np.all(idx >= 0)) and bool(np.all(np.diff(idx) > 0)))
        if ordered and freq.size > 0:
            return FRF._trusted(freq, H, inputs=self._inputs, outputs=self._outputs, std=std,
                                coherence=coherence)
        return FRF(freq, H, inputs=self._inputs, outputs=self._outputs, std=std,
                   coherence=coherence)

    def replace(self, **changes: Any) -> FRF:
        """Return a copy with some of ``freq, H, inputs, outputs, std, coherence`` replaced."""
        allowed = {"freq", "H", "inputs", "outputs", "std", "coherence"}
        unknown = set(changes) - allowed
        if unknown:
            raise TypeError(
                f"replace() got unknown field(s) {sorted(unknown)}; allowed: {sorted(allowed)}"
            )
        fields = {
            "freq": self._freq, "H": self._H, "inputs": self._inputs, "outputs": self._outputs,
            "std": self._std, "coherence": self._coherence,
        }
        fields.update(changes)
        freq = fields.pop("freq")
        H = fields.pop("H")
        return FRF(freq, H, **fields)

    # -- python-control ---------------------------------------------------------
    def to_control(self) -> Any:
        """Return a python-control ``FrequencyResponseData`` (omega in rad/s).

        Requires the optional extra ``frfdecouple[control]``.
        """
        try:
            import control
        except ImportError as exc:  # pragma: no cover - depends on the environment
            raise ImportError(
                "FRF.to_control needs python-control: pip install 'frfdecouple[control]'"
            ) from exc
        return control.frd(
            np.array(self._H), np.array(self.omega),
            inputs=list(self._inputs), outputs=list(self._outputs),
        )

    @classmethod
    def from_control(cls, frd: Any) -> FRF:
        """Build an FRF from a python-control ``FrequencyResponseData`` (rad/s -> Hz)."""
        omega = getattr(frd, "omega", None)
        if omega is None or not hasattr(frd, "ninputs"):
            raise TypeError(
                f"from_control expects a python-control FrequencyResponseData, got "
                f"{type(frd).__name__}"
            )
        # python-control >= 0.10.1 names the array ``frdata`` (``fresp`` is deprecated)
        resp = np.asarray(frd.frdata if hasattr(frd, "frdata") else frd.fresp)
        resp = resp.reshape(frd.noutputs, frd.ninputs, np.asarray(omega).size)
        inputs = list(getattr(frd, "input_labels", None) or []) or None
        outputs = list(getattr(frd, "output_labels", None) or []) or None
        return cls(np.asarray(omega, dtype=float) / (2 * np.pi), resp, inputs=inputs,
                   outputs=outputs)


def _restore_frf(freq: np.ndarray, H: np.ndarray, inputs: tuple[str, ...],
                 outputs: tuple[str, ...], std: np.ndarray | None,
                 coherence: np.ndarray | None) -> FRF:
    """An FRF from the state :meth:`FRF.__reduce__` saved (pickle, ``copy``): the arrays
    made read-only again."""
    return FRF._trusted(freq, H, inputs=tuple(inputs), outputs=tuple(outputs), std=std,
                        coherence=coherence)


# -- boundary coercion and band checks, shared by every layer above ---------------------
def _coerce_frf(frf: Any) -> FRF:
    """Accept an FRF or a python-control FrequencyResponseData (converted, frequencies in Hz)."""
    if isinstance(frf, FRF):
        return frf
    if hasattr(frf, "omega") and hasattr(frf, "ninputs"):
        return FRF.from_control(frf)
    raise TypeError(
        f"frf must be an FRF (or a python-control FrequencyResponseData), got {type(frf).__name__}"
    )


def _band_pair(band: Any) -> tuple[float, float]:
    """``band = (low, high)`` in Hz as floats, ``0 <= low < high`` (``TypeError`` for a
    non-pair, ``ValueError`` for bad edges); not checked against any data."""
    try:
        lo, hi = band
    except (TypeError, ValueError):
        raise TypeError(f"band must be a pair (low, high) in Hz, got {band!r}") from None
    lo = check_real(lo, "band low edge", nonnegative=True)
    hi = check_real(hi, "band high edge", nonnegative=True)
    if hi <= lo:
        raise ValueError(f"band must satisfy low < high, got ({lo:.12g}, {hi:.12g}) Hz")
    return lo, hi


def _check_band(frf: FRF, band: Any, *, min_freq: int = 1) -> tuple[float, float]:
    """Validate ``band = (low, high)`` in Hz against the data; return it as floats.

    Raises ``TypeError`` for a non-pair and ``ValueError`` for ``high <= low``,
    a band outside the data or one holding fewer than ``min_freq`` frequencies.
    """
    lo, hi = _band_pair(band)
    n = int(frf.band_mask(lo, hi).sum())
    if hi < frf.freq[0] or lo > frf.freq[-1]:
        raise ValueError(
            f"band ({lo:.12g}, {hi:.12g}) Hz lies outside the data, which spans "
            f"{frf.freq[0]:g}-{frf.freq[-1]:g} Hz"
        )
    if n == 0 and min_freq == 1:  # between two frequencies of the grid: nothing to fit
        k = int(np.searchsorted(frf.freq, lo))
        raise ValueError(
            f"band ({lo:.12g}, {hi:.12g}) Hz holds no frequency of the data: it lies between "
            f"{frf.freq[k - 1]:.12g} Hz and {frf.freq[k]:.12g} Hz; widen the band"
        )
    if n < min_freq:
        raise ValueError(
            f"band ({lo:.12g}, {hi:.12g}) Hz contains {n} frequencies; the fit needs at least "
            f"{min_freq}; widen the band"
        )
    return (lo, hi)
