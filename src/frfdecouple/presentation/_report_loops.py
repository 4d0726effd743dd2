"""The loops section of the HTML report: independent loops for each decoupler at one bandwidth."""

from __future__ import annotations

import html
import warnings
from collections.abc import MutableSequence

import numpy as np

from ..analysis import Comparison, check_loops, design_loops

__all__ = ["loops_section"]


def _fmt(x: float, spec: str = ".3g") -> str:
    return "&ndash;" if not np.isfinite(x) else format(float(x), spec)


def loops_section(comparison: Comparison, bandwidth: float, *, png: bool = True,
                  warnings_out: MutableSequence[tuple[str, str]] | None = None) -> str:
    """HTML: per decoupler, loops designed by ``design_loops`` at ``bandwidth`` and checked.

    Each decoupler of ``comparison`` (square decoupled plants only) gets
    loops at ``bandwidth`` Hz (defaults of :func:`frfdecouple.design_loops`),
    checked by :func:`frfdecouple.check_loops` on the comparison's FRF: a
    table of the verdicts, the smallest certificate margin and the
    crossovers, and the loops figure of the comparison's best method.

    The warnings of the designs and checks (a small modulus margin, ...) are
    appended to ``warnings_out`` as ``("loops (method)", message)`` pairs, for
    the report's warnings section; without it they are issued as warnings.
    """
    from ._loops_plot import plot_loops
    from ._report import _figure, _table

    c = comparison
    rows = []
    best_fig = ""
    for name, dec in c.results.items():
        if c.frf is None or dec.decoupled.n_out != dec.decoupled.n_in:
            continue
        try:
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                des = design_loops(dec, bandwidth)
                chk = check_loops(c.frf, des)
        except (ValueError, TypeError) as exc:
            rows.append([html.escape(name), f"not run: {html.escape(str(exc))}", "", "", "", ""])
            continue
        for w in caught:
            if warnings_out is None:
                warnings.warn(w.message, w.category, stacklevel=2)
            elif (f"loops ({name})", str(w.message)) not in warnings_out:
                warnings_out.append((f"loops ({name})", str(w.message)))
        refused = [f"c{i + 1}" for i, ok in enumerate(des.feasible) if not ok]
        rows.append([
            html.escape(name), html.escape(chk.verdict),
            _fmt(chk.worst_margin) + f" at {_fmt(chk.worst_margin_freq, '.4g')} Hz",
            ", ".join(_fmt(f, ".4g") for f in des.crossover),
            ", ".join(_fmt(p, ".0f") for p in des.phase_margin),
            html.escape(", ".join(refused) or "none"),
        ])
        if png and name == c.best:
            import matplotlib.pyplot as plt

            p = plot_loops(chk, des, title=f"{name}: loops at {bandwidth:g} Hz, {chk.verdict}")
            try:
                best_fig = _figure(p.figure, f"Loops of {name} at {bandwidth:g} Hz.",
                                   f"loops of {name}")
            finally:  # a failed draw left the pyplot figure open
                plt.close(p.figure)
    intro = (f"<p>One SISO loop per decoupled channel, tuned on the measured diagonal at "
             f"{bandwidth:g} Hz (phase margin 45 deg), then the closed MIMO loop judged on the "
             "raw plant: generalized Nyquist verdict and the independence certificate "
             "rho(E T~) &lt; 1 (margin 1 - rho(E T~)).</p>")
    table = _table(["method", "verdict", "smallest margin", "crossovers (Hz)", "phase margins",
                    "refused channels"], rows, text_cols=(0, 1, 2, 3, 4, 5))
    return intro + table + best_fig
