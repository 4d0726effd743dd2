"""One static decoupler for many FRF sets (operating points, payloads, a fleet).

Sets ``H_s(f) ~ Ty diag(s_s(f)) Tu`` that share ``Ty`` and ``Tu`` stack
along the frequency mode into one CPD (their grids may differ): see
[method, section 10](../../../docs/method.md#10-many-sets).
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

from .._errors import DecouplingWarning, as_float_array, check_finite, check_int, check_real, warn
from .._scaling import pow2_unit

# -- names of other layers, in one place (issue 11 moves some of them) ---------------------
from ..data._frf import FRF
from ..decoupling._classical import static_decouple, svd_decouple
from ..decoupling._result import (
    PROPORTIONAL_COS,
    Decoupling,
    _check_band,
    _coerce_frf,
    build,
    channel_cosines,
    normalise,
)
from ..decoupling._robust import robust_decouple
from ..decoupling._tensor import decouple
from ..preprocessing._strategies import STRATEGIES, applicable_strategies, strategy_weights
from ..preprocessing._weighting import (
    Butterworth,
    frequency_weight,
    integrator_factor,
    stack_real_imag,
)
from ..solver._cpd import cpd
from ..solver._diagnostics import core_consistency
from ._interaction import MEASURES, interaction_summary

__all__ = ["decouple_sets", "SetDecoupling", "compare_sets", "SetComparison", "SetComparisonRow",
           "robust_decouple_sets", "RobustSetsResult", "SetCandidate", "DOMINANCE_RATIO",
           "SET_METHODS"]

#: A set whose weighted norm over the band exceeds this multiple of the median of the
#: others' dominates an un-normalised common fit: the other sets then barely shape
#: ``Ty``, ``Tu``. Warned about when ``normalise_sets=False``.
DOMINANCE_RATIO = 10.0


# -- validation ------------------------------------------------------------------------------
def _coerce_sets(frfs: Any, labels: Sequence[str] | None) -> tuple[list[FRF], tuple[str, ...]]:
    """FRFs with the same channels, and a label per set."""
    if isinstance(frfs, FRF) or not isinstance(frfs, Sequence) or isinstance(frfs, str):
        raise TypeError(
            f"frfs must be a sequence of FRFs (one per set), got {type(frfs).__name__}")
    items = []
    for k, item in enumerate(frfs):
        try:
            items.append(_coerce_frf(item))
        except TypeError as exc:
            raise TypeError(f"frfs[{k}]: {exc}") from None
    if not items:
        raise ValueError("frfs is empty: give at least one FRF set")
    first = items[0]
    for k, item in enumerate(items[1:], start=1):
        if (item.n_out, item.n_in) != (first.n_out, first.n_in):
            raise ValueError(
                f"frfs[{k}] has {item.n_out} outputs x {item.n_in} inputs, frfs[0] has "
                f"{first.n_out} x {first.n_in}: every set must measure the same channels")
        for side in ("outputs", "inputs"):
            a, b = getattr(first, side), getattr(item, side)
            if tuple(a) != tuple(b):
                raise ValueError(
                    f"frfs[{k}] names its {side} {list(b)}, frfs[0] names them {list(a)}: every "
                    "set must measure the same channels in the same order (rename or reorder "
                    "them first)")
    if labels is None:
        names = tuple(f"set {k + 1}" for k in range(len(items)))
    else:
        names = tuple(str(x) for x in labels)
        if len(names) != len(items):
            raise ValueError(
                f"labels must have {len(items)} entries (one per set), got {len(names)}")
    return items, names


def _check_rank(frf: FRF, rank: Any) -> int:
    rmax = min(frf.n_out, frf.n_in)
    if rank is None:
        return rmax
    rank = check_int(rank, "rank", minimum=1)
    if rank > rmax:
        raise ValueError(
            f"rank must be <= {rmax} = min(n_out, n_in) for {frf.n_out} x {frf.n_in} sets, "
            f"got {rank}")
    return int(rank)


def _set_bands(frfs: Sequence[FRF], band: Any) -> tuple[float, float] | None:
    if band is None:
        return None
    checked = None
    for k, frf in enumerate(frfs):
        try:
            checked = _check_band(frf, band)
        except ValueError as exc:
            raise ValueError(f"frfs[{k}]: {exc}") from None
    return checked


def _entry_weights(frfs: Sequence[FRF], weights: Any) -> list[np.ndarray | None]:
    """Per-set residual weights from a strategy name or one array per set."""
    if weights is None:
        return [None] * len(frfs)
    if isinstance(weights, str):
        if weights not in STRATEGIES:
            raise ValueError(
                f"weights must be one of {list(STRATEGIES)} or one array per set, got {weights!r}")
        out: list[np.ndarray | None] = []
        for k, frf in enumerate(frfs):
            if weights not in applicable_strategies(frf):
                raise ValueError(
                    f"weights={weights!r} needs frf.{weights} on every set; frfs[{k}] has none")
            out.append(strategy_weights(frf, weights))
        return out
    if not isinstance(weights, Sequence) or len(weights) != len(frfs):
        n = len(weights) if isinstance(weights, Sequence) else type(weights).__name__
        raise ValueError(
            f"weights must be a strategy name or a sequence of {len(frfs)} arrays (one per set, "
            f"each shaped like that set's H), got {n}")
    out = []
    for k, (frf, w) in enumerate(zip(frfs, weights, strict=True)):
        W = as_float_array(w, f"weights[{k}]")
        if W.shape != frf.H.shape:
            raise ValueError(
                f"weights[{k}] must have the shape of frfs[{k}].H {frf.H.shape}, got {W.shape}")
        check_finite(W, f"weights[{k}]")
        if np.any(W < 0):
            raise ValueError(f"weights[{k}] must be non-negative (they multiply the residual)")
        out.append(W)
    return out


# -- the stacked tensor ------------------------------------------------------------------------
@dataclass(frozen=True)
class _SetTensor:
    X: np.ndarray  # (n_out, n_in, 2 n_band), real
    W: np.ndarray | None  # per-entry weights of X, or None
    fit_w: np.ndarray  # (n_out, n_in, n_band) magnitudes of the residual weights on H
    norm: float  # weighted norm of the set's data over the band


def _set_tensor(frf: FRF, band: tuple[float, float] | None, integrator: int,
                weighting: Any, entry: np.ndarray | None, k: int) -> _SetTensor:
    """One set's preprocessed, stacked real tensor (as :func:`decouple` builds it)."""
    mask = np.ones(frf.n_freq, bool) if band is None else frf.band_mask(*band)
    f = frf.freq[mask]
    Hb = frf.H[:, :, mask]
    scalar = integrator_factor(f, integrator) * frequency_weight(f, weighting)
    X = stack_real_imag(Hb * scalar)
    fit_w = np.broadcast_to(np.abs(scalar), Hb.shape)
    W = None
    if entry is not None:
        Wb = entry[:, :, mask]
        if np.all(Wb == Wb[:1, :1, :]):
            # one weight per frequency (e.g. "slice"): absorbed by the SISO channels, so it
            # is a frequency weighting, and the fit stays compressible
            X = X * np.concatenate([Wb[0, 0], Wb[0, 0]])
        else:
            W = np.concatenate([Wb, Wb], axis=2)
        fit_w = fit_w * Wb
    data = X if W is None else W * X
    unit = pow2_unit(data)
    norm = float(np.linalg.norm(data / unit)) * unit
    if norm == 0:
        raise ValueError(
            f"frfs[{k}] is zero over the fit band once weighted (integrator removal, frequency "
            "weighting, entry weights): it carries nothing to fit; drop it or widen the band")
    return _SetTensor(X=X, W=W, fit_w=np.array(fit_w), norm=norm)


def _dominance_message(norms: np.ndarray, labels: Sequence[str]) -> str | None:
    if norms.size < 2:
        return None
    k = int(np.argmax(norms))
    others = np.delete(norms, k)
    ratio = float(norms[k] / np.median(others))
    if ratio <= DOMINANCE_RATIO:
        return None
    return (f"{labels[k]} dominates the common fit: its weighted norm over the band is "
            f"{ratio:.3g}x the median of the other sets' (> {DOMINANCE_RATIO:g}), so the other "
            "sets barely shape Ty, Tu; pass normalise_sets=True to give every set equal weight")


# -- result -------------------------------------------------------------------------------------
def _fmt_matrix(M: np.ndarray, indent: str = "    ") -> str:
    return "\n".join(indent + "[" + " ".join(f"{v:+.4f}" for v in row) + "]"
                     for row in np.atleast_2d(M))


def _jf(x: float) -> float | str:
    return float(x) if math.isfinite(x) else str(float(x))


@dataclass(frozen=True)
class SetDecoupling:
    """One static decoupling shared by several FRF sets (see :func:`decouple_sets`).

    Attributes
    ----------
    Ty : ndarray, shape (n_out, r)
        The common output-side factor (unit-norm columns, the usual convention).
    Tu : ndarray, shape (r, n_in)
        The common input-side factor (unit-norm rows).
    sets : tuple of Decoupling
        Per set, the common ``Ty``, ``Tu`` evaluated on that set: its SISO
        FRFs (``siso``, least squares on its full grid), its decoupled plant
        ``pinv(Ty) H_s pinv(Tu)``, its interaction summaries and warnings.
    labels : tuple of str
        A name per set.
    median, p90 : ndarray, shape (n_sets,)
        Per set, median and 90th percentile of ``rho(|E|)`` of the decoupled
        plant over the band.
    worst_set : int
        Index of the set with the largest median.
    rel_error : float
        Relative error of the stacked fit, weighted as fitted (for
        :func:`robust_decouple_sets` the root-mean-square of the sets'
        relative errors).
    set_norms : ndarray, shape (n_sets,)
        Weighted norm of each set's data over the band, before equalising.
    normalise_sets : bool
        Whether every set was scaled to unit weighted norm for the fit.
    method : str
        ``"sets"`` (:func:`decouple_sets`) or ``"robust_sets"``.
    options : dict
        Everything passed, for provenance.
    band : tuple of float or None
        Fit and evaluation band in Hz (edges inclusive); ``None``: every
        frequency of every set.
    core_consistency : float or None
        CORCONDIA of the stacked fit in per cent (``None``: not computed).
    n_iter : int or None
    converged : bool or None
        Solver iterations and convergence of the stacked fit.
    warnings : tuple of str
        Every warning text (each also issued as a ``DecouplingWarning``).
    notes : tuple of str
    """

    Ty: np.ndarray
    Tu: np.ndarray
    sets: tuple[Decoupling, ...] = field(repr=False)
    labels: tuple[str, ...]
    median: np.ndarray
    p90: np.ndarray
    worst_set: int
    rel_error: float
    set_norms: np.ndarray = field(repr=False)
    normalise_sets: bool
    method: str
    options: dict[str, Any] = field(repr=False)
    band: tuple[float, float] | None = None
    core_consistency: float | None = None
    n_iter: int | None = None
    converged: bool | None = None
    warnings: tuple[str, ...] = ()
    notes: tuple[str, ...] = ()

    @property
    def n_sets(self) -> int:
        """Number of sets."""
        return len(self.sets)

    @property
    def rank(self) -> int:
        """Number of decoupled channels ``r``."""
        return int(self.Ty.shape[1])

    @property
    def siso(self) -> tuple[np.ndarray, ...]:
        """Per set, the SISO FRFs ``(r, n_freq_s)`` on its own grid."""
        return tuple(d.siso for d in self.sets)

    @property
    def decoupled(self) -> tuple[FRF, ...]:
        """Per set, the decoupled plant ``pinv(Ty) H_s pinv(Tu)``."""
        return tuple(d.decoupled for d in self.sets)

    @property
    def frfs(self) -> tuple[FRF, ...]:
        """The sets that were decoupled."""
        return tuple(d.frf for d in self.sets)

    @property
    def worst_median(self) -> float:
        """The worst set's median of ``rho(|E|)`` over the band."""
        return float(self.median[self.worst_set])

    @property
    def median_of_sets(self) -> float:
        """The median over the sets of their medians of ``rho(|E|)``."""
        return float(np.median(self.median))

    def summary(self) -> str:
        """A readable report: transforms, and a line per set."""
        band = "all frequencies" if self.band is None else f"{self.band[0]:g}-{self.band[1]:g} Hz"
        d0 = self.sets[0]
        lines = [
            f"SetDecoupling ({self.method}): {self.n_sets} sets of {d0.frf.n_out} outputs x "
            f"{d0.frf.n_in} inputs -> {self.rank} channels, band {band}",
            f"  relative error of the common fit: {self.rel_error:.3e}"
            + ("" if not self.normalise_sets else " (every set at unit weighted norm)"),
            f"  cond(Ty) = {d0.diagnostics.cond_Ty:.3g}, cond(Tu) = {d0.diagnostics.cond_Tu:.3g}",
        ]
        if self.core_consistency is not None:
            lines.append(f"  core consistency: {self.core_consistency:.2f} %")
        if self.n_iter is not None:
            lines.append(f"  solver: {self.n_iter} iterations, converged: {self.converged}")
        lines.append(f"  worst set: {self.labels[self.worst_set]} (median rho(|E|) "
                     f"{self.worst_median:.4g}); median over sets {self.median_of_sets:.4g}")
        width = max(len("set"), *(len(x) for x in self.labels))
        lines.append(f"  {'set':<{width}}  {'n_freq':>6}  {'rel err':>9}  {'raw med':>8}  "
                     f"{'med':>8}  {'p90':>8}")
        for k, d in enumerate(self.sets):
            before = d.diagnostics.interaction_before
            raw = "-" if before is None else f"{before.stats['interaction_bound'].median:.4g}"
            mark = "  <- worst" if k == self.worst_set else ""
            lines.append(f"  {self.labels[k]:<{width}}  {d.frf.n_freq:>6}  {d.rel_error:>9.3e}  "
                         f"{raw:>8}  {self.median[k]:>8.4g}  {self.p90[k]:>8.4g}{mark}")
        lines += ["  Ty =", _fmt_matrix(self.Ty), "  Tu =", _fmt_matrix(self.Tu)]
        lines += [f"  note: {n}" for n in self.notes]
        lines += [f"  WARNING: {w}" for w in self.warnings]
        return "\n".join(lines)

    def __str__(self) -> str:
        return self.summary()

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable dictionary (the transforms and the per-set statistics)."""
        from .. import __version__

        return {
            "format": "frfdecouple-sets/1", "version": __version__, "method": self.method,
            "rank": self.rank, "Ty": self.Ty.tolist(), "Tu": self.Tu.tolist(),
            "band": None if self.band is None else [float(self.band[0]), float(self.band[1])],
            "labels": list(self.labels), "worst_set": int(self.worst_set),
            "median": [_jf(x) for x in self.median], "p90": [_jf(x) for x in self.p90],
            "rel_error": _jf(self.rel_error), "set_norms": [_jf(x) for x in self.set_norms],
            "normalise_sets": self.normalise_sets,
            "options": {k: (v if isinstance(v, (str, int, float, bool, type(None))) else repr(v))
                        for k, v in self.options.items()},
            "warnings": list(self.warnings), "notes": list(self.notes),
        }

    def save(self, path: str | os.PathLike[str], *, force: bool = True) -> None:
        """Write :meth:`to_dict` as strict JSON, atomically."""
        from ..io._tables import write_json

        write_json(self.to_dict(), path, force=force)


def _assemble(frfs: Sequence[FRF], labels: tuple[str, ...], Ty: np.ndarray, Tu: np.ndarray, *,
              band: tuple[float, float] | None, method: str, options: dict[str, Any],
              fit_ws: Sequence[np.ndarray | None], rel_error: float | None,
              set_norms: np.ndarray,
              normalise_sets: bool, core_cc: float | None = None, n_iter: int | None = None,
              converged: bool | None = None, warnings_: Sequence[str] = (),
              notes: Sequence[str] = (), emit: bool = True) -> SetDecoupling:
    """Evaluate the common ``Ty``, ``Tu`` on every set and build the result."""
    per_set = []
    msgs = list(warnings_)
    for frf, lab, fw in zip(frfs, labels, fit_ws, strict=True):
        # each set alone may be rank deficient (channels proportional within it): the
        # uniqueness check belongs to the stacked channels below, not to each set
        d = build(frf, Ty, Tu, method=method, options=options, band=band, fit_weights=fw,
                  emit=False)
        per_set.append(d)
        msgs += [f"{lab}: {w}" for w in d.diagnostics.warnings if not w.startswith("ill-cond")]
    cond_msgs = [w for w in per_set[0].diagnostics.warnings if w.startswith("ill-cond")]
    msgs = cond_msgs + msgs
    stacked = []
    for d, fw in zip(per_set, fit_ws, strict=True):
        mask = np.ones(d.frf.n_freq, bool) if band is None else d.frf.band_mask(*band)
        sub = d.siso[:, mask]
        if fw is not None:
            unit = pow2_unit(fw)
            sub = sub * (np.sqrt(np.mean((fw / unit) ** 2, axis=(0, 1))) * unit)[None, :]
        unit = pow2_unit(sub)
        stacked.append(sub / unit)
    max_cos = channel_cosines(np.concatenate(stacked, axis=1))
    if max_cos is not None and max_cos > PROPORTIONAL_COS:
        msgs.append(
            f"two decoupled channels are nearly proportional over the band of every set "
            f"(|cos| = {max_cos:.4f} > {PROPORTIONAL_COS}): the common decomposition is close to "
            "non-unique; narrow the band or lower the rank")
    med = np.array([_bound(d).median for d in per_set])
    p90 = np.array([_bound(d).p90 for d in per_set])
    worst = int(np.argmax(np.where(np.isnan(med), -np.inf, med)))
    if rel_error is None:  # transforms not fitted to the stack: the sets' RMS relative error
        rel_error = float(np.sqrt(np.mean([d.rel_error ** 2 for d in per_set])))
    if emit:
        for m in msgs:
            warn(m, stacklevel=4)
    for a in (Ty, Tu, med, p90, set_norms):
        a.setflags(write=False)
    return SetDecoupling(
        Ty=Ty, Tu=Tu, sets=tuple(per_set), labels=labels, median=med, p90=p90, worst_set=worst,
        rel_error=float(rel_error), set_norms=set_norms, normalise_sets=normalise_sets,
        method=method, options=dict(options), band=band, core_consistency=core_cc,
        n_iter=n_iter, converged=converged, warnings=tuple(msgs), notes=tuple(notes))


def _bound(d: Decoupling) -> Any:
    after = d.diagnostics.interaction_after
    if after is None:  # pragma: no cover - build always summarises the r x r plant
        raise ValueError("no interaction summary of the decoupled plant")
    return after.stats["interaction_bound"]


# -- decouple_sets ------------------------------------------------------------------------------
def decouple_sets(
    frfs: Sequence[Any],
    rank: int | None = None,
    *,
    band: tuple[float, float] | None = None,
    integrator: int = 0,
    weighting: Butterworth | Callable[[np.ndarray], Any] | None = None,
    weights: Any = None,
    seed: int = 0,
    normalise_sets: bool = True,
    labels: Sequence[str] | None = None,
    method: str = "gn",
    max_iter: int = 500,
    tol: float = 1e-12,
    init: Any = "gevd",
) -> SetDecoupling:
    """One static decoupler for several FRF sets: a CPD of their stacked frequency rows.

    Sets ``H_s(f) ~ Ty diag(s_s(f)) Tu`` (operating points, payloads,
    temperatures, a fleet of nominally equal machines) that share ``Ty``
    and ``Tu`` form one tensor: each set is preprocessed as
    :func:`frfdecouple.decouple` preprocesses one FRF (band, integrator
    removal, frequency weighting, real and imaginary parts stacked), the sets'
    frequency rows are concatenated along the long mode, and one real
    rank-``r`` CPD is fitted. The sets' grids may differ. The common ``Ty``,
    ``Tu`` follow the usual normalisation (unit-norm columns and rows,
    channels matched to loops, signed).

    Parameters
    ----------
    frfs : sequence of FRF
        The sets, with the same inputs and outputs (counts and names).
    rank : int, optional
        Number of decoupled channels; default ``min(n_out, n_in)``.
    band : (float, float), optional
        Fit and evaluation band in Hz (edges inclusive), the same for every
        set; each set must have a frequency in it. Default every frequency.
    integrator : int
        Multiply every set by ``(j 2 pi f)^p`` before the fit.
    weighting : Butterworth or callable, optional
        Per-frequency weight ``f_hz -> weight``, applied to every set.
    weights : str or sequence of array_like, optional
        Residual weights per entry: a strategy name of
        :func:`frfdecouple.weighting_strategies` applied to each set, or one
        array per set, each shaped like that set's ``H``.
    seed : int
        Solver seed (deterministic per seed).
    normalise_sets : bool
        Scale every set to unit weighted norm over the band before stacking
        (default), so that each set counts equally whatever its units,
        magnitude or number of frequencies. Without it a set whose norm is
        more than ``DOMINANCE_RATIO`` times the median of the others'
        dominates the fit, which is warned about.
    labels : sequence of str, optional
        A name per set (default ``"set 1"``, ...).
    method : {"gn", "als"}
        CPD solver; ``max_iter``, ``tol`` its cap and tolerance.
    init : {"gevd", "svd", "random"} or (Ty, Tu)
        Solver start (see :func:`frfdecouple.cpd`); given transforms start the
        fit there (for example a weighted fit from the unweighted one).

    Returns
    -------
    SetDecoupling
        The common ``Ty``, ``Tu``; per set the SISO FRFs, the decoupled plant
        and the median and p90 of ``rho(|E|)`` over the band; the worst set.

    Raises
    ------
    ValueError
        For sets with different channel counts or names, a band outside a
        set, a set that is zero over the band, too few frequencies for the
        rank, or bad weights.
    TypeError
        For arguments of the wrong type.

    Notes
    -----
    A set alone may be rank deficient (for example when it excites only one
    channel's resonance and the other channels are proportional there): its
    own CPD is then not unique, while the stacked one is as soon as the
    sets together separate the channels.

    References
    ----------
    The stacked CPD extends the tensor decoupling of MIMO FRFs of the 2016
    IFAC SYSID paper (see ``METHOD.md``) to several data sets: coupled
    along the shared modes as in coupled matrix/tensor factorisation
    (Sorber, Van Barel, De Lathauwer, *Structured data fusion*, IEEE J. Sel.
    Topics Signal Process. 9(4), 2015), here simply by concatenation along
    the non-shared mode.

    Examples
    --------
    >>> import numpy as np
    >>> from frfdecouple import FRF, decouple_sets
    >>> Ty = np.array([[1.0, 0.3], [0.2, 1.0]]); Tu = np.array([[1.0, -0.4], [0.1, 1.0]])
    >>> def plant(f, f1, f2):
    ...     s = 2j * np.pi * f
    ...     S = np.stack([1 / (s**2 + 0.6 * w * s + w**2) for w in 2 * np.pi * np.array([f1, f2])])
    ...     return FRF(f, np.einsum("im,mf,mj->ijf", Ty, S, Tu, optimize=True))
    >>> a = plant(np.linspace(1, 50, 200), 5, 20)
    >>> b = plant(np.linspace(2, 80, 150), 8, 30)   # another operating point, another grid
    >>> r = decouple_sets([a, b])
    >>> r.n_sets, r.Ty.shape, bool(r.worst_median < 1e-8)
    (2, (2, 2), True)
    """
    sets, names = _coerce_sets(frfs, labels)
    rank = _check_rank(sets[0], rank)
    integrator = check_int(integrator, "integrator", minimum=-4, maximum=4)
    seed = check_int(seed, "seed", minimum=0)
    if not isinstance(normalise_sets, (bool, np.bool_)):
        raise TypeError(f"normalise_sets must be True or False, got {normalise_sets!r}")
    if weighting is not None and not callable(weighting):
        raise TypeError(
            f"weighting must be a Butterworth(...) or a callable f_hz -> weight, got "
            f"{type(weighting).__name__}")
    band = _set_bands(sets, band)
    entries = _entry_weights(sets, weights)
    tensors = [_set_tensor(frf, band, integrator, weighting, w, k)
               for k, (frf, w) in enumerate(zip(sets, entries, strict=True))]
    norms = np.array([t.norm for t in tensors])
    n_live = sum(int(np.count_nonzero(np.any(t.fit_w > 0, axis=(0, 1)))) for t in tensors)
    need = max(2, rank)
    if n_live < need:
        raise ValueError(
            f"the sets hold {n_live} frequencies with non-zero weight in the fit band; a "
            f"rank-{rank} fit needs at least {need}: widen the band or lower the rank")
    msgs = []
    if not normalise_sets:
        dom = _dominance_message(norms, names)
        if dom is not None:
            msgs.append(dom)
    scale = 1.0 / norms if normalise_sets else np.ones(len(sets))
    X = np.concatenate([t.X * c for t, c in zip(tensors, scale, strict=True)], axis=2)
    W = None
    if any(t.W is not None for t in tensors):
        W = np.concatenate([t.W if t.W is not None else np.ones(t.X.shape) for t in tensors],
                           axis=2)
    if not isinstance(init, str):
        try:
            Ty0, Tu0 = init
        except (TypeError, ValueError):
            raise TypeError("init must be 'gevd', 'svd', 'random' or a pair (Ty, Tu)") from None
        Ty0, Tu0 = as_float_array(Ty0, "init Ty"), as_float_array(Tu0, "init Tu")
        if Ty0.shape != (sets[0].n_out, rank) or Tu0.shape != (rank, sets[0].n_in):
            raise ValueError(
                f"init (Ty, Tu) must have shapes {(sets[0].n_out, rank)} and "
                f"{(rank, sets[0].n_in)}, got {Ty0.shape} and {Tu0.shape}")
        init = (Ty0, Tu0.T)
    res = cpd(X, rank, weights=W, seed=seed, method=method, max_iter=max_iter,  # type: ignore[arg-type]
              tol=tol, init=init)
    A, B, _ = res.factors
    Ty, Tu, _order = normalise(A, B.T)
    if not res.converged:
        msgs.append(
            f"the CPD of the stacked sets did not converge within {res.n_iter} iterations "
            f"(max_iter={max_iter}, tol={tol:g}); relative fit error {res.rel_error:.3g}")
    try:
        cc = core_consistency(X, res.factors) if W is None else None
    except np.linalg.LinAlgError:
        cc = None
    options = {
        "rank": rank, "band": band, "integrator": integrator,
        "weighting": None if weighting is None else repr(weighting),
        "weights": None if weights is None else (weights if isinstance(weights, str) else "arrays"),
        "seed": seed, "normalise_sets": bool(normalise_sets), "method": method,
        "max_iter": max_iter, "tol": tol,
    }
    notes = [f"{len(sets)} sets, {X.shape[2] // 2} stacked frequencies"]
    return _assemble(
        sets, names, Ty, Tu, band=band, method="sets", options=options,
        fit_ws=[t.fit_w for t in tensors], rel_error=res.rel_error, set_norms=norms,
        normalise_sets=bool(normalise_sets), core_cc=cc, n_iter=res.n_iter,
        converged=res.converged, warnings_=msgs, notes=notes)


# -- scoring transforms on every set ------------------------------------------------------------
def _set_scores(frfs: Sequence[FRF], Ty: np.ndarray, Tu: np.ndarray,
                band: tuple[float, float] | None, criterion: str) -> tuple[np.ndarray, np.ndarray]:
    """Per set, median and p90 of ``criterion`` on ``pinv(Ty) H_s pinv(Tu)`` over the band."""
    Py, Pu = np.linalg.pinv(Ty), np.linalg.pinv(Tu)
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
        """The worst set's median."""
        return float(np.max(self.median)) if np.all(np.isfinite(self.median)) else float("nan")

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
        widths = [max(len(h), *(len(x[i]) for x in rows if i < len(x)))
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
        index or a band outside a set. A method that fails on these data
        gives a row with its error instead.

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
    for m in methods:
        if m not in SET_METHODS:
            raise ValueError(f"unknown method {m!r}; choose from {list(SET_METHODS)}")
    opts = dict(decouple_options or {})
    if "band" in opts or "weights" in opts:
        raise ValueError("decouple_options must not hold band or weights (pass band= itself)")
    nom = sets[nominal]
    if at is None:
        at = _band_centre(nom, band)
    at = check_real(at, "at", nonnegative=True)
    rband = band if band is not None else (float(nom.freq[0]), float(nom.freq[-1]))
    seed = int(opts.get("seed", 0))
    robust_opts = {k: v for k, v in opts.items() if k != "seed"}

    def single(fn: Callable[[FRF], Decoupling]) -> Callable[[], list[tuple[Any, Any]]]:
        return lambda: [(d.Ty, d.Tu) for d in [fn(nom)]]

    runners: dict[str, Callable[[], list[tuple[Any, Any]]]] = {
        "sets": lambda: [(r.Ty, r.Tu) for r in [decouple_sets(sets, band=band, **opts)]],
        "robust_sets": lambda: [(r.best.Ty, r.best.Tu) for r in [robust_decouple_sets(
            sets, band=rband, nominal=nominal, criterion=criterion, seed=seed,
            decouple_options=robust_opts)]],
        "nominal": single(lambda h: decouple(h, band=band, **opts)),
        "nominal_robust": single(lambda h: robust_decouple(
            h, band=rband, criterion=criterion, seed=seed, decouple_options=robust_opts).best),
        "svd": single(lambda h: svd_decouple(h, at, band=band)),
        "static": single(lambda h: static_decouple(h, at, band=band)),
        "none": lambda: [_identity(nom)],
        "per_set": lambda: [(d.Ty, d.Tu) for d in (decouple(h, band=band, **opts) for h in sets)],
        "per_set_robust": lambda: [(d.Ty, d.Tu) for d in (robust_decouple(
            h, band=rband, criterion=criterion, seed=seed, decouple_options=robust_opts).best
            for h in sets)],
    }
    todo: list[tuple[str, Callable[[], list[tuple[Any, Any]]]]] = [(m, runners[m])
                                                                   for m in methods]
    def given(Ty: Any, Tu: Any) -> Callable[[], list[tuple[Any, Any]]]:
        return lambda: [(as_float_array(Ty, "Ty"), as_float_array(Tu, "Tu"))]

    for name, (Ty, Tu) in (transforms or {}).items():
        todo.append((str(name), given(Ty, Tu)))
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

    def __str__(self) -> str:
        return self.table() + "\n" + "\n".join(f"note: {n}" for n in self.best.notes)

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable dictionary of the search."""
        return {"criterion": self.criterion, "score": self.score, "chosen": self.chosen,
                "reference": self.reference, "band": [float(b) for b in self.band],
                "seconds": float(self.seconds), "best": self.best.to_dict(),
                "candidates": [c.to_dict() for c in self.candidates]}


def robust_decouple_sets(
    frfs: Sequence[Any],
    *,
    band: tuple[float, float],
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
       frequency nearest the band's geometric centre.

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
    band : (float, float)
        Fit and evaluation band in Hz (edges inclusive). Required.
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

    Returns
    -------
    RobustSetsResult
        ``best`` (a :class:`SetDecoupling`) and the candidate table.

    Raises
    ------
    ValueError
        For bad arguments (unknown criterion, score or strategy, mismatched
        sets, a band outside a set).

    References
    ----------
    The candidate search of :func:`frfdecouple.robust_decouple`, lifted to
    several sets with a worst-case score, as in robust (multi-model) static
    decoupling over operating points; the common fits follow
    :func:`decouple_sets` (see ``METHOD.md``).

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
        raise ValueError("band is required: pass the band (low, high) in Hz where decoupling "
                         "matters")
    lo, hi = _set_bands(sets, band) or band
    band = (float(lo), float(hi))
    max_cond = check_real(max_cond, "max_cond", positive=True)
    if max_cond < 1:
        raise ValueError(f"max_cond must be >= 1, got {max_cond:g}")
    seed = check_int(seed, "seed", minimum=0)
    opts = dict(decouple_options or {})
    bad = sorted(set(opts) - {"rank", "integrator", "weighting", "method", "max_iter", "tol"})
    if bad:
        raise ValueError(
            f"decouple_options may hold rank, integrator, weighting, method, max_iter, tol; got "
            f"{bad}")
    common = set.intersection(*(set(applicable_strategies(h)) for h in sets))
    if strategies is None:
        strats = tuple(s for s in STRATEGIES if s in common)
    else:
        strats = tuple(strategies)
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
            decouple_options=opts).best)))
    else:
        reference = "nominal/cpd"
    todo.append(("nominal/cpd", lambda: _pair(decouple(nom, band=band, seed=seed, **opts))))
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
    for name, run in todo:
        t0 = time.perf_counter()
        try:
            Ty, Tu = _quiet_call(run)
            med, p90 = _set_scores(sets, Ty, Tu, band, criterion)
        except (ValueError, np.linalg.LinAlgError) as exc:
            if name == reference:
                raise
            cands.append(SetCandidate(name, nan, nan, math.nan, math.nan, math.nan, math.nan,
                                      f"failed: {exc}", time.perf_counter() - t0))
            continue
        cy, cu = _unit_cond(Ty, 0), _unit_cond(Tu, 1)
        rejected = None
        if name not in ("identity", reference) and (cy > max_cond or cu > max_cond):
            rejected = f"cond > max_cond = {max_cond:g}"
        finite = med[np.isfinite(med)]
        worst = float(np.max(med)) if finite.size == med.size else math.inf
        mos = float(np.median(med)) if finite.size == med.size else math.inf
        cands.append(SetCandidate(name, med, p90, worst, mos, cy, cu, rejected,
                                  time.perf_counter() - t0, Ty=Ty, Tu=Tu))
    key = (lambda c: c.worst) if score == "worst" else (lambda c: c.median_of_sets)
    best = cands[0]
    for c in cands:
        if c.rejected is None and c.Ty is not None and (
                best.rejected is not None or key(c) < key(best) * (1 - 1e-9)):
            best = c
    ref = next(c for c in cands if c.name == reference)
    notes = [f"chosen: {best.name} ({score} set median {key(best):.4g}; the nominal set's "
             f"decoupler {reference}: {key(ref):.4g})"]
    if best.name == reference:
        notes.append("the nominal set's own decoupler is as good as any common candidate here")
    if best.Ty is None or best.Tu is None:  # pragma: no cover - the reference always ran
        raise ValueError("no candidate could be computed")
    # every candidate's transforms already follow the normalisation convention
    Ty, Tu = np.array(best.Ty), np.array(best.Tu)
    options = {"band": band, "criterion": criterion, "score": score, "nominal": nominal,
               "strategies": ",".join(strats), "max_cond": max_cond, "seed": seed,
               "classical": classical, "nominal_search": nominal_search,
               "chosen": best.name, **{k: (v if isinstance(v, (int, float, str)) else repr(v))
                                       for k, v in opts.items()}}
    result = _assemble(
        sets, names, Ty, Tu, band=band, method="robust_sets", options=options,
        fit_ws=[None] * len(sets), rel_error=None, set_norms=np.array(
            [float(np.linalg.norm(h.H[:, :, h.band_mask(*band)])) for h in sets]),
        normalise_sets=normalise_sets, notes=notes)
    return RobustSetsResult(best=result, candidates=tuple(cands), chosen=best.name,
                            reference=reference, criterion=criterion, score=score, band=band,
                            seconds=time.perf_counter() - t_start)


def _pair(d: Any) -> tuple[np.ndarray, np.ndarray]:
    return np.array(d.Ty, dtype=float), np.array(d.Tu, dtype=float)
