"""Side-by-side comparison of decouplers on the same FRF."""

from __future__ import annotations

import inspect
import math
import os
import time
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .._errors import check_real
from .._html import block, line_figure, table
from ..data import FRF, _check_band, _coerce_frf
from ..decoupling import (
    Decoupling,
    apply,
    decouple,
    robust_decouple,
    solver_options,
    static_decouple,
    svd_decouple,
)
from ..interaction import MEASURES, InteractionSummary, criterion_values, interaction_summary
from ..io import jsonable, write_csv_rows, write_json

__all__ = ["compare", "Comparison", "ComparisonRow", "METHODS", "register_method"]

#: Signature of a method: ``fn(frf, band=, at=, options=) -> Decoupling``.
MethodFunc = Callable[..., Decoupling]


def _tensor(frf: FRF, *, band: tuple[float, float] | None, at: float,
            options: Mapping[str, Any]) -> Decoupling:
    return decouple(frf, band=band, **dict(options))


def _svd(frf: FRF, *, band: tuple[float, float] | None, at: float,
         options: Mapping[str, Any]) -> Decoupling:
    return svd_decouple(frf, at, band=band)


def _static(frf: FRF, *, band: tuple[float, float] | None, at: float,
            options: Mapping[str, Any]) -> Decoupling:
    return static_decouple(frf, at, band=band)


def _none(frf: FRF, *, band: tuple[float, float] | None, at: float,
          options: Mapping[str, Any]) -> Decoupling:
    r = min(frf.n_out, frf.n_in)
    return apply(frf, np.eye(frf.n_out, r), np.eye(r, frf.n_in), band=band, method="none")


def _robust(frf: FRF, *, band: tuple[float, float] | None, at: float,
            options: Mapping[str, Any], criterion: str = "interaction_bound") -> Decoupling:
    opts = {k: v for k, v in options.items() if k not in ("seed", "weights")}
    if band is None and frf.freq[-1] > frf.freq[0]:  # (one frequency: no band of its own;
        # the row said "band must satisfy low < high, got (5, 5) Hz" of a band nobody gave)
        band = (float(frf.freq[0]), float(frf.freq[-1]))
    # the seed as given: robust_decouple checks it (int() made 1.5 seed 1 and "3" seed 3)
    return robust_decouple(frf, band=band, criterion=criterion, seed=options.get("seed", 0),
                           decouple_options=opts).best


#: The registry of comparable methods: name -> ``fn(frf, *, band, at, options)``.
#: ``options`` is ``decouple_options`` (used by ``"tensor"``); ``at`` is in Hz.
METHODS: dict[str, MethodFunc] = {
    "tensor": _tensor,
    "svd": _svd,
    "static": _static,
    "none": _none,
    "robust": _robust,  # robust_decouple by compare's criterion: never worse than the raw plant
}


def register_method(name: str, func: MethodFunc) -> None:
    """Add (or replace) a method of :func:`compare`.

    ``func(frf, *, band, at, options)`` must return a
    :class:`~frfdecouple.Decoupling`; ``options`` is the ``decouple_options``
    passed to :func:`compare` (possibly empty; keys the built-in ``"tensor"`` and
    ``"robust"`` do not take reach a registered method unchecked).

    Raises
    ------
    TypeError
        For a name that is not a non-empty string, or ``func`` that is not callable or
        cannot be called as ``func(frf, band=..., at=..., options=...)``.
    ValueError
        For a name with leading or trailing white space, a comma, or characters that do
        not print (a line break split the table and the CSV).
    """
    if not isinstance(name, str) or not name:
        raise TypeError(f"name must be a non-empty string, got {name!r}")
    if name != name.strip() or not name.isprintable() or "," in name:
        raise ValueError(f"method name must be printable text without leading or trailing "
                         f"white space or commas (it heads a row of the table), got {name!r}")
    if not callable(func):
        raise TypeError(f"func must be callable, got {type(func).__name__}")
    try:
        sig = inspect.signature(func)
    except (TypeError, ValueError):  # some builtins have none: checked when called
        sig = None
    if sig is not None:
        try:
            sig.bind(None, band=None, at=0.0, options={})
        except TypeError:
            raise TypeError(f"func must accept (frf, *, band, at, options), as compare calls "
                            f"it; {name!r} has the signature {sig}") from None
    METHODS[name] = func


#: The statistics of a measure a row reports (:meth:`ComparisonRow.value`).
_STATS = ("median", "p90", "max")


@dataclass(frozen=True)
class ComparisonRow:
    """One method's line of a :class:`Comparison`.

    Attributes
    ----------
    method : str
    summary : InteractionSummary or None
        Interaction of the decoupled plant (``r x r``) over the band; ``None``
        when the method failed.
    cond_Ty, cond_Tu : float
        Condition numbers of the transforms (NaN when the method failed).
    rel_error : float
        Relative reconstruction error over the band (NaN when failed).
    seconds : float
        Wall-clock time the method took.
    warnings : tuple of str
        The warnings the method issued (captured, not re-issued).
    error : str or None
        Why the method could not run on this data (for example a square-only
        method on a non-square plant).
    """

    method: str
    summary: InteractionSummary | None
    cond_Ty: float
    cond_Tu: float
    rel_error: float
    seconds: float
    warnings: tuple[str, ...] = ()
    error: str | None = None

    def value(self, measure: str, stat: str = "median") -> float:
        """A statistic of one measure (NaN when the method failed).

        ``measure`` a key of :data:`~frfdecouple.interaction.MEASURES`, ``stat`` one of
        ``"median"``, ``"p90"``, ``"max"``; others raise ``ValueError`` (a KeyError or an
        AttributeError of the summary's internals before).
        """
        if not isinstance(measure, str) or measure not in MEASURES:
            raise ValueError(f"measure must be one of {list(MEASURES)}, got {measure!r}")
        if stat not in _STATS:
            raise ValueError(f"stat must be one of {list(_STATS)}, got {stat!r}")
        if self.summary is None:
            return float("nan")
        return float(getattr(self.summary.stats[measure], stat))

    def to_dict(self) -> dict[str, Any]:
        """Flat, JSON-serialisable dictionary (non-finite floats as strings)."""
        out: dict[str, Any] = {"method": self.method}
        for key in MEASURES:
            for stat in ("median", "p90", "max"):
                out[f"{key}_{stat}"] = _jf(self.value(key, stat))
        out["dominant_fraction"] = _jf(
            float("nan") if self.summary is None else self.summary.dominant_fraction)
        out.update(cond_Ty=_jf(self.cond_Ty), cond_Tu=_jf(self.cond_Tu),
                   rel_error=_jf(self.rel_error), seconds=float(self.seconds),
                   n_warnings=len(self.warnings), warnings=list(self.warnings),
                   error=self.error)
        return out


def _jf(x: float) -> float | str:
    return float(x) if math.isfinite(x) else str(float(x))


@dataclass(frozen=True)
class Comparison:
    """Decouplers compared on one FRF over one band.

    Attributes
    ----------
    rows : tuple of ComparisonRow
        One per method, in the order requested.
    best : str or None
        Method with the smallest median of ``criterion`` over the band
        (``None`` when every method failed or the median is undefined, NaN,
        for every method that ran). Ties go to the earlier method.
    criterion : str
        Key of :data:`~frfdecouple.interaction.MEASURES`.
    band : tuple of float or None
        Band in Hz (edges inclusive); ``None``: every frequency.
    at : float
        Frequency (Hz) given to the SVD and static methods.
    raw : InteractionSummary or None
        Interaction of the raw plant over the band (square plants).
    results : dict of str to Decoupling
        The decoupling of every method that ran.
    frf : FRF or None
        The compared FRF.
    decouple_options : dict
        The options given to the tensor method.
    """

    rows: tuple[ComparisonRow, ...]
    best: str | None
    criterion: str
    band: tuple[float, float] | None
    at: float
    raw: InteractionSummary | None = field(default=None, repr=False)
    results: dict[str, Decoupling] = field(default_factory=dict, repr=False)
    frf: FRF | None = field(default=None, repr=False)
    decouple_options: dict[str, Any] = field(default_factory=dict)

    def row(self, method: str) -> ComparisonRow:
        """The row of ``method``."""
        for r in self.rows:
            if r.method == method:
                return r
        raise KeyError(f"no method {method!r} in this comparison; have "
                       f"{[r.method for r in self.rows]}")

    def to_dicts(self) -> list[dict[str, Any]]:
        """Rows as flat dictionaries (the CSV columns)."""
        return [r.to_dict() for r in self.rows]

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable dictionary of the whole comparison."""
        return {
            "criterion": self.criterion,
            "best": self.best,
            "band": None if self.band is None else [float(self.band[0]), float(self.band[1])],
            "at": float(self.at),
            "decouple_options": jsonable(self.decouple_options),
            "raw": None if self.raw is None else self.raw.to_dict(),
            "rows": self.to_dicts(),
        }

    def table(self) -> str:
        """Aligned text table: medians (and the p90 of ``rho(|E|)``), conditioning, time."""
        head = ["method", "rho med", "rho p90", "gersh row", "gersh col", "RGA num",
                "offdiag", "dominant", "cond Ty", "cond Tu", "rel err", "time s"]
        lines = []
        for r in self.rows:
            if r.summary is None:
                cells = [r.method] + ["-"] * (len(head) - 2) + [f"{r.seconds:.3f}"]
            else:
                cells = [
                    r.method,
                    f"{r.value('interaction_bound'):.3g}",
                    f"{r.value('interaction_bound', 'p90'):.3g}",
                    f"{r.value('gershgorin_row'):.3g}",
                    f"{r.value('gershgorin_column'):.3g}",
                    f"{r.value('rga_number'):.3g}",
                    f"{r.value('offdiagonal_energy'):.3g}",
                    f"{100 * r.summary.dominant_fraction:.0f}%",
                    f"{r.cond_Ty:.3g}", f"{r.cond_Tu:.3g}", f"{r.rel_error:.2g}",
                    f"{r.seconds:.3f}",
                ]
            lines.append(cells)
        widths = [max(len(h), *(len(c[i]) for c in lines)) for i, h in enumerate(head)]
        fmt = [f"{h:<{widths[0]}}" if i == 0 else f"{h:>{widths[i]}}" for i, h in enumerate(head)]
        out = ["  ".join(fmt)]
        for cells in lines:
            out.append("  ".join(c.ljust(widths[0]) if i == 0 else c.rjust(widths[i])
                                 for i, c in enumerate(cells)))
        return "\n".join(out)

    def summary(self) -> str:
        """The readable report: the table of statistics, errors, the best method, warnings."""
        return str(self)

    def __str__(self) -> str:
        where = "all frequencies" if self.band is None else \
            f"band {self.band[0]:g}-{self.band[1]:g} Hz"
        # the frequency only where a method uses it (svd, static, a registered one): the line
        # said "svd/static at ..." of a comparison of tensor and none
        uses_at = any(r.method not in ("tensor", "none", "robust") for r in self.rows)
        at = f" (svd/static at {self.at:g} Hz)" if uses_at else ""
        lines = [f"Comparison over {where}{at}; criterion: median {self.criterion}",
                 self.table()]
        for r in self.rows:
            if r.error is not None:
                lines.append(f"  {r.method}: not run: {r.error}")
        if self.best is None and any(r.summary is not None for r in self.rows):
            # the methods ran, the criterion is undefined (e.g. the RGA of a singular plant)
            lines.append(f"best: no method (the median {self.criterion} is undefined for "
                         "every method that ran)")
        elif self.best is None:
            lines.append("best: no method (every method failed)")
        else:
            b = self.row(self.best)
            v = b.value(self.criterion)
            # an exact tie goes to the earlier method: say so, the table shows equal numbers
            tied = [r.method for r in self.rows
                    if r.method != self.best and r.value(self.criterion) == v]
            lines.append(f"best: {self.best} (median {self.criterion} {v:.3g})"
                         + (f", tied with {', '.join(tied)} (the earlier method wins a tie)"
                            if tied else ""))
            square = self.frf is None or self.frf.n_out == self.frf.n_in
            if self.best == "none" and square:
                lines.append("  no decoupler beats the raw plant over this band")
            elif self.best == "none":  # "none" of a non-square plant: its first r channels
                n_ch = min(self.frf.n_out, self.frf.n_in) if self.frf is not None else 0
                lines.append(f"  no decoupler beats the plant's first {n_ch} outputs and "
                             f"inputs as they are (\"none\") over this band")
        n_warn = sum(len(r.warnings) for r in self.rows)
        if n_warn:
            lines.append(f"{n_warn} warning(s): " + "; ".join(
                f"{r.method}: {len(r.warnings)}" for r in self.rows if r.warnings))
        return "\n".join(lines)

    def _repr_html_(self) -> str:
        """Notebook display: the table of medians, the best method and rho(|E|) per method."""
        where = "all frequencies" if self.band is None else \
            f"{self.band[0]:g}-{self.band[1]:g} Hz"
        head = ["", "method", "rho med", "rho p90", "gersh row", "gersh col", "RGA num",
                "offdiag", "dominant", "cond Ty", "cond Tu", "rel err"]
        rows = []
        for r in self.rows:
            mark = "*" if r.method == self.best else ""
            if r.summary is None:
                rows.append([mark, r.method, f"not run: {r.error}"] + [""] * (len(head) - 3))
                continue
            medians = [f"{r.value(m):.3g}" for m in ("gershgorin_row", "gershgorin_column",
                                                      "rga_number", "offdiagonal_energy")]
            rows.append([mark, r.method, f"{r.value('interaction_bound'):.3g}",
                         f"{r.value('interaction_bound', 'p90'):.3g}", *medians,
                         f"{100 * r.summary.dominant_fraction:.0f}%", f"{r.cond_Ty:.3g}",
                         f"{r.cond_Tu:.3g}", f"{r.rel_error:.2g}"])
        ran = any(r.summary is not None for r in self.rows)
        info = [["band", where], ["svd / static at", f"{self.at:g} Hz"],
                ["best (median " + self.criterion + ")",
                 self.best or ("no method (undefined for every method that ran)" if ran
                               else "no method (every method failed)")]]
        return block("Comparison", table(info, numeric_from=2),
                     table(rows, header=head, numeric_from=2), self._figure())

    def _figure(self) -> str:
        if self.frf is None:
            return ""
        lines = {}
        if self.frf.n_out == self.frf.n_in:
            lines["raw"] = criterion_values(self.frf, "interaction_bound")
        for name, dec in self.results.items():
            if name == "none" and "raw" in lines:
                continue  # the identity's decoupled plant is the raw plant
            lines[name] = criterion_values(dec.decoupled, "interaction_bound")
        lines = {k: v for k, v in lines.items() if np.any(np.isfinite(v) & (v > 0))}
        if not lines:
            return ""
        return line_figure(self.frf.freq, lines, ylabel="rho(|E|)", band=self.band,
                           width=5.0, height=2.6)

    def to_csv(self, path: str | os.PathLike[str], *, force: bool = True) -> None:
        """Write the rows as CSV (one line per method, every statistic), atomically."""
        rows = self.to_dicts()
        for r in rows:
            r["warnings"] = " | ".join(r["warnings"])
        write_csv_rows(rows, path, force=force)

    def to_json(self, path: str | os.PathLike[str], *, force: bool = True) -> None:
        """Write :meth:`to_dict` as JSON (strict: no NaN/Infinity literals), atomically."""
        write_json(self.to_dict(), path, force=force)


def _default_at(frf: FRF, band: tuple[float, float] | None) -> float:
    f = np.asarray(frf.freq)
    if band is not None:
        f = f[frf.band_mask(band[0], band[1])]
    pos = f[f > 0]
    if pos.size == 0:
        return float(f[0])
    centre = math.sqrt(float(pos[0]) * float(pos[-1]))
    return float(f[np.argmin(np.abs(f - centre))])


def _first_line(exc: BaseException) -> str:
    """The first non-blank line of an error's message, or its type's name (a ValueError
    without a message raised IndexError on ``str(exc).splitlines()[0]``)."""
    lines = str(exc).splitlines()
    if lines and lines[0].strip():
        return lines[0]  # as it was
    for text in lines:
        if text.strip():
            return text.strip()
    return type(exc).__name__


def _decouple_keys() -> tuple[str, ...]:
    """The keyword arguments of :func:`~frfdecouple.decouple` that ``decouple_options`` may
    hold (not ``frf``, not ``band``, not the deprecated ``method``: it is ``solver``)."""
    return tuple(p for p in inspect.signature(decouple).parameters
                 if p not in ("frf", "band", "method"))


def _check_option_keys(opts: Mapping[str, Any], methods: Sequence[str]) -> None:
    """An unknown ``decouple_options`` key, named, when a built-in fitted method would pass
    it on: ``"tensor"`` raised decouple()'s "unexpected keyword argument", which did not say
    where it came from, and ``"robust"`` failed its row. Registered methods get the options
    as they are (they may read keys of their own)."""
    fitted = [m for m in methods if METHODS[m] in (_tensor, _robust)]
    if not fitted:
        return
    allowed = _decouple_keys()
    unknown = sorted((k for k in opts if k not in allowed), key=repr)  # (keys of any type)
    if unknown:
        raise ValueError(f"unknown decouple_options {unknown} (passed to {', '.join(fitted)}); "
                         f"allowed: {list(allowed)}")


def compare(
    frf: Any,
    *,
    band: tuple[float, float] | None = None,
    at: float | None = None,
    methods: Sequence[str] = ("tensor", "svd", "static", "none"),
    criterion: str = "interaction_bound",
    decouple_options: Mapping[str, Any] | None = None,
) -> Comparison:
    """Run several decouplers on the same FRF and compare them over a band.

    Parameters
    ----------
    frf : FRF or control.FrequencyResponseData
        Plant ``H[out, in, freq]``.
    band : (float, float), optional
        Band in Hz (edges inclusive): the tensor fit band and the band of every
        interaction summary. Default every frequency.
    at : float, optional
        Frequency in Hz for the SVD and static methods, within the data (the
        nearest grid frequency is used); default the grid frequency nearest
        the band's geometric centre.
    methods : sequence of str
        Names in :data:`METHODS`: ``"tensor"`` (:func:`~frfdecouple.decouple`
        with ``decouple_options``), ``"svd"``, ``"static"``, ``"none"``
        (identity), ``"robust"`` (:func:`~frfdecouple.robust_decouple`
        choosing by ``criterion``, so never worse than ``"none"`` on a square
        plant). More can be added with :func:`register_method`.
    criterion : str
        Measure whose median over the band names the best method; one of
        ``"interaction_bound"`` (default, scaling invariant),
        ``"gershgorin_row"``, ``"gershgorin_column"``, ``"rga_number"``,
        ``"offdiagonal_energy"``.
    decouple_options : mapping, optional
        Keyword arguments for :func:`~frfdecouple.decouple` (not ``band``).

    Returns
    -------
    Comparison
        Printable; ``to_csv``, ``to_json``; ``results[name]`` is each
        method's :class:`~frfdecouple.Decoupling`.

    Raises
    ------
    ValueError
        For an unknown method or criterion, an empty or duplicated method list,
        ``band`` inside ``decouple_options``, a ``decouple_options`` key that
        :func:`~frfdecouple.decouple` does not take when ``"tensor"`` or ``"robust"``
        is compared (the message names it and lists the allowed keys), a band outside
        the data, or ``at`` outside the data.
    TypeError
        For ``frf`` that is not an FRF (or python-control FRD), ``methods`` that is
        not a sequence of names, a criterion that is not a string,
        ``decouple_options`` that is not a mapping, or a registered method that
        returns no :class:`~frfdecouple.Decoupling`.

    Notes
    -----
    Every method's interaction summary is computed on its decoupled plant
    ``pinv(Ty) H pinv(Tu)`` (always ``r x r``), so the row is defined for
    non-square plants too. The warnings a method issues (for example the
    SVD result being less dominant than the raw plant) are captured into its
    row and the result's diagnostics instead of being issued again. A method
    that cannot run on the data (``ValueError``, e.g. ``static`` on a
    non-square plant) gives a row with ``error`` set and is never ``best``.
    The timing is wall-clock and informative only.

    Examples
    --------
    >>> import numpy as np
    >>> from frfdecouple import FRF, compare
    >>> f = np.geomspace(1.0, 100.0, 60)
    >>> g = 1 / (1 + 1j * f / 10)  # one gain shape: the static inverse is exact
    >>> H = np.array([[1.0, 0.4], [0.3, 2.0]])[:, :, None] * g
    >>> c = compare(FRF(f, H), methods=("static", "none"))
    >>> c.best
    'static'
    >>> c.row("static").value("interaction_bound") < 1e-12
    True
    """
    frf = _coerce_frf(frf)
    if isinstance(methods, str):
        methods = (methods,)
    try:
        methods = tuple(methods)
    except TypeError:  # ("'int' object is not iterable")
        raise TypeError(f"methods must be a sequence of method names, got {methods!r}"
                        ) from None
    if not methods:
        raise ValueError("methods must name at least one method, got an empty sequence")
    if not all(isinstance(m, str) for m in methods):  # (a list of lists: "unhashable type")
        raise TypeError(f"methods must be a sequence of method names (strings), got "
                        f"{list(methods)!r}")
    unknown = [m for m in methods if m not in METHODS]
    if unknown:
        raise ValueError(f"unknown method(s) {unknown}; allowed: {sorted(METHODS)}")
    if len(set(methods)) != len(methods):
        raise ValueError(f"methods must not repeat a name, got {list(methods)}")
    if not isinstance(criterion, str):  # (a list raised "unhashable type: 'list'")
        raise TypeError(f"criterion must be a string, one of {list(MEASURES)}, got "
                        f"{type(criterion).__name__}")
    if criterion not in MEASURES:
        raise ValueError(f"criterion must be one of {list(MEASURES)}, got {criterion!r}")
    if decouple_options is not None and not isinstance(decouple_options, Mapping):
        # (a list failed in dict(): "cannot convert dictionary update sequence element #0")
        raise TypeError(f"decouple_options must be a mapping (dict), got "
                        f"{type(decouple_options).__name__}")
    opts = solver_options(decouple_options or {}, "decouple_options")
    if "band" in opts:
        raise ValueError("pass band to compare(band=...), not inside decouple_options")
    _check_option_keys(opts, methods)
    if band is not None:
        band = _check_band(frf, band)
    if at is None:
        at = _default_at(frf, band)
    else:
        at = check_real(at, "at", nonnegative=True)
        lo, hi = float(frf.freq[0]), float(frf.freq[-1])
        tol = 1e-9 * max(hi, 1.0)  # as svd_decouple and static_decouple check it
        if at < lo - tol or at > hi + tol:  # (it failed every method that uses it, as a row)
            raise ValueError(f"at = {at:g} Hz lies outside the data, which spans "
                             f"{lo:g}-{hi:g} Hz")
    raw = None
    if frf.n_out == frf.n_in:
        raw = interaction_summary(frf, band, _quiet=True)
    rows: list[ComparisonRow] = []
    results: dict[str, Decoupling] = {}
    for name in methods:
        t0 = time.perf_counter()
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            try:
                # each method its own copy of the options: one that changed them changed
                # them for the methods after it and for the Comparison's record
                if METHODS[name] is _robust:  # the search chooses by compare's criterion (by
                    # rho(|E|) it was worse than "none" on the other criteria, 24 of 75 plants)
                    dec = _robust(frf, band=band, at=at, options=dict(opts),
                                  criterion=criterion)
                else:
                    dec = METHODS[name](frf, band=band, at=at, options=dict(opts))
            except ValueError as exc:
                seconds = time.perf_counter() - t0
                rows.append(ComparisonRow(name, None, float("nan"), float("nan"), float("nan"),
                                          seconds, error=_first_line(exc)))
                continue
            seconds = time.perf_counter() - t0
            if not isinstance(dec, Decoupling):  # (an AttributeError on .decoupled)
                raise TypeError(f"method {name!r} returned {type(dec).__name__}, not a "
                                "Decoupling (see register_method)")
            summary = interaction_summary(dec.decoupled, band, _quiet=True)
        texts = list(dec.diagnostics.warnings)
        for w in caught:
            text = str(w.message)
            if text not in texts:
                texts.append(text)
        results[name] = dec
        d = dec.diagnostics
        rows.append(ComparisonRow(name, summary, d.cond_Ty, d.cond_Tu, dec.rel_error, seconds,
                                  warnings=tuple(texts)))
    best: str | None = None
    best_val = math.inf
    for r in rows:
        v = r.value(criterion)
        if not math.isnan(v) and (best is None or v < best_val):
            best, best_val = r.method, v
    return Comparison(rows=tuple(rows), best=best, criterion=criterion, band=band, at=float(at),
                      raw=raw, results=results, frf=frf, decouple_options=opts)
