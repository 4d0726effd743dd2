"""``plot_bode_matrix``: every panel drawn, labelled, and laid out without overlaps.

Small matrices are laid out by ``tight_layout``; above ``MANY_PANELS`` panels by fixed
margins in inches (fast on 8x8 plants). Both layouts must keep each panel's decorations
(tick labels, title, axis labels) inside the figure and clear of the other panels.
"""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from frfdecouple import FRF, plot_bode_matrix
from frfdecouple.presentation._bode import MANY_PANELS


def _frf(n_out: int, n_in: int) -> FRF:
    f = np.geomspace(0.5, 500.0, 300)
    s = 2j * np.pi * f
    i, j = np.meshgrid(np.arange(n_out), np.arange(n_in), indexing="ij")
    wn = 2 * np.pi * (3.0 + 2.0 * i + j)[:, :, None]
    H = (1.0 + 0.1 * (i + j))[:, :, None] * wn**2 / (s**2 + 0.1 * wn * s + wn**2)
    return FRF(f, H)


def _boxes(plot) -> tuple[list, object]:
    fig = plot.figure
    FigureCanvasAgg(fig)
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    return [ax.get_tightbbox(renderer) for ax in plot.axes.flat], fig.bbox


@pytest.mark.parametrize("shape, phase", [((2, 2), False), ((2, 3), True), ((5, 5), False),
                                          ((3, 4), True), ((8, 8), False)])
def test_panels_inside_the_figure_and_apart(shape: tuple[int, int], phase: bool) -> None:
    n_out, n_in = shape
    rows = 2 * n_out if phase else n_out
    size = (min(3.0 * n_in + 1.0, 24.0), min(2.2 * rows + 0.8, 30.0))
    p = plot_bode_matrix(_frf(*shape), labels=["plant"], phase=phase, title="a title",
                         band=(2.0, 50.0), fig=Figure(figsize=size))
    assert p.axes.shape == (rows, n_in)
    # every panel shows its pair's curve over the whole grid and is titled by its pair
    for i in range(n_out):
        for j in range(n_in):
            ax = p.axes[2 * i if phase else i, j]
            assert ax.get_xscale() == "log" and ax.get_yscale() == "log"
            x = ax.lines[0].get_xdata()
            assert x[0] == pytest.approx(0.5) and x[-1] == pytest.approx(500.0)
            assert ax.get_title() == f"y{i + 1} / u{j + 1}"
    boxes, fig_box = _boxes(p)
    tol = 1.0  # pixels
    for b in boxes:
        assert b.x0 >= fig_box.x0 - tol and b.x1 <= fig_box.x1 + tol
        assert b.y0 >= fig_box.y0 - tol and b.y1 <= fig_box.y1 + tol
    for a in range(len(boxes)):
        for b in range(a + 1, len(boxes)):
            A, B = boxes[a], boxes[b]
            overlap_w = min(A.x1, B.x1) - max(A.x0, B.x0)
            overlap_h = min(A.y1, B.y1) - max(A.y0, B.y0)
            assert overlap_w <= tol or overlap_h <= tol, (a, b, A, B)


def test_many_panels_keep_major_ticks_only() -> None:
    n = 5
    assert n * n > MANY_PANELS
    p = plot_bode_matrix(_frf(n, n), fig=Figure(figsize=(16.0, 11.8)))
    ax = p.axes[0, 0]
    assert len(ax.xaxis.get_minorticklocs()) == 0
    assert len(ax.xaxis.get_majorticklocs()) >= 3  # decades of a three-decade grid
    small = plot_bode_matrix(_frf(2, 2), fig=Figure(figsize=(7.0, 5.2)))
    assert len(small.axes[0, 0].xaxis.get_minorticklocs()) > 0
