"""The documentation site (``make docs``): a page per public name, and it renders with its figures.

Uses the built site in ``docs/_build/html`` when it exists (``.ci/run`` builds it
before the tests), otherwise builds it into a temporary folder when Sphinx is
installed (the ``docs`` extra), otherwise skips with the command to run. The
pages are rendered in headless Chromium (the ``chromium`` fixture of
``conftest.py``: skipped without Chromium, failed under
``FRFDECOUPLE_REQUIRE_CHROMIUM=1``).
"""

from __future__ import annotations

import importlib.util
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import frfdecouple
import frfdecouple.examples

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parent.parent
BUILT = ROOT / "docs" / "_build" / "html"
IMG = re.compile(r'<img[^>]*\ssrc="([^"]+)"')
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
#: Injected into test copies of the pages: after load, how many images there are and decoded.
PROBE = ("<script>window.addEventListener('load', function () {"
         "var imgs = Array.prototype.slice.call(document.images);"
         "var ok = imgs.filter(function (i) { return i.complete && i.naturalWidth > 0; });"
         "document.body.setAttribute('data-images', imgs.length + '/' + ok.length);"
         "});</script></body>")


@pytest.fixture(scope="module")
def site(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A copy of the built site (the test copies get probes; the build is left untouched)."""
    copy = tmp_path_factory.mktemp("site") / "html"
    if (BUILT / "index.html").is_file():
        shutil.copytree(BUILT, copy)
        return copy
    if importlib.util.find_spec("sphinx") is None:
        pytest.skip("the documentation site is not built and Sphinx is not installed: run "
                    "`make docs` (it installs the docs extra)")
    done = subprocess.run([sys.executable, "-m", "sphinx", "-b", "html", "-W", "--keep-going",
                           "-q", str(ROOT / "docs"), str(copy)],
                          capture_output=True, text=True, timeout=1200)
    assert done.returncode == 0, done.stderr[-4000:]
    return copy


def _public_pages() -> list[str]:
    names = [f"frfdecouple.{n}" for n in frfdecouple.__all__ if n not in ("__version__",
                                                                          "examples")]
    names += [f"frfdecouple.examples.{n}" for n in frfdecouple.examples.__all__]
    return [f"api/generated/{n}.html" for n in names]


def test_a_page_per_public_name(site: Path) -> None:
    missing = [p for p in _public_pages() if not (site / p).is_file()]
    assert not missing, f"no API page for {missing}: rebuild the site with `make docs`"
    index = (site / "api" / "index.html").read_text(encoding="utf-8")
    assert all(Path(p).name in index for p in _public_pages())


def test_method_and_markdown_pages_are_there(site: Path) -> None:
    for page, text in [("method.html", "Loops and stability"), ("formats.html", "File formats"),
                       ("errors.html", "bad-input catalogue"), ("validation.html", "Validation"),
                       ("benchmarks.html", "Benchmarks"), ("contributing.html", "layer rule")]:
        assert text in (site / page).read_text(encoding="utf-8"), page
    method = (site / "method.html").read_text(encoding="utf-8")
    # the anchors that code and tests cite exist on the rendered page too
    for anchor in ("why-decouple", "the-model", "reference-results", "interaction-measures",
                   "loops-and-stability", "the-comparison-criterion"):
        assert f'id="{anchor}"' in method, anchor


def test_gallery_images_are_referenced_and_present(site: Path) -> None:
    pages = ["gallery/index.html", "gallery/plot_paper_example.html",
             "gallery/plot_beam_tank.html"]
    for page in pages:
        html = (site / page).read_text(encoding="utf-8")
        srcs = IMG.findall(html)
        assert len(srcs) >= 2, f"{page} shows {len(srcs)} images"
        for src in srcs:
            img = (site / page).parent / src
            assert img.is_file(), f"{page} refers to missing {src}"
            assert img.read_bytes()[:8] == PNG_MAGIC and img.stat().st_size > 5_000, src


def _render(chromium, site: Path, page: str, tmp_path: Path) -> tuple[str, int, int]:
    """DOM of ``page`` after load in Chromium, and (images, decoded images)."""
    target = site / page
    probed = target.with_name("_probed_" + target.name)
    probed.write_text(target.read_text(encoding="utf-8").replace("</body>", PROBE),
                      encoding="utf-8")
    done = subprocess.run(chromium.command(tmp_path / f"profile-{probed.stem}", "--dump-dom",
                                           probed.as_uri()),
                          capture_output=True, text=True, timeout=180)
    assert done.returncode == 0, done.stderr[-2000:]
    m = re.search(r'data-images="(\d+)/(\d+)"', done.stdout)
    assert m is not None, done.stdout[:500]
    return done.stdout, int(m.group(1)), int(m.group(2))


@pytest.mark.parametrize(
    ("page", "text", "min_images"),
    [
        ("index.html", "API reference", 0),
        ("api/generated/frfdecouple.decouple.html", "Static decoupling", 0),
        ("gallery/index.html", "The published 2x2 simulation", 2),
        ("gallery/plot_paper_example.html", "Bode magnitude, raw and decoupled", 2),
        ("gallery/plot_beam_tank.html", "Decoupling over 1-60 Hz", 2),
    ],
)
def test_pages_render_in_headless_chromium(site, chromium, tmp_path, page, text, min_images):
    dom, n, decoded = _render(chromium, site, page, tmp_path)
    assert text in dom
    assert n >= min_images and decoded == n, f"{page}: {decoded} of {n} images decoded"


def test_index_screenshot_is_not_blank(site, chromium, tmp_path):
    shot = tmp_path / "index.png"
    done = subprocess.run(chromium.command(tmp_path / "profile", "--window-size=1280,900",
                                           "--hide-scrollbars", f"--screenshot={shot}",
                                           (site / "index.html").as_uri()),
                          capture_output=True, text=True, timeout=180)
    assert done.returncode == 0, done.stderr[-2000:]
    import matplotlib.image as mpimg
    import numpy as np

    img = mpimg.imread(str(shot))
    assert img.shape[:2] == (900, 1280)
    assert np.mean(img[:, :, :3].mean(axis=2) < 0.8) > 0.01  # text on the page
