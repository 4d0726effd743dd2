"""The candidates of :func:`~frfdecouple.robust_decouple`, a function each, and their scoring.

Every candidate works on the equilibrated plant of a :class:`SearchState`
and is recorded (scored, checked for conditioning, mapped back to the
units of the data) by :meth:`SearchState.add`. The order in which the
search tries them, and the choice, are in ``_robust.py``.
"""

from __future__ import annotations

import dataclasses
import math
import time
import warnings
from collections.abc import Callable
from typing import Any

import numpy as np

from ..control import LoopsScore, loops_score, trusted_bins
from ..data import FRF
from ..interaction import criterion_band_stats
from ..interaction._measures import _magnitude_rows_usable, _rho_stats_magnitudes
from ..preprocessing import equilibrate, slice_weighting, strategy_weights
from ..solver import DENSE_MAX_PARAMS, STRUCTURED_DENSE_MAX_PARAMS, weighted_sweep_bytes
from ._classical import real_approximation, static_transforms, svd_transforms
from ._refine import _cond_unit, refine_transforms
from ._result import (
    PROPORTIONAL_COS,
    channel_cosines,
    normalise,
    siso_least_squares,
    transform_inverse,
    transform_magnitudes,
    transform_stack,
)
from ._robust_result import Candidate
from ._tensor import StackedFit, fit_tensor, stack_for_fit

__all__ = ["SearchState", "UNDEFINED", "identity_candidate", "tensor_candidates", "svd_candidate",
           "static_candidate", "refined_candidate", "band_centre", "weighted_plan",
           "WEIGHTED_GN_MAX_FLOPS", "WEIGHTED_FIT_MAX_FLOPS", "WEIGHTED_GN_MIN_ITER",
           "WEIGHTED_STEP_MAX_FLOPS", "WEIGHTED_ALS_MAX_BYTES", "WEIGHTED_ALS_SWEEPS",
           "WEIGHTED_GN_SWEEPS",
           "WEIGHTED_ALS_TOL", "WEIGHTED_SUBSET_MIN_FREQ", "RESTART_MAX_FLOPS",
           "RESTART_MIN_ITER", "restart_plan"]

#: Budget (flops) of one per-entry weighted Gauss-Newton iteration (``solver/_gn.py``,
#: ``WeightedData``). Up to ``DENSE_MAX_PARAMS`` parameters ``P = (I + J) r`` the solver
#: assembles the Schur complement, about ``K P^2 r`` flops (``K`` the stacked frequencies of
#: the band); above, it runs PCG on matrix-free products, at most ``30`` of about
#: ``6 I J K r`` flops each. Above it the search fits its per-entry weighted candidates by
#: warm-started weighted ALS sweeps instead, whose cost per sweep is about ``3 I J K r^2``.
WEIGHTED_GN_MAX_FLOPS = 2.0e10
#: Budget (flops) of the whole fit of one per-entry weighted candidate, every iteration
#: together (see :func:`weighted_plan`): enough for the weighted Gauss-Newton to converge
#: from the unweighted fit on the plants of the validation pages (at most 46 iterations of
#: 2e7 flops there), one iteration or sweep on large plants (from the unweighted fit, one
#: weighted Gauss-Newton iteration on an 8 x 8 plant with 2000 frequencies brings the
#: weighted error to 4e-6 of its converged value).
WEIGHTED_FIT_MAX_FLOPS = 1.0e9
#: Fewest weighted Gauss-Newton iterations worth running; below, ALS sweeps.
WEIGHTED_GN_MIN_ITER = 1
#: Largest cost (flops) of a single weighted step, a Gauss-Newton iteration or an ALS sweep:
#: when both cost more (a 64 x 64 plant with 10^4 frequencies: about 1e12) the per-entry
#: weighted candidate is not fitted, and the notes say so.
WEIGHTED_STEP_MAX_FLOPS = 1.5e11
#: Largest temporaries (bytes) of a weighted ALS sweep, as
#: :func:`frfdecouple.solver.weighted_sweep_bytes` estimates them (about five times the
#: stacked tensor since its row solves contract the long mode first, no longer the
#: ``(J K, r^2)`` Khatri-Rao products once estimated here, 32 times the tensor): 16 x 16
#: with 4000 frequencies 0.13 GB, 32 x 32 with 10^4 frequencies 1.2 GB; above, one
#: Gauss-Newton iteration instead.
WEIGHTED_ALS_MAX_BYTES = 2.5e8
#: What one weighted Gauss-Newton iteration over the whole band is worth in weighted ALS
#: sweeps, both from the unweighted fit: the budgeted plan takes the sweeps only when one costs
#: less than ``1 / WEIGHTED_GN_SWEEPS`` of the iteration. Measured on planted plants (noise
#: 1e-3, the candidate's median of ``rho(|E|)`` and its time): where the iteration assembles
#: its dense Schur complement (up to ``DENSE_MAX_PARAMS`` parameters) it costs 11-27 sweeps,
#: and one sweep over the whole band gave a lower median than the iteration on a subset of it,
#: 3-9 times faster (12 x 12 with 8000 frequencies, 16 x 16 with 4000 and 6000, 20 x 20 with
#: 3000); where it runs PCG it costs about 2 sweeps, and it gave the lower median (24 x 24 with
#: 2000 frequencies, three seeds, and 32 x 32 with 2000) in about the same time.
WEIGHTED_GN_SWEEPS = 4.0
#: Fewest band frequencies the Gauss-Newton iteration of :func:`weighted_plan` is run on when
#: it runs on a subset of them (a weighted Gauss-Newton iteration over the whole band costing
#: more than ``WEIGHTED_GN_MAX_FLOPS``, and an ALS sweep too much memory).
WEIGHTED_SUBSET_MIN_FREQ = 64
#: Most sweeps and tolerance of those ALS fits.
WEIGHTED_ALS_SWEEPS = 100
WEIGHTED_ALS_TOL = 1e-8
#: Budget (flops) of one random restart of ``"none"`` or ``"slice"`` (see
#: :func:`restart_plan`; the restarts of a doubtful per-entry weighted fit keep the budget of
#: :func:`weighted_plan`). A restart starts from random factors and needs more Gauss-Newton
#: iterations than the algebraically started first fit: 7-15 on planted plants, up to 69 on the
#: plants of the validation pages, where an iteration costs at most 1e6 flops (a budget of 1000
#: iterations, never reached). On a 32 x 32 plant with 10^4 frequencies (about 1.3e7 flops an
#: iteration: 30 PCG products and the passes over the compressed core) it allows 74
#: iterations; on 64 x 64, ``RESTART_MIN_ITER``.
RESTART_MAX_FLOPS = 1.0e9
#: Fewest Gauss-Newton iterations a restart is given, whatever they cost.
RESTART_MIN_ITER = 10
#: Relative decrease of the objective per iteration below which a candidate fit's refinement
#: on the full data stops (``cpd`` uses ``solver._cpd.REFINE_TOL``, 1e-8). The candidates are
#: scored by their decoupled plants and the best is then refined on ``rho(|E|)`` itself, so
#: the fit's last few digits of least-squares error buy nothing: on a 32 x 32 plant with 10^4
#: frequencies the slice-weighted fits spent two more full-data iterations lowering the error
#: by about 1e-7 each (0.8 s against 0.24 s a fit). Only fits refined on the full data after a
#: randomised compression are concerned (plants with ``n_out n_in > 4 (r + min(r, 10))``);
#: the validation pages' plants use the Gram square root and are unchanged.
SEARCH_REFINE_TOL = 1e-6


#: Why a candidate whose median criterion is NaN over the band is rejected.
UNDEFINED = "the criterion is undefined over the band"


def _weighted_gn_flops(n_out: int, n_in: int, k_stacked: int, rank: int) -> float:
    """About the flops of one per-entry weighted Gauss-Newton iteration."""
    n_par = (n_out + n_in) * rank
    if n_par <= DENSE_MAX_PARAMS:
        return float(k_stacked) * n_par**2 * rank
    return 30 * 6.0 * n_out * n_in * k_stacked * rank


def _weighted_gn_too_costly(n_out: int, n_in: int, k_stacked: int, rank: int) -> str | None:
    """Why a per-entry weighted Gauss-Newton iteration is over budget, or ``None``."""
    flops = _weighted_gn_flops(n_out, n_in, k_stacked, rank)
    if flops <= WEIGHTED_GN_MAX_FLOPS:
        return None
    return f"about {flops:.2g} flops (budget {WEIGHTED_GN_MAX_FLOPS:.2g})"


def band_centre(freq: np.ndarray) -> float:
    """The grid frequency nearest the geometric centre of the positive frequencies."""
    pos = freq[freq > 0]
    if pos.size == 0:
        return float(freq[0])
    centre = math.sqrt(float(pos[0]) * float(pos[-1]))
    return float(freq[np.argmin(np.abs(freq - centre))])


def _band(H: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """``H[:, :, mask]``: the C-ordered array itself, not a copy, when ``mask`` keeps every
    frequency (the same values in the same layout as the copy, so the same sums)."""
    if H.flags.c_contiguous and bool(mask.all()):
        return H
    return H[:, :, mask]


class SearchState:
    """The equilibrated plant of one search and the candidates recorded so far.

    The search works on ``D_out H D_in`` (:func:`frfdecouple.preprocessing.equilibrate`
    over the band); :meth:`add` scores a candidate's transforms there by the
    criterion and maps them back to the units of the data.
    """

    def __init__(self, frf: FRF, band: tuple[float, float] | None, criterion: str,
                 max_cond: float,
                 progress: Callable[[int, int, str], None] | None = None,
                 expected: int = 0, bandwidth: float | None = None) -> None:
        self.frf = frf
        #: ``criterion="loops"``: the loops' crossover (Hz) and each candidate's score
        self.bandwidth = bandwidth
        self.loop_scores: dict[str, LoopsScore] = {}
        self._pos = (frf.freq > 0) & trusted_bins(frf)
        self._H_pos_c: np.ndarray | None = None  # criterion="loops" only, on first use
        self.band = band
        self.criterion = criterion
        self.max_cond = max_cond
        self.progress = progress
        self.expected = expected
        self.mask = np.ones(frf.n_freq, bool) if band is None else frf.band_mask(*band)
        self.fb = frf.freq[self.mask]
        self.Hb = _band(np.asarray(frf.H), self.mask)
        # shared by every score: the band's plant once in C order (its layout decides the
        # order of the sums in equilibrate, so that one keeps the indexing's own layout)
        self._Hb_c = np.ascontiguousarray(self.Hb)
        self._Hb_ro = self._Hb_c.view()
        self._Hb_ro.setflags(write=False)
        self.d_out, self.d_in = equilibrate(self.Hb)
        scale = self.d_out[:, None, None] * self.d_in[None, :, None]
        std = None if frf.std is None else np.asarray(frf.std) * scale
        # checked data times positive scalings: checked data (no copy, no second validation)
        self.frf_eq = FRF._trusted(frf.freq, np.asarray(frf.H) * scale, inputs=frf.inputs,
                                   outputs=frf.outputs, std=std, coherence=frf.coherence)
        self._names = tuple(f"c{m + 1}" for m in range(min(frf.n_out, frf.n_in)))
        self.rows: list[Candidate] = []
        self.eq: dict[str, tuple[np.ndarray, np.ndarray]] = {}  # name -> equilibrated Ty, Tu
        #: name -> the iterations and convergence of a recorded tensor fit (what the chosen
        #: candidate's result reports; not the fit's factors, whose frequency factor is as
        #: large as the band's plant for small plants)
        self.fits: dict[str, FitStatus] = {}

    def band_all_zero(self) -> bool:
        """Whether every entry of the plant over the band is zero (one pass over its real
        view: 7 ms on 32 x 32 x 10^4)."""
        return not bool(np.asarray(self._Hb_c).view(float).any())

    @property
    def _H_pos(self) -> np.ndarray:
        """The plant at the positive trusted frequencies (``criterion="loops"``), kept once."""
        if self._H_pos_c is None:
            self._H_pos_c = np.ascontiguousarray(_band(np.asarray(self.frf.H), self._pos))
        return self._H_pos_c

    def release_plants(self) -> None:
        """Give up the search's copies of the plant (the equilibrated one, the band's).

        Called once the candidates are scored and refined: the chosen candidate is then
        built on the caller's plant, and these copies (the equilibrated plant is one more
        stack of the plant's size) are not held while it is (on 64x64 x 10^4 the final
        build was the search's peak of memory). Nothing reads them afterwards.
        """
        del self.frf_eq, self.Hb, self._Hb_c, self._Hb_ro
        self._H_pos_c = None

    def band_eq(self) -> np.ndarray:
        """The equilibrated plant over the band (the array itself when the band is the grid)."""
        return _band(np.asarray(self.frf_eq.H), self.mask)

    def loops(self, Ty: np.ndarray, Tu: np.ndarray) -> tuple[LoopsScore, np.ndarray]:
        """The loops at ``bandwidth`` on ``pinv(Ty) H pinv(Tu)``: the score and ``rho(E T~)``."""
        if self.bandwidth is None:  # pragma: no cover - only called with criterion="loops"
            raise RuntimeError("internal error: loops scored without a bandwidth")
        G = transform_stack(transform_inverse(Ty), self._H_pos, transform_inverse(Tu))
        return loops_score(self.frf.freq[self._pos], G, self.bandwidth, with_radius=True)

    def score(self, Ty: np.ndarray, Tu: np.ndarray) -> tuple[float, float]:
        """Median and p90 of the criterion of ``pinv(Ty) H pinv(Tu)`` over the band."""
        if self.bandwidth is not None:
            _, rho = self.loops(Ty, Tu)
            return float(np.median(rho)), float(np.percentile(rho, 90))
        L, R = transform_inverse(Ty), transform_inverse(Tu)
        if (self.criterion == "interaction_bound"
                and _magnitude_rows_usable((L.shape[0], R.shape[1], self._Hb_c.shape[2]))):
            # a large plant scored by rho(|E|): its magnitudes alone (the same numbers as
            # from the decoupled plant, without holding or writing it)
            s = _rho_stats_magnitudes(transform_magnitudes(L, self._Hb_c, R))
            return s.median, s.p90
        return self.stats(transform_stack(L, self._Hb_c, R))

    def stats(self, G: np.ndarray) -> tuple[float, float]:
        """Median and p90 of the criterion of a decoupled plant ``G`` over the band."""
        r = G.shape[0]
        names = self._names[:r] if len(self._names) >= r else tuple(
            f"c{m + 1}" for m in range(r))
        dec = FRF._trusted(self.fb, G, inputs=names, outputs=names)
        return criterion_band_stats(dec, self.criterion)  # exact roots only where they decide

    def _record(self, row: Candidate) -> Candidate:
        self.rows.append(row)
        if self.progress is not None:
            n = len(self.rows)
            self.progress(n, max(n, self.expected), row.name)
        return row

    def physical(self, Ty_eq: np.ndarray, Tu_eq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Equilibrated transforms in the units of the data, normalised."""
        Ty, Tu, _ = normalise(Ty_eq / self.d_out[:, None], Tu_eq / self.d_in[None, :])
        return Ty, Tu

    def add(self, name: str, strategy: str, seed: int | None, Ty_eq: np.ndarray | None,
            Tu_eq: np.ndarray | None, seconds: float, rejected: str | None = None,
            scored: tuple[float, float] | None = None) -> Candidate:
        """Record a candidate from its equilibrated transforms (``None``: not computed).

        ``scored``: the ``(median, p90)`` of :meth:`score` on these very transforms when the
        caller has them already (the same numbers: they are not computed twice).
        """
        if Ty_eq is None or Tu_eq is None:
            row = Candidate(name, strategy, seed, math.nan, math.nan, math.nan, math.nan,
                            rejected or "could not be computed", seconds)
            return self._record(row)
        Ty, Tu = self.physical(Ty_eq, Tu_eq)
        Ty_n, Tu_n, _ = normalise(Ty_eq, Tu_eq)
        cy, cu = _cond_unit(Ty_n, 0), _cond_unit(Tu_n, 1)
        if self.bandwidth is not None:
            sc, rho = self.loops(Ty, Tu)
            self.loop_scores[name] = sc
            med, p90 = float(np.median(rho)), float(np.percentile(rho, 90))
        elif scored is not None:
            med, p90 = scored
        else:
            med, p90 = self.score(Ty, Tu)
        if rejected is None and (cond_above(cy, self.max_cond) or cond_above(cu, self.max_cond)):
            rejected = (f"cond(Ty) = {_cond_text(cy, self.max_cond)}, cond(Tu) = "
                        f"{_cond_text(cu, self.max_cond)} > max_cond = {self.max_cond:g}")
        if rejected is None and math.isnan(med):
            rejected = UNDEFINED
        for arr in (Ty, Tu):
            arr.setflags(write=False)
        row = Candidate(name, strategy, seed, med, p90, cy, cu, rejected, seconds, Ty, Tu)
        self.eq[name] = (Ty_n, Tu_n)
        return self._record(row)


#: Relative margin within which a condition number counts as at most ``max_cond``: an
#: orthogonal transform's condition comes out of the SVD as ``1 + 2e-16``, which
#: ``max_cond=1`` rejected (the rounding of its singular values, not its conditioning).
COND_RTOL = 1e-12


def cond_above(c: float, max_cond: float) -> bool:
    """Whether the condition number ``c`` exceeds ``max_cond`` beyond :data:`COND_RTOL`
    (``True`` for NaN)."""
    return not c <= max_cond * (1 + COND_RTOL)


def _cond_text(c: float, max_cond: float) -> str:
    """``c`` to 3 digits, or to as many as show it above ``max_cond`` when it is (3 digits
    made "cond(Ty) = 3.1, ... > max_cond = 3.10319" of a condition just above the bound)."""
    text = f"{c:.3g}"
    if c > max_cond and not float(text) > max_cond:
        for digits in range(4, 18):
            text = f"{c:.{digits}g}"
            if float(text) > max_cond:
                break
    return text


# -- 1. the identity -------------------------------------------------------------------
def identity_candidate(state: SearchState, rank: int) -> Candidate:
    """The identity (a square plant decoupled to full rank): the raw plant itself, scored as
    it is (read-only; products with the identity would return it, up to the sign of exact
    zeros)."""
    scored = None if state.bandwidth is not None else state.stats(state._Hb_ro)
    return state.add("identity", "identity", None, np.eye(rank) * state.d_out[:, None],
                     np.eye(rank) * state.d_in[None, :], 0.0, scored=scored)


# -- 2. the tensor fits ------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class FitStatus:
    """The iterations and convergence of a recorded tensor fit (``SearchState.fits``)."""

    n_iter: int
    converged: bool


@dataclasses.dataclass
class _Fit:
    """One tensor fit of the search, not yet recorded: its equilibrated transforms and
    result, or why it failed."""

    name: str
    seed: int
    Ty: np.ndarray | None
    Tu: np.ndarray | None
    res: Any
    seconds: float
    failed: str | None = None


def _stack(state: SearchState, rank: int, integrator: int, weighting: Any,
           entry: np.ndarray | None, subset: int | None = None
           ) -> tuple[StackedFit | str, float, bool]:
    """A strategy's stacked tensor over the band, built once for its first fit and its
    restarts (it depends on neither the seed nor the start), or why it cannot be built (then
    no fit of the strategy runs); the seconds it took; and whether it holds only ``subset``
    evenly spaced band frequencies (:func:`_subset_index`). Those are stacked alone, not
    taken from the band's stack; when they leave too few frequencies of non-zero weight
    (``stack_for_fit`` raises for them) the stack is the band's (whose checks then decide)."""
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        if subset is not None:
            idx = _subset_index(int(state.mask.sum()), subset)
            try:
                sub = stack_for_fit(state.frf_eq, rank, band=state.band, integrator=integrator,
                                    weighting=weighting, entry_weights=entry, freq_index=idx,
                                    keep_fit_weights=False)
                return sub, time.perf_counter() - t0, True
            except ValueError:
                pass
        try:
            stacked: StackedFit | str = stack_for_fit(
                state.frf_eq, rank, band=state.band, integrator=integrator,
                weighting=weighting, entry_weights=entry, keep_fit_weights=False)
        except ValueError as exc:
            stacked = f"fit failed: {str(exc).splitlines()[0]}"
    return stacked, time.perf_counter() - t0, False


def _fit_one(state: SearchState, name: str, seed: int, init: Any, *, rank: int,
             fit_kw: dict[str, Any], stacked: StackedFit | str, seconds: float = 0.0) -> _Fit:
    """One tensor fit of a strategy's stacked tensor (:func:`_stack`: a string when it could
    not be built, the fit then fails with that reason). ``seconds``: time already spent on it
    (the first fit's share of building the stack). The search scores a fit by its decoupled
    plant, never by its error: an unweighted fit's ``rel_error`` comes without the explicit
    residual pass (``fit_tensor(report_error=False)``) and its refinement on the full data
    stops at ``SEARCH_REFINE_TOL``; a fit on a subset of
    the band's frequencies (:func:`_stack` with ``subset``) keeps the ``C`` and the error of those
    frequencies (the transforms depend on ``A``, ``B`` only)."""
    if isinstance(stacked, str):
        return _Fit(name, seed, None, None, None, seconds, failed=stacked)
    t0 = time.perf_counter() - seconds
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            Ty, Tu, res, _, _ = fit_tensor(
                state.frf_eq, rank, band=state.band, weighting=None, entry_weights=None,
                seed=seed, init=init, stacked=stacked, report_error=False,
                refine_tol=SEARCH_REFINE_TOL, **fit_kw)
    except (ValueError, np.linalg.LinAlgError) as exc:
        return _Fit(name, seed, None, None, None, time.perf_counter() - t0,
                    failed=f"fit failed: {str(exc).splitlines()[0]}")
    return _Fit(name, seed, Ty, Tu, res, time.perf_counter() - t0)


def _subset_index(n: int, m: int) -> np.ndarray:
    """``m`` evenly spaced indices of ``n`` band frequencies, both ends included (index
    ``k (n - 1) // (m - 1)``)."""
    return np.arange(m) * (n - 1) // max(m - 1, 1)


def _record_fit(state: SearchState, strategy: str, fit: _Fit) -> Candidate:
    """Record (score) a tensor fit."""
    if fit.failed is not None:
        return state.add(fit.name, strategy, fit.seed, None, None, fit.seconds,
                         rejected=fit.failed)
    state.fits[fit.name] = FitStatus(int(fit.res.n_iter), bool(fit.res.converged))
    return state.add(fit.name, strategy, fit.seed, fit.Ty, fit.Tu, fit.seconds)


def _strategy_weighting(state: SearchState, strategy: str, base: Callable[..., Any] | None
                        ) -> tuple[Any, np.ndarray | None]:
    """The per-frequency weighting and per-entry weights (or ``None``) of a strategy."""
    feq = state.frf_eq
    if strategy == "slice":
        return slice_weighting(feq, base), None
    if strategy == "none":
        return base, None
    return base, strategy_weights(feq, strategy)


def _doubtful(state: SearchState, first: _Fit, capped: bool) -> bool:
    """Whether a first fit calls for restarts: nearly proportional channels, or no convergence.

    A fit stopped by its budget (``capped``) rarely converges; that alone is no reason to
    restart. (Judged on the fit before it is recorded: the transforms :meth:`SearchState.add`
    keeps, normalised.)
    """
    if first.res is None or first.Ty is None or first.Tu is None:
        return True
    Ty_e, Tu_e, _ = normalise(first.Ty, first.Tu)
    cos = channel_cosines(siso_least_squares(state.band_eq(), Ty_e, Tu_e))
    doubtful = cos is not None and cos > PROPORTIONAL_COS
    return doubtful or (not capped and not first.res.converged)


def weighted_plan(n_out: int, n_in: int, k_stacked: int, rank: int, max_iter: int,
                  tol: float) -> tuple[dict[str, Any], str] | str:
    """The budgeted fit of one per-entry weighted candidate, or why it is not fitted.

    Returns ``(solver options, description)``: weighted Gauss-Newton when one
    iteration costs at most ``WEIGHTED_GN_MAX_FLOPS`` and at least
    ``WEIGHTED_GN_MIN_ITER`` iterations fit in ``WEIGHTED_FIT_MAX_FLOPS``
    (as many as fit, at most ``max_iter``); else weighted ALS sweeps of about
    ``3 I J K r^2`` flops each, as many as fit (at least one, at most
    ``WEIGHTED_ALS_SWEEPS``), when one costs at most ``WEIGHTED_STEP_MAX_FLOPS``
    and less than ``1 / WEIGHTED_GN_SWEEPS`` of a weighted Gauss-Newton iteration over
    the whole band, and its temporaries (:func:`frfdecouple.solver.weighted_sweep_bytes`,
    about five times the stacked tensor) at most ``WEIGHTED_ALS_MAX_BYTES``; else one
    weighted Gauss-Newton iteration when it costs at most ``WEIGHTED_STEP_MAX_FLOPS`` (on
    an evenly spaced subset of the band when over ``WEIGHTED_GN_MAX_FLOPS``); else a
    string, the reason the candidate is not fitted. ``k_stacked`` is the number of stacked
    frequencies (twice the band's). The budget is in flops and bytes, never in
    time, so the search stays deterministic.
    """
    gn = _weighted_gn_flops(n_out, n_in, k_stacked, rank)
    if gn <= WEIGHTED_GN_MAX_FLOPS:
        n_gn = int(WEIGHTED_FIT_MAX_FLOPS // gn)
        if n_gn >= WEIGHTED_GN_MIN_ITER:
            n = min(max_iter, n_gn)
            return ({"solver": "gn", "max_iter": n, "tol": tol},
                    f"at most {_count(n, 'weighted Gauss-Newton iteration')} of about "
                    f"{gn:.2g} flops")
    als = 3.0 * n_out * n_in * k_stacked * rank * rank
    als_bytes = weighted_sweep_bytes(n_out, n_in, k_stacked, rank)
    if (als <= WEIGHTED_STEP_MAX_FLOPS and als_bytes <= WEIGHTED_ALS_MAX_BYTES
            and gn > WEIGHTED_GN_SWEEPS * als):
        n = max(1, min(WEIGHTED_ALS_SWEEPS, max_iter, int(WEIGHTED_FIT_MAX_FLOPS // als)))
        return ({"solver": "als", "max_iter": n, "tol": max(WEIGHTED_ALS_TOL, tol)},
                f"at most {_count(n, 'weighted ALS sweep')} of about {als:.2g} flops (a "
                f"weighted Gauss-Newton iteration would cost about {gn:.2g})")
    if als > WEIGHTED_STEP_MAX_FLOPS:
        no_als = f"a weighted ALS sweep would cost about {als:.2g} flops"
    elif als_bytes > WEIGHTED_ALS_MAX_BYTES:
        no_als = f"a weighted ALS sweep would hold {als_bytes / 1e9:.2g} GB of temporaries"
    else:
        no_als = (f"a weighted ALS sweep, about {als:.2g} flops, would cost more than "
                  f"1/{WEIGHTED_GN_SWEEPS:g} of the iteration over the whole band")
    if gn <= WEIGHTED_STEP_MAX_FLOPS:
        n_band = k_stacked // 2
        m = max(min(n_band, WEIGHTED_SUBSET_MIN_FREQ),
                int(n_band * (WEIGHTED_GN_MAX_FLOPS / gn)))
        if m < n_band:
            sub = _weighted_gn_flops(n_out, n_in, 2 * m, rank)
            return ({"solver": "gn", "max_iter": 1, "tol": tol, "subset": m},
                    f"1 weighted Gauss-Newton iteration of about {sub:.2g} flops on {m} evenly "
                    f"spaced of the {n_band} band frequencies (on all of them about {gn:.2g} "
                    f"flops; {no_als})")
        return ({"solver": "gn", "max_iter": 1, "tol": tol},
                f"1 weighted Gauss-Newton iteration of about {gn:.2g} flops ({no_als})")
    return (f"one weighted ALS sweep would cost about {als:.2g} flops and "
            f"{als_bytes / 1e9:.2g} GB, a weighted Gauss-Newton iteration about {gn:.2g} "
            f"flops (the cap of one step is {WEIGHTED_STEP_MAX_FLOPS:.2g})")


def _gn_iteration_flops(n_out: int, n_in: int, k_stacked: int, rank: int) -> float:
    """About the flops of one unweighted Gauss-Newton iteration of :func:`frfdecouple.cpd`.

    On its compressed core (the Gram square root, ``I J`` long, or ``r + min(r, 10)``
    frequencies of the randomised one): the solve of the step (dense Cholesky, ``P^3 / 3`` for
    ``P = (I + J) r`` parameters, up to ``STRUCTURED_DENSE_MAX_PARAMS``; above, 30 PCG products
    of about ``4 P r``) and the passes over the core (about ``4 I J L r``).
    """
    m = n_out * n_in
    L = min(m, k_stacked, rank + min(rank, 10))
    if m <= 4 * L:  # solver/_cpd.py LOSSLESS_FACTOR: the Gram square-root core
        L = min(m, k_stacked)
    n_par = (n_out + n_in) * rank
    solve = n_par**3 / 3.0 if n_par <= STRUCTURED_DENSE_MAX_PARAMS else 30 * 4.0 * n_par * rank
    return solve + 4.0 * m * L * rank


def restart_plan(n_out: int, n_in: int, k_stacked: int, rank: int, max_iter: int
                 ) -> tuple[int, float]:
    """The iteration budget of one random restart and the flops of an iteration.

    As many Gauss-Newton iterations as ``RESTART_MAX_FLOPS`` allows, at least
    ``RESTART_MIN_ITER``, at most ``max_iter``: flops, never time, so the search stays
    deterministic (and batch runs bit-identical to serial ones).
    """
    per = _gn_iteration_flops(n_out, n_in, k_stacked, rank)
    return max(1, min(max_iter, max(RESTART_MIN_ITER, int(RESTART_MAX_FLOPS // per)))), per


def _count(n: int, what: str) -> str:
    return f"{n} {what}{'' if n == 1 else 's'}"


def tensor_candidates(state: SearchState, strategy: str, *, rank: int,
                      base_weighting: Callable[..., Any] | None, fit_kw: dict[str, Any],
                      solver_chosen: bool, seed: int, restarts: int, notes: list[str],
                      iter_chosen: bool = False) -> None:
    """The tensor fit with one weighting strategy, and its random restarts when called for.

    The first fit starts from the GEVD initialisation; a per-entry weighted
    strategy starts from the unweighted fit ``"tensor/none"`` when it ran (an
    algebraic start on the weighted tensor can land in a worse optimum) and,
    unless the user chose the solver (``solver_chosen``), gets the budget of
    :func:`weighted_plan`: a fit the budget stopped before convergence, or a
    candidate not fitted at all (recorded as a rejected row), is said in
    ``notes``. Restarts (seeds ``seed + 1, ...``) follow for the cheap
    strategies and for a doubtful first fit. They start from random factors, not
    from the algebraic start, so none repeats an earlier fit; all of them run
    (stopping at the first one that reaches an earlier optimum again changed
    which of several fits of one optimum the refinement starts from, and with it
    the validation pages' results in the fourth digit). Unless the user chose the
    solver or ``max_iter`` (``iter_chosen``), each restart of a Gauss-Newton fit
    has the iteration budget of :func:`restart_plan`; a restart it stopped
    before convergence stays a candidate, and ``notes`` say so.
    """
    cheap = strategy in ("none", "slice")
    kw = fit_kw
    capped = False
    if not cheap and not solver_chosen:
        frf = state.frf
        plan = weighted_plan(frf.n_out, frf.n_in, 2 * int(state.mask.sum()), rank,
                             fit_kw["max_iter"], fit_kw["tol"])
        if isinstance(plan, str):
            state.add(f"tensor/{strategy}", strategy, seed, None, None, 0.0,
                      rejected=f"not fitted: {plan}")
            notes.append(f"tensor/{strategy} was not fitted: {plan}")
            return
        opts, how = plan
        kw = {**fit_kw, **opts}
        capped = kw["max_iter"] < fit_kw["max_iter"] or kw["solver"] != fit_kw["solver"]
    try:
        weighting, entry = _strategy_weighting(state, strategy, base_weighting)
    except ValueError as exc:  # data the strategy cannot weight (a std zero everywhere): a
        # row saying so, not an error that loses the candidates already fitted
        why = str(exc).splitlines()[0]
        state.add(f"tensor/{strategy}", strategy, seed, None, None, 0.0,
                  rejected=f"not fitted: {why}")
        notes.append(f"tensor/{strategy} was not fitted: {why}")
        return
    if entry is not None:
        band = state.mask
        if not np.any((entry[:, :, band] > 0) & (state.frf_eq.H[:, :, band] != 0)):
            # weights that leave nothing to fit (a coherence of zero everywhere): one row
            # saying so, not a failed fit and its restarts
            why = (f"the {strategy} weights are zero wherever the band's data are non-zero"
                   + (" (the FRF's coherence is zero there)" if strategy == "coherence" else ""))
            state.add(f"tensor/{strategy}", strategy, seed, None, None, 0.0,
                      rejected=f"not fitted: {why}")
            notes.append(f"tensor/{strategy} was not fitted: {why}")
            return
    init: Any = "gevd"
    warm = state.eq.get("tensor/none")
    if not cheap and warm is not None:
        init = (warm[0], warm[1].T)
    # the stacked tensor is built once for the first fit and the restarts; the fits are
    # recorded (scored) after the last of them, once the stack is freed, so that it and the
    # scores' decoupled plants are not held together
    subset = kw.get("subset")
    if subset is not None:
        kw = {k: v for k, v in kw.items() if k != "subset"}
    # on_subset: the fits run on a subset of the band's frequencies
    stacked, t_stack, on_subset = _stack(state, rank, kw["integrator"], weighting, entry,
                                         None if subset is None else int(subset))
    del entry  # the (n_out, n_in, n_freq) weights: the stack holds them, stacked
    kwargs: dict[str, Any] = {"rank": rank, "fit_kw": kw, "stacked": stacked}
    del stacked
    first = _fit_one(state, f"tensor/{strategy}", seed, init, seconds=t_stack, **kwargs)
    fits = [first]
    res = first.res
    if capped and res is not None and not res.converged:
        start = "the unweighted fit" if warm is not None else "the GEVD start"
        notes.append(f"the budget stopped tensor/{strategy} before convergence: {how} from "
                     f"{start} (weighted relative error {res.rel_error:.3g}"
                     f"{' on those frequencies' if on_subset else ''} after "
                     f"{_count(res.n_iter, 'iteration' if kw['solver'] == 'gn' else 'sweep')})")
    if restarts and (cheap or _doubtful(state, first, capped)):
        n_budget = None
        if cheap and not (solver_chosen or iter_chosen) and kw["solver"] == "gn":
            frf = state.frf
            n_budget, per = restart_plan(frf.n_out, frf.n_in, 2 * int(state.mask.sum()), rank,
                                         kw["max_iter"])
            if n_budget < kw["max_iter"]:
                kwargs["fit_kw"] = {**kw, "max_iter": n_budget}
            else:
                n_budget = None
        for k in range(1, restarts + 1):
            fits.append(_fit_one(state, f"tensor/{strategy}#{k}", seed + k, "random", **kwargs))
        stopped = [f.name for f in fits[1:]
                   if n_budget is not None and f.res is not None and not f.res.converged]
        if stopped:
            its = _count(n_budget or 0, "Gauss-Newton iteration")
            notes.append(f"the budget of a restart ({its} of about {per:.2g} flops, "
                         f"RESTART_MAX_FLOPS = "
                         f"{RESTART_MAX_FLOPS:.2g}) stopped {', '.join(stopped)} before "
                         "convergence; each stays a candidate")
    del kwargs  # the stack
    for fit in fits:
        _record_fit(state, strategy, fit)


# -- 3. the classical decouplers ---------------------------------------------------------
def _real_gain(state: SearchState) -> tuple[float, np.ndarray]:
    """The band centre ``f0`` and the real approximation of the equilibrated plant there."""
    f0 = band_centre(state.fb)
    k0 = int(np.argmin(np.abs(state.frf_eq.freq - f0)))
    return f0, real_approximation(state.frf_eq.H[:, :, k0])


def svd_candidate(state: SearchState, rank: int) -> Candidate:
    """:func:`frfdecouple.svd_decouple` of the equilibrated plant at the band centre."""
    f0, Hr = _real_gain(state)
    name = f"svd@{f0:.3g} Hz"
    rmax = min(state.frf.n_out, state.frf.n_in)
    if rank != rmax:
        return state.add(name, "svd", None, None, None, 0.0,
                         rejected=f"needs rank = min(n_out, n_in) = {rmax}")
    t0 = time.perf_counter()
    try:
        U, Vt, _ = svd_transforms(Hr, f0, "svd")
    except ValueError:
        return state.add(name, "svd", None, None, None, time.perf_counter() - t0,
                         rejected=f"the real gain at {f0:.3g} Hz is rank deficient")
    return state.add(name, "svd", None, U, Vt, time.perf_counter() - t0)


def static_candidate(state: SearchState, square: bool) -> Candidate:
    """:func:`frfdecouple.static_decouple` of the equilibrated plant at the band centre."""
    f0, Hr = _real_gain(state)
    name = f"static@{f0:.3g} Hz"
    if not square:
        return state.add(name, "static", None, None, None, 0.0,
                         rejected="needs a square plant decoupled to full rank")
    t0 = time.perf_counter()
    try:
        Ty, Tu = static_transforms(Hr, f0, "static")
    except ValueError:
        return state.add(name, "static", None, None, None, 0.0,
                         rejected=f"the real gain at {f0:.3g} Hz is singular")
    return state.add(name, "static", None, Ty, Tu, time.perf_counter() - t0)


# -- 4. the refinement -------------------------------------------------------------------
#: Up to this many multiply-adds, the refinement's start ``pinv(Ty) H pinv(Tu)`` is the
#: direct contraction (as the validation pages were computed: the refinement's capped L-BFGS
#: ends elsewhere when its start moves in the last bit, so the pages' medians would move; their
#: plants need at most 4e5); above, the two batched products of ``transform_stack``
#: (``O(n^3 F)`` instead of ``O(n^4 F)``: a 16 x 16 plant with 2000 frequencies, 1.3e8, took a
#: second the direct way).
REFINE_DIRECT_MAX = 2e6


def _refine_start(L: np.ndarray, H: np.ndarray, R: np.ndarray) -> np.ndarray:
    """``L H(f) R`` frequency first, ``(n_freq, a, b)``: above ``REFINE_DIRECT_MAX`` a view
    of the frequency-last products (the refinement reads the band elementwise and copies
    only the frequencies it fits on: the same numbers without a transposed copy)."""
    a, n_out = L.shape
    n_in, b = R.shape
    if float(a) * n_out * n_in * b * H.shape[2] <= REFINE_DIRECT_MAX:
        return np.einsum("mi,ijf,jn->fmn", L, H, R, optimize=False)
    return np.moveaxis(transform_stack(L, H, R), 2, 0)


#: Absolute margin (besides the relative 1e-6) by which the refinement must lower its start's
#: median to be kept: the search's tie margin (``_robust._below``), so that on an exactly
#: decoupled plant (medians of 1e-16) a refinement that did not move (0 iterations) is not
#: kept, with a note that it "lowered" the median, for the rounding of its transforms.
REFINE_MIN_GAIN = 1e-15


def _lowers(med: float, start: float) -> bool:
    """Whether the refinement's median ``med`` lowers its start's ``start`` enough to keep it."""
    return med < start * (1 - 1e-6) - REFINE_MIN_GAIN


def refined_candidate(state: SearchState, start: Candidate) -> tuple[Candidate, str]:
    """Direct refinement of ``Ty``, ``Tu`` from ``start``; returns the one to keep and a note.

    Kept only when it lowers the median without raising the p90; when the
    optimum raises the p90, points half- and a quarter of the way back are
    tried.
    """
    t0 = time.perf_counter()
    Ty0, Tu0 = state.eq[start.name]
    # the equilibrated band (a copy for a band inside the grid) only for the products
    G0 = _refine_start(np.linalg.pinv(Ty0), state.band_eq(), np.linalg.pinv(Tu0))
    name = f"refined ({start.name})"
    try:
        out = refine_transforms(G0, Ty0, Tu0, max_cond=state.max_cond)
    except (ValueError, np.linalg.LinAlgError) as exc:
        state.add(name, "refine", None, None, None, time.perf_counter() - t0,
                  rejected=f"refinement failed: {exc}")
        return start, f"the refinement from {start.name} failed ({exc}); kept {start.name}"
    del G0  # the band's decoupled start is not held while the steps back are scored
    chosen = None
    first = None
    for alpha in (1.0, 0.5, 0.25):
        try:
            Ty, Tu = out.at(alpha)
        except np.linalg.LinAlgError:
            continue
        med, p90 = state.score(*state.physical(Ty, Tu))
        cand = (alpha, Ty, Tu, med, p90)
        first = first or cand
        if _lowers(med, start.median) and p90 <= start.p90 * (1 + 1e-12):
            chosen = cand
            break
    alpha, Ty, Tu, med, p90 = chosen or first or (1.0, Ty0, Tu0, start.median, start.p90)
    improved = _lowers(med, start.median)
    not_worse = p90 <= start.p90 * (1 + 1e-12)
    reason = None
    if not improved and med < start.median * (1 - 1e-6):  # only by the rounding of 1e-16
        reason = (f"lowered the median below {start.name}'s by less than "
                  f"{REFINE_MIN_GAIN:g}, the search's margin of a tie")
    elif not improved:
        reason = f"did not lower the median below {start.name}'s"
    elif not not_worse:
        reason = f"raised the p90 above {start.name}'s {start.p90:.4g}"
    scored = None if chosen is None and first is None else (med, p90)  # scored just above
    row = state.add(name, "refine", None, Ty, Tu, time.perf_counter() - t0, rejected=reason,
                    scored=scored)
    how = "" if alpha == 1.0 else f" ({alpha:g} of the way to the optimum)"
    if row.admissible:
        return row, (f"direct refinement of Ty, Tu (optimal static decoupling, Vaes et al. 2003) "
                     f"from {start.name}{how} lowered the median {state.criterion} from "
                     f"{start.median:.4g} to {row.median:.4g} (p90 {start.p90:.4g} -> "
                     f"{row.p90:.4g}) in {out.n_iter} iterations")
    return start, (f"the direct refinement from {start.name} was not kept: it {row.rejected}"
                   f" (median {row.median:.4g}, p90 {row.p90:.4g})")


def refined_loops_candidate(state: SearchState, start: Candidate) -> str:
    """``criterion="loops"``: the direct refinement from ``start`` as one more candidate.

    The refinement lowers ``rho(|E|)`` over the band (Vaes et al. 2003), not
    the loops' margin, so its result is recorded and scored by its loops like
    every other candidate rather than accepted by the interaction test.
    """
    t0 = time.perf_counter()
    Ty0, Tu0 = state.eq[start.name]
    # the equilibrated band (a copy for a band inside the grid) only for the products
    G0 = _refine_start(np.linalg.pinv(Ty0), state.band_eq(), np.linalg.pinv(Tu0))
    name = f"refined ({start.name})"
    try:
        Ty, Tu = refine_transforms(G0, Ty0, Tu0, max_cond=state.max_cond).at(1.0)
    except (ValueError, np.linalg.LinAlgError) as exc:
        state.add(name, "refine", None, None, None, time.perf_counter() - t0,
                  rejected=f"refinement failed: {exc}")
        return f"the refinement from {start.name} failed ({exc})"
    del G0  # not held while the candidate is scored
    row = state.add(name, "refine", None, Ty, Tu, time.perf_counter() - t0)
    sc = state.loop_scores.get(row.name)
    how = "not scored" if sc is None else (
        f"{'certified' if sc.certified else 'not certified'}, smallest margin "
        f"{sc.worst_margin:.3g}")
    return (f"the direct refinement of Ty, Tu (lowering rho(|E|) over the band, Vaes et al. "
            f"2003) from {start.name} was added as a candidate and scored by its loops: {how}")

