"""The committed docs/validation.md matches what examples/validation.py computes.

Reruns the script (same settings as the committed page: the script has no
options besides the output folder) into a temporary folder and compares
every number of the two pages, so the page cannot drift from the code.
"""

from __future__ import annotations

import importlib.util
import re
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SCRIPT = ROOT / "examples" / "validation.py"
PAGE = ROOT / "docs" / "validation.md"

# the script computes every case of the page: about half a minute
pytestmark = pytest.mark.slow
NUMBER = re.compile(r"(?<![\w.])[-+]?\d+(?:\.\d+)?(?:[eE][-+]?\d+)?")


def _numbers(text: str) -> list[tuple[int, str]]:
    """Every number with its line number."""
    out = []
    for k, line in enumerate(text.splitlines(), start=1):
        out.extend((k, m.group()) for m in NUMBER.finditer(line))
    return out


@pytest.fixture(scope="module")
def generated(tmp_path_factory: pytest.TempPathFactory) -> Path:
    spec = importlib.util.spec_from_file_location("_validation_script", SCRIPT)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up there
    try:
        spec.loader.exec_module(module)
    finally:
        sys.modules.pop(spec.name, None)
    out = tmp_path_factory.mktemp("validation")
    page = module.main(out)
    assert page == out / "validation.md"
    return out


def test_every_number_matches(generated: Path) -> None:
    committed = PAGE.read_text(encoding="utf-8")
    fresh = (generated / "validation.md").read_text(encoding="utf-8")
    a, b = _numbers(committed), _numbers(fresh)
    assert len(b) > 200, "the generated page has suspiciously few numbers"
    lines_a, lines_b = committed.splitlines(), fresh.splitlines()
    for (ka, va), (kb, vb) in zip(a, b, strict=False):
        assert va == vb, (
            f"docs/validation.md line {ka} says {va!r} where the script now computes {vb!r} "
            f"(line {kb}):\n  committed: {lines_a[ka - 1]}\n  computed:  {lines_b[kb - 1]}\n"
            "regenerate the page with: python examples/validation.py"
        )
    assert len(a) == len(b), (
        f"docs/validation.md has {len(a)} numbers, the script now writes {len(b)}; regenerate "
        "it with: python examples/validation.py"
    )


def test_figures_exist(generated: Path) -> None:
    committed = PAGE.read_text(encoding="utf-8")
    figures = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", committed)
    assert len(figures) >= 2
    for fig in figures:
        assert (PAGE.parent / fig).is_file(), f"committed page refers to missing {fig}"
        made = generated / fig
        assert made.is_file() and made.stat().st_size > 10_000, f"script did not write {fig}"


def test_number_extraction() -> None:
    # the comparison is only as good as the extraction
    text = "| 0 | 60 | 1.513 (1.587) | 0.026 | rel 1.2e-05 | x6x8 | 1-60 Hz | -0.5 |"
    assert [v for _, v in _numbers(text)] == ["0", "60", "1.513", "1.587", "0.026", "1.2e-05",
                                              "1", "60", "-0.5"]
