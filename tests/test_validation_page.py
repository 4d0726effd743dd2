"""The committed docs/validation.md matches what examples/validation.py computes.

Reruns the script (same settings as the committed page: the script has no
options besides the output folder) into a temporary folder and compares
every number of the two pages, so the page cannot drift from the code.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from _pages import ROOT, assert_figures, assert_same_numbers, numbers, run_script

SCRIPT = ROOT / "examples" / "validation.py"
PAGE = ROOT / "docs" / "validation.md"


@pytest.fixture(scope="module")
def generated(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("validation")
    assert run_script(SCRIPT, out) == out / "validation.md"
    return out


# the script computes every case of the page: about half a minute
@pytest.mark.slow
def test_every_number_matches(generated: Path) -> None:
    fresh = (generated / "validation.md").read_text(encoding="utf-8")
    assert_same_numbers(PAGE, fresh, SCRIPT, min_numbers=200)


@pytest.mark.slow
def test_figures_exist(generated: Path) -> None:
    assert_figures(PAGE, generated, min_count=2)


def test_number_extraction() -> None:
    # the comparison is only as good as the extraction
    text = "| 0 | 60 | 1.513 (1.587) | 0.026 | rel 1.2e-05 | x6x8 | 1-60 Hz | -0.5 |"
    assert [v for _, v in numbers(text)] == ["0", "60", "1.513", "1.587", "0.026", "1.2e-05",
                                              "1", "60", "-0.5"]
