"""Bode magnitude (and phase) matrix of one or several FRFs."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..data._frf import FRF, _band_pair
from ._text import closed_on_error, plain

__all__ = ["BodeMatrixPlot", "plot_bode_matrix"]

#: Above this many panels the Bode matrix is laid out by fixed margins (in inches) instead
#: of ``tight_layout``, with major ticks and grid lines only: ``tight_layout`` measures
#: every tick label of every panel, which took most of a 64-panel figure's 25 s.
MANY_PANELS = 16


def _fixed_layout(fig: Any, rows: int, cols: int, *, title: bool) -> None:
    """Margins and gaps in inches, converted to the figure's fractions: room for the y
    tick labels left of every panel, a panel title above each, the x labels below."""
    w, h = fig.get_size_inches()
    left, right, bottom, top = 0.75, 0.15, 0.55, 0.30 + (0.35 if title else 0.0)
    gap_w, gap_h = 0.55, 0.35
    ax_w = max((w - left - right - gap_w * (cols - 1)) / cols, 0.2)
    ax_h = max((h - top - bottom - gap_h * (rows - 1)) / rows, 0.2)
    fig.subplots_adjust(left=left / w, right=1 - right / w, bottom=bottom / h, top=1 - top / h,
                        wspace=gap_w / ax_w, hspace=gap_h / ax_h)
    if title and fig._suptitle is not None:
        # its top 0.08 inch below the figure's edge: the default y = 0.98 is a fraction,
        # 0.6 inch down a 30-inch figure, where the first row's panel titles are
        fig._suptitle.set_y(1 - 0.08 / h)


def _items(frfs: Any) -> list[Any]:
    """``frfs`` (not a single FRF) as a list; ``TypeError`` naming it where it is not
    iterable (``list(5)`` raised "'int' object is not iterable")."""
    if isinstance(frfs, (str, bytes)) or not hasattr(frfs, "__iter__"):
        raise TypeError(f"frfs must be an FRF or a sequence of FRF, got {type(frfs).__name__}")
    return list(frfs)


@dataclass(frozen=True)
class BodeMatrixPlot:
    """Handle on a Bode matrix figure.

    Attributes
    ----------
    figure : matplotlib.figure.Figure
    axes : ndarray of Axes
        Magnitude axes ``(n_out, n_in)``; with ``phase=True`` shape
        ``(2 n_out, n_in)``, the phase of output ``i`` in row ``2 i + 1``.
    lines : tuple
        The plotted lines, one tuple per FRF.
    """

    figure: Any
    axes: np.ndarray
    lines: tuple[Any, ...] = ()

    def savefig(self, path: str, **kwargs: Any) -> None:
        """Save the figure (``dpi=110`` unless given)."""
        kwargs.setdefault("dpi", 110)
        self.figure.savefig(path, **kwargs)


def plot_bode_matrix(
    frfs: FRF | Sequence[FRF],
    *,
    labels: Sequence[str] | None = None,
    phase: bool = False,
    fig: Any = None,
    emphasize_diagonal: bool = False,
    band: tuple[float, float] | None = None,
    title: str | None = None,
) -> BodeMatrixPlot:
    """Plot the magnitude (and optionally phase) of every output/input pair.

    Parameters
    ----------
    frfs : FRF or sequence of FRF
        FRFs of equal shape ``(n_out, n_in)``, overlaid (for example before and
        after decoupling). Frequencies in Hz, log axes; 0 Hz bins are left out
        of the log plot.
    labels : sequence of str, optional
        Legend labels, one per FRF.
    phase : bool
        Add a phase row (degrees) under each magnitude row.
    fig : matplotlib Figure, optional
        Figure to draw into (cleared); a new one by default.
    emphasize_diagonal : bool
        Shade the diagonal panels and draw off-diagonal curves thinner, so
        several methods' decoupled plants compare at a glance.
    band : (float, float), optional
        Shade this frequency band (Hz, ``0 <= low < high``, finite) in every panel;
        ``TypeError`` / ``ValueError`` otherwise.
    title : str, optional

    Returns
    -------
    BodeMatrixPlot

    Raises
    ------
    TypeError
        When ``frfs`` is neither an FRF nor a sequence, an item of it is not an
        :class:`FRF`, ``phase`` or
        ``emphasize_diagonal`` is not a bool, ``band`` is not a pair or ``fig``
        is not a matplotlib Figure.
    ValueError
        For an empty ``frfs``, FRFs of different shapes, a wrong number of
        labels or a bad ``band``.

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> import numpy as np
    >>> from frfdecouple import FRF, plot_bode_matrix
    >>> f = np.logspace(0, 2, 50)
    >>> p = plot_bode_matrix(FRF(f, np.ones((2, 2, 50)) / (1 + 1j * f)))
    >>> p.axes.shape
    (2, 2)
    """
    import matplotlib.pyplot as plt
    from matplotlib.ticker import NullLocator

    items = [frfs] if isinstance(frfs, FRF) else _items(frfs)
    if not items:
        raise ValueError("frfs is empty: give at least one FRF to plot")
    for k, item in enumerate(items):
        if not isinstance(item, FRF):
            raise TypeError(f"frfs[{k}] must be an FRF, got {type(item).__name__}")
    shape = (items[0].n_out, items[0].n_in)
    for k, item in enumerate(items):
        if (item.n_out, item.n_in) != shape:
            raise ValueError(
                f"frfs[{k}] has shape {(item.n_out, item.n_in)}, frfs[0] has {shape}: all must "
                "have the same number of outputs and inputs"
            )
    if labels is not None and len(labels) != len(items):
        raise ValueError(f"labels must have {len(items)} entries (one per FRF), got {len(labels)}")
    for flag, name in ((phase, "phase"), (emphasize_diagonal, "emphasize_diagonal")):
        if not isinstance(flag, (bool, np.bool_)):
            raise TypeError(f"{name} must be True or False, got {flag!r}")
    if band is not None:  # checked before drawing (it was used as given: 'ab' shaded
        # nothing, (60, 1) was accepted, (1,) raised IndexError half way through the figure)
        band = _band_pair(band)
    if fig is not None and not (hasattr(fig, "clf") and hasattr(fig, "subplots")):
        raise TypeError(f"fig must be a matplotlib Figure (or None), got {type(fig).__name__}")
    n_out, n_in = shape
    rows = 2 * n_out if phase else n_out
    created = fig is None
    if fig is None:
        fig = plt.figure(figsize=(min(3.0 * n_in + 1.0, 24.0), min(2.2 * rows + 0.8, 30.0)))
    else:
        fig.clf()
    with closed_on_error(fig, created):
        axes = np.array(fig.subplots(rows, n_in, sharex=True, squeeze=False))
        # many panels: major ticks and grid lines only (matplotlib's tick and layout machinery
        # costs grow with the panel count times the ticks per panel)
        many = rows * n_in > MANY_PANELS
        grid_which = "major" if many else "both"
        # each axis gets its scales once (``loglog`` per line re-sets them, at a cost per call)
        axes[0, 0].set_xscale("log")  # shared by every panel
        for i in range(n_out):
            for j in range(n_in):
                axes[2 * i if phase else i, j].set_yscale("log")
        all_lines = []
        colors = plt.rcParams["axes.prop_cycle"].by_key().get("color", ["C0", "C1", "C2", "C3"])
        for k, item in enumerate(items):
            keep = item.freq > 0
            f = item.freq[keep]
            # a single frequency is a point: a line through it draws nothing
            marker = "o" if f.size == 1 else None
            lines = []
            for i in range(n_out):
                for j in range(n_in):
                    ax = axes[2 * i if phase else i, j]
                    mag = np.abs(item.H[i, j, keep])
                    lw = 1.4 if (not emphasize_diagonal or i == j) else 0.8
                    label = labels[k] if (labels is not None and i == 0 and j == 0) else None
                    (ln,) = ax.plot(f, np.where(mag > 0, mag, np.nan),
                                    color=colors[k % len(colors)], lw=lw, label=label,
                                    marker=marker, ms=4)
                    lines.append(ln)
                    if phase:
                        axp = axes[2 * i + 1, j]
                        axp.plot(f, np.degrees(np.angle(item.H[i, j, keep])),
                                 color=colors[k % len(colors)], lw=lw, marker=marker, ms=4)
            all_lines.append(tuple(lines))
        # panel titles: the signal names, joined with "|" where the FRFs name them differently
        names_in = tuple("|".join(dict.fromkeys(it.inputs[j] for it in items)) for j in range(n_in))
        names_out = tuple("|".join(dict.fromkeys(it.outputs[i] for it in items))
                          for i in range(n_out))
        for i in range(n_out):
            for j in range(n_in):
                ax = axes[2 * i if phase else i, j]
                # a fixed title height: no per-panel search for overlapping top decorations
                # (there are none: the x tick labels are below)
                ax.set_title(plain(f"{names_out[i]} / {names_in[j]}"), fontsize=8, y=1.0)
                ax.grid(True, which=grid_which, alpha=0.3)
                if emphasize_diagonal and i == j:
                    ax.set_facecolor("#f3f6fb")
                if band is not None:
                    ax.axvspan(band[0], band[1], color="0.85", alpha=0.4, lw=0)
                if j == 0:
                    ax.set_ylabel("|H|")
                if phase:
                    axes[2 * i + 1, j].set_ylabel("phase [deg]" if j == 0 else "")
                    axes[2 * i + 1, j].grid(True, which=grid_which, alpha=0.3)
        for j in range(n_in):
            axes[-1, j].set_xlabel("frequency [Hz]")
        # a legend only where a label names a line: matplotlib warns for labels=[None] or
        # names that start with '_', which it never lists
        if labels is not None and axes[0, 0].get_legend_handles_labels()[1]:
            axes[0, 0].legend(fontsize=7, loc="best")
        if title:
            fig.suptitle(title)
        if many:
            _fixed_layout(fig, rows, n_in, title=bool(title))
            for ax in axes.flat:
                ax.xaxis.set_minor_locator(NullLocator())
                ax.yaxis.set_minor_locator(NullLocator())
        else:
            fig.tight_layout()
    return BodeMatrixPlot(figure=fig, axes=axes, lines=tuple(all_lines))
