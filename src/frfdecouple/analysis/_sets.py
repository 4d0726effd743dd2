"""One static decoupler for many FRF sets (operating points, payloads, a fleet).

Sets ``H_s(f) ~ Ty diag(s_s(f)) Tu`` that share ``Ty`` and ``Tu`` stack
along the frequency mode into one CPD (their grids may differ): see
[method, section 10](../../../docs/method.md#10-many-sets).
"""

from __future__ import annotations

import math
import os
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .._errors import as_float_array, check_finite, check_int, warn
from .._scaling import pow2_unit

# -- names of other layers, in one place (issue 11 moves some of them) ---------------------
from ..data import FRF, _check_band, _coerce_frf
from ..decoupling._result import (
    PROPORTIONAL_COS,
    Decoupling,
    _norm,
    balanced,
    build,
    channel_cosines,
    normalise,
)
from ..decoupling._units import _unit_notes, unit_probe, unit_scalings_of
from ..preprocessing._strategies import STRATEGIES, applicable_strategies, strategy_weights
from ..preprocessing._weighting import (
    Butterworth,
    frequency_weight,
    integrator_factor,
    stack_real_imag,
)
from ..solver._cpd import cpd
from ..solver._diagnostics import core_consistency

__all__ = ["decouple_sets", "SetDecoupling", "DOMINANCE_RATIO"]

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
        if isinstance(labels, (str, bytes)) or not isinstance(labels, Sequence):
            raise TypeError(f"labels must be a sequence of names (one per set), got {labels!r}")
        names = tuple(str(x) for x in labels)
        if len(names) != len(items):
            raise ValueError(
                f"labels must have {len(items)} entries (one per set), got {len(names)}")
        dup = sorted(x for x, n in Counter(names).items() if n > 1)
        if dup:
            # the per-set columns of the tables and CSV files are named by them
            raise ValueError(f"labels must be distinct (they name the per-set columns), got "
                             f"{dup} more than once")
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
    norm = _norm(X if W is None else W * X)
    if norm == 0:
        raise ValueError(
            f"frfs[{k}] is zero over the fit band once weighted (integrator removal, frequency "
            "weighting, entry weights): it carries nothing to fit; drop it or widen the band")
    return _SetTensor(X=X, W=W, fit_w=np.array(fit_w), norm=norm)


def sets_unit_scalings(sets: Sequence[FRF], band: tuple[float, float] | None
                       ) -> tuple[np.ndarray, np.ndarray] | None:
    """:func:`frfdecouple.decoupling._units.unit_scalings_of` the sets (the same channels),
    from the :func:`~frfdecouple.decoupling._units.unit_probe` of each set's band."""
    return unit_scalings_of([unit_probe(frf, band) for frf in sets])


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


def _json_option(v: Any) -> Any:
    if isinstance(v, (tuple, list)):
        return [_json_option(x) for x in v]
    if isinstance(v, float):
        return _jf(v)
    if isinstance(v, (str, int, bool, type(None))):
        return v
    return repr(v)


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
        from .._version import __version__

        return {
            "format": "frfdecouple-sets/1", "version": __version__, "method": self.method,
            "rank": self.rank, "Ty": self.Ty.tolist(), "Tu": self.Tu.tolist(),
            "band": None if self.band is None else [float(self.band[0]), float(self.band[1])],
            "labels": list(self.labels), "worst_set": int(self.worst_set),
            "median": [_jf(x) for x in self.median], "p90": [_jf(x) for x in self.p90],
            "rel_error": _jf(self.rel_error), "set_norms": [_jf(x) for x in self.set_norms],
            "normalise_sets": self.normalise_sets,
            "options": {k: _json_option(v) for k, v in self.options.items()},
            "warnings": list(self.warnings), "notes": list(self.notes),
            # the signal names (every set has the same channels), as a result file holds them
            "frf": {"inputs": list(self.sets[0].frf.inputs),
                    "outputs": list(self.sets[0].frf.outputs)},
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
              notes: Sequence[str] = (), emit: bool = True,
              channel_units: tuple[np.ndarray, np.ndarray] | None = None) -> SetDecoupling:
    """Evaluate the common ``Ty``, ``Tu`` on every set and build the result
    (``channel_units``: the scalings of a fit of the sets balanced, see :func:`build`)."""
    per_set = []
    msgs = list(warnings_)
    for frf, lab, fw in zip(frfs, labels, fit_ws, strict=True):
        # each set alone may be rank deficient (channels proportional within it): the
        # uniqueness check belongs to the stacked channels below, not to each set
        d = build(frf, Ty, Tu, method=method, options=options, band=band, fit_weights=fw,
                  emit=False, channel_units=channel_units)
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
        CPD solver (see :func:`frfdecouple.cpd`).
    max_iter, tol
        Solver iteration cap and tolerance.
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
    IFAC SYSID paper (see
    [method, section 10](../../../docs/method.md#10-many-sets)) to several data sets: coupled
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
    # channels in units far apart (the same units in every set): the sets are fitted
    # balanced by exact powers of two, as decouple fits one plant (see its Notes)
    units = sets_unit_scalings(sets, band) if all(t.W is None for t in tensors) else None
    if units is None:
        fit_norms = norms
    else:
        tensors = [_SetTensor(X=X, W=None, fit_w=t.fit_w, norm=_norm(X))
                   for t in tensors for X in (balanced(t.X, units),)]
        fit_norms = np.array([t.norm for t in tensors])
    scale = 1.0 / fit_norms if normalise_sets else np.ones(len(sets))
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
        check_finite(Ty0, "init Ty")
        check_finite(Tu0, "init Tu")
        for zero, what in ((~np.any(Ty0, axis=0), "column"), (~np.any(Tu0, axis=1), "row")):
            if zero.any():
                raise ValueError(
                    f"init {'Ty' if what == 'column' else 'Tu'} has an all-zero {what} "
                    f"{int(np.argmax(zero))}: a zero start is a stationary point of the fit; "
                    "give a non-zero start or init='gevd'")
        if Ty0.shape != (sets[0].n_out, rank) or Tu0.shape != (rank, sets[0].n_in):
            raise ValueError(
                f"init (Ty, Tu) must have shapes {(sets[0].n_out, rank)} and "
                f"{(rank, sets[0].n_in)}, got {Ty0.shape} and {Tu0.shape}")
        init = ((Ty0, Tu0.T) if units is None
                else (units[0][:, None] * Ty0, (Tu0 * units[1][None, :]).T))
    res = cpd(X, rank, weights=W, seed=seed, method=method, max_iter=max_iter,  # type: ignore[arg-type]
              tol=tol, init=init)
    A, B, _ = res.factors
    if units is not None:  # H ~ diag(d_out)^-1 A diag(c) B^T diag(d_in)^-1
        A, B = A / units[0][:, None], B / units[1][:, None]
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
    notes = [f"{len(sets)} sets, {X.shape[2] // 2} stacked frequencies", *_unit_notes(units)]
    return _assemble(
        sets, names, Ty, Tu, band=band, method="sets", options=options,
        fit_ws=[t.fit_w for t in tensors],
        # fitted balanced: the sets' RMS relative error in the data's units
        rel_error=res.rel_error if units is None else None, set_norms=norms,
        normalise_sets=bool(normalise_sets), core_cc=cc, n_iter=res.n_iter,
        converged=res.converged, warnings_=msgs, notes=notes, channel_units=units)
