"""Adversarial checks of the plots on odd but legal data, and of their argument checks.

Each case draws the figure completely (``savefig``) with warnings as errors, so a
RuntimeWarning or a layout UserWarning reaching the user fails, and checks that a refused
plot leaves no pyplot figure open.
"""

from __future__ import annotations

import io
import warnings

import matplotlib
import numpy as np
import pytest

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402

import frfdecouple as fd  # noqa: E402
from frfdecouple import FRF  # noqa: E402
from frfdecouple.presentation import (  # noqa: E402
    interaction_map,
    plot_bode_matrix,
    plot_interaction,
    plot_interaction_map,
    plot_loops,
)
from frfdecouple.presentation._interaction_map import MAP_TICK_CHARS  # noqa: E402

F = np.geomspace(1.0, 100.0, 30)
H = np.array([[1.0, 0.3], [0.2, 1.0]])[:, :, None] / (1 + 1j * F)


@pytest.fixture(autouse=True)
def _strict_and_closed():
    plt.close("all")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        yield
    plt.close("all")


def _draw(p) -> None:
    p.figure.savefig(io.BytesIO(), format="png", dpi=40)


@pytest.mark.parametrize("fn", [plot_bode_matrix, plot_interaction, plot_interaction_map])
def test_frfs_not_iterable_is_a_type_error(fn):
    # list(5): "'int' object is not iterable"
    with pytest.raises(TypeError, match="frfs must be an FRF or a sequence of FRF, got int"):
        fn(5)
    assert plt.get_fignums() == []


@pytest.mark.parametrize("fn", [plot_interaction, plot_interaction_map])
def test_fig_not_a_figure_is_a_type_error(fn):
    # AttributeError: 'int' object has no attribute 'clf'
    with pytest.raises(TypeError, match="fig must be a matplotlib Figure"):
        fn(FRF(F, H), fig=5)


def test_plot_loops_fig_not_a_figure():
    ex = fd.examples.paper_example(n_freq=60)
    des = fd.design_loops(fd.apply(ex.frf, ex.Ty, ex.Tu), 20.0)
    check = fd.check_loops(ex.frf, des)
    with pytest.raises(TypeError, match="fig must be a matplotlib Figure"):
        plot_loops(check, des, fig=5)  # AttributeError: ... no attribute 'clear'
    assert plt.get_fignums() == []


@pytest.mark.parametrize("band, exc, match", [
    ((1.0, np.inf), ValueError, "band high edge must be finite"),  # drew a RuntimeWarning
    ((-5.0, 5.0), ValueError, "band low edge must be >= 0"),  # accepted
    ((1.0, 5.0, 7.0), TypeError, "band must be a pair"),  # accepted, third edge ignored
    ((np.nan, 5.0), ValueError, "band low edge must be finite"),
])
def test_plot_interaction_band_as_the_bode_plot(band, exc, match):
    with pytest.raises(exc, match=match):
        plot_interaction(FRF(F, H), band=band)


def test_plot_interaction_measure_not_a_string():
    with pytest.raises(ValueError, match="measure must be one of"):
        plot_interaction(FRF(F, H), measure=["gershgorin"])  # "unhashable type: 'list'"


def test_interaction_map_ratio_past_float_max_is_clipped_silently():
    # |G_10| / |G_00| = 1e300 / 1e-300 overflowed: a RuntimeWarning from the division
    G = np.array([[1e-300, 1.0], [1e300, 1.0]])[:, :, None] * np.ones(F.size)
    v = interaction_map(FRF(F, G))
    assert v[1, 0] == 1e300 and v[0, 1] == pytest.approx(1.0)
    _draw(plot_interaction_map(FRF(F, G)))


def test_interaction_map_long_names_are_cut_in_the_ticks():
    # 300-character names: constrained_layout gave up (UserWarning, collapsed axes)
    names = ["in" + "x" * 300, "in2"]
    p = plot_interaction_map(FRF(F, H, inputs=names, outputs=["o" * 300 + "$", "y"]))
    _draw(p)
    ticks = [t.get_text() for t in p.axes[0].get_xticklabels()]
    assert ticks[0] == "in" + "x" * (MAP_TICK_CHARS - 3) + "\N{HORIZONTAL ELLIPSIS}"
    assert ticks[1] == "in2"
    assert len(p.axes[0].get_yticklabels()[0].get_text()) == MAP_TICK_CHARS


ZERO = H.copy()
ZERO[0, 1] = 0.0


@pytest.mark.parametrize("name, frf", [
    # (0 Hz bins, one frequency, 1x1 plants and names with $ are tests/test_stress_cli.py's)
    ("zero panel and 0 Hz", FRF(np.linspace(0.0, 100.0, 30), ZERO)),
    ("zero plant", FRF(F, 0 * H)),
    ("huge", FRF(F, H * 1e300)),
    ("tiny", FRF(F, H * 1e-300)),
    ("long names", FRF(F, H, inputs=["<&>" * 100, "b"], outputs=['"q"' * 100, "$a$"])),
])
def test_square_plants_odd_but_legal(name, frf):
    _draw(plot_bode_matrix(frf, band=(0.0, 10.0)))
    for measure in ("interaction_bound", "gershgorin"):
        _draw(plot_interaction(frf, measure=measure, band=(0.0, 10.0)))
    _draw(plot_interaction_map(frf))


def test_many_channels_and_non_square():
    big = FRF(F, np.eye(20)[:, :, None] + 0.01 * np.ones((20, 20, 1)) / (1 + 1j * F))
    p = plot_interaction_map(big, labels=["a"])
    _draw(p)
    assert p.values[0].shape == (20, 20)
    _draw(plot_bode_matrix(FRF(F, np.ones((2, 3, F.size)) / (1 + 1j * F))))


@pytest.mark.parametrize("bandwidth, exc, match", [
    ("x", TypeError, "bandwidth must be a real number"),  # "Unknown format code 'g'"
    (True, TypeError, "bandwidth must be a real number"),
    (-1.0, ValueError, "bandwidth must be > 0"),  # a page of "not run" loop rows
    (np.nan, ValueError, "bandwidth must be finite"),
    (1e9, ValueError, "outside the grid's trusted positive frequencies"),
])
def test_render_report_checks_bandwidth_as_report_does(bandwidth, exc, match, tmp_path):
    G = np.array([[1.0, 0.4], [0.3, 2.0]])[:, :, None] / (1 + 1j * F / 10)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        c = fd.compare(FRF(F, G), methods=("static", "none"))
    with pytest.raises(exc, match=match):
        fd.render_report(c, bandwidth=bandwidth)
    with pytest.raises(exc, match=match):
        fd.write_report(c, tmp_path / "r.html", bandwidth=bandwidth)
    assert not (tmp_path / "r.html").exists() and plt.get_fignums() == []


def test_report_comparison_numbers_are_the_librarys():
    import html as html_lib
    import re

    G = np.array([[1.0, 0.4], [0.3, 2.0]])[:, :, None] / (1 + 1j * F / 10)
    G = G + np.array([[0.0, 0.2], [0.1, 0.0]])[:, :, None] / (1 + 1j * F / 50) ** 2
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        c = fd.compare(FRF(F, G, inputs=["a<b", 'c"d'], outputs=["$x", "y&z"]),
                       methods=("static", "none"))
        page = fd.render_report(c)
    table = page[page.index("<th") - 30:]
    for r in c.rows:
        row = re.search(r"<tr[^>]*><td class=\"l\">" + re.escape(html_lib.escape(r.method))
                        + r"(?: &#9733;)?</td>(.*?)</tr>", table)
        assert row is not None, r.method
        cells = [html_lib.unescape(x) for x in re.findall(r"<td[^>]*>(.*?)</td>", row.group(1))]
        assert cells[0] == format(r.value("interaction_bound"), ".3g")
        assert cells[1] == format(r.value("interaction_bound", "p90"), ".3g")
        assert cells[4] == format(r.value("rga_number"), ".3g")
        assert cells[7] == format(r.cond_Ty, ".3g") and cells[8] == format(r.cond_Tu, ".3g")
    # the data section's names are escaped, never raw
    assert "a<b" not in page and "a&lt;b" in page and "y&amp;z" in page


@pytest.mark.parametrize("labels, legend", [
    ([None], []),  # "No artists with labels found to put in legend"
    (["_hidden"], []),  # matplotlib never lists a name that starts with '_'
    ([None, "b"], ["b"]),
    (["a", "b"], ["a", "b"]),
])
def test_bode_legend_only_for_labels_that_name_a_line(labels, legend):
    frfs = [FRF(F, H), FRF(F, 2 * H)][:len(labels)]
    p = plot_bode_matrix(frfs, labels=labels)
    _draw(p)
    box = p.figure.axes[0].get_legend()
    assert ([t.get_text() for t in box.get_texts()] if box is not None else []) == legend
