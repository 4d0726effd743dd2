"""The committed docs/validation_sets.md matches what examples/validation_sets.py computes.

Reruns the script into a temporary folder and compares every number of the
two pages (the scheme of tests/test_validation_page.py), so the page cannot
drift from the code. The robust searches on 15 AVIS-like sets take a while.
"""

from __future__ import annotations

import importlib.util
import re
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SCRIPT = ROOT / "examples" / "validation_sets.py"
PAGE = ROOT / "docs" / "validation_sets.md"
NUMBER = re.compile(r"(?<![\w.])[-+]?\d+(?:\.\d+)?(?:[eE][-+]?\d+)?")

pytestmark = pytest.mark.slow


def _numbers(text: str) -> list[tuple[int, str]]:
    out = []
    for k, line in enumerate(text.splitlines(), start=1):
        out.extend((k, m.group()) for m in NUMBER.finditer(line))
    return out


@pytest.fixture(scope="module")
def generated(tmp_path_factory: pytest.TempPathFactory) -> Path:
    spec = importlib.util.spec_from_file_location("_validation_sets_script", SCRIPT)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up there
    try:
        spec.loader.exec_module(module)
        out = tmp_path_factory.mktemp("validation_sets")
        page = module.main(out)
    finally:
        sys.modules.pop(spec.name, None)
    assert page == out / "validation_sets.md"
    return out


def test_every_number_matches(generated: Path) -> None:
    committed = PAGE.read_text(encoding="utf-8")
    fresh = (generated / "validation_sets.md").read_text(encoding="utf-8")
    a, b = _numbers(committed), _numbers(fresh)
    assert len(b) > 100, "the generated page has suspiciously few numbers"
    lines_a, lines_b = committed.splitlines(), fresh.splitlines()
    for (ka, va), (kb, vb) in zip(a, b, strict=False):
        assert va == vb, (
            f"docs/validation_sets.md line {ka} says {va!r} where the script now computes "
            f"{vb!r} (line {kb}):\n  committed: {lines_a[ka - 1]}\n  computed:  "
            f"{lines_b[kb - 1]}\nregenerate the page with: python examples/validation_sets.py")
    assert len(a) == len(b), "regenerate the page with: python examples/validation_sets.py"


def test_claims_hold(generated: Path) -> None:
    text = (generated / "validation_sets.md").read_text(encoding="utf-8")
    assert "holds for every seed." in text  # robust_decouple_sets <= nominal decoupler
    assert "congruence >= 0.999) for every seed: yes." in text
    assert "| NO |" not in text


def test_figure_exists(generated: Path) -> None:
    figures = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", PAGE.read_text(encoding="utf-8"))
    assert figures
    for fig in figures:
        assert (PAGE.parent / fig).is_file(), f"committed page refers to missing {fig}"
        assert (generated / fig).stat().st_size > 10_000
