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
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any, NamedTuple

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


#: Seconds a page's child process may take before it is killed and its test fails.
TIMEOUT = 1800


class _Early(NamedTuple):
    """A page run started at the start of the session (:func:`start_early`)."""

    proc: subprocess.Popen[bytes]
    out: Path
    log: Path


#: The page runs :func:`start_early` started, by script; :func:`run_script` collects them.
_EARLY: dict[Path, _Early] = {}


def _command(script: Path, out: Path) -> list[str]:
    return [sys.executable, "-c", _CHILD, str(script), str(out)]


def _env() -> dict[str, str]:
    return {**os.environ, **_pinned_module().PINNED_ENV}


def _page_path(script: Path, returncode: int, stdout: str, stderr: str) -> Path:
    if returncode != 0:
        raise RuntimeError(f"{script.name} failed ({returncode}):\n{stderr[-4000:]}")
    return Path(stdout.strip().splitlines()[-1])


def start_early(scripts: list[Path], folder: Path) -> None:
    """Start each page script's child process now, each writing into its own subfolder of
    ``folder``, so that the pages (single-threaded, about three minutes in all) run beside
    the rest of the suite instead of after it (``tests/conftest.py`` calls this once the
    tests are collected). :func:`run_script` waits for them; :func:`stop_early` kills what
    is left at the end of the session."""
    for k, script in enumerate(scripts):
        if script in _EARLY:
            continue
        out = folder / f"{k}-{script.stem}"
        out.mkdir(parents=True)
        log = folder / f"{k}-{script.stem}.log"
        with open(log, "wb") as err:
            proc = subprocess.Popen(_command(script, out), env=_env(), stdout=subprocess.PIPE,
                                    stderr=err)
        _EARLY[script] = _Early(proc, out, log)


def stop_early() -> None:
    """Kill the early page runs still running (a session stopped before it needed them)."""
    while _EARLY:
        _, early = _EARLY.popitem()
        if early.proc.poll() is None:
            early.proc.kill()
        early.proc.communicate()


def run_script(script: Path, out: Path) -> Path:
    """Run ``script``'s ``main(out)`` in a child process under the pages' pinned numerics
    (``examples/_pinned.py``: they must be set before numpy is imported, and this process
    has imported it); the page's path.

    Where :func:`start_early` has started the script, this waits for that run and copies
    what it wrote into ``out``: the same child, the same command, the same bits."""
    early = _EARLY.pop(script, None)
    if early is None:
        proc = subprocess.run(_command(script, out), env=_env(), capture_output=True,
                              text=True, timeout=TIMEOUT, check=False)
        return _page_path(script, proc.returncode, proc.stdout, proc.stderr)
    try:
        stdout, _ = early.proc.communicate(timeout=TIMEOUT)
    except subprocess.TimeoutExpired:
        early.proc.kill()
        early.proc.communicate()
        raise
    page = _page_path(script, early.proc.returncode, stdout.decode(),
                      early.log.read_text(encoding="utf-8", errors="replace"))
    shutil.copytree(early.out, out, dirs_exist_ok=True)
    return out / page.relative_to(early.out)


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
