"""Search and comparison over many FRF sets: ``robust_decouple_sets``, ``compare_sets``.

Every candidate's transforms are applied to every set and scored by the worst
set (or the median over sets): see
[method, section 10](../../../docs/method.md#10-many-sets).
"""

from __future__ import annotations

import math
import os
import time
import warnings
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .._errors import (
    DecouplingWarning,
    as_float_array,
    check_bool,
    check_finite,
    check_int,
    check_real,
)

# -- names of other layers, in one place (issue 11 moves some of them) ---------------------
from ..data import FRF
from ..decoupling._candidates import _lowers, cond_above
from ..decoupling._classical import static_decouple, svd_decouple
from ..decoupling._refine import _in_safe_range, refine_transforms
from ..decoupling._result import Decoupling, _norm, normalise, transform_inverse
from ..decoupling._robust import robust_decouple
from ..decoupling._tensor import decouple
from ..interaction import MEASURES, interaction_summary
from ..preprocessing import integrator_factor
from ..preprocessing._strategies import STRATEGIES, applicable_strategies
from ._sets import (
    SetDecoupling,
    _assemble,
    _check_rank,
    _coerce_sets,
    _jf,
    _set_bands,
    decouple_sets,
    sets_unit_scalings,
)

__all__ = ["compare_sets", "SetComparison", "SetComparisonRow", "robust_decouple_sets",
           "RobustSetsResult", "SetCandidate", "SET_METHODS"]


# -- scoring transforms on every set ------------------------------------------------------------
def _set_scores(frfs: Sequence[FRF], Ty: np.ndarray, Tu: np.ndarray,
                band: tuple[float, float] | None, criterion: str) -> tuple[np.ndarray, np.ndarray]:
    """Per set, median and p90 of ``criterion`` on ``pinv(Ty) H_s pinv(Tu)`` over the band."""
    # pinv, or for square transforms in units far apart their exact inverse (as build() forms
    # the decoupled plant the sets' decouplers report)
    Py, Pu = transform_inverse(Ty), transform_inverse(Tu)
    med, p90 = [], []
    names = tuple(f"c{m + 1}" for m in range(Ty.shape[1]))
    for frf in frfs:
        G = np.einsum("mi,ijf,jn->mnf", Py, frf.H, Pu, optimize=True)
        s = interaction_summary(FRF(frf.freq, G, inputs=names, outputs=names), band=band,
                                _quiet=True).stats[criterion]
        med.append(s.median)
        p90.append(s.p90)
    return np.array(med), np.array(p90)


def _unit_cond(M: np.ndarray, axis: int) -> float:
    n = np.linalg.norm(M, axis=axis, keepdims=True)
    n[n == 0] = 1.0
    s = np.linalg.svd(M / n, compute_uv=False)
    return float(s[0] / s[-1]) if s[-1] > 0 else float("inf")


#: The keys of ``decouple_options`` every tensor fit of the set searches takes.
_FIT_OPTIONS = ("rank", "integrator", "weighting", "method", "max_iter", "tol")


def _check_options(options: Any) -> dict[str, Any]:
    if options is None:
        return {}
    if not isinstance(options, Mapping):
        raise TypeError(f"decouple_options must be a mapping (a dict of options), got "
                        f"{type(options).__name__}")
    return dict(options)


def _check_solver(opts: Mapping[str, Any]) -> None:
    """``decouple_options['method']`` by its own name (passed on as ``solver``, whose
    message named an option the caller never gave)."""
    if "method" in opts and opts["method"] not in ("gn", "als"):
        raise ValueError(f"decouple_options['method'] must be 'gn' or 'als', got "
                         f"{opts['method']!r}")


def _single_options(opts: Mapping[str, Any]) -> dict[str, Any]:
    """``decouple_options`` for :func:`decouple` and :func:`robust_decouple`, whose CPD solver
    is ``solver`` (``method`` there is deprecated and warned about): the same fit."""
    out = dict(opts)
    if "method" in out:
        out["solver"] = out.pop("method")
    return out


def _check_names(names: Any, what: str) -> tuple[str, ...]:
    """A tuple of the names (a str was iterated letter by letter: "unknown method 's'")."""
    if isinstance(names, (str, bytes)) or not isinstance(names, Iterable):
        raise TypeError(f"{what} must be a sequence of names such as ('sets', 'none'), got "
                        f"{names!r}")
    return tuple(names)



def _check_criterion(criterion: Any) -> str:
    if criterion not in MEASURES:
        raise ValueError(f"criterion must be one of {list(MEASURES)}, got {criterion!r}")
    return str(criterion)


def _band_centre(frf: FRF, band: tuple[float, float] | None) -> float:
    """Grid frequency of ``frf`` nearest the band's geometric centre (the classical ``at``)."""
    f = frf.freq if band is None else frf.freq[frf.band_mask(*band)]
    pos = f[f > 0]
    if pos.size == 0:
        return float(f[len(f) // 2])
    centre = math.sqrt(float(pos[0]) * float(pos[-1]))
    return float(pos[int(np.argmin(np.abs(pos - centre)))])


# -- compare_sets ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class SetComparisonRow:
    """One decoupler's line of a :class:`SetComparison`: a column per set.

    Attributes
    ----------
    method : str
    median, p90 : ndarray, shape (n_sets,)
        Per set, median and 90th percentile of the criterion over the band
        (NaN when the method failed).
    cond_Ty, cond_Tu : float
        Condition numbers of the unit-norm transforms (the largest over the
        sets for ``"per_set"`` methods).
    seconds : float
        Wall-clock time (informative only).
    error : str or None
        Why the method could not run.
    """

    method: str
    median: np.ndarray
    p90: np.ndarray
    cond_Ty: float
    cond_Tu: float
    seconds: float
    error: str | None = None

    @property
    def worst(self) -> float:
        """The worst set's median (``inf`` when a set's is; NaN when the method failed)."""
        return float("nan") if np.any(np.isnan(self.median)) else float(np.max(self.median))

    @property
    def median_of_sets(self) -> float:
        """The median over the sets of their medians."""
        return float(np.median(self.median))


#: Methods of :func:`compare_sets`: name -> description.
SET_METHODS: dict[str, str] = {
    "sets": "decouple_sets: one CPD of all sets' stacked frequency rows",
    "robust_sets": "robust_decouple_sets: candidate search scored by the worst set",
    "nominal": "decouple on the nominal set, applied to every set",
    "nominal_robust": "robust_decouple on the nominal set, applied to every set",
    "svd": "svd_decouple of the nominal set at `at`, applied to every set",
    "static": "static_decouple of the nominal set at `at`, applied to every set",
    "none": "the identity (square plants)",
    "per_set": "each set's own decouple (a lower bound: one decoupler per set)",
    "per_set_robust": "each set's own robust_decouple (a lower bound)",
}


@dataclass(frozen=True)
class SetComparison:
    """Decouplers compared on several sets (see :func:`compare_sets`).

    Attributes
    ----------
    rows : tuple of SetComparisonRow
    labels : tuple of str
        A name per set (the columns).
    criterion : str
    band : tuple of float or None
    nominal : int
        Index of the nominal set.
    """

    rows: tuple[SetComparisonRow, ...]
    labels: tuple[str, ...]
    criterion: str
    band: tuple[float, float] | None
    nominal: int

    def row(self, method: str) -> SetComparisonRow:
        """The row of ``method``."""
        for r in self.rows:
            if r.method == method:
                return r
        raise KeyError(f"no method {method!r}; have {[r.method for r in self.rows]}")

    def to_dicts(self) -> list[dict[str, Any]]:
        """Flat dictionaries (the CSV columns): per-set medians, worst, median over sets."""
        out = []
        for r in self.rows:
            d: dict[str, Any] = {"method": r.method}
            for lab, v in zip(self.labels, r.median, strict=True):
                d[f"median[{lab}]"] = _jf(float(v))
            d.update({"worst": _jf(r.worst), "median_of_sets": _jf(r.median_of_sets),
                      "cond_Ty": _jf(r.cond_Ty), "cond_Tu": _jf(r.cond_Tu),
                      "seconds": float(r.seconds), "error": r.error})
            out.append(d)
        return out

    def table(self) -> str:
        """Aligned text table: a row per method, a column per set (medians), worst, median."""
        head = ["method", *self.labels, "worst", "median", "cond Ty", "cond Tu"]
        rows = []
        for r in self.rows:
            if r.error is not None:
                rows.append([r.method, *(["-"] * (len(head) - 2)), f"error: {r.error}"])
                continue
            rows.append([r.method, *(f"{v:.4g}" for v in r.median), f"{r.worst:.4g}",
                         f"{r.median_of_sets:.4g}", f"{r.cond_Ty:.3g}", f"{r.cond_Tu:.3g}"])
        widths = [max([len(h), *(len(x[i]) for x in rows if i < len(x))])
                  for i, h in enumerate(head)]
        band = ("all frequencies" if self.band is None
                else f"{self.band[0]:g}-{self.band[1]:g} Hz")

        def line(cells: Sequence[str]) -> str:
            return "  ".join(c.ljust(widths[i]) if i == 0 else c.rjust(widths[i])
                             for i, c in enumerate(cells[:len(head)])).rstrip() + (
                "  " + cells[-1] if len(cells) > len(head) - 1 and cells[-1].startswith("error")
                else "")

        return "\n".join([f"median {self.criterion} per set over {band} (nominal set: "
                          f"{self.labels[self.nominal]}):", line(head), *(line(r) for r in rows)])

    def summary(self) -> str:
        """The readable report: the per-method table over the sets (the text of ``str(result)``)."""
        return str(self)

    def __str__(self) -> str:
        return self.table()

    def to_csv(self, path: str | os.PathLike[str], *, force: bool = True) -> None:
        """Write :meth:`to_dicts` as CSV, atomically."""
        from ..io._tables import write_csv_rows

        write_csv_rows(self.to_dicts(), path, force=force)


def _quiet_call(fn: Callable[[], Any]) -> Any:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DecouplingWarning)
        return fn()


def compare_sets(
    frfs: Sequence[Any],
    *,
    band: tuple[float, float] | None = None,
    at: float | None = None,
    methods: Sequence[str] = ("sets", "nominal", "svd", "static", "none", "per_set"),
    criterion: str = "interaction_bound",
    decouple_options: Mapping[str, Any] | None = None,
    nominal: int = 0,
    transforms: Mapping[str, tuple[Any, Any]] | None = None,
    labels: Sequence[str] | None = None,
) -> SetComparison:
    """Compare decouplers on several FRF sets, with a column per set.

    Every method's transforms are applied to every set and scored by the
    median of ``criterion`` over ``band`` on each set's decoupled plant; the
    table shows them per set, the worst set and the median over sets.

    Parameters
    ----------
    frfs : sequence of FRF
        The sets (same channels).
    band : (float, float), optional
        Fit and evaluation band in Hz; default every frequency. The robust
        methods need a band and use the span of the nominal set by default.
    at : float, optional
        Frequency (Hz) of the SVD and static decouplers of the nominal set;
        default the grid frequency nearest the band's geometric centre.
    methods : sequence of str
        Keys of :data:`SET_METHODS`: ``"sets"``, ``"robust_sets"``,
        ``"nominal"``, ``"nominal_robust"``, ``"svd"``, ``"static"``,
        ``"none"``, ``"per_set"``, ``"per_set_robust"``.
    criterion : str
        A key of ``MEASURES`` (default ``"interaction_bound"``, ``rho(|E|)``).
    decouple_options : mapping, optional
        Passed to every tensor fit: ``rank``, ``integrator``, ``weighting``,
        ``method``, ``max_iter``, ``tol``, ``seed``.
    nominal : int
        Index of the nominal set.
    transforms : mapping of str to (Ty, Tu), optional
        Further rows from given transforms, e.g. a kinematic decoupling.
    labels : sequence of str, optional
        A name per set.

    Returns
    -------
    SetComparison
        ``table()``, ``to_csv``, ``row(name)``.

    Raises
    ------
    ValueError
        For an unknown method or criterion, mismatched sets, a bad nominal
        index, a band outside a set, or ``decouple_options`` other than those
        listed (or a ``method`` other than ``"gn"``, ``"als"``). A method that
        fails on these data gives a row with its error instead.
    TypeError
        For arguments of the wrong type (``methods`` a str,
        ``decouple_options`` or ``transforms`` not a mapping).

    Examples
    --------
    >>> import numpy as np
    >>> from frfdecouple import FRF, compare_sets
    >>> f = np.linspace(1, 50, 100); s = 2j * np.pi * f
    >>> S = np.stack([1 / (s + 10), 1 / (s + 100)])
    >>> Ty, Tu = [[1, 0.3], [0.2, 1]], [[1, -0.4], [0.1, 1]]
    >>> H = np.einsum("im,mf,mj->ijf", Ty, S, Tu, optimize=True)
    >>> c = compare_sets([FRF(f, H), FRF(f, 2 * H)], methods=("sets", "none"))
    >>> bool(c.row("sets").worst < 1e-8 < c.row("none").worst)
    True
    """
    sets, names = _coerce_sets(frfs, labels)
    criterion = _check_criterion(criterion)
    nominal = check_int(nominal, "nominal", minimum=0, maximum=len(sets) - 1)
    band = _set_bands(sets, band)
    methods = _check_names(methods, "methods")
    for m in methods:
        if m not in SET_METHODS:
            raise ValueError(f"unknown method {m!r}; choose from {list(SET_METHODS)}")
    opts = _check_options(decouple_options)
    if "band" in opts or "weights" in opts:
        raise ValueError("decouple_options must not hold band or weights (pass band= itself)")
    bad = sorted(set(opts) - {*_FIT_OPTIONS, "seed"})
    if bad:
        raise ValueError(
            f"decouple_options may hold {', '.join(_FIT_OPTIONS)}, seed; got {bad}")
    _check_solver(opts)
    if transforms is not None and not isinstance(transforms, Mapping):
        raise TypeError(f"transforms must be a mapping of names to (Ty, Tu) pairs, got "
                        f"{type(transforms).__name__}")
    nom = sets[nominal]
    if at is None:
        at = _band_centre(nom, band)
    at = check_real(at, "at", nonnegative=True)
    rband = band if band is not None else (float(nom.freq[0]), float(nom.freq[-1]))
    seed = check_int(opts.get("seed", 0), "decouple_options['seed']", minimum=0)
    sets_opts = {k: v for k, v in opts.items() if k != "seed"}  # robust_decouple_sets's
    robust_opts = _single_options(sets_opts)  # robust_decouple's (the solver is "solver")
    single_opts = _single_options(opts)

    def single(fn: Callable[[FRF], Decoupling]) -> Callable[[], list[tuple[Any, Any]]]:
        return lambda: [(d.Ty, d.Tu) for d in [fn(nom)]]

    runners: dict[str, Callable[[], list[tuple[Any, Any]]]] = {
        "sets": lambda: [(r.Ty, r.Tu) for r in [decouple_sets(sets, band=band, **opts)]],
        "robust_sets": lambda: [(r.best.Ty, r.best.Tu) for r in [robust_decouple_sets(
            sets, band=rband, nominal=nominal, criterion=criterion, seed=seed,
            decouple_options=sets_opts)]],
        "nominal": single(lambda h: decouple(h, band=band, **single_opts)),
        "nominal_robust": single(lambda h: robust_decouple(
            h, band=rband, criterion=criterion, seed=seed, decouple_options=robust_opts).best),
        "svd": single(lambda h: svd_decouple(h, at, band=band)),
        "static": single(lambda h: static_decouple(h, at, band=band)),
        "none": lambda: [_identity(nom)],
        "per_set": lambda: [(d.Ty, d.Tu) for d in (decouple(h, band=band, **single_opts)
                                                    for h in sets)],
        "per_set_robust": lambda: [(d.Ty, d.Tu) for d in (robust_decouple(
            h, band=rband, criterion=criterion, seed=seed, decouple_options=robust_opts).best
            for h in sets)],
    }
    todo: list[tuple[str, Callable[[], list[tuple[Any, Any]]]]] = [(m, runners[m])
                                                                   for m in methods]
    def given(name: str, Ty: Any, Tu: Any) -> Callable[[], list[tuple[Any, Any]]]:
        def run() -> list[tuple[Any, Any]]:
            pair = (as_float_array(Ty, f"transforms[{name!r}] Ty"),
                    as_float_array(Tu, f"transforms[{name!r}] Tu"))
            for M, side in zip(pair, ("Ty", "Tu"), strict=True):
                check_finite(M, f"transforms[{name!r}] {side}")
            return [pair]
        return run

    for name, pair in (transforms or {}).items():
        try:
            Ty, Tu = pair
        except (TypeError, ValueError):
            raise TypeError(f"transforms[{name!r}] must be a pair (Ty, Tu), got "
                            f"{type(pair).__name__}") from None
        todo.append((str(name), given(str(name), Ty, Tu)))
    rows = []
    nan = np.full(len(sets), np.nan)
    for name, run in todo:
        t0 = time.perf_counter()
        try:
            pairs = _quiet_call(run)
            if len(pairs) == 1:
                Ty, Tu = pairs[0]
                _check_transforms(nom, Ty, Tu, name)
                med, p90 = _set_scores(sets, Ty, Tu, band, criterion)
            else:
                scores = [_set_scores([h], Ty, Tu, band, criterion)
                          for h, (Ty, Tu) in zip(sets, pairs, strict=True)]
                med = np.array([s[0][0] for s in scores])
                p90 = np.array([s[1][0] for s in scores])
            cy = max(_unit_cond(np.asarray(Ty), 0) for Ty, _ in pairs)
            cu = max(_unit_cond(np.asarray(Tu), 1) for _, Tu in pairs)
            rows.append(SetComparisonRow(name, med, p90, cy, cu, time.perf_counter() - t0))
        except (ValueError, np.linalg.LinAlgError) as exc:
            rows.append(SetComparisonRow(name, nan, nan, math.nan, math.nan,
                                         time.perf_counter() - t0, error=str(exc)))
    return SetComparison(rows=tuple(rows), labels=names, criterion=criterion, band=band,
                         nominal=nominal)


def _identity(frf: FRF) -> tuple[np.ndarray, np.ndarray]:
    if frf.n_out != frf.n_in:
        raise ValueError(
            f"the identity is defined for square plants only; these are {frf.n_out} x "
            f"{frf.n_in}")
    return np.eye(frf.n_out), np.eye(frf.n_in)


def _check_transforms(frf: FRF, Ty: Any, Tu: Any, name: str) -> None:
    Ty, Tu = np.asarray(Ty), np.asarray(Tu)
    if Ty.ndim != 2 or Tu.ndim != 2 or Ty.shape[0] != frf.n_out or Tu.shape[1] != frf.n_in \
            or Ty.shape[1] != Tu.shape[0]:
        raise ValueError(
            f"{name}: Ty {Ty.shape} and Tu {Tu.shape} do not fit {frf.n_out} x {frf.n_in} sets "
            "(need Ty (n_out, r) and Tu (r, n_in))")


# -- robust_decouple_sets -------------------------------------------------------------------------
@dataclass(frozen=True)
class SetCandidate:
    """One candidate of :func:`robust_decouple_sets`.

    Attributes
    ----------
    name : str
        ``"identity"``, ``"nominal/robust"``, ``"nominal/cpd"``,
        ``"sets/<strategy>"``, ``"svd@<f> Hz"``, ``"static@<f> Hz"``.
    median, p90 : ndarray, shape (n_sets,)
        Per set, median and p90 of the criterion over the band.
    worst : float
        The worst set's median.
    median_of_sets : float
        The median over the sets of their medians.
    cond_Ty, cond_Tu : float
        Condition numbers of the unit-norm transforms.
    rejected : str or None
        Why it cannot be chosen (``None``: admissible).
    seconds : float
        Wall-clock time (informative only).
    Ty, Tu : ndarray or None
        Its transforms (``None`` when it failed).
    """

    name: str
    median: np.ndarray = field(repr=False)
    p90: np.ndarray = field(repr=False)
    worst: float
    median_of_sets: float
    cond_Ty: float
    cond_Tu: float
    rejected: str | None
    seconds: float
    Ty: np.ndarray | None = field(default=None, repr=False, compare=False)
    Tu: np.ndarray | None = field(default=None, repr=False, compare=False)

    def to_dict(self) -> dict[str, Any]:
        """Flat JSON-serialisable dictionary."""
        return {"name": self.name, "worst": _jf(self.worst),
                "median_of_sets": _jf(self.median_of_sets),
                "median": [_jf(float(v)) for v in self.median],
                "cond_Ty": _jf(self.cond_Ty), "cond_Tu": _jf(self.cond_Tu),
                "rejected": self.rejected, "seconds": float(self.seconds)}


@dataclass(frozen=True)
class RobustSetsResult:
    """The outcome of :func:`robust_decouple_sets`.

    Attributes
    ----------
    best : SetDecoupling
        The chosen transforms evaluated on every set (``method =
        "robust_sets"``; its notes name the winner).
    candidates : tuple of SetCandidate
        Every candidate in the order tried.
    chosen : str
        Name of the chosen candidate.
    reference : str
        Name of the nominal set's own decoupler, always admissible: the
        choice is never worse than it on the score.
    criterion : str
    score : {"worst", "median"}
        The worst set's median, or the median over sets.
    band : tuple of float
    seconds : float
    """

    best: SetDecoupling
    candidates: tuple[SetCandidate, ...]
    chosen: str
    reference: str
    criterion: str
    score: str
    band: tuple[float, float]
    seconds: float

    def candidate(self, name: str) -> SetCandidate:
        """The candidate called ``name``."""
        for c in self.candidates:
            if c.name == name:
                return c
        raise KeyError(f"no candidate {name!r}; have {[c.name for c in self.candidates]}")

    def table(self) -> str:
        """Aligned text table of the candidates (``*`` the chosen one, ``r`` the reference)."""
        labels = self.best.labels
        head = ["", "candidate", *labels, "worst", "median", "cond Ty", "cond Tu", "status"]
        rows = []
        for c in self.candidates:
            mark = ("*" if c.name == self.chosen else "") + ("r" if c.name == self.reference
                                                             else "")
            vals = ["-" if not math.isfinite(v) else f"{v:.4g}" for v in c.median]
            rows.append([mark, c.name, *vals,
                         "-" if not math.isfinite(c.worst) else f"{c.worst:.4g}",
                         "-" if not math.isfinite(c.median_of_sets) else f"{c.median_of_sets:.4g}",
                         "-" if not math.isfinite(c.cond_Ty) else f"{c.cond_Ty:.3g}",
                         "-" if not math.isfinite(c.cond_Tu) else f"{c.cond_Tu:.3g}",
                         "ok" if c.rejected is None else f"rejected: {c.rejected}"])
        widths = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(head)]
        left = {0, 1, len(head) - 1}

        def line(cells: Sequence[str]) -> str:
            return "  ".join(x.ljust(widths[i]) if i in left else x.rjust(widths[i])
                             for i, x in enumerate(cells)).rstrip()

        return "\n".join([f"candidates (median {self.criterion} per set over "
                          f"{self.band[0]:g}-{self.band[1]:g} Hz; score: {self.score}; "
                          "* chosen, r reference):", line(head), *(line(r) for r in rows)])

    def summary(self) -> str:
        """The readable report: the candidate table and the choice (the text of ``str(result)``)."""
        return str(self)

    def __str__(self) -> str:
        return self.table() + "\n" + "\n".join(f"note: {n}" for n in self.best.notes)

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable dictionary of the search."""
        return {"criterion": self.criterion, "score": self.score, "chosen": self.chosen,
                "reference": self.reference, "band": [float(b) for b in self.band],
                "seconds": float(self.seconds), "best": self.best.to_dict(),
                "candidates": [c.to_dict() for c in self.candidates]}


def _common_span(sets: Sequence[FRF]) -> tuple[float, float]:
    """The frequencies (Hz) every set covers: the largest first one to the smallest last one."""
    lo = max(float(h.freq[0]) for h in sets)
    hi = min(float(h.freq[-1]) for h in sets)
    if not hi > lo:
        spans = ", ".join(f"{float(h.freq[0]):g}-{float(h.freq[-1]):g} Hz" for h in sets)
        raise ValueError(f"the sets' frequency ranges do not overlap ({spans}): no band lies "
                         "inside every set, so one decoupler cannot be scored on all of them")
    return lo, hi


def robust_decouple_sets(
    frfs: Sequence[Any],
    *,
    band: tuple[float, float] | None = None,
    criterion: str = "interaction_bound",
    score: str = "worst",
    nominal: int = 0,
    strategies: Sequence[str] | None = None,
    max_cond: float = 100.0,
    seed: int = 0,
    decouple_options: Mapping[str, Any] | None = None,
    classical: bool = True,
    nominal_search: bool = True,
    normalise_sets: bool = True,
    labels: Sequence[str] | None = None,
    refine: bool = True,
) -> RobustSetsResult:
    """One decoupler for several sets, never worse than the nominal set's own on the worst set.

    A candidate search over the public decouplers, each candidate's
    transforms applied to every set and scored by the worst set's median of
    ``criterion`` over ``band`` (``score="median"``: the median over sets).
    The candidates, in this order:

    1. the identity (square plants with ``rank = n``);
    2. the nominal set's own decoupler, the *reference*:
       :func:`frfdecouple.robust_decouple` on the nominal set
       (``nominal_search=True``, default) or :func:`frfdecouple.decouple`;
       with ``nominal_search=True`` the plain ``decouple`` of the nominal set
       is a further candidate;
    3. :func:`decouple_sets` with each weighting strategy every set
       supports (``"none"``, ``"slice"``, ``"relative"``, ``"std"``,
       ``"coherence"``; the per-entry weighted ones started from the
       unweighted fit when it ran);
    4. with ``classical=True``, :func:`frfdecouple.svd_decouple` and (square)
       :func:`frfdecouple.static_decouple` of the nominal set at its grid
       frequency nearest the band's geometric centre;
    5. with ``refine=True`` and the criterion ``"interaction_bound"``, the
       direct refinement of :func:`frfdecouple.robust_decouple` (a smoothed
       median of ``rho(|E|)`` minimised over ``Ty``, ``Tu``), here over the
       pooled band frequencies of every set, from the best candidate so far;
       kept only when it lowers the score (full step, else half or a
       quarter of the way).

    Candidates with ``cond(Ty)`` or ``cond(Tu)`` (unit-norm columns / rows)
    above ``max_cond`` are rejected, except the identity and the reference.
    The chosen candidate has the smallest score (ties go to the earlier).
    Since the reference is always admissible, the result is **never worse
    than the nominal set's decoupler** on the score, by construction (and
    never worse than the raw plant for square plants, through the identity).

    Parameters
    ----------
    frfs : sequence of FRF
        The sets (same channels).
    band : (float, float), optional
        Fit and evaluation band in Hz (edges inclusive); default ``None``: the
        span every set covers, from the largest first frequency to the
        smallest last one (the whole grid when the sets share it, as for
        :func:`frfdecouple.robust_decouple`). Decoupling is only meaningful
        over the band where it matters: give it when you know it.
    criterion : str
        A key of ``MEASURES`` (default ``"interaction_bound"``, ``rho(|E|)``).
    score : {"worst", "median"}
        Score of a candidate over the sets.
    nominal : int
        Index of the nominal set.
    strategies : sequence of str, optional
        Weighting strategies of the common fits; default every one each set
        supports.
    max_cond : float
        Largest admissible condition number, ``>= 1``.
    seed : int
        Seed of every fit (deterministic per seed).
    decouple_options : mapping, optional
        ``rank``, ``integrator``, ``weighting``, ``method``, ``max_iter``,
        ``tol`` for every tensor fit.
    classical : bool
        Include the SVD and static decouplers of the nominal set.
    nominal_search : bool
        Use ``robust_decouple`` of the nominal set as the reference.
    normalise_sets : bool
        Passed to :func:`decouple_sets`.
    labels : sequence of str, optional
        A name per set.
    refine : bool
        Run the direct refinement (step 5).

    Returns
    -------
    RobustSetsResult
        ``best`` (a :class:`SetDecoupling`) and the candidate table.

    Raises
    ------
    ValueError
        For bad arguments (unknown criterion, score or strategy, mismatched
        sets, a band outside a set or a set that is zero over it, or sets
        whose frequency ranges do not overlap).
    TypeError
        For arguments of the wrong type (``classical``, ``nominal_search``,
        ``refine`` not bools, ``strategies`` a str, ``decouple_options`` not
        a mapping).

    References
    ----------
    The candidate search of :func:`frfdecouple.robust_decouple`, lifted to
    several sets with a worst-case score, as in robust (multi-model) static
    decoupling over operating points; the common fits follow
    :func:`decouple_sets` (see
    [method, section 10](../../../docs/method.md#10-many-sets)).

    Examples
    --------
    >>> import numpy as np
    >>> from frfdecouple import FRF, robust_decouple_sets
    >>> f = np.linspace(1, 50, 100); s = 2j * np.pi * f
    >>> S = np.stack([1 / (s + 10), 1 / (s + 100)])
    >>> Ty, Tu = [[1, 0.3], [0.2, 1]], [[1, -0.4], [0.1, 1]]
    >>> H = np.einsum("im,mf,mj->ijf", Ty, S, Tu, optimize=True)
    >>> r = robust_decouple_sets([FRF(f, H), FRF(f, 3 * H)], band=(1, 50), nominal_search=False)
    >>> r.candidate(r.chosen).worst <= r.candidate(r.reference).worst
    True
    """
    t_start = time.perf_counter()
    sets, names = _coerce_sets(frfs, labels)
    criterion = _check_criterion(criterion)
    if score not in ("worst", "median"):
        raise ValueError(f"score must be 'worst' or 'median', got {score!r}")
    nominal = check_int(nominal, "nominal", minimum=0, maximum=len(sets) - 1)
    if band is None:
        band = _common_span(sets)
    lo, hi = _set_bands(sets, band) or band
    band = (float(lo), float(hi))
    for k, h in enumerate(sets):
        if not np.any(h.H[:, :, h.band_mask(*band)]):
            # its interaction is undefined: every candidate's worst-set score was inf and
            # the first candidate won whatever it did on the other sets
            raise ValueError(f"frfs[{k}] is zero over the band {band[0]:g}-{band[1]:g} Hz: it "
                             "carries nothing to decouple; drop it or change the band")
    max_cond = check_real(max_cond, "max_cond", positive=True)
    if max_cond < 1:
        raise ValueError(f"max_cond must be >= 1, got {max_cond:g}")
    seed = check_int(seed, "seed", minimum=0)
    classical = check_bool(classical, "classical")
    nominal_search = check_bool(nominal_search, "nominal_search")
    refine = check_bool(refine, "refine")
    opts = _check_options(decouple_options)
    bad = sorted(set(opts) - set(_FIT_OPTIONS))
    if bad:
        raise ValueError(
            f"decouple_options may hold rank, integrator, weighting, method, max_iter, tol; got "
            f"{bad}")
    _check_solver(opts)
    if "integrator" in opts:  # checked on every set's band (a 0 Hz bin and integrator < 0:
        # the common fits failed as candidates while the nominal search ran), as decouple_sets
        p = check_int(opts["integrator"], "integrator", minimum=-4, maximum=4)
        for h in sets:
            integrator_factor(h.freq[h.band_mask(*band)], p)
    single = _single_options(opts)
    common = set.intersection(*(set(applicable_strategies(h)) for h in sets))
    if strategies is None:
        strats = tuple(s for s in STRATEGIES if s in common)
    else:
        strats = _check_names(strategies, "strategies")
        for s in strats:
            if s not in STRATEGIES:
                raise ValueError(f"unknown strategy {s!r}; choose from {list(STRATEGIES)}")
            if s not in common:
                raise ValueError(f"strategy {s!r} needs frf.{s} on every set")
    nom = sets[nominal]
    rank = _check_rank(nom, opts.get("rank"))
    square = nom.n_out == nom.n_in and rank == nom.n_out

    todo: list[tuple[str, Callable[[], tuple[np.ndarray, np.ndarray]]]] = []
    if square:
        todo.append(("identity", lambda: (np.eye(nom.n_out), np.eye(nom.n_in))))
    if nominal_search:
        reference = "nominal/robust"
        todo.append((reference, lambda: _pair(robust_decouple(
            nom, band=band, criterion=criterion, max_cond=max_cond, seed=seed,
            decouple_options=single).best)))
    else:
        reference = "nominal/cpd"
    todo.append(("nominal/cpd", lambda: _pair(decouple(nom, band=band, seed=seed, **single))))
    start: dict[str, tuple[np.ndarray, np.ndarray]] = {}

    def stacked(strategy: str) -> Callable[[], tuple[np.ndarray, np.ndarray]]:
        def run() -> tuple[np.ndarray, np.ndarray]:
            # the per-entry weighted fits start from the unweighted one, as robust_decouple's
            init = start.get("none", "gevd") if strategy in ("relative", "std", "coherence") \
                else "gevd"
            pair = _pair(decouple_sets(
                sets, band=band, weights=None if strategy == "none" else strategy, seed=seed,
                normalise_sets=normalise_sets, init=init, **opts))
            start.setdefault(strategy, pair)
            return pair
        return run

    for s in strats:
        todo.append((f"sets/{s}", stacked(s)))
    if classical:
        at = _band_centre(nom, band)
        todo.append((f"svd@{at:g} Hz", lambda: _pair(svd_decouple(nom, at, band=band))))
        if nom.n_out == nom.n_in:
            todo.append((f"static@{at:g} Hz", lambda: _pair(static_decouple(nom, at, band=band))))

    cands: list[SetCandidate] = []
    nan = np.full(len(sets), np.nan)

    def scored(name: str, Ty: np.ndarray, Tu: np.ndarray, t0: float,
               exempt: bool = False) -> SetCandidate:
        med, p90 = _set_scores(sets, Ty, Tu, band, criterion)
        cy, cu = _unit_cond(Ty, 0), _unit_cond(Tu, 1)
        rejected = None
        if not exempt and (cond_above(cy, max_cond) or cond_above(cu, max_cond)):
            rejected = f"cond > max_cond = {max_cond:g}"
        finite = med[np.isfinite(med)]
        worst = float(np.max(med)) if finite.size == med.size else math.inf
        mos = float(np.median(med)) if finite.size == med.size else math.inf
        return SetCandidate(name, med, p90, worst, mos, cy, cu, rejected,
                            time.perf_counter() - t0, Ty=Ty, Tu=Tu)

    for name, run in todo:
        t0 = time.perf_counter()
        try:
            Ty, Tu = _quiet_call(run)
            cands.append(scored(name, Ty, Tu, t0, exempt=name in ("identity", reference)))
        except (ValueError, np.linalg.LinAlgError) as exc:
            if name == reference:
                raise
            cands.append(SetCandidate(name, nan, nan, math.nan, math.nan, math.nan, math.nan,
                                      f"failed: {exc}", time.perf_counter() - t0))
    key = (lambda c: c.worst) if score == "worst" else (lambda c: c.median_of_sets)

    def pick() -> SetCandidate:
        best = cands[0]
        for c in cands:
            if c.rejected is None and c.Ty is not None and (
                    best.rejected is not None or key(c) < key(best) * (1 - 1e-9)):
                best = c
        return best

    best = pick()
    notes = []
    # one channel has no interaction to lower (as robust_decouple, rank >= 2 only)
    if refine and criterion == "interaction_bound" and rank >= 2 and best.Ty is not None \
            and best.Tu is not None:
        notes.append(_refine_sets(sets, best, band, max_cond, key, scored, cands))
        best = pick()
    ref = next(c for c in cands if c.name == reference)
    notes.insert(0, f"chosen: {best.name} ({score} set median {key(best):.4g}; the nominal "
                 f"set's decoupler {reference}: {key(ref):.4g})")
    if best.name == reference:
        notes.append("the nominal set's own decoupler is as good as any common candidate here")
    if best.Ty is None or best.Tu is None:  # pragma: no cover - the reference always ran
        raise ValueError("no candidate could be computed")
    # every candidate's transforms already follow the normalisation convention
    Ty, Tu = np.array(best.Ty), np.array(best.Tu)
    options = {"band": band, "criterion": criterion, "score": score, "nominal": nominal,
               "strategies": ",".join(strats), "max_cond": max_cond, "seed": seed,
               "classical": classical, "nominal_search": nominal_search, "refine": refine,
               "chosen": best.name, **{k: (v if isinstance(v, (int, float, str)) else repr(v))
                                       for k, v in opts.items()}}
    result = _assemble(
        sets, names, Ty, Tu, band=band, method="robust_sets", options=options,
        fit_ws=[None] * len(sets), rel_error=None, set_norms=np.array(
            [_norm(h.H[:, :, h.band_mask(*band)]) for h in sets]),
        normalise_sets=normalise_sets, notes=notes,
        # sets in units far apart: siso solved and the conditioning judged balanced, as for
        # decouple_sets (every candidate was searched on the equilibrated sets)
        channel_units=sets_unit_scalings(sets, band))
    return RobustSetsResult(best=result, candidates=tuple(cands), chosen=best.name,
                            reference=reference, criterion=criterion, score=score, band=band,
                            seconds=time.perf_counter() - t_start)


def _refine_sets(sets: Sequence[FRF], start: SetCandidate, band: tuple[float, float],
                 max_cond: float, key: Callable[[SetCandidate], float],
                 scored: Callable[..., SetCandidate], cands: list[SetCandidate]) -> str:
    """Refine ``start`` on the pooled band of every set; append the candidate; say what happened."""
    t0 = time.perf_counter()
    Ty0, Tu0 = start.Ty, start.Tu
    if Ty0 is None or Tu0 is None:  # pragma: no cover - checked by the caller
        return "no refinement: the start has no transforms"
    Py, Pu = transform_inverse(Ty0), transform_inverse(Tu0)
    G0 = np.concatenate([
        _in_safe_range(
            np.einsum("mi,ijf,jn->fmn", Py, h.H[:, :, h.band_mask(*band)], Pu, optimize=True))
        for h in sets])
    name = f"refined ({start.name})"
    try:
        out = refine_transforms(G0, Ty0, Tu0, max_cond=max_cond)
    except (ValueError, np.linalg.LinAlgError) as exc:
        return f"the refinement from {start.name} failed ({exc}); kept {start.name}"
    first = None
    for alpha in (1.0, 0.5, 0.25):
        try:
            Ty, Tu = out.at(alpha)
        except np.linalg.LinAlgError:
            continue
        Ty, Tu, _ = normalise(Ty, Tu)
        cand = scored(name, Ty, Tu, t0)
        first = first or cand
        if cand.rejected is None and _lowers(key(cand), key(start)):  # robust_decouple's rule
            cands.append(cand)
            how = "" if alpha == 1.0 else f" ({alpha:g} of the way to the optimum)"
            return (f"direct refinement over every set's band from {start.name}{how} lowered "
                    f"the score from {key(start):.4g} to {key(cand):.4g}")
    if first is not None:
        why = first.rejected or "it did not lower the score"
        cands.append(SetCandidate(first.name, first.median, first.p90, first.worst,
                                  first.median_of_sets, first.cond_Ty, first.cond_Tu,
                                  first.rejected or "did not lower the score", first.seconds,
                                  Ty=first.Ty, Tu=first.Tu))
        return f"the direct refinement from {start.name} was not kept: {why}"
    return f"the direct refinement from {start.name} failed; kept {start.name}"


def _pair(d: Any) -> tuple[np.ndarray, np.ndarray]:
    return np.array(d.Ty, dtype=float), np.array(d.Tu, dtype=float)
