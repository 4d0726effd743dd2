"""The :class:`Decoupling` result, :func:`apply` and the normalisation convention."""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .._errors import as_float_array, check_finite, warn
from .._html import block, line_figure, matrix_table, table
from .._scaling import SAFE_EXP, pow2_equilibrate, pow2_unit
from .._version import __version__
from ..data import FRF, _check_band, _coerce_frf
from ..interaction import InteractionSummary, criterion_values
from ..interaction._measures import _summaries_ratio
from ..io import RESULT_FORMAT, jsonable, write_result
from ._units import _unit_scalings

__all__ = ["Decoupling", "Diagnostics", "apply", "normalise", "siso_least_squares",
           "COND_WARN", "PROPORTIONAL_COS"]

# ``_coerce_frf`` and ``_check_band`` live in ``data``; imported above, they also stay
# importable from here (their old home) for code in the layers above.

#: Condition number of ``Ty`` or ``Tu`` above which a warning is issued: the
#: transforms then amplify sensor noise or actuator effort by that factor.
COND_WARN = 100.0
#: Entries of ``H`` from which :func:`build` forms the decoupled plant in the memory a
#: caller gives up (``scratch``) rather than in a fresh stack: measured on this session's
#: machine, 32x32 x 10^4 (1e7 entries) 8 % faster, 16x16 x 3000 (7.7e5) 10 % and 8x8 x 2000
#: 10 % slower (there a fresh stack is cheap and the copies of the rows are not).
SCRATCH_MIN = 2**22
#: |cosine| between two recovered SISO channels (stacked real vectors over the
#: fit band) above which they are reported as nearly proportional.
PROPORTIONAL_COS = 0.99
#: Norm of a recovered SISO channel over the fit band, relative to the strongest, below which
#: it is reported as negligible: with unit-norm columns of ``Ty`` and rows of ``Tu`` it is the
#: channel's share of the plant, and one this small is at the rounding level of the fit (a
#: rank above the plant's: the extra channels come out near 1e-15).
NEGLIGIBLE_CHANNEL = 1e-10


def _fmt_matrix(M: np.ndarray, indent: str = "    ") -> str:
    rows = [" ".join(f"{v:+.4f}" for v in row) for row in np.atleast_2d(M)]
    return "\n".join(indent + "[" + r + "]" for r in rows)


@dataclass(frozen=True)
class Diagnostics:
    """Diagnostics of a decoupling.

    Attributes
    ----------
    cond_Ty, cond_Tu : float
        2-norm condition numbers of the transforms (how much the output and
        input transforms can amplify sensor noise and actuator effort).
    core_consistency : float or None
        CORCONDIA in per cent (100 for an exact trilinear structure); ``None``
        when no CPD was fitted.
    n_iter : int or None
        Solver iterations (``None`` without a solver).
    converged : bool or None
        Whether the solver met its tolerance (``None`` without a solver).
    max_channel_cosine : float or None
        Largest ``|cosine|`` between two recovered SISO channels (stacked real
        vectors) over the fit band, each frequency weighted as the fit
        weighted it (integrator removal, frequency weighting; the RMS of the
        entry weights); near 1: nearly proportional channels, an ill-posed
        decomposition.
    warnings : tuple of str
        Every warning text (each also issued as a ``DecouplingWarning``).
    interaction_before, interaction_after : InteractionSummary or None
        Interaction summary of the raw plant (square plants only, else
        ``None``) and of the ``r x r`` decoupled plant over the fit band.
    notes : tuple of str
        Further information (for example which candidate a search chose).
    history : tuple of float
        Solver objective history (relative error per iteration).
    """

    cond_Ty: float
    cond_Tu: float
    core_consistency: float | None = None
    n_iter: int | None = None
    converged: bool | None = None
    max_channel_cosine: float | None = None
    warnings: tuple[str, ...] = ()
    interaction_before: InteractionSummary | None = field(default=None, repr=False)
    interaction_after: InteractionSummary | None = field(default=None, repr=False)
    notes: tuple[str, ...] = ()
    history: tuple[float, ...] = field(default=(), repr=False)

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable dictionary (interaction summaries as their statistics)."""
        out: dict[str, Any] = {
            "cond_Ty": self.cond_Ty, "cond_Tu": self.cond_Tu,
            "core_consistency": self.core_consistency, "n_iter": self.n_iter,
            "converged": self.converged, "max_channel_cosine": self.max_channel_cosine,
            "warnings": list(self.warnings), "notes": list(self.notes),
        }
        for key in ("interaction_before", "interaction_after"):
            s = getattr(self, key)
            out[key] = None if s is None else s.to_dict()
        return out


@dataclass(frozen=True)
class Decoupling:
    """A static decoupling ``H(f) ~ Ty diag(siso(f)) Tu``.

    Attributes
    ----------
    Ty : ndarray, shape (n_out, r)
        Real output-side factor; the controller applies ``pinv(Ty)`` to the
        measured outputs.
    Tu : ndarray, shape (r, n_in)
        Real input-side factor; the controller applies ``pinv(Tu)`` to its
        outputs to obtain the actuator commands.
    siso : ndarray, shape (r, n_freq), complex
        Least-squares diagonal given ``Ty``, ``Tu`` on the full grid of
        ``frf``.
    decoupled : FRF
        ``pinv(Ty) H pinv(Tu)`` on the full grid, inputs/outputs named
        ``c1..cr``.
    rel_error : float
        Relative reconstruction error of ``H`` from ``Ty``, ``siso``, ``Tu``
        over the fit band, weighted as fitted; for a fit with per-entry
        ``weights``, the fit's own weighted error (``Ty``, ``Tu`` and the
        weighted least-squares diagonal of the band, where ``siso`` is the
        unweighted one).
    method : str
        ``"tensor"``, ``"svd"``, ``"static"``, ``"none"``, ``"user"``, ...
    options : dict
        Everything passed, for provenance.
    diagnostics : Diagnostics
    frf : FRF
        The FRF that was decoupled.
    band : tuple of float or None
        The fit / evaluation band in Hz (``None``: all frequencies).
    """

    Ty: np.ndarray
    Tu: np.ndarray
    siso: np.ndarray = field(repr=False)
    decoupled: FRF = field(repr=False)
    rel_error: float
    method: str
    options: dict[str, Any]
    diagnostics: Diagnostics
    frf: FRF = field(repr=False)
    band: tuple[float, float] | None = None

    @property
    def rank(self) -> int:
        """Number of decoupled channels ``r``."""
        return int(self.Ty.shape[1])

    @property
    def input_transform(self) -> np.ndarray:
        """``pinv(Tu)`` ``(n_in, r)``: decoupled controller outputs -> actuators (the
        inverse that forms :attr:`decoupled`, see :func:`transform_inverse`)."""
        return transform_inverse(self.Tu)

    @property
    def output_transform(self) -> np.ndarray:
        """``pinv(Ty)`` ``(r, n_out)``: sensors -> decoupled measurements (the inverse
        that forms :attr:`decoupled`, see :func:`transform_inverse`)."""
        return transform_inverse(self.Ty)

    def reconstruct(self) -> np.ndarray:
        """``Ty diag(siso) Tu`` on the full grid, shape ``(n_out, n_in, n_freq)``."""
        return reconstruct_stack(self.Ty, self.siso, self.Tu)

    def summary(self) -> str:
        """A readable multi-line report of the transforms and diagnostics."""
        d = self.diagnostics
        band = "all frequencies" if self.band is None else f"{self.band[0]:g}-{self.band[1]:g} Hz"
        lines = [
            f"Decoupling ({self.method}): {self.frf.n_out} outputs x {self.frf.n_in} inputs -> "
            f"{self.rank} channels, band {band}",
            f"  relative reconstruction error: {self.rel_error:.3e}",
            f"  cond(Ty) = {d.cond_Ty:.3g}, cond(Tu) = {d.cond_Tu:.3g}",
        ]
        if d.core_consistency is not None:
            lines.append(f"  core consistency: {d.core_consistency:.2f} %")
        if d.n_iter is not None:
            lines.append(f"  solver: {d.n_iter} iterations, converged: {d.converged}")
        if d.max_channel_cosine is not None:
            lines.append(f"  largest |cos| between SISO channels: {d.max_channel_cosine:.4f}")
        off = self.__dict__.get("_offdiagonal_ratio")  # computed with the result, or now
        if off is None:
            off = offdiagonal_ratio(self.decoupled.H)
        lines.append(f"  largest off-diagonal/diagonal ratio of the decoupled plant: {off:.3e}")
        if d.interaction_after is not None:
            a = d.interaction_after.stats["interaction_bound"]
            raw = ""
            if d.interaction_before is not None:
                b = d.interaction_before.stats["interaction_bound"]
                raw = f"raw {b.median:.3g} / {b.p90:.3g}, "
            lines.append(
                f"  rho(|E|) over the band, median / p90: {raw}decoupled {a.median:.3g} / "
                f"{a.p90:.3g}"
            )
        lines.append("  Ty =")
        lines.append(_fmt_matrix(self.Ty))
        lines.append("  Tu =")
        lines.append(_fmt_matrix(self.Tu))
        for note in d.notes:
            lines.append(f"  note: {note}")
        for w in d.warnings:
            lines.append(f"  WARNING: {w}")
        return "\n".join(lines)

    def __str__(self) -> str:
        return self.summary()

    def _repr_html_(self) -> str:
        """Notebook display: the diagnostics, ``Ty``, ``Tu`` and rho(|E|) against frequency."""
        return block(f"Decoupling ({self.method})", diagnostics_table(self),
                     matrix_table(self.Ty, self.frf.outputs, _channels(self.rank), "Ty"),
                     matrix_table(self.Tu, _channels(self.rank), self.frf.inputs, "Tu"),
                     rho_figure(self.frf, self.decoupled, self.band))

    def to_dict(self) -> dict[str, Any]:
        """The result format as a JSON-serialisable dictionary (what :meth:`save` writes).

        ``Ty``, ``Tu``, rank, ``rel_error``, method, options, diagnostics,
        band, the package version and the shape, frequency range and signal
        names of the FRF; non-finite floats as strings (``"inf"``).
        """
        return {
            "format": RESULT_FORMAT,
            "version": __version__,
            "method": self.method,
            "rank": self.rank,
            "Ty": self.Ty.tolist(),
            "Tu": self.Tu.tolist(),
            "rel_error": jsonable(float(self.rel_error)),
            "band": None if self.band is None else list(self.band),
            "options": jsonable(self.options),
            "diagnostics": jsonable(self.diagnostics.to_dict()),
            "frf": {
                "n_out": self.frf.n_out, "n_in": self.frf.n_in, "n_freq": self.frf.n_freq,
                "freq_min_hz": float(self.frf.freq[0]), "freq_max_hz": float(self.frf.freq[-1]),
                "inputs": list(self.frf.inputs), "outputs": list(self.frf.outputs),
            },
        }

    def save(self, path: str | os.PathLike[str], *, force: bool = True) -> None:
        """Write the result as JSON (``.json``) or NPZ (``.npz``: adds ``siso``, decoupled plant).

        The JSON result format is :meth:`to_dict` (see ``docs/formats.md``);
        the CLI writes the same format and :func:`frfdecouple.load_decoupling`
        reads it back. The write is atomic; ``force=False`` keeps an existing
        file.
        """
        arrays = {"Ty": self.Ty, "Tu": self.Tu, "siso": self.siso, "freq": self.frf.freq,
                  "decoupled": self.decoupled.H}
        write_result(self.to_dict(), path, arrays=arrays, force=force)


def _channels(r: int) -> list[str]:
    return [f"c{m + 1}" for m in range(r)]


def diagnostics_table(dec: Decoupling) -> str:
    """The HTML table of a decoupling's shape, error, conditioning and interaction."""
    d = dec.diagnostics
    band = "all frequencies" if dec.band is None else f"{dec.band[0]:g}-{dec.band[1]:g} Hz"
    rows: list[list[Any]] = [
        ["channels", f"{dec.frf.n_out} outputs x {dec.frf.n_in} inputs -> {dec.rank}"],
        ["band", band],
        ["relative reconstruction error", f"{dec.rel_error:.3e}"],
        ["cond(Ty), cond(Tu)", f"{d.cond_Ty:.3g}, {d.cond_Tu:.3g}"],
    ]
    if d.core_consistency is not None:
        rows.append(["core consistency", f"{d.core_consistency:.2f} %"])
    if d.n_iter is not None:
        rows.append(["solver", f"{d.n_iter} iterations, converged: {d.converged}"])
    for label, s in (("rho(|E|) raw, median / p90", d.interaction_before),
                     ("rho(|E|) decoupled, median / p90", d.interaction_after)):
        if s is not None:
            st = s.stats["interaction_bound"]
            rows.append([label, f"{st.median:.4g} / {st.p90:.4g}"])
    rows += [["note", n] for n in d.notes]
    rows += [["warning", w] for w in d.warnings]
    return table(rows, numeric_from=2)


def rho_figure(raw: FRF, decoupled: FRF, band: tuple[float, float] | None) -> str:
    """rho(|E|) against frequency of the decoupled plant (and the raw one when square)."""
    lines = {"decoupled": criterion_values(decoupled, "interaction_bound")}
    if raw.n_out == raw.n_in:
        lines = {"raw": criterion_values(raw, "interaction_bound"), **lines}
    lines = {k: v for k, v in lines.items() if np.any(np.isfinite(v) & (v > 0))}
    if not lines:
        return ""  # one channel, or an exactly diagonal plant: rho(|E|) = 0 everywhere
    return line_figure(decoupled.freq, lines, ylabel="rho(|E|)", band=band)


def offdiagonal_ratio(G: np.ndarray) -> float:
    """Largest ``|G_ij| / max(|G_ii|, |G_jj|)`` over ``i != j`` and all frequencies."""
    mag = np.abs(G)
    n_out, n_in = mag.shape[:2]
    r = min(n_out, n_in)
    idx = np.arange(r)
    if mag.size == 0:
        return 0.0
    if n_out == n_in and mag.ndim == 3 and bool(np.all(mag[idx, idx] > 0)):
        # every diagonal entry non-zero (the usual case): the same divisions, in place
        d = mag[idx, idx]  # (n, n_freq), a copy
        with np.errstate(over="ignore"):  # a ratio beyond the float64 range is inf
            mag /= np.maximum(d[:, None, :], d[None, :, :])
        mag[idx, idx] = 0.0
        return float(mag.max())
    d_out = np.zeros((n_out,) + mag.shape[2:])
    d_in = np.zeros((n_in,) + mag.shape[2:])
    d_out[:r] = d_in[:r] = mag[idx, idx]
    ref = np.maximum(d_out[:, None], d_in[None, :])  # all pairs at once
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        ratio = np.where(ref > 0, mag / ref, np.where(mag > 0, np.inf, 0.0))
    ratio[idx, idx] = 0.0
    return float(np.max(ratio))


def _as_real_pairs(H: np.ndarray) -> np.ndarray:
    """A complex ``(..., n_freq)`` array as float64 ``(..., 2 n_freq)`` (Re, Im interleaved).

    A view when ``H`` is C-contiguous complex128, else one copy: real matrices then act on
    real and imaginary parts in one real matrix product (half the flops of a complex one).
    """
    H = np.ascontiguousarray(H, dtype=np.complex128)
    return H.view(np.float64)


def _from_real_pairs(X: np.ndarray) -> np.ndarray:
    """Inverse of :func:`_as_real_pairs`."""
    return np.ascontiguousarray(X).view(np.complex128)


def _transform_operands(L: np.ndarray, H: np.ndarray, R: np.ndarray
                        ) -> tuple[np.ndarray, np.ndarray, int, int]:
    """The operands of ``L H R``'s two real products: ``H`` as real pairs ``(n_out, n_in,
    2 n_freq)`` (:func:`_as_real_pairs`), ``R^T`` C-contiguous, and the sizes ``a``, ``b``."""
    return _as_real_pairs(H), np.ascontiguousarray(R.T), L.shape[0], R.shape[1]


def transform_stack(L: np.ndarray, H: np.ndarray, R: np.ndarray, *,
                    magnitudes: np.ndarray | None = None,
                    scratch: np.ndarray | None = None) -> np.ndarray:
    """``L H(f) R`` for every frequency by two real matrix products over the whole stack.

    ``L`` ``(a, n_out)`` and ``R`` ``(n_in, b)`` real, ``H`` ``(n_out, n_in, n_freq)``
    complex; returns ``(a, b, n_freq)`` complex. ``O((a n_out n_in + a n_in b) n_freq)``,
    where a three-operand contraction costs ``O(a n_out n_in b n_freq)``.

    ``magnitudes``: an ``(a, b, n_freq)`` float64 array that receives ``np.abs`` of the
    result, each output row as soon as it is formed (while it is in cache: no second pass
    over the result from memory); the same values as ``np.abs`` of the returned stack.

    ``scratch``: a C-contiguous float64 array of exactly ``a n_in 2 n_freq`` entries that the
    caller gives up (for example a stacked tensor no longer needed, see :func:`build`), for
    ``b <= n_in``: the result is formed in its memory (and returned as a view of it) instead
    of in a newly allocated stack, whose page faults cost more on large plants than the
    products (measured on 32x32 x 10^4: a fresh 160 MB stack written took about 6 times as
    long as one already touched). ``L H`` then fills it, and each output row, formed in a
    buffer of one row, is copied over the rows of ``L H`` already used. The same BLAS
    products on the same operands either way (the same bits).
    """
    Hr, Rt, a, b = _transform_operands(L, H, R)
    n_out, n_in, width = Hr.shape
    if (scratch is not None and b <= n_in and scratch.dtype == np.float64
            and scratch.flags.c_contiguous and scratch.size == a * n_in * width):
        flat = scratch.reshape(-1)
        src = flat.reshape(a, n_in, width)
        np.matmul(L, Hr.reshape(n_out, -1), out=src.reshape(a, -1))
        row = np.empty((b, width))
        for m in range(a):  # row m of the result over rows <= m of L H: those are used
            np.matmul(Rt, src[m], out=row)
            if magnitudes is not None:
                np.abs(row.view(np.complex128), out=magnitudes[m])
            flat[m * b * width:(m + 1) * b * width].reshape(b, width)[...] = row
        return _from_real_pairs(flat[:a * b * width].reshape(a, b, width))
    if b == n_in:
        # b == n_in: T = L H sits one row down in a buffer of a + 1 rows, and output row m
        # is written over the slot of T's row m - 1 (already used): no copy of a row back,
        # and the result is the first a rows, C-contiguous. The same BLAS products as
        # forming T and each row apart (the same bits).
        out = np.empty((a + 1, n_in, width))
        np.matmul(L, Hr.reshape(n_out, -1), out=out[1:].reshape(a, -1))
        src = out[1:]
    else:
        src = (L @ Hr.reshape(n_out, -1)).reshape(a, n_in, -1)  # (a, n_in, 2 n_freq)
        out = np.empty((a, b, width))
    for m in range(a):  # a BLAS product per output row (a broadcast matmul is not)
        np.matmul(Rt, src[m], out=out[m])
        if magnitudes is not None:
            np.abs(out[m].view(np.complex128), out=magnitudes[m])
    return _from_real_pairs(out[:a])  # (a, b, 2 n_freq) -> complex


def transform_magnitudes(L: np.ndarray, H: np.ndarray, R: np.ndarray) -> np.ndarray:
    """``np.abs(transform_stack(L, H, R))``, ``(a, b, n_freq)`` float64, without the result.

    The same two real products as :func:`transform_stack` (``L H`` over the whole stack,
    then one product per output row), but each output row is formed in one reused buffer
    of one row and only its magnitudes are kept: the complex result (twice the memory of
    its magnitudes) is never written, nor read again for its magnitudes.
    For a caller that needs ``|L H R|`` alone, such as the robust search's scoring by
    ``rho(|E|)``: measured on 64x64 x 10^4, 0.36 s against 0.45 s for the plant and its
    magnitudes (one score 0.71 s -> 0.46 s); on 32x32 x 10^4 the same time. The scoring
    then holds ``L H`` and the magnitudes (1.5 times the plant's size) at most, where it
    held the plant, its magnitudes and the bounds' working copies together (the 64x64
    search's peak fell from 2.93 to 2.66 times the stacked tensor, with the release of its
    plant copies).
    The same values as ``np.abs`` of :func:`transform_stack`'s result (the same BLAS
    products on the same operands; ``np.abs`` of a value does not depend on where it sits).
    """
    Hr, Rt, a, b = _transform_operands(L, H, R)
    n_out, n_in, width = Hr.shape
    src = np.empty((a, n_in, width))
    np.matmul(L, Hr.reshape(n_out, -1), out=src.reshape(a, -1))
    row = np.empty((b, width))
    mag = np.empty((a, b, width // 2))
    for m in range(a):
        np.matmul(Rt, src[m], out=row)
        np.abs(row.view(np.complex128), out=mag[m])
    return mag


def khatri_rao_transforms(Ty: np.ndarray, Tu: np.ndarray) -> np.ndarray:
    """``M[(i, j), m] = Ty[i, m] Tu[m, j]``: ``vec(Ty diag(s) Tu) = M s``, ``(n_out n_in, r)``."""
    return (Ty[:, None, :] * Tu.T[None, :, :]).reshape(-1, Ty.shape[1])


def reconstruct_stack(Ty: np.ndarray, siso: np.ndarray, Tu: np.ndarray) -> np.ndarray:
    """``Ty diag(siso(f)) Tu`` for every frequency, ``(n_out, n_in, n_freq)``, one product."""
    M = khatri_rao_transforms(Ty, Tu)
    out = M @ _as_real_pairs(siso)  # (n_out n_in, 2 n_freq)
    return _from_real_pairs(out).reshape(Ty.shape[0], Tu.shape[1], -1)


def _residual_norm(H: np.ndarray, Ty: np.ndarray, siso: np.ndarray, Tu: np.ndarray) -> float:
    """``||H - Ty diag(siso) Tu||_F`` over all frequencies, one output row at a time.

    The residual of each row ``(n_in, n_freq)`` is formed, measured (:func:`_norm`) and
    dropped: no residual of the whole stack is held. The norms of the rows combine by
    their squares, the rows first brought to a common power-of-two scale (exact).
    """
    S = _as_real_pairs(siso)  # (r, 2 n_freq)
    norms = np.empty(H.shape[0])
    Hr = _as_real_pairs(H) if H.flags.c_contiguous else None
    for i in range(H.shape[0]):
        rec = (Ty[i][:, None] * Tu).T @ S  # (n_in, 2 n_freq): row i of the reconstruction
        hi = Hr[i] if Hr is not None else _as_real_pairs(H[i])
        np.subtract(hi, rec, out=rec)
        norms[i] = _norm(rec)
    unit = pow2_unit(norms)
    return float(np.linalg.norm(norms / unit)) * unit


def siso_least_squares(H: np.ndarray, Ty: np.ndarray, Tu: np.ndarray, *,
                       scale_columns: bool = False) -> np.ndarray:
    """Least-squares diagonal ``s(f) = argmin ||H(f) - Ty diag(s) Tu||_F`` per frequency.

    Returns ``(r, n_freq)`` complex: the minimum-norm solution ``pinv(M) vec(H(f))`` with
    ``M`` the Khatri-Rao product of the transforms, applied to all frequencies at once.
    ``scale_columns=True``: ``M``'s columns scaled to norms near 1 by exact powers of two
    first (:func:`pinv_columns_scaled`), for transforms whose channels differ in scale by
    many orders (the same solution for full column rank, without the pseudo-inverse's
    cut-off of the small columns).
    """
    # vec(Ty diag(s) Tu) = M s with M[(i, j), m] = Ty[i, m] Tu[m, j]
    M = khatri_rao_transforms(Ty, Tu)
    rhs = _as_real_pairs(H).reshape(M.shape[0], -1)
    P = pinv_columns_scaled(M) if scale_columns else np.linalg.pinv(M)
    return _from_real_pairs(P @ rhs)


def pinv_columns_scaled(M: np.ndarray) -> np.ndarray:
    """``pinv(M)`` computed as ``diag(c)^-1 pinv(M diag(c)^-1)`` with ``c`` the powers of two
    nearest the columns' largest entries (:func:`pow2_unit`: exact scalings, 1 for a zero
    column).

    For full column rank it is ``pinv(M)``; where the columns' norms span many orders (the
    design of transforms whose channels are in units far apart) ``np.linalg.pinv`` cuts the
    small columns off at ``1e-15`` of the largest singular value, or loses their digits,
    and the scaled form does not.
    """
    c = pow2_unit(M, axis=0)
    return np.asarray(np.linalg.pinv(M / c[None, :]) / c[:, None])


def normalise(Ty: np.ndarray, Tu: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Apply the documented normalisation convention.

    See [method, section 2](../../../docs/method.md#2-the-model).

    Every column of ``Ty`` and every row of ``Tu`` is scaled to unit Euclidean
    norm; channels are ordered so that decoupled channel ``m`` goes with the
    physical loop it most resembles (square: the assignment maximising
    ``sum_m |Ty[p(m), m]| |Tu[m, p(m)]|``; otherwise channels are assigned to
    outputs by ``|Ty|`` and to inputs by ``|Tu|``, see Notes); each channel is
    signed so that its matched entries of ``Ty`` and ``Tu`` are positive (a
    sign flip of either is absorbed by the SISO channel).

    Returns ``(Ty, Tu, order)`` where ``order[m]`` is the original index of
    the new channel ``m``.

    Notes
    -----
    For ``r`` channels and ``n_out x n_in`` data, channel ``m`` is matched to
    physical loop ``p(m)`` (an output index and an input index). In the square
    case both use the same index. When ``n_out != n_in`` the channel is
    matched to an output by ``|Ty|`` alone and to an input by ``|Tu|`` alone,
    each with its own assignment, and channels are ordered by their matched
    output.
    """
    Ty = np.array(Ty, dtype=float)
    Tu = np.array(Tu, dtype=float)
    # exact power-of-two scaling of each column / row first: the norms neither overflow
    # nor underflow whatever the units (a static decoupler's Tu is H_r in data units)
    Ty = Ty / pow2_unit(Ty, axis=0)[None, :]
    Tu = Tu / pow2_unit(Tu, axis=1)[:, None]
    ny = np.linalg.norm(Ty, axis=0)
    nu = np.linalg.norm(Tu, axis=1)
    ny[ny == 0] = 1.0
    nu[nu == 0] = 1.0
    Ty = Ty / ny
    Tu = Tu / nu[:, None]
    n_out, r = Ty.shape
    n_in = Tu.shape[1]
    from scipy.optimize import linear_sum_assignment  # imported here: CLI start-up

    if n_out == n_in:
        score = np.abs(Ty).T * np.abs(Tu)  # (r, n): channel m to loop p
        rows, cols = linear_sum_assignment(-score)
        out_idx = in_idx = cols[np.argsort(rows)]
    else:
        rows, cols = linear_sum_assignment(-np.abs(Ty).T)
        out_idx = cols[np.argsort(rows)]
        rows2, cols2 = linear_sum_assignment(-np.abs(Tu))
        in_idx = cols2[np.argsort(rows2)]
    # order channels by their matched output (then input) index
    order = np.lexsort((in_idx, out_idx))
    Ty = Ty[:, order]
    Tu = Tu[order, :]
    out_idx = out_idx[order]
    in_idx = in_idx[order]
    # a sign flip of a Ty column (or Tu row) is absorbed by the SISO channel
    for m in range(r):
        if Ty[out_idx[m], m] < 0:
            Ty[:, m] = -Ty[:, m]
        if Tu[m, in_idx[m]] < 0:
            Tu[m, :] = -Tu[m, :]
    return Ty, Tu, order


def _validate_transforms(frf: FRF, Ty: Any, Tu: Any) -> tuple[np.ndarray, np.ndarray]:
    Ty = as_float_array(Ty, "Ty")
    Tu = as_float_array(Tu, "Tu")
    if Ty.ndim != 2 or Tu.ndim != 2:
        raise ValueError(f"Ty and Tu must be 2-D, got shapes {Ty.shape} and {Tu.shape}")
    if Ty.shape[0] != frf.n_out:
        raise ValueError(f"Ty must have n_out = {frf.n_out} rows, got shape {Ty.shape}")
    if Tu.shape[1] != frf.n_in:
        raise ValueError(f"Tu must have n_in = {frf.n_in} columns, got shape {Tu.shape}")
    if Ty.shape[1] != Tu.shape[0]:
        raise ValueError(
            f"Ty has {Ty.shape[1]} columns but Tu has {Tu.shape[0]} rows; both must equal the "
            "number of decoupled channels r"
        )
    r = Ty.shape[1]
    if r > min(frf.n_out, frf.n_in):
        raise ValueError(
            f"Ty {Ty.shape} and Tu {Tu.shape} give r = {r} channels, more than "
            f"min(n_out, n_in) = {min(frf.n_out, frf.n_in)} for a {frf.n_out} x {frf.n_in} FRF: "
            "pinv(Ty) is then not a left inverse of Ty (or pinv(Tu) not a right inverse of "
            "Tu), so the decoupled plant pinv(Ty) H pinv(Tu) cannot be diagonal; use at most "
            "min(n_out, n_in) channels"
        )
    check_finite(Ty, "Ty")
    check_finite(Tu, "Tu")
    if not np.any(Ty) or not np.any(Tu):
        raise ValueError("Ty and Tu must not be all zero")
    return Ty, Tu


def _cond(M: np.ndarray) -> float:
    """``cond_2(M)``: the ratio of the extreme singular values, or, for a square ``M`` whose
    ratio exceeds :data:`INVERSE_COND` (inf included), ``||M||_2 ||M^-1||_2`` with the
    inverse taken in balanced units (:func:`_balanced_inverse`). An SVD resolves the
    smallest singular value only to ``eps`` times the largest, so a transform whose channels
    are in units 1e150 apart read ``cond = inf`` (and "actuator effort by up to infx")
    where its condition number is about 1e150. Ratios up to :data:`INVERSE_COND` keep their
    bits; a matrix singular in every units stays ``inf``."""
    s = np.linalg.svd(M, compute_uv=False)
    with np.errstate(over="ignore"):  # (a subnormal smallest: the ratio overflows to inf)
        c = float(s[0] / s[-1]) if s[-1] > 0 else float("inf")
    if not c > INVERSE_COND or M.shape[0] != M.shape[1] or not np.all(np.isfinite(M)):
        return c
    with np.errstate(over="ignore", invalid="ignore"):
        inv = _balanced_inverse(M)
        if inv is None or not np.all(np.isfinite(inv)):
            return c
        top = float(np.max(np.abs(inv)))
        exact = float(s[0]) * float(np.linalg.norm(inv / top, 2)) * top if top > 0 else c
    return exact if math.isfinite(exact) and exact > 0 else c


#: ``cond(T)`` of a square transform above which :func:`transform_inverse` inverts an exactly
#: rescaled copy instead of taking ``pinv(T)``: beyond ``1 / sqrt(eps)`` the SVD-based
#: pseudo-inverse has lost half the digits of a badly scaled ``T``, and beyond ``1e15`` it
#: drops singular values outright.
INVERSE_COND = 2.0**26
#: A square transform whose rows' or columns' largest entries spread over more than this
#: (three decades) is inverted rescaled by :func:`transform_inverse` whatever its
#: condition: its channels are in units apart, and below :data:`INVERSE_COND` its
#: pseudo-inverse is still only accurate to about ``cond * eps``. Measured: exact
#: kinematic transforms of a plant with outputs and inputs ``10^5.25`` apart (spread
#: ``2^15``, ``cond`` 1e5) gave a decoupled plant with ``rho(|E|)`` up to 7.8e-12 by
#: ``pinv``, 3.2e-14 rescaled; a fit of a plant with outputs ``10^6`` to ``10^7`` apart,
#: saved and loaded (or given to :func:`apply`), 1.4e-11 to 4.8e-11 instead of the fit's
#: 3e-14 to 3e-13. The transforms of every validation page spread over less (their bits
#: are kept).
INVERSE_SPREAD = 2.0**10


def transform_inverse(T: np.ndarray, cond: float | None = None) -> np.ndarray:
    """``pinv(T)`` of a transform, accurate also for a square ``T`` in units far apart.

    ``np.linalg.pinv(T)``, except for a square ``T`` whose condition number (``cond``, when
    known) exceeds :data:`INVERSE_COND`, or whose rows' or columns' largest entries spread
    over more than :data:`INVERSE_SPREAD`, but which is regular once its rows, then its
    columns, are scaled by powers of two to largest entries near 1 (``D1 T D2``, exact):
    then ``D2 inv(D1 T D2) D1``, its inverse to rounding. A kinematic ``Tu`` whose inputs are
    in units 1e12 apart (``cond`` about 1e12) otherwise gave a decoupled plant with
    ``rho(|E|)`` of 1 instead of 0, the pseudo-inverse having dropped or blurred its small
    singular values. Transforms of ordinary condition (every result of the validation
    pages) keep ``pinv`` and its bits; a ``T`` singular in any units too. The rule reads
    ``T`` alone, so a fit, its saved and loaded result and :func:`apply` of its transforms
    invert them alike.
    """
    if T.shape[0] != T.shape[1]:
        return np.linalg.pinv(T)
    rows_first = pow2_equilibrate(T)  # rows, then columns
    _, r, u = rows_first
    if not (max(_spread(r), _spread(u)) > INVERSE_SPREAD
            or (_svd_cond(T) if cond is None else cond) > INVERSE_COND):
        return np.linalg.pinv(T)
    with np.errstate(over="ignore", invalid="ignore"):
        inv = _balanced_inverse(T, rows_first)
    if inv is None:
        return np.linalg.pinv(T)  # singular in these units too
    if not np.all(np.isfinite(inv)):
        # a channel in units near the smallest floats (1e-310): its inverse's entries lie
        # beyond the float range (an overflow RuntimeWarning, then NaN in the decoupled plant)
        raise ValueError(
            f"the inverse of a {T.shape[0]} x {T.shape[0]} transform leaves the float range "
            f"(the power-of-two scalings that balance its rows and columns span "
            f"{max(_spread(r), _spread(u)):.3g}: channels in units that far apart); rescale "
            "the channels to comparable units")
    return inv


def _svd_cond(M: np.ndarray) -> float:
    """The ratio of the extreme singular values of ``M`` (inf for a zero smallest)."""
    s = np.linalg.svd(M, compute_uv=False)
    with np.errstate(over="ignore"):
        return float(s[0] / s[-1]) if s[-1] > 0 else float("inf")


def _balanced_inverse(T: np.ndarray,
                      rows_first: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
                      ) -> np.ndarray | None:
    """``D2 inv(D1 T D2) D1`` of a square ``T``, ``D1 T D2`` scaled by powers of two to
    largest entries near 1 (rows first, or columns first where that conditions it better),
    or ``None`` where ``T`` is singular in those units too (:func:`transform_inverse`).
    ``rows_first``: ``pow2_equilibrate(T)`` where the caller has it already."""
    Te, r, u = pow2_equilibrate(T) if rows_first is None else rows_first
    s = np.linalg.svd(Te, compute_uv=False)
    if not s[-1] > INVERSE_COND ** -1 * s[0]:
        # the rows' scaling first can hide columns in units apart (columns 1e50 smaller
        # than another, each with one entry on a row that another column dominates: scaled
        # by rows, that row's entries went to 1 and the columns' others stayed 1e-50, a
        # matrix singular to rounding); the columns first, then the rows, the better kept
        Te2, r2, u2 = pow2_equilibrate(T, columns_first=True)
        s2 = np.linalg.svd(Te2, compute_uv=False)
        if s2[-1] * s[0] > s[-1] * s2[0]:  # a smaller condition number (NaN: not taken)
            Te, s, r, u = Te2, s2, r2, u2
    if not s[-1] > Te.shape[0] * np.finfo(float).eps * s[0]:
        return None  # singular in these units too
    return np.asarray(np.linalg.inv(Te) / u[:, None] / r[None, :])


def _spread(scales: np.ndarray) -> float:
    """Largest over smallest of :func:`~frfdecouple._scaling.pow2_unit` scalings (positive)."""
    return float(scales.max() / scales.min())


def balanced(H: np.ndarray, units: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
    """``diag(d_out) H diag(d_in)`` of a stack ``(n_out, n_in, n_freq)`` for the power-of-two
    scalings ``units = (d_out, d_in)`` of a plant in units far apart (exact)."""
    return H * units[0][:, None, None] * units[1][None, :, None]


def _balanced_conds(Ty: np.ndarray, Tu: np.ndarray,
                    units: tuple[np.ndarray, np.ndarray]) -> tuple[float, float]:
    """``cond`` of ``diag(d_out) Ty`` and ``Tu diag(d_in)`` with unit-norm columns (rows): the
    conditioning of transforms in the units that balance the plant's channels, where each
    channel's scale is a unit, not a direction."""
    Y = units[0][:, None] * Ty
    U = Tu * units[1][None, :]
    Y = Y / pow2_unit(Y, axis=0)[None, :]
    U = U / pow2_unit(U, axis=1)[:, None]
    return (_cond(Y / np.linalg.norm(Y, axis=0)[None, :]),
            _cond(U / np.linalg.norm(U, axis=1)[:, None]))


def conditioning_message(Ty: np.ndarray, Tu: np.ndarray, cond_y: float, cond_u: float,
                         channel_units: tuple[np.ndarray, np.ndarray] | None, *,
                         tail: str = "") -> str | None:
    """The warning on ill-conditioned transforms (``cond`` above :data:`COND_WARN`), or
    ``None``; for transforms of a plant fitted balanced (``channel_units``) judged in the
    balanced units (:func:`_balanced_conds`), where units alone do not count. ``tail``
    ends the noise-amplification sentence."""
    if channel_units is not None:
        bal_y, bal_u = _balanced_conds(Ty, Tu, channel_units)
        if not (bal_y > COND_WARN or bal_u > COND_WARN):
            return None
        return (f"ill-conditioned transforms: in units that balance the channels cond(Ty) = "
                f"{bal_y:.3g}, cond(Tu) = {bal_u:.3g} (> {COND_WARN:g}; in the data's units "
                f"{cond_y:.3g} and {cond_u:.3g}); pinv(Ty) can amplify sensor noise by up to "
                f"{bal_y:.3g}x and pinv(Tu) actuator effort by up to {bal_u:.3g}x{tail}, each "
                "sensor and actuator in those units")
    if not (cond_y > COND_WARN or cond_u > COND_WARN):
        return None
    return (f"ill-conditioned transforms: cond(Ty) = {cond_y:.3g}, cond(Tu) = {cond_u:.3g} "
            f"(> {COND_WARN:g}); pinv(Ty) can amplify sensor noise by up to {cond_y:.3g}x and "
            f"pinv(Tu) actuator effort by up to {cond_u:.3g}x{tail}")


def _norm(a: np.ndarray) -> float:
    """Frobenius norm, exact power-of-two scaling first (no under/overflow of the squares).

    The scaling is exact, so the norm of the scaled data times the unit is the plain norm
    whenever the squares of the largest entries are normal numbers (entries whose squares
    underflow lie far below the last bit of the sum either way): for a largest magnitude in
    ``[2^-250, 2^250]`` the plain norm is returned (no scaled copy); outside, the scaled
    one. The magnitude is read from the real and imaginary parts (no complex moduli).
    """
    a = np.asarray(a)
    if a.size == 0:
        return 0.0
    # the plain norm first: within these limits the largest magnitude (of a real or
    # imaginary part) lies in the safe range, top <= norm <= top sqrt(2 size), which is
    # the condition for the plain norm below
    with np.errstate(over="ignore", under="ignore"):  # then scaled below
        plain = float(np.linalg.norm(a))
    if _SAFE_LOW * math.sqrt(2.0 * a.size) <= plain <= _SAFE_HIGH:
        return plain
    x = a.view(np.float64) if a.dtype == np.complex128 and a.flags.c_contiguous else a
    top = float(max(np.max(x), -np.min(x))) if not np.iscomplexobj(x) else float(np.max(np.abs(x)))
    if _SAFE_LOW <= top <= _SAFE_HIGH:
        return plain
    unit = pow2_unit(x)
    return float(np.linalg.norm(a if unit == 1.0 else a / unit)) * unit


#: Largest magnitudes for which :func:`_norm` needs no scaling.
_SAFE_LOW, _SAFE_HIGH = 2.0**-SAFE_EXP, 2.0**SAFE_EXP


def _cosine_matrix(siso: np.ndarray) -> np.ndarray:
    """|cosines| between the channels as stacked real vectors, zero diagonal, in [0, 1]."""
    # real and imaginary parts side by side (a view of complex128 data): the same entries as
    # the stacked vectors, so the same norms and inner products up to the order of the sums
    V = _as_real_pairs(siso) if np.iscomplexobj(siso) else np.asarray(siso, dtype=float)
    V = V / pow2_unit(V, axis=1)[:, None]  # exact: each row at magnitude ~1 whatever its units
    n = np.linalg.norm(V, axis=1)
    n[n == 0] = 1.0
    V = V / n[:, None]
    G = np.minimum(np.abs(V @ V.T), 1.0)  # rounding can exceed 1 by an ulp
    np.fill_diagonal(G, 0.0)
    return G


def negligible_channels(siso: np.ndarray, scale: np.ndarray | None = None
                        ) -> tuple[list[int], float] | None:
    """The channels whose norm over the band is below :data:`NEGLIGIBLE_CHANNEL` times the
    strongest one's (indices, and the largest such ratio), else ``None`` (also for ``r = 1``
    or an all-zero band). ``siso`` ``(r, n_band)`` as fitted; ``scale`` ``(r,)``: positive
    factors of the channels' norms (the units they are compared in), default ones."""
    if siso.shape[0] < 2:
        return None
    V = _as_real_pairs(siso) if np.iscomplexobj(siso) else np.asarray(siso, dtype=float)
    V = V / pow2_unit(V)  # exact: the squares neither overflow nor underflow
    n = np.linalg.norm(V, axis=1)
    if scale is not None:
        n = n * (scale / pow2_unit(scale))
    top = float(n.max())
    if not top > 0:
        return None
    weak = np.flatnonzero(n < NEGLIGIBLE_CHANNEL * top)
    if not weak.size:
        return None
    return [int(m) for m in weak], float(n[weak].max() / top)


def channel_cosines(siso: np.ndarray) -> float | None:
    """Largest |cosine| between two SISO channels as stacked real vectors (None for r=1)."""
    if siso.shape[0] < 2:
        return None
    return float(_cosine_matrix(siso).max())


def _frequency_weight(fit_weights: np.ndarray) -> np.ndarray:
    """One weight per frequency from the fit's residual weights ``(n_out, n_in, n_band)``.

    The RMS over the entries: exactly the per-frequency weight (integrator
    removal, weighting) when no entry weights were used.
    """
    fw = np.asarray(fit_weights, dtype=float)
    unit = pow2_unit(fw)
    return np.sqrt(np.mean((fw / unit) ** 2, axis=(0, 1))) * unit


def _band_mask(frf: FRF, band: tuple[float, float] | None) -> np.ndarray:
    if band is None:
        return np.ones(frf.n_freq, dtype=bool)
    return frf.band_mask(band[0], band[1])


def build(
    frf: FRF,
    Ty: np.ndarray,
    Tu: np.ndarray,
    *,
    method: str,
    options: dict[str, Any],
    band: tuple[float, float] | None = None,
    fit_weights: np.ndarray | None = None,
    core_consistency: float | None = None,
    n_iter: int | None = None,
    converged: bool | None = None,
    history: tuple[float, ...] = (),
    extra_warnings: tuple[str, ...] = (),
    notes: tuple[str, ...] = (),
    check_proportional: bool = False,
    emit: bool = True,
    siso: np.ndarray | None = None,
    rel_error: float | None = None,
    scratch: np.ndarray | None = None,
    channel_units: tuple[np.ndarray, np.ndarray] | None = None,
) -> Decoupling:
    """Assemble a :class:`Decoupling` from transforms (shared by every decoupler).

    ``fit_weights`` (shape of ``frf.H`` restricted to the band) are the
    residual weights the fit used; ``rel_error`` is weighted by them. A caller that
    already holds the least-squares diagonal ``siso`` (``(r, n_freq)`` complex, on the full
    grid) and the relative error over the band weighted as fitted (``rel_error``) passes
    them: they are not computed again (``siso`` alone: ``rel_error`` is computed from it).

    ``scratch``: a C-contiguous float64 array the caller gives up, of ``r n_in 2 n_freq``
    entries (the stacked tensor of a fit of all of a square plant's frequencies, once its
    core consistency is taken): the decoupled plant of a large plant (:data:`SCRATCH_MIN`
    entries of ``H`` or more) is formed in its memory (:func:`transform_stack`), not in a
    newly allocated stack. Ignored when of another size. The same bits either way.

    ``channel_units``: the scalings ``(d_out, d_in)`` of a plant fitted balanced (channels in
    units far apart, see :func:`frfdecouple.decoupling._units._unit_scalings`): ``siso``
    (when not given) is solved in the balanced units, and the conditioning and the
    negligible channels are judged in the balanced units (``|s_m| |d_out Ty_m| |Tu_m d_in|``
    for a channel), not in the data's, where units alone set them apart.
    """
    if siso is None and channel_units is not None:
        # the least-squares diagonal solved in the balanced units (in the data's, the
        # Khatri-Rao columns of the transforms are nearly parallel and the solve loses the
        # small channels): D_out Ty diag(s) Tu D_in ~ D_out H D_in
        d_out, d_in = channel_units
        siso = siso_least_squares(balanced(frf.H, channel_units), d_out[:, None] * Ty,
                                  Tu * d_in[None, :], scale_columns=True)
    elif siso is None:
        siso = siso_least_squares(frf.H, Ty, Tu)
    names = tuple(f"c{m + 1}" for m in range(Ty.shape[1]))
    mask = _band_mask(frf, band)
    full = bool(mask.all())
    r = Ty.shape[1]
    # |decoupled plant| for its interaction summary over the whole grid below, formed row
    # by row with the plant (while each row is in cache)
    dec_mag = np.empty((r, r, frf.n_freq)) if full else None
    if frf.H.size < SCRATCH_MIN:
        scratch = None  # a small plant: a fresh stack is cheap, the rows' copies are not
    cond_y, cond_u = _cond(Ty), _cond(Tu)
    dec_H = transform_stack(transform_inverse(Ty, cond_y), frf.H,
                            transform_inverse(Tu, cond_u), magnitudes=dec_mag, scratch=scratch)
    del scratch  # its memory is the decoupled plant's now (or unused)
    # checked data times real matrices: no copy, no second validation
    decoupled = FRF._trusted(frf.freq, dec_H, inputs=names, outputs=names)
    Hb = frf.H if full else frf.H[:, :, mask]
    if rel_error is not None:
        rel = float(rel_error)
    elif fit_weights is None:
        denom = _norm(Hb)
        rel = _residual_norm(Hb, Ty, siso if full else siso[:, mask], Tu) / denom \
            if denom > 0 else float("inf")
    else:
        resid = reconstruct_stack(Ty, siso if full else siso[:, mask], Tu)
        np.subtract(Hb, resid, out=resid)  # H - reconstruction, in place of the reconstruction
        resid = resid * fit_weights
        Hb = Hb * fit_weights
        denom = _norm(Hb)
        rel = _norm(resid) / denom if denom > 0 else float("inf")
    msgs = list(extra_warnings)
    # proportionality is judged on the channels as fitted: weighted per frequency
    # (integrator removal, weighting), which decides whether the fit is unique
    sub = siso if full else siso[:, mask]
    if fit_weights is not None:
        sub = sub * _frequency_weight(fit_weights)[None, :]
    max_cos = channel_cosines(sub) if check_proportional else None
    if max_cos is not None and max_cos > PROPORTIONAL_COS:
        G = _cosine_matrix(sub)
        i, j = np.unravel_index(np.argmax(G), G.shape)
        msgs.append(
            f"decoupled channels c{min(i, j) + 1} and c{max(i, j) + 1} are nearly proportional "
            f"over the fit band (|cos| = {max_cos:.4f} > {PROPORTIONAL_COS}); the decomposition "
            "is close to non-unique and Ty, Tu may be poorly determined: narrow the band to where "
            "their dynamics differ, or lower the rank"
        )
    unit_scale = None if channel_units is None else (  # the channels' norms in balanced units
        np.linalg.norm(channel_units[0][:, None] * Ty, axis=0)
        * np.linalg.norm(Tu * channel_units[1][None, :], axis=1))
    weak = negligible_channels(sub, unit_scale) if check_proportional else None
    if weak is not None:
        idx, ratio = weak
        names_w = ", ".join(f"c{m + 1}" for m in idx)
        msgs.append(
            f"decoupled channel(s) {names_w} are negligible over the fit band (at most "
            f"{ratio:.2g} of the strongest channel's norm): the data hold fewer than {r} "
            f"channels, so the fit is not unique and the decoupled plant need not be diagonal; "
            f"lower the rank to {r - len(idx)}"
        )
    cond_msg = conditioning_message(Ty, Tu, cond_y, cond_u, channel_units,
                                    tail=" relative to the best-conditioned direction")
    if cond_msg is not None:
        msgs.append(cond_msg)
    before = after = None
    # the decoupled plant is always r x r; the raw plant only when it is square. The
    # largest off-diagonal ratio that summary() reports comes from the same magnitudes.
    ib = None if band is None else _check_band(frf, band)
    square = frf.n_out == frf.n_in
    got = _summaries_ratio([decoupled, frf] if square else [decoupled], ib,
                           ratio=[True, False] if square else [True],
                           mags=[dec_mag, None] if square else [dec_mag])
    del dec_mag
    after, off = got[0]
    if square:
        before = got[1][0]
        b = before.stats["interaction_bound"].median
        a = after.stats["interaction_bound"].median
        if np.isfinite(b) and (not np.isfinite(a) or a > b * (1 + 1e-9) + 1e-12):
            msgs.append(
                f"the decoupled plant is less diagonally dominant than the raw plant over the "
                f"band: median rho(|E|) {a:.3g} after vs {b:.3g} before; keep the identity or "
                "try robust_decouple()"
            )
    if emit:
        for m in msgs:
            warn(m, stacklevel=4)
    diag = Diagnostics(
        cond_Ty=cond_y, cond_Tu=cond_u, core_consistency=core_consistency, n_iter=n_iter,
        converged=converged, max_channel_cosine=max_cos, warnings=tuple(msgs),
        interaction_before=before, interaction_after=after, notes=tuple(notes),
        history=tuple(float(h) for h in history),
    )
    Ty = np.array(Ty, dtype=float)
    Tu = np.array(Tu, dtype=float)
    for arr in (Ty, Tu, siso):
        arr.setflags(write=False)
    dec = Decoupling(
        Ty=Ty, Tu=Tu, siso=siso, decoupled=decoupled, rel_error=rel, method=method,
        options=dict(options), diagnostics=diag, frf=frf, band=band,
    )
    if off is not None:  # a cache of a function of the (read-only) decoupled plant
        object.__setattr__(dec, "_offdiagonal_ratio", off)
    return dec


def apply(frf: FRF, Ty: Any, Tu: Any, *, band: tuple[float, float] | None = None,
          method: str = "user") -> Decoupling:
    """Evaluate given transforms: the :class:`Decoupling` for ``H ~ Ty diag(s) Tu``.

    Parameters
    ----------
    frf : FRF
    Ty : array_like, shape (n_out, r)
    Tu : array_like, shape (r, n_in)
        Real transforms, for example a kinematic (Jacobian) decoupling. The
        decoupled plant is ``pinv(Ty) H pinv(Tu)``; ``r <= min(n_out, n_in)``
        (with more channels ``pinv(Ty)`` is not a left inverse of ``Ty``, or
        ``pinv(Tu)`` not a right inverse of ``Tu``, and the decoupled plant
        cannot be diagonal: refused).
    band : (float, float), optional
        Band (Hz, edges inclusive) over which ``rel_error`` and the
        interaction summaries are evaluated; default all frequencies.
    method : str
        Label stored in the result.

    Returns
    -------
    Decoupling
        Solver diagnostics (iterations, convergence, core consistency) are
        ``None``.

    Raises
    ------
    ValueError
        For transforms of the wrong shape, not finite, or with more channels than
        ``min(n_out, n_in)``, and an invalid band.
    TypeError
        For ``frf`` that is not an FRF (or python-control FRD).

    Notes
    -----
    For a plant whose channels are in units far apart (the test of
    :func:`~frfdecouple.decouple`), the least-squares diagonal is solved and the
    conditioning judged in the balanced units, as for a fit: the same result as the
    fit's for its own transforms.

    Examples
    --------
    >>> import numpy as np
    >>> from frfdecouple import FRF, apply
    >>> f = np.linspace(1.0, 10.0, 20)
    >>> H = np.zeros((2, 2, 20), complex); H[0, 0] = 1 / (1 + 1j * f); H[1, 1] = 2.0
    >>> d = apply(FRF(f, H), np.eye(2), np.eye(2))
    >>> float(d.rel_error)
    0.0
    """
    if not isinstance(frf, FRF):
        frf = _coerce_frf(frf)
    Ty, Tu = _validate_transforms(frf, Ty, Tu)
    if band is not None:
        band = _check_band(frf, band)
    return build(frf, Ty, Tu, method=method, options={"method": method, "band": band},
                 band=band, channel_units=_unit_scalings(frf, band))

