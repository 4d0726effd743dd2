"""Interaction map: one coloured cell per output / input pair, several plants side by side.

The readable picture of a large plant's coupling: where a Bode matrix of a 16 x 16 plant
needs 256 panels (and matplotlib about ten seconds to draw them), the map is one image of
``n x n`` cells per plant.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from ..data import FRF, _check_band
from ._bode import _items
from ._text import closed_on_error, plain

__all__ = ["InteractionMapPlot", "plot_interaction_map", "interaction_map",
           "INTERACTION_MAP_STATISTICS"]

#: Statistics over the band that :func:`plot_interaction_map` can show, with their label.
INTERACTION_MAP_STATISTICS: dict[str, str] = {
    "median": "median",
    "p90": "90th percentile",
    "max": "maximum",
}
#: Ratios are clipped to this before their statistic (a zero diagonal entry gives ``inf``):
#: a finite top of the colour scale.
_RATIO_CLIP = 1e300
#: Range of the colour scale below its top (dB).
MAP_RANGE_DB = 80.0


@dataclass(frozen=True)
class InteractionMapPlot:
    """Handle on an interaction map.

    Attributes
    ----------
    figure : matplotlib.figure.Figure
    axes : tuple of Axes
        One per plant, in the order given.
    images : tuple
        The ``AxesImage`` of each plant.
    values : tuple of ndarray
        The ratios shown, one ``(n, n)`` array per plant (``NaN`` on the diagonal), as
        :func:`interaction_map` returns them: not in dB.
    """

    figure: Any
    axes: tuple[Any, ...]
    images: tuple[Any, ...] = ()
    values: tuple[np.ndarray, ...] = ()

    def savefig(self, path: str, **kwargs: Any) -> None:
        """Save the figure (``dpi=110`` unless given)."""
        kwargs.setdefault("dpi", 110)
        self.figure.savefig(path, **kwargs)


def _map_grid(n_plants: int) -> tuple[int, int, tuple[float, float]]:
    """Rows, columns (at most 4 panels a row) and figure size (inches) of a map of
    ``n_plants`` panels."""
    cols = min(max(n_plants, 1), 4)
    rows = -(-max(n_plants, 1) // cols)
    return rows, cols, (3.4 * cols + 1.0, 3.4 * rows + 0.4)


#: Longest channel name drawn whole as a tick label of the map; longer ones are cut to it
#: with an ellipsis (300-character names left the panels no room: the constrained layout
#: gave up with a UserWarning and drew the map with collapsed axes).
MAP_TICK_CHARS = 40


def _tick(name: str) -> str:
    """A tick label: the name as drawn literally, cut to :data:`MAP_TICK_CHARS`."""
    text = str(name)
    if len(text) > MAP_TICK_CHARS:
        text = text[:MAP_TICK_CHARS - 1] + "\N{HORIZONTAL ELLIPSIS}"
    return plain(text)


def _statistic(name: str) -> str:
    if not isinstance(name, str) or name not in INTERACTION_MAP_STATISTICS:
        raise ValueError(f"statistic must be one of {', '.join(INTERACTION_MAP_STATISTICS)}, "
                         f"got {name!r}")
    return name


def interaction_map(frf: FRF, *, band: tuple[float, float] | None = None,
                    statistic: Literal["median", "p90", "max"] = "p90") -> np.ndarray:
    """The statistic over the band of ``|G_ij(f)| / |G_jj(f)|`` for every pair ``i != j``.

    ``|G| diag(|G_jj|)^-1`` is the interaction matrix ``|E|`` whose Perron root is
    :func:`~frfdecouple.interaction_bound` (see the method notes, section 6): entry
    ``(i, j)`` is how much of input channel ``j``'s own response reaches output ``i``.
    A frequency where ``G_jj = 0`` gives ``inf`` (clipped to 1e300 before the statistic).

    Parameters
    ----------
    frf : FRF
        A square plant (``n_out == n_in``).
    band : (float, float), optional
        Frequencies (Hz, edges included) the statistic runs over; every one by default.
    statistic : {"median", "p90", "max"}
        Per pair, over the band's frequencies (``"p90"``: the 90th percentile, linear
        interpolation).

    Returns
    -------
    ndarray, shape (n, n)
        The ratios, ``NaN`` on the diagonal.

    Raises
    ------
    TypeError
        When ``frf`` is not an FRF, or ``band`` not a pair.
    ValueError
        For a non-square plant, an unknown statistic, or a band with ``high <= low`` or
        that holds no frequency of the plant.

    Examples
    --------
    >>> import numpy as np
    >>> from frfdecouple import FRF
    >>> from frfdecouple.presentation import interaction_map
    >>> f = np.array([1.0, 2.0, 3.0])
    >>> G = np.array([[1.0, 0.1], [0.5, 2.0]])[:, :, None] * np.ones(3)
    >>> interaction_map(FRF(f, G))
    array([[ nan, 0.05],
           [0.5 ,  nan]])
    """
    if not isinstance(frf, FRF):
        raise TypeError(f"frf must be an FRF, got {type(frf).__name__}")
    if frf.n_out != frf.n_in:
        raise ValueError(f"interaction_map needs a square plant, got {frf.n_out} outputs x "
                         f"{frf.n_in} inputs")
    stat = _statistic(statistic)
    mask = np.ones(frf.n_freq, dtype=bool) if band is None else frf.band_mask(
        *_check_band(frf, band))
    mag = np.abs(np.asarray(frf.H)[:, :, mask])
    n = frf.n_out
    idx = np.arange(n)
    d = mag[idx, idx]  # (n, k): |G_jj| per frequency
    # over: |G_ij| / |G_jj| past 1e308 (1e300 over 1e-300), clipped below like an inf ratio
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        ratio = np.where(d[None, :, :] > 0, mag / np.where(d > 0, d, 1.0)[None, :, :],
                         np.where(mag > 0, np.inf, 0.0))
    np.minimum(ratio, _RATIO_CLIP, out=ratio)
    if stat == "median":
        out = np.median(ratio, axis=2)
    elif stat == "p90":
        out = np.quantile(ratio, 0.9, axis=2)
    else:
        out = ratio.max(axis=2)
    out[idx, idx] = np.nan
    return out


def plot_interaction_map(
    frfs: FRF | Sequence[FRF],
    *,
    labels: Sequence[str] | None = None,
    band: tuple[float, float] | None = None,
    statistic: Literal["median", "p90", "max"] = "p90",
    fig: Any = None,
) -> InteractionMapPlot:
    """Draw :func:`interaction_map` of one or several square plants side by side, in dB.

    One panel per plant (for example the raw plant and each method's decoupled plant),
    output ``i`` down, input channel ``j`` across, one colour scale for all of them: its
    top is the largest ratio shown, its range :data:`MAP_RANGE_DB` (smaller ratios take
    the bottom colour; a pair whose column has a zero diagonal entry takes the top one).
    The diagonal, always 0 dB, is left blank. Channel names longer than
    :data:`MAP_TICK_CHARS` characters are cut (with an ellipsis) in the tick labels.

    Parameters
    ----------
    frfs : FRF or sequence of FRF
        Square plants; their sizes may differ.
    labels : sequence of str, optional
        Panel titles, one per plant.
    band : (float, float), optional
        Frequencies (Hz) the statistic runs over; every one by default.
    statistic : {"median", "p90", "max"}
        See :func:`interaction_map`.
    fig : matplotlib Figure, optional
        Figure to draw into (cleared); a new one by default.

    Returns
    -------
    InteractionMapPlot

    Raises
    ------
    TypeError
        When an item of ``frfs`` is not an FRF, ``band`` not a pair or ``fig`` not a
        matplotlib Figure.
    ValueError
        For an empty ``frfs``, a non-square plant, a wrong number of labels, an
        unknown statistic, or a band with ``high <= low`` or that holds no frequency of
        a plant.

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> import numpy as np
    >>> from frfdecouple import FRF
    >>> from frfdecouple.presentation import plot_interaction_map
    >>> f = np.geomspace(1.0, 100.0, 30)
    >>> G = np.array([[1.0, 0.1], [0.5, 2.0]])[:, :, None] / (1 + 1j * f / 10)
    >>> p = plot_interaction_map([FRF(f, G)], labels=["raw"])
    >>> len(p.axes), p.values[0].shape
    (1, (2, 2))
    """
    import matplotlib.pyplot as plt
    from matplotlib import colormaps

    items = [frfs] if isinstance(frfs, FRF) else _items(frfs)
    if not items:
        raise ValueError("frfs is empty: give at least one square FRF")
    for k, item in enumerate(items):
        if not isinstance(item, FRF):
            raise TypeError(f"frfs[{k}] must be an FRF, got {type(item).__name__}")
        if item.n_out != item.n_in:
            raise ValueError(f"frfs[{k}] is {item.n_out} x {item.n_in}: the interaction map "
                             "needs square plants")
    if labels is not None and len(labels) != len(items):
        raise ValueError(f"labels must have {len(items)} entries (one per FRF), got {len(labels)}")
    stat = _statistic(statistic)
    if fig is not None and not (hasattr(fig, "clf") and hasattr(fig, "subplots")):
        # it raised AttributeError: 'int' object has no attribute 'clf'
        raise TypeError(f"fig must be a matplotlib Figure (or None), got {type(fig).__name__}")
    values = tuple(interaction_map(item, band=band, statistic=stat)  # type: ignore[arg-type]
                   for item in items)
    # the top of the scale: the largest ratio that is not a zero diagonal's (clipped ones
    # take the top colour)
    finite = [v[np.isfinite(v) & (v > 0) & (v < _RATIO_CLIP)] for v in values]
    top = max((float(v.max()) for v in finite if v.size), default=1.0)
    vmax = 20.0 * math.log10(top)
    vmin = vmax - MAP_RANGE_DB
    rows, cols, size = _map_grid(len(items))
    created = fig is None
    if fig is None:
        fig = plt.figure(figsize=size)
    else:
        fig.clf()
    with closed_on_error(fig, created):
        fig.set_layout_engine("constrained")  # square panels and the colour bar, no gaps
        grid = fig.subplots(rows, cols, squeeze=False)
        cmap = colormaps["magma_r"].with_extremes(bad="#e8ebf0")  # bad: the diagonal
        axes, images = [], []
        for k, (item, v) in enumerate(zip(items, values, strict=True)):
            ax = grid[k // cols, k % cols]
            with np.errstate(divide="ignore"):
                db = 20.0 * np.log10(v)
            im = ax.imshow(db, cmap=cmap, vmin=vmin, vmax=vmax, interpolation="nearest")
            n = v.shape[0]
            step = max(1, -(-n // 16))  # at most 16 tick labels a side
            ticks = np.arange(0, n, step)
            ax.set_xticks(ticks, [_tick(item.inputs[j]) for j in ticks], rotation=90, fontsize=7)
            ax.set_yticks(ticks, [_tick(item.outputs[i]) for i in ticks], fontsize=7)
            ax.set_title(labels[k] if labels is not None else f"plant {k + 1}", fontsize=9)
            ax.set_xlabel("input channel j", fontsize=8)
            if k % cols == 0:
                ax.set_ylabel("output i", fontsize=8)
            axes.append(ax)
            images.append(im)
        for k in range(len(items), rows * cols):
            grid[k // cols, k % cols].set_visible(False)
        bar = fig.colorbar(images[0], ax=grid.ravel().tolist(), shrink=0.9, fraction=0.03)
        bar.set_label(f"|G_ij| / |G_jj| [dB], {INTERACTION_MAP_STATISTICS[stat]} over the "
                      f"{'band' if band is not None else 'frequencies'}", fontsize=8)
        bar.ax.tick_params(labelsize=7)
    return InteractionMapPlot(figure=fig, axes=tuple(axes), images=tuple(images), values=values)
