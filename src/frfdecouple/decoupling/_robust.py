"""Robust decoupling of real data: a candidate search that is never worse than the raw plant.

:func:`robust_decouple` runs the tensor decoupling with every residual
weighting strategy (and seeded restarts), the identity and the classical
decouplers, scores each by a scale-invariant interaction criterion over the
band, rejects ill-conditioned transforms, refines the best one by a direct
minimisation over ``Ty``, ``Tu`` and returns it with the whole candidate
table. The candidates are in ``_candidates.py``, the result types in
``_robust_result.py``.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any

from .._errors import check_bool, check_int, check_real, warn
from ..control import check_loops_bandwidth
from ..data import FRF, _check_band, _coerce_frf
from ..interaction import MEASURES
from ..preprocessing import (
    STRATEGIES,
    applicable_strategies,
    frequency_weight,
    integrator_factor,
)
from ..solver import blas_threads_for
from ._candidates import (
    UNDEFINED,
    SearchState,
    identity_candidate,
    refined_candidate,
    refined_loops_candidate,
    static_candidate,
    svd_candidate,
    tensor_candidates,
)
from ._result import build
from ._robust_blocks import block_alternative
from ._robust_result import Candidate, RobustResult
from ._tensor import solver_options
from ._units import _unit_scalings

__all__ = ["robust_decouple", "RobustResult", "Candidate", "DECOUPLE_OPTION_KEYS",
           "IDENTITY_NOTE"]

#: Keys of ``decouple_options`` the search passes to every tensor fit.
DECOUPLE_OPTION_KEYS = ("rank", "integrator", "weighting", "solver", "max_iter", "tol")
#: The note when the identity wins.
IDENTITY_NOTE = ("this plant is already as decoupled as a static transform can make it over "
                 "this band")
#: Relative margin a later candidate must beat the current best's median by (ties go to the
#: earlier candidate, so the identity wins ties).
_TIE = 1e-9


# -- checking the arguments ------------------------------------------------------------
def _validate_options(frf: FRF, options: Mapping[str, Any] | None) -> dict[str, Any]:
    if options is None:
        options = {}
    if not isinstance(options, Mapping):
        raise TypeError(f"decouple_options must be a mapping (dict), got {type(options).__name__}")
    opts = solver_options(options, "decouple_options")
    for key, where in (("band", "robust_decouple(band=...)"), ("seed", "robust_decouple(seed=...)"),
                       ("weights", "robust_decouple(strategies=...)")):
        if key in opts:
            raise ValueError(f"decouple_options must not contain {key!r}: pass it as {where}")
    unknown = sorted(set(opts) - set(DECOUPLE_OPTION_KEYS), key=repr)  # (keys of any type)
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
    if opts.get("solver", "gn") not in ("gn", "als"):
        raise ValueError(f"decouple_options['solver'] must be 'gn' or 'als', got "
                         f"{opts['solver']!r}")
    # checked here as decouple checks them (every tensor fit failed with a bad value, and a
    # classical candidate won by default; a tol of the wrong type escaped from the first fit)
    if "max_iter" in opts:
        check_int(opts["max_iter"], "decouple_options['max_iter']", minimum=1)
    if "tol" in opts:
        check_real(opts["tol"], "decouple_options['tol']", nonnegative=True)
    return opts


def _check_strategies(frf: FRF, strategies: Any) -> tuple[str, ...]:
    if strategies is None:
        return applicable_strategies(frf)
    if isinstance(strategies, str):
        strategies = (strategies,)
    if isinstance(strategies, (set, frozenset)):  # no order of its own (a string set's order
        # changes with the hash seed, and with it the candidates' order and warm starts)
        order = list(STRATEGIES)
        strategies = sorted(strategies, key=lambda n: (order.index(n) if n in order
                                                       else len(order), repr(n)))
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



#: The criterion that scores each candidate by its loops (see :func:`robust_decouple`).
LOOPS_CRITERION = "loops"


def _check_criterion(criterion: Any) -> str:
    if not isinstance(criterion, str):
        raise TypeError(f"criterion must be a string, got {type(criterion).__name__}")
    if criterion not in MEASURES and criterion != LOOPS_CRITERION:
        raise ValueError(f"criterion must be one of {[*MEASURES, LOOPS_CRITERION]}, got "
                         f"{criterion!r}")
    return criterion


def _check_bandwidth(frf: FRF, criterion: str, bandwidth: Any) -> float | None:
    """``bandwidth`` (Hz): required with ``criterion="loops"``, refused otherwise."""
    if criterion != LOOPS_CRITERION:
        if bandwidth is not None:
            raise ValueError(f"bandwidth is used only with criterion='loops' (the loops' "
                             f"crossover in Hz), got bandwidth={bandwidth!r} with "
                             f"criterion={criterion!r}")
        return None
    if bandwidth is None:
        raise ValueError("criterion='loops' needs bandwidth=, the crossover (Hz) of the SISO "
                         "loops each candidate is scored by")
    return check_loops_bandwidth(frf, bandwidth, what="criterion='loops'")


# -- the search ----------------------------------------------------------------
def robust_decouple(
    frf: Any,
    *,
    band: tuple[float, float] | None = None,
    criterion: str = "interaction_bound",
    strategies: Sequence[str] | None = None,
    restarts: int = 2,
    max_cond: float = 100.0,
    refine: bool = True,
    seed: int = 0,
    decouple_options: Mapping[str, Any] | None = None,
    classical: bool = True,
    progress: Callable[[int, int, str], None] | None = None,
    blocks: str | None = None,
    bandwidth: float | None = None,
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
       ``"coherence"`` from the unweighted fit ``"none"`` when it ran before
       them: the strategies are fitted in the order given), plus
       ``restarts`` random restarts (seeds ``seed + 1, ...``) for the
       strategies whose fit is cheap (``"none"``, ``"slice"``) and for any
       other whose first fit did not converge or returned nearly
       proportional channels (a sign that the fit is not unique). Each restart of
       ``"none"`` and ``"slice"`` has a budget of ``RESTART_MAX_FLOPS`` flops
       of Gauss-Newton iterations (at least ``RESTART_MIN_ITER`` iterations; it
       never binds on plants up to 16 x 16 with a few thousand frequencies, and
       not when ``decouple_options`` gives ``solver`` or ``max_iter``); a
       restart it stopped stays a candidate, and the notes say so. Each per-entry
       weighted fit has a budget in flops (never in time, so the search stays
       deterministic): weighted Gauss-Newton iterations, or weighted ALS
       sweeps where an iteration would cost too much, as many as
       ``WEIGHTED_FIT_MAX_FLOPS`` allows (at least one; enough for the plants
       of the validation pages to converge); the notes say when the budget
       stopped a fit before convergence, and a candidate whose single step
       would exceed ``WEIGHTED_STEP_MAX_FLOPS`` (a 64 x 64 plant with 10^4
       frequencies) stays in the table as not fitted, with the reason. With
       ``decouple_options["solver"]`` given, the weighted fits run that
       solver to its own stopping rule instead;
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
    the identity wins, and name the candidate with the lowest median that
    ``max_cond`` rejected when it beat the chosen one.

    Parameters
    ----------
    frf : FRF or control.FrequencyResponseData
        The measured FRF ``H[out, in, freq]`` (Hz).
    band : (float, float) or None
        Fit and evaluation band in Hz (edges inclusive); default ``None``:
        every frequency, as for :func:`frfdecouple.decouple`. Decoupling is
        only meaningful over the band where it matters (around the intended
        crossover): give it when you know it.
    criterion : str
        A key of ``MEASURES``: ``"interaction_bound"`` (``rho(|E|)``, default,
        invariant to channel scaling), ``"gershgorin_row"``,
        ``"gershgorin_column"``, ``"rga_number"``, ``"offdiagonal_energy"``;
        or ``"loops"``, a control-relevant choice: each candidate's
        decoupled plant gets the SISO loops of
        :func:`frfdecouple.design_loops` at ``bandwidth`` (its defaults) and
        is scored by the independence certificate ``rho(E T~) < 1`` on the
        whole grid (positive frequencies with trusted coherence, whatever
        ``band``); the candidate that certifies with the largest smallest
        margin ``1 - max rho(E T~)`` is kept, else (none certifies) the one
        with the largest smallest margin, and the notes say which. The
        table's median and p90 are then those of ``rho(E T~)`` over the
        grid. The refinement (which lowers ``rho(|E|)`` over the band) starts
        from the candidate the loops prefer and is added as one more
        candidate, scored by its loops like the others.
    bandwidth : float, optional
        The loops' crossover (Hz) for ``criterion="loops"``, where it is
        required (inside the grid); refused with any other criterion.
    strategies : sequence of str, optional
        Weighting strategies (:func:`frfdecouple.weighting_strategies`); default
        every one the data support (``"std"`` needs ``frf.std``,
        ``"coherence"`` needs ``frf.coherence``). May be empty. A set (no
        order of its own) is taken in the order of
        :func:`~frfdecouple.weighting_strategies`.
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
        (per-frequency, multiplied with each strategy's weights), ``solver``,
        ``max_iter``, ``tol``. Not ``band``, ``seed`` or ``weights``. The old
        key ``method`` for ``solver`` still works, with a
        ``DeprecationWarning``.
    classical : bool
        Include the SVD and static decouplers.
    blocks : {None, "auto"}
        ``"auto"``: after the search, :func:`frfdecouple.suggest_blocks`
        looks for channels no static transform separates; its block
        decoupling is returned as ``block_decoupling`` when its median block
        interaction is below the diagonal result's median ``rho(|E|)`` by the
        factor ``BLOCK_GAIN`` (so it is never worse than the result it
        would replace), and ``block_reason`` says what was decided and why
        (also where ``suggest_blocks`` cannot run: a plant of one channel, a
        band too short for the block fits; ``blocks`` is then ``None``).
        ``best`` stays the diagonal result.
    progress : callable, optional
        ``progress(done, total, name)`` after each candidate is recorded:
        candidates done, the expected total (an estimate: restarts of a
        doubtful fit can add rows, and ``total`` then grows with ``done``)
        and the candidate's name. Off by default; the library itself never
        prints.

    Returns
    -------
    RobustResult
        ``best`` (a :class:`~frfdecouple.Decoupling`, ``method = "robust"``,
        whose diagnostics' notes say which candidate won and why) and the
        frozen candidate table (``table()``, ``to_csv``, ``to_json``).

    Raises
    ------
    ValueError
        For an unknown criterion or strategy, ``bandwidth`` missing with
        ``criterion="loops"``, given with another criterion or outside the
        grid, a strategy the data do not
        support, bad ``decouple_options``, a band outside the data, a plant
        that is all zero over the band, no candidate at all (a plant without the
        identity candidate, ``strategies=()`` and ``classical=False``), or when
        every candidate is rejected (without the identity, i.e. for non-square
        plants: raise ``max_cond``; with it, only where the criterion is
        undefined, NaN, for the raw plant too, such as ``"rga_number"`` of a
        singular plant or ``"loops"`` with a zero output: choose another
        criterion).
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
    >>> frf = FRF(f, np.einsum("im,mf,mj->ijf", M, s, M.T, optimize=True))
    >>> res = robust_decouple(frf, band=(1.0, 50.0), restarts=0)
    >>> res.chosen_candidate.median < 1e-8 < res.raw_median
    True
    """
    t_start = time.perf_counter()
    frf = _coerce_frf(frf)
    if band is not None:
        band = _check_band(frf, band, min_freq=2)
    criterion = _check_criterion(criterion)
    fc = _check_bandwidth(frf, criterion, bandwidth)
    names = _check_strategies(frf, strategies)
    restarts = check_int(restarts, "restarts", minimum=0, maximum=20)
    max_cond = check_real(max_cond, "max_cond")
    if max_cond < 1:
        raise ValueError(f"max_cond must be >= 1 (a condition number), got {max_cond:g}")
    refine = check_bool(refine, "refine")
    classical = check_bool(classical, "classical")
    seed = check_int(seed, "seed", minimum=0)
    opts = _validate_options(frf, decouple_options)
    f_band = frf.freq if band is None else frf.freq[frf.band_mask(*band)]
    if opts["integrator"] != 0:  # undefined at a 0 Hz bin for p < 0, beyond the float range
        # on extreme grids: refused as decouple refuses it (every tensor candidate failed with
        # it, and a classical decoupler won by default)
        integrator_factor(f_band, opts["integrator"])
    if opts.get("weighting") is not None:  # as decouple checks it on the band: a weighting
        # that is negative, NaN, of the wrong shape or zero everywhere failed every tensor fit
        # ("fit failed: ..." rows), and a classical decoupler won by default
        frequency_weight(f_band, opts["weighting"])
    if blocks not in (None, "auto"):
        raise ValueError(f"blocks must be None or 'auto' (block sizes are given to "
                         f"decouple_blocks), got {blocks!r}")
    if progress is not None and not callable(progress):
        raise TypeError(f"progress must be a callable progress(done, total, name) or None, got "
                        f"{type(progress).__name__}")
    rank = opts["rank"]
    square = frf.n_out == frf.n_in == rank
    if not (square or names or classical):  # not one candidate: say so, not "rejected"
        raise ValueError(
            f"robust_decouple has no candidate to choose from: the identity is not one for a "
            f"{frf.n_out} x {frf.n_in} plant decoupled to {rank} channels, strategies=() fits "
            "no tensor decoupling and classical=False leaves out the SVD and static "
            "decouplers; give at least one strategy or classical=True"
        )
    expected = (int(square) + sum(1 + (restarts if s in ("none", "slice") else 0)
                                  for s in names)
                + (2 if classical else 0) + (1 if refine and rank >= 2 else 0))
    # the many small products of the search run on one BLAS thread for small plants
    with blas_threads_for(2 * frf.H.size):
        result = _search(frf, band, criterion, names, restarts, max_cond, refine, classical,
                         seed, opts, rank, square, progress, expected, t_start, fc)
    if blocks == "auto":
        suggestion, block_dec, why = block_alternative(result.best, band, opts, seed)
        result = dataclasses.replace(result, blocks=suggestion, block_decoupling=block_dec,
                                     block_reason=why)
    return result


def _search(frf: FRF, band: tuple[float, float] | None, criterion: str, names: tuple[str, ...],
            restarts: int, max_cond: float, refine: bool, classical: bool, seed: int,
            opts: dict[str, Any], rank: int, square: bool,
            progress: Callable[[int, int, str], None] | None, expected: int,
            t_start: float, bandwidth: float | None = None) -> RobustResult:
    """:func:`robust_decouple` after its checks: the candidates, the choice, the result."""
    state = SearchState(frf, band, criterion, max_cond, progress=progress, expected=expected,
                        bandwidth=bandwidth)
    if int(state.mask.sum()) < max(2, rank):
        n = int(state.mask.sum())
        where = "the data hold" if band is None else f"band {band} Hz contains"
        raise ValueError(f"{where} {n} frequenc{'y' if n == 1 else 'ies'}; a rank-{rank} "
                         f"search needs at least {max(2, rank)}")
    if state.band_all_zero():  # as decouple refuses it
        raise ValueError("H is all zero over the band: there is nothing to decouple (every "
                         "candidate would fail and the identity win by default)")
    notes: list[str] = []

    # 1. the identity
    if square:
        identity_candidate(state, rank)
    else:
        notes.append(f"the identity is not a candidate: it is not defined for a "
                     f"{frf.n_out} x {frf.n_in} plant decoupled to {rank} channels")
    # 2. the tensor fits, one weighting strategy after the other
    fit_kw = {"integrator": opts["integrator"], "solver": opts.get("solver", "gn"),
              "max_iter": opts.get("max_iter", 500), "tol": opts.get("tol", 1e-12)}
    for strategy in names:
        tensor_candidates(state, strategy, rank=rank, base_weighting=opts.get("weighting"),
                          fit_kw=fit_kw, solver_chosen="solver" in opts, seed=seed,
                          restarts=restarts, notes=notes, iter_chosen="max_iter" in opts)
    fitted = [c for c in state.rows if c.strategy in names]
    if fitted and all(c.Ty is None for c in fitted):  # said once, not only row by row
        why = "; ".join(dict.fromkeys(c.rejected or "" for c in fitted))
        left = " and ".join([w for w, on in (("the identity", square),
                                             ("the classical decouplers", classical)) if on])
        notes.append(f"no tensor fit could be computed ({why}): the candidates are "
                     f"{left or 'none'}")
    # 3. the classical decouplers
    if classical:
        svd_candidate(state, rank)
        static_candidate(state, square)
    # the choice
    best = _pick(state.rows) if bandwidth is None else _pick_loops(state)
    if best is None:
        reasons = "; ".join(f"{c.name}: {c.rejected}" for c in state.rows)
        # the identity is rejected only where the criterion is undefined (NaN) for it
        other = " / criterion" if any(c.rejected == UNDEFINED for c in state.rows) else ""
        raise ValueError(f"every candidate was rejected ({reasons}); raise max_cond (now "
                         f"{max_cond:g}) or change the band / rank{other}")
    # 4. the refinement
    if bandwidth is not None:
        if refine and rank >= 2:
            notes.append(refined_loops_candidate(state, best))
            best = _pick_loops(state) or best
        notes.append(_loops_note(state, best))
    elif refine and rank >= 2 and math.isfinite(best.median):
        best, note = refined_candidate(state, best)
        notes.append(note)
    elif refine and rank >= 2:
        notes.append(f"the direct refinement was skipped: the median {criterion} of "
                     f"{best.name}, its start, is {best.median:g}, which it cannot lower")
    if refine and rank < 2:
        notes.append("the direct refinement was skipped: a decoupling to one channel has no "
                     "interaction to lower")

    seconds = time.perf_counter() - t_start
    return _finish(state, best, notes, seconds, opts, names, restarts, refine, classical, seed)


def _pick(rows: Sequence[Candidate]) -> Candidate | None:
    """The admissible candidate with the smallest median; ties go to the earlier one."""
    best: Candidate | None = None
    for c in rows:
        if not c.admissible:
            continue
        if best is None or _below(c.median, best.median):
            best = c
    return best


def _below(value: float, best: float) -> bool:
    """``value`` beats ``best`` by the tie margin; any finite value beats an infinite best
    (a zero diagonal element makes the identity's median inf, and ``inf - _TIE * inf`` is
    NaN, which no candidate could beat)."""
    if math.isinf(best):
        return value < best
    return value < best - (_TIE * abs(best) + 1e-15)


def _pick_loops(state: SearchState) -> Candidate | None:
    """``criterion="loops"``: the certifying candidate with the largest smallest margin, else
    the candidate with the largest smallest margin; ties go to the earlier one."""
    best: Candidate | None = None
    key_best: tuple[bool, float] | None = None
    for c in state.rows:
        if not c.admissible:
            continue
        sc = state.loop_scores[c.name]
        key = (sc.certified, sc.worst_margin)
        if key_best is None or key[0] > key_best[0] or (
                key[0] == key_best[0] and _below(-key[1], -key_best[1])):
            best, key_best = c, key
    return best


def _loops_note(state: SearchState, best: Candidate) -> str:
    sc = state.loop_scores[best.name]
    n_cert = sum(1 for c in state.rows if c.admissible and state.loop_scores[c.name].certified)
    where = f"the loops of design_loops at {state.bandwidth:g} Hz"
    if sc.certified:
        return (f"{best.name} was kept by {where}: it certifies (rho(E T~) < 1 on the whole "
                f"grid, every SISO loop stable) with the largest smallest margin "
                f"{sc.worst_margin:.3g} (at {sc.worst_margin_freq:.4g} Hz) of the {n_cert} "
                "candidates that certify")
    return (f"no candidate certifies with {where}; {best.name} has the largest smallest margin "
            f"1 - rho(E T~) = {sc.worst_margin:.3g} (at {sc.worst_margin_freq:.4g} Hz): "
            f"{sc.reason}")


def _finish(state: SearchState, best: Candidate, notes: list[str], seconds: float,
            opts: dict[str, Any], names: tuple[str, ...], restarts: int, refine: bool,
            classical: bool, seed: int) -> RobustResult:
    """The chosen candidate as a Decoupling (``method = "robust"``) with the notes, and the
    table."""
    frf = state.frf
    raw_med = raw_p90 = math.nan
    ident = next((c for c in state.rows if c.name == "identity"), None)
    if ident is not None:
        raw_med, raw_p90 = ident.median, ident.p90
    n_rej = sum(1 for c in state.rows if not c.admissible)
    where = "all frequencies" if state.band is None else \
        f"{state.band[0]:g}-{state.band[1]:g} Hz"
    if state.bandwidth is not None:
        where, sc = "the whole grid", state.loop_scores[best.name]
        head = (f"robust_decouple chose {best.name} out of {len(state.rows)} candidates "
                f"({n_rej} not admissible) by its loops at {state.bandwidth:g} Hz: "
                f"{'certified' if sc.certified else 'not certified'}, smallest margin "
                f"1 - rho(E T~) {sc.worst_margin:.4g}; median rho(E T~) over {where} "
                f"{best.median:.4g} (p90 {best.p90:.4g})")
    else:
        head = (f"robust_decouple chose {best.name} out of {len(state.rows)} candidates "
                f"({n_rej} not admissible) by the median {state.criterion} over {where}: "
                f"{best.median:.4g} (p90 {best.p90:.4g})")
    if ident is not None:
        head += f"; raw plant {raw_med:.4g} (p90 {raw_p90:.4g})"
    lines = [head]
    if not math.isfinite(best.median) and state.bandwidth is None:
        # a zero diagonal element makes the criterion infinite: the plant is not decoupled
        lines.append(
            f"no admissible candidate has a finite median {state.criterion} over {where}: it "
            f"is infinite wherever a diagonal element of the decoupled plant is zero (a zero "
            f"output or input channel makes it so for every transform kept by max_cond); "
            f"{best.name} won by the order of the candidates, not because the plant is "
            f"decoupled (a decoupling to fewer channels, decouple_options={{'rank': ...}}, "
            f"may be what this plant needs)")
    # the best candidate max_cond rejected, when it beat the chosen one's median
    better = None
    if state.bandwidth is None and math.isfinite(best.median):
        for c in state.rows:
            if (c.rejected is not None and c.rejected.startswith("cond(Ty) = ")
                    and _below(c.median, best.median if better is None else better.median)):
                better = c
    if better is None and best.name == "identity" and math.isfinite(best.median):
        lines.append(f"the identity won: {IDENTITY_NOTE}")
    elif best.name == "identity" and better is not None:  # IDENTITY_NOTE would not be true
        lines.append("the identity won: no admissible candidate lowers the criterion over "
                     "this band (a transform max_cond rejected does)")
    if better is not None:
        lines.append(f"{better.name} reached a lower median {state.criterion} "
                     f"({better.median:.4g}) but was rejected: {better.rejected}; raise "
                     f"max_cond to admit transforms that ill-conditioned (they amplify sensor "
                     f"noise or actuator effort)")
    lines += notes
    lines.append("the search equilibrated the channels by diagonal scalings first, so its choice "
                 "does not depend on their units; the table's cond values are in those units")
    options: dict[str, Any] = {
        "method": "robust", "band": state.band, "criterion": state.criterion,
        "bandwidth": state.bandwidth,
        "strategies": list(names), "restarts": restarts, "max_cond": state.max_cond,
        "refine": refine, "classical": classical, "seed": seed,
        "decouple_options": {k: (repr(v) if k == "weighting" and v is not None else v)
                             for k, v in opts.items()},
        "chosen": best.name, "chosen_strategy": best.strategy, "chosen_seed": best.seed,
    }
    fit = state.fits.get(best.name)
    if best.Ty is None or best.Tu is None:  # pragma: no cover - admissible rows have transforms
        raise RuntimeError("internal error: the chosen candidate has no transforms")
    state.release_plants()  # not held while the chosen candidate is built
    # channels in units far apart (decouple's test): the diagonal solved and the conditioning
    # judged in the balanced units, as decouple does (in the data's units the least squares
    # loses the small channels, and units alone made the transforms "ill-conditioned")
    units = _unit_scalings(frf, state.band)
    dec = build(frf, best.Ty, best.Tu, method="robust", options=options, band=state.band,
                n_iter=None if fit is None else fit.n_iter,
                converged=None if fit is None else fit.converged,
                notes=tuple(lines), check_proportional=best.strategy not in ("identity",),
                emit=False, channel_units=units)
    for w in dec.diagnostics.warnings:
        warn(w, stacklevel=3)
    return RobustResult(
        best=dec, candidates=tuple(state.rows), chosen=best.name, criterion=state.criterion,
        band=state.band, raw_median=raw_med, raw_p90=raw_p90, seconds=seconds,
        output_scaling=state.d_out, input_scaling=state.d_in)
