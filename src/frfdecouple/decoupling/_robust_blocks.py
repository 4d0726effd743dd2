"""``robust_decouple(..., blocks="auto")``: blocks where the diagonal result cannot separate.

See [method, section 9](../../../docs/method.md#9-block-decoupling).
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np

from .._errors import DecouplingWarning
from ..data import FRF
from ..interaction._blocks import block_interaction_bound
from ..preprocessing import equilibrate
from ._blocks import BlockDecoupling
from ._candidates import _band, _cond_text, cond_above
from ._refine import _cond_unit
from ._result import Decoupling
from ._suggest import BlockSuggestion, suggest_blocks

__all__ = ["block_alternative"]


def _median_rho(dec: Decoupling, band: tuple[float, float] | None) -> float:
    frf = dec.frf
    mask = np.ones(frf.n_freq, bool) if band is None else frf.band_mask(*band)
    G = FRF(frf.freq[mask], dec.decoupled.H[:, :, mask])
    return float(np.median(block_interaction_bound(G, (1,) * G.n_out)))


def block_alternative(best: Decoupling, band: tuple[float, float] | None,
                      opts: dict[str, Any], seed: int
                      ) -> tuple[BlockSuggestion | None, BlockDecoupling | None, str]:
    """Run :func:`suggest_blocks` and keep its blocks only when they beat the search's best.

    The proposal must earn its place twice: against the plain tensor
    decoupling (inside :func:`suggest_blocks`) and against the diagonal
    result of the search it would replace, whose median ``rho(|E|)`` its
    median block interaction must undercut by the same factor; and its transforms must be
    admissible under the search's ``max_cond`` (read from ``best.options``), judged as the
    search judges its candidates (:func:`_equilibrated_conds`). Returns the
    suggestion, the block decoupling (or ``None``) and the reason, in words. Where
    :func:`suggest_blocks` cannot run (a plant of one channel; a band too short for its
    block fits) the suggestion is ``None`` and the reason says why: the search's result
    is returned all the same (it was lost to the error raised after the whole search). For
    a search of a rank below ``min(n_out, n_in)`` the suggestion (whose structures cover
    every channel) is returned for reference, without a block decoupling.
    """
    frf = best.frf
    if min(frf.n_out, frf.n_in) < 2:
        return None, None, (f"blocks='auto' kept the diagonal result: a {frf.n_out} x "
                            f"{frf.n_in} plant has one channel, so no blocks")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DecouplingWarning)
            s = suggest_blocks(frf, band, integrator=opts.get("integrator", 0),
                               weighting=opts.get("weighting"), seed=seed)
    except ValueError as exc:  # the arguments were checked by the search: the data decide
        return None, None, (f"blocks='auto' kept the diagonal result: suggest_blocks could "
                            f"not run here: {str(exc).splitlines()[0]}")
    r = min(frf.n_out, frf.n_in)
    rank = int(best.Ty.shape[1])
    if rank < r:
        # suggest_blocks' structures add up to every channel: compared with a search of fewer
        # channels, the "never worse than the result it would replace" of robust_decouple
        # compared rho over other channels (a rank-3 search of a 5 x 5 plant got a block
        # decoupling of 5 channels, "found"); the suggestion stays for reference
        return s, None, (f"blocks='auto' kept the diagonal result: the search decoupled "
                         f"{rank} of the {r} channels (rank {rank}), and the structures "
                         f"suggest_blocks tries cover all {r}; fit blocks of {rank} "
                         f"channels with decouple_blocks to compare them")
    rho_best = _median_rho(best, band)
    if s.is_diagonal or s.decoupling is None:
        return s, None, f"blocks='auto' kept the diagonal result: {s.reason}"
    rho_b = s.decoupling.diagnostics.block_interaction[0]
    if not rho_b <= rho_best / s.gain:
        return s, None, (
            f"blocks='auto' kept the diagonal result: the suggested blocks {s.blocks} reach a "
            f"median block interaction of {rho_b:.3g}, not {s.gain:g}x below the search's "
            f"diagonal result ({rho_best:.3g})")
    max_cond = best.options.get("max_cond")
    if isinstance(max_cond, (int, float)) and not isinstance(max_cond, bool):
        cy, cu = _equilibrated_conds(s.decoupling, band)
        if cond_above(cy, max_cond) or cond_above(cu, max_cond):
            return s, None, (
                f"blocks='auto' kept the diagonal result: the suggested blocks {s.blocks} "
                f"reach a median block interaction of {rho_b:.3g} against {rho_best:.3g}, but "
                f"their transforms have cond(Ty) = {_cond_text(cy, max_cond)}, cond(Tu) = "
                f"{_cond_text(cu, max_cond)} > max_cond = {max_cond:g} (in the search's "
                f"equilibrated units, as its candidates are judged); raise max_cond to admit "
                f"them, or fit them with decouple_blocks")
    return s, s.decoupling, (
        f"blocks='auto' found blocks {s.blocks}: median block interaction {rho_b:.3g} against "
        f"{rho_best:.3g} for the search's diagonal result (more than {s.gain:g}x lower); "
        f"{s.reason}; the diagonal result stays in best, the block decoupling is in "
        "block_decoupling")


def _equilibrated_conds(dec: BlockDecoupling, band: tuple[float, float] | None
                        ) -> tuple[float, float]:
    """``cond`` of the block transforms as the robust search judges its candidates: in the
    units of :func:`frfdecouple.preprocessing.equilibrate` of the band's plant (the
    search's own scalings, from the same array), columns of ``Ty`` and rows of ``Tu`` of
    unit norm.

    Before, a block decoupling with cond(Tu) = 13.7 came back from a search run with
    ``max_cond=2``, every diagonal candidate above 2 having been rejected."""
    frf = dec.frf
    mask = np.ones(frf.n_freq, bool) if band is None else frf.band_mask(*band)
    d_out, d_in = equilibrate(_band(np.asarray(frf.H), mask))
    return (_cond_unit(d_out[:, None] * dec.Ty, 0), _cond_unit(dec.Tu * d_in[None, :], 1))
