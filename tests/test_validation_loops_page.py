"""The committed docs/validation_loops.md matches what examples/validation_loops.py computes.

Reruns the script into a temporary folder and compares every number of the two pages (the
same check as tests/test_validation_page.py), so the bandwidth table cannot drift from the code.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from _pages import ROOT, assert_figures, assert_same_numbers, run_script

SCRIPT = ROOT / "examples" / "validation_loops.py"
PAGE = ROOT / "docs" / "validation_loops.md"


@pytest.fixture(scope="module")
def generated(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("validation_loops")
    assert run_script(SCRIPT, out) == out / "validation_loops.md"
    return out


@pytest.mark.slow
def test_every_number_matches(generated: Path) -> None:
    fresh = (generated / "validation_loops.md").read_text(encoding="utf-8")
    assert_same_numbers(PAGE, fresh, SCRIPT, min_numbers=50)


@pytest.mark.slow
def test_figure_exists(generated: Path) -> None:
    assert_figures(PAGE, generated)
