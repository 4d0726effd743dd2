"""Block-diagonal decoupling ``H(f) ~ Ty blockdiag(S_1(f), ..., S_n(f)) Tu``.

See [method, section 9](../../../docs/method.md#9-block-decoupling): the model,
its uniqueness and the normalisation convention implemented here.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .._errors import check_int, warn
from .._scaling import pow2_unit, pow2_unit_outside
from .._version import __version__
from ..data._frf import FRF
from ..interaction._blocks import block_interaction_bound, check_blocks, offblock_energy
from ..interaction._measures import _quantile
from ..io._block_results import BLOCK_RESULT_FORMAT, read_block_result, write_block_result
from ..io._tables import jsonable
from ..preprocessing._weighting import (
    Butterworth,
    frequency_weight,
    integrator_factor,
    stack_real_imag,
)
from ..solver._btd import btd
from ._result import (
    NEGLIGIBLE_CHANNEL,
    _check_band,
    _coerce_frf,
    _cond,
    _frequency_weight,
    _validate_transforms,
    balanced,
    conditioning_message,
    pinv_columns_scaled,
    transform_inverse,
    transform_stack,
)
from ._tensor import _entry_weights
from ._units import _unit_notes, _unit_scalings

__all__ = ["BlockDecoupling", "BlockDiagnostics", "decouple_blocks", "block_least_squares",
           "build_blocks", "normalise_blocks", "apply_blocks", "load_block_decoupling",
           "LoadedBlockDecoupling"]

log = logging.getLogger("frfdecouple.decoupling")


def _fmt_matrix(M: np.ndarray, indent: str = "    ") -> str:
    return "\n".join(indent + "[" + " ".join(f"{v:+.4f}" for v in row) + "]"
                     for row in np.atleast_2d(M))


@dataclass(frozen=True)
class BlockDiagnostics:
    """Diagnostics of a block decoupling.

    Attributes
    ----------
    cond_Ty, cond_Tu : float
        2-norm condition numbers of the transforms.
    n_iter : int or None
        Solver iterations (``None`` without a solver).
    converged : bool or None
        Whether the solver met its tolerance.
    init : str or None
        The start the solver kept (``"gevd"``, ``"cpd"``, ``"given"``;
        ``"gevd-data"`` for a weighted fit, see :func:`frfdecouple.btd`).
    block_interaction : (float, float)
        Median and 90th percentile over the band of the block Perron root
        :func:`frfdecouple.block_interaction_bound` of the decoupled plant.
    offblock_energy : (float, float)
        Median and 90th percentile of :func:`frfdecouple.offblock_energy`.
    within_block_interaction : float
        Median of ``rho(|E|)`` of the decoupled plant taken as diagonal (the
        coupling left inside the blocks, for the MIMO controllers to handle).
    warnings : tuple of str
        Every warning text (each also issued as a ``DecouplingWarning``).
    notes : tuple of str
        Further information.
    history : tuple of float
        Solver relative error per iteration.
    """

    cond_Ty: float
    cond_Tu: float
    n_iter: int | None
    converged: bool | None
    init: str | None
    block_interaction: tuple[float, float]
    offblock_energy: tuple[float, float]
    within_block_interaction: float
    warnings: tuple[str, ...] = ()
    notes: tuple[str, ...] = ()
    history: tuple[float, ...] = field(default=(), repr=False)

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable dictionary."""
        return {
            "cond_Ty": self.cond_Ty, "cond_Tu": self.cond_Tu, "n_iter": self.n_iter,
            "converged": self.converged, "init": self.init,
            "block_interaction": list(self.block_interaction),
            "offblock_energy": list(self.offblock_energy),
            "within_block_interaction": self.within_block_interaction,
            "warnings": list(self.warnings), "notes": list(self.notes),
        }


@dataclass(frozen=True)
class BlockDecoupling:
    """A static block decoupling ``H(f) ~ Ty blockdiag(S_1(f), ..., S_n(f)) Tu``.

    Attributes
    ----------
    Ty : ndarray, shape (n_out, r)
        Real output-side factor, ``r = sum(blocks)``; the columns of each
        block are orthonormal (the convention, see :func:`decouple_blocks`).
    Tu : ndarray, shape (r, n_in)
        Real input-side factor; the rows of each block are orthonormal.
    blocks : tuple of int
        Block sizes ``L_k`` in the order of the channels ``c1..cr``.
    block_frfs : tuple of FRF
        ``S_k``, one ``(L_k, L_k)`` FRF per block on the full grid: the
        least-squares block diagonal given ``Ty``, ``Tu``. Where the model
        fits exactly (or ``Ty``, ``Tu`` are orthogonal), the diagonal blocks of
        ``decoupled``; otherwise they differ, the residual being measured
        through ``Ty`` and ``Tu`` (square invertible transforms, 1% noise: by
        about 0.3% of the block). A MIMO controller is designed on each.
    decoupled : FRF
        ``pinv(Ty) H pinv(Tu)`` on the full grid, channels ``c1..cr``.
    rel_error : float
        Relative reconstruction error of ``H`` from ``Ty``, the blocks and
        ``Tu`` over the band, weighted as fitted.
    method : str
        ``"btd"`` (fitted) or ``"user"`` (given transforms).
    options : dict
        Everything passed, for provenance.
    diagnostics : BlockDiagnostics
    frf : FRF
        The FRF that was decoupled.
    band : tuple of float or None
        The fit / evaluation band in Hz.
    """

    Ty: np.ndarray
    Tu: np.ndarray
    blocks: tuple[int, ...]
    block_frfs: tuple[FRF, ...] = field(repr=False)
    decoupled: FRF = field(repr=False)
    rel_error: float
    method: str
    options: dict[str, Any]
    diagnostics: BlockDiagnostics
    frf: FRF = field(repr=False)
    band: tuple[float, float] | None = None

    @property
    def rank(self) -> int:
        """Number of decoupled channels ``r = sum(blocks)``."""
        return int(self.Ty.shape[1])

    @property
    def slices(self) -> tuple[slice, ...]:
        """The channel range of each block."""
        out, c = [], 0
        for L in self.blocks:
            out.append(slice(c, c + L))
            c += L
        return tuple(out)

    @property
    def input_transform(self) -> np.ndarray:
        """``pinv(Tu)`` ``(n_in, r)``: decoupled controller outputs -> actuators (the inverse
        that forms :attr:`decoupled`, see :func:`block_inverses`)."""
        return block_inverses(self.Ty, self.Tu, _unit_scalings(self.frf, self.band))[1]

    @property
    def output_transform(self) -> np.ndarray:
        """``pinv(Ty)`` ``(r, n_out)``: sensors -> decoupled measurements (the inverse that
        forms :attr:`decoupled`, see :func:`block_inverses`)."""
        return block_inverses(self.Ty, self.Tu, _unit_scalings(self.frf, self.band))[0]

    def reconstruct(self) -> np.ndarray:
        """``Ty blockdiag(S_k) Tu`` on the full grid, shape ``(n_out, n_in, n_freq)``."""
        out = np.zeros(self.frf.H.shape, dtype=complex)
        for s, S in zip(self.slices, self.block_frfs, strict=True):
            out += np.einsum("ia,abf,bj->ijf", self.Ty[:, s], S.H, self.Tu[s], optimize=True)
        return out

    def summary(self) -> str:
        """A readable multi-line report of the blocks, transforms and diagnostics."""
        d = self.diagnostics
        band = "all frequencies" if self.band is None else f"{self.band[0]:g}-{self.band[1]:g} Hz"
        names = self.decoupled.outputs
        groups = ", ".join("(" + " ".join(names[s]) + ")" for s in self.slices)
        lines = [
            f"Block decoupling ({self.method}): {self.frf.n_out} outputs x {self.frf.n_in} "
            f"inputs -> blocks {self.blocks} {groups}, band {band}",
            f"  relative reconstruction error: {self.rel_error:.3e}",
            f"  cond(Ty) = {d.cond_Ty:.3g}, cond(Tu) = {d.cond_Tu:.3g}",
        ]
        if d.n_iter is not None:
            lines.append(f"  solver: {d.n_iter} iterations (start {d.init}), converged: "
                         f"{d.converged}")
        lines.append(
            f"  block interaction rho(||E_ij||) over the band, median / p90: "
            f"{d.block_interaction[0]:.3g} / {d.block_interaction[1]:.3g}")
        lines.append(
            f"  off-block energy ratio, median / p90: {d.offblock_energy[0]:.3g} / "
            f"{d.offblock_energy[1]:.3g}")
        lines.append(f"  coupling left inside the blocks, median rho(|E|): "
                     f"{d.within_block_interaction:.3g}")
        lines += ["  Ty =", _fmt_matrix(self.Ty), "  Tu =", _fmt_matrix(self.Tu)]
        lines += [f"  note: {n}" for n in d.notes]
        lines += [f"  WARNING: {w}" for w in d.warnings]
        return "\n".join(lines)

    def __str__(self) -> str:
        return self.summary()

    def save(self, path: str | os.PathLike[str], *, force: bool = True) -> None:
        """Write the result as JSON (``.json``) or NPZ (``.npz``: adds ``freq`` and the
        decoupled plant ``decoupled``, as docs/formats.md says; not the block FRFs).

        The block result format (``frfdecouple-block-result/1``) holds ``Ty``,
        ``Tu``, the blocks, ``rel_error``, options, diagnostics, band and the
        package version; :func:`frfdecouple.load_block_decoupling` reads it.
        The write is atomic.
        """
        arrays = {"Ty": self.Ty, "Tu": self.Tu, "freq": self.frf.freq,
                  "decoupled": self.decoupled.H}
        write_block_result(self.to_dict(), path, arrays=arrays, force=force)

    def to_dict(self) -> dict[str, Any]:
        """The block result format as a JSON-serialisable dictionary."""
        return {
            "format": BLOCK_RESULT_FORMAT,
            "version": __version__,
            "method": self.method,
            "blocks": list(self.blocks),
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


# -- the pieces of the result --------------------------------------------------------------
def _bounds(blocks: Sequence[int]) -> list[slice]:
    out, c = [], 0
    for L in blocks:
        out.append(slice(c, c + L))
        c += L
    return out


def block_least_squares(H: np.ndarray, Ty: np.ndarray, Tu: np.ndarray,
                        blocks: Sequence[int], *, scale_columns: bool = False
                        ) -> list[np.ndarray]:
    """Least-squares blocks ``S_k(f) = argmin ||H(f) - sum_k Ty_k S_k(f) Tu_k||_F``.

    Returns one complex ``(L_k, L_k, n_freq)`` array per block. ``scale_columns``: the
    design's columns scaled by exact powers of two first (see
    :func:`._result.pinv_columns_scaled`), for transforms in units far apart.
    """
    sl = _bounds(blocks)
    M = np.concatenate([np.kron(Ty[:, s], Tu[s].T) for s in sl], axis=1)
    # the small design's pseudo-inverse once, then one product over the frequencies
    P = pinv_columns_scaled(M) if scale_columns else np.linalg.pinv(M)
    sol = P @ H.reshape(-1, H.shape[2])
    out, q = [], 0
    for L in blocks:
        out.append(np.asarray(sol[q:q + L * L], dtype=complex).reshape(L, L, -1))
        q += L * L
    return out


def _pair_rotation(S: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Rotations ``U``, ``V`` (2x2) maximising ``sum_f |(U^T S V)_11|^2 + |(U^T S V)_22|^2``.

    ``S`` is ``(2, 2, n)``. The objective is a quadratic form in ``u_p kron
    v_p``, so for a fixed angle on one side it is ``a + b cos 2t + c sin 2t``
    in the other, maximised exactly at ``t = atan2(c, b) / 2``: a coarse grid
    over both angles, then exact alternating maximisation from its best point.
    """
    s = S.reshape(4, -1)
    Gm = np.real(s @ s.conj().T)  # (4, 4)

    def energy(a: Any, b: Any) -> Any:
        ca, sa, cb, sb = np.cos(a), np.sin(a), np.cos(b), np.sin(b)
        w1 = np.stack([ca * cb, ca * sb, sa * cb, sa * sb], axis=-1)
        w2 = np.stack([sa * sb, -sa * cb, -ca * sb, ca * cb], axis=-1)
        return np.sum((w1 @ Gm) * w1, axis=-1) + np.sum((w2 @ Gm) * w2, axis=-1)

    def best_angle(f0: float, f45: float, f90: float) -> float:
        a0 = 0.5 * (f0 + f90)
        return 0.5 * float(np.arctan2(f45 - a0, f0 - a0))

    grid = np.linspace(0.0, np.pi, 24, endpoint=False)
    ga, gb = np.meshgrid(grid, grid, indexing="ij")
    e = energy(ga, gb)
    k = np.unravel_index(np.argmax(e), e.shape)
    a, b = float(grid[k[0]]), float(grid[k[1]])
    last = float(e[k])
    quarter = np.array([0.0, np.pi / 4, np.pi / 2])
    for _ in range(200):
        a = best_angle(*energy(quarter, b))
        b = best_angle(*energy(a, quarter))
        now = float(energy(a, b))
        if now - last <= 1e-15 * max(abs(now), 1e-300):
            break
        last = now

    def rot(t: float) -> np.ndarray:
        return np.array([[np.cos(t), -np.sin(t)], [np.sin(t), np.cos(t)]])

    return rot(a), rot(b), float(energy(a, b))


def _graded_pair_rotation(S: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """:func:`_pair_rotation` for a block of a plant in units far apart (``normalise_blocks``
    with ``rowwise``): the same objective and the same start, each rotation kept as its
    cosine and sine (:func:`_half_angle`) formed from the Gram matrix's entries.

    :func:`_pair_rotation` forms the two coefficients of ``a + b cos 2t + c sin 2t`` as
    differences of the energy at 0, 45 and 90 degrees, and returns an angle: for a block
    whose rows (or columns) lie ``g`` orders apart the optimum lies ``10^-g`` from a multiple
    of 90 degrees, and both the differences (which cancel) and the angle (near 90 degrees,
    resolved to ``1e-16``) lost it: a rotation by noise that mixed the large channel into
    the small one's direction. In units that balance the channels the block's two columns
    of ``Ty`` became nearly parallel and the decoupled plant lost its digits (``rel_error``
    0.94 for an exact plant with one output in units ``1e50`` apart).
    """
    s = S.reshape(4, -1)
    Gm = np.real(s @ s.conj().T)  # (4, 4)
    # the same form with the column index outer: the rotation of V for a fixed U
    perm = [0, 2, 1, 3]
    Gt = Gm[np.ix_(perm, perm)]

    def energies(ca: Any, sa: Any, cb: Any, sb: Any) -> Any:
        w1 = np.stack([ca * cb, ca * sb, sa * cb, sa * sb], axis=-1)
        w2 = np.stack([sa * sb, -sa * cb, -ca * sb, ca * cb], axis=-1)
        return np.sum((w1 @ Gm) * w1, axis=-1) + np.sum((w2 @ Gm) * w2, axis=-1)

    def energy(a: tuple[float, float], b: tuple[float, float]) -> float:
        return float(energies(a[0], a[1], b[0], b[1]))

    grid = np.linspace(0.0, np.pi, 24, endpoint=False)
    ga, gb = np.meshgrid(grid, grid, indexing="ij")
    e = energies(np.cos(ga), np.sin(ga), np.cos(gb), np.sin(gb))
    k = np.unravel_index(np.argmax(e), e.shape)
    a = (float(np.cos(grid[k[0]])), float(np.sin(grid[k[0]])))
    b = (float(np.cos(grid[k[1]])), float(np.sin(grid[k[1]])))
    last = float(e[k])
    for _ in range(200):
        a = _half_angle(Gm, b)
        b = _half_angle(Gt, a)
        now = energy(a, b)
        if now - last <= 1e-15 * max(abs(now), 1e-300):
            break
        last = now

    def rot(cs: tuple[float, float]) -> np.ndarray:
        return np.array([[cs[0], -cs[1]], [cs[1], cs[0]]])

    return rot(a), rot(b), energy(a, b)


def _half_angle(G: np.ndarray, other: tuple[float, float]) -> tuple[float, float]:
    """``(cos a, sin a)`` of the angle maximising ``w1' G w1 + w2' G w2`` with
    ``w1 = (cos a, sin a) kron x``, ``w2 = (-sin a, cos a) kron y``, ``x = (c, s)``,
    ``y = (-s, c)`` for ``other = (c, s)``.

    The objective is ``(P + Q) / 2 + h cos 2a + C sin 2a`` with ``h = (P - Q) / 2``,
    ``P = x'G11x + y'G22y``, ``Q = x'G22x + y'G11y`` and ``C = x'G12x - y'G12y`` (the 2x2
    blocks of ``G``): the cross term ``C`` is formed from ``G``'s own entries and keeps its
    digits however far apart the scales of the blocks lie, and the cosine and sine come
    from the half-angle formulas, the small one as ``C / (2 r)`` over the large one
    (``r = hypot(h, C)``): each to its own relative precision."""
    c, s = other
    x = np.array([c, s])
    y = np.array([-s, c])
    G11, G12, G22 = G[:2, :2], G[:2, 2:], G[2:, 2:]
    h = 0.5 * float(x @ G11 @ x + y @ G22 @ y - (x @ G22 @ x + y @ G11 @ y))
    C = float(x @ G12 @ x - y @ G12 @ y)
    r = float(np.hypot(h, C))
    if not r > 0.0:
        return (1.0, 0.0)
    if h >= 0.0:
        ca = float(np.sqrt(0.5 * (1.0 + h / r)))
        return (ca, C / (2.0 * r * ca))
    sa = float(np.copysign(np.sqrt(0.5 * (1.0 - h / r)), C))
    return (C / (2.0 * r * sa), sa)


def _diagonalising_rotation(S: np.ndarray, max_sweeps: int = 12, graded: bool = False
                            ) -> tuple[np.ndarray, np.ndarray]:
    """Orthogonal ``U``, ``V`` maximising the diagonal energy of ``U^T S(f) V`` over ``f``.

    Jacobi sweeps over the pairs of channels: the diagonal entries ``p``, ``q``
    of ``U^T S V`` depend only on the ``(p, q)`` sub-block, so each pair's
    optimum (:func:`_pair_rotation`) is exact coordinate ascent. ``graded``: each pair's
    rotation by :func:`_graded_pair_rotation` (a block of a plant in units far apart).
    """
    L = S.shape[0]
    U = np.eye(L)
    V = np.eye(L)
    if L == 1:
        return U, V
    cur = np.array(S)
    pair = _graded_pair_rotation if graded else _pair_rotation

    def diag_energy(T: np.ndarray) -> float:
        return float(sum(np.vdot(T[i, i], T[i, i]).real for i in range(L)))

    last = diag_energy(cur)
    for _ in range(max_sweeps):
        for p in range(L - 1):
            for q in range(p + 1, L):
                idx = [p, q]
                u, v, _ = pair(cur[np.ix_(idx, idx)])
                Up = np.eye(L)
                Vp = np.eye(L)
                Up[np.ix_(idx, idx)] = u
                Vp[np.ix_(idx, idx)] = v
                cur = np.einsum("ap,abf,bq->pqf", Up, cur, Vp, optimize=True)
                U = U @ Up
                V = V @ Vp
        now = diag_energy(cur)
        if now <= last * (1 + 1e-12):
            break
        last = now
    return U, V


def _in_safe_range(S: np.ndarray) -> np.ndarray:
    """``S`` itself when its largest magnitude lies in ``[2^-SAFE_EXP, 2^SAFE_EXP]``
    (:func:`frfdecouple._scaling.pow2_unit_outside`), else divided by the power of two
    nearest it (exact): the rotations depend on the block's shape, not on its scale, and a
    block of 1e300 (data in such units, or one corrupted sample) overflowed their energies
    into NaN transforms."""
    S = np.asarray(S)
    unit = pow2_unit_outside(float(np.max(np.abs(S))) if S.size else 0.0)
    return S if unit == 1.0 else S / unit


def _qr_rowwise(T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``T = Q R`` with ``R`` of the QR factorisation and ``Q = T R^-1`` row by row: each row of
    ``Q`` as accurate as the same row of ``T``, where Householder's ``Q`` is accurate relative
    to the largest rows only (rows in units far apart lose their digits). ``R`` with a zero
    diagonal entry: Householder's factors.

    Twice (``Q1 = T R^-1``, then ``Q = Q1 R2^-1`` with ``R2`` of ``Q1``, ``R = R2 R``): once,
    ``Q`` was orthonormal only to ``eps`` times the spread of ``T``'s rows (a block of ``Ty``
    with one output ``1e8`` larger than the others: ``Q'Q - I`` of ``1e-9``; ``1e15``:
    ``3e-3``; from ``1e30``: 1, columns not orthonormal at all), the error of ``R12`` (``eps``
    times the large row) left in the large row of the second column. ``Q1`` is orthonormal
    to that error, so ``R2`` is the identity to it: the second pass removes it (Gram-Schmidt
    twice) and changes the other rows of ``Q`` only in their last bits."""
    R = np.asarray(np.linalg.qr(T, mode="r"))
    if not np.all(np.abs(np.diag(R)) > 0):
        Qh, Rh = np.linalg.qr(T)
        return Qh, Rh
    from scipy.linalg import solve_triangular  # imported here: slow to import

    Q = solve_triangular(R, T.T, trans="T", lower=False).T  # T R^-1
    R2 = np.asarray(np.linalg.qr(Q, mode="r"))
    Q = solve_triangular(R2, Q.T, trans="T", lower=False).T
    return Q, R2 @ R


def normalise_blocks(Ty: np.ndarray, Tu: np.ndarray, blocks: Sequence[int],
                     S_fit: Sequence[np.ndarray], *, rowwise: bool = False
                     ) -> tuple[np.ndarray, np.ndarray, tuple[int, ...]]:
    """Apply the block convention (method section 9); returns ``(Ty, Tu, blocks)``.

    Per block: orthonormal columns of ``Ty_k`` and rows of ``Tu_k`` (QR of
    each side, the inverse factors absorbed by ``S_k``); then the orthogonal
    ``U``, ``V`` maximising the diagonal energy of ``U^T S_k V`` over the fit
    band (weighted as fitted; ``S_fit`` are the blocks of the fit) applied as
    ``Ty_k U``, ``V^T Tu_k``; channels inside a block by decreasing diagonal
    energy; each column of ``Ty`` and row of ``Tu`` signed so that its
    largest-magnitude entry is positive. Blocks keep the order of their sizes
    as given; blocks of equal size are ordered by the output with the largest
    row norm of ``Ty_k`` (then the input by ``Tu_k``). ``rowwise``: the orthonormal factors
    formed row by row (:func:`_qr_rowwise`), for transforms in units far apart.
    """
    Ty = np.array(Ty, dtype=float)
    Tu = np.array(Tu, dtype=float)
    sl = _bounds(blocks)
    keys = []
    for s, S in zip(sl, S_fit, strict=True):
        S = _in_safe_range(S)
        qr = _qr_rowwise if rowwise else np.linalg.qr
        Qy, Ry = qr(Ty[:, s])
        Qu, Ru = qr(Tu[s].T)
        # Ry S Ru^T, in the safe range too: the triangular factors carry the transforms' units
        # (a plant in units 1e200 apart: Ry of 1e200), whose squares overflowed in the
        # rotations' Gram matrix (RuntimeWarnings, inf energies); a power of two, exact
        Sk = _in_safe_range(np.einsum("pa,abf,qb->pqf", _in_safe_range(Ry), S,
                                      _in_safe_range(Ru), optimize=True))
        U, V = _diagonalising_rotation(Sk, graded=rowwise)
        Y = Qy @ U
        Z = (Qu @ V).T
        G = np.einsum("ap,abf,bq->pqf", U, Sk, V, optimize=True)
        energy = np.array([np.vdot(G[i, i], G[i, i]).real for i in range(G.shape[0])])
        order = np.argsort(-energy, kind="stable")
        Y = Y[:, order]
        Z = Z[order]
        for m in range(Y.shape[1]):
            if Y[np.argmax(np.abs(Y[:, m])), m] < 0:
                Y[:, m] = -Y[:, m]
            if Z[m, np.argmax(np.abs(Z[m]))] < 0:
                Z[m] = -Z[m]
        Ty[:, s] = Y
        Tu[s] = Z
        keys.append((int(np.argmax(np.linalg.norm(Y, axis=1))),
                     int(np.argmax(np.linalg.norm(Z, axis=0)))))
    idx = list(range(len(blocks)))
    # stable reorder of equal-size blocks only: positions of each size keep their sizes
    pos: dict[int, list[int]] = {}
    for k, L in enumerate(blocks):
        pos.setdefault(L, []).append(k)
    for ks in pos.values():
        ranked = sorted(ks, key=lambda k: keys[k])
        for dest, src in zip(ks, ranked, strict=True):
            idx[dest] = src
    Ty2 = np.concatenate([Ty[:, sl[k]] for k in idx], axis=1)
    Tu2 = np.concatenate([Tu[sl[k]] for k in idx], axis=0)
    return Ty2, Tu2, tuple(blocks[k] for k in idx)


def _norm(a: np.ndarray) -> float:
    unit = pow2_unit(a)
    return float(np.linalg.norm(a / unit)) * unit


def _stats(x: np.ndarray) -> tuple[float, float]:
    x = np.asarray(x, dtype=float)
    if x.size == 0:
        return (float("nan"), float("nan"))
    if not np.all(np.isfinite(x)):
        # inf where a diagonal block is singular: np.percentile's interpolation between two
        # infinite order statistics gave NaN with a RuntimeWarning (inf - inf)
        return (_quantile(x, 0.5), _quantile(x, 0.9))
    return (float(np.median(x)), float(np.percentile(x, 90)))


def _negligible_directions(Ty: np.ndarray, Tu: np.ndarray, S_band: Sequence[np.ndarray],
                           blocks: Sequence[int],
                           channel_units: tuple[np.ndarray, np.ndarray] | None) -> str | None:
    """The warning on blocks that carry fewer channels than their sizes over the band, or
    ``None``: the block term ``Ty_k S_k Tu_k`` (in the balanced units of a plant fitted
    balanced) has, unfolded along the outputs or along the inputs, singular values below
    :data:`~frfdecouple.decoupling._result.NEGLIGIBLE_CHANNEL` times the largest of any
    block. With every block of size 1 it is the diagonal decoupling's negligible channels.

    A rank-1 plant fitted with blocks (2, 1, 1) gave the blocks 2 and 3 zero and block 1 of
    rank 1, a block interaction of inf and not one warning, where :func:`decouple` says the
    data hold fewer channels than the rank."""
    Y = Ty if channel_units is None else channel_units[0][:, None] * Ty
    U = Tu if channel_units is None else Tu * channel_units[1][None, :]
    svs = []
    for s, Sk in zip(_bounds(blocks), S_band, strict=True):
        # each factor near magnitude 1 by an exact power of two, the units kept apart
        Ry = np.asarray(np.linalg.qr(Y[:, s], mode="r"))
        Ru = np.asarray(np.linalg.qr(U[s].T, mode="r"))
        units = [float(pow2_unit(a)) for a in (Ry, np.asarray(Sk), Ru)]
        core = np.einsum("pa,abf,qb->pqf", Ry / units[0], Sk / units[1], Ru / units[2],
                         optimize=True)  # Ry S Ru^T
        flat_out = core.reshape(core.shape[0], -1)
        flat_in = np.swapaxes(core, 0, 1).reshape(core.shape[1], -1)
        with np.errstate(divide="ignore"):  # log2 0 = -inf: a zero direction
            e = float(np.sum(np.log2(units)))  # exact: powers of two
            svs.append((np.log2(np.linalg.svd(flat_out, compute_uv=False)) + e,
                        np.log2(np.linalg.svd(flat_in, compute_uv=False)) + e))
    top = max(float(max(a.max(initial=-np.inf), b.max(initial=-np.inf))) for a, b in svs)
    if not np.isfinite(top):
        return None
    floor = top + float(np.log2(NEGLIGIBLE_CHANNEL))
    names, lost = [], 0
    for k, (a, b) in enumerate(svs):
        L = blocks[k]
        rank = min(int(np.sum(a >= floor)), int(np.sum(b >= floor)))
        if rank < L:
            names.append(f"block {k + 1} (size {L}) carries {rank}")
            lost += L - rank
    if not names:
        return None
    r = sum(blocks)
    return ("the blocks carry fewer channels than their sizes over the fit band ("
            + "; ".join(names) + f" above {NEGLIGIBLE_CHANNEL:g} of the strongest): the data "
            f"hold about {r - lost} of the {r} channels, so the fit is not unique and the "
            f"decoupled plant need not be block diagonal; use smaller or fewer blocks")


def block_inverses(Ty: np.ndarray, Tu: np.ndarray,
                   units: tuple[np.ndarray, np.ndarray] | None
                   ) -> tuple[np.ndarray, np.ndarray]:
    """``pinv(Ty)``, ``pinv(Tu)`` of block transforms, for a plant whose channels are in units
    far apart (``units``, the power-of-two scalings ``(d_out, d_in)`` of
    :func:`frfdecouple.decoupling._units._unit_scalings` of its data) taken in the units
    that balance them: ``inv(D_out Ty) D_out`` and ``D_in inv(Tu D_in)`` for a square
    transform (the same inverse, exactly: the scalings are powers of two), else
    :func:`._result.transform_inverse` (``units`` ``None``: its bits).

    The block convention gives each block orthonormal columns in the data's units: for a
    block that holds a channel ``10^15`` larger than another, one column lies along the
    large channel and the other along the small one, with entries ``10^-15`` on the large
    row that carry the small channel's direction. Those columns spread over no more than
    one binade, so the inverse of the transform alone (``pinv``) resolved those entries to
    ``eps`` absolutely and lost them: an exact plant fitted to ``rel_error`` 5.7e-15 showed
    off-block energies of 1.1 and a block interaction of inf. In the balanced units they
    are ordinary numbers.
    """
    if units is None:
        return transform_inverse(Ty), transform_inverse(Tu)
    d_out, d_in = units
    Py = (transform_inverse(d_out[:, None] * Ty) * d_out[None, :]
          if Ty.shape[0] == Ty.shape[1] else transform_inverse(Ty))
    Pu = (d_in[:, None] * transform_inverse(Tu * d_in[None, :])
          if Tu.shape[0] == Tu.shape[1] else transform_inverse(Tu))
    return Py, Pu


def build_blocks(frf: FRF, Ty: np.ndarray, Tu: np.ndarray, blocks: tuple[int, ...], *,
                 method: str, options: dict[str, Any], band: tuple[float, float] | None,
                 fit_weights: np.ndarray | None = None, n_iter: int | None = None,
                 converged: bool | None = None, init: str | None = None,
                 history: tuple[float, ...] = (), extra_warnings: tuple[str, ...] = (),
                 notes: tuple[str, ...] = (), emit: bool = True,
                 channel_units: tuple[np.ndarray, np.ndarray] | None = None,
                 check_negligible: bool = False) -> BlockDecoupling:
    """Assemble a :class:`BlockDecoupling` from transforms (fitted or given).

    ``channel_units``: the power-of-two scalings ``(d_out, d_in)`` of a plant fitted balanced
    (channels in units far apart, see :func:`frfdecouple.decoupling._units._unit_scalings`):
    the blocks are then solved in the balanced units, and the conditioning is judged in the
    balanced units (square transforms are inverted by :func:`transform_inverse`, whose rule
    reads the transforms alone). ``check_negligible`` (a fit): warn where the blocks carry
    fewer channels than their sizes (:func:`_negligible_directions`)."""
    if channel_units is None:
        S = block_least_squares(frf.H, Ty, Tu, blocks)
    else:
        d_out, d_in = channel_units
        S = block_least_squares(balanced(frf.H, channel_units), d_out[:, None] * Ty,
                                Tu * d_in[None, :], blocks, scale_columns=True)
    r = Ty.shape[1]
    names = tuple(f"c{m + 1}" for m in range(r))
    # the inverses in the units of the data's channels (a weighted fit is not fitted
    # balanced, but its transforms' inverses are those of the same plant)
    Py, Pu = block_inverses(Ty, Tu, channel_units if channel_units is not None
                            else _unit_scalings(frf, band))
    dec_H = transform_stack(Py, frf.H, Pu)
    decoupled = FRF(frf.freq, dec_H, inputs=names, outputs=names)
    sl = _bounds(blocks)
    block_frfs = tuple(FRF(frf.freq, Sk, inputs=names[s], outputs=names[s])
                       for s, Sk in zip(sl, S, strict=True))
    mask = np.ones(frf.n_freq, bool) if band is None else frf.band_mask(*band)
    Hb = frf.H[:, :, mask]
    model = np.zeros(Hb.shape, dtype=complex)
    for s, Sk in zip(sl, S, strict=True):
        model += np.einsum("ia,abf,bj->ijf", Ty[:, s], Sk[:, :, mask], Tu[s], optimize=True)
    resid = Hb - model
    if fit_weights is not None:
        resid = resid * fit_weights
        Hb = Hb * fit_weights
    denom = _norm(Hb)
    rel = _norm(resid) / denom if denom > 0 else float("inf")
    band_dec = FRF(frf.freq[mask], dec_H[:, :, mask], inputs=names, outputs=names)
    bi = _stats(block_interaction_bound(band_dec, blocks))
    oe = _stats(offblock_energy(band_dec, blocks))
    within = _stats(block_interaction_bound(band_dec, (1,) * r))[0]
    cond_y, cond_u = _cond(Ty), _cond(Tu)
    msgs = list(extra_warnings)
    if check_negligible:
        weak = _negligible_directions(Ty, Tu, [Sk[:, :, mask] for Sk in S], blocks,
                                      channel_units)
        if weak is not None:
            msgs.append(weak)
    cond_msg = conditioning_message(Ty, Tu, cond_y, cond_u, channel_units)
    if cond_msg is not None:
        msgs.append(cond_msg)
    if emit:
        for m in msgs:
            warn(m, stacklevel=4)
    diag = BlockDiagnostics(
        cond_Ty=cond_y, cond_Tu=cond_u, n_iter=n_iter, converged=converged, init=init,
        block_interaction=bi, offblock_energy=oe, within_block_interaction=within,
        warnings=tuple(msgs), notes=tuple(notes), history=tuple(float(h) for h in history))
    Ty = np.array(Ty, dtype=float)
    Tu = np.array(Tu, dtype=float)
    Ty.setflags(write=False)
    Tu.setflags(write=False)
    dec = BlockDecoupling(Ty=Ty, Tu=Tu, blocks=tuple(blocks), block_frfs=block_frfs,
                          decoupled=decoupled, rel_error=rel, method=method,
                          options=dict(options), diagnostics=diag, frf=frf, band=band)
    return dec


def decouple_blocks(
    frf: Any,
    blocks: Sequence[int],
    *,
    band: tuple[float, float] | None = None,
    integrator: int = 0,
    weighting: Butterworth | Callable[[np.ndarray], Any] | None = None,
    weights: Any = None,
    seed: int = 0,
    init: str = "auto",
    max_iter: int = 200,
    tol: float = 1e-12,
) -> BlockDecoupling:
    """Static block decoupling ``H(f) ~ Ty blockdiag(S_1(f), ..., S_n(f)) Tu`` from an FRF.

    Where some channels cannot be separated by any static transform (a rotor's
    gyroscopic tilt pair, a stage whose centre of mass moves), split off
    blocks of them instead: the real and imaginary parts of the (preprocessed)
    FRF over the band are stacked along the frequency mode and decomposed in
    rank-``(L_k, L_k, .)`` block terms by :func:`frfdecouple.btd`.

    Parameters
    ----------
    frf : FRF or python-control FrequencyResponseData
        The measured FRF ``H[out, in, freq]`` (Hz).
    blocks : sequence of int
        Block sizes such as ``(2, 1, 1, 1, 1)``; ``r = sum(blocks) <=
        min(n_out, n_in)``.
    band, integrator, weighting, weights, seed
        As for :func:`frfdecouple.decouple`: fit band (Hz), integrator removal
        ``(j 2 pi f)^p``, per-frequency weighting, per-entry residual weights
        (array or strategy name), seed.
    init : {"auto", "gevd", "cpd"}
        The solver's start (see :func:`frfdecouple.btd`).
    max_iter, tol
        Solver iteration cap and tolerance.

    Returns
    -------
    BlockDecoupling

    Raises
    ------
    ValueError
        For block sizes that are not positive or add up to more than
        ``min(n_out, n_in)``, a band with too few frequencies, among other invalid
        arguments.
    TypeError
        For ``frf`` that is not an FRF (or python-control FRD), and arguments of the
        wrong type.

    Notes
    -----
    **Convention.** The decomposition fixes only the column space of each
    block of ``Ty`` and the row space of each block of ``Tu``. Each block of
    ``Ty`` gets orthonormal columns and each block of ``Tu`` orthonormal
    rows; the orthogonal freedom left inside a block is spent making the
    block as diagonal as the data allow (the rotations ``U``, ``V``
    maximising the energy of the diagonal of ``U^T S_k V`` over the fit band,
    weighted as fitted); channels inside a block are ordered by decreasing
    diagonal energy, each signed so that its largest entry of ``Ty`` and of
    ``Tu`` is positive; blocks keep the order of ``blocks``, and blocks of
    equal size are ordered by the output they most involve.

    **One block over a whole square plant** fits any ``H`` exactly. It gives
    orthogonal ``Ty = U`` and ``Tu = V^T``: the two-sided rotation that makes
    ``U^T H V`` as diagonal as possible in energy over the band, a
    multi-frequency generalisation of SVD decoupling; ``block_frfs[0]`` is
    then ``U^T H V``, the whole plant rotated.

    References
    ----------
    L. De Lathauwer, "Decompositions of a higher-order tensor in block terms
    -- Part II: definitions and uniqueness", SIAM J. Matrix Anal. Appl. 30(3)
    (2008) 1033-1066. The diagonal case is the tensor decoupling of the 2016
    IFAC SYSID paper (see :func:`frfdecouple.decouple`), whose stated further
    work names "different structures, perhaps not only purely diagonal".

    Examples
    --------
    >>> from frfdecouple import decouple_blocks
    >>> from frfdecouple.examples import planted_block_system
    >>> p = planted_block_system(4, blocks=(2, 1, 1), n_freq=300, seed=1)
    >>> d = decouple_blocks(p.frf, (2, 1, 1))
    >>> d.blocks, d.rel_error < 1e-10, d.block_frfs[0].H.shape
    ((2, 1, 1), True, (2, 2, 300))
    """
    frf = _coerce_frf(frf)
    rmax = min(frf.n_out, frf.n_in)
    if isinstance(blocks, (str, bytes)) or not isinstance(blocks, Sequence) or not blocks:
        raise TypeError(f"blocks must be a non-empty sequence of block sizes such as "
                        f"(2, 1, 1), got {blocks!r}")
    sizes = tuple(check_int(L, "blocks entry", minimum=1) for L in blocks)
    r = sum(sizes)
    if r > rmax:
        raise ValueError(
            f"blocks {sizes} have sum {r} > min(n_out, n_in) = {rmax} for a {frf.n_out} x "
            f"{frf.n_in} FRF: pinv(Ty) would not be a left inverse; use at most {rmax} channels")
    check_blocks(sizes, r)
    integrator = check_int(integrator, "integrator", minimum=-4, maximum=4)
    seed = check_int(seed, "seed", minimum=0)
    if band is not None:
        band = _check_band(frf, band, min_freq=2)
    elif frf.n_freq < 2:
        raise ValueError(f"the FRF has {frf.n_freq} frequency; a block fit needs at least 2")
    if weighting is not None and not callable(weighting):
        raise TypeError(
            f"weighting must be a Butterworth(...) or a callable f_hz -> weight, got "
            f"{type(weighting).__name__}")
    if init not in ("auto", "gevd", "cpd"):
        raise ValueError(f"init must be 'auto', 'gevd' or 'cpd', got {init!r}")
    entry = _entry_weights(frf, weights)
    mask = np.ones(frf.n_freq, bool) if band is None else frf.band_mask(*band)
    f = frf.freq[mask]
    scalar = integrator_factor(f, integrator) * frequency_weight(f, weighting)
    if not np.any(scalar):
        raise ValueError("the integrator removal and frequency weighting give zero weight to "
                         "every frequency of the fit band")
    Hb = frf.H[:, :, mask]
    plant_units = _unit_scalings(frf, band)  # the data's channels' units (None: comparable)
    units = plant_units if entry is None else None
    # channels in units far apart: the balanced plant is fitted (see decouple)
    Hfit = Hb if units is None else balanced(Hb, units)
    X = stack_real_imag(Hfit * scalar)
    if not np.any(X):
        raise ValueError("H is all zero over the fit band: there is nothing to decouple")
    fit_w = np.broadcast_to(np.abs(scalar), Hb.shape)
    W = None
    if entry is not None:
        Wb = entry[:, :, mask]
        W = np.concatenate([Wb, Wb], axis=2)
        fit_w = fit_w * Wb
    res = btd(X, sizes, weights=W, init=init, max_iter=max_iter, tol=tol, seed=seed)
    A, B = res.A, res.B
    # the blocks as fitted (weighted per frequency as the fit weighted them) fix the rotation
    # solved in the units fitted; balanced: then A, B mapped back to the data's
    S_fit = block_least_squares(Hfit, A, B.T, sizes, scale_columns=units is not None)
    if units is not None:
        A, B = A / units[0][:, None], B / units[1][:, None]
    fw = _frequency_weight(np.asarray(fit_w))
    S_fit = [S * fw for S in S_fit]
    Ty, Tu, sizes = normalise_blocks(A, B.T, sizes, S_fit, rowwise=units is not None)
    msgs = []
    if not res.converged:
        msgs.append(f"the block term decomposition did not converge within {res.n_iter} "
                    f"iterations (max_iter={max_iter}, tol={tol:g}); relative fit error "
                    f"{res.rel_error:.3g}: raise max_iter or check the blocks and band")
    options = {
        "blocks": list(sizes), "band": band, "integrator": integrator,
        "weighting": None if weighting is None else repr(weighting),
        "weights": None if weights is None else (weights if isinstance(weights, str) else "array"),
        "seed": seed, "init": init, "max_iter": max_iter, "tol": tol,
    }
    log.info("decouple_blocks: blocks %s, band %s, rel error %.3e", sizes, band, res.rel_error)
    return build_blocks(frf, Ty, Tu, sizes, method="btd", options=options, band=band,
                        fit_weights=np.array(fit_w), n_iter=res.n_iter, converged=res.converged,
                        init=res.init, history=res.history, extra_warnings=tuple(msgs),
                        notes=_unit_notes(units), channel_units=units,
                        # a weighted fit is not fitted balanced: for a plant in units far apart
                        # its units would count as lost directions (1e15 apart: "block 1
                        # carries 1"), so it is not judged
                        check_negligible=entry is None or plant_units is None)


def apply_blocks(frf: Any, Ty: Any, Tu: Any, blocks: Sequence[int], *,
                 band: tuple[float, float] | None = None, method: str = "user"
                 ) -> BlockDecoupling:
    """Evaluate given block transforms on ``frf``: the :class:`BlockDecoupling` they give.

    The block counterpart of :func:`frfdecouple.apply`: transforms fitted on one
    measurement (or designed by hand) judged on another.

    Parameters
    ----------
    frf : FRF
        The plant, ``H[out, in, freq]`` in Hz.
    Ty : array_like, shape (n_out, r)
    Tu : array_like, shape (r, n_in)
        Real transforms, used as given (no convention applied).
    blocks : sequence of int
        Block sizes, at least 1 each, summing to ``r``.
    band : (float, float), optional
        Band in Hz (edges inclusive) over which ``rel_error`` and the block
        measures are evaluated; default every frequency.
    method : str, optional
        Where the transforms came from, recorded in the result (``"user"``).

    Returns
    -------
    BlockDecoupling
        The least-squares blocks given ``Ty``, ``Tu``, the decoupled plant
        and the block measures. For channels in units far apart the blocks are
        solved in the balanced units, as :func:`decouple_blocks` does.

    Raises
    ------
    TypeError
        For an ``frf`` that is not an FRF, or a ``method`` that is not a
        string.
    ValueError
        For transforms of the wrong shape, complex or non-finite ones, block
        sizes that do not sum to ``r``, or a band outside the data.

    Examples
    --------
    >>> import numpy as np
    >>> from frfdecouple import apply_blocks, decouple_blocks
    >>> from frfdecouple.examples import planted_block_system
    >>> frf = planted_block_system(4, blocks=(2, 1, 1), n_freq=200, seed=0).frf
    >>> fit = decouple_blocks(frf, (2, 1, 1))
    >>> again = apply_blocks(frf, fit.Ty, fit.Tu, fit.blocks)
    >>> bool(np.allclose(again.decoupled.H, fit.decoupled.H))
    True
    """
    frf = _coerce_frf(frf)
    if not isinstance(method, str):
        # the result's method is written to its file: 3 saved, and the file was refused
        raise TypeError(f"method must be a string naming where the transforms came from, "
                        f"got {method!r}")
    Ty, Tu = _validate_transforms(frf, Ty, Tu)
    sizes = check_blocks(blocks, Ty.shape[1])
    if band is not None:
        band = _check_band(frf, band)
    return build_blocks(frf, Ty, Tu, sizes, method=method,
                        options={"method": method, "band": band, "blocks": list(sizes)},
                        band=band, channel_units=_unit_scalings(frf, band))


@dataclass(frozen=True)
class LoadedBlockDecoupling:
    """A block decoupling read back from a file by :func:`load_block_decoupling`.

    Attributes
    ----------
    Ty : ndarray, shape (n_out, r)
    Tu : ndarray, shape (r, n_in)
        Bit-identical to those saved.
    blocks : tuple of int
    rel_error : float
    method : str
    options, diagnostics : dict
        As stored (JSON types).
    band : tuple of float or None
    version : str
        frfdecouple version that wrote the file.
    frf_info : dict
        Shape, frequency range (Hz) and signal names of the decoupled FRF.
    path : str
    """

    Ty: np.ndarray
    Tu: np.ndarray
    blocks: tuple[int, ...]
    rel_error: float
    method: str
    options: dict[str, Any]
    diagnostics: dict[str, Any]
    band: tuple[float, float] | None
    version: str
    frf_info: dict[str, Any] = field(repr=False)
    path: str = ""

    def apply(self, frf: Any) -> BlockDecoupling:
        """Re-evaluate the stored transforms on ``frf`` (over the stored band)."""
        target = _coerce_frf(frf)
        if (target.n_out, target.n_in) != (self.Ty.shape[0], self.Tu.shape[1]):
            raise ValueError(
                f"frf has {target.n_out} outputs x {target.n_in} inputs but the block result in "
                f"{self.path!r} is for {self.Ty.shape[0]} x {self.Tu.shape[1]}")
        if self.band is not None:
            try:
                _check_band(target, self.band)
            except ValueError as exc:  # the band is the file's, not an argument: say so
                raise ValueError(f"the block result in {self.path!r} is evaluated over its "
                                 f"stored band: {exc}") from None
        return apply_blocks(target, self.Ty, self.Tu, self.blocks, band=self.band,
                            method=self.method)

    def summary(self) -> str:
        """A readable multi-line report."""
        band = "all frequencies" if self.band is None else f"{self.band[0]:g}-{self.band[1]:g} Hz"
        return (f"Block decoupling ({self.method}) read from {self.path!r} (frfdecouple "
                f"{self.version}): blocks {self.blocks}, band {band}\n"
                f"  relative reconstruction error: {self.rel_error:.3e}\n"
                f"  Ty =\n{_fmt_matrix(self.Ty)}\n  Tu =\n{_fmt_matrix(self.Tu)}")

    def __str__(self) -> str:
        return self.summary()


def load_block_decoupling(path: str | os.PathLike[str]) -> LoadedBlockDecoupling:
    """Read a block decoupling written by ``BlockDecoupling.save`` (JSON or NPZ).

    Parameters
    ----------
    path : path-like
        A ``.json`` or ``.npz`` block result file.

    Returns
    -------
    LoadedBlockDecoupling
        A frozen record of the file (``Ty``, ``Tu`` bit-identical to those
        saved, ``blocks``, ``rel_error``, options, diagnostics, band,
        version); its ``apply(frf)`` re-evaluates the transforms on an FRF.

    Examples
    --------
    >>> import os, tempfile
    >>> import numpy as np
    >>> from frfdecouple import decouple_blocks, load_block_decoupling
    >>> from frfdecouple.examples import planted_block_system
    >>> p = planted_block_system(3, blocks=(2, 1), n_freq=60, seed=0)
    >>> dec = decouple_blocks(p.frf, (2, 1))
    >>> path = os.path.join(tempfile.mkdtemp(), "blocks.json")
    >>> dec.save(path)
    >>> rec = load_block_decoupling(path)
    >>> bool(np.array_equal(rec.Ty, dec.Ty)), rec.blocks
    (True, (2, 1))
    >>> float(rec.apply(p.frf).rel_error) < 1e-10
    True
    """
    f = read_block_result(path)
    meta = f.meta
    return LoadedBlockDecoupling(
        Ty=f.Ty, Tu=f.Tu, blocks=f.blocks, rel_error=float(meta["rel_error"]),
        method=str(meta["method"]), options=dict(meta.get("options") or {}),
        diagnostics=dict(meta.get("diagnostics") or {}), band=f.band,
        version=str(meta.get("version", "")), frf_info=dict(meta.get("frf") or {}),
        path=f.path)
