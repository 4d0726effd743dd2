"""The interaction map (one cell per pair) and the report's figures for large plants."""

from __future__ import annotations

import re

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
import pytest  # noqa: E402
from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from frfdecouple import FRF, InteractionMapPlot, compare, plot_interaction_map  # noqa: E402
from frfdecouple.examples import planted_system  # noqa: E402
from frfdecouple.presentation import _report, interaction_map  # noqa: E402

ALT_RE = re.compile(r'<img alt="([^"]*)"')


def _ramp_plant(n: int = 3, k: int = 11) -> tuple[FRF, np.ndarray]:
    """|G_ij(f_m)| / |G_jj(f_m)| = c_ij (m + 1) for i != j, the diagonal 2 + j (complex
    phases that must not matter): the ratios of every frequency known exactly."""
    rng = np.random.default_rng(4)
    f = np.geomspace(1.0, 100.0, k)
    c = rng.uniform(0.01, 1.0, (n, n))
    m = np.arange(1, k + 1, dtype=float)
    diag = 2.0 + np.arange(n, dtype=float)
    mag = c[:, :, None] * diag[None, :, None] * m[None, None, :]
    idx = np.arange(n)
    mag[idx, idx] = diag[:, None]
    H = mag * np.exp(1j * rng.uniform(-np.pi, np.pi, mag.shape))
    ratios = c[:, :, None] * m[None, None, :]
    return FRF(f, H), ratios


@pytest.mark.parametrize("statistic, reduce", [
    ("median", lambda r: np.median(r, axis=2)),
    ("p90", lambda r: np.quantile(r, 0.9, axis=2)),
    ("max", lambda r: r.max(axis=2)),
])
def test_the_map_is_the_statistic_of_the_ratios_to_the_column_diagonal(statistic, reduce):
    frf, ratios = _ramp_plant()
    got = interaction_map(frf, statistic=statistic)
    want = reduce(ratios)
    off = ~np.eye(3, dtype=bool)
    np.testing.assert_allclose(got[off], want[off], rtol=1e-13)
    assert np.all(np.isnan(np.diag(got)))


def test_the_band_restricts_the_frequencies():
    frf, ratios = _ramp_plant()
    band = (float(frf.freq[2]), float(frf.freq[6]))
    got = interaction_map(frf, band=band, statistic="max")
    off = ~np.eye(3, dtype=bool)
    np.testing.assert_allclose(got[off], ratios[:, :, 6][off], rtol=1e-13)
    # median over the five frequencies 2..6: the ramp's middle one, m = 5
    med = interaction_map(frf, band=band, statistic="median")
    np.testing.assert_allclose(med[off], ratios[:, :, 4][off], rtol=1e-13)


def test_a_zero_diagonal_entry_gives_the_top_of_the_scale_not_a_crash():
    frf, _ = _ramp_plant(k=3)
    H = np.array(frf.H)
    H[1, 1, :] = 0.0  # column 1 has no diagonal anywhere: its ratios are inf, clipped
    got = interaction_map(FRF(frf.freq, H), statistic="median")
    assert got[0, 1] == got[2, 1] == 1e300
    assert np.isfinite(got[1, 0]) and got[1, 0] < 1e300
    # the colour scale keeps the finite ratios' top; the clipped cells take the top colour
    p = plot_interaction_map(FRF(frf.freq, H), statistic="median", fig=Figure())
    finite = p.values[0][np.isfinite(p.values[0]) & (p.values[0] < 1e300)]
    assert p.images[0].get_clim()[1] == pytest.approx(20 * np.log10(finite.max()))


@settings(max_examples=25, deadline=None)
@given(st.permutations(range(4)))
def test_relabelling_the_channels_permutes_the_map(perm):
    """The same permutation of outputs and inputs (the same channel pairing) permutes the
    map's rows and columns: each cell depends on its own pair only."""
    rng = np.random.default_rng(0)
    f = np.geomspace(1.0, 10.0, 7)
    H = rng.standard_normal((4, 4, 7)) + 1j * rng.standard_normal((4, 4, 7))
    p = np.array(perm)
    a = interaction_map(FRF(f, H), statistic="p90")
    b = interaction_map(FRF(f, H[p][:, p]), statistic="p90")
    np.testing.assert_array_equal(b, a[p][:, p])


@pytest.mark.parametrize("call, exc, match", [
    (lambda f: interaction_map(FRF(f.freq, f.H[:2])), ValueError, "needs a square plant"),
    (lambda f: interaction_map(f.H), TypeError, "frf must be an FRF"),
    (lambda f: interaction_map(f, statistic="mean"), ValueError,
     "statistic must be one of median, p90, max, got 'mean'"),
    (lambda f: interaction_map(f, band=(1e4, 1e5)), ValueError, "lies outside the data"),
    (lambda f: interaction_map(f, band=5.0), TypeError, "band must be a pair"),
    (lambda f: plot_interaction_map([]), ValueError, "frfs is empty"),
    (lambda f: plot_interaction_map([f, f.H]), TypeError, r"frfs\[1\] must be an FRF"),
    (lambda f: plot_interaction_map([f, FRF(f.freq, f.H[:2])]), ValueError,
     r"frfs\[1\] is 2 x 3: the interaction map needs square plants"),
    (lambda f: plot_interaction_map([f], labels=["a", "b"]), ValueError,
     "labels must have 1 entries"),
])
def test_bad_input_is_refused_with_a_clear_error(call, exc, match):
    frf, _ = _ramp_plant()
    with pytest.raises(exc, match=match):
        call(frf)


def test_the_plot_shows_the_map_in_db_on_one_scale():
    frf, ratios = _ramp_plant()
    small = FRF(frf.freq, np.array(frf.H) * np.where(np.eye(3, dtype=bool), 1.0, 0.1)[:, :, None])
    fig = Figure()
    p = plot_interaction_map([frf, small], labels=["raw", "decoupled"], fig=fig)
    assert isinstance(p, InteractionMapPlot) and p.figure is fig and len(p.axes) == 2
    for v, item in zip(p.values, (frf, small), strict=True):
        np.testing.assert_array_equal(v, interaction_map(item))
    top = 20 * np.log10(np.nanmax(p.values[0]))  # the larger plant's largest ratio
    for im, v in zip(p.images, p.values, strict=True):
        assert im.get_clim() == pytest.approx((top - 80.0, top))
        shown = np.ma.getdata(im.get_array())
        np.testing.assert_allclose(shown[~np.eye(3, dtype=bool)],
                                   20 * np.log10(v[~np.eye(3, dtype=bool)]))
        assert np.all(np.ma.getmaskarray(im.get_array())[np.eye(3, dtype=bool)])
    assert [a.get_title() for a in p.axes] == ["raw", "decoupled"]


@pytest.fixture(scope="module")
def large_comparison():
    frf = planted_system(3, 3, 200, noise=1e-3, cond=3.0, seed=1).frf
    return compare(frf, methods=("tensor", "svd", "none"))


def test_a_large_plant_report_shows_the_map_and_the_loops_not_the_bode_matrices(
        monkeypatch: pytest.MonkeyPatch, large_comparison) -> None:
    """Above REPORT_BODE_MAX_CHANNELS channels (lowered to 2 here: a 3 x 3 plant counts as
    large) the two Bode matrices give way to the interaction map and the decoupled loops,
    and the page says where the full matrices are."""
    monkeypatch.setattr(_report, "REPORT_BODE_MAX_CHANNELS", 2)
    page = _report.render_report(large_comparison)
    alts = ALT_RE.findall(page)
    assert alts == ["interaction_bound plot", "gershgorin plot", "rga_number plot",
                    "interaction map of the raw and decoupled plants", "decoupled loops"]
    assert "plot_bode_matrix draws them" in page and "has 3 channels" in page
    assert '<h2 id="bode">Interaction map and decoupled loops</h2>' in page
    # at the threshold itself: the Bode matrices, as before
    monkeypatch.setattr(_report, "REPORT_BODE_MAX_CHANNELS", 3)
    page = _report.render_report(large_comparison)
    assert ALT_RE.findall(page)[3:] == ["Bode matrix of the raw plant",
                                        "Bode matrix of the decoupled plants"]
    assert '<h2 id="bode">Bode matrices before and after</h2>' in page


def test_the_loop_panels_are_the_diagonals_of_the_decoupled_plants(large_comparison) -> None:
    decs = [large_comparison.results[n].decoupled for n in ("tensor", "svd")]
    fig = _report._loop_panels(decs, ["tensor", "svd"], None, Figure())
    axes = [a for a in fig.axes if a.get_visible()]
    assert len(axes) == 3 and [a.get_title() for a in axes] == ["loop c1", "loop c2", "loop c3"]
    for m, ax in enumerate(axes):
        keep = decs[0].freq > 0
        np.testing.assert_array_equal(ax.lines[0].get_ydata(),
                                      np.abs(decs[0].H[m, m, keep]))
        np.testing.assert_array_equal(ax.lines[1].get_ydata(),
                                      np.abs(decs[1].H[m, m, keep]))
    # a 2 x 2 grid, the fourth panel hidden: the lowest panel of each column is labelled
    assert [a.get_xlabel() for a in axes] == ["", "frequency [Hz]", "frequency [Hz]"]


def test_a_non_square_large_plant_maps_its_decoupled_plants_only(
        monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(_report, "REPORT_BODE_MAX_CHANNELS", 2)
    frf = planted_system(3, 4, 200, noise=1e-3, cond=3.0, seed=2).frf
    c = compare(frf, methods=("tensor", "none"))
    page = _report.render_report(c)
    assert ALT_RE.findall(page)[-2:] == ["interaction map of the raw and decoupled plants",
                                         "decoupled loops"]
