"""Robust decoupling of real data: a candidate search that is never worse than the raw plant.

:func:`robust_decouple` runs the tensor decoupling with every residual
weighting strategy (and seeded restarts), the identity and the classical
decouplers, scores each by a scale-invariant interaction criterion over the
band, rejects ill-conditioned transforms, refines the best one by a direct
minimisation over ``Ty``, ``Tu`` and returns it with the whole candidate
table.
"""

from __future__ import annotations

import math
import os
import time
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .._errors import check_int, check_real, warn
from ..data._frf import FRF
from ..preprocessing._strategies import STRATEGIES, applicable_strategies, strategy_weights
from ..preprocessing._weighting import frequency_weight
from ._refine import _cond_unit, refine_transforms
from ._result import (
    PROPORTIONAL_COS,
    Decoupling,
    _check_band,
    _coerce_frf,
    build,
    channel_cosines,
    normalise,
    siso_least_squares,
)

__all__ = ["robust_decouple", "RobustResult", "Candidate", "criterion_values",
           "DECOUPLE_OPTION_KEYS", "IDENTITY_NOTE"]

#: Keys of ``decouple_options`` the search passes to every tensor fit.
DECOUPLE_OPTION_KEYS = ("rank", "integrator", "weighting", "method", "max_iter", "tol")
#: The note when the identity wins.
IDENTITY_NOTE = ("this plant is already as decoupled as a static transform can make it over "
                 "this band")
#: Relative margin a later candidate must beat the current best's median by (ties go to the
#: earlier candidate, so the identity wins ties).
_TIE = 1e-9


#: Budget (flops) of one per-entry weighted Gauss-Newton iteration (``solver/_gn.py``,
#: ``WeightedData``). Up to ``DENSE_MAX_PARAMS`` parameters ``P = (I + J) r`` the solver
#: assembles the Schur complement, about ``K P^2 r`` flops (``K`` the stacked frequencies of
#: the band); above, it runs PCG on matrix-free products, at most ``30`` of about
#: ``6 I J K r`` flops each. Above the budget (a 16 x 16 plant with over about 2400 band
#: frequencies) the search fits its per-entry weighted candidates by warm-started weighted
#: ALS sweeps instead, whose cost per sweep is about ``3 I J K r^2``, and says so in its notes.
WEIGHTED_GN_MAX_FLOPS = 2.0e10
#: Sweeps and tolerance of those ALS fits.
WEIGHTED_ALS_SWEEPS = 100
WEIGHTED_ALS_TOL = 1e-8


def _weighted_gn_too_costly(n_out: int, n_in: int, k_stacked: int, rank: int) -> str | None:
    """Why a per-entry weighted Gauss-Newton iteration is over budget, or ``None``."""
    from ..solver._gn import DENSE_MAX_PARAMS

    n_par = (n_out + n_in) * rank
    if n_par <= DENSE_MAX_PARAMS:
        flops = float(k_stacked) * n_par**2 * rank
    else:
        flops = 30 * 6.0 * n_out * n_in * k_stacked * rank
    if flops <= WEIGHTED_GN_MAX_FLOPS:
        return None
    return f"about {flops:.2g} flops (budget {WEIGHTED_GN_MAX_FLOPS:.2g})"


# -- criterion -----------------------------------------------------------------
def criterion_values(frf: FRF, criterion: str) -> np.ndarray:
    """Per-frequency values of a criterion on a square plant (the keys of ``MEASURES``).

    ``"gershgorin_row"`` / ``"gershgorin_column"`` are the worst row / column
    ratio at each frequency, as in :func:`frfdecouple.interaction_summary`.
    """
    from ..analysis import _interaction as ia

    if criterion == "interaction_bound":
        return ia._interaction_bound(frf, quiet=True)
    if criterion == "gershgorin_row":
        return np.asarray(np.max(ia._gershgorin(frf, "row", quiet=True), axis=0))
    if criterion == "gershgorin_column":
        return np.asarray(np.max(ia._gershgorin(frf, "column", quiet=True), axis=0))
    if criterion == "offdiagonal_energy":
        return ia._offdiagonal_energy(frf, quiet=True)
    if criterion == "rga_number":
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return ia.rga_number(frf)
    raise ValueError(f"criterion must be one of {list(ia.MEASURES)}, got {criterion!r}")


def _stats(values: np.ndarray) -> tuple[float, float]:
    from ..analysis._interaction import MeasureStats

    s = MeasureStats.of(values)
    return s.median, s.p90


# -- result types --------------------------------------------------------------
@dataclass(frozen=True)
class Candidate:
    """One row of the candidate table of :func:`robust_decouple`.

    Attributes
    ----------
    name : str
        ``"identity"``, ``"cpd/<strategy>"`` (GEVD start), ``"cpd/<strategy>#k"``
        (random restart ``k``), ``"svd@<f> Hz"``, ``"static@<f> Hz"`` or
        ``"refined (<start>)"``.
    strategy : str
        The weighting strategy, or ``"identity"``, ``"svd"``, ``"static"``,
        ``"refine"``.
    seed : int or None
        Solver seed of a tensor fit.
    median, p90 : float
        Median and 90th percentile of the criterion over the band (NaN when the
        candidate could not be computed).
    cond_Ty, cond_Tu : float
        Condition numbers of the unit-norm transforms in the search's
        equilibrated units (see :func:`robust_decouple`, Notes).
    rejected : str or None
        Why the candidate cannot be chosen (``None``: admissible).
    seconds : float
        Wall-clock time it took (informative only).
    Ty, Tu : ndarray or None
        Its transforms in the units of the data, normalised by the documented
        convention (``None`` when it could not be computed): ``apply(frf, Ty,
        Tu)`` reproduces it.
    """

    name: str
    strategy: str
    seed: int | None
    median: float
    p90: float
    cond_Ty: float
    cond_Tu: float
    rejected: str | None
    seconds: float
    Ty: np.ndarray | None = field(default=None, repr=False, compare=False)
    Tu: np.ndarray | None = field(default=None, repr=False, compare=False)

    @property
    def admissible(self) -> bool:
        """Whether it could be chosen (computed and not rejected)."""
        return self.rejected is None

    def to_dict(self) -> dict[str, Any]:
        """Flat, JSON-serialisable dictionary (non-finite floats as strings)."""
        return {
            "name": self.name, "strategy": self.strategy, "seed": self.seed,
            "median": _jf(self.median), "p90": _jf(self.p90),
            "cond_Ty": _jf(self.cond_Ty), "cond_Tu": _jf(self.cond_Tu),
            "rejected": self.rejected, "seconds": float(self.seconds),
        }


def _jf(x: float) -> float | str:
    return float(x) if math.isfinite(x) else str(float(x))


@dataclass(frozen=True)
class RobustResult:
    """The outcome of :func:`robust_decouple`.

    Attributes
    ----------
    best : Decoupling
        The chosen decoupling (``method = "robust"``); its
        ``diagnostics.notes`` say which candidate won and why, and
        ``options["chosen"]`` names it.
    candidates : tuple of Candidate
        Every candidate in the order tried (the refinement last).
    chosen : str
        Name of the chosen candidate.
    criterion : str
        The criterion (a key of ``MEASURES``), compared by its median over
        the band.
    band : tuple of float or None
        The band in Hz (edges inclusive); ``None``: every frequency.
    raw_median, raw_p90 : float
        The criterion of the raw plant over the band (NaN for a non-square
        plant, where it is not defined).
    seconds : float
        Wall-clock time of the whole search.
    output_scaling, input_scaling : ndarray
        The diagonal equilibration ``D_out``, ``D_in`` the search worked in
        (the equilibrated plant is ``D_out H D_in``).
    """

    best: Decoupling
    candidates: tuple[Candidate, ...]
    chosen: str
    criterion: str
    band: tuple[float, float] | None
    raw_median: float
    raw_p90: float
    seconds: float
    output_scaling: np.ndarray = field(repr=False)
    input_scaling: np.ndarray = field(repr=False)

    def candidate(self, name: str) -> Candidate:
        """The candidate called ``name``."""
        for c in self.candidates:
            if c.name == name:
                return c
        raise KeyError(f"no candidate {name!r}; have {[c.name for c in self.candidates]}")

    @property
    def chosen_candidate(self) -> Candidate:
        """The row of the chosen candidate."""
        return self.candidate(self.chosen)

    def to_dicts(self) -> list[dict[str, Any]]:
        """The table as flat dictionaries (the CSV columns), with a ``chosen`` flag."""
        return [{**c.to_dict(), "chosen": c.name == self.chosen} for c in self.candidates]

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable dictionary of the search (without the transforms' arrays)."""
        return {
            "criterion": self.criterion,
            "band": None if self.band is None else [float(self.band[0]), float(self.band[1])],
            "chosen": self.chosen,
            "raw": {"median": _jf(self.raw_median), "p90": _jf(self.raw_p90)},
            "seconds": float(self.seconds),
            "Ty": self.best.Ty.tolist(), "Tu": self.best.Tu.tolist(),
            "notes": list(self.best.diagnostics.notes),
            "candidates": self.to_dicts(),
        }

    def table(self) -> str:
        """Aligned text table of the candidates (``*`` marks the chosen one)."""
        head = ["", "candidate", "strategy", "seed", "med", "p90", "cond Ty", "cond Tu",
                "time s", "status"]
        rows = []
        for c in self.candidates:
            status = "ok" if c.rejected is None else f"rejected: {c.rejected}"
            rows.append([
                "*" if c.name == self.chosen else "", c.name, c.strategy,
                "-" if c.seed is None else str(c.seed),
                "-" if math.isnan(c.median) else f"{c.median:.4g}",
                "-" if math.isnan(c.p90) else f"{c.p90:.4g}",
                "-" if math.isnan(c.cond_Ty) else f"{c.cond_Ty:.3g}",
                "-" if math.isnan(c.cond_Tu) else f"{c.cond_Tu:.3g}",
                f"{c.seconds:.2f}", status,
            ])
        if not math.isnan(self.raw_median):
            rows.insert(0, ["", "(raw plant)", "-", "-", f"{self.raw_median:.4g}",
                            f"{self.raw_p90:.4g}", "1", "1", "-", "reference"])
        widths = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(head)]
        left = {0, 1, 2, 9}

        def line(cells: Sequence[str]) -> str:
            return "  ".join(c.ljust(widths[i]) if i in left else c.rjust(widths[i])
                             for i, c in enumerate(cells)).rstrip()

        crit = f"{self.criterion} over " + (
            "all frequencies" if self.band is None else f"{self.band[0]:g}-{self.band[1]:g} Hz")
        return "\n".join([f"candidates ({crit}; med = median):", line(head)]
                         + [line(r) for r in rows])

    def __str__(self) -> str:
        c = self.chosen_candidate
        lines = [self.table(), f"chosen: {self.chosen} (median {c.median:.4g}, p90 {c.p90:.4g}); "
                 f"search took {self.seconds:.2f} s"]
        lines += [f"note: {n}" for n in self.best.diagnostics.notes]
        return "\n".join(lines)

    def to_csv(self, path: str | os.PathLike[str], *, force: bool = True) -> None:
        """Write the candidate table as CSV (one line per candidate), atomically."""
        from ..io._tables import write_csv_rows

        write_csv_rows(self.to_dicts(), path, force=force)

    def to_json(self, path: str | os.PathLike[str], *, force: bool = True) -> None:
        """Write :meth:`to_dict` as strict JSON (no NaN/Infinity literals), atomically."""
        from ..io._tables import write_json

        write_json(self.to_dict(), path, force=force)


# -- helpers -------------------------------------------------------------------
def equilibrate(H: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Diagonal scalings ``(d_out, d_in)`` making ``log`` RMS magnitudes balanced.

    With ``M_ij`` the RMS of ``|H_ij|`` over the last axis, ``a = log d_out``
    and ``b = log d_in`` are the minimum-norm least-squares solution of
    ``log M_ij + a_i + b_j = 0`` over the non-zero entries. The equilibrated
    plant ``diag(d_out) H diag(d_in)`` is then the same for ``H`` and for
    ``S1 H S2`` with any positive diagonal ``S1``, ``S2`` (the additive
    log-model absorbs them exactly).
    """
    n_out, n_in = H.shape[:2]
    M = np.sqrt(np.mean(np.abs(H) ** 2, axis=2))
    pos = np.argwhere(M > 0)
    if pos.size == 0:
        return np.ones(n_out), np.ones(n_in)
    D = np.zeros((len(pos), n_out + n_in))
    D[np.arange(len(pos)), pos[:, 0]] = 1.0
    D[np.arange(len(pos)), n_out + pos[:, 1]] = 1.0
    y = -np.log(M[pos[:, 0], pos[:, 1]])
    x = np.linalg.pinv(D) @ y
    return np.exp(x[:n_out]), np.exp(x[n_out:])


def _validate_options(frf: FRF, options: Mapping[str, Any] | None) -> dict[str, Any]:
    if options is None:
        options = {}
    if not isinstance(options, Mapping):
        raise TypeError(f"decouple_options must be a mapping (dict), got {type(options).__name__}")
    opts = dict(options)
    for key, where in (("band", "robust_decouple(band=...)"), ("seed", "robust_decouple(seed=...)"),
                       ("weights", "robust_decouple(strategies=...)")):
        if key in opts:
            raise ValueError(f"decouple_options must not contain {key!r}: pass it as {where}")
    unknown = sorted(set(opts) - set(DECOUPLE_OPTION_KEYS))
    if unknown:
        raise ValueError(f"unknown decouple_options {unknown}; allowed: "
                         f"{list(DECOUPLE_OPTION_KEYS)}")
    rmax = min(frf.n_out, frf.n_in)
    if opts.get("rank") is None:
        opts["rank"] = rmax
    opts["rank"] = check_int(opts["rank"], "rank", minimum=1, maximum=rmax)
    opts["integrator"] = check_int(opts.get("integrator", 0), "integrator", minimum=-4, maximum=4)
    w = opts.get("weighting")
    if w is not None and not callable(w):
        raise TypeError(f"decouple_options['weighting'] must be a Butterworth(...) or a callable "
                        f"f_hz -> weight, got {type(w).__name__}")
    if opts.get("method", "gn") not in ("gn", "als"):
        raise ValueError(f"decouple_options['method'] must be 'gn' or 'als', got "
                         f"{opts['method']!r}")
    return opts


def _check_strategies(frf: FRF, strategies: Any) -> tuple[str, ...]:
    if strategies is None:
        return applicable_strategies(frf)
    if isinstance(strategies, str):
        strategies = (strategies,)
    try:
        names = tuple(strategies)
    except TypeError:
        raise TypeError(f"strategies must be a sequence of names, got {strategies!r}") from None
    for n in names:
        if not isinstance(n, str) or n not in STRATEGIES:
            raise ValueError(f"unknown weighting strategy {n!r} in strategies; allowed: "
                             f"{', '.join(STRATEGIES)}")
    if len(set(names)) != len(names):
        raise ValueError(f"strategies must not repeat a name, got {list(names)}")
    if "std" in names and frf.std is None:
        raise ValueError("strategy 'std' needs frf.std, which is None; drop it from strategies "
                         "or leave strategies=None (every applicable strategy)")
    if "coherence" in names and frf.coherence is None:
        raise ValueError("strategy 'coherence' needs frf.coherence, which is None; drop it from "
                         "strategies or leave strategies=None (every applicable strategy)")
    return names


def _check_bool(value: Any, name: str) -> bool:
    if not isinstance(value, (bool, np.bool_)):
        raise TypeError(f"{name} must be True or False, got {value!r}")
    return bool(value)


def _band_centre(freq: np.ndarray) -> float:
    pos = freq[freq > 0]
    if pos.size == 0:
        return float(freq[0])
    centre = math.sqrt(float(pos[0]) * float(pos[-1]))
    return float(freq[np.argmin(np.abs(freq - centre))])


class _Search:
    """State of one search (private; keeps :func:`robust_decouple` readable)."""

    def __init__(self, frf: FRF, band: tuple[float, float] | None, criterion: str,
                 max_cond: float) -> None:
        self.frf = frf
        self.band = band
        self.criterion = criterion
        self.max_cond = max_cond
        self.mask = np.ones(frf.n_freq, bool) if band is None else frf.band_mask(*band)
        self.fb = frf.freq[self.mask]
        self.Hb = np.asarray(frf.H)[:, :, self.mask]
        self.d_out, self.d_in = equilibrate(self.Hb)
        scale = self.d_out[:, None, None] * self.d_in[None, :, None]
        std = None if frf.std is None else np.asarray(frf.std) * scale
        self.frf_eq = FRF(frf.freq, np.asarray(frf.H) * scale, inputs=frf.inputs,
                          outputs=frf.outputs, std=std, coherence=frf.coherence)
        self.rows: list[Candidate] = []
        self.eq: dict[str, tuple[np.ndarray, np.ndarray]] = {}  # name -> equilibrated Ty, Tu
        self.fits: dict[str, Any] = {}  # name -> CPDResult

    def score(self, Ty: np.ndarray, Tu: np.ndarray) -> tuple[float, float]:
        G = np.einsum("mi,ijf,jn->mnf", np.linalg.pinv(Ty), self.Hb, np.linalg.pinv(Tu))
        vals = criterion_values(FRF(self.fb, G), self.criterion)
        return _stats(vals)

    def add(self, name: str, strategy: str, seed: int | None, Ty_eq: np.ndarray | None,
            Tu_eq: np.ndarray | None, seconds: float, rejected: str | None = None) -> Candidate:
        if Ty_eq is None or Tu_eq is None:
            row = Candidate(name, strategy, seed, math.nan, math.nan, math.nan, math.nan,
                            rejected or "could not be computed", seconds)
            self.rows.append(row)
            return row
        Ty, Tu, _ = normalise(Ty_eq / self.d_out[:, None], Tu_eq / self.d_in[None, :])
        Ty_n, Tu_n, _ = normalise(Ty_eq, Tu_eq)
        cy, cu = _cond_unit(Ty_n, 0), _cond_unit(Tu_n, 1)
        med, p90 = self.score(Ty, Tu)
        if rejected is None and (not cy <= self.max_cond or not cu <= self.max_cond):
            rejected = (f"cond(Ty) = {cy:.3g}, cond(Tu) = {cu:.3g} > max_cond = "
                        f"{self.max_cond:g}")
        if rejected is None and math.isnan(med):
            rejected = "the criterion is undefined over the band"
        for arr in (Ty, Tu):
            arr.setflags(write=False)
        row = Candidate(name, strategy, seed, med, p90, cy, cu, rejected, seconds, Ty, Tu)
        self.rows.append(row)
        self.eq[name] = (Ty_n, Tu_n)
        return row


def _slice_weighting(frf: FRF, base: Callable[[np.ndarray], Any] | None
                     ) -> Callable[[np.ndarray], np.ndarray]:
    """The ``"slice"`` strategy as a per-frequency weighting (so the fit stays compressible)."""
    w = strategy_weights(frf, "slice")[0, 0]
    freq = np.asarray(frf.freq)

    def weighting(f: np.ndarray) -> np.ndarray:
        idx = np.clip(np.searchsorted(freq, f), 0, freq.size - 1)
        return frequency_weight(np.asarray(f, float), base) * w[idx]

    return weighting


# -- the search ----------------------------------------------------------------
def robust_decouple(
    frf: Any,
    *,
    band: tuple[float, float] | None,
    criterion: str = "interaction_bound",
    strategies: Sequence[str] | None = None,
    restarts: int = 2,
    max_cond: float = 100.0,
    refine: bool = True,
    seed: int = 0,
    decouple_options: Mapping[str, Any] | None = None,
    classical: bool = True,
) -> RobustResult:
    """Decouple real data reliably: search weightings, restarts and baselines; keep the best.

    Every candidate is scored by the median over ``band`` of ``criterion`` on
    its decoupled plant ``pinv(Ty) H pinv(Tu)`` (the 90th percentile is
    reported beside it); candidates whose transforms have ``cond(Ty)`` or
    ``cond(Tu)`` above ``max_cond`` are rejected (they would amplify sensor
    noise or actuator effort). The candidates, in this order:

    1. the identity (square plants with ``rank = n``; for other plants it is
       not defined, which the notes say);
    2. the tensor decoupling (:func:`frfdecouple.decouple`) with each
       weighting strategy, started from the algebraic (GEVD) initialisation
       (the per-entry strategies ``"relative"``, ``"std"`` and
       ``"coherence"`` from the unweighted fit ``"none"`` when it ran, with
       the same solver, iteration cap and tolerance: by default the weighted
       Gauss-Newton to its own stopping rule; on large plants, where one
       weighted Gauss-Newton iteration would cost more than
       ``WEIGHTED_GN_MAX_FLOPS``, at most ``WEIGHTED_ALS_SWEEPS`` weighted
       ALS sweeps, which the notes say), plus ``restarts`` random
       restarts (seeds ``seed + 1, ...``) for the
       strategies whose fit is cheap (``"none"``, ``"slice"``) and for any
       other whose first fit did not converge or returned nearly
       proportional channels (a sign that the fit is not unique);
    3. with ``classical=True``, :func:`frfdecouple.svd_decouple` and (square)
       :func:`frfdecouple.static_decouple` at the grid frequency nearest the
       band's geometric centre;
    4. with ``refine=True``, a direct minimisation over ``Ty``, ``Tu`` from
       the best admissible candidate (see Notes), kept only when it lowers
       the median without raising the 90th percentile.

    The chosen candidate is the admissible one with the smallest median
    (ties go to the earlier one, so the identity wins ties). For a square
    plant the identity is admissible, so the result is never worse than the
    raw plant on the criterion over the band; the notes say so plainly when
    the identity wins.

    Parameters
    ----------
    frf : FRF or control.FrequencyResponseData
        The measured FRF ``H[out, in, freq]`` (Hz).
    band : (float, float) or None
        Fit and evaluation band in Hz (edges inclusive); ``None``: every
        frequency. Required: decoupling is only meaningful over the band
        where it matters (around the intended crossover).
    criterion : str
        A key of ``MEASURES``: ``"interaction_bound"`` (``rho(|E|)``, default,
        invariant to channel scaling), ``"gershgorin_row"``,
        ``"gershgorin_column"``, ``"rga_number"``, ``"offdiagonal_energy"``.
    strategies : sequence of str, optional
        Weighting strategies (:func:`frfdecouple.weighting_strategies`); default
        every one the data support (``"std"`` needs ``frf.std``,
        ``"coherence"`` needs ``frf.coherence``). May be empty.
    restarts : int
        Random restarts per strategy (see above), ``0 <= restarts <= 20``.
    max_cond : float
        Largest admissible condition number of ``Ty`` and ``Tu``, ``>= 1``.
    refine : bool
        Run the direct refinement.
    seed : int
        Seed of the first fit of every strategy (restarts use the next
        seeds); the search is deterministic for a seed.
    decouple_options : mapping, optional
        Passed to every tensor fit: ``rank``, ``integrator``, ``weighting``
        (per-frequency, multiplied with each strategy's weights), ``method``,
        ``max_iter``, ``tol``. Not ``band``, ``seed`` or ``weights``.
    classical : bool
        Include the SVD and static decouplers.

    Returns
    -------
    RobustResult
        ``best`` (a :class:`~frfdecouple.Decoupling`, ``method = "robust"``,
        whose diagnostics' notes say which candidate won and why) and the
        frozen candidate table (``table()``, ``to_csv``, ``to_json``).

    Raises
    ------
    ValueError
        For an unknown criterion or strategy, a strategy the data do not
        support, bad ``decouple_options``, a band outside the data, or when
        every candidate is rejected (possible only without the identity,
        i.e. for non-square plants: raise ``max_cond``).
    TypeError
        For arguments of the wrong type.

    Notes
    -----
    *Equilibration.* The search works on ``D_out H D_in`` with positive
    diagonal scalings that balance the logarithmic RMS magnitudes of the
    entries over the band (:attr:`RobustResult.output_scaling`,
    :attr:`RobustResult.input_scaling`), and maps the transforms back. This
    equilibrated plant does not depend on the units of the channels, so
    neither do the fits, the condition numbers in the table (computed there,
    on unit-norm columns of ``Ty`` and rows of ``Tu``) nor the choice:
    rescaling inputs or outputs leaves the chosen decoupled plant's
    criterion unchanged. (For ``"std"``, ``"relative"`` and
    ``"coherence"`` the weighted fit is nearly unit-independent anyway; for
    ``"none"`` and ``"slice"`` it means the published method applied to the
    plant in balanced units.) ``best.diagnostics.cond_Ty`` / ``cond_Tu`` are
    in the units of the data.

    *Refinement.* With ``G0`` the best candidate's decoupled plant over the
    band, ``G = A G0 B`` is optimised over real ``r x r`` ``A``, ``B`` near
    the identity (so ``Ty = Ty0 A^-1``, ``Tu = B^-1 Tu0``) by L-BFGS-B with
    an analytic gradient, minimising the log-mean of ``rho(|E(G)|)`` with
    hinge penalties keeping the 90th percentile and the conditioning
    within bounds; when the optimum raises the 90th percentile, points
    half- and a quarter of the way back are tried. This optimises the
    decoupling itself rather than the tensor fit, the idea of optimal static
    decoupling of Vaes et al. The surrogate is ``rho(|E|)`` whatever the
    criterion; the acceptance test uses the criterion.

    References
    ----------
    D. Vaes, J. Swevers and P. Sas, "Optimal decoupling for improved
    multivariable controller design, applied on an automotive vibration
    test rig", Proc. American Control Conference, Denver 2003, pp. 785-790.
    P. Grosdidier and M. Morari, "Interaction measures for systems under
    decentralized control", Automatica 22(3), 1986 (``rho(|E|)``).

    Examples
    --------
    >>> import numpy as np
    >>> from frfdecouple import FRF, robust_decouple
    >>> f = np.linspace(1.0, 50.0, 80)
    >>> s = np.stack([1 / (1 + 1j * f / 5), 1 / (1 + 1j * f / 30)])
    >>> M = np.array([[1.0, 0.3], [0.2, 1.0]])
    >>> frf = FRF(f, np.einsum("im,mf,mj->ijf", M, s, M.T))
    >>> res = robust_decouple(frf, band=(1.0, 50.0), restarts=0)
    >>> res.chosen_candidate.median < 1e-8 < res.raw_median
    True
    """
    t_start = time.perf_counter()
    frf = _coerce_frf(frf)
    if band is not None:
        band = _check_band(frf, band, min_freq=2)
    if not isinstance(criterion, str):
        raise TypeError(f"criterion must be a string, got {type(criterion).__name__}")
    from ..analysis._interaction import MEASURES

    if criterion not in MEASURES:
        raise ValueError(f"criterion must be one of {list(MEASURES)}, got {criterion!r}")
    names = _check_strategies(frf, strategies)
    restarts = check_int(restarts, "restarts", minimum=0, maximum=20)
    max_cond = check_real(max_cond, "max_cond")
    if max_cond < 1:
        raise ValueError(f"max_cond must be >= 1 (a condition number), got {max_cond:g}")
    refine = _check_bool(refine, "refine")
    classical = _check_bool(classical, "classical")
    seed = check_int(seed, "seed", minimum=0)
    opts = _validate_options(frf, decouple_options)
    rank = opts["rank"]
    search = _Search(frf, band, criterion, max_cond)
    if int(search.mask.sum()) < max(2, rank):
        raise ValueError(f"band {band} contains {int(search.mask.sum())} frequencies; a rank-"
                         f"{rank} search needs at least {max(2, rank)}")
    square = frf.n_out == frf.n_in == rank
    notes: list[str] = []

    # 1. the identity
    if square:
        search.add("identity", "identity", None, np.eye(rank) * search.d_out[:, None],
                   np.eye(rank) * search.d_in[None, :], 0.0)
    else:
        notes.append(f"the identity is not a candidate: it is not defined for a "
                     f"{frf.n_out} x {frf.n_in} plant decoupled to {rank} channels")

    # 2. tensor fits
    from ._tensor import fit_tensor

    base_w = opts.get("weighting")
    fit_kw = {"integrator": opts["integrator"], "method": opts.get("method", "gn"),
              "max_iter": opts.get("max_iter", 500), "tol": opts.get("tol", 1e-12)}
    feq = search.frf_eq
    for strat in names:
        weighting: Any
        entry: np.ndarray | None
        if strat == "slice":
            weighting, entry = _slice_weighting(feq, base_w), None
        elif strat == "none":
            weighting, entry = base_w, None
        else:
            weighting, entry = base_w, strategy_weights(feq, strat)
        cheap = entry is None

        def run(name: str, s: int, init: Any, strat: str = strat, weighting: Any = weighting,
                entry: Any = entry, kw: dict[str, Any] = fit_kw) -> Candidate:
            t0 = time.perf_counter()
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    Ty, Tu, res, _, _ = fit_tensor(
                        feq, rank, band=band, weighting=weighting, entry_weights=entry, seed=s,
                        init=init, **kw)
            except (ValueError, np.linalg.LinAlgError) as exc:
                return search.add(name, strat, s, None, None, time.perf_counter() - t0,
                                  rejected=f"fit failed: {str(exc).splitlines()[0]}")
            search.fits[name] = res
            return search.add(name, strat, s, Ty, Tu, time.perf_counter() - t0)

        init: Any = "gevd"
        kw = fit_kw
        warm = search.eq.get("cpd/none")
        if not cheap and warm is not None:
            # a per-entry weighted fit starts from the unweighted one (the same solver, cap and
            # tolerance): an algebraic start on the weighted tensor can land in a worse optimum
            init = (warm[0], warm[1].T)
        sweeps = False
        if not cheap and fit_kw["method"] == "gn" and "method" not in opts:
            why = _weighted_gn_too_costly(frf.n_out, frf.n_in, 2 * int(search.mask.sum()), rank)
            if why is not None:
                sweeps = True
                kw = {**fit_kw, "method": "als",
                      "max_iter": min(WEIGHTED_ALS_SWEEPS, fit_kw["max_iter"]),
                      "tol": max(WEIGHTED_ALS_TOL, fit_kw["tol"])}
                if not any(n.startswith("per-entry weighted candidates") for n in notes):
                    notes.append(f"per-entry weighted candidates fitted by at most "
                                 f"{kw['max_iter']} weighted ALS sweeps from the unweighted fit: "
                                 f"weighted Gauss-Newton would need {why} per iteration")
        first = run(f"cpd/{strat}", seed, init, kw=kw)
        doubtful = True
        res = search.fits.get(first.name)
        if res is not None and first.Ty is not None and first.Tu is not None:
            Ty_e, Tu_e = search.eq[first.name]
            cos = channel_cosines(siso_least_squares(feq.H[:, :, search.mask], Ty_e, Tu_e))
            doubtful = cos is not None and cos > PROPORTIONAL_COS
            if not sweeps:  # capped sweeps rarely converge; that alone is no reason to restart
                doubtful = doubtful or not res.converged
        if cheap or doubtful:
            for k in range(1, restarts + 1):
                run(f"cpd/{strat}#{k}", seed + k, "random", kw=kw)

    # 3. classical decouplers
    if classical:
        from ._classical import real_approximation

        f0 = _band_centre(search.fb)
        k0 = int(np.argmin(np.abs(feq.freq - f0)))
        Hr = real_approximation(feq.H[:, :, k0])
        t0 = time.perf_counter()
        if rank == min(frf.n_out, frf.n_in):
            U, _, Vt = np.linalg.svd(Hr)
            search.add(f"svd@{f0:.3g} Hz", "svd", None, U[:, :rank], Vt[:rank, :],
                       time.perf_counter() - t0)
        else:
            search.add(f"svd@{f0:.3g} Hz", "svd", None, None, None, 0.0,
                       rejected=f"needs rank = min(n_out, n_in) = {min(frf.n_out, frf.n_in)}")
        t0 = time.perf_counter()
        if square:
            ok = np.linalg.svd(Hr, compute_uv=False)
            if ok[-1] > 1e-12 * ok[0]:
                search.add(f"static@{f0:.3g} Hz", "static", None, np.eye(rank), Hr,
                           time.perf_counter() - t0)
            else:
                search.add(f"static@{f0:.3g} Hz", "static", None, None, None, 0.0,
                           rejected=f"the real gain at {f0:.3g} Hz is singular")
        else:
            search.add(f"static@{f0:.3g} Hz", "static", None, None, None, 0.0,
                       rejected="needs a square plant decoupled to full rank")

    best = _pick(search.rows)
    if best is None:
        reasons = "; ".join(f"{c.name}: {c.rejected}" for c in search.rows)
        raise ValueError(f"every candidate was rejected ({reasons}); raise max_cond (now "
                         f"{max_cond:g}) or change the band / rank")

    # 4. refinement
    if refine and rank >= 2 and math.isfinite(best.median):
        best, note = _refine(search, best)
        notes.append(note)

    seconds = time.perf_counter() - t_start
    return _finish(search, best, notes, seconds, opts, names, restarts, refine, classical, seed)


def _pick(rows: Sequence[Candidate]) -> Candidate | None:
    best: Candidate | None = None
    for c in rows:
        if not c.admissible:
            continue
        if best is None or c.median < best.median - (_TIE * abs(best.median) + 1e-15):
            best = c
    return best


def _refine(search: _Search, start: Candidate) -> tuple[Candidate, str]:
    t0 = time.perf_counter()
    Ty0, Tu0 = search.eq[start.name]
    Heq = np.asarray(search.frf_eq.H)[:, :, search.mask]
    G0 = np.einsum("mi,ijf,jn->fmn", np.linalg.pinv(Ty0), Heq, np.linalg.pinv(Tu0))
    name = f"refined ({start.name})"
    try:
        out = refine_transforms(G0, Ty0, Tu0, max_cond=search.max_cond)
    except (ValueError, np.linalg.LinAlgError) as exc:  # pragma: no cover - defensive
        search.add(name, "refine", None, None, None, time.perf_counter() - t0,
                   rejected=f"refinement failed: {exc}")
        return start, f"the refinement from {start.name} failed ({exc}); kept {start.name}"
    chosen = None
    first = None
    for alpha in (1.0, 0.5, 0.25):
        try:
            Ty, Tu = out.at(alpha)
        except np.linalg.LinAlgError:
            continue
        med, p90 = search.score(*_phys(search, Ty, Tu))
        cand = (alpha, Ty, Tu, med, p90)
        first = first or cand
        if med < start.median * (1 - 1e-6) and p90 <= start.p90 * (1 + 1e-12):
            chosen = cand
            break
    alpha, Ty, Tu, med, p90 = chosen or first or (1.0, Ty0, Tu0, start.median, start.p90)
    improved = med < start.median * (1 - 1e-6)
    not_worse = p90 <= start.p90 * (1 + 1e-12)
    reason = None
    if not improved:
        reason = f"did not lower the median below {start.name}'s"
    elif not not_worse:
        reason = f"raised the p90 above {start.name}'s {start.p90:.4g}"
    row = search.add(name, "refine", None, Ty, Tu, time.perf_counter() - t0, rejected=reason)
    how = "" if alpha == 1.0 else f" ({alpha:g} of the way to the optimum)"
    if row.admissible:
        return row, (f"direct refinement of Ty, Tu (optimal static decoupling, Vaes et al. 2003) "
                     f"from {start.name}{how} lowered the median {search.criterion} from "
                     f"{start.median:.4g} to {row.median:.4g} (p90 {start.p90:.4g} -> "
                     f"{row.p90:.4g}) in {out.n_iter} iterations")
    return start, (f"the direct refinement from {start.name} was not kept: it {row.rejected}"
                   f" (median {row.median:.4g}, p90 {row.p90:.4g})")


def _phys(search: _Search, Ty_eq: np.ndarray, Tu_eq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    Ty, Tu, _ = normalise(Ty_eq / search.d_out[:, None], Tu_eq / search.d_in[None, :])
    return Ty, Tu


def _finish(search: _Search, best: Candidate, notes: list[str], seconds: float,
            opts: dict[str, Any], names: tuple[str, ...], restarts: int, refine: bool,
            classical: bool, seed: int) -> RobustResult:
    frf = search.frf
    raw_med = raw_p90 = math.nan
    ident = next((c for c in search.rows if c.name == "identity"), None)
    if ident is not None:
        raw_med, raw_p90 = ident.median, ident.p90
    n_rej = sum(1 for c in search.rows if not c.admissible)
    where = "all frequencies" if search.band is None else \
        f"{search.band[0]:g}-{search.band[1]:g} Hz"
    head = (f"robust_decouple chose {best.name} out of {len(search.rows)} candidates "
            f"({n_rej} not admissible) by the median {search.criterion} over {where}: "
            f"{best.median:.4g} (p90 {best.p90:.4g})")
    if ident is not None:
        head += f"; raw plant {raw_med:.4g} (p90 {raw_p90:.4g})"
    lines = [head]
    if best.name == "identity":
        lines.append(f"the identity won: {IDENTITY_NOTE}")
    lines += notes
    lines.append("the search equilibrated the channels by diagonal scalings first, so its choice "
                 "does not depend on their units; the table's cond values are in those units")
    options: dict[str, Any] = {
        "method": "robust", "band": search.band, "criterion": search.criterion,
        "strategies": list(names), "restarts": restarts, "max_cond": search.max_cond,
        "refine": refine, "classical": classical, "seed": seed,
        "decouple_options": {k: (repr(v) if k == "weighting" and v is not None else v)
                             for k, v in opts.items()},
        "chosen": best.name, "chosen_strategy": best.strategy, "chosen_seed": best.seed,
    }
    fit = search.fits.get(best.name)
    if best.Ty is None or best.Tu is None:  # pragma: no cover - admissible rows have transforms
        raise RuntimeError("internal error: the chosen candidate has no transforms")
    dec = build(frf, best.Ty, best.Tu, method="robust", options=options, band=search.band,
                n_iter=None if fit is None else fit.n_iter,
                converged=None if fit is None else fit.converged,
                notes=tuple(lines), check_proportional=best.strategy not in ("identity",),
                emit=False)
    for w in dec.diagnostics.warnings:
        warn(w, stacklevel=3)
    return RobustResult(
        best=dec, candidates=tuple(search.rows), chosen=best.name, criterion=search.criterion,
        band=search.band, raw_median=raw_med, raw_p90=raw_p90, seconds=seconds,
        output_scaling=search.d_out, input_scaling=search.d_in)
