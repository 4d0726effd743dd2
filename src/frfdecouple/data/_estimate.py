"""FRF estimation from measured time records: multi-experiment H1 and periodic (multisine).

Both estimators take one experiment ``(u, y)`` or a list of them, ``u`` of
shape ``(n_samples, n_in)`` and ``y`` of shape ``(n_samples, n_out)``, and
return an :class:`~frfdecouple.FRF` ``H[out, in, freq]`` with the standard
deviation of the random error of every entry filled in.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from typing import Any, Literal

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

from .._errors import as_float_array, check_finite, check_int, check_real, warn
from .._scaling import pow2_unit_outside
from ._frf import FRF, _band_pair

__all__ = ["estimate_frf", "estimate_frf_periodic"]

logger = logging.getLogger(__name__)

#: Smallest acceptable reciprocal condition number of the (diagonally
#: normalised) input matrix at a frequency; below it the inputs are taken as
#: not persistently exciting there.
RCOND_MIN = 1e-10

#: An input whose power at a frequency is below this fraction of its power at
#: its strongest frequency is taken as absent there (round-off level leakage).
ABSENT_MIN = 1e-14

#: Lines of a periodic record whose input power is below this fraction of the
#: strongest line are taken as not excited and left out.
EXCITED_MIN = 1e-8

#: Per-line false-alarm probability of the local polynomial method's lack-of-fit test.
LACK_OF_FIT_ALPHA = 1e-3

Experiment = tuple[Any, Any]


# -- validation ---------------------------------------------------------------------------------
def _channels(value: Any, name: str, index: int, tops: list[float] | None = None
              ) -> np.ndarray:
    """One record as a validated 2-D float array; its largest magnitude is appended to
    ``tops`` when given (from the two reductions that also check it finite)."""
    arr = as_float_array(value, f"{name} of experiment {index}")
    if arr.ndim == 1:
        arr = arr[:, None]
    if arr.ndim != 2:
        raise ValueError(
            f"{name} of experiment {index} must be 1-D (n_samples,) or 2-D "
            f"(n_samples, n_channels), got shape {arr.shape}"
        )
    if arr.shape[1] == 0:
        raise ValueError(f"{name} of experiment {index} has no channels (shape {arr.shape})")
    if arr.shape[0] < arr.shape[1]:
        raise ValueError(
            f"{name} of experiment {index} has shape {arr.shape}: fewer samples than channels; "
            f"time runs down the rows, pass {name} as (n_samples, n_channels) (transpose it?)"
        )
    hi, lo = float(arr.max()), float(arr.min())  # NaN propagates; finite iff both are
    if not (np.isfinite(hi) and np.isfinite(lo)):
        bad = ~np.isfinite(arr)
        cols = np.flatnonzero(bad.any(axis=0))
        where = ", ".join(
            f"channel {j} ({name}{j + 1}): {int(bad[:, j].sum())} sample(s), first at sample "
            f"{int(np.argmax(bad[:, j]))}" for j in cols[:4])
        more = f" and {cols.size - 4} more channel(s)" if cols.size > 4 else ""
        raise ValueError(
            f"{name} of experiment {index} contains NaN or Inf: {where}{more}; remove or "
            "interpolate them (or cut the record) before estimating"
        )
    if tops is not None:
        tops.append(max(hi, -lo))
    return np.ascontiguousarray(arr)  # same round-off whatever the memory layout


def _experiments(experiments: Any, tops: tuple[list[float], list[float]] | None = None
                 ) -> list[tuple[np.ndarray, np.ndarray]]:
    """Normalise ``(u, y)`` or ``[(u, y), ...]`` to a list of validated 2-D float arrays
    (the records' largest magnitudes appended to ``tops = (inputs', outputs')`` when given)."""
    if isinstance(experiments, tuple) and len(experiments) == 2 and not (
        isinstance(experiments[0], (tuple, list)) and len(experiments[0]) == 2
    ):  # (u, y); u may be a nested list of samples, which is no (u, y) pair
        items: Sequence[Any] = [experiments]
    elif isinstance(experiments, (list, tuple)):
        items = experiments
    else:
        raise TypeError(
            f"experiments must be a tuple (u, y) or a list of (u, y) tuples, got "
            f"{type(experiments).__name__}"
        )
    if len(items) == 0:
        raise ValueError("experiments is empty: pass at least one (u, y) pair")
    out = []
    for i, item in enumerate(items):
        if not isinstance(item, (tuple, list)) or len(item) != 2:
            what = f"a {type(item).__name__}" + (
                f" of length {len(item)}" if isinstance(item, (tuple, list)) else ""
            )
            raise TypeError(
                f"experiment {i} must be a (u, y) pair, got {what}; for a single experiment "
                "pass the tuple (u, y) or the list [(u, y)]"
            )
        u = _channels(item[0], "u", i, None if tops is None else tops[0])
        y = _channels(item[1], "y", i, None if tops is None else tops[1])
        if u.shape[0] != y.shape[0]:
            raise ValueError(
                f"experiment {i}: u has {u.shape[0]} samples but y has {y.shape[0]}; u and y must "
                "be sampled together (same number of rows)"
            )
        out.append((u, y))
    n_in, n_out = out[0][0].shape[1], out[0][1].shape[1]
    for i, (u, y) in enumerate(out):
        if u.shape[1] != n_in or y.shape[1] != n_out:
            raise ValueError(
                f"experiment {i} has {u.shape[1]} inputs and {y.shape[1]} outputs but experiment 0 "
                f"has {n_in} inputs and {n_out} outputs; every experiment must measure the same "
                "channels"
            )
    return out


def _window(window: Any, nperseg: int) -> np.ndarray:
    if isinstance(window, str) or (isinstance(window, tuple) and len(window) > 0
                                   and isinstance(window[0], str)):  # ('tukey', 0.25)
        try:
            from scipy import signal  # imported here: slow to import

            w = signal.get_window(window, nperseg, fftbins=True)
        except (ValueError, TypeError) as exc:
            raise ValueError(
                f"window {window!r} is not a window scipy.signal.get_window knows ({exc}); use "
                "e.g. 'hann', 'hamming', ('tukey', 0.25) or an array of nperseg weights"
            ) from None
    else:
        w = as_float_array(window, "window")
        if w.shape != (nperseg,):
            raise ValueError(
                f"window given as an array must have shape (nperseg,) = ({nperseg},), got {w.shape}"
            )
        check_finite(w, "window")
    w = np.asarray(w, dtype=np.float64)
    if not np.any(w != 0):
        raise ValueError("window is identically zero")
    return w


def _frequency_grid(n_bins: int, fs: float, n: int, name: str) -> np.ndarray:
    """The DFT lines ``k fs / n`` Hz, ``k = 0 .. n_bins - 1``, of records sampled at ``fs``.

    ``k fs`` overflows for ``fs`` near the float64 maximum: the lines are then formed as
    ``k (fs / n)`` (an ordinary ``fs`` keeps its bits). A spacing ``fs / n`` so small that
    the lines underflow to the same subnormal numbers is refused, naming ``fs`` (the FRF's
    own check named a ``freq`` the caller never gave).
    """
    with np.errstate(over="ignore"):
        freq = np.arange(n_bins) * fs / n
    if not np.all(np.isfinite(freq)):
        freq = np.arange(n_bins) * (fs / n)
    if not np.all(np.diff(freq) > 0):
        raise ValueError(
            f"fs={fs:g} Hz with {name}={n} gives lines fs / {name} = {fs / n:g} Hz apart: "
            "they underflow and cannot be told apart in float64; give fs (and so the "
            f"frequencies) in a unit in which fs / {name} is a normal float64 (above "
            f"{np.finfo(float).tiny:.3g})")
    return freq


def _band_lines(freq_all: np.ndarray, band: Any, nperseg: int) -> slice:
    """The lines ``k >= 1`` of the grid ``freq_all`` (``k fs / nperseg``, increasing) within
    ``band`` (Hz, edges inclusive), as a slice; ``band`` checked (it must hold a line)."""
    lo, hi = _band_pair(band)
    a = max(int(np.searchsorted(freq_all, lo, side="left")), 1)
    b = int(np.searchsorted(freq_all, hi, side="right"))
    if b <= a:
        raise ValueError(
            f"band ({lo:g}, {hi:g}) Hz holds none of the estimate's lines k fs / nperseg "
            f"(nperseg={nperseg}: {freq_all[1]:g} Hz apart, from {freq_all[1]:g} to "
            f"{freq_all[-1]:g} Hz); widen the band or raise nperseg")
    return slice(a, b)


def _band_hint(freq: np.ndarray, bad: np.ndarray) -> str:
    """``"; or pass band=(lo, hi) ..."`` naming the longest run of good lines (``~bad``), or
    ``""`` when there is none."""
    good = np.concatenate([[False], ~bad, [False]])
    edges = np.flatnonzero(np.diff(good.astype(np.int8)))
    if edges.size == 0:
        return ""
    starts, stops = edges[::2], edges[1::2]  # runs [start, stop) of good lines
    k = int(np.argmax(stops - starts))
    a, b = int(starts[k]), int(stops[k]) - 1
    return (f"; or, for inputs excited over part of the spectrum only (band-limited noise), "
            f"pass band=({float(freq[a])!r}, {float(freq[b])!r}) to estimate the longest run of "
            "excited "
            f"lines ({b - a + 1} of {freq.size})")


def _bad_freqs(freq: np.ndarray, bad: np.ndarray) -> str:
    f = freq[bad]
    shown = ", ".join(f"{x:g}" for x in f[:8])
    more = f" and {f.size - 8} more" if f.size > 8 else ""
    return (f"{f.size} of {freq.size} frequencies ({shown}{more} Hz; range "
            f"{f.min():g}-{f.max():g} Hz)")


def _rcond(S: np.ndarray) -> np.ndarray:
    """Reciprocal 2-norm condition number of each Hermitian ``S[k]`` after diagonal scaling.

    The scaling ``D^-1/2 S D^-1/2`` (``D = diag S``) makes the test independent of
    the inputs' units; a zero diagonal entry (an input absent) gives 0.
    """
    d = np.real(np.einsum("kii->ki", S))
    ok = np.all(d > 0, axis=1)
    out = np.zeros(S.shape[0])
    if ok.any():
        s = 1.0 / np.sqrt(d[ok])
        R = S[ok] * s[:, :, None] * s[:, None, :]
        ev = np.linalg.eigvalsh(R)
        out[ok] = np.clip(ev[:, 0], 0.0, None) / ev[:, -1]
    return out


# -- H1 -------------------------------------------------------------------------------------------
DetrendKind = Literal["mean", "constant", "linear", "none"]
_DETRENDS = ("mean", "constant", "linear", "none")

#: Bytes of windowed segments (per signal) transformed at once: bounds the
#: working memory of long records.
CHUNK_BYTES = 8 * 2**20

#: Frequency bins whose spectral sums are updated, inverted and solved at
#: once: the temporaries of the H1 algebra stay a few MiB whatever ``nperseg``.
BLOCK_BINS = 2048


def _segment_spectra(x: np.ndarray, nperseg: int, step: int, w: np.ndarray, detrend: str,
                     chunk: int) -> Any:
    """Windowed one-sided DFTs of the segments of ``x`` (n_samples, n_ch), ``chunk`` at a time.

    Yields arrays ``(n_chunk_seg, n_ch, n_bins)``. ``detrend``: ``"mean"`` (the
    record's mean removed), ``"constant"`` / ``"linear"`` (each segment's mean /
    least-squares line removed, as :func:`scipy.signal.detrend`), ``"none"``.
    """
    frames = sliding_window_view(x, nperseg, axis=0)[::step]  # (n_seg, n_ch, nperseg), a view
    mean = x.mean(axis=0)[None, :, None] if detrend == "mean" else None
    t = None
    if detrend == "linear":
        t = np.arange(nperseg, dtype=np.float64) - (nperseg - 1) / 2.0
        t /= np.sqrt(np.dot(t, t))  # unit norm, orthogonal to the constant
    for s0 in range(0, frames.shape[0], chunk):
        fr = frames[s0:s0 + chunk]
        if mean is not None:
            fr = fr - mean
        elif detrend in ("constant", "linear"):
            fr = fr - fr.mean(axis=-1, keepdims=True)
            if t is not None:
                fr -= (fr @ t)[..., None] * t
        spectra = np.fft.rfft(fr * w, axis=-1)
        del fr  # not kept alive while the caller works on the spectra
        yield spectra


def _excitation_checks(exps: list[tuple[np.ndarray, np.ndarray]]) -> None:
    """Refuse inputs that are constant in every experiment; warn about constant outputs."""
    n_in, n_out = exps[0][0].shape[1], exps[0][1].shape[1]
    still_u = np.ones(n_in, dtype=bool)
    still_y = np.ones(n_out, dtype=bool)
    for u, y in exps:
        still_u &= np.all(u == u[:1], axis=0)
        still_y &= np.all(y == y[:1], axis=0)
    if still_u.any():
        names = [f"u{j + 1} (column {j} of u)" for j in np.flatnonzero(still_u)]
        raise ValueError(
            f"input(s) {', '.join(names)} are constant in every experiment: not excited, so "
            "their FRF columns cannot be estimated; check the actuator channel, or leave the "
            "input out"
        )
    if still_y.any():
        names = [f"y{j + 1} (column {j} of y)" for j in np.flatnonzero(still_y)]
        warn(f"output(s) {', '.join(names)} are constant in every experiment (a dead or "
             "saturated sensor?): their rows of H are zero", stacklevel=4)


#: Records whose largest magnitude lies in ``[2^-RECORD_RANGE_EXP, 2^RECORD_RANGE_EXP]`` are
#: transformed as given; outside, the estimators work on records divided by an exact power
#: of two (the spectral sums, up to ``n_seg nperseg^2`` times a squared sample, then neither
#: over- nor underflow) and scale ``H`` and its ``std`` back.
RECORD_RANGE_EXP = 200


def _record_unit(tops: Sequence[float]) -> float:
    """The power of two nearest the largest of the records' magnitudes ``tops`` when it lies
    outside the safe range, else 1."""
    return pow2_unit_outside(max(tops), RECORD_RANGE_EXP)


def _in_safe_units(exps: list[tuple[np.ndarray, np.ndarray]],
                   tops: tuple[list[float], list[float]]
                   ) -> tuple[list[tuple[np.ndarray, np.ndarray]], float, float]:
    """The experiments with inputs and outputs each in the safe range, and the units
    ``(unit_u, unit_y)`` they were divided by: one unit for all the inputs of all
    experiments and one for all the outputs (the sums run over experiments); ``tops``: the
    records' largest magnitudes from :func:`_experiments`. H1 and the periodic estimates
    are equivariant: ``u / a`` and ``y / b`` give ``H a / b`` exactly for powers of two
    ``a``, ``b``. Records of 1e160 (or 1e-300) otherwise overflowed (underflowed) their
    spectral sums, and the inputs were reported as not persistently exciting."""
    unit_u = _record_unit(tops[0])
    unit_y = _record_unit(tops[1])
    if unit_u == 1.0 and unit_y == 1.0:
        return exps, 1.0, 1.0
    return [(u / unit_u, y / unit_y) for u, y in exps], unit_u, unit_y


def _frf_in_units(freq: np.ndarray, H: np.ndarray, std: np.ndarray, coherence: np.ndarray | None,
                  unit_u: float, unit_y: float) -> FRF:
    """The FRF of the estimate made in safe units (:func:`_in_safe_units`), in the records'
    units: ``H`` and ``std`` times ``unit_y / unit_u`` (exact), refused when that leaves the
    float64 range."""
    gain = unit_y / unit_u
    if gain != 1.0:
        top = float(np.max(np.abs(H))) if H.size else 0.0
        with np.errstate(over="ignore", under="ignore", invalid="ignore"):
            H, std = H * gain, std * gain
        if not (np.all(np.isfinite(H)) and np.all(np.isfinite(std))):
            raise ValueError(
                f"the estimated H exceeds the float64 range (outputs of about {unit_y:.3g} per "
                f"input of about {unit_u:.3g}): express the records in other units")
        if top > 0 and not top * gain >= np.finfo(float).tiny:
            raise ValueError(
                f"the estimated H lies below the float64 range (outputs of about {unit_y:.3g} "
                f"per input of about {unit_u:.3g}): express the records in other units")
    return FRF(freq, H, std=std, coherence=coherence)


def estimate_frf(
    experiments: Experiment | Sequence[Experiment],
    fs: float,
    *,
    nperseg: int | None = None,
    window: Any = "hann",
    overlap: float = 0.5,
    detrend: DetrendKind = "mean",
    progress: Callable[[int, int], None] | None = None,
    band: tuple[float, float] | None = None,
) -> FRF:
    r"""Multi-experiment H1 estimate of a MIMO FRF from time records (Welch segments).

    Every experiment is cut into segments of ``nperseg`` samples (overlapping by
    ``overlap``), each segment is windowed and Fourier transformed, and the
    cross-spectra of *all segments of all experiments* are summed:
    ``S_uu = sum U U^H``, ``S_yu = sum Y U^H``. Then, per frequency,
    ``H = S_yu S_uu^-1``. Because the sums run over all experiments, several
    runs that each excite only one input direction (e.g. a symmetric and an
    antisymmetric run) combine into the full MIMO FRF, as long as together
    they excite every input direction at every frequency.

    Parameters
    ----------
    experiments : tuple (u, y) or list of tuples
        One experiment ``(u, y)`` or a list of them. ``u`` is
        ``(n_samples, n_in)`` (input / actuator signals), ``y`` is
        ``(n_samples, n_out)`` (measured outputs), sampled together at ``fs``;
        1-D arrays are one channel. Experiments may differ in length.
    fs : float
        Sampling frequency in Hz (> 0).
    nperseg : int, optional
        Segment length in samples; it sets the frequency resolution
        ``fs / nperseg``. Default: the largest power of two not above an
        eighth of the shortest record (so about 15 half-overlapping segments
        per experiment), at least 8. Use segments much longer than the decay
        time of the system's lightest-damped mode, or the estimate is biased by
        leakage (which the reported ``std`` does not include).
    window : str, tuple or array_like, optional
        Window applied to each segment: anything :func:`scipy.signal.get_window`
        accepts (default ``"hann"``) or ``nperseg`` weights.
    overlap : float, optional
        Fraction of ``nperseg`` by which consecutive segments overlap, in
        ``[0, 1)`` (default 0.5).
    detrend : {"mean", "constant", "linear", "none"}, optional
        ``"mean"`` (default): the mean of every channel of every record is
        removed, segments are left as they are. ``"constant"`` / ``"linear"``:
        each segment's mean / least-squares line is removed from ``u`` and
        ``y`` alike (as ``scipy.signal.csd(detrend=...)``), which removes
        sensor drift from the lowest bins. ``"none"``: nothing removed. See
        Notes for why the default is ``"mean"``.
    progress : callable, optional
        ``progress(done, total)`` after each chunk of segments is transformed: segments
        done and in all (over every experiment). Off by default; the library itself never
        prints.
    band : (float, float), optional
        ``(low, high)`` in Hz (edges inclusive): estimate only the lines in this band,
        for inputs excited over part of the spectrum (band-limited noise: the lines
        above its cut-off carry no input power, and without ``band`` the estimate is
        refused as not persistently exciting there). The lines kept are the same
        numbers as those of the whole-spectrum estimate (each line is estimated on its
        own). Default: every line from ``fs / nperseg`` to ``fs / 2``.

    Returns
    -------
    FRF
        Frequencies ``k fs / nperseg`` for ``k = 1 .. nperseg // 2`` (the 0 Hz
        bin is dropped; only those in ``band`` when given), with ``std``
        (standard deviation of the random error of each complex entry) and
        ``coherence`` (multiple coherence of each output with all inputs) filled.
        Inputs are named ``u1, u2, ...`` and outputs ``y1, y2, ...``; rename
        them with ``frf.replace(inputs=..., outputs=...)``.

    Raises
    ------
    ValueError
        Bad shapes, NaN/Inf (the message names the experiment, the channels
        and the first bad sample), mismatched lengths, records shorter than
        ``nperseg``, fewer segments than needed, an unknown ``detrend``, an
        input constant in every experiment, or inputs that are not
        persistently exciting at some frequencies (the message lists them):
        an input with no power there (below ``1e-14`` of its power at its
        strongest frequency), or ``S_uu`` singular or, after scaling to unit
        diagonal, with reciprocal condition number below ``1e-10`` (inputs
        that are not independent, e.g. one single-direction run alone); the
        message suggests the ``band`` of the longest run of excited lines. A
        ``band`` with bad edges or holding none of the lines.
    TypeError
        ``experiments`` not a ``(u, y)`` pair or a list of them; non-numeric data.

    Notes
    -----
    **Offsets and drift.** By default the mean of every channel of every
    experiment is removed before segmenting (sensor offsets would otherwise
    leak into the lowest bins); the segments themselves are not detrended, so
    the processing is linear, the same for ``u`` and ``y``, and never creates
    input power where there was none. Slow drift (a ramp or random walk on a
    sensor) then acts as output noise at the lowest two or three bins: H1 is
    off there but ``std`` and ``coherence`` say so. ``detrend="linear"``
    removes the drift (tested: 20 units of ramp on outputs of unit std leave
    the lowest bins as accurate as without drift), at a price: detrending a
    narrow-band input (a sine, a sparse multisine) spreads part of it over
    the lowest bins, so inputs look excited where they are not and the
    "not persistently exciting" check no longer fires there. Use it for
    broadband records with drift. An input constant in every experiment is
    refused (not excited); an output constant in every experiment gets a
    :class:`DecouplingWarning` (dead sensor?).

    **Memory.** Segments are windowed and transformed a chunk of about 8 MiB
    per signal at a time (at least the segments one lag needs), and the
    spectral sums are updated, inverted and solved :data:`BLOCK_BINS`
    frequencies at a time, so beyond the records the working memory is
    bounded by the spectral sums (``2 n_in^2 + n_out n_in`` complex values and
    ``n_out`` reals per frequency), the output, four times one chunk's
    spectra and 16 MiB of block temporaries; it does not grow with the record
    length (tested). Measured with tracemalloc, 10 min at 2 kHz, 8 inputs, 6
    outputs: 73 MB above the 134 MB of records with ``nperseg=2048``; with
    the default ``nperseg`` of 131072 (65536 frequencies, an output of
    79 MB) 308 MB, of which the spectral sums are 188 MB: they hold every
    frequency until the last segment is in, about 2.4 times the output for
    8 inputs and 6 outputs (the ratio grows with ``n_in / n_out``).

    **Random error.** Write each segment's spectra as ``Y_s = H U_s + V_s``,
    with ``V_s`` output noise independent of the inputs. Then, given the
    inputs, ``H_est - H = (sum_s V_s U_s^H) S_uu^-1`` is a linear
    least-squares error, and for output ``i``

    .. math::

        \operatorname{Var} \hat H_{ij} = \sigma_i^2 \,[S_{uu}^{-1} M S_{uu}^{-1}]_{jj},
        \qquad M = \sum_{s,t} c_{ts}\, U_s U_t^H ,

    where ``sigma_i^2 = E|V_si|^2`` and ``c_ts`` is the correlation of the
    windowed noise DFTs of segments ``s`` and ``t``, which is 0 unless they
    overlap: ``c = sum_n w[n] w[n + d D] / sum_n w[n]^2`` times the phase
    ``exp(+-2 pi j k d D / nperseg)`` for segments ``d`` steps of ``D``
    samples apart (Welch's overlap correlation, for noise that is white over
    the window's bandwidth). Without overlap ``M = S_uu`` and this is the
    textbook ``sigma_i^2 [S_uu^-1]_jj``. ``sigma_i^2`` is estimated from the
    residual spectrum ``S_vv,ii = S_yy,ii - (H_est S_uy)_ii`` as
    ``S_vv,ii / (n_seg - tr(S_uu^-1 M))``, unbiased in the same model (it
    reduces to ``n_seg - n_in`` degrees of freedom without overlap). ``std``
    is the square root: the root-mean-square size of the complex error. The
    multiple coherence of output ``i`` is ``1 - S_vv,ii / S_yy,ii``.

    The estimate assumes noise on the outputs only (noise on the measured
    inputs biases H1 towards zero) and ignores leakage (segments must be long
    compared with the system's impulse response).

    References
    ----------
    .. [1] J. S. Bendat and A. G. Piersol, *Random Data: Analysis and
       Measurement Procedures*, 4th ed., Wiley, 2010, ch. 7 (multiple-input /
       output relationships: conditioned spectra, multiple coherence) and
       ch. 9 (statistical errors of the estimated frequency response functions).
    .. [2] R. Pintelon and J. Schoukens, *System Identification: A Frequency
       Domain Approach*, 2nd ed., Wiley-IEEE Press, 2012, ch. 2 (FRF
       measurement of MIMO systems, H1 from multiple experiments).
    .. [3] P. D. Welch, "The use of fast Fourier transform for the estimation
       of power spectra", IEEE Trans. Audio Electroacoust. 15(2), 1967
       (overlapped segments and their correlation).

    Examples
    --------
    >>> import numpy as np
    >>> from frfdecouple import estimate_frf
    >>> rng = np.random.default_rng(0)
    >>> u = rng.standard_normal((8192, 2))
    >>> y = u @ np.array([[1.0, 0.5], [0.2, -1.0]]).T + 0.01 * rng.standard_normal((8192, 2))
    >>> frf = estimate_frf((u, y), fs=100.0, nperseg=256)
    >>> frf.H.shape, float(frf.freq[0])
    ((2, 2, 128), 0.390625)
    >>> bool(np.allclose(frf.H[:, :, 10].real, [[1.0, 0.5], [0.2, -1.0]], atol=0.01))
    True
    """
    tops: tuple[list[float], list[float]] = ([], [])
    exps = _experiments(experiments, tops)
    fs = check_real(fs, "fs", positive=True)
    exps, unit_u, unit_y = _in_safe_units(exps, tops)
    if not isinstance(detrend, str) or detrend not in _DETRENDS:
        raise ValueError(f"detrend must be one of {list(_DETRENDS)}, got {detrend!r}")
    _excitation_checks(exps)
    n_in, n_out = exps[0][0].shape[1], exps[0][1].shape[1]
    n_min = min(u.shape[0] for u, _ in exps)
    if nperseg is None:
        nperseg = max(8, 1 << max(int(np.floor(np.log2(max(n_min // 8, 1)))), 0))
    else:
        nperseg = check_int(nperseg, "nperseg", minimum=4)
    if nperseg > n_min:
        short = [i for i, (u, _) in enumerate(exps) if u.shape[0] < nperseg]
        raise ValueError(
            f"nperseg={nperseg} is longer than experiment(s) {short} (the shortest has {n_min} "
            f"samples); choose nperseg <= {n_min} or drop the short records"
        )
    overlap = check_real(overlap, "overlap", nonnegative=True)
    if overlap >= 1.0:
        raise ValueError(f"overlap must be in [0, 1), got {overlap:g}")
    step = nperseg - int(round(overlap * nperseg))
    if step < 1:
        raise ValueError(
            f"overlap={overlap:g} leaves no step between segments of {nperseg} samples"
        )
    w = _window(window, nperseg)
    # Correlation of the windowed DFTs of white noise in segments d steps apart.
    lags = []
    d = 1
    while d * step < nperseg:
        c = float(np.dot(w[: nperseg - d * step], w[d * step:]) / np.dot(w, w))
        if c != 0.0:
            lags.append((d, c))
        d += 1

    n_bins = nperseg // 2 + 1
    freq_all = _frequency_grid(n_bins, fs, nperseg, "nperseg")
    # the lines kept (the 0 Hz bin is always dropped): a contiguous range of the grid
    lines = slice(1, n_bins) if band is None else _band_lines(freq_all, band, nperseg)
    Suu = np.zeros((n_bins, n_in, n_in), dtype=complex)
    Syu = np.zeros((n_bins, n_out, n_in), dtype=complex)
    Syy = np.zeros((n_bins, n_out))
    M = np.zeros((n_bins, n_in, n_in), dtype=complex)
    phase_k = np.exp(2j * np.pi * np.arange(n_bins) * step / nperseg)
    n_seg = 0
    max_lag = lags[-1][0] if lags else 0
    chunk = max(max_lag + 1, CHUNK_BYTES // (16 * max(n_in, n_out) * n_bins))
    if progress is not None and not callable(progress):
        raise TypeError(f"progress must be a callable progress(done, total) or None, got "
                        f"{type(progress).__name__}")
    total_seg = sum(1 + (u.shape[0] - nperseg) // step for u, _ in exps)
    done_seg = 0
    for i, (u, y) in enumerate(exps):
        tail = np.zeros((0, n_in, n_bins), dtype=complex)  # the previous chunk's last segments
        n_exp_seg = 0
        for U, Y in zip(_segment_spectra(u, nperseg, step, w, detrend, chunk),
                        _segment_spectra(y, nperseg, step, w, detrend, chunk),
                        strict=True):  # (n_s, n_ch, n_bins) each
            n_exp_seg += U.shape[0]
            _accumulate(U, Y, tail, lags, phase_k, Suu, Syu, Syy, M)
            if max_lag:  # a copy, so that U goes before the next chunk is transformed
                tail = (U[-max_lag:].copy() if U.shape[0] >= max_lag
                        else np.concatenate([tail, U])[-max_lag:])
            done_seg += U.shape[0]
            if progress is not None:
                progress(min(done_seg, total_seg), total_seg)
            del U, Y
        n_seg += n_exp_seg
        logger.info("experiment %d: %d samples, %d segments of %d", i, u.shape[0], n_exp_seg,
                    nperseg)
    M += Suu
    if n_seg <= n_in:
        raise ValueError(
            f"{n_seg} segment(s) of {nperseg} samples in all experiments, but estimating {n_in} "
            f"inputs and the noise needs more than {n_in}; use a smaller nperseg or longer records"
        )
    Suu, Syu, Syy, M = Suu[lines], Syu[lines], Syy[lines], M[lines]
    freq = freq_all[lines]
    power = np.real(np.einsum("kii->ki", Suu))  # (n_freq, n_in)
    absent = power <= ABSENT_MIN * power.max(axis=0)
    rc = np.concatenate([_rcond(Suu[k0:k0 + BLOCK_BINS]) for k0 in range(0, freq.size,
                                                                          BLOCK_BINS)])
    bad = ~(rc >= RCOND_MIN) | absent.any(axis=1)
    if bad.any():
        missing = [f"u{j + 1}" for j in range(n_in) if absent[:, j].any()]
        why = (f"input(s) {', '.join(missing)} have no power there (below {ABSENT_MIN:g} of "
               "their strongest frequency) or " if missing else "")
        raise ValueError(
            f"the inputs are not persistently exciting at {_bad_freqs(freq, bad)}: {why}the "
            f"input spectral matrix S_uu is singular or ill-conditioned there (reciprocal "
            f"condition number after scaling to unit diagonal < {RCOND_MIN:g}; smallest "
            f"{rc.min():.3g}); every input direction must be excited at every frequency: add "
            f"experiments that excite the missing directions, or use independent inputs"
            f"{_band_hint(freq, bad)}"
        )
    std = np.empty((n_out, n_in, freq.size))
    coh = np.empty((n_out, freq.size))
    for k0 in range(0, freq.size, BLOCK_BINS):
        kb = slice(k0, k0 + BLOCK_BINS)
        H_b, var_b, coh_b = _h1_block(Suu[kb], Syu[kb], Syy[kb], M[kb], n_seg)
        Syu[kb] = H_b  # H takes the place of S_yu, block by block
        std[:, :, kb] = np.sqrt(var_b).transpose(1, 2, 0)
        coh[:, kb] = coh_b.T
    del Suu, M, power, rc
    logger.info("H1 from %d experiment(s), %d segments, %d frequencies %.4g-%.4g Hz",
                len(exps), n_seg, freq.size, freq[0], freq[-1])
    return _frf_in_units(freq, Syu.transpose(1, 2, 0), std, coh, unit_u, unit_y)


#: Fewest inputs from which :func:`_accumulate` forms its sums of outer products over the
#: segments by batched matrix products (one BLAS product per frequency bin) instead of
#: ``np.einsum``'s loops: the same sums to rounding (added in another order), 2.3-3.5 times
#: faster from 4 inputs on (measured on a chunk of 2048-sample segments, 1025 bins: 8 inputs
#: 4.97 -> 1.25 ms a sum, 4 inputs 2.54 -> 1.03 ms), hardly at 2 or 3. The estimates of 2- and
#: 3-input records (the bundled beam-tank records among them) keep their einsum, bit for bit.
SUMS_BLAS_MIN_INPUTS = 4


def _conj_rows(Q: np.ndarray) -> np.ndarray:
    """``conj(Q)`` of segment spectra ``(n_s, n_ch, n_bins)`` laid out ``(n_bins, n_s, n_ch)``
    C-contiguous: the right operand of :func:`_outer_sums_blas`."""
    out = np.empty((Q.shape[2], Q.shape[0], Q.shape[1]), dtype=complex)
    np.conjugate(Q.transpose(2, 0, 1), out=out)
    return out


def _outer_sums_blas(P: np.ndarray, Qh: np.ndarray) -> np.ndarray:
    """``sum_s P[s, i, k] conj(Q[s, j, k])`` as ``(n_bins, i, j)``, from ``P`` ``(n_s, n_i,
    n_bins)`` and ``Qh = _conj_rows(Q)``: one matrix product per bin."""
    return np.ascontiguousarray(P.transpose(2, 1, 0)) @ Qh


def _outer_sums_loops(P: np.ndarray, Qc: np.ndarray) -> np.ndarray:
    """The sums of :func:`_outer_sums_blas` from ``P`` and ``Qc = conj(Q)`` (both ``(n_s,
    n_ch, n_bins)``) by ``np.einsum``'s loops."""
    return np.einsum("sik,sjk->kij", P, Qc)


def _accumulate(U: np.ndarray, Y: np.ndarray, tail: np.ndarray,
                lags: list[tuple[int, float]], phase_k: np.ndarray, Suu: np.ndarray,
                Syu: np.ndarray, Syy: np.ndarray, M: np.ndarray) -> None:
    """Add one chunk of segment spectra to the spectral sums, :data:`BLOCK_BINS` bins at a time.

    ``U``, ``Y``: ``(n_s, n_ch, n_bins)``; ``tail``: the previous chunk's last
    input segments, which precede ``U`` in the lag products
    ``M += c_d e^{...} sum_s U_{s-d} U_s^H + (.)^H`` of the error model (joined
    to ``U`` one block of bins at a time, not for the whole spectrum).
    """
    n_bins = U.shape[2]
    t0 = tail.shape[0]
    # the sums of outer products and the conjugated operand they take
    outer, conj = ((_outer_sums_blas, _conj_rows) if U.shape[1] >= SUMS_BLAS_MIN_INPUTS
                   else (_outer_sums_loops, np.conjugate))
    for k0 in range(0, n_bins, BLOCK_BINS):
        kb = slice(k0, k0 + BLOCK_BINS)
        Uk, Yk = U[:, :, kb], Y[:, :, kb]
        Uh = conj(Uk)
        Suu[kb] += outer(Uk, Uh)
        Syu[kb] += outer(Yk, Uh)
        Syy[kb] += np.einsum("sik,sik->ki", Yk, Yk.conj()).real
        if not lags:
            continue
        Bk = np.concatenate([tail[:, :, kb], Uk]) if t0 else Uk
        for d, c in lags:
            first = max(t0, d)  # pairs (s - d, s) with s in this chunk
            if Bk.shape[0] > first:
                # sum_s U_{s-d} U_s^H
                B = outer(Bk[first - d:Bk.shape[0] - d], conj(Bk[first:]))
                B *= (c * phase_k[kb]**d)[:, None, None]
                M[kb] += B + B.conj().transpose(0, 2, 1)


def _h1_block(Suu: np.ndarray, Syu: np.ndarray, Syy: np.ndarray, M: np.ndarray,
              n_seg: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """H1, the variance of its random error and the coherence on one block of frequencies."""
    Suu_inv = np.linalg.inv(Suu)
    H = Syu @ Suu_inv  # (n_block, n_out, n_in)
    Svv = np.clip(Syy - np.einsum("kij,kij->ki", H, Syu.conj()).real, 0.0, None)
    dof = n_seg - np.einsum("kij,kji->k", Suu_inv, M).real
    dof = np.clip(dof, 1.0, None)
    G = np.einsum("kjj->kj", Suu_inv @ M @ Suu_inv).real  # (n_block, n_in)
    var = (Svv / dof[:, None])[:, :, None] * np.clip(G, 0.0, None)[:, None, :]
    with np.errstate(invalid="ignore", divide="ignore"):
        coh = np.where(Syy > 0, 1.0 - Svv / np.where(Syy > 0, Syy, 1.0), 0.0)
    return H, var, np.clip(coh, 0.0, 1.0)


# -- periodic -------------------------------------------------------------------------------------
PeriodicMethod = Literal["auto", "per_line", "local"]
_PERIODIC_METHODS = ("auto", "per_line", "local")


def _default_local_lines(n_in: int, n_exp: int, order: int) -> int:
    """Smallest odd window with ``n_in + 1`` equations per output beyond the unknowns."""
    n_lines = -(-(n_in * (order + 1) + n_in + 1) // n_exp)  # ceil
    return n_lines + 1 - n_lines % 2


def _local_polynomial(
    lines: np.ndarray,
    freq: np.ndarray,
    Ub: np.ndarray,
    Yb: np.ndarray,
    Us: list[np.ndarray],
    Ys: list[np.ndarray],
    order: int,
    n_lines: int | None,
) -> tuple[np.ndarray, np.ndarray, int, tuple[np.ndarray | None, int, int]]:
    """Local polynomial estimate of ``H`` at every excited line, and its variance.

    ``lines`` are the DFT indices of the ``n_f`` excited lines, ``Ub`` ``(n_f, n_in,
    n_exp)`` and ``Yb`` ``(n_f, n_out, n_exp)`` the period-averaged spectra there,
    ``Us[e]`` ``(P_e, n_f, n_in)`` and ``Ys[e]`` ``(P_e, n_f, n_out)`` the spectra of
    every period. Returns ``H`` ``(n_f, n_out, n_in)``, its variance, the window
    length used and the lack-of-fit statistic per line and output (``None``
    without residual degrees of freedom; NaN where the data are noiseless) with
    its numerator and denominator degrees of freedom.
    """
    n_f, n_in, n_exp = Ub.shape
    n_out = Yb.shape[1]
    n_par = n_in * (order + 1)  # unknowns per output: H0, H1, ... each 1 x n_in
    n_fit = -(-n_par // n_exp)  # fewest lines that determine them
    if n_lines is None:
        n_lines = _default_local_lines(n_in, n_exp, order)
    elif n_lines < n_fit:
        raise ValueError(
            f"local_lines={n_lines} gives {n_lines * n_exp} equation(s) per output for "
            f"{n_par} unknowns ({n_in} inputs x polynomial order {order} + 1); use local_lines "
            f">= {n_fit}, a lower local_order, or more experiments"
        )
    if n_f < n_lines:
        raise ValueError(
            f"only {n_f} excited line(s), but the local polynomial method (order {order}, "
            f"{n_in} inputs, {n_exp} experiment(s)) needs a window of {n_lines} excited lines; "
            f"excite more lines (a longer period or a denser multisine), lower local_order or "
            f"local_lines, or measure {n_in} experiments with independent inputs"
        )
    # Window of n_lines consecutive excited lines around each line; one-sided at the edges.
    start = np.clip(np.arange(n_f) - n_lines // 2, 0, n_f - n_lines)
    idx = start[:, None] + np.arange(n_lines)  # (n_f, N)
    r = (lines[idx] - lines[:, None]).astype(np.float64)  # offset in DFT lines
    half = np.abs(r).max(axis=1, keepdims=True)
    r /= np.where(half > 0, half, 1.0)  # in [-1, 1]: conditioning only, H0 is unchanged
    powers = r[:, :, None] ** np.arange(order + 1)  # (n_f, N, R + 1)
    M = n_lines * n_exp
    # K[f, (l, e), (s, j)] = r_l^s U_j(l, e): Y_o(l, e) = sum_{s, j} H_s[o, j] K[...]
    K = np.einsum("fls,flje->flesj", powers, Ub[idx]).reshape(n_f, M, n_par)
    cn = np.linalg.norm(K, axis=1)  # (n_f, n_par)
    present = np.all(cn > 0, axis=1)
    Ks = K / np.where(cn > 0, cn, 1.0)[:, None, :]
    W, sv, Vh = np.linalg.svd(Ks, full_matrices=False)  # sv (n_f, n_par): M >= n_par
    with np.errstate(invalid="ignore", divide="ignore"):
        rc = np.where(present, (sv[:, -1] / np.where(sv[:, 0] > 0, sv[:, 0], 1.0)) ** 2, 0.0)
    bad = ~(rc >= RCOND_MIN)
    if bad.any():
        raise ValueError(
            f"the inputs are locally rank deficient at {_bad_freqs(freq, bad)} (centre of "
            f"the window): over {n_lines} neighbouring excited lines the {n_exp} experiment(s) "
            f"do not excite the {n_in} inputs independently enough to fit a polynomial of order "
            f"{order} per FRF entry (reciprocal condition number of the column-scaled local "
            f"regression matrix < {RCOND_MIN:g}; smallest {rc.min():.3g}), or an input has no "
            "power there. One experiment needs input spectra that vary independently from line "
            "to line, e.g. a different random-phase multisine or random periodic signal on each "
            "input; inputs that are scaled, sign-flipped or smoothly filtered copies of one "
            f"signal cannot be separated: measure {n_in} experiments with independent inputs"
        )
    Kp = (Vh.conj().transpose(0, 2, 1) / sv[:, None, :]) @ W.conj().transpose(0, 2, 1)
    Kp /= cn[:, :, None]  # pinv(K) = D^-1 pinv(K D^-1), (n_f, n_par, M)
    Yw = Yb[idx].transpose(0, 2, 1, 3).reshape(n_f, n_out, M)
    theta = Yw @ Kp.transpose(0, 2, 1)  # (n_f, n_out, n_par)
    H = theta[:, :, :n_in]
    # The local polynomial at every line of its window, Hl[f, l, o, j].
    Hl = np.einsum("fls,fosj->floj", powers, theta.reshape(n_f, n_out, order + 1, n_in))
    B = Kp[:, :n_in, :].reshape(n_f, n_in, n_lines, n_exp)  # H0 = sum_(l, e) Y(l, e) B
    var = np.zeros(H.shape)
    pure = np.zeros((n_f, n_out))  # sum over the window's rows of Var(Zbar(l, e))
    dof_pure = 0
    for e, (Ue, Ye) in enumerate(zip(Us, Ys, strict=True)):
        P = Ue.shape[0]
        Be = B[:, :, :, e]  # (n_f, n_in, N): experiment e's share of the fit
        est = np.empty((P, n_f, n_out, n_in), dtype=complex)
        s1 = np.zeros((n_f, n_lines, n_out), dtype=complex)
        s2 = np.zeros((n_f, n_lines, n_out))
        for p in range(P):
            Z = Ye[p][idx] - np.einsum("floj,flj->flo", Hl, Ue[p][idx])  # (n_f, N, n_out)
            est[p] = np.einsum("flo,fjl->foj", Z, Be)
            s1 += Z
            s2 += np.abs(Z) ** 2
        var += np.sum(np.abs(est - est.mean(axis=0)) ** 2, axis=0) / (P - 1) / P
        pure += np.sum(np.clip(s2 - np.abs(s1) ** 2 / P, 0.0, None), axis=1) / (P - 1) / P
        dof_pure += 2 * (P - 1) * n_lines
    lof = None
    if M > n_par:
        # Lack of fit: residual mean square of the fit to the averaged spectra over the
        # pure-error (period-to-period) variance of the averages, per window and output.
        res = Yw - theta @ K.transpose(0, 2, 1)  # (n_f, n_out, M)
        ms_res = np.sum(np.abs(res) ** 2, axis=2) / (M - n_par)
        ms_pure = pure / M
        testable = ms_pure > 1e-20 * np.mean(np.abs(Yw) ** 2, axis=2)  # noise above round-off
        lof = np.full((n_f, n_out), np.nan)
        lof[testable] = ms_res[testable] / ms_pure[testable]
    return H, var, n_lines, (lof, 2 * (M - n_par), dof_pure)


def _report_lack_of_fit(freq: np.ndarray, lof: np.ndarray, dfn: int, dfd: int,
                        n_lines: int) -> None:
    """Log the local fit's lack-of-fit statistics; warn when H is clearly not smooth."""
    testable = np.isfinite(lof)
    if not testable.any():
        logger.info("local polynomial method: noiseless data, no lack-of-fit test")
        return
    n_out = lof.shape[1]
    from scipy import stats  # imported here: slow to import

    crit = float(stats.f.isf(LACK_OF_FIT_ALPHA / n_out, dfn, dfd))
    flagged = np.any(np.where(testable, lof, 0.0) > crit, axis=1)
    n_tested = int(testable.any(axis=1).sum())
    expected = LACK_OF_FIT_ALPHA * n_tested
    logger.info(
        "local polynomial method: median ratio of the residual-based to the period-based std "
        "%.3g (about 1 when H is smooth over the window); %d of %d lines fail the lack-of-fit "
        "F test at the %g level (%.1f expected by chance)",
        float(np.sqrt(np.nanmedian(lof))), int(flagged.sum()), n_tested, LACK_OF_FIT_ALPHA,
        expected)
    if flagged.sum() > max(5.0, 5.0 * expected):
        warn(
            f"estimate_frf_periodic: the local polynomial model does not fit the data at "
            f"{_bad_freqs(freq, flagged)}: there the residual of the local fit exceeds the "
            f"period-to-period noise (lack-of-fit F test at the {LACK_OF_FIT_ALPHA:g} level; "
            f"{expected:.1f} such lines expected by chance). H is probably not smooth over the "
            f"{n_lines}-line window there (a resonance whose half-power bandwidth spans few "
            "lines: use a longer period), or the system is nonlinear or not in steady state; "
            "the estimate is biased there and the bias is not included in std"
        )


#: Level of the test, per line of a periodic record, that the period-averaged input spectra
#: stand above the period-to-period noise of the measured inputs (its critical value is
#: below 100 for every number of inputs, experiments and periods).
INPUT_NOISE_ALPHA = 1e-2


def _report_input_noise_lines(freq: np.ndarray, excited: np.ndarray, power: np.ndarray,
                              Us: list[np.ndarray], Ubar: list[np.ndarray]) -> None:
    """Warn about kept lines whose input power is not above the inputs' own noise.

    ``power``: the total power of the period-averaged input spectra per line (all inputs,
    all experiments), ``Us[e]`` ``(P_e, n_bins, n_in)`` the spectra of every period and
    ``Ubar[e]`` their mean. The variance of the means is estimated from the spread over
    the periods; on a line without excitation the ratio of ``power`` to it is about
    ``F(2 n_in n_exp, 2 n_in sum_e (P_e - 1))`` distributed. A line is kept by the
    ``1e-8`` power threshold (:data:`EXCITED_MIN`) but fails this test when measured input
    noise lifts the unexcited lines of an odd or sparse multisine above the threshold:
    ``H`` there is the ratio of two noises. Warns only; the estimate is unchanged.
    """
    noise = np.zeros(power.shape)
    dfd = 0
    for U, Um in zip(Us, Ubar, strict=True):
        P = U.shape[0]
        noise += np.sum(np.abs(U - Um) ** 2, axis=(0, 2)) / ((P - 1) * P)
        dfd += 2 * U.shape[2] * (P - 1)
    suspect = excited & ~(power > 100.0 * noise)  # every critical value is below 100
    if not suspect.any():
        return
    from scipy import stats  # imported here: slow to import

    n_in, n_exp = Us[0].shape[2], len(Us)
    crit = float(stats.f.isf(INPUT_NOISE_ALPHA, 2 * n_in * n_exp, dfd))
    flagged = excited & ~(power > crit * noise)
    if flagged.any():
        warn(
            f"estimate_frf_periodic: at {_bad_freqs(freq[excited], flagged[excited])} (of the "
            "kept lines) the period-averaged input "
            "spectra do not stand above the period-to-period noise of the measured inputs (F "
            f"test at the {INPUT_NOISE_ALPHA:g} level): those lines are probably not excited "
            "(e.g. the lines between the excited ones of an odd or sparse multisine, lifted "
            f"above the {EXCITED_MIN:g} power threshold by input noise) or excited below the "
            "input noise, and their H is the ratio of two noises; leave them out (e.g. "
            "frf.select(...) with the excited lines)", stacklevel=4)


def estimate_frf_periodic(
    experiments: Experiment | Sequence[Experiment],
    fs: float,
    period: int,
    *,
    method: PeriodicMethod = "auto",
    local_order: int = 2,
    local_lines: int | None = None,
) -> FRF:
    r"""FRF from periodic (e.g. multisine) excitation, averaged over periods.

    Each experiment is cut into its whole periods of ``period`` samples
    (trailing samples after the last whole period are ignored). The DFT of
    every period gives ``U_ep``, ``Y_ep`` per experiment ``e`` and period
    ``p``; they are averaged over the periods of each experiment. Then:

    * **per line** (``n_in`` or more experiments): at every excited line the
      experiments together determine ``H``: ``H = Ybar Ubar^+`` with ``Ubar``
      the ``(n_in, n_exp)`` matrix of the experiments' mean input spectra (a
      plain inverse for ``n_exp = n_in``, a least-squares fit for more
      experiments);
    * **local polynomial method** (fewer experiments than inputs, in
      particular ONE experiment in which all inputs are excited together by
      different periodic signals): ``H`` at line ``k`` is fitted to the
      ``2w + 1`` neighbouring excited lines, assuming it is smooth there (see
      Notes).

    Parameters
    ----------
    experiments : tuple (u, y) or list of tuples
        As for :func:`estimate_frf`: ``u`` ``(n_samples, n_in)``, ``y``
        ``(n_samples, n_out)``, 1-D for one channel. Either at least ``n_in``
        experiments whose inputs are independent at every excited line (e.g.
        orthogonal multisines: the same multisine with the input signs
        permuted by a Hadamard matrix), or fewer (e.g. one) whose inputs are
        different periodic signals whose spectra vary independently from line
        to line (e.g. an independent random-phase multisine or random periodic
        signal on each input). The records should be in steady state: drop the
        transient (e.g. the first period) before calling.
    fs : float
        Sampling frequency in Hz (> 0).
    period : int
        Period of the excitation in samples; every experiment needs at least
        two whole periods (their spread gives the ``std``).
    method : {"auto", "per_line", "local"}, optional
        ``"auto"`` (default): per line when there are at least ``n_in``
        experiments (the behaviour of earlier versions, unchanged), the local
        polynomial method otherwise. ``"per_line"`` or ``"local"`` force one.
    local_order : int, optional
        Degree ``R >= 0`` of the local polynomial in the line offset (default 2).
        Only used by the local polynomial method.
    local_lines : int, optional
        Number of neighbouring excited lines (the line itself included) in each
        local fit, at least ``ceil(n_in (R + 1) / n_exp)``. Default: the
        smallest odd number giving ``n_in + 1`` equations per output more than
        the ``n_in (R + 1)`` unknowns, i.e. ``n_exp * lines >= n_in (R + 2) + 1``
        (9 lines for one experiment with 2 inputs and ``R = 2``; 13 for 3
        inputs). Only used by the local polynomial method.

    Returns
    -------
    FRF
        At the excited lines ``k fs / period`` (``k >= 1``; lines whose total
        input power is below ``1e-8`` of the strongest line are left out),
        with ``std`` filled; ``coherence`` is ``None`` (no segment averaging
        from which a coherence could be formed, with either method). A
        :class:`DecouplingWarning` names the kept lines whose mean input
        spectra do not stand above the period-to-period input noise (F test at
        the ``1e-2`` level): the unexcited lines of an odd or sparse multisine
        measured with input noise pass the power threshold, and their H is
        noise over noise.

    Raises
    ------
    ValueError
        Bad shapes, NaN/Inf, fewer than two whole periods, no excited line,
        an unknown ``method``; per line: fewer experiments than inputs (with
        ``method="per_line"``) or inputs not independent at some excited lines
        (the message lists them); local polynomial method: too few excited
        lines for the window, ``local_lines`` too small for the unknowns, or
        input spectra locally rank deficient (the message lists the lines).
    TypeError
        ``experiments`` not a ``(u, y)`` pair or a list of them; non-numeric
        data; ``period``, ``local_order`` or ``local_lines`` not an integer.

    Notes
    -----
    **Random error, per line.** With ``Z_ep = Y_ep - H U_ep`` (the part of each
    period's spectra not explained by ``H``; it contains the output noise and,
    to first order, the effect of input noise), ``H_est - H`` is, to first
    order, ``Zbar Ubar^+``. The variance of the mean ``Zbar_ie`` is
    estimated from the sample spread of ``Z_iep`` across the ``P_e`` periods,
    divided by ``P_e``; experiments are independent, so

    .. math::

        \operatorname{Var} \hat H_{ij} = \sum_e |[\bar U^+]_{ej}|^2\,
        \frac{\widehat{\operatorname{var}}_p(Z_{iep})}{P_e}.

    For a single-input experiment this is exactly the sample standard
    deviation of the per-period FRFs divided by the square root of the number
    of periods.

    **Local polynomial method** ([2]_, [3]_). One experiment gives one input
    vector per line, too few for ``n_in`` unknowns per output. Around every
    excited line ``k`` take the ``2w + 1`` neighbouring excited lines
    ``k + r`` (``r`` the offset in DFT lines; the window is shifted to be
    one-sided near the band edges, where the estimate is an extrapolation and
    noisier) and model

    .. math::

        \bar Y(k + r) = \Bigl(\sum_{s=0}^{R} H_s\, r^s\Bigr) \bar U(k + r)

    on the period-averaged spectra (every experiment contributing its own
    equations at each line); the ``n_in (R + 1)`` unknowns of each output
    follow by linear least squares, and ``H(k) = H_0``. Columns are scaled to
    unit norm and ``r`` to ``[-1, 1]`` before the fit (which changes neither
    the fit nor ``H_0``); a window whose scaled regression matrix has
    squared-singular-value ratio below ``1e-10`` is refused. Steady-state
    periodic data have no leakage/transient term, so, unlike the LPM for
    arbitrary excitation, none is estimated.

    *The smoothness assumption.* The approximation error is that of a degree
    ``R`` polynomial over the window: it is negligible when every resonance's
    half-power bandwidth ``2 zeta f_n`` spans many times the window
    (``local_lines * fs / period``), and becomes a bias near sharp
    resonances. That bias is **not** in ``std``.

    *Random error.* ``std`` is the period-to-period spread of the local
    estimates: the same linear fit (built from the mean input spectra) is
    applied to ``Z_ep(l) = Y_ep(l) - H_k(l) U_ep(l)`` of every period, with
    ``H_k(l)`` the fitted polynomial at line ``l`` of the window, and the
    sample variance of the results across periods is divided by ``P_e``
    (summed over experiments). For exactly periodic inputs this is the spread
    of the per-period local estimates divided by ``sqrt(P)``. It is chosen
    over the least-squares residual because it measures the noise alone,
    with ``2 (P - 1)`` real degrees of freedom, like the per-line method,
    whereas the residual over the window also contains the polynomial
    approximation error and, for random-phase multisines, nonlinear
    distortions (which are periodic and thus absent from the period spread;
    [2]_). The residual is still used, as a check of the smoothness
    assumption: at every line the residual mean square of the local fit (with
    ``2 (n_exp N - n_in (R + 1))`` real degrees of freedom, ``N`` the window
    length) is compared with the period-to-period variance of the averaged
    spectra pooled over the window (``2 sum_e (P_e - 1) N``), a classical
    lack-of-fit F test with the periods as replicates. Its summary (median
    ratio of residual-based to period-based ``std``, number of lines failing
    at the ``1e-3`` level) is logged, and a :class:`DecouplingWarning` names
    the lines when clearly more fail than chance explains (more than 5 and
    more than 5 times the expected number): there ``H`` is not smooth over
    the window (a resonance too sharp for the line spacing), or the system is
    nonlinear or not in steady state, and the estimate is biased. Noiseless
    data cannot be tested.

    The method used (and the window) is logged at ``logging.INFO``.

    References
    ----------
    .. [1] R. Pintelon and J. Schoukens, *System Identification: A Frequency
       Domain Approach*, 2nd ed., Wiley-IEEE Press, 2012, ch. 2 (FRF
       measurement with periodic excitation, MIMO with orthogonal multisines,
       sample (co)variances over periods) and ch. 7 (local polynomial method).
    .. [2] R. Pintelon, G. Vandersteen, J. Schoukens and Y. Rolain, "Improved
       (non-)parametric identification of dynamic systems excited by periodic
       signals -- The multivariate case", *Mechanical Systems and Signal
       Processing* 25(8), 2892-2922, 2011.
    .. [3] R. Pintelon, J. Schoukens, G. Vandersteen and K. Barbé,
       "Estimation of nonparametric noise and FRF models for multivariable
       systems -- Part I: Theory", *Mechanical Systems and Signal Processing*
       24(3), 573-595, 2010.

    Examples
    --------
    Two orthogonal experiments, per line:

    >>> import numpy as np
    >>> from frfdecouple import estimate_frf_periodic
    >>> rng = np.random.default_rng(1)
    >>> one = np.fft.irfft(np.exp(2j * np.pi * rng.random(65)) * (np.arange(65) > 0), 128)
    >>> u1 = np.tile(np.stack([one, one], axis=1), (4, 1))
    >>> u2 = np.tile(np.stack([one, -one], axis=1), (4, 1))
    >>> A = np.array([[1.0, 0.5], [0.2, -1.0]])
    >>> y1 = u1 @ A.T + 1e-3 * rng.standard_normal(u1.shape)
    >>> y2 = u2 @ A.T + 1e-3 * rng.standard_normal(u2.shape)
    >>> frf = estimate_frf_periodic([(u1, y1), (u2, y2)], fs=128.0, period=128)
    >>> frf.n_freq, bool(np.allclose(frf.H[:, :, 5].real, A, atol=0.01))
    (64, True)

    One experiment, both inputs excited at once by different random periodic
    signals (local polynomial method):

    >>> u = np.tile(rng.standard_normal((128, 2)), (4, 1))
    >>> frf = estimate_frf_periodic((u, u @ A.T), fs=128.0, period=128)
    >>> frf.H.shape, bool(np.allclose(frf.H, A[:, :, None]))
    ((2, 2, 64), True)
    """
    tops: tuple[list[float], list[float]] = ([], [])
    exps = _experiments(experiments, tops)
    fs = check_real(fs, "fs", positive=True)
    exps, unit_u, unit_y = _in_safe_units(exps, tops)
    period = check_int(period, "period", minimum=2)
    _excitation_checks(exps)
    if not isinstance(method, str) or method not in _PERIODIC_METHODS:
        raise ValueError(
            f"method must be one of 'auto', 'per_line', 'local', got {method!r}"
        )
    local_order = check_int(local_order, "local_order", minimum=0)
    if local_lines is not None:
        local_lines = check_int(local_lines, "local_lines", minimum=1)
    n_in, n_out = exps[0][0].shape[1], exps[0][1].shape[1]
    n_exp = len(exps)
    local = method == "local" or (method == "auto" and n_exp < n_in)
    if not local and n_exp < n_in:
        raise ValueError(
            f"{n_in} inputs need at least {n_in} experiments with independent inputs (one "
            f"periodic experiment gives one input vector per frequency line), got {n_exp}, for "
            "method='per_line'; repeat the measurement with e.g. the input signs permuted, or "
            "use method='local' (the local polynomial method, from neighbouring lines)"
        )
    freq_all = _frequency_grid(period // 2 + 1, fs, period, "period")
    Ubar = []
    Ydat = []
    Udat = []
    for i, (u, y) in enumerate(exps):
        n_per = u.shape[0] // period
        if n_per < 2:
            raise ValueError(
                f"experiment {i} has {u.shape[0]} samples, {n_per} whole period(s) of {period}; "
                "at least two periods are needed (their spread gives the std)"
            )
        if u.shape[0] % period:
            logger.info("experiment %d: ignoring %d trailing samples after %d whole periods",
                        i, u.shape[0] % period, n_per)
        n = n_per * period
        Uep = np.fft.rfft(u[:n].reshape(n_per, period, n_in), axis=1)  # (P, n_bins, n_in)
        Yep = np.fft.rfft(y[:n].reshape(n_per, period, n_out), axis=1)
        Udat.append(Uep)
        Ydat.append(Yep)
        Ubar.append(Uep.mean(axis=0))
    n_bins = period // 2 + 1
    Ub = np.stack(Ubar, axis=-1)  # (n_bins, n_in, n_exp)
    Yb = np.stack([Y.mean(axis=0) for Y in Ydat], axis=-1)  # (n_bins, n_out, n_exp)
    power = np.sum(np.abs(Ub) ** 2, axis=(1, 2))
    power[0] = 0.0
    excited = power > EXCITED_MIN * power.max() if power.max() > 0 else np.zeros_like(power, bool)
    if not excited.any():
        raise ValueError("the inputs excite no frequency line above 0 Hz (all inputs are constant)")
    dropped = int(excited[1:].size - excited[1:].sum())
    if dropped:
        logger.info("%d of %d lines not excited; left out", dropped, n_bins - 1)
    freq = freq_all[excited]
    Ub, Yb = Ub[excited], Yb[excited]
    if local:
        H, var, n_lines, (lof, dfn, dfd) = _local_polynomial(
            np.flatnonzero(excited), freq, Ub, Yb, [U[:, excited] for U in Udat],
            [Y[:, excited] for Y in Ydat], local_order, local_lines)
        logger.info(
            "periodic FRF by the local polynomial method (order %d, windows of %d excited "
            "lines, one-sided at the band edges) from %d experiment(s) for %d inputs, %d lines "
            "%.4g-%.4g Hz", local_order, n_lines, n_exp, n_in, freq.size, freq[0], freq[-1])
        if lof is not None:
            _report_lack_of_fit(freq, lof, dfn, dfd, n_lines)
        _report_input_noise_lines(freq_all, excited, power, Udat, Ubar)
        return _frf_in_units(freq, H.transpose(1, 2, 0), np.sqrt(var).transpose(1, 2, 0), None,
                             unit_u, unit_y)
    scale = np.sqrt(np.sum(np.abs(Ub) ** 2, axis=2))  # per input row
    with np.errstate(invalid="ignore", divide="ignore"):
        Un = Ub / np.where(scale > 0, scale, 1.0)[:, :, None]
        svn = np.linalg.svd(Un, compute_uv=False)
        rc = np.where(np.all(scale > 0, axis=1), svn[:, -1] / svn[:, 0], 0.0) ** 2
    bad = ~(rc >= RCOND_MIN)
    if bad.any():
        raise ValueError(
            f"the experiments' inputs are not independent at {_bad_freqs(freq, bad)} "
            f"(reciprocal condition number of the input matrix < {RCOND_MIN:g}; smallest "
            f"{rc.min():.3g}): the {n_exp} experiments must together excite all {n_in} input "
            "directions at every excited line (or, with inputs that differ from line to line, "
            "use method='local')"
        )
    Upinv = np.linalg.pinv(Ub)  # (n_freq, n_exp, n_in)
    H = Yb @ Upinv  # (n_freq, n_out, n_in)
    var = np.zeros(H.shape)
    for e in range(n_exp):
        Z = Ydat[e][:, excited] - np.einsum("kij,pkj->pki", H, Udat[e][:, excited])
        P = Z.shape[0]
        vz = np.sum(np.abs(Z - Z.mean(axis=0)) ** 2, axis=0) / (P - 1) / P  # (n_freq, n_out)
        var += vz[:, :, None] * (np.abs(Upinv[:, e, :]) ** 2)[:, None, :]
    logger.info("periodic FRF per line from %d experiment(s), %d lines %.4g-%.4g Hz", n_exp,
                freq.size, freq[0], freq[-1])
    _report_input_noise_lines(freq_all, excited, power, Udat, Ubar)
    return _frf_in_units(freq, H.transpose(1, 2, 0), np.sqrt(var).transpose(1, 2, 0), None,
                             unit_u, unit_y)
