"""Drift checks of the generated pages: a committed page against its script's fresh output.

Each generator in ``examples/`` (``validation.py``, ``validation_loops.py``, ...)
writes a Markdown page and its figures into a folder; the committed page must
hold the same numbers, in the same order, as a fresh run. Shared by the
``tests/test_validation*_page.py`` files.
"""

from __future__ import annotations

import importlib.util
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
NUMBER = re.compile(r"(?<![\w.])[-+]?\d+(?:\.\d+)?(?:[eE][-+]?\d+)?")
FIGURE = re.compile(r"!\[[^\]]*\]\(([^)]+)\)")


def numbers(text: str) -> list[tuple[int, str]]:
    """Every number of ``text`` with its line number."""
    out = []
    for k, line in enumerate(text.splitlines(), start=1):
        out.extend((k, m.group()) for m in NUMBER.finditer(line))
    return out


def run_script(script: Path, out: Path) -> Path:
    """Run ``script``'s ``main(out)`` (the generator writes its page there); the page's path."""
    spec = importlib.util.spec_from_file_location(f"_page_script_{script.stem}", script)
    if spec is None or spec.loader is None:
        raise ImportError(f"cannot load {script}")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up there
    try:
        spec.loader.exec_module(module)
        page = module.main(out)
    finally:
        sys.modules.pop(spec.name, None)
    return Path(page)


def assert_same_numbers(page: Path, fresh: str, script: Path, min_numbers: int) -> None:
    """The committed ``page`` holds the numbers of ``fresh``, line by line, in order."""
    committed = page.read_text(encoding="utf-8")
    a, b = numbers(committed), numbers(fresh)
    assert len(b) > min_numbers, "the generated page has suspiciously few numbers"
    name, cmd = page.relative_to(ROOT), f"python {script.relative_to(ROOT)}"
    lines_a, lines_b = committed.splitlines(), fresh.splitlines()
    for (ka, va), (kb, vb) in zip(a, b, strict=False):
        assert va == vb, (
            f"{name} line {ka} says {va!r} where the script now computes {vb!r} (line {kb}):\n"
            f"  committed: {lines_a[ka - 1]}\n  computed:  {lines_b[kb - 1]}\n"
            f"regenerate the page with: {cmd}")
    assert len(a) == len(b), (
        f"{name} has {len(a)} numbers, the script now writes {len(b)}; regenerate it with: {cmd}")


def assert_figures(page: Path, generated: Path, min_count: int = 1) -> None:
    """Every figure the committed page shows exists, and the fresh run wrote it (> 10 kB)."""
    figures = FIGURE.findall(page.read_text(encoding="utf-8"))
    assert len(figures) >= min_count, f"{page.name} shows {len(figures)} figures"
    for fig in figures:
        assert (page.parent / fig).is_file(), f"committed page refers to missing {fig}"
        made = generated / fig
        assert made.is_file() and made.stat().st_size > 10_000, f"script did not write {fig}"
