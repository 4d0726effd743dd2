"""Adversarial pass over the command line and the presentation layer: what a user gets
wrong (paths, extensions, contradictory options), odd signal names, and figures left open.

Each test names the defect it guards against; all run the CLI in-process (the ``cli``
fixture of ``conftest.py``) on small plants whose answer is known (the published 2x2
example and planted systems).
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import frfdecouple as fd
from frfdecouple.examples import paper_example, planted_system


@pytest.fixture(autouse=True)
def _agg():
    import matplotlib

    matplotlib.use("Agg")


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory):
    t = tmp_path_factory.mktemp("stress_cli")
    ex = paper_example(n_freq=200)
    fd.save(ex.frf, t / "plant.npz")
    fd.apply(ex.frf, ex.Ty, ex.Tu).save(t / "result.json")
    # signal names that matplotlib would read as mathtext: "a$^$" cannot be parsed at all
    f = np.geomspace(1.0, 100.0, 40)
    H = planted_system(2, 2, 40, noise=0.0, seed=0).frf.H
    fd.save(fd.FRF(f, H, inputs=["F$^$", "u 2"], outputs=["a$", "$x$"]), t / "dollar.npz")
    return t


def _fignums() -> list[int]:
    import matplotlib.pyplot as plt

    return list(plt.get_fignums())


# -- names with "$": drawn as written, never parsed as mathtext ------------------------------
def test_bode_matrix_draws_dollar_names_literally(files) -> None:
    # was: the panel title "a$ / F$^$" went to mathtext and savefig raised ValueError
    import io

    import matplotlib.pyplot as plt

    frf = fd.load(files / "dollar.npz")
    p = fd.plot_bode_matrix(frf)
    try:
        p.figure.savefig(io.BytesIO(), format="png")
        titles = [ax.get_title() for ax in p.axes.flat]
        # escaped: matplotlib draws "\$" as "$", so the panel shows the names themselves
        assert titles[0] == r"a\$ / F\$^\$" and titles[3] == r"\$x\$ / u 2"
    finally:
        plt.close(p.figure)


def test_interaction_map_ticks_draw_dollar_names_literally(files) -> None:
    import io

    import matplotlib.pyplot as plt

    mp = fd.plot_interaction_map(fd.load(files / "dollar.npz"))
    try:
        mp.figure.savefig(io.BytesIO(), format="png")  # was: ValueError from mathtext
        ticks = [t.get_text() for t in mp.axes[0].get_xticklabels()]
        assert ticks == [r"F\$^\$", "u 2"]
    finally:
        plt.close(mp.figure)


def test_cli_plot_and_report_of_dollar_names(files, cli, tmp_path) -> None:
    # was: exit 2 with the message "error: ^" after the summary was printed
    r = cli("decouple", files / "dollar.npz", "--method", "tensor", "--plot", tmp_path / "b.png")
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "b.png").read_bytes()[:4] == b"\x89PNG"
    r = cli("report", files / "dollar.npz", "--methods", "none", "-o", tmp_path / "r.html")
    assert r.returncode == 0, r.stderr
    page = (tmp_path / "r.html").read_text(encoding="utf-8")
    assert "F$^$" in page  # the HTML tables keep the names as they are


# -- figures: closed after every CLI plot, and when drawing fails ------------------------------
def test_cli_plots_leave_no_open_figure(files, cli, tmp_path) -> None:
    before = _fignums()
    r = cli("loops", files / "plant.npz", "--result", files / "result.json", "--bandwidth", 20,
            "--plot", tmp_path / "l.png")
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "l.png").exists()
    assert _fignums() == before  # was: every loops --plot left its figure open
    r = cli("decouple", files / "plant.npz", "--blocks", "1,1", "--plot", tmp_path / "b.png")
    assert r.returncode == 0, r.stderr
    assert _fignums() == before


@pytest.mark.parametrize("draw", ["bode", "loops"])
def test_a_plot_that_fails_closes_its_figure(files, draw) -> None:
    # a title matplotlib cannot parse: the plot function raises and leaves no figure open
    frf = fd.load(files / "plant.npz")
    before = _fignums()
    with pytest.raises(ValueError):
        if draw == "bode":
            fd.plot_bode_matrix(frf, title="$^$")
        else:
            dec = fd.load_decoupling(files / "result.json").apply(frf)
            des = fd.design_loops(dec, 20.0)
            fd.plot_loops(fd.check_loops(frf, des), des, title="$^$")
    assert _fignums() == before


def test_save_figure_closes_and_leaves_no_file_on_failure(tmp_path) -> None:
    import matplotlib.pyplot as plt

    from frfdecouple.cli._common import save_figure

    before = _fignums()
    fig = plt.figure()
    fig.suptitle("$^$")  # refused by mathtext when the figure is drawn
    with pytest.raises(ValueError):
        save_figure(fig, tmp_path / "x.png")
    assert _fignums() == before
    assert list(tmp_path.iterdir()) == []


# -- loops: outputs checked before anything is written --------------------------------------
def test_loops_refuses_an_unknown_plot_extension_before_writing(files, cli, tmp_path) -> None:
    js = tmp_path / "l.json"
    r = cli("loops", files / "plant.npz", "--result", files / "result.json", "--bandwidth", 20,
            "--plot", tmp_path / "l.txt", "--json", js)
    assert r.returncode == 2
    assert r.stderr.strip() == f"error: --plot output must end in .png, .pdf or .svg, got " \
                               f"{str(tmp_path / 'l.txt')!r}"
    assert r.stdout == ""  # was: the table printed, l.json written, then matplotlib's error
    assert list(tmp_path.iterdir()) == []


def test_loops_controllers_extension_any_case(files, cli, tmp_path) -> None:
    r = cli("loops", files / "plant.npz", "--result", files / "result.json", "--bandwidth", 20,
            "--controllers", tmp_path / "ctrl.JSON")
    assert r.returncode == 0, r.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ctrl.csv", "ctrl.json"]  # was
    # ctrl.JSON.json and ctrl.JSON.csv


def test_loops_result_that_is_a_folder(files, cli, tmp_path) -> None:
    r = cli("loops", files / "plant.npz", "--result", tmp_path, "--bandwidth", 20)
    assert r.returncode == 2
    assert "is a folder, not a result file" in r.stderr  # was: "no such file"


# -- contradictory or misspelt outputs, refused up front ------------------------------------
def test_method_with_blocks_is_refused(files, cli) -> None:
    # was: --method tensor silently ignored, a block decoupling printed
    r = cli("decouple", files / "plant.npz", "--method", "tensor", "--blocks", "1,1")
    assert r.returncode == 2 and r.stdout == ""
    assert "--method tensor does not apply with --blocks" in r.stderr


def test_sets_with_the_deprecated_method_name_warn(files, cli) -> None:
    # was: --method cpd warned for one file but not with --sets
    p = files / "plant.npz"
    r = cli("decouple", p, p, "--sets", "--method", "cpd")
    assert r.returncode == 0, r.stderr
    assert "warning: --method cpd is deprecated: it is now --method tensor" in r.stderr


@pytest.mark.parametrize("cmd", ["decouple", "export"])
def test_transforms_prefix_naming_a_folder_is_refused(files, cli, tmp_path, cmd) -> None:
    # was: "out/" wrote out/_Ty.csv, out/_Tu.csv, ...
    prefix = str(tmp_path) + "/"
    if cmd == "decouple":
        r = cli("decouple", files / "plant.npz", "--method", "tensor", "--transforms", prefix)
        flag = "--transforms"
    else:
        r = cli("export", files / "result.json", prefix)
        flag = "PREFIX"
    assert r.returncode == 2 and r.stdout == ""
    assert f"error: {flag} {prefix!r} names a folder" in r.stderr
    assert list(tmp_path.iterdir()) == []


def test_dash_is_not_a_file_name_for_outputs(files, cli, tmp_path) -> None:
    # was: analyze --json - wrote a file named "-" in the working folder
    r = cli("analyze", files / "plant.npz", "--json", "-", cwd=tmp_path)
    assert r.returncode == 2 and "output '-': writing an output file to stdout" in r.stderr
    assert list(tmp_path.iterdir()) == []


def test_report_output_must_be_html(files, cli, tmp_path) -> None:
    # was: -o r.png wrote the HTML page into r.png
    r = cli("report", files / "plant.npz", "-o", tmp_path / "r.png")
    assert r.returncode == 2 and "must end in .html or .htm" in r.stderr
    assert list(tmp_path.iterdir()) == []


def test_batch_classical_methods_refuse_a_seed(files, cli, tmp_path) -> None:
    # was: --seed accepted and ignored by the classical decouplers
    r = cli("batch", files / "plant.npz", "--out", tmp_path / "o", "--method", "svd",
            "--seed", 3, "--workers", 0)
    assert r.returncode == 2 and "--seed" in r.stderr
    assert not (tmp_path / "o").exists()


def test_layout_help_names_the_auto_default(cli) -> None:
    r = cli("analyze", "--help")
    assert r.returncode == 0
    text = " ".join(r.stdout.split())
    assert "--layout ORDER axis order of H in the file: auto (the default" in text


# -- the demo keeps the user's files in its folder --------------------------------------------
def test_demo_rerun_keeps_files_it_did_not_write(tmp_path) -> None:
    from frfdecouple.cli._core import _clean_demo_dir
    from frfdecouple.cli._demo import DEMO_FILES

    out = tmp_path / "demo"
    out.mkdir()
    (out / ".frfdecouple-demo").write_text("x")
    (out / "paper_bode.png").write_bytes(b"old")
    (out / "my_notes.txt").write_text("keep me")
    (out / "mine").mkdir()
    _clean_demo_dir(out)
    assert not (out / "paper_bode.png").exists()  # its own file: replaced
    assert (out / "my_notes.txt").read_text() == "keep me"  # was: deleted with the folder's
    assert (out / "mine").is_dir()  # every other item
    assert "paper_bode.png" in DEMO_FILES and "my_notes.txt" not in DEMO_FILES


# -- the report's text -----------------------------------------------------------------------
def test_report_grid_counts_points_per_decade() -> None:
    # 51 log-spaced points over 2 decades: 25 per decade (ratio 10^(1/25)); was 25.5
    f = np.geomspace(1.0, 100.0, 51)
    H = np.array([[1.0, 0.4], [0.3, 2.0]])[:, :, None] / (1 + 1j * f / 10)
    page = fd.render_report(fd.compare(fd.FRF(f, H), methods=("none",)))
    assert "logarithmic, 25 per decade" in page


def test_report_lists_the_warnings_of_its_loops_section(tmp_path) -> None:
    # static decoupling of the published example at 20 Hz: channel c1's modulus margin is
    # below 0.5; the loops section's warning was issued to the caller and the page said
    # "No warnings were issued."
    ex = paper_example(n_freq=400)
    out = tmp_path / "r.html"
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        fd.report(ex.frf, out, methods=("static",), bandwidth=20.0)
    assert not [w for w in caught if "modulus margin" in str(w.message)]
    page = out.read_text(encoding="utf-8")
    warn = page[page.index('<h2 id="warnings">'):]
    assert "<b>loops (static)</b>: channel c1: modulus margin 0.178 &lt; 0.5" in warn
    assert "No warnings were issued" not in page


# -- the robust search behind `decouple` and `compare` ----------------------------------------
def test_robust_search_leaves_an_identity_with_an_infinite_median(cli, tmp_path) -> None:
    # a planted plant whose raw diagonal is zero: H = P diag(s) with P the 2x2 swap. The
    # identity's median rho(|E|) is inf, and inf - 1e-9 * inf is NaN: no candidate could beat
    # it, so robust_decouple chose the identity (inf) over exact tensor fits (about 1e-16)
    f = np.geomspace(1.0, 100.0, 60)
    s = 2j * np.pi * f
    S = np.stack([1 / (s + 2 * np.pi * 5), 1 / (s + 2 * np.pi * 50)])
    P = np.array([[0.0, 1.0], [1.0, 0.0]])
    H = np.einsum("im,mf,mj->ijf", P, S, np.eye(2), optimize=True)
    frf = fd.FRF(f, H)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the raw plant's zero-diagonal warning
        res = fd.robust_decouple(frf)
    assert res.chosen != "identity"
    assert res.best.diagnostics.interaction_after.stats["interaction_bound"].median < 1e-12
    fd.save(frf, tmp_path / "swap.npz")
    r = cli("compare", tmp_path / "swap.npz", "--methods", "robust", "none")
    assert r.returncode == 0, r.stderr
    row = next(ln for ln in r.stdout.splitlines() if ln.startswith("robust"))
    assert float(row.split()[1]) < 1e-12  # was: inf


def test_report_loop_panels_keep_titles_and_labels_apart() -> None:
    # the report's decoupled-loops figure (plants above 8 channels) had its margins as
    # fractions of the figure: on the 3-loop grid the suptitle sat on the first row's panel
    # titles, the x labels fell below the canvas, and the panel above the hidden fourth had
    # no tick labels
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from frfdecouple.presentation import _report

    plants = [planted_system(3, 3, 30, noise=0.0, seed=k).frf for k in (0, 1)]
    fig = Figure(figsize=_report._loop_grid(3)[2])
    FigureCanvasAgg(fig)
    _report._loop_panels(plants, ["a", "b"], None, fig)
    fig.canvas.draw()
    r = fig.canvas.get_renderer()
    sup = fig._suptitle.get_window_extent(r)
    axes = [a for a in fig.axes if a.get_visible()]
    assert all(sup.y0 >= a.title.get_window_extent(r).y1 for a in axes)
    labelled = [a for a in axes if a.get_xlabel()]
    assert len(labelled) == 2 and all(a.xaxis.label.get_window_extent(r).y0 >= 0
                                      for a in labelled)
    # the lowest panel of the second column (above the hidden one) shows its frequencies
    top_right = axes[1]
    assert any(t.get_visible() and t.get_text() for t in top_right.get_xticklabels())


def test_sets_plot_draws_dollar_file_names_literally(files) -> None:
    # `decouple --sets` labels the sets by their file stems; 'a$^$' made the legend mathtext
    import io

    import matplotlib.pyplot as plt

    frf = fd.load(files / "plant.npz")
    res = fd.decouple_sets([frf, frf.replace(H=2 * frf.H)], labels=["a$^$", "b$"])
    p = fd.plot_sets(res)
    try:
        p.figure.savefig(io.BytesIO(), format="png")
        texts = [t.get_text() for t in p.axes[0, 0].get_legend().get_texts()]
        assert [t.removesuffix(" (worst)") for t in texts] == [r"a\$^\$", r"b\$"]
    finally:
        plt.close(p.figure)


def test_batch_names_a_folder_given_as_a_file(cli, tmp_path) -> None:
    r = cli("batch", tmp_path, "--out", tmp_path / "o")
    assert r.returncode == 2 and "is a folder, not an FRF file" in r.stderr  # was: "does
    # not exist"


def test_bode_matrix_suptitle_clear_of_the_panel_titles_on_a_tall_figure() -> None:
    # many panels (> 16) are laid out in inches, but the suptitle stayed at y = 0.98 of the
    # figure: 0.6 inch down a 30-inch figure (14 outputs), on the first row's panel titles
    import matplotlib.pyplot as plt

    f = np.geomspace(1.0, 100.0, 20)
    frf = fd.FRF(f, np.ones((14, 2, 20)) / (1 + 1j * f))
    p = fd.plot_bode_matrix(frf, title="before / after")
    try:
        assert p.figure.get_size_inches()[1] == 30.0
        p.figure.canvas.draw()
        r = p.figure.canvas.get_renderer()
        sup = p.figure._suptitle.get_window_extent(r)
        assert sup.y1 <= p.figure.bbox.y1
        assert all(sup.y0 >= ax.title.get_window_extent(r).y1 for ax in p.axes[0])
    finally:
        plt.close(p.figure)


@pytest.mark.parametrize(("band", "exc", "match"), [
    ((60.0, 1.0), ValueError, r"band must satisfy low < high, got \(60, 1\) Hz"),
    ("ab", TypeError, r"band low edge must be a real number"),
    ((1.0,), TypeError, r"band must be a pair \(low, high\) in Hz, got \(1.0,\)"),
    ((float("nan"), 5.0), ValueError, r"band low edge must be finite"),
])
def test_bode_matrix_checks_its_band_before_drawing(files, band, exc, match) -> None:
    # was: accepted as given ('ab' and (60, 1) drew a figure; (1,) raised IndexError mid-way)
    before = _fignums()
    with pytest.raises(exc, match=match):
        fd.plot_bode_matrix(fd.load(files / "plant.npz"), band=band)
    assert _fignums() == before


def test_integrator_help_gives_its_range(cli) -> None:
    r = cli("decouple", "--help")
    text = " ".join(r.stdout.split())
    assert "P from -4 to 4" in text  # the library's check_int(minimum=-4, maximum=4)


def test_a_single_frequency_is_drawn_as_a_point() -> None:
    # one positive frequency: a line through one point draws nothing (an empty Bode panel
    # and interaction plot in the report of a one-frequency measurement)
    import matplotlib.pyplot as plt

    one = fd.FRF(np.array([5.0]), np.array([[1.0, 0.2], [0.1, 2.0]])[:, :, None] + 0j)
    p = fd.plot_bode_matrix(one, phase=True)
    try:
        assert {ln.get_marker() for ax in p.axes.flat for ln in ax.lines} == {"o"}
    finally:
        plt.close(p.figure)
    ip = fd.plot_interaction([one])
    assert ip.lines[0][0].get_marker() == "o"
    many = fd.plot_bode_matrix(fd.FRF(np.array([1.0, 5.0]), np.ones((1, 1, 2)) + 0j))
    try:
        assert many.lines[0][0].get_marker() == "None"  # curves stay lines
    finally:
        plt.close(many.figure)


@pytest.mark.parametrize(("argv", "name"), [
    (["batch", "{p}", "--out", ""], "--out"),
    (["analyze", "{p}", "--json", ""], "--json"),
    (["export", "", "x"], "RESULT"),
    (["loops", "{p}", "--result", "", "--bandwidth", "20"], "--result"),
    (["demo", "--quick", "-o", ""], "-o/--output"),
])
def test_empty_file_names_are_refused(files, cli, tmp_path, argv, name) -> None:
    # an unset shell variable: `batch --out ""` wrote p.json and summary.csv into the
    # working folder; "" as RESULT or --result was reported as the folder '.'
    argv = [a.replace("{p}", str(files / "plant.npz")) for a in argv]
    r = cli(*argv, cwd=tmp_path)
    assert r.returncode == 2
    assert r.stderr.startswith(f"error: argument {name}: empty value")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("cmd", ["compare", "report"])
def test_fit_options_without_a_fitted_method_are_refused(files, cli, tmp_path, cmd) -> None:
    # was: --integrator 1 / --rank 1 accepted and ignored (svd, static, none have no fit)
    extra = ["-o", tmp_path / "r.html"] if cmd == "report" else []
    r = cli(cmd, files / "plant.npz", "--methods", "svd", "none", "--integrator", 1,
            "--rank", 1, *extra)
    assert r.returncode == 2 and r.stdout == ""
    assert ("error: --rank, --integrator set the tensor fit of the robust and tensor methods; "
            "--methods svd none has neither") in r.stderr
    assert list(tmp_path.iterdir()) == []
    ok = cli(cmd, files / "plant.npz", "--methods", "svd", "none", "--band", 1, 60, *extra)
    assert ok.returncode == 0, ok.stderr  # --band applies to every method


def test_loops_plot_says_when_every_loop_is_open(files) -> None:
    # 5000 Hz is beyond the grid: every channel is refused (an open loop); the open-loop
    # panel was an empty linear 0..1 axis without a word
    import matplotlib.pyplot as plt

    frf = fd.load(files / "plant.npz")
    dec = fd.load_decoupling(files / "result.json").apply(frf)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        des = fd.design_loops(dec, 5000.0)
    assert not any(des.feasible)
    p = fd.plot_loops(fd.check_loops(frf, des), des)
    try:
        ax = p.axes["open_loops"]
        assert [t.get_text() for t in ax.texts] == [
            "no loop closed:\nevery channel's design was refused"]
        assert ax.get_xscale() == "log"
    finally:
        plt.close(p.figure)


def test_cli_plot_of_a_large_plant_is_its_interaction_map(cli, tmp_path) -> None:
    """Above 8 channels ``decouple --plot`` draws the interaction map of the raw and the
    decoupled plant, as the report does (a 20x20 Bode matrix took 28 s for 400 panels);
    8 channels keep the Bode matrix."""
    from PIL import Image

    for n, expect_map in ((9, True), (8, False)):
        path = tmp_path / f"p{n}.npz"
        fd.save(planted_system(n, n, 60, noise=1e-3, seed=1).frf, path)
        png = tmp_path / f"p{n}.png"
        r = cli("-v", "decouple", path, "--method", "tensor", "--plot", png)
        assert r.returncode == 0, r.stderr
        assert ("draws the interaction map" in r.stderr) is expect_map
        with Image.open(png) as im:
            w, h = im.size
        # the map: two square panels side by side; the Bode matrix: an n x n grid of panels
        assert (w > 1.5 * h) is expect_map
