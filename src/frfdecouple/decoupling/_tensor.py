"""Tensor decoupling: the published method (real CPD of the stacked FRF tensor)."""

from __future__ import annotations

import logging
import warnings
from collections.abc import Callable, Mapping
from typing import Any, NamedTuple

import numpy as np

from .._errors import as_float_array, check_finite, check_int
from ..data import FRF, _check_band, _coerce_frf
from ..preprocessing import (
    Butterworth,
    frequency_weight,
    integrator_factor,
    stack_real_imag,
    strategy_weights,
)
from ..solver import blas_threads_for, core_consistency, cpd
from ..solver._cpd import REFINE_TOL, cpd_unreported_error
from ._result import Decoupling, balanced, build, normalise, siso_least_squares
from ._units import (
    _band_slice,
    _unit_notes,
    _unit_scalings,
)

__all__ = ["decouple", "fit_tensor", "stack_for_fit", "StackedFit", "SOLVERS", "solver_options",
           "upgrade_solver_option"]

log = logging.getLogger("frfdecouple.decoupling")

#: The CPD solvers of :func:`decouple` (``solver=``): Gauss-Newton / Levenberg-Marquardt
#: and alternating least squares (see :func:`frfdecouple.cpd`).
SOLVERS = ("gn", "als")



def _solver(solver: Any, method: Any, where: str) -> str:
    """``solver``, or the deprecated ``method`` spelling of it (with a DeprecationWarning)."""
    name = "solver"
    if method is not None:
        warnings.warn(f"{where}(method=...) is deprecated: the CPD solver is now solver=... "
                      f"({where}(solver={method!r}))", DeprecationWarning, stacklevel=3)
        if solver is not None and solver != method:
            raise ValueError(f"{where}: pass the solver once, as solver=, got solver={solver!r} "
                             f"and the deprecated method={method!r}")
        solver, name = method, "method"
    if solver is None:
        solver = "gn"
    if solver not in SOLVERS:
        raise ValueError(f"{name} must be one of {list(SOLVERS)}, got {solver!r}")
    return str(solver)


def upgrade_solver_option(options: Mapping[str, Any]) -> dict[str, Any]:
    """A copy of tensor-fit options with the old key ``"method"`` (the solver) as ``"solver"``."""
    opts = dict(options)
    if "method" in opts and "solver" not in opts:
        opts["solver"] = opts.pop("method")
    return opts


def solver_options(options: Mapping[str, Any], where: str) -> dict[str, Any]:
    """:func:`upgrade_solver_option` for options a user passed, with a DeprecationWarning.

    ``where`` names the argument in the message, e.g. ``"decouple_options"``.
    """
    if "method" in options:
        if "solver" in options:
            raise ValueError(f"{where} holds both 'solver' and the deprecated 'method'; keep "
                             "'solver'")
        warnings.warn(f"{where}['method'] is deprecated: the CPD solver is now {where}"
                      f"['solver'] ({{'solver': {options['method']!r}}})", DeprecationWarning,
                      stacklevel=3)
    return upgrade_solver_option(options)


def _entry_weights(frf: FRF, weights: Any) -> np.ndarray | None:
    if weights is None:
        return None
    if isinstance(weights, str):
        return strategy_weights(frf, weights)
    W = as_float_array(weights, "weights")
    if W.shape != frf.H.shape:
        raise ValueError(
            f"weights must have the shape of H {frf.H.shape} (one residual weight per entry), "
            f"got {W.shape}"
        )
    check_finite(W, "weights")
    if np.any(W < 0):
        raise ValueError("weights must be non-negative (they multiply the residual)")
    return W


class StackedFit(NamedTuple):
    """The stacked (weighted) tensor of one fit over a band, as :func:`fit_tensor` fits it.

    ``X`` (C-contiguous) is the stacked real tensor, ``W`` the stacked entry weights (or
    ``None``), ``fit_w`` the magnitudes of the residual weights over the band (see
    :func:`fit_tensor`; ``None`` when :func:`stack_for_fit` was asked not to keep them: the
    robust search, which never reports the weighted error, so that an array of half the
    stacked tensor's size is not held through its fits). It depends on the data, the band,
    the integrator removal and the weights only, not on the seed or the start: fits that
    differ only in those (the random restarts of :func:`frfdecouple.robust_decouple`) share
    one.
    """

    X: np.ndarray
    W: np.ndarray | None
    fit_w: np.ndarray | None


def _stack_scaled(Hb: np.ndarray, scalar: np.ndarray) -> np.ndarray:
    """``stack_real_imag(Hb * scalar)`` (``scalar`` one factor per frequency).

    A real factor (no integrator removal; its imaginary parts exactly 0) multiplies the real
    and imaginary parts straight into their halves of the stacked tensor, without the complex
    product ``Hb * scalar`` of the size of the data: the same products (``(a + j b)(w + 0 j)``
    is ``a w - b 0 + j (a 0 + b w)``), the same values up to the sign of an exact zero.
    """
    if np.iscomplexobj(scalar) and np.any(scalar.imag):
        return stack_real_imag(Hb * scalar)
    w = np.real(scalar)
    n = Hb.shape[2]
    X = np.empty(Hb.shape[:2] + (2 * n,))
    np.multiply(Hb.real, w, out=X[:, :, :n])
    np.multiply(Hb.imag, w, out=X[:, :, n:])
    return X


def stack_for_fit(
    frf: FRF,
    rank: int,
    *,
    band: tuple[float, float] | None,
    integrator: int,
    weighting: Butterworth | Callable[[np.ndarray], Any] | None,
    entry_weights: np.ndarray | None,
    freq_index: np.ndarray | None = None,
    keep_fit_weights: bool = True,
) -> StackedFit:
    """The stacked tensor :func:`fit_tensor` fits, checked (raises as :func:`fit_tensor`).

    ``freq_index``: only these frequencies of the band (increasing indices into it), as if
    the band held no others: the same values as the band's stack at those frequencies (the
    weights are per frequency or per entry), and the same checks on them.
    ``keep_fit_weights=False``: ``fit_w`` is ``None`` (the caller does not report the
    weighted error); the tensor, the weights and the checks are the same.

    The tensor stays the stacked copy even where ``H`` viewed as real numbers (real and
    imaginary parts side by side, no copy) would do: the CPD of that reordering is the same
    fit only up to rounding, and fits that are close to non-unique (the validation pages'
    ill-posed cases) then land in other local optima.
    """
    sel = _band_slice(frf, band)
    f = frf.freq[sel]
    Hb = frf.H[:, :, sel]  # a view: the band of a sorted grid is a contiguous range
    if freq_index is not None:
        # (C-ordered copies: an index on the last axis may return another memory order)
        f, Hb = f[freq_index], np.ascontiguousarray(Hb[:, :, freq_index])
        if entry_weights is not None:
            entry_weights = np.ascontiguousarray(entry_weights[:, :, sel][:, :, freq_index])
            sel = slice(None)
    if integrator == 0 and weighting is None and entry_weights is None:
        # unit weights: the weighting passes are no-ops (every frequency is live, each
        # weight is exactly 1); the stacked tensor is C-contiguous, as the solver wants it
        n_live = f.size
        X = stack_real_imag(Hb)
        W = None
        fit_w = np.broadcast_to(np.ones(1), Hb.shape) if keep_fit_weights else None
    else:
        scalar = integrator_factor(f, integrator) * frequency_weight(f, weighting)
        if not np.any(scalar):
            raise ValueError(
                "the integrator removal and frequency weighting give zero weight to every "
                "frequency of the fit band"
            )
        X = _stack_scaled(Hb, scalar)
        W = None
        fw = np.abs(scalar)
        live = fw > 0
        if entry_weights is not None:
            Wb = entry_weights[:, :, sel]
            W = np.concatenate([Wb, Wb], axis=2)
            fit_w = fw * Wb
            live = np.any(fit_w > 0, axis=(0, 1))
            if not keep_fit_weights:
                fit_w = None
            if not np.any(W * X):
                raise ValueError("the entry weights are zero wherever the data are non-zero")
        else:
            fit_w = np.array(np.broadcast_to(fw, Hb.shape)) if keep_fit_weights else None
        # a frequency with zero weight carries no information: the fit is determined only
        # by the weighted ones, and needs as many as an unweighted fit needs frequencies
        n_live = int(np.count_nonzero(live))
    need = max(2, rank)
    if n_live < need:
        raise ValueError(
            f"the integrator removal, frequency weighting and entry weights leave non-zero "
            f"weight at {n_live} of the {f.size} frequencies of the fit band; a rank-{rank} fit "
            f"needs at least {need}: widen the weighting's pass band or the band, or lower the "
            "rank"
        )
    if not np.any(X):
        raise ValueError("H is all zero over the fit band: there is nothing to decouple")
    return StackedFit(X, W, fit_w)


def fit_tensor(
    frf: FRF,
    rank: int,
    *,
    band: tuple[float, float] | None,
    integrator: int,
    weighting: Butterworth | Callable[[np.ndarray], Any] | None,
    entry_weights: np.ndarray | None,
    seed: int,
    solver: str = "gn",
    max_iter: int = 500,
    tol: float = 1e-12,
    init: Any = "gevd",
    stacked: StackedFit | None = None,
    report_error: bool = True,
    refine_tol: float | None = None,
) -> tuple[np.ndarray, np.ndarray, Any, np.ndarray, np.ndarray | None]:
    """Build the stacked tensor over the band, fit it, return ``(Ty, Tu, result, X, fit_w)``.

    ``fit_w`` (``(n_out, n_in, n_band)``) are the magnitudes of the residual
    weights applied to ``H`` over the band (per-frequency weight times entry
    weight), used to report the error weighted as fitted; a read-only broadcast
    of ones without integrator removal, weighting or entry weights; ``None`` for a
    ``stacked`` built with ``keep_fit_weights=False``. ``X`` is
    C-contiguous. ``stacked``: the :func:`stack_for_fit` of these very arguments,
    built once for several fits of it (the same tensor, so the same fit).
    ``report_error=False``: the caller does not report the result's ``rel_error``, which
    then comes without the explicit residual pass (``solver._cpd.cpd_unreported_error``:
    the same factors, bit for bit), and ``refine_tol`` (when given) is its
    ``refine_tol``: the relative decrease at which the refinement on the full data stops.
    """
    if stacked is None:
        stacked = stack_for_fit(frf, rank, band=band, integrator=integrator,
                                weighting=weighting, entry_weights=entry_weights)
    res, X, fit_w = _fit_stacked(stacked, rank, seed=seed, solver=solver, max_iter=max_iter,
                                 tol=tol, init=init, report_error=report_error,
                                 refine_tol=refine_tol)
    A, B, _ = res.factors
    Ty, Tu, _order = normalise(A, B.T)
    return Ty, Tu, res, X, fit_w


def _fit_stacked(stacked: StackedFit, rank: int, *, seed: int, solver: str, max_iter: int,
                 tol: float, init: Any = "gevd", report_error: bool = True,
                 refine_tol: float | None = None
                 ) -> tuple[Any, np.ndarray, np.ndarray | None]:
    """The CPD of a :func:`stack_for_fit` tensor: ``(result, X, fit_w)`` (before the
    normalisation of :func:`fit_tensor`; ``report_error``: as there)."""
    X, W, fit_w = stacked
    if report_error:
        res = cpd(X, rank, weights=W, seed=seed, method=solver, max_iter=max_iter, tol=tol,  # type: ignore[arg-type]
                  init=init)
    else:
        res = cpd_unreported_error(X, rank, weights=W, seed=seed, method=solver,  # type: ignore[arg-type]
                                   max_iter=max_iter, tol=tol, init=init,
                                   refine_tol=REFINE_TOL if refine_tol is None else refine_tol)
    return res, X, fit_w


def _siso_from_fit(res: Any, Ty: np.ndarray, Tu: np.ndarray, order: np.ndarray, frf: FRF,
                   band: tuple[float, float] | None) -> np.ndarray:
    """The least-squares diagonal on the full grid from an unweighted Gauss-Newton fit.

    The solver's ``C`` is the least-squares frequency factor for its ``A``, ``B`` over the
    band (variable projection: ``C`` is eliminated, and recomputed for the final ``A``,
    ``B`` on the full data), and the least-squares diagonal is separable by frequency: so
    over the band ``siso`` is ``C`` mapped through the normalisation's order, scales and
    signs (``Ty[:, m] Tu[m, :] kappa_m = A[:, o_m] B[:, o_m]^T``); only the frequencies
    outside it need the solve of :func:`siso_least_squares`. Equal to that solve up to
    rounding (the normal equations of the solver against the pseudo-inverse).
    """
    A, B, C = res.factors
    a, b = A[:, order], B[:, order]
    kappa = np.einsum("ir,ir->r", a, Ty) * np.einsum("jr,rj->r", b, Tu)
    sel = _band_slice(frf, band)
    nb = C.shape[0] // 2
    Cm = C[:, order] * kappa  # (2 n_band, r): real parts, then imaginary parts
    siso = np.empty((Ty.shape[1], frf.n_freq), dtype=np.complex128)
    inner = siso[:, sel]
    inner.real = Cm[:nb].T
    inner.imag = Cm[nb:].T
    lo, hi, _ = sel.indices(frf.n_freq)
    for part in (slice(0, lo), slice(hi, frf.n_freq)):
        if part.stop > part.start:
            siso[:, part] = siso_least_squares(frf.H[:, :, part], Ty, Tu)
    return siso


def decouple(
    frf: Any,
    rank: int | None = None,
    *,
    band: tuple[float, float] | None = None,
    integrator: int = 0,
    weighting: Butterworth | Callable[[np.ndarray], Any] | None = None,
    weights: Any = None,
    seed: int = 0,
    solver: str | None = None,
    max_iter: int = 500,
    tol: float = 1e-12,
    method: str | None = None,
) -> Decoupling:
    """Static decoupling ``H(f) ~ Ty diag(s(f)) Tu`` from a measured FRF by a real CPD.

    The real and imaginary parts of the (preprocessed) FRF over the fit band
    are stacked along the frequency mode and a real rank-``r`` CPD
    ``[[A, B, C]]`` is fitted; ``Ty = A``, ``Tu = B^T``, normalised to
    unit-norm columns of ``Ty`` and rows of ``Tu``, channels matched to the
    physical loops they most resemble and signed so the matched entries are
    positive (an already diagonal ``H`` gives ``Ty = Tu = I``).

    Parameters
    ----------
    frf : FRF or python-control FrequencyResponseData
        The measured FRF ``H[out, in, freq]`` (Hz).
    rank : int, optional
        Number of decoupled channels, ``1 <= rank <= min(n_out, n_in)``;
        default ``min(n_out, n_in)``.
    band : (float, float), optional
        Fit band in Hz, edges inclusive; default every frequency. ``siso``
        and ``decoupled`` are always evaluated on the full grid.
    integrator : int
        ``p``: multiply ``H`` by ``(j 2 pi f)^p`` before the fit (``p = 1``
        removes the integrator of velocity sensors). A scalar per frequency:
        it changes which frequencies dominate, not ``Ty``, ``Tu`` of exact
        data. With ``p > 0`` a 0 Hz bin gets zero weight; with ``p < 0`` (a
        division by ``j 2 pi f``) a 0 Hz bin in the fit band is refused.
    weighting : Butterworth or callable, optional
        Per-frequency weight ``f_hz -> weight`` (magnitude used), e.g.
        ``Butterworth(order=5, low=0.5, high=60.0)`` as in the paper.
    weights : array_like (n_out, n_in, n_freq) or str, optional
        Residual weight per entry (for example ``1 / frf.std``), applied to
        the real and imaginary parts and multiplying the per-frequency
        weighting; the fit is then a weighted least-squares CPD. A name
        selects a strategy of :func:`frfdecouple.weighting_strategies`
        (``"none"``, ``"slice"``, ``"relative"``, ``"std"``, ``"coherence"``).
    seed : int
        Seed for the solver's random choices (deterministic per seed).
    solver : {"gn", "als"}
        CPD solver (see :func:`frfdecouple.cpd`); default ``"gn"``.
    max_iter, tol
        Solver iteration cap and tolerance.
    method : {"gn", "als"}, optional
        Deprecated spelling of ``solver`` (a ``DeprecationWarning``);
        ``Decoupling.method`` names the decoupler (``"tensor"``), not the
        solver.

    Returns
    -------
    Decoupling
        With ``Ty (n_out, r)``, ``Tu (r, n_in)``, ``siso (r, n_freq)`` (the
        least-squares diagonal on the full grid), ``decoupled`` =
        ``pinv(Ty) H pinv(Tu)``, ``rel_error`` over the fit band weighted as
        fitted, and diagnostics (warnings also issued as
        ``DecouplingWarning``).

    Raises
    ------
    ValueError
        For ``rank > min(n_out, n_in)`` (``pinv(Ty)`` would not be a left
        inverse), or when the fit band holds fewer than ``max(2, rank)``
        frequencies with non-zero weight (after integrator removal, frequency
        weighting and entry weights), among other invalid arguments.
    TypeError
        For ``frf`` that is not an FRF (or python-control FRD), and arguments of the
        wrong type.

    Notes
    -----
    A plant whose channels are in units far apart (the scalings that balance its rows or
    its columns spread more than ``2^8``, about ``250``) is fitted balanced by exact
    powers of two, without entry weights, and its transforms are mapped back: the fit in
    the data's units all but ignores the small channels (an exact plant with a spread of
    ``10^15`` was not decoupled at all). ``diagnostics.notes`` then says so; see
    [method, section 3](../../../docs/method.md#channels-in-units-far-apart).

    References
    ----------
    The method of the 2016 IFAC SYSID paper on tensor-based decoupling of
    MIMO FRFs (validated on the Eindhoven AVIS benchmark) and its 2017
    Mechatronics extension; see [method, section 2](../../../docs/method.md#2-the-model) and
    [section 5](../../../docs/method.md#5-cpd-algorithms).

    Examples
    --------
    >>> from frfdecouple import decouple
    >>> from frfdecouple.examples import paper_example
    >>> ex = paper_example(n_freq=400)
    >>> d = decouple(ex.frf)
    >>> d.Ty.shape, d.Tu.shape, d.rel_error < 1e-12
    ((2, 2), (2, 2), True)
    """
    frf = _coerce_frf(frf)
    solver = _solver(solver, method, "decouple")
    rmax = min(frf.n_out, frf.n_in)
    if rank is None:
        rank = rmax
    rank = check_int(rank, "rank", minimum=1)
    if rank > rmax:
        raise ValueError(
            f"rank must be <= {rmax} = min(n_out, n_in) for a {frf.n_out} x {frf.n_in} FRF, "
            f"got {rank}"
        )
    integrator = check_int(integrator, "integrator", minimum=-4, maximum=4)
    seed = check_int(seed, "seed", minimum=0)
    if band is not None:
        band = _check_band(frf, band, min_freq=max(2, rank))
    elif frf.n_freq < max(2, rank):
        raise ValueError(
            f"the FRF has {frf.n_freq} frequencies; a rank-{rank} fit needs at least {max(2, rank)}"
        )
    if weighting is not None and not callable(weighting):
        raise TypeError(
            f"weighting must be a Butterworth(...) or a callable f_hz -> weight, got "
            f"{type(weighting).__name__}"
        )
    entry = _entry_weights(frf, weights)
    # the products around the fit are small for small plants: one BLAS thread then
    with blas_threads_for(2 * frf.H.size):
        return _decouple(frf, rank, band=band, integrator=integrator, weighting=weighting,
                         weights=weights, entry=entry, seed=seed, solver=solver,
                         max_iter=max_iter, tol=tol)


def _decouple(frf: FRF, rank: int, *, band: tuple[float, float] | None, integrator: int,
              weighting: Any, weights: Any, entry: np.ndarray | None, seed: int, solver: str,
              max_iter: int, tol: float) -> Decoupling:
    """:func:`decouple` after its checks: the fit, the diagnostics and the result."""
    units = _unit_scalings(frf, band) if entry is None else None
    notes = _unit_notes(units)
    fit_frf = frf
    if units is not None:
        fit_frf = FRF._trusted(frf.freq, balanced(frf.H, units), inputs=frf.inputs,
                               outputs=frf.outputs)
    fast = (solver == "gn" and entry is None and integrator == 0 and weighting is None
            and units is None)
    res, X, fit_w = _fit_stacked(
        stack_for_fit(fit_frf, rank, band=band, integrator=integrator, weighting=weighting,
                      entry_weights=entry), rank, seed=seed, solver=solver, max_iter=max_iter,
        tol=tol)
    if fit_w is None:  # pragma: no cover - stack_for_fit keeps them by default
        raise RuntimeError("internal error: the fit's residual weights were not kept")
    A, B, _ = res.factors
    if units is not None:  # H ~ diag(d_out)^-1 A diag(c) B^T diag(d_in)^-1
        A, B = A / units[0][:, None], B / units[1][:, None]
    Ty, Tu, order = normalise(A, B.T)
    msgs = []
    if not res.converged:
        msgs.append(
            f"the CPD did not converge within {res.n_iter} iterations (max_iter={max_iter}, "
            f"tol={tol:g}); relative fit error {res.rel_error:.3g}: raise max_iter or check the "
            "rank and band"
        )
    try:
        cc = core_consistency(X, res.factors)
    except np.linalg.LinAlgError:
        cc = None
    # the stacked tensor is not needed by the result: its memory is given up to build(), which
    # forms the decoupled plant in it when the sizes agree (a square plant fitted on all its
    # frequencies); nothing else holds it (the solver keeps no reference to its input)
    options = {
        "rank": rank, "band": band, "integrator": integrator,
        "weighting": None if weighting is None else repr(weighting),
        "weights": None if weights is None else (weights if isinstance(weights, str) else "array"),
        "seed": seed, "solver": solver, "max_iter": max_iter, "tol": tol,
    }
    log.info("decouple: rank %d, band %s, rel error %.3e", rank, band, res.rel_error)
    # unit weights (no integrator removal, weighting or entry weights): weighting is a no-op
    unit = entry is None and bool(np.all(fit_w[0, 0] == 1.0))
    siso = rel = None
    del fit_frf  # with units: build() solves siso in the balanced units
    if fast:
        # the unweighted fit's C is the least-squares diagonal over the band, and its
        # relative error the one build() reports: neither is computed twice
        siso = _siso_from_fit(res, Ty, Tu, order, frf, band)
        rel = float(res.rel_error)
    elif entry is not None:
        # per-entry weights: the fit's own weighted error (its C is the weighted least-squares
        # diagonal). build() would weigh the residual of the unweighted least-squares diagonal
        # ``siso``, which a wild value under a zero weight distorts at its frequency (a
        # 1e6 sample weighted 0 gave 1e4 for a fit of 3.6e-4)
        rel = float(res.rel_error)
    return build(
        frf, Ty, Tu, method="tensor", options=options, band=band,
        fit_weights=None if unit else fit_w,
        core_consistency=cc, n_iter=res.n_iter, converged=res.converged, history=res.history,
        extra_warnings=tuple(msgs), check_proportional=True, siso=siso, rel_error=rel,
        scratch=X, notes=notes, channel_units=units,
    )
