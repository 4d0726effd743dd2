"""Choosing the block structure from the data: :func:`suggest_blocks`.

See [method, section 9](../../../docs/method.md#9-block-decoupling).
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .._errors import DecouplingWarning, check_int, check_real
from ..data._frf import FRF
from ..interaction._blocks import block_interaction_bound
from ..preprocessing._weighting import Butterworth
from ._blocks import BlockDecoupling, decouple_blocks
from ._result import Decoupling, _check_band, _coerce_frf
from ._tensor import decouple

__all__ = ["BlockSuggestion", "BlockCandidate", "suggest_blocks", "BLOCK_GAIN"]

#: A structure coarser than diagonal is proposed only when its median block
#: interaction over the band is at most 1/BLOCK_GAIN of the diagonal
#: decoupling's median rho(|E|): merging channels always lowers a block
#: measure a little, so a block must remove most of the interaction to earn
#: its place (a non-separable pair does; a merely nearly proportional pair,
#: which the diagonal decoupling already separates, does not).
BLOCK_GAIN = 10.0


@dataclass(frozen=True)
class BlockCandidate:
    """One block structure tried by :func:`suggest_blocks`.

    Attributes
    ----------
    blocks : tuple of int
    block_interaction : float
        Median over the band of the block Perron root of the decoupled plant.
    block_interaction_p90 : float
    offblock_energy : float
        Median off-block energy ratio.
    rel_error : float
        Relative reconstruction error over the band.
    earned : bool
        ``block_interaction <= diagonal / gain``.
    """

    blocks: tuple[int, ...]
    block_interaction: float
    block_interaction_p90: float
    offblock_energy: float
    rel_error: float
    earned: bool


@dataclass(frozen=True)
class BlockSuggestion:
    """The block structure :func:`suggest_blocks` proposes, with its evidence.

    Attributes
    ----------
    blocks : tuple of int
        The proposal: the finest structure that earned its place, or all ones
        (diagonal decoupling) when none did.
    reason : str
        Why, in words, with the numbers.
    diagonal : Decoupling
        The diagonal (tensor) decoupling it is compared with.
    diagonal_interaction : float
        Median ``rho(|E|)`` of the diagonal decoupling over the band.
    candidates : tuple of BlockCandidate
        Every coarser structure tried, finest first.
    decoupling : BlockDecoupling or None
        The block decoupling of the proposal (``None`` when it is diagonal).
    channels : tuple of tuple of int
        For each block of the proposal, the channels of the diagonal
        decoupling whose output directions lie closest to its subspace
        (0-based; empty when the proposal is diagonal).
    pair_interaction : ndarray, shape (r, r)
        Median over the band of ``sqrt(|E_ij E_ji|)`` between the channels of
        the diagonal decoupling (0 on the diagonal): where a non-separable
        pair shows.
    gain : float
        The factor a coarser structure had to achieve.
    """

    blocks: tuple[int, ...]
    reason: str
    diagonal: Decoupling = field(repr=False)
    diagonal_interaction: float
    candidates: tuple[BlockCandidate, ...] = field(repr=False)
    decoupling: BlockDecoupling | None = field(repr=False)
    channels: tuple[tuple[int, ...], ...]
    pair_interaction: np.ndarray = field(repr=False)
    gain: float = BLOCK_GAIN

    @property
    def is_diagonal(self) -> bool:
        """Whether the proposal is the diagonal decoupling (no block earned its place)."""
        return all(L == 1 for L in self.blocks)

    def table(self) -> str:
        """The candidates as a text table."""
        lines = [f"{'blocks':<18} {'block rho median':>16} {'p90':>8} {'off-block':>10} "
                 f"{'rel. error':>10}  earned",
                 f"{'diagonal (tensor)':<18} {self.diagonal_interaction:>16.3g} {'':>8} "
                 f"{'':>10} {self.diagonal.rel_error:>10.3g}  reference"]
        for c in self.candidates:
            mark = "yes" if c.earned else "no"
            if c.blocks == self.blocks:
                mark += "  <- proposed"
            lines.append(f"{str(c.blocks):<18} {c.block_interaction:>16.3g} "
                         f"{c.block_interaction_p90:>8.3g} {c.offblock_energy:>10.3g} "
                         f"{c.rel_error:>10.3g}  {mark}")
        return "\n".join(lines)

    def summary(self) -> str:
        """The proposal, its reason and the candidate table."""
        return f"suggested blocks {self.blocks}: {self.reason}\n{self.table()}"

    def __str__(self) -> str:
        return self.summary()


def _partitions(n: int, max_part: int) -> Iterator[tuple[int, ...]]:
    """Integer partitions of ``n`` with parts at most ``max_part``, parts non-increasing."""
    if n == 0:
        yield ()
        return
    for first in range(min(n, max_part), 0, -1):
        for rest in _partitions(n - first, first):
            yield (first,) + rest


def _median(x: np.ndarray) -> float:
    x = np.asarray(x, dtype=float)
    return float(np.median(x)) if x.size else float("nan")


def _pair_interaction(G: np.ndarray) -> np.ndarray:
    """Median over frequency of ``sqrt(|G_ij G_ji| / |G_ii G_jj|)`` for every pair."""
    mag = np.abs(G)
    r = mag.shape[0]
    d = np.stack([mag[i, i] for i in range(r)])
    with np.errstate(divide="ignore", invalid="ignore", over="ignore", under="ignore"):
        P = np.sqrt(mag * np.swapaxes(mag, 0, 1) / (d[:, None, :] * d[None, :, :]))
        redo = ~np.isfinite(P) & (d[:, None, :] > 0) & (d[None, :, :] > 0)
        if redo.any():  # products beyond the float range (data of 1e300): ratios first
            E = mag / d[:, None, :]  # E[i, j] = |G_ij| / |G_ii|
            P[redo] = np.sqrt(E * np.swapaxes(E, 0, 1))[redo]
    P = np.where(np.isfinite(P), P, np.inf)
    out = np.median(P, axis=2)
    np.fill_diagonal(out, 0.0)
    return np.asarray(out, dtype=float)


def _closest_channels(dec: BlockDecoupling, diag_Ty: np.ndarray) -> tuple[tuple[int, ...], ...]:
    """The diagonal channels whose ``Ty`` column lies closest to each block's column space."""
    from scipy.optimize import linear_sum_assignment

    r = diag_Ty.shape[1]
    cost = np.zeros((r, r))
    col = 0
    for s in dec.slices:
        Q, _ = np.linalg.qr(dec.Ty[:, s])
        for m in range(r):
            v = diag_Ty[:, m] / max(np.linalg.norm(diag_Ty[:, m]), 1e-300)
            cost[col:col + (s.stop - s.start), m] = 1.0 - np.linalg.norm(Q.T @ v)
        col += s.stop - s.start
    rows, cols = linear_sum_assignment(cost)
    chans = []
    for s in dec.slices:
        chans.append(tuple(sorted(int(cols[k]) for k in range(len(rows))
                                  if s.start <= rows[k] < s.stop)))
    return tuple(chans)


def suggest_blocks(
    frf: Any,
    band: tuple[float, float] | None = None,
    *,
    integrator: int = 0,
    weighting: Butterworth | Callable[[np.ndarray], Any] | None = None,
    weights: Any = None,
    max_block: int = 3,
    gain: float = BLOCK_GAIN,
    seed: int = 0,
) -> BlockSuggestion:
    """Propose the finest block structure that the data call for, with the evidence.

    1. The diagonal tensor decoupling (:func:`frfdecouple.decouple`, rank
       ``r = min(n_out, n_in)``) and its median ``rho(|E|)`` over the band,
       ``rho_diag``; the pairwise interaction of its channels shows where a
       non-separable pair sits.
    2. Every structure with blocks of at most ``max_block`` channels
       (integer partitions of ``r``, never the single block) is fitted by
       :func:`frfdecouple.decouple_blocks`; its median block interaction
       ``rho_B`` over the band is recorded.
    3. A structure *earns its place* when ``rho_B <= rho_diag / gain``: the
       blocks remove most of the interaction the diagonal decoupling leaves.
       The proposal is the finest earned structure (smallest ``sum L_k^2``,
       then smallest ``rho_B``); if none earned, the diagonal structure.

    A merely nearly proportional pair of channels (a non-unique but
    separable diagonal decoupling) leaves little interaction after the
    diagonal decoupling, so no block earns its place there.

    Parameters
    ----------
    frf : FRF or python-control FrequencyResponseData
    band : (float, float), optional
        Fit and evaluation band in Hz (default all frequencies).
    integrator, weighting, weights
        Preprocessing, as for :func:`frfdecouple.decouple`.
    max_block : int
        Largest block size tried (default 3; at most ``r - 1``).
    gain : float
        The factor by which blocks must lower the interaction (default
        ``BLOCK_GAIN`` = 10, > 1).
    seed : int

    Returns
    -------
    BlockSuggestion

    Raises
    ------
    ValueError
        For a ``max_block`` below 2, an invalid band, among other invalid arguments.
    TypeError
        For ``frf`` that is not an FRF (or python-control FRD), and arguments of the
        wrong type.

    Examples
    --------
    >>> import warnings
    >>> from frfdecouple import suggest_blocks
    >>> from frfdecouple.examples import planted_block_system
    >>> p = planted_block_system(3, blocks=(2, 1), n_freq=200, noise=1e-4, seed=1)
    >>> with warnings.catch_warnings():
    ...     warnings.simplefilter("ignore")
    ...     s = suggest_blocks(p.frf)
    >>> s.blocks
    (2, 1)
    """
    frf = _coerce_frf(frf)
    r = min(frf.n_out, frf.n_in)
    if r < 2:
        raise ValueError(f"suggest_blocks needs at least 2 channels, got a {frf.n_out} x "
                         f"{frf.n_in} FRF")
    max_block = check_int(max_block, "max_block", minimum=2)
    max_block = min(max_block, r - 1) if r > 2 else 2
    gain = check_real(gain, "gain")
    if gain <= 1.0:
        raise ValueError(f"gain must be > 1 (a coarser structure must lower the interaction), "
                         f"got {gain:g}")
    seed = check_int(seed, "seed", minimum=0)
    if band is not None:
        band = _check_band(frf, band, min_freq=max(2, r))
    opts: dict[str, Any] = {"band": band, "integrator": integrator, "weighting": weighting,
                            "weights": weights, "seed": seed}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DecouplingWarning)
        diag = decouple(frf, r, **opts)
    mask = np.ones(frf.n_freq, bool) if band is None else frf.band_mask(*band)
    Gb = diag.decoupled.H[:, :, mask]
    rho_diag = _median(block_interaction_bound(FRF(frf.freq[mask], Gb), (1,) * r))
    pairs = _pair_interaction(Gb)
    structures = sorted((p for p in _partitions(r, max_block) if max(p) > 1 and len(p) > 1),
                        key=lambda p: (sum(L * L for L in p), p))
    if r == 2:
        structures = []  # the only coarser structure is the single block
    cands: list[BlockCandidate] = []
    fits: dict[tuple[int, ...], BlockDecoupling] = {}
    for blocks in structures:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DecouplingWarning)
            dec = decouple_blocks(frf, blocks, **opts)
        d = dec.diagnostics
        fits[blocks] = dec
        earned = bool(np.isfinite(rho_diag) and d.block_interaction[0] <= rho_diag / gain)
        cands.append(BlockCandidate(blocks=blocks, block_interaction=d.block_interaction[0],
                                    block_interaction_p90=d.block_interaction[1],
                                    offblock_energy=d.offblock_energy[0],
                                    rel_error=dec.rel_error, earned=earned))
    won = [c for c in cands if c.earned]
    if not won:
        best = min(cands, key=lambda c: c.block_interaction) if cands else None
        if r == 2:
            # nothing was tried: "no block structure lowers the interaction ... by the
            # factor" read as if the blocks had been fitted and had failed
            reason = (f"a plant of 2 channels has no block structure to try but the single "
                      f"block, which fits any plant and always scores 0 (never a candidate); "
                      f"the diagonal decoupling leaves a median rho(|E|) of {rho_diag:.3g} "
                      f"(for a pair no static transform separates, one 2 x 2 controller on "
                      f"decouple_blocks(frf, (2,)) is the alternative)")
        else:
            reason = (f"no block structure lowers the interaction of the diagonal decoupling "
                      f"(median rho(|E|) {rho_diag:.3g}) by the factor {gain:g}")
        if best is not None:
            reason += (f"; the best, {best.blocks}, reaches {best.block_interaction:.3g} "
                       f"({rho_diag / max(best.block_interaction, 1e-300):.3g}x lower)")
        reason += ": keep the diagonal decoupling"
        cos = diag.diagnostics.max_channel_cosine
        if cos is not None and cos > 0.99:
            reason += (f" (its channels are nearly proportional, |cos| {cos:.4f}: the diagonal "
                       "decoupling is not unique there, but it is separable)")
        return BlockSuggestion(blocks=(1,) * r, reason=reason, diagonal=diag,
                               diagonal_interaction=rho_diag, candidates=tuple(cands),
                               decoupling=None, channels=(), pair_interaction=pairs, gain=gain)
    chosen = min(won, key=lambda c: (sum(L * L for L in c.blocks), c.block_interaction))
    dec = fits[chosen.blocks]
    chans = _closest_channels(dec, diag.Ty)
    merged = []
    for blk, ch in zip(dec.blocks, chans, strict=True):
        if blk > 1:
            pair = max(pairs[i, j] for i in ch for j in ch if i != j)
            merged.append(f"channels {' '.join(f'c{c + 1}' for c in ch)} of the diagonal "
                          f"decoupling (largest pairwise interaction {pair:.3g})")
    reason = (f"blocks {chosen.blocks} lower the median interaction from {rho_diag:.3g} "
              f"(diagonal) to {chosen.block_interaction:.3g} "
              f"({rho_diag / max(chosen.block_interaction, 1e-300):.3g}x >= {gain:g}), the "
              f"finest structure that does; merged: " + "; ".join(merged))
    return BlockSuggestion(blocks=chosen.blocks, reason=reason, diagonal=diag,
                           diagonal_interaction=rho_diag, candidates=tuple(cands),
                           decoupling=dec, channels=chans, pair_interaction=pairs, gain=gain)
