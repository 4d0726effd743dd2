"""Interaction plot, HTML report (rendered in headless Chromium) and the report CLI."""

from __future__ import annotations

import base64
import html
import re
import subprocess

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
import pytest  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from frfdecouple import (  # noqa: E402
    FRF,
    Comparison,
    InteractionPlot,
    compare,
    examples,
    interaction_bound,
    plot_interaction,
    render_report,
    report,
    write_report,
)

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
IMG_RE = re.compile(r'<img[^>]*\ssrc="([^"]*)"')


def _siso(f: np.ndarray, fn: float, zeta: float) -> np.ndarray:
    s = 2j * np.pi * f
    w = 2 * np.pi * fn
    return w**2 / (s**2 + 2 * zeta * w * s + w**2)


@pytest.fixture(scope="module")
def paper() -> FRF:
    return examples.paper_example(n_freq=400).frf


@pytest.fixture(scope="module")
def comparison(paper: FRF) -> Comparison:
    return compare(paper, band=(1.0, 200.0))


@pytest.fixture(scope="module")
def page(comparison: Comparison) -> str:
    return render_report(comparison, title="Paper <example>", source="paper_example(400)")


def _worse_plant() -> FRF:
    """Nearly diagonal plant whose coupling resonates at 20 Hz: static inversion there hurts."""
    f = np.geomspace(1.0, 200.0, 150)
    H = np.zeros((2, 2, f.size), complex)
    H[0, 0] = _siso(f, 8.0, 0.3)
    H[1, 1] = _siso(f, 80.0, 0.3)
    H[0, 1] = H[1, 0] = 0.05 * _siso(f, 20.0, 0.005)
    return FRF(f, H)


# -- plot_interaction ------------------------------------------------------------------
@pytest.mark.parametrize("measure,n_lines", [("interaction_bound", 1), ("gershgorin", 2),
                                             ("rga_number", 1)])
def test_plot_interaction_overlays_plants(comparison, measure, n_lines):
    plants = [comparison.frf, comparison.results["tensor"].decoupled,
              comparison.results["svd"].decoupled]
    p = plot_interaction(plants, labels=["raw", "tensor", "svd"], measure=measure,
                         band=(1.0, 200.0))
    assert isinstance(p, InteractionPlot)
    assert len(p.lines) == 3 and all(len(ls) == n_lines for ls in p.lines)
    assert p.axes.get_xscale() == "log" and p.axes.get_yscale() == "log"
    assert p.axes.get_xlabel() == "frequency [Hz]"
    # the raw curve is the measure itself (frequency in Hz on x)
    x, y = p.lines[0][0].get_data()
    np.testing.assert_allclose(x, comparison.frf.freq)
    if measure == "interaction_bound":
        np.testing.assert_allclose(y, interaction_bound(comparison.frf))
    # the band is shaded: one polygon spanning 1-200 Hz
    spans = [pt for pt in p.axes.patches if pt.get_label() == "band"]
    assert len(spans) == 1
    bb = spans[0].get_bbox()  # a Rectangle in data coordinates along x
    assert bb.x0 == pytest.approx(1.0) and bb.x1 == pytest.approx(200.0)
    legend = [t.get_text() for t in p.axes.get_legend().get_texts()]
    assert "tensor" in " ".join(legend)


def test_plot_interaction_gaps_for_zero_and_inf_and_reuses_figure():
    f = np.array([0.0, 1.0, 2.0, 3.0])
    H = np.repeat(np.array([[1.0, 0.5], [0.5, 1.0]], complex)[:, :, None], 4, axis=2)
    H[0, 0, 2] = 0  # inf at 2 Hz
    fig = Figure()
    p = plot_interaction(FRF(f, H), fig=fig)
    assert p.figure is fig
    x, y = p.lines[0][0].get_data()
    np.testing.assert_array_equal(x, [1.0, 2.0, 3.0])  # 0 Hz left out of the log axis
    assert np.isnan(y[1]) and np.isfinite(y[[0, 2]]).all()


def test_plot_interaction_errors():
    f = np.linspace(1.0, 10.0, 5)
    sq = FRF(f, np.ones((2, 2, 5)))
    with pytest.raises(ValueError, match="measure must be one of"):
        plot_interaction(sq, measure="mu")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="frfs is empty"):
        plot_interaction([])
    with pytest.raises(ValueError, match=r"frfs\[1\] is 2x3; interaction measures need square"):
        plot_interaction([sq, FRF(f, np.ones((2, 3, 5)))])
    with pytest.raises(ValueError, match="labels must have 1 entries"):
        plot_interaction(sq, labels=["a", "b"])
    with pytest.raises(TypeError, match=r"frfs\[0\] must be an FRF"):
        plot_interaction([np.ones((2, 2, 5))])
    with pytest.raises(ValueError, match="low < high"):
        plot_interaction(sq, band=(5.0, 1.0))


# -- report content ---------------------------------------------------------------------
def _images(page: str) -> list[str]:
    return IMG_RE.findall(page)


@pytest.mark.slow
def test_report_is_self_contained_with_png_images(page):
    assert page.startswith("<!DOCTYPE html>")
    srcs = _images(page)
    assert len(srcs) == page.count("<img") == 5  # 3 interaction plots, raw and decoupled Bode
    for src in srcs:
        assert src.startswith("data:image/png;base64,")
        raw = base64.b64decode(src.split(",", 1)[1], validate=True)
        assert raw[:8] == PNG_MAGIC and len(raw) > 5000
    lowered = page.lower()
    for forbidden in ("http://", "https://", "<script", "<link", "@import", "url("):
        assert forbidden not in lowered, forbidden


@pytest.mark.slow
def test_report_content(page, comparison, paper):
    assert "<title>Paper &lt;example&gt;</title>" in page  # escaped
    for anchor in ("data", "options", "raw", "comparison", "plots", "bode", "methods", "warnings"):
        assert f'id="{anchor}"' in page
    # data description and options
    assert "paper_example(400)" in page and "400, 0.1 - 1000 Hz" in page
    assert "1 - 200 Hz" in page and f"{comparison.at:g} Hz" in page
    # raw interaction summary with its values
    raw = comparison.raw.stats["interaction_bound"]
    assert format(raw.median, ".4g") in page and format(raw.p90, ".4g") in page
    # comparison table: every method, best highlighted
    assert '<tr class="best"><td class="l">tensor &#9733;' in page
    for r in comparison.rows:
        assert format(r.value("interaction_bound"), ".3g") in page
    # recovered transforms of every method, their inverses and diagnostics
    for name, dec in comparison.results.items():
        assert f'id="m-{name}"' in page
        for v in dec.Ty.ravel():
            assert format(v, "+.4f") in page
        for v in np.linalg.pinv(dec.Tu).ravel():
            assert format(v, "+.4f") in page
    assert "core consistency" in page and "cond(Ty), cond(Tu)" in page
    assert "No warnings were issued." in page


@pytest.mark.slow
def test_report_lists_every_warning():
    c = compare(_worse_plant(), at=20.0, methods=("static", "none"))
    texts = [w for r in c.rows for w in r.warnings]
    assert any("less diagonally dominant" in w for w in texts)
    page = render_report(c, extra_warnings=("read: <odd> header",))
    for w in texts:
        assert html.escape(w, quote=True) in page
    assert "read: &lt;odd&gt; header" in page
    assert f"{len(texts) + 1} warning(s)" in page


@pytest.mark.slow
def test_report_non_square_plant():
    rng = np.random.default_rng(0)
    f = np.geomspace(1.0, 100.0, 80)
    S = np.stack([_siso(f, 5.0, 0.1), _siso(f, 40.0, 0.1)])
    H = np.einsum("im,mf,mj->ijf", rng.standard_normal((3, 2)), S, rng.standard_normal((2, 2)))
    c = compare(FRF(f, H), methods=("svd", "static"))
    page = render_report(c)
    assert "The raw plant is not square" in page
    assert "static</b>: not run" in page
    assert len(_images(page)) == 5  # 3 interaction plots (svd), raw and decoupled Bode


@pytest.mark.slow
def test_write_report_and_report_files(tmp_path, comparison, paper):
    out = tmp_path / "r.html"
    assert write_report(comparison, out) == out
    assert out.read_text(encoding="utf-8").startswith("<!DOCTYPE html>")
    with pytest.raises(FileExistsError, match="exists; pass --force"):
        write_report(comparison, out)
    with pytest.raises(FileExistsError, match="exists"):
        report(paper, out, methods=("none",))  # checked before computing
    c = report(paper, out, methods=("none",), force=True)
    assert [r.method for r in c.rows] == ["none"]
    assert len(_images(out.read_text(encoding="utf-8"))) == 4  # no decoupled Bode for "none"
    with pytest.raises(FileNotFoundError, match="does not exist"):
        report(paper, tmp_path / "missing" / "r.html")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.html"]  # no temp files left
    with pytest.raises(TypeError, match="comparison must be a Comparison"):
        render_report(paper)  # type: ignore[arg-type]


# -- headless Chromium (the `chromium` fixture of conftest.py) ------------------------------
@pytest.mark.slow
def test_report_renders_in_headless_chromium(tmp_path, page, chromium):
    report_file = tmp_path / "report.html"
    report_file.write_text(page, encoding="utf-8")
    # A test-only copy with a probe that records, after load, how many images decoded;
    # the report itself contains no script.
    probe = ("<script>window.addEventListener('load', function () {"
             "var imgs = Array.prototype.slice.call(document.images);"
             "var ok = imgs.filter(function (i) { return i.complete && i.naturalWidth > 0; });"
             "document.body.setAttribute('data-images', imgs.length + '/' + ok.length);"
             "});</script></body>")
    probed = tmp_path / "probed.html"
    probed.write_text(page.replace("</body>", probe), encoding="utf-8")
    dom = subprocess.run(chromium.command(tmp_path / "p1", "--dump-dom", probed.as_uri()),
                         capture_output=True, text=True, timeout=180)
    assert dom.returncode == 0, dom.stderr[-2000:]
    m = re.search(r'data-images="(\d+)/(\d+)"', dom.stdout)
    assert m is not None, dom.stdout[:500]
    assert m.group(1) == m.group(2) == "5"
    assert "Comparison of decouplers" in dom.stdout
    shot = tmp_path / "shot.png"
    done = subprocess.run(chromium.command(tmp_path / "p2", "--window-size=1280,2400",
                                          "--hide-scrollbars", f"--screenshot={shot}",
                                          report_file.as_uri()),
                          capture_output=True, text=True, timeout=180)
    assert done.returncode == 0, done.stderr[-2000:]
    data = shot.read_bytes()
    assert data[:8] == PNG_MAGIC
    import matplotlib.image as mpimg

    img = mpimg.imread(str(shot))
    assert img.shape[0] == 2400 and img.shape[1] == 1280
    # not a blank page: a good share of pixels differ from the background
    dark = np.mean(img[:, :, :3].mean(axis=2) < 0.8)
    assert dark > 0.02


@pytest.mark.parametrize(("require", "outcome"), [("", "skip"), ("0", "skip"), ("1", "fail")])
def test_missing_chromium_skips_with_the_command_or_fails_when_required(monkeypatch, tmp_path,
                                                                        require, outcome):
    from conftest import REQUIRE_CHROMIUM, require_chromium

    monkeypatch.setenv("PATH", str(tmp_path))  # no chromium on this PATH
    monkeypatch.setenv(REQUIRE_CHROMIUM, require)
    expected = pytest.fail.Exception if outcome == "fail" else pytest.skip.Exception
    with pytest.raises(expected,
                       match=r"install the Debian package `chromium`, which `\.ci/run` provisions"):
        require_chromium()


# -- CLI -------------------------------------------------------------------------------
@pytest.mark.slow
def test_cli_report(tmp_path, paper, cli):
    from frfdecouple import save

    src = tmp_path / "plant.npz"
    save(paper, src)
    done = cli("report", str(src), "--band", "1", "200", "--methods", "tensor", "static",
                "none", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert "best: tensor" in done.stdout and "wrote report.html" in done.stderr
    text = (tmp_path / "report.html").read_text(encoding="utf-8")  # the default -o
    assert len(_images(text)) == 5 and "plant.npz" in text
    again = cli("report", str(src), "-o", "report.html", cwd=tmp_path)
    assert again.returncode == 2 and "exists; pass --force" in again.stderr
    bad = cli("report", str(src), "-o", "x.html", "--methods", "magic", cwd=tmp_path)
    assert bad.returncode == 2 and "unknown method" in bad.stderr
    assert not (tmp_path / "x.html").exists()
