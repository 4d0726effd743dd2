"""The committed docs/validation_sets.md matches what examples/validation_sets.py computes.

Reruns the script into a temporary folder and compares every number of the
two pages (the scheme of tests/test_validation_page.py), so the page cannot
drift from the code. The robust searches on 15 AVIS-like sets take a while.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from _pages import ROOT, assert_figures, assert_same_numbers, run_script

SCRIPT = ROOT / "examples" / "validation_sets.py"
PAGE = ROOT / "docs" / "validation_sets.md"

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def generated(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("validation_sets")
    assert run_script(SCRIPT, out) == out / "validation_sets.md"
    return out


def test_every_number_matches(generated: Path) -> None:
    fresh = (generated / "validation_sets.md").read_text(encoding="utf-8")
    assert_same_numbers(PAGE, fresh, SCRIPT, min_numbers=100)


def test_claims_hold(generated: Path) -> None:
    text = (generated / "validation_sets.md").read_text(encoding="utf-8")
    assert "holds for every seed." in text  # robust_decouple_sets <= nominal decoupler
    assert "congruence >= 0.999) for every seed: yes." in text
    assert "| NO |" not in text


def test_figure_exists(generated: Path) -> None:
    assert_figures(PAGE, generated)
