"""Plots of independent loops and their MIMO certificate (matplotlib imported lazily)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..analysis import LoopCheck, LoopDesign
from ._text import closed_on_error

__all__ = ["LoopsPlot", "plot_loops", "GERSHGORIN_BANDS"]

#: Number of log-spaced grid indices at which a Gershgorin circle is drawn on each
#: diagonal locus (where the locus lies within the window).
GERSHGORIN_BANDS = 60


@dataclass(frozen=True)
class LoopsPlot:
    """Handle on a loops figure.

    Attributes
    ----------
    figure : matplotlib.figure.Figure
    axes : dict of str to Axes
        ``"loci"`` (characteristic loci and Gershgorin bands of
        ``G diag(k)`` near the critical point), ``"open_loops"`` (``|g_ii k_i|``
        with the crossovers marked) and ``"margin"`` (the certificate margin
        against frequency).
    """

    figure: Any
    axes: dict[str, Any]

    def savefig(self, path: str, **kwargs: Any) -> None:
        """Save the figure (``dpi=110`` unless given)."""
        kwargs.setdefault("dpi", 110)
        self.figure.savefig(path, **kwargs)


def plot_loops(check: LoopCheck, design: LoopDesign | None = None, *, fig: Any = None,
               title: str | None = None) -> LoopsPlot:
    """Draw the characteristic loci, the SISO open loops and the certificate margin.

    Parameters
    ----------
    check : LoopCheck
        From :func:`frfdecouple.check_loops`.
    design : LoopDesign, optional
        The design checked; its crossovers are marked on the open loops.
    fig : matplotlib Figure, optional
        Figure to draw into (cleared); a new one by default.
    title : str, optional

    Returns
    -------
    LoopsPlot

    Raises
    ------
    TypeError
        ``check`` is not a :class:`LoopCheck`, ``design`` not a :class:`LoopDesign` or
        ``fig`` not a matplotlib Figure.
    ValueError
        ``design`` has not as many channels as the checked loop.

    Notes
    -----
    The loci panel shows, in the coordinates the loops were designed in
    (``G diag(k)``), each diagonal locus ``lam_ii(jw)`` with Gershgorin
    circles of radius ``sum_{j != i} |lam_ij|`` (row sums, or column sums
    where their largest is smaller) at
    ``GERSHGORIN_BANDS`` frequencies, and the eigenvalues of ``L(jw)`` (the
    characteristic loci), around the critical point ``-1``. The margin panel
    shows ``1 - rho(E T~)`` beside ``1 - rho(|E| |T~|)`` and
    ``1 - max|t~| mu(E)``; the certificate needs the first above 0
    everywhere.

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> import frfdecouple as fd
    >>> ex = fd.examples.paper_example(n_freq=300)
    >>> des = fd.design_loops(fd.apply(ex.frf, ex.Ty, ex.Tu), 20.0)
    >>> p = fd.plot_loops(fd.check_loops(ex.frf, des), des)
    >>> sorted(p.axes)
    ['loci', 'margin', 'open_loops']
    """
    import matplotlib.pyplot as plt

    if not isinstance(check, LoopCheck):
        raise TypeError(f"check must be a LoopCheck (from check_loops), got "
                        f"{type(check).__name__}")
    if design is not None and not isinstance(design, LoopDesign):
        raise TypeError(f"design must be a LoopDesign or None, got {type(design).__name__}")
    if (design is not None and check.loop is not None
            and len(design.controllers) != check.loop.n_out):
        raise ValueError(
            f"design has {len(design.controllers)} channels but the check's loop has "
            f"{check.loop.n_out}: pass the LoopDesign that was checked (or none)")
    if fig is not None and not (hasattr(fig, "clear") and hasattr(fig, "add_gridspec")):
        # it raised AttributeError: 'int' object has no attribute 'clear'
        raise TypeError(f"fig must be a matplotlib Figure (or None), got {type(fig).__name__}")
    created = fig is None
    if fig is None:
        fig = plt.figure(figsize=(13.0, 4.4))
    else:
        fig.clear()
    with closed_on_error(fig, created):
        gs = fig.add_gridspec(1, 3, width_ratios=(1.0, 1.2, 1.2))
        ax_loci = fig.add_subplot(gs[0, 0])
        ax_open = fig.add_subplot(gs[0, 1])
        ax_margin = fig.add_subplot(gs[0, 2])
        freq = check.freq
        lam = None if check.loop is None else check.loop.H
        if lam is not None:
            _loci(ax_loci, lam, check.char_loci)
            _open_loops(ax_open, freq, lam, design)
        _margin(ax_margin, check)
        fig.suptitle(title or f"Loops: {check.verdict}")
        fig.tight_layout()
    return LoopsPlot(figure=fig, axes={"loci": ax_loci, "open_loops": ax_open,
                                       "margin": ax_margin})


def _loci(ax: Any, lam: np.ndarray, loci: np.ndarray | None) -> None:
    from matplotlib.patches import Circle

    r, _, n_f = lam.shape
    diag = np.einsum("iif->if", lam)
    rows = np.abs(lam).sum(axis=1) - np.abs(diag)  # row sums without the diagonal
    cols = np.abs(lam).sum(axis=0) - np.abs(diag)
    # either set of discs holds the eigenvalues: per frequency, the tighter one
    radius = np.where(rows.max(axis=0) <= cols.max(axis=0), rows, cols)
    picks = np.unique(np.geomspace(1, n_f, min(GERSHGORIN_BANDS, n_f)).astype(int) - 1)
    colors = [f"C{i % 10}" for i in range(r)]
    for i in range(r):
        # only where the locus is in view: elsewhere the circles would cover the window
        for k in picks[(np.abs(diag[i, picks]) <= 3.0) & (radius[i, picks] <= 3.0)]:
            ax.add_patch(Circle((diag[i, k].real, diag[i, k].imag), radius[i, k],
                                fc=colors[i], ec="none", alpha=0.12))
        ax.plot(diag[i].real, diag[i].imag, color=colors[i], lw=1.2, label=f"c{i + 1}")
    if loci is not None:
        for row in loci:
            ax.plot(row.real, row.imag, color="0.3", lw=0.6, ls=":")
    ax.plot([-1], [0], "k+", ms=10, mew=2)
    ax.set_xlim(-3, 3)
    ax.set_ylim(-3, 3)
    ax.set_aspect("equal")
    ax.axhline(0, color="0.8", lw=0.5)
    ax.axvline(0, color="0.8", lw=0.5)
    ax.set_xlabel("Re")
    ax.set_ylabel("Im")
    ax.set_title("loci of G diag(k), Gershgorin bands;\ndotted: eigenvalues of L", fontsize=9)
    ax.legend(fontsize=7, loc="upper right")


def _open_loops(ax: Any, freq: np.ndarray, lam: np.ndarray, design: LoopDesign | None) -> None:
    diag = np.einsum("iif->if", lam)
    for i in range(diag.shape[0]):
        if not np.any(np.abs(diag[i]) > 0):  # an open (refused) loop: nothing on a log scale
            continue
        ax.loglog(freq, np.abs(diag[i]), color=f"C{i % 10}", lw=1.0, label=f"|l_{i + 1}|")
        if design is not None and np.isfinite(design.crossover[i]):
            fc = design.crossover[i]
            ax.plot([fc], [1.0], "o", color=f"C{i % 10}", ms=5)
            ax.annotate(f"{fc:.3g} Hz, PM {design.phase_margin[i]:.0f}", (fc, 1.0),
                        textcoords="offset points", xytext=(4, 4 + 9 * i), fontsize=7,
                        color=f"C{i % 10}")
    if not ax.lines:  # every loop open (refused): say so rather than an empty 0..1 axis
        ax.set_xscale("log")
        pos = freq[freq > 0]
        if pos.size:
            ax.set_xlim(pos[0], pos[-1])
        ax.text(0.5, 0.5, "no loop closed:\nevery channel's design was refused",
                transform=ax.transAxes, ha="center", va="center", fontsize=9, color="0.3")
    ax.axhline(1.0, color="k", lw=0.6)
    ax.set_xlabel("frequency (Hz)")
    ax.set_title("SISO open loops with their crossovers", fontsize=9)
    ax.grid(True, which="both", alpha=0.3)
    if ax.get_legend_handles_labels()[1]:
        ax.legend(fontsize=7, loc="lower left")


def _margin(ax: Any, check: LoopCheck) -> None:
    f = check.freq
    ax.semilogx(f, 1.0 - check.rho_ET, lw=1.4, label="1 - rho(E T~)")
    ax.semilogx(f, 1.0 - check.rho_abs, lw=0.9, ls="--", label="1 - rho(|E| |T~|)")
    if np.any(np.isfinite(check.mu_E)):
        with np.errstate(invalid="ignore"):  # inf * 0 where E is unbounded and t~ vanishes
            t_mu = check.t_max * check.mu_E
        ax.semilogx(f, 1.0 - t_mu, lw=0.9, ls=":", label="1 - max|t~| mu(E)")
    ax.axhline(0.0, color="k", lw=0.8)
    ax.plot([check.worst_margin_freq], [check.worst_margin], "rv", ms=7)
    ax.set_ylim(max(-1.0, min(-0.1, float(np.nanmin(1.0 - check.rho_abs)))), 1.05)
    ax.set_xlabel("frequency (Hz)")
    ax.set_title(f"certificate margin (smallest {check.worst_margin:.3g} at "
                 f"{check.worst_margin_freq:.3g} Hz)", fontsize=9)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7, loc="lower left")
