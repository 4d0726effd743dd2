"""Notebook display: ``_repr_html_`` of FRF, Decoupling, RobustResult, Comparison, LoadedDecoupling.

The HTML is parsed (``html.parser``) and its tables read back as text, so the
tests check what a reader sees, not the markup.
"""

from __future__ import annotations

import base64
import warnings
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest

import frfdecouple as fd
from frfdecouple import FRF
from frfdecouple.examples import paper_example


class _Page(HTMLParser):
    """Tables as lists of rows of cell texts, captions, and the sources of the images."""

    def __init__(self) -> None:
        super().__init__()
        self.tables: list[list[list[str]]] = []
        self.captions: list[str] = []
        self.images: list[dict[str, str]] = []
        self.titles: list[str] = []
        self._cell: list[str] | None = None
        self._where: str | None = None

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        if tag == "table":
            self.tables.append([])
        elif tag == "tr":
            self.tables[-1].append([])
        elif tag in ("td", "th", "caption"):
            self._cell, self._where = [], tag
        elif tag == "img":
            self.images.append({k: v or "" for k, v in attrs})
        elif tag == "div" and ("style", "font-weight:bold;margin-bottom:2px") in attrs:
            self._cell, self._where = [], "title"

    def handle_data(self, data: str) -> None:
        if self._cell is not None:
            self._cell.append(data)

    def handle_endtag(self, tag: str) -> None:
        if self._cell is None:
            return
        text = "".join(self._cell)
        if tag in ("td", "th") and self._where in ("td", "th"):
            self.tables[-1][-1].append(text)
        elif tag == "caption" and self._where == "caption":
            self.captions.append(text)
        elif tag == "div" and self._where == "title":
            self.titles.append(text)
        else:
            return
        self._cell = self._where = None

    def field(self, name: str, table: int = 0) -> str:
        """The value of the two-column row called ``name``."""
        return next(r[1] for r in self.tables[table] if r and r[0] == name)


def _page(obj: object) -> _Page:
    text = obj._repr_html_()  # type: ignore[attr-defined]
    assert isinstance(text, str) and text.startswith("<div>") and text.endswith("</div>")
    page = _Page()
    page.feed(text)
    page.close()
    return page


def _png(img: dict[str, str]) -> bytes:
    prefix = "data:image/png;base64,"
    assert img["src"].startswith(prefix)
    return base64.b64decode(img["src"][len(prefix):], validate=True)


@pytest.fixture(scope="module")
def paper() -> fd.FRF:
    return paper_example(n_freq=120).frf


def test_frf_table_names_shape_grid_and_signals() -> None:
    f = np.linspace(2.0, 50.0, 7)
    frf = FRF(f, np.ones((2, 3, 7)), inputs=["<F1>", "F&2", "F3"], outputs=["a1", "a2"],
              std=np.ones((2, 3, 7)))
    page = _page(frf)
    assert page.titles == ["FRF H[out, in, freq]"]
    assert page.field("shape") == "2 outputs x 3 inputs"
    assert page.field("frequencies") == "7, 2-50 Hz"
    assert page.field("inputs") == "<F1>, F&2, F3"  # escaped in the markup, intact as text
    assert page.field("outputs") == "a1, a2"
    assert page.field("std") == "yes" and page.field("coherence") == "no"
    assert page.images == []
    assert "<F1>" not in frf._repr_html_()


def test_decoupling_shows_diagnostics_transforms_and_rho_figure(paper) -> None:
    dec = fd.decouple(paper, band=(1.0, 500.0))
    page = _page(dec)
    assert page.titles == ["Decoupling (tensor)"]
    assert page.field("channels") == "2 outputs x 2 inputs -> 2"
    assert page.field("band") == "1-500 Hz"
    assert page.field("relative reconstruction error") == f"{dec.rel_error:.3e}"
    d = dec.diagnostics
    assert page.field("cond(Ty), cond(Tu)") == f"{d.cond_Ty:.3g}, {d.cond_Tu:.3g}"
    after = d.interaction_after.stats["interaction_bound"]
    assert page.field("rho(|E|) decoupled, median / p90") == \
        f"{after.median:.4g} / {after.p90:.4g}"
    assert page.captions == ["Ty", "Tu"]
    ty = page.tables[1]
    assert ty[0] == ["", "c1", "c2"] and [r[0] for r in ty[1:]] == list(paper.outputs)
    assert [float(v) for v in ty[1][1:]] == pytest.approx(dec.Ty[0], rel=1e-3)
    tu = page.tables[2]
    assert tu[0] == ["", *paper.inputs]
    assert [float(v) for v in tu[2][1:]] == pytest.approx(dec.Tu[1], rel=1e-3)
    (img,) = page.images
    assert _png(img)[:8] == b"\x89PNG\r\n\x1a\n"
    assert img["alt"] == "rho(|E|) against frequency: raw, decoupled"


def test_decoupling_of_a_large_plant_summarises_its_transforms() -> None:
    rng = np.random.default_rng(0)
    f = np.linspace(1.0, 10.0, 12)
    H = rng.standard_normal((10, 10, 12)) + 1j * rng.standard_normal((10, 10, 12))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        page = _page(fd.apply(FRF(f, H), np.eye(10), np.eye(10)))
    assert ["Ty", "10 x 10 (not shown)"] in [row for t in page.tables for row in t]


def test_one_channel_has_no_figure() -> None:
    f = np.linspace(1.0, 10.0, 5)
    page = _page(fd.apply(FRF(f, np.ones((1, 1, 5))), [[1.0]], [[1.0]]))
    assert page.images == [] and page.field("channels") == "1 outputs x 1 inputs -> 1"


def test_robust_result_shows_the_candidate_table_and_the_choice(paper) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = fd.robust_decouple(paper, band=(1.0, 500.0), restarts=0)
    page = _page(res)
    assert page.titles == [f"RobustResult ({len(res.candidates)} candidates)"]
    assert page.field("chosen") == res.chosen
    assert page.field("raw plant median / p90") == f"{res.raw_median:.4g} / {res.raw_p90:.4g}"
    cand = page.tables[1]
    assert cand[0] == ["", "candidate", "strategy", "seed", "median", "p90", "cond Ty",
                       "cond Tu", "status"]
    assert [r[1] for r in cand[1:]] == [c.name for c in res.candidates]
    starred = [r[1] for r in cand[1:] if r[0] == "*"]
    assert starred == [res.chosen]
    row = next(r for r in cand[1:] if r[1] == "identity")
    assert row[4] == f"{res.candidate('identity').median:.4g}" and row[8] == "ok"
    (img,) = page.images
    assert _png(img)[:4] == b"\x89PNG" and f"chosen: {res.chosen}" in img["alt"]


def test_comparison_shows_every_method_and_marks_the_best(paper) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        c = fd.compare(paper, band=(1.0, 500.0), methods=("tensor", "svd", "none"))
    page = _page(c)
    assert page.field("band") == "1-500 Hz" and page.field("svd / static at") == f"{c.at:g} Hz"
    assert page.field("best (median interaction_bound)") == c.best == "tensor"
    rows = page.tables[1]
    assert rows[0][:4] == ["", "method", "rho med", "rho p90"]
    assert [r[1] for r in rows[1:]] == ["tensor", "svd", "none"]
    assert [r[1] for r in rows[1:] if r[0] == "*"] == ["tensor"]
    svd = c.row("svd")
    assert rows[2][2] == f"{svd.value('interaction_bound'):.3g}"
    assert rows[2][9] == f"{svd.cond_Ty:.3g}"
    (img,) = page.images
    assert img["alt"] == "rho(|E|) against frequency: raw, tensor, svd"  # 'none' is the raw


def test_comparison_row_of_a_method_that_could_not_run() -> None:
    f = np.linspace(1.0, 10.0, 8)
    H = np.ones((2, 3, 8)) + 0.1 * np.arange(6).reshape(2, 3)[:, :, None]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        c = fd.compare(FRF(f, H), methods=("static", "none"))
    rows = _page(c).tables[1]
    static = next(r for r in rows if r[1] == "static")
    assert static[2].startswith("not run: static_decouple needs a square plant")


def test_loaded_decoupling_shows_the_file_and_its_transforms(tmp_path: Path, paper) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # less dominant than the raw plant: beside the point
        dec = fd.apply(paper, np.eye(2), [[1.0, 0.5], [0.0, 1.0]], method="kinematic")
    dec.save(tmp_path / "r.json")
    page = _page(fd.load_decoupling(tmp_path / "r.json"))
    assert page.titles == ["LoadedDecoupling (kinematic)"]
    assert page.field("file") == str(tmp_path / "r.json")
    assert page.field("written by") == f"frfdecouple {fd.__version__}"
    assert page.captions == ["Ty", "Tu"]
    assert page.tables[2][1][1:] == ["+1", "+0.5"]
