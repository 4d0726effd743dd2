"""Interaction measure against frequency, several plants (methods) overlaid."""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from ..data import FRF, _coerce_frf
from ..data._frf import _band_pair
from ..interaction import gershgorin_ratio, interaction_bound, rga_number
from ._bode import _items

__all__ = ["InteractionPlot", "plot_interaction", "INTERACTION_PLOT_MEASURES"]

#: Measures :func:`plot_interaction` can draw, with their axis label.
INTERACTION_PLOT_MEASURES: dict[str, str] = {
    "interaction_bound": "rho(|E|)",
    "gershgorin": "worst Gershgorin ratio",
    "rga_number": "RGA number",
}


@dataclass(frozen=True)
class InteractionPlot:
    """Handle on an interaction plot.

    Attributes
    ----------
    figure : matplotlib.figure.Figure
    axes : matplotlib.axes.Axes
        The single axes (log-log, frequency in Hz).
    lines : tuple
        One tuple of lines per plant (two lines, row and column, for
        ``measure="gershgorin"``; otherwise one).
    """

    figure: Any
    axes: Any
    lines: tuple[Any, ...] = ()

    def savefig(self, path: str, **kwargs: Any) -> None:
        """Save the figure (``dpi=110`` unless given)."""
        kwargs.setdefault("dpi", 110)
        self.figure.savefig(path, **kwargs)


def _loggable(v: np.ndarray) -> np.ndarray:
    v = np.asarray(v, dtype=float)
    return np.where(np.isfinite(v) & (v > 0), v, np.nan)


def plot_interaction(
    frfs: Any,
    *,
    labels: Sequence[str] | None = None,
    measure: Literal["interaction_bound", "gershgorin", "rga_number"] = "interaction_bound",
    band: tuple[float, float] | None = None,
    fig: Any = None,
) -> InteractionPlot:
    """Plot an interaction measure of one or several square plants against frequency.

    Parameters
    ----------
    frfs : FRF or sequence of FRF
        Square plants (for example the raw plant and each method's decoupled
        plant ``Decoupling.decoupled``); their sizes may differ.
    labels : sequence of str, optional
        Legend labels, one per plant.
    measure : {"interaction_bound", "gershgorin", "rga_number"}
        ``rho(|E|)`` (:func:`~frfdecouple.interaction_bound`), the worst
        row (solid) and column (dashed) Gershgorin ratio per frequency
        (:func:`~frfdecouple.gershgorin_ratio`), or the RGA number
        (:func:`~frfdecouple.rga_number`). The first two draw the
        dominance threshold 1.
    band : (float, float), optional
        Shade this band (Hz, ``0 <= low < high``, finite).
    fig : matplotlib Figure, optional
        Figure to draw into (cleared); a new one by default.

    Returns
    -------
    InteractionPlot

    Raises
    ------
    TypeError
        When an item of ``frfs`` is not an :class:`FRF`, ``band`` is not a
        pair or ``fig`` is not a matplotlib Figure.
    ValueError
        For an unknown measure, an empty ``frfs``, a non-square plant, a
        wrong number of labels or a bad ``band`` (``0 <= low < high``, finite).

    Notes
    -----
    Log axes: 0 Hz bins, zero values (a perfectly decoupled plant) and
    ``inf`` (zero diagonal element) are left out of the curves.

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> import numpy as np
    >>> from frfdecouple import FRF, plot_interaction
    >>> f = np.logspace(0, 2, 50)
    >>> G = np.array([[1.0, 0.3], [0.2, 1.0]])[:, :, None] / (1 + 1j * f)
    >>> p = plot_interaction([FRF(f, G)], labels=["raw"], band=(2.0, 50.0))
    >>> len(p.lines)
    1
    """
    if not isinstance(measure, str) or measure not in INTERACTION_PLOT_MEASURES:  # a list:
        # "unhashable type"
        raise ValueError(
            f"measure must be one of {list(INTERACTION_PLOT_MEASURES)}, got {measure!r}"
        )
    items = [frfs] if isinstance(frfs, FRF) or hasattr(frfs, "omega") else _items(frfs)
    if not items:
        raise ValueError("frfs is empty: give at least one FRF to plot")
    plants: list[FRF] = []
    for k, item in enumerate(items):
        try:
            plant = _coerce_frf(item)
        except TypeError:
            raise TypeError(f"frfs[{k}] must be an FRF, got {type(item).__name__}") from None
        if plant.n_out != plant.n_in:
            raise ValueError(
                f"frfs[{k}] is {plant.n_out}x{plant.n_in}; interaction measures need square "
                "plants (plot the decoupled plant Decoupling.decoupled instead)"
            )
        plants.append(plant)
    if labels is not None and len(labels) != len(plants):
        raise ValueError(f"labels must have {len(plants)} entries (one per FRF), got {len(labels)}")
    if band is not None:  # as plot_bode_matrix: (1, inf) drew a RuntimeWarning, (1, 5, 7)
        # and (-5, 5) were taken as they were
        band = _band_pair(band)
    if fig is not None and not (hasattr(fig, "clf") and hasattr(fig, "add_subplot")):
        # it raised AttributeError: 'int' object has no attribute 'clf'
        raise TypeError(f"fig must be a matplotlib Figure (or None), got {type(fig).__name__}")
    if fig is None:
        from matplotlib.figure import Figure

        fig = Figure(figsize=(7.5, 3.6))
    else:
        fig.clf()
    ax = fig.add_subplot(1, 1, 1)
    colors = ["C0", "C1", "C2", "C3", "C4", "C5", "C6", "C7", "C8", "C9"]
    all_lines = []
    for k, plant in enumerate(plants):
        keep = plant.freq > 0
        f = plant.freq[keep]
        color = colors[k % len(colors)]
        label = labels[k] if labels is not None else None
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # zero diagonals / singular plants: gaps in the curve
            if measure == "interaction_bound":
                curves = [(interaction_bound(plant)[keep], "-", label)]
            elif measure == "rga_number":
                curves = [(rga_number(plant)[keep], "-", label)]
            else:
                row = gershgorin_ratio(plant, "row").max(axis=0)[keep]
                col = gershgorin_ratio(plant, "column").max(axis=0)[keep]
                curves = [(row, "-", None if label is None else f"{label} (row)"),
                          (col, "--", None if label is None else f"{label} (column)")]
        lines = []
        for values, style, lab in curves:
            (ln,) = ax.loglog(f, _loggable(values), style, color=color, lw=1.3, label=lab,
                              marker="o" if f.size == 1 else None, ms=4)  # a point: visible
            lines.append(ln)
        all_lines.append(tuple(lines))
    if measure != "rga_number":
        ax.axhline(1.0, color="0.3", lw=0.8, ls=":", label="dominance limit 1")
    if band is not None:
        ax.axvspan(band[0], band[1], color="0.85", alpha=0.5, lw=0, label="band")
    ax.set_xlabel("frequency [Hz]")
    ax.set_ylabel(INTERACTION_PLOT_MEASURES[measure])
    ax.grid(True, which="both", alpha=0.3)
    if labels is not None or band is not None:
        ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
    fig.tight_layout()
    return InteractionPlot(figure=fig, axes=ax, lines=tuple(all_lines))
