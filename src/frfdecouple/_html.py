"""Notebook display: compact HTML tables and small inline figures for ``_repr_html_``.

A bottom-layer helper (numpy and, lazily, matplotlib only), so that every
layer's result types can show themselves in Jupyter without importing the
presentation layer. Figures are drawn on a figure of their own with the Agg
canvas (no pyplot, no change of the global backend) and embedded as
base64 PNG.
"""

from __future__ import annotations

import base64
import html
import io
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

__all__ = ["table", "matrix_table", "line_figure", "block", "MAX_MATRIX"]

#: Largest matrix dimension shown entry by entry (larger transforms are summarised).
MAX_MATRIX = 8

_TABLE_STYLE = "border-collapse:collapse;font-size:12px;margin:2px 0 6px 0"


def _cell(value: Any, tag: str, numeric: bool) -> str:
    style = ' style="text-align:right"' if numeric else ' style="text-align:left"'
    return f"<{tag}{style}>{html.escape(str(value))}</{tag}>"


def table(rows: Sequence[Sequence[Any]], header: Sequence[str] | None = None,
          caption: str | None = None, numeric_from: int = 1) -> str:
    """An HTML table; cells are escaped text, columns from ``numeric_from`` on right-aligned."""
    parts = [f'<table style="{_TABLE_STYLE}">']
    if caption:
        parts.append(f"<caption style=\"text-align:left;font-weight:bold\">"
                     f"{html.escape(caption)}</caption>")
    if header is not None:
        parts.append("<tr>" + "".join(_cell(h, "th", i >= numeric_from)
                                      for i, h in enumerate(header)) + "</tr>")
    for row in rows:
        parts.append("<tr>" + "".join(_cell(v, "td", i >= numeric_from)
                                      for i, v in enumerate(row)) + "</tr>")
    parts.append("</table>")
    return "".join(parts)


def matrix_table(M: np.ndarray, rows: Sequence[str], cols: Sequence[str], caption: str) -> str:
    """A real matrix with labelled rows and columns (4 significant digits), or a one-line
    summary when a dimension exceeds :data:`MAX_MATRIX`."""
    M = np.atleast_2d(np.asarray(M, dtype=float))
    if max(M.shape) > MAX_MATRIX:
        return table([[caption, f"{M.shape[0]} x {M.shape[1]} (not shown)"]], numeric_from=2)
    body = [[r] + [f"{v:+.4g}" for v in row] for r, row in zip(rows, M, strict=True)]
    return table(body, header=[""] + list(cols), caption=caption)


def line_figure(x: np.ndarray, lines: Mapping[str, np.ndarray], *, ylabel: str,
                band: tuple[float, float] | None = None, logy: bool = True,
                width: float = 4.2, height: float = 2.2, dpi: int = 80) -> str:
    """A small line plot against frequency in Hz as an ``<img>`` with a base64 PNG.

    Non-positive or non-finite values are left out of a logarithmic axis; the
    frequency axis is logarithmic when every frequency is positive. ``band``
    is shaded.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    x = np.asarray(x, dtype=float)
    fig = Figure(figsize=(width, height), dpi=dpi, layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    for label, y in lines.items():
        y = np.asarray(y, dtype=float)
        keep = np.isfinite(y) & ((y > 0) if logy else True)
        ax.plot(x[keep], y[keep], lw=1.2, label=label)
    if logy:
        ax.set_yscale("log")
    if x.size and np.all(x > 0):
        ax.set_xscale("log")
    if band is not None:
        ax.axvspan(band[0], band[1], color="0.9", zorder=0)
    ax.set_xlabel("frequency (Hz)", fontsize=8)
    ax.set_ylabel(ylabel, fontsize=8)
    ax.tick_params(labelsize=7)
    ax.grid(True, which="major", lw=0.4, alpha=0.5)
    if len(lines) > 1:
        ax.legend(fontsize=7, frameon=False)
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    data = base64.b64encode(buf.getvalue()).decode("ascii")
    alt = html.escape(f"{ylabel} against frequency: {', '.join(lines)}")
    return f'<img src="data:image/png;base64,{data}" alt="{alt}"/>'


def block(title: str, *parts: str) -> str:
    """The parts under a bold title, in one ``<div>``."""
    head = f'<div style="font-weight:bold;margin-bottom:2px">{html.escape(title)}</div>'
    return "<div>" + head + "".join(parts) + "</div>"
