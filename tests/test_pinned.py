"""The validation pages' pinned numerics (``examples/_pinned.py``): the pin takes, and says why not.

The drift tests (``tests/_pages.py``) trust a child process started with
``PINNED_ENV`` to run OpenBLAS's Haswell kernels and numpy's X86_V3 loops; these tests
check that it does, and that an unpinned process or an unsupported machine is named.
"""

from __future__ import annotations

import os
import subprocess
import sys

import pytest
from _pages import EXAMPLES, _pinned_module

pinned = _pinned_module()

_CHILD = (
    "import sys; sys.path.insert(0, sys.argv[1]); import numpy, _pinned; _pinned.check(); "
    "from threadpoolctl import threadpool_info; "
    "print(sorted({d.get('architecture') for d in threadpool_info() "
    "if d.get('internal_api') == 'openblas'}))"
)


def test_an_unpinned_process_is_refused(monkeypatch: pytest.MonkeyPatch) -> None:
    for k in pinned.PINNED_ENV:
        monkeypatch.delenv(k, raising=False)
    assert not pinned.pinned()
    with pytest.raises(RuntimeError, match="not run under examples/_pinned.PINNED_ENV"):
        pinned.check()


def test_a_child_under_the_pinned_environment_runs_the_pinned_kernels() -> None:
    why = pinned.unreproducible()
    if why is not None:
        pytest.skip(why)
    env = {**os.environ, **pinned.PINNED_ENV}
    proc = subprocess.run([sys.executable, "-c", _CHILD, str(EXAMPLES)], env=env,
                          capture_output=True, text=True, timeout=120, check=False)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "['Haswell']"


def test_a_machine_that_cannot_reproduce_the_pages_is_named(
        monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(pinned.platform, "machine", lambda: "aarch64")
    assert pinned.unreproducible() == (
        "the pages are pinned to x86-64 numerics; this machine is aarch64")


def test_the_page_scripts_pin_before_numpy_is_imported() -> None:
    for name in ("validation", "validation_blocks", "validation_sets", "validation_loops"):
        text = (EXAMPLES / f"{name}.py").read_text(encoding="utf-8")
        first = min(text.index(s) for s in ("import numpy", "import frfdecouple") if s in text)
        assert text.index("_pinned.pin()") < first, name
        assert "_pinned.NOTE" in text, name
