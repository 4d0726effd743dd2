"""Shared test fixtures: the in-process command-line runner.

The CLI is tested in-process through :func:`frfdecouple.cli.main` (the code the
``frfdecouple`` entry point runs), which is much faster than a subprocess per
call. ``tests/test_cli_core.py`` keeps one subprocess test of the entry point
itself; ``tests/test_bad_input.py`` runs its CLI rows in subprocesses on
purpose (each row must not be able to crash or hang the test process).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import NamedTuple

import pytest

# plots are written to files; never open a window (takes effect before matplotlib loads)
os.environ.setdefault("MPLBACKEND", "Agg")


#: Doctests (collected from src/) that take seconds: marked ``slow`` like the slow tests.
SLOW_DOCTESTS = frozenset({
    "frfdecouple.presentation._report.render_report",
    "frfdecouple.presentation._report.report",
    "frfdecouple.presentation._blocks.plot_block_bode",
})


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    for item in items:
        if item.name in SLOW_DOCTESTS:
            item.add_marker(pytest.mark.slow)


#: The folder of the early page runs (``pytest_collection_finish``), removed at the end.
_PAGES_FOLDER = pytest.StashKey[Path]()


def pytest_collection_finish(session: pytest.Session) -> None:
    """Start the page runs of the selected drift tests now (``tests/_pages.py``).

    A page test module reads its page from ``run_script(SCRIPT, ...)``; each page is a
    single-threaded child process of up to a minute and more, so they run beside the rest
    of the suite and their tests collect them."""
    import _pages

    scripts: list[Path] = []
    for item in session.items:
        module = getattr(item, "module", None)
        script = getattr(module, "SCRIPT", None)
        if getattr(module, "run_script", None) is _pages.run_script and script not in scripts:
            scripts.append(script)
    if scripts and not session.config.option.collectonly:
        import tempfile

        folder = Path(tempfile.mkdtemp(prefix="frfdecouple-pages-"))
        session.config.stash[_PAGES_FOLDER] = folder
        _pages.start_early(scripts, folder)


def pytest_sessionfinish(session: pytest.Session) -> None:
    import shutil

    import _pages

    _pages.stop_early()
    folder = session.config.stash.get(_PAGES_FOLDER, None)
    if folder is not None:
        shutil.rmtree(folder, ignore_errors=True)


class CLIResult(NamedTuple):
    """What one CLI call did; unpacks as ``code, out, err``."""

    returncode: int
    stdout: str
    stderr: str


#: ``cli(*args, cwd=None) -> CLIResult``: the type of the :func:`cli` fixture.
CLIRunner = Callable[..., CLIResult]


@pytest.fixture
def cli(capsys: pytest.CaptureFixture[str]) -> Iterator[CLIRunner]:
    """Run ``frfdecouple ARGS`` in-process and return its exit status, stdout and stderr.

    ``cli("decouple", path, "--band", 1, 60, cwd=tmp_path)``: arguments are
    converted with ``str``; ``cwd`` is the working folder during the call only.
    Output printed before the call is discarded, so each result holds only the
    call's own output.
    """
    from frfdecouple.cli import main

    def run(*args: object, cwd: str | os.PathLike[str] | None = None) -> CLIResult:
        capsys.readouterr()
        before = Path.cwd()
        if cwd is not None:
            os.chdir(cwd)
        try:
            code = main([str(a) for a in args])
        finally:
            os.chdir(before)
        out, err = capsys.readouterr()
        return CLIResult(code, out, err)

    yield run


# -- headless Chromium --------------------------------------------------------------------------
#: With this variable set to 1 (``.ci/run`` sets it), a missing Chromium fails the browser tests
#: instead of skipping them, so that CI cannot silently lose them.
REQUIRE_CHROMIUM = "FRFDECOUPLE_REQUIRE_CHROMIUM"
#: Where Chromium comes from: ``.ci/run`` provisions the Debian package; tests never install
#: anything themselves.
INSTALL_CHROMIUM = "the Debian package `chromium`, which `.ci/run` provisions (as root)"


class Chromium(NamedTuple):
    """A headless Chromium: ``command(profile, *args)`` is the argument list of one run."""

    binary: str

    def command(self, profile: Path, *args: str) -> list[str]:
        # a fresh profile per run; no network, sync, updates or extensions
        return [self.binary, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
                "--no-first-run", "--disable-background-networking",
                "--disable-component-update", "--disable-sync", "--disable-extensions",
                f"--user-data-dir={profile}", "--virtual-time-budget=10000", *args]


def find_chromium() -> str | None:
    """Path of the ``chromium`` (or ``chromium-browser``) binary, or ``None``."""
    import shutil

    for name in ("chromium", "chromium-browser"):
        path = shutil.which(name)
        if path:
            return path
    return None


def require_chromium() -> Chromium:
    """The installed Chromium; skips without it (fails when ``FRFDECOUPLE_REQUIRE_CHROMIUM=1``)."""
    path = find_chromium()
    if path is None:
        msg = f"chromium is not installed; install {INSTALL_CHROMIUM}"
        if os.environ.get(REQUIRE_CHROMIUM, "") not in ("", "0"):
            pytest.fail(f"{msg}: {REQUIRE_CHROMIUM}={os.environ[REQUIRE_CHROMIUM]} requires it")
        pytest.skip(msg)
    return Chromium(path)


@pytest.fixture(scope="session")
def chromium() -> Chromium:
    """The installed Chromium (see :func:`require_chromium`)."""
    return require_chromium()
