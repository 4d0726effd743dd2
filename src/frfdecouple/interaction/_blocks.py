"""Block interaction measures: the block Perron root and the off-block energy ratio.

The block generalisation of section 6 of the method (see
[method, section 9](../../../docs/method.md#9-block-decoupling)): for a
square ``G`` partitioned into diagonal blocks of sizes ``L_1, ..., L_n``,

    E = (G - blockdiag G) blockdiag(G)^-1,

the matrix ``N[i, j] = ||E_ij||_2`` of the spectral norms of its blocks, and
its Perron root ``rho(N)``. With every block of size 1 it is ``rho(|E|)`` of
:func:`frfdecouple.interaction_bound`.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from .._errors import check_int
from .._scaling import pow2_equilibrate, pow2_unit
from ..data._frf import FRF
from ._measures import _finite_roots, _sqrt_product, _wide_matrices

__all__ = ["block_interaction_bound", "offblock_energy", "block_norms", "check_blocks"]


def _frf(frf: Any) -> FRF:
    if isinstance(frf, FRF):
        return frf
    if hasattr(frf, "omega") and hasattr(frf, "ninputs"):
        return FRF.from_control(frf)
    raise TypeError(
        f"frf must be an FRF (or a python-control FrequencyResponseData), got {type(frf).__name__}"
    )


def check_blocks(blocks: Any, n: int, what: str = "blocks") -> tuple[int, ...]:
    """Validate a tuple of block sizes that must sum to ``n``; returns it as ints."""
    if isinstance(blocks, (str, bytes)) or not isinstance(blocks, Sequence) or not blocks:
        raise TypeError(f"{what} must be a non-empty sequence of block sizes such as (2, 1, 1), "
                        f"got {blocks!r}")
    sizes = tuple(check_int(L, f"{what} entry", minimum=1) for L in blocks)
    if sum(sizes) != n:
        raise ValueError(f"{what} {sizes} sum to {sum(sizes)}, but the plant has {n} channels: "
                         "the block sizes must add up to it")
    return sizes


def _square(frf: FRF, what: str) -> None:
    if frf.n_out != frf.n_in:
        raise ValueError(
            f"{what} needs a square plant (n_out == n_in), got n_out={frf.n_out}, "
            f"n_in={frf.n_in}; use it on the decoupled plant of a BlockDecoupling")


def _bounds(blocks: Sequence[int]) -> list[slice]:
    out, c = [], 0
    for L in blocks:
        out.append(slice(c, c + L))
        c += L
    return out


def block_norms(frf: Any, blocks: Sequence[int]) -> np.ndarray:
    """Spectral norms ``||E_ij||_2`` of the blocks of the block interaction, per frequency.

    Parameters
    ----------
    frf : FRF or control.FrequencyResponseData
        Square plant ``G[out, in, freq]``.
    blocks : sequence of int
        Block sizes, summing to the number of channels.

    Returns
    -------
    ndarray, shape (n_blocks, n_blocks, n_freq)
        ``N[i, j] = ||G_ij G_jj^-1||_2`` for ``i != j``, 0 on the diagonal;
        ``inf`` where ``G_jj`` is singular (smallest singular value below
        ``L eps`` times the largest, or zero, both as it is and once its rows
        and then its columns are scaled by powers of two to largest entries
        near 1: a block of channels in units far apart is regular), and where ``G_ij G_jj^-1``
        overflows float64 (a 1x1 block: ``|G_ij| / |G_jj|`` above about
        ``1.8e308``).

    Examples
    --------
    >>> import numpy as np
    >>> from frfdecouple import FRF
    >>> from frfdecouple.interaction._blocks import block_norms
    >>> G = np.array([[2.0, 0.0, 1.0], [0.0, 2.0, 0.0], [0.0, 0.0, 4.0]])[:, :, None]
    >>> block_norms(FRF([1.0], G), (2, 1))[:, :, 0]
    array([[0.  , 0.25],
           [0.  , 0.  ]])
    """
    frf = _frf(frf)
    _square(frf, "block_norms")
    sizes = check_blocks(blocks, frf.n_out)
    G = np.moveaxis(np.asarray(frf.H), 2, 0)  # (n_freq, n, n)
    sl = _bounds(sizes)
    nb = len(sizes)
    N = np.zeros((nb, nb, frf.n_freq))
    for j, sj in enumerate(sl):
        # block column j divided by a power of two near the largest entry of G_jj at each
        # frequency: exact, and G_ij G_jj^-1 does not change. One unit for the whole stack
        # (as before) let a diagonal block of channels in small units underflow to a
        # "singular" zero beside large entries elsewhere (blocks of size 1 on a plant with
        # channels 1e100 apart gave inf where interaction_bound is finite); on data within
        # the float64 range both give the same bits
        unit = pow2_unit(G[:, sj, sj].reshape(frf.n_freq, -1), axis=1)[:, None, None]
        Gjj = G[:, sj, sj] / unit
        sv = np.linalg.svd(Gjj, compute_uv=False)
        tol = sizes[j] * np.finfo(float).eps
        ok = sv[:, -1] > tol * sv[:, 0]
        inv = np.zeros_like(Gjj)
        if ok.any():
            inv[ok] = np.linalg.inv(Gjj[ok])
        if sizes[j] > 1 and not ok.all():
            _graded_inverses(Gjj, ok, inv, tol)
        for i, si in enumerate(sl):
            if i == j:
                continue
            with np.errstate(over="ignore"):  # a ratio beyond float64: inf (as singular)
                Gij = G[:, si, sj] / unit
            N[i, j] = np.where(ok, _spectral_norms(Gij, inv), np.inf)
    return N


def _graded_inverses(Gjj: np.ndarray, ok: np.ndarray, inv: np.ndarray, tol: float) -> None:
    """Invert, in place, the diagonal blocks judged singular (``~ok``) that are regular once
    their rows, then their columns, are scaled by powers of two to largest entries near 1
    (``Dr Gjj Dc``, exact): ``inv(Gjj) = Dc inv(Dr Gjj Dc) Dr``, and ``ok`` set there.

    A block whose channels are in units far apart (the decoupled plant of a plant with one
    output ``10^15`` above the others: a block's rows ``10^15`` apart) has singular values
    as far apart, below ``L eps`` of the largest, though it is as regular as its balanced
    form: its block interaction read inf. Blocks judged regular as they are keep their
    inverse and its bits."""
    rest = np.flatnonzero(~ok & np.isfinite(Gjj).all(axis=(1, 2)))
    if rest.size == 0:
        return
    Gs, dr, dc = pow2_equilibrate(Gjj[rest])  # dr, dc (n, L): the rows', then the columns'
    sv = np.linalg.svd(Gs, compute_uv=False)
    good = sv[:, -1] > tol * sv[:, 0]
    if not good.any():
        return
    k = rest[good]
    inv[k] = np.linalg.inv(Gs[good]) / dc[good][:, :, None] / dr[good][:, None, :]
    ok[k] = True


def _spectral_norms(Gij: np.ndarray, inv: np.ndarray) -> np.ndarray:
    """``||Gij @ inv||_2`` per frequency (stacks ``(n_freq, Li, Lj)``, ``(n_freq, Lj, Lj)``);
    ``inf`` where the product is not finite (an entry above the float64 range: a block ratio
    that overflows, the convention of a singular diagonal block)."""
    with np.errstate(over="ignore", invalid="ignore"):
        P = Gij @ inv
    try:
        nrm: np.ndarray | None = np.linalg.norm(P, ord=2, axis=(1, 2))
    except np.linalg.LinAlgError:  # the SVD of a non-finite product
        nrm = None
    if nrm is not None and nrm.max(initial=0.0) < np.inf:
        return nrm
    fin = np.isfinite(P).all(axis=(1, 2))  # found only once a norm is not finite
    out = np.full(P.shape[0], np.inf)
    if fin.any():
        out[fin] = nrm[fin] if nrm is not None else np.linalg.norm(P[fin], ord=2, axis=(1, 2))
    return out


def block_interaction_bound(frf: Any, blocks: Sequence[int]) -> np.ndarray:
    """Perron root of the matrix of block norms of the block interaction, per frequency.

    ``E = (G - blockdiag G) blockdiag(G)^-1`` and ``N[i, j] = ||E_ij||_2``
    (block ``(i, j)``, spectral norm); the measure is ``rho(N)``. With every
    block of size 1 it equals :func:`frfdecouple.interaction_bound`.
    ``rho(N) < 1`` is block generalised diagonal dominance (Feingold and
    Varga's block Gershgorin theorem after the best diagonal scaling of the
    block rows): then no eigenvalue of ``E`` reaches 1 and a block-diagonal
    controller stable on each block is stable in the MIMO loop when
    ``rho(N diag(sigma_max(T_j))) < 1`` (section 9 of the method).

    Invariances (tested): unchanged by any block-diagonal invertible
    transform on the input side ``G -> G blockdiag(N_k)`` and by
    ``G -> blockdiag(c_k Q_k) G`` on the output side (a scalar ``c_k != 0``
    times an orthogonal ``Q_k`` per block); changed in general by other
    block-diagonal output transforms, which are the block decomposition's
    own freedom, so results are compared under one stated convention.

    Parameters
    ----------
    frf : FRF or control.FrequencyResponseData
        Square plant ``G[out, in, freq]``, for example the decoupled plant of
        a block decoupling.
    blocks : sequence of int
        Block sizes, summing to the number of channels.

    Returns
    -------
    ndarray, shape (n_freq,)
        ``inf`` where a diagonal block is singular or a block norm is not
        finite (``G_ij G_jj^-1`` overflows float64: with blocks of size 1,
        where :func:`frfdecouple.interaction_bound` is ``inf`` for an
        overflowing ratio); 0 for one block.

    Raises
    ------
    ValueError
        For a non-square plant or block sizes that do not add up to its size.
    TypeError
        When ``frf`` is neither an :class:`FRF` nor a python-control
        ``FrequencyResponseData``, or ``blocks`` is not a sequence of
        integers.

    References
    ----------
    D. G. Feingold and R. S. Varga, "Block diagonally dominant matrices and
    generalizations of the Gerschgorin circle theorem", Pacific J. Math.
    12(4) (1962) 1241-1250. P. Grosdidier and M. Morari, "Interaction
    measures for systems under decentralized control", Automatica 22(3)
    (1986) 309-319 (the diagonal case).

    Examples
    --------
    >>> import numpy as np
    >>> from frfdecouple import FRF, block_interaction_bound
    >>> G = np.array([[2.0, 1.0, 0.2], [0.5, 1.0, 0.0], [0.1, 0.0, 1.0]])[:, :, None]
    >>> float(block_interaction_bound(FRF([1.0], G), (2, 1))[0]) < 1.0
    True
    >>> float(block_interaction_bound(FRF([1.0], G), (3,))[0])
    0.0
    """
    N = block_norms(frf, blocks)
    nb, _, K = N.shape
    if nb == 1:
        return np.zeros(K)
    out = np.full(K, np.inf)
    ok = np.all(np.isfinite(N), axis=(0, 1))
    if ok.any():
        Nk = np.moveaxis(N[:, :, ok], 2, 0)
        if nb == 2:  # sqrt(N_01 N_10), also where the product leaves the float64 range
            out[ok] = _sqrt_product(Nk[:, 0, 1], Nk[:, 1, 0])
        else:
            out[ok] = _block_roots(np.ascontiguousarray(Nk))
    return out


def _block_roots(Nk: np.ndarray) -> np.ndarray:
    """``rho(N)`` of finite block-norm matrices ``(k, nb, nb)``, ``nb >= 3``, zero diagonal.

    ``np.linalg.eigvals`` (as before, the same bits), except for the matrices whose positive
    entries span more than ``2^500`` (channels in units some 1e75 apart or more): those lost
    their small cycles to rounding there (a relative error of 0.7 on a 4x4 plant with
    channels 1e150 apart, blocks of size 1), and take the exact Perron root of a balanced
    copy that :func:`frfdecouple.interaction_bound` takes for them.
    """
    top = Nk.max(axis=(1, 2))
    wide = _wide_matrices(Nk, top)
    if wide is None:
        return np.asarray(np.max(np.abs(np.linalg.eigvals(Nk)), axis=1))
    out = np.empty(Nk.shape[0])
    if (~wide).any():
        out[~wide] = np.max(np.abs(np.linalg.eigvals(Nk[~wide])), axis=1)
    out[wide] = _finite_roots(np.ascontiguousarray(Nk[wide]), top[wide])
    return out


def offblock_energy(frf: Any, blocks: Sequence[int]) -> np.ndarray:
    """Off-block energy ratio ``||G - blockdiag G||_F / ||blockdiag G||_F`` per frequency.

    Invariant to a common scalar and to block-diagonal orthogonal transforms
    on either side (``G -> blockdiag(Q_k) G blockdiag(P_k)``, tested); not to
    other block-wise transforms, unlike :func:`block_interaction_bound`.

    Parameters
    ----------
    frf : FRF or control.FrequencyResponseData
        Square plant ``G[out, in, freq]``.
    blocks : sequence of int
        Block sizes, summing to the number of channels.

    Returns
    -------
    ndarray, shape (n_freq,)
        ``inf`` where the block diagonal is zero.

    Raises
    ------
    ValueError
        For a non-square plant or block sizes that do not add up to its size.
    TypeError
        When ``frf`` is neither an :class:`FRF` nor a python-control
        ``FrequencyResponseData``, or ``blocks`` is not a sequence of
        integers.

    Examples
    --------
    >>> import numpy as np
    >>> from frfdecouple import FRF, offblock_energy
    >>> G = np.array([[3.0, 0.0, 0.0], [0.0, 4.0, 0.0], [0.5, 0.0, 0.0]])[:, :, None]
    >>> offblock_energy(FRF([1.0], G), (2, 1))
    array([0.1])
    """
    frf = _frf(frf)
    _square(frf, "offblock_energy")
    sizes = check_blocks(blocks, frf.n_out)
    G = np.abs(np.asarray(frf.H))
    # per frequency (exact; one unit for the whole grid, as before, let a frequency some
    # 1e160 below the largest underflow to an inf ratio; the same bits on data in range)
    G = G / pow2_unit(G.reshape(-1, G.shape[2]), axis=0)
    mask = np.zeros((frf.n_out, frf.n_out), dtype=bool)
    for s in _bounds(sizes):
        mask[s, s] = True
    g2 = G**2
    on = np.sqrt(np.sum(g2[mask], axis=0))
    off = np.sqrt(np.sum(g2[~mask], axis=0))
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.asarray(np.where(on > 0, off / np.where(on > 0, on, 1.0), np.inf), dtype=float)
