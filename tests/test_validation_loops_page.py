"""The committed docs/validation_loops.md matches what examples/validation_loops.py computes.

Reruns the script into a temporary folder and compares every number of the two pages (the
same check as tests/test_validation_page.py), so the bandwidth table cannot drift from the code.
"""

from __future__ import annotations

import importlib.util
import re
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SCRIPT = ROOT / "examples" / "validation_loops.py"
PAGE = ROOT / "docs" / "validation_loops.md"
NUMBER = re.compile(r"(?<![\w.])[-+]?\d+(?:\.\d+)?(?:[eE][-+]?\d+)?")


def _numbers(text: str) -> list[tuple[int, str]]:
    out = []
    for k, line in enumerate(text.splitlines(), start=1):
        out.extend((k, m.group()) for m in NUMBER.finditer(line))
    return out


@pytest.fixture(scope="module")
def generated(tmp_path_factory: pytest.TempPathFactory) -> Path:
    spec = importlib.util.spec_from_file_location("_validation_loops_script", SCRIPT)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up there
    try:
        spec.loader.exec_module(module)
    finally:
        sys.modules.pop(spec.name, None)
    out = tmp_path_factory.mktemp("validation_loops")
    assert module.main(out) == out / "validation_loops.md"
    return out


@pytest.mark.slow
def test_every_number_matches(generated: Path) -> None:
    committed = PAGE.read_text(encoding="utf-8")
    fresh = (generated / "validation_loops.md").read_text(encoding="utf-8")
    a, b = _numbers(committed), _numbers(fresh)
    assert len(b) > 50, "the generated page has suspiciously few numbers"
    lines_a, lines_b = committed.splitlines(), fresh.splitlines()
    for (ka, va), (kb, vb) in zip(a, b, strict=False):
        assert va == vb, (
            f"docs/validation_loops.md line {ka} says {va!r} where the script now computes "
            f"{vb!r} (line {kb}):\n  committed: {lines_a[ka - 1]}\n  computed:  "
            f"{lines_b[kb - 1]}\nregenerate the page with: python examples/validation_loops.py")
    assert len(a) == len(b), (
        f"docs/validation_loops.md has {len(a)} numbers, the script now writes {len(b)}; "
        "regenerate it with: python examples/validation_loops.py")


@pytest.mark.slow
def test_figure_exists(generated: Path) -> None:
    committed = PAGE.read_text(encoding="utf-8")
    figures = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", committed)
    assert figures
    for fig in figures:
        assert (PAGE.parent / fig).is_file(), f"committed page refers to missing {fig}"
        assert (generated / fig).stat().st_size > 10_000, f"script did not write {fig}"
