"""Drift checks of the generated pages: a committed page against its script's fresh output.

Each generator in ``examples/`` (``validation.py``, ``validation_loops.py``, ...)
writes a Markdown page and its figures into a folder; the committed page must
hold the same numbers, in the same order, as a fresh run. The fresh run is a child
process under the pages' pinned numerics (``examples/_pinned.py``: OpenBLAS's Haswell
kernels on one thread, numpy's loops up to X86_V3), the numerics the committed pages were
written with; a machine that cannot run those (not x86-64 with AVX2 and FMA, or numpy not
on OpenBLAS) skips the comparison and says why. Shared by the
``tests/test_validation*_page.py`` files.
"""

from __future__ import annotations

import importlib.util
import os
import re
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parent.parent
EXAMPLES = ROOT / "examples"
NUMBER = re.compile(r"(?<![\w.])[-+]?\d+(?:\.\d+)?(?:[eE][-+]?\d+)?")
FIGURE = re.compile(r"!\[[^\]]*\]\(([^)]+)\)")


def numbers(text: str) -> list[tuple[int, str]]:
    """Every number of ``text`` with its line number."""
    out = []
    for k, line in enumerate(text.splitlines(), start=1):
        out.extend((k, m.group()) for m in NUMBER.finditer(line))
    return out


#: The child process of :func:`run_script`: checks the pinned numerics, runs ``main(out)``.
_CHILD = """
import importlib.util, sys
script, out = sys.argv[1], sys.argv[2]
sys.path.insert(0, str(__import__("pathlib").Path(script).parent))
import numpy  # noqa: F401  (loaded under the pinned environment)
import _pinned
_pinned.check()
spec = importlib.util.spec_from_file_location("_page_script", script)
module = importlib.util.module_from_spec(spec)
sys.modules[spec.name] = module  # dataclasses look their module up there
spec.loader.exec_module(module)
print(module.main(out))
"""


def _pinned_module() -> Any:
    spec = importlib.util.spec_from_file_location("_pages_pinned", EXAMPLES / "_pinned.py")
    if spec is None or spec.loader is None:
        raise ImportError(f"cannot load {EXAMPLES / '_pinned.py'}")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def run_script(script: Path, out: Path) -> Path:
    """Run ``script``'s ``main(out)`` in a child process under the pages' pinned numerics
    (``examples/_pinned.py``: they must be set before numpy is imported, and this process
    has imported it); the page's path."""
    env = {**os.environ, **_pinned_module().PINNED_ENV}
    proc = subprocess.run([sys.executable, "-c", _CHILD, str(script), str(out)], env=env,
                          capture_output=True, text=True, timeout=1800, check=False)
    if proc.returncode != 0:
        raise RuntimeError(f"{script.name} failed ({proc.returncode}):\n{proc.stderr[-4000:]}")
    return Path(proc.stdout.strip().splitlines()[-1])


def assert_same_numbers(page: Path, fresh: str, script: Path, min_numbers: int) -> None:
    """The committed ``page`` holds the numbers of ``fresh``, line by line, in order."""
    why = _pinned_module().unreproducible()
    if why is not None:
        pytest.skip(f"{why}: the committed {page.name} holds the numbers of the pinned x86-64 "
                    "numerics (examples/_pinned.py), which this machine cannot reproduce")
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
