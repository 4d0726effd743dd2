"""Bode matrix of a block decoupling with the blocks outlined."""

from __future__ import annotations

from typing import Any

from ..decoupling._blocks import BlockDecoupling
from ._bode import BodeMatrixPlot, plot_bode_matrix
from ._report import _e, _figure, _matrix, _num, _table
from ._text import closed_on_error

__all__ = ["plot_block_bode"]


def plot_block_bode(dec: BlockDecoupling, *, fig: Any = None, phase: bool = False,
                    title: str | None = None) -> BodeMatrixPlot:
    """Bode magnitude matrix of the block-decoupled plant, each diagonal block outlined.

    Parameters
    ----------
    dec : BlockDecoupling
        From :func:`frfdecouple.decouple_blocks`.
    fig : matplotlib Figure, optional
        Figure to draw into (cleared).
    phase : bool
        Add a phase row under each magnitude row.
    title : str, optional
        Default: the blocks and the median off-block energy ratio.

    Returns
    -------
    BodeMatrixPlot
        The panels inside a block (the MIMO loops to design) are shaded, and a
        frame is drawn around every block; the off-block panels should be small.

    Raises
    ------
    TypeError
        When ``dec`` is not a :class:`~frfdecouple.BlockDecoupling`.

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> from frfdecouple import decouple_blocks
    >>> from frfdecouple.examples import planted_block_system
    >>> from frfdecouple import plot_block_bode
    >>> p = planted_block_system(3, blocks=(2, 1), n_freq=80, seed=0)
    >>> plot = plot_block_bode(decouple_blocks(p.frf, (2, 1)))
    >>> plot.axes.shape, len(plot.figure.patches)
    ((3, 3), 2)
    """
    from matplotlib.patches import Rectangle

    if not isinstance(dec, BlockDecoupling):
        raise TypeError(f"dec must be a BlockDecoupling (from decouple_blocks), got "
                        f"{type(dec).__name__}")
    if title is None:
        title = (f"block-decoupled plant pinv(Ty) H pinv(Tu), blocks {dec.blocks} (median "
                 f"off-block energy {dec.diagnostics.offblock_energy[0]:.3g})")
    plot = plot_bode_matrix([dec.decoupled], labels=[f"blocks {dec.blocks}"], phase=phase,
                            fig=fig, band=dec.band, title=title)
    figure, axes = plot.figure, plot.axes
    with closed_on_error(figure, fig is None):
        rows_per = 2 if phase else 1
        figure.canvas.draw()  # the axes positions are final after the layout
        for s in dec.slices:
            for i in range(s.start, s.stop):
                for j in range(s.start, s.stop):
                    for k in range(rows_per):
                        axes[rows_per * i + k, j].set_facecolor("#eef3fb")
            top_left = axes[rows_per * s.start, s.start].get_position()
            bottom_right = axes[rows_per * s.stop - 1, s.stop - 1].get_position()
            pad = 0.006
            x0, y0 = top_left.x0 - pad, bottom_right.y0 - pad
            w, h = bottom_right.x1 - top_left.x0 + 2 * pad, top_left.y1 - bottom_right.y0 + 2 * pad
            figure.patches.append(Rectangle((x0, y0), w, h, transform=figure.transFigure,
                                            fill=False, lw=1.8, ec="#3b73c4", figure=figure))
    return plot


def block_section_html(dec: BlockDecoupling) -> str:
    """The report's block-decoupling section: measures, transforms and the outlined Bode matrix."""
    from matplotlib.figure import Figure

    d = dec.diagnostics
    chans = dec.decoupled.outputs
    groups = ", ".join("(" + " ".join(chans[s]) + ")" for s in dec.slices)
    rows = [
        ["blocks", _e(f"{dec.blocks}: {groups}")],
        ["relative error over the band", _num(dec.rel_error, ".3g")],
        ["block interaction rho(||E_ij||), median / p90",
         f"{_num(d.block_interaction[0], '.3g')} / {_num(d.block_interaction[1], '.3g')}"],
        ["off-block energy ratio, median / p90",
         f"{_num(d.offblock_energy[0], '.3g')} / {_num(d.offblock_energy[1], '.3g')}"],
        ["coupling left inside the blocks, median rho(|E|)",
         _num(d.within_block_interaction, ".3g")],
        ["cond(Ty), cond(Tu)", f"{_num(d.cond_Ty, '.4g')}, {_num(d.cond_Tu, '.4g')}"],
    ]
    size = (min(3.0 * dec.rank + 1.0, 24.0), min(2.2 * dec.rank + 0.8, 30.0))
    plot = plot_block_bode(dec, fig=Figure(figsize=size))
    parts = ["<p>Block-diagonal decoupling <code>H ~ Ty blockdiag(S_k) Tu</code>: each framed "
             "block is a MIMO loop to close with its own controller (method, section 9).</p>",
             _table(["item", "value"], rows, text_cols=(0, 1)),
             '<div class="grid"><div><b>Ty</b> (n_out &times; r)'
             + _matrix(dec.Ty, dec.frf.outputs, chans) + "</div><div><b>Tu</b> (r &times; n_in)"
             + _matrix(dec.Tu, chans, dec.frf.inputs) + "</div></div>",
             _figure(plot.figure, "Block-decoupled plant: the blocks are framed and shaded; the "
                     "panels outside them should be small.", "Bode matrix of the block "
                     "decoupling")]
    parts += [f'<div class="warn">warning: {_e(w)}</div>' for w in d.warnings]
    return "".join(parts)
