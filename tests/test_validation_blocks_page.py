"""The committed docs/validation_blocks.md matches what examples/validation_blocks.py computes.

Reruns the script into a temporary folder and compares every number of the two
pages, so the page cannot drift from the code.
"""

from __future__ import annotations

import importlib.util
import re
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SCRIPT = ROOT / "examples" / "validation_blocks.py"
PAGE = ROOT / "docs" / "validation_blocks.md"
NUMBER = re.compile(r"(?<![\w.])[-+]?\d+(?:\.\d+)?(?:[eE][-+]?\d+)?")


def _numbers(text: str) -> list[tuple[int, str]]:
    out = []
    for k, line in enumerate(text.splitlines(), start=1):
        out.extend((k, m.group()) for m in NUMBER.finditer(line))
    return out


@pytest.mark.slow
def test_every_number_matches(tmp_path: Path) -> None:
    spec = importlib.util.spec_from_file_location("_validation_blocks_script", SCRIPT)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    try:
        spec.loader.exec_module(module)
    finally:
        sys.modules.pop(spec.name, None)
    fresh = module.main(tmp_path).read_text(encoding="utf-8")
    committed = PAGE.read_text(encoding="utf-8")
    a, b = _numbers(committed), _numbers(fresh)
    assert len(b) > 150, "the generated page has suspiciously few numbers"
    lines_a, lines_b = committed.splitlines(), fresh.splitlines()
    for (ka, va), (kb, vb) in zip(a, b, strict=False):
        assert va == vb, (
            f"docs/validation_blocks.md line {ka} says {va!r} where the script now computes "
            f"{vb!r} (line {kb}):\n  committed: {lines_a[ka - 1]}\n  computed:  "
            f"{lines_b[kb - 1]}\nregenerate the page with: python examples/validation_blocks.py")
    assert len(a) == len(b), (
        f"docs/validation_blocks.md has {len(a)} numbers, the script now writes {len(b)}; "
        "regenerate it with: python examples/validation_blocks.py")
