"""The committed docs/validation_blocks.md matches what examples/validation_blocks.py computes.

Reruns the script into a temporary folder and compares every number of the two
pages, so the page cannot drift from the code.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from _pages import ROOT, assert_same_numbers, run_script

SCRIPT = ROOT / "examples" / "validation_blocks.py"
PAGE = ROOT / "docs" / "validation_blocks.md"


@pytest.mark.slow
def test_every_number_matches(tmp_path: Path) -> None:
    fresh = run_script(SCRIPT, tmp_path).read_text(encoding="utf-8")
    assert_same_numbers(PAGE, fresh, SCRIPT, min_numbers=150)
