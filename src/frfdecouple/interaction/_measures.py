"""Interaction measures of a MIMO FRF, per frequency, and their summary over a band.

Every measure takes an :class:`~frfdecouple.FRF` ``H[out, in, freq]`` (or a
python-control ``FrequencyResponseData``) and returns one value (or vector)
per frequency, frequency last. See
[method, section 6](../../../docs/method.md#6-interaction-measures).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from .._errors import warn
from .._linalg import perron_root, relative_gain_stack
from .._scaling import pow2_unit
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
        every row and column sums to 1. For a non-square plant only the sums
        along the smaller dimension are 1 (and only when ``G`` has full rank).
        At a frequency where a square ``G`` is singular (smallest singular
        value below ``n * eps`` times the largest) the RGA is undefined: that
        slice is NaN and a ``DecouplingWarning`` is issued.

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
        if not ok.all():
            k = int(np.argmin(ok))
            warn(
                f"rga: the plant is singular at {int((~ok).sum())} frequency/ies (first "
                f"{frf.freq[k]:g} Hz); the RGA is undefined (NaN) there",
                stacklevel=3,
            )
    else:
        pinv = np.linalg.pinv(G)
        out = G * np.swapaxes(pinv, 1, 2)
    return np.moveaxis(out, 0, 2)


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
    off = mag.sum(axis=1 if axis == "row" else 0)  # (n, n_freq)
    _warn_zero(frf, diag, f"gershgorin_ratio(axis={axis!r})", quiet)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(diag > 0, off / np.where(diag > 0, diag, 1.0), np.inf)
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
        ``inf`` (with a ``DecouplingWarning``) where the diagonal element is 0.

    Raises
    ------
    ValueError
        For a non-square plant or an unknown ``axis``.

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


def _interaction_bound(frf: FRF, quiet: bool) -> np.ndarray:
    _require_square(frf, "interaction_bound")
    mag = np.abs(_stack(frf))  # (n_freq, n, n)
    diag = _diag(frf)  # (n, n_freq)
    _warn_zero(frf, diag, "interaction_bound", quiet)
    ok = np.all(diag > 0, axis=0)
    out = np.full(frf.n_freq, np.inf)
    if ok.any():
        E = mag[ok] / diag.T[ok][:, None, :]  # |E_ij| = |G_ij| / |G_jj|
        idx = np.arange(frf.n_out)
        E[:, idx, idx] = 0.0
        if frf.n_out == 1:
            out[ok] = 0.0
        elif frf.n_out == 2:
            out[ok] = np.sqrt(E[:, 0, 1] * E[:, 1, 0])
        else:
            out[ok] = perron_root(E)  # batched, Collatz-Wielandt bounds to PERRON_RTOL
    return out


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
        ``inf`` (with a ``DecouplingWarning``) where a diagonal element is 0.

    Raises
    ------
    ValueError
        For a non-square plant.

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
    mag = np.abs(np.asarray(frf.H))
    mag = mag / pow2_unit(mag)  # exact: the squares neither overflow nor underflow
    mag2 = mag**2
    diag = mag[np.arange(min(frf.n_out, frf.n_in)), np.arange(min(frf.n_out, frf.n_in))]
    r = diag.shape[0]
    mag2[np.arange(r), np.arange(r)] = 0.0  # off-diagonal part only
    off = np.sqrt(mag2.sum(axis=(0, 1)))
    dn = np.sqrt(np.sum(diag**2, axis=0))
    if not quiet and np.any(dn == 0):
        k = int(np.argmax(dn == 0))
        warn(
            f"offdiagonal_energy: every diagonal element is zero at {frf.freq[k]:g} Hz "
            f"({int((dn == 0).sum())} frequency/ies); the measure is inf there",
            stacklevel=3,
        )
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(dn > 0, off / np.where(dn > 0, dn, 1.0), np.inf)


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
        ``inf`` (with a ``DecouplingWarning``) where the whole diagonal is 0.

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
    pos = q * (v.size - 1)
    lo = int(math.floor(pos))
    hi = min(lo + 1, v.size - 1)
    t = pos - lo
    a, b = float(v[lo]), float(v[hi])
    if t == 0 or a == b:
        return a
    if not np.isfinite(b):
        return b
    return a + (b - a) * t


@dataclass(frozen=True)
class MeasureStats:
    """Median, 90th percentile and maximum of one measure over a band.

    NaN values (frequencies where the measure is undefined) are ignored; an
    ``inf`` (zero diagonal element) is kept, so a ``max`` of ``inf`` says the
    band contains such a frequency.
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
    stats : dict of str to MeasureStats
        Keyed by ``"interaction_bound"`` (``rho(|E|)``), ``"gershgorin_row"``
        and ``"gershgorin_column"`` (per frequency, the worst row / column
        ratio), ``"rga_number"`` and ``"offdiagonal_energy"``; see
        :data:`MEASURES`.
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

    stats: dict[str, MeasureStats]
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

    Notes
    -----
    A zero diagonal element makes the diagonal-based measures ``inf`` at that
    frequency: one ``DecouplingWarning`` names the first such frequency.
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
        sub = frf.select(frf.band_mask(band[0], band[1]))
    else:
        sub = frf
    rho = _interaction_bound(sub, quiet=True)
    g_row = _gershgorin(sub, "row", quiet=True)
    g_col = _gershgorin(sub, "column", quiet=True)
    energy = _offdiagonal_energy(sub, quiet=True)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rnum = rga_number(sub)
    msg = _zero_diag_message(sub, _diag(sub), "interaction_summary")
    if msg is not None and not _quiet:
        warn(msg, stacklevel=3)
    stats = {
        "interaction_bound": MeasureStats.of(rho),
        "gershgorin_row": MeasureStats.of(np.max(g_row, axis=0)),
        "gershgorin_column": MeasureStats.of(np.max(g_col, axis=0)),
        "rga_number": MeasureStats.of(rnum),
        "offdiagonal_energy": MeasureStats.of(energy),
    }
    return InteractionSummary(
        stats=stats,
        dominant_fraction=float(np.mean(rho < 1.0)),
        band=band,
        n_freq=int(sub.n_freq),
        freq_range=(float(sub.freq[0]), float(sub.freq[-1])),
    )
