"""One self-contained HTML report of an interaction analysis and comparison of decouplers.

Only presentation lives here: the numbers come from :func:`~frfdecouple.compare`
(which runs :func:`~frfdecouple.decouple` and the classical decouplers).
Images are PNG, base64-embedded; the page has no external links or scripts.
"""

from __future__ import annotations

import base64
import html
import io
import math
import os
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .._errors import check_real
from .._version import __version__
from ..analysis import Comparison, compare
from ..control import check_loops_bandwidth
from ..data import FRF, _coerce_frf
from ..interaction import MEASURES, InteractionSummary, interaction_summary
from ..io import atomic_path, check_output_path

__all__ = ["render_report", "write_report", "report"]

_CSS = """
body { font-family: -apple-system, 'Segoe UI', Helvetica, Arial, sans-serif; margin: 0;
       color: #1d2330; background: #f4f5f7; }
main { max-width: 1180px; margin: 0 auto; padding: 24px 32px 48px; background: #fff; }
h1 { font-size: 1.6em; margin: 0 0 4px; }
h2 { font-size: 1.25em; margin: 32px 0 8px; padding-bottom: 4px; border-bottom: 2px solid #dde3ec; }
h3 { font-size: 1.05em; margin: 20px 0 6px; }
p.sub { color: #5b6475; margin: 0 0 16px; }
table { border-collapse: collapse; margin: 8px 0 12px; font-size: 0.88em; }
th, td { border: 1px solid #d5dbe5; padding: 4px 9px; text-align: right; }
th { background: #eef2f8; font-weight: 600; }
tr.best td:first-child { white-space: nowrap; }
td.l, th.l { text-align: left; }
tr.best td { background: #e6f4ea; font-weight: 600; }
td.num { white-space: nowrap;
         font-family: 'SFMono-Regular', Consolas, 'Liberation Mono', monospace; }
.box { border-left: 5px solid #3b73c4; background: #f1f6fd; padding: 10px 14px; margin: 12px 0; }
.warn { border-left: 5px solid #d08a00; background: #fff7e6; padding: 8px 14px; margin: 6px 0; }
.ok { border-left: 5px solid #2e8b57; background: #ecf8f0; padding: 8px 14px; margin: 6px 0; }
figure { margin: 12px 0 20px; }
figure img { max-width: 100%; border: 1px solid #e1e5ec; }
figcaption { color: #5b6475; font-size: 0.88em; margin-top: 4px; }
.grid { display: flex; flex-wrap: wrap; gap: 24px; }
.grid > div { flex: 0 1 auto; }
code { background: #f0f2f5; padding: 1px 4px; border-radius: 3px; }
nav a { color: #3b73c4; margin-right: 14px; text-decoration: none; }
"""


def _e(x: Any) -> str:
    return html.escape(str(x), quote=True)


def _num(x: float | None, fmt: str = ".4g") -> str:
    if x is None:
        return "&ndash;"
    if isinstance(x, (bool, np.bool_)):
        return "yes" if x else "no"
    x = float(x)
    if np.isnan(x):
        return "&ndash;"
    if np.isinf(x):
        return "&infin;" if x > 0 else "&minus;&infin;"
    return _e(format(x, fmt))


def _png(fig: Any, dpi: int = 96) -> str:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    return base64.b64encode(buf.getvalue()).decode("ascii")


def _figure(fig: Any, caption: str, alt: str) -> str:
    return (f'<figure><img alt="{_e(alt)}" src="data:image/png;base64,{_png(fig)}">'
            f"<figcaption>{_e(caption)}</figcaption></figure>")


def _table(head: Sequence[str], rows: Sequence[Sequence[str]], *,
           text_cols: Sequence[int] = (0,), row_class: Sequence[str] | None = None) -> str:
    """HTML table; ``rows`` hold ready-escaped cells; ``text_cols`` are left-aligned."""
    out = ["<table><thead><tr>"]
    out += [f'<th class="{"l" if i in text_cols else ""}">{_e(h)}</th>'
            for i, h in enumerate(head)]
    out.append("</tr></thead><tbody>")
    for k, row in enumerate(rows):
        cls = f' class="{row_class[k]}"' if row_class and row_class[k] else ""
        out.append(f"<tr{cls}>")
        out += [f'<td class="{"l" if i in text_cols else "num"}">{c}</td>'
                for i, c in enumerate(row)]
        out.append("</tr>")
    out.append("</tbody></table>")
    return "".join(out)


def _matrix(M: np.ndarray, row_names: Sequence[str], col_names: Sequence[str]) -> str:
    rows = [[_e(row_names[i])] + [_num(v, "+.4f") for v in M[i]] for i in range(M.shape[0])]
    return _table([""] + list(col_names), rows)


def _summary_table(s: InteractionSummary) -> str:
    rows = [[_e(k), _num(v.median), _num(v.p90), _num(v.max), _e(MEASURES.get(k, ""))]
            for k, v in s.stats.items()]
    head = ["measure", "median", "90th percentile", "max", "definition"]
    return _table(head, rows, text_cols=(0, 4))


def _band_text(band: tuple[float, float] | None) -> str:
    return "all frequencies" if band is None else f"{band[0]:g} - {band[1]:g} Hz"


def _data_section(frf: FRF, source: str | None) -> str:
    f = frf.freq
    pos = f[f > 0]
    spacing = "&ndash;"
    if f.size > 2:
        d = np.diff(f)
        if np.allclose(d, d[0], rtol=1e-6):
            spacing = f"linear, {d[0]:g} Hz"
        elif pos.size == f.size and np.allclose(np.diff(np.log(f)), np.log(f[1] / f[0]),
                                                rtol=1e-6):
            # points per decade: the intervals, as a grid of N per decade has ratio 10^(1/N)
            spacing = f"logarithmic, {(f.size - 1) / np.log10(f[-1] / f[0]):.4g} per decade"
        else:
            spacing = "irregular"
    mag = np.abs(frf.H)
    rows = [
        ["source", _e(source) if source else "(in memory)"],
        ["outputs", f"{frf.n_out}: " + _e(", ".join(frf.outputs))],
        ["inputs", f"{frf.n_in}: " + _e(", ".join(frf.inputs))],
        ["frequencies", f"{frf.n_freq}, {f[0]:g} - {f[-1]:g} Hz"],
        ["grid", _e(spacing) if spacing != "&ndash;" else spacing],
        ["|H| range", f"{_num(mag.min(), '.3g')} - {_num(mag.max(), '.3g')}"],
        ["noise std given", "yes" if frf.std is not None else "no"],
        ["coherence given", "yes" if frf.coherence is not None else "no"],
    ]
    if frf.coherence is not None:
        rows.append(["coherence min / median",
                     f"{_num(frf.coherence.min(), '.3f')} / "
                     f"{_num(float(np.median(frf.coherence)), '.3f')}"])
    return _table(["item", "value"], rows, text_cols=(0, 1))


def _comparison_table(c: Comparison) -> str:
    head = ["method", "rho(|E|) median", "rho(|E|) p90", "Gershgorin row", "Gershgorin column",
            "RGA number", "off-diagonal energy", "dominant", "cond(Ty)", "cond(Tu)", "rel. error",
            "time [s]", "warnings"]
    rows, classes = [], []
    for r in c.rows:
        if r.summary is None:
            rows.append([_e(r.method)] + ["&ndash;"] * 10 + [_num(r.seconds, ".3f"),
                                                             _e(f"not run: {r.error}")])
        else:
            rows.append([
                _e(r.method) + (" &#9733;" if r.method == c.best else ""),
                _num(r.value("interaction_bound"), ".3g"),
                _num(r.value("interaction_bound", "p90"), ".3g"),
                _num(r.value("gershgorin_row"), ".3g"),
                _num(r.value("gershgorin_column"), ".3g"),
                _num(r.value("rga_number"), ".3g"),
                _num(r.value("offdiagonal_energy"), ".3g"),
                f"{100 * r.summary.dominant_fraction:.0f}%",
                _num(r.cond_Ty, ".3g"), _num(r.cond_Tu, ".3g"), _num(r.rel_error, ".2g"),
                _num(r.seconds, ".3f"), str(len(r.warnings)),
            ])
        classes.append("best" if r.method == c.best else "")
    return _table(head, rows, row_class=classes)


def _method_section(c: Comparison, name: str) -> str:
    dec = c.results[name]
    d = dec.diagnostics
    frf = dec.frf
    chans = [f"c{m + 1}" for m in range(dec.rank)]
    parts = [f'<h3 id="m-{_e(name)}">{_e(name)}</h3>']
    diag_rows = [
        ["method / rank", f"{_e(dec.method)} / {dec.rank}"],
        ["relative error over the band", _num(dec.rel_error, ".3g")],
        ["cond(Ty), cond(Tu)", f"{_num(d.cond_Ty, '.4g')}, {_num(d.cond_Tu, '.4g')}"],
        ["iterations / converged",
         f"{d.n_iter if d.n_iter is not None else '&ndash;'} / {_num(d.converged)}"],
        ["core consistency [%]", _num(d.core_consistency, ".4g")],
        ["largest |cos| between channels", _num(d.max_channel_cosine, ".4g")],
        ["options", _e(", ".join(f"{k}={v!r}" for k, v in dec.options.items()))],
    ]
    parts.append(_table(["diagnostic", "value"], diag_rows, text_cols=(0, 1)))
    parts.append('<div class="grid"><div><b>Ty</b> (n_out &times; r)' +
                 _matrix(dec.Ty, frf.outputs, chans) + "</div><div><b>Tu</b> (r &times; n_in)" +
                 _matrix(dec.Tu, chans, frf.inputs) + "</div></div>")
    parts.append('<div class="grid"><div><b>output transform pinv(Ty)</b> '
                 "(measured outputs &rarr; decoupled)" +
                 _matrix(dec.output_transform, chans, frf.outputs) +
                 "</div><div><b>input transform pinv(Tu)</b> (decoupled &rarr; actuators)" +
                 _matrix(dec.input_transform, frf.inputs, chans) + "</div></div>")
    for note in d.notes:
        parts.append(f'<div class="box">note: {_e(note)}</div>')
    row = c.row(name)
    for w in row.warnings:
        parts.append(f'<div class="warn">warning: {_e(w)}</div>')
    return "".join(parts)


#: Largest plant (channels on its larger side) whose report draws the Bode matrices of every
#: output / input pair. Above, the report shows the interaction map of the raw and decoupled
#: plants and the decoupled loops instead: matplotlib's cost grows with the panels (an 8x8
#: report drew its two 64-panel matrices in about 6 of its 6.6 s, a 16x16 one its two of 256
#: panels in 20-27 s), and a panel of a 16 x 16 matrix is too small to read on the page.
#: :func:`~frfdecouple.plot_bode_matrix` still draws the full matrix of any plant.
REPORT_BODE_MAX_CHANNELS = 8


def _loop_grid(n: int) -> tuple[int, int, tuple[float, float]]:
    """Rows, columns (a near-square grid) and figure size (inches) of ``n`` loop panels."""
    cols = math.ceil(math.sqrt(n))
    rows = math.ceil(n / cols)
    return rows, cols, (min(2.8 * cols + 0.6, 24.0), min(2.1 * rows + 0.8, 30.0))


def _loop_panels(plants: Sequence[FRF], labels: Sequence[str],
                 band: tuple[float, float] | None, fig: Any) -> Any:
    """The diagonal ``|G_mm|`` of each decoupled plant (the SISO loops), one panel a channel
    in a near-square grid (:func:`_loop_grid`), the plants overlaid; the figure."""
    from matplotlib.ticker import NullLocator

    from ._bode import _fixed_layout

    n = min(p.n_out for p in plants)
    rows, cols, _ = _loop_grid(n)
    axes = np.array(fig.subplots(rows, cols, sharex=True, squeeze=False))
    axes[0, 0].set_xscale("log")
    for m in range(n):
        ax = axes[m // cols, m % cols]
        ax.set_yscale("log")
        for k, (p, label) in enumerate(zip(plants, labels, strict=True)):
            keep = p.freq > 0
            mag = np.abs(p.H[m, m, keep])
            ax.plot(p.freq[keep], np.where(mag > 0, mag, np.nan), color=f"C{k % 10}", lw=1.1,
                    label=label if m == 0 else None,
                    marker="o" if keep.sum() == 1 else None, ms=4)  # a point: visible
        if band is not None:
            ax.axvspan(band[0], band[1], color="0.85", alpha=0.4, lw=0)
        ax.set_title(f"loop c{m + 1}", fontsize=8, y=1.0)
        ax.tick_params(labelsize=7)
        ax.grid(True, which="major", alpha=0.3)
        ax.xaxis.set_minor_locator(NullLocator())
        ax.yaxis.set_minor_locator(NullLocator())
    for m in range(n, rows * cols):
        axes[m // cols, m % cols].set_visible(False)
    for j in range(min(cols, n)):  # the lowest panel of each column: m = j + cols k < n
        m = j + cols * ((n - 1 - j) // cols)
        ax = axes[m // cols, j]
        ax.set_xlabel("frequency [Hz]", fontsize=7)
        # above a hidden panel: sharex left it without tick labels, as an inner row
        ax.xaxis.set_tick_params(labelbottom=True)
    axes[0, 0].legend(fontsize=7, loc="best")
    fig.suptitle("decoupled loops |(pinv(Ty) H pinv(Tu))_mm|", fontsize=10)
    # margins in inches (the figure grows with the grid): fractions of a small figure put
    # the suptitle on the first row's panel titles and the x labels below the canvas
    _fixed_layout(fig, rows, cols, title=True)
    return fig


def _plots(c: Comparison) -> tuple[str, str]:
    """(interaction plots HTML, Bode plots HTML)."""
    from matplotlib.figure import Figure

    from ._bode import plot_bode_matrix
    from ._interaction_map import _map_grid, plot_interaction_map
    from ._interaction_plot import plot_interaction

    frf = c.frf
    plants: list[FRF] = []
    labels: list[str] = []
    raw_shown = frf is not None and frf.n_out == frf.n_in
    if raw_shown and frf is not None:
        plants.append(frf)
        labels.append("raw")
    for name, dec in c.results.items():
        if name == "none" and raw_shown:  # identical to the raw plant
            continue
        plants.append(dec.decoupled)
        labels.append(name)
    inter = []
    if plants:
        for measure, caption in (
            ("interaction_bound", "rho(|E|) per frequency: below 1 means generalised diagonal "
                                  "dominance; invariant to channel scaling (the criterion)."),
            ("gershgorin", "Worst row (solid) and column (dashed) Gershgorin ratio per frequency."),
            ("rga_number", "RGA number per frequency (0 for a diagonal or triangular plant)."),
        ):
            ip = plot_interaction(plants, labels=labels, measure=measure,  # type: ignore[arg-type]
                                  band=c.band, fig=Figure(figsize=(10.0, 3.9)))
            inter.append(_figure(ip.figure, caption, f"{measure} plot"))
    bode = []
    if frf is not None and max(frf.n_out, frf.n_in) > REPORT_BODE_MAX_CHANNELS:
        decs = [(n, d.decoupled) for n, d in c.results.items() if n != "none"]
        if plants:
            mp = plot_interaction_map(plants, labels=labels, band=c.band,
                                      fig=Figure(figsize=_map_grid(len(plants))[2]))
            bode.append(_figure(
                mp.figure, f"Interaction map: |G_ij| / |G_jj| (90th percentile over the "
                f"{'band' if c.band is not None else 'frequencies'}, dB) of every pair, the raw "
                "plant and each decoupled plant; dark cells are the couplings left. The plant "
                f"has {max(frf.n_out, frf.n_in)} channels: its Bode matrices (above "
                f"{REPORT_BODE_MAX_CHANNELS} channels) are left out of the report; "
                "plot_bode_matrix draws them.", "interaction map of the raw and decoupled plants"))
        if decs:
            fig = Figure(figsize=_loop_grid(min(d.n_out for _, d in decs))[2])
            _loop_panels([d for _, d in decs], [name for name, _ in decs], c.band, fig)
            bode.append(_figure(fig, "Decoupled loops: the diagonal of each decoupled plant, "
                                     "one panel a channel; the band is shaded.",
                                "decoupled loops"))
        return "".join(inter), "".join(bode)
    if frf is not None:
        size = (min(3.0 * frf.n_in + 1.0, 24.0), min(2.2 * frf.n_out + 0.8, 30.0))
        p = plot_bode_matrix(frf, labels=["raw"], fig=Figure(figsize=size), band=c.band,
                             emphasize_diagonal=True, title="raw plant |H|")
        bode.append(_figure(p.figure, "Raw plant: magnitude of every output / input pair; the "
                                      "band is shaded.", "Bode matrix of the raw plant"))
    groups: dict[tuple[int, int], list[str]] = {}
    for name, dec in c.results.items():
        if name == "none":
            continue
        groups.setdefault((dec.rank, dec.rank), []).append(name)
    for (r, _), names in groups.items():
        size = (min(3.0 * r + 1.0, 24.0), min(2.2 * r + 0.8, 30.0))
        p = plot_bode_matrix([c.results[n].decoupled for n in names], labels=names,
                             fig=Figure(figsize=size), band=c.band, emphasize_diagonal=True,
                             title="decoupled plants pinv(Ty) H pinv(Tu)")
        bode.append(_figure(p.figure, "Decoupled plants of " + ", ".join(names) +
                            ": diagonal panels (shaded) are the SISO loops; off-diagonal panels "
                            "should be small.", "Bode matrix of the decoupled plants"))
    return "".join(inter), "".join(bode)


def render_report(comparison: Comparison, *, title: str | None = None,
                  source: str | None = None, extra_warnings: Sequence[str] = (),
                  blocks: Any = None, bandwidth: float | None = None) -> str:
    """Render a :class:`~frfdecouple.Comparison` as one self-contained HTML page.

    Parameters
    ----------
    comparison : Comparison
        From :func:`~frfdecouple.compare` (it holds the FRF and every result).
    title : str, optional
        Page title; default ``"frfdecouple report"``.
    source : str, optional
        Where the data came from (shown in the data section).
    extra_warnings : sequence of str
        Further warnings to list (for example those issued while reading).
    blocks : BlockDecoupling, optional
        A block decoupling of the same plant (:func:`~frfdecouple.decouple_blocks`),
        shown in its own section with the blocks outlined in its Bode matrix.
    bandwidth : float, optional
        When given (Hz), a loops section: independent loops designed for
        each decoupler at this bandwidth and checked on the raw plant.

    Returns
    -------
    str
        The HTML page: data description, options, raw interaction summary,
        comparison table, interaction plots, Bode matrices before and after
        (above ``REPORT_BODE_MAX_CHANNELS`` channels: the interaction map of the
        raw and decoupled plants and the decoupled loops instead), each method's
        ``Ty``, ``Tu``, transforms and diagnostics, and every warning. PNG images
        are base64-embedded; no external resources.

    Raises
    ------
    TypeError
        When ``comparison`` is not a :class:`~frfdecouple.Comparison`, or ``bandwidth``
        not a real number.
    ValueError
        For a ``bandwidth`` that is not positive or lies outside the span of the trusted
        positive frequencies (as :func:`report`).

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> import numpy as np
    >>> from frfdecouple import FRF, compare, render_report
    >>> f = np.geomspace(1.0, 100.0, 40)
    >>> H = np.array([[1.0, 0.4], [0.3, 2.0]])[:, :, None] / (1 + 1j * f / 10)
    >>> page = render_report(compare(FRF(f, H), methods=("static", "none")))
    >>> page.startswith("<!DOCTYPE html>"), page.count("data:image/png;base64,")
    (True, 5)
    """
    if not isinstance(comparison, Comparison):
        raise TypeError(f"comparison must be a Comparison (from compare()), got "
                        f"{type(comparison).__name__}")
    c = comparison
    frf = c.frf
    if bandwidth is not None:
        # checked here too, as report() does: a string raised Python's "Unknown format code
        # 'g'", and -1, NaN, True or 1e9 Hz rendered a page whose every loop row read "not
        # run: bandwidth must be > 0" (or nothing outside the grid)
        bandwidth = (check_real(bandwidth, "bandwidth", positive=True) if frf is None else
                     check_loops_bandwidth(frf, bandwidth, what="the report's loops section"))
    title = title or "frfdecouple report"
    all_warnings: list[tuple[str, str]] = [("input", w) for w in extra_warnings]
    for r in c.rows:
        all_warnings += [(r.method, w) for w in r.warnings]
        if r.error is not None:
            all_warnings.append((r.method, f"not run: {r.error}"))
    inter_html, bode_html = _plots(c)
    loops_html = ""
    if bandwidth is not None:  # before the verdict: its warnings are counted and listed
        from ._report_loops import loops_section

        loop_warnings: list[tuple[str, str]] = []
        loops_html = loops_section(c, bandwidth, warnings_out=loop_warnings)
        all_warnings += loop_warnings

    parts = ["<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">',
             '<meta name="viewport" content="width=device-width, initial-scale=1">',
             f"<title>{_e(title)}</title><style>{_CSS}</style></head><body><main>",
             f"<h1>{_e(title)}</h1>",
             f'<p class="sub">frfdecouple {_e(__version__)} &middot; band '
             f"{_e(_band_text(c.band))} &middot; SVD/static at {c.at:g} Hz &middot; criterion: "
             f"median {_e(c.criterion)}</p>",
             '<nav><a href="#data">data</a><a href="#options">options</a><a href="#raw">raw '
             'interaction</a><a href="#comparison">comparison</a><a href="#plots">plots</a>'
             '<a href="#bode">Bode</a><a href="#methods">transforms</a>'
             '<a href="#warnings">warnings</a></nav>']
    # verdict
    if c.best is None:
        verdict = "No method could be run on this data."
    else:
        b = c.row(c.best)
        verdict = (f"Best method by the median of {_e(c.criterion)} over the band: "
                   f"<b>{_e(c.best)}</b> ({_num(b.value(c.criterion), '.3g')}")
        if c.raw is not None:
            verdict += f"; raw plant {_num(c.raw.stats[c.criterion].median, '.3g')}"
        verdict += ")."
        if c.best == "none":
            verdict += " No decoupler improves on the raw plant over this band."
    n_warn = len(all_warnings)
    verdict += (f" {n_warn} warning(s), listed below." if n_warn else " No warnings.")
    parts.append(f'<div class="box">{verdict}</div>')

    parts.append('<h2 id="data">Data</h2>')
    parts.append(_data_section(frf, source) if frf is not None else "<p>(no FRF)</p>")

    parts.append('<h2 id="options">Options</h2>')
    opt_rows = [
        ["band", _e(_band_text(c.band))],
        ["frequency for svd / static", f"{c.at:g} Hz"],
        ["methods", _e(", ".join(r.method for r in c.rows))],
        ["criterion", _e(c.criterion)],
        ["tensor options", _e(", ".join(f"{k}={v!r}" for k, v in c.decouple_options.items())
                              or "(defaults)")],
    ]
    parts.append(_table(["option", "value"], opt_rows, text_cols=(0, 1)))

    parts.append('<h2 id="raw">Interaction of the raw plant</h2>')
    if c.raw is not None:
        s = c.raw
        parts.append(f"<p>Over {_e(_band_text(c.band))} ({s.n_freq} frequencies): generalised "
                     f"diagonal dominance (rho(|E|) &lt; 1) at {100 * s.dominant_fraction:.1f}% "
                     "of them.</p>")
        parts.append(_summary_table(s))
    else:
        parts.append("<p>The raw plant is not square: the diagonal-based measures are "
                     "defined only for the decoupled plants below.</p>")

    parts.append('<h2 id="comparison">Comparison of decouplers</h2>')
    parts.append("<p>Interaction statistics of each decoupled plant over the band (medians "
                 "unless stated), conditioning of the transforms and the time each method took. "
                 "&#9733; marks the best method by the criterion.</p>")
    parts.append(_comparison_table(c))

    parts.append('<h2 id="plots">Interaction against frequency</h2>')
    parts.append(inter_html or "<p>(nothing to plot)</p>")
    large = frf is not None and max(frf.n_out, frf.n_in) > REPORT_BODE_MAX_CHANNELS
    parts.append('<h2 id="bode">' + ("Interaction map and decoupled loops" if large else
                                     "Bode matrices before and after") + "</h2>")
    parts.append(bode_html or "<p>(nothing to plot)</p>")

    if blocks is not None:
        from ._blocks import block_section_html

        parts.append('<h2 id="blocks">Block decoupling</h2>')
        parts.append(block_section_html(blocks))
    parts.append('<h2 id="methods">Recovered transforms and diagnostics</h2>')
    for name in c.results:
        parts.append(_method_section(c, name))

    if bandwidth is not None:
        parts.append('<h2 id="loops">Independent loops</h2>')
        parts.append(loops_html)

    parts.append('<h2 id="warnings">Warnings</h2>')
    if all_warnings:
        parts += [f'<div class="warn"><b>{_e(src)}</b>: {_e(w)}</div>'
                  for src, w in all_warnings]
    else:
        parts.append('<div class="ok">No warnings were issued.</div>')
    parts.append("</main></body></html>")
    return "\n".join(parts)


def write_report(comparison: Comparison, path: str | os.PathLike[str], *,
                 title: str | None = None, source: str | None = None,
                 extra_warnings: Sequence[str] = (), force: bool = False,
                 blocks: Any = None, bandwidth: float | None = None) -> Path:
    """Write :func:`render_report` to ``path`` atomically; refuses to overwrite unless ``force``.

    Parameters
    ----------
    comparison : Comparison
        From :func:`~frfdecouple.compare`.
    path : str or path
        The HTML file to write (its folder must exist).
    title, source, extra_warnings, blocks, bandwidth
        As in :func:`render_report`.
    force : bool
        Overwrite an existing file.

    Returns
    -------
    Path
        The path written.

    Raises
    ------
    TypeError
        When ``comparison`` is not a :class:`~frfdecouple.Comparison` (and as
        :func:`render_report` for ``bandwidth``).
    ValueError
        As :func:`render_report` for ``bandwidth``.
    FileExistsError
        When ``path`` exists and ``force`` is false.
    FileNotFoundError
        When the folder of ``path`` does not exist.
    """
    out = check_output_path(path, force=force)
    page = render_report(comparison, title=title, source=source, extra_warnings=extra_warnings,
                         blocks=blocks, bandwidth=bandwidth)
    with atomic_path(out) as tmp:
        tmp.write_text(page, encoding="utf-8")
    return out


def report(
    frf: Any,
    path: str | os.PathLike[str],
    *,
    band: tuple[float, float] | None = None,
    at: float | None = None,
    methods: Sequence[str] = ("tensor", "svd", "static", "none"),
    criterion: str = "interaction_bound",
    decouple_options: Mapping[str, Any] | None = None,
    title: str | None = None,
    source: str | None = None,
    force: bool = False,
    bandwidth: float | None = None,
) -> Comparison:
    """Compare decouplers on ``frf`` and write the self-contained HTML report to ``path``.

    Runs :func:`~frfdecouple.compare` (same ``band``, ``at``, ``methods``,
    ``criterion``, ``decouple_options``) and writes :func:`render_report`
    atomically. The output path is checked before anything is computed.

    Parameters
    ----------
    frf : FRF or control.FrequencyResponseData
    path : str or path-like
        Output ``.html`` file.
    band, at, methods, criterion, decouple_options
        As for :func:`~frfdecouple.compare`.
    title : str, optional
        Page title.
    source : str, optional
        Where the data came from (shown in the report).
    force : bool
        Overwrite an existing file.
    bandwidth : float, optional
        Add a loops section at this bandwidth (Hz), see :func:`render_report`.

    Returns
    -------
    Comparison
        The comparison shown in the report.

    Raises
    ------
    TypeError
        When ``frf`` is neither an :class:`FRF` nor a python-control
        ``FrequencyResponseData``, and the type errors of
        :func:`~frfdecouple.compare`.
    FileExistsError
        When ``path`` exists and ``force`` is false.
    FileNotFoundError
        When the folder of ``path`` does not exist.
    ValueError
        For a ``bandwidth`` outside the span of the trusted positive
        frequencies (or not positive), and the errors of
        :func:`~frfdecouple.compare`.

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> import os, tempfile
    >>> import numpy as np
    >>> from frfdecouple import FRF, report
    >>> f = np.geomspace(1.0, 100.0, 40)
    >>> H = np.array([[1.0, 0.4], [0.3, 2.0]])[:, :, None] / (1 + 1j * f / 10)
    >>> out = os.path.join(tempfile.mkdtemp(), "report.html")
    >>> report(FRF(f, H), out, methods=("static", "none")).best
    'static'
    """
    check_output_path(path, force=force)
    frf = _coerce_frf(frf)
    if bandwidth is not None:  # checked before anything is computed, as the path is
        bandwidth = check_loops_bandwidth(frf, bandwidth, what="the report's loops section")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        comp = compare(frf, band=band, at=at, methods=methods, criterion=criterion,
                       decouple_options=decouple_options)
        if comp.frf is not None and comp.frf.n_out == comp.frf.n_in:
            interaction_summary(comp.frf, comp.band)  # zero-diagonal warnings of the raw plant
    known = {w for r in comp.rows for w in r.warnings}
    extra = []
    for w in caught:
        text = str(w.message)
        if text not in known and text not in extra:
            extra.append(text)
    write_report(comp, path, title=title, source=source, extra_warnings=extra, force=force,
                 bandwidth=bandwidth)
    return comp
