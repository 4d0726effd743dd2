"""Helpers shared by the CLI subcommands (no decoupling logic lives here).

Output conventions: a command's result (summary, table) goes to stdout;
messages (``wrote FILE``, progress, warnings, errors) go to stderr through
the ``frfdecouple.cli`` loggers, whose levels ``main`` sets from ``-q`` /
``-v``.
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import os
import textwrap
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

from ..io import check_output_path, load
from ..preprocessing import Butterworth

__all__ = ["CLIError", "add_command", "read_frf", "add_input_options", "add_max_bytes_option",
           "output_path", "plot_path", "save_figure", "transforms_prefix", "PLOT_SUFFIXES",
           "warn_deprecated_method",
           "distinct_outputs", "add_fit_options", "fit_options", "note", "progress",
           "progress_bar", "EXIT_STATUS"]

#: The exit statuses, shown at the end of every ``--help``.
EXIT_STATUS = """\
exit status:
  0  success
  1  unexpected failure (a bug or a numerical breakdown): one 'error: ...' line;
     --debug shows the traceback
  2  the input was refused: a bad command line, a missing or unreadable file,
     a missing variable, data the method cannot use, or an output that exists
     (pass --force); one 'error: ...' line on stderr and nothing written
  130 interrupted (Ctrl-C)"""

_log = logging.getLogger("frfdecouple.cli")
_progress = logging.getLogger("frfdecouple.cli.progress")


class CLIError(Exception):
    """Bad command-line input: printed as one ``error: ...`` line, exit status 2."""


def note(message: str) -> None:
    """An informational message on stderr (``wrote FILE``); hidden by ``-q``."""
    _log.info(message)


def progress(message: str) -> None:
    """A progress message on stderr: with ``-v``, or when stderr is a terminal; never with -q."""
    _progress.info(message)


@contextlib.contextmanager
def progress_bar(description: str, unit: str) -> Iterator[Callable[..., None] | None]:
    """A tqdm progress bar on stderr, as a callback ``update(done, total, *_)`` for the
    library's ``progress=`` (``None`` when no bar is drawn).

    Drawn when progress messages are shown (``-v``, or stderr a terminal; never with ``-q``):
    candidates or segments done of the total, the elapsed time and the estimated time left.
    """
    import sys

    if not _progress.isEnabledFor(logging.INFO):
        yield None
        return
    try:
        from tqdm import tqdm
    except ImportError:  # pragma: no cover - tqdm is a dependency; without it, no bar
        yield None
        return
    bar = tqdm(total=0, desc=description, unit=unit, file=sys.stderr, leave=False,
               dynamic_ncols=True)

    def update(done: int, total: int, *_: Any) -> None:
        if bar.total != total:
            bar.total = total
        bar.update(done - bar.n)

    try:
        yield update
    finally:
        bar.close()


def warn_deprecated_method(args: argparse.Namespace) -> None:
    """The note for ``--method cpd`` (after the command line is accepted, before the fit)."""
    if getattr(args, "method", None) == "cpd":
        _log.warning("--method cpd is deprecated: it is now --method tensor")


def add_command(subparsers: argparse._SubParsersAction, name: str, *, help: str,
                description: str, examples: Sequence[str]) -> argparse.ArgumentParser:
    """A subcommand parser whose ``--help`` ends with examples and the exit statuses."""
    text = "\n\n".join(textwrap.fill(par, width=79)
                       for par in textwrap.dedent(description).strip().split("\n\n"))
    epilog = "examples:\n" + "\n".join(f"  {ex}" for ex in examples) + "\n\n" + EXIT_STATUS
    return subparsers.add_parser(name, help=help, description=text, epilog=epilog,  # type: ignore[no-any-return]
                                 formatter_class=argparse.RawDescriptionHelpFormatter)


def add_input_options(p: argparse.ArgumentParser) -> None:
    """Options that tell :func:`frfdecouple.load` how to read the FRF file IN."""
    g = p.add_argument_group(
        "reading IN", "format from the extension; variables found by their usual names")
    g.add_argument("--format", choices=("npz", "mat", "uff", "csv"), default=None,
                   help="read IN in this format whatever its extension")
    g.add_argument("--H", default=None, metavar="NAME",
                   help="variable (MAT) or array (NPZ) holding the response H")
    freq = g.add_mutually_exclusive_group()
    freq.add_argument("--freq", default=None, metavar="NAME",
                      help="variable / array holding the frequencies in Hz")
    freq.add_argument("--omega", default=None, metavar="NAME",
                      help="MAT variable holding the frequencies in rad/s")
    g.add_argument("--layout", default=None, metavar="ORDER",
                   help="axis order of H in the file: auto (the default: out_in_freq when the "
                        "last axis holds the frequencies, else freq_out_in when the first "
                        "does), out_in_freq (MATLAB's frd order) or freq_out_in "
                        "(tfestimate's)")
    add_max_bytes_option(g)


def byte_count(text: str) -> int:
    """``--max-bytes`` values: a whole number of bytes, optionally with K, M, G or T (x 1024^n)."""
    units = {"K": 1 << 10, "M": 1 << 20, "G": 1 << 30, "T": 1 << 40}
    t = text.strip().upper().removesuffix("B").removesuffix("I")
    scale = units.get(t[-1:], 1)
    try:
        value = int(t[:-1] if scale > 1 else t) * scale
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"invalid byte count {text!r}: a whole number, optionally with K, M, G or T") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1 byte, got {text!r}")
    return value


def add_max_bytes_option(p: Any) -> None:
    """``--max-bytes N``: the most data an input file may declare (see frfdecouple.load)."""
    p.add_argument("--max-bytes", type=byte_count, default=None, metavar="N",
                   help="refuse input files declaring more than N bytes of data (default 2G; "
                        "K, M, G, T suffixes, powers of 1024)")


def read_frf(path: str, args: argparse.Namespace | None = None) -> Any:
    """Read an FRF file with :func:`frfdecouple.load`, with the options of ``add_input_options``."""
    options: dict[str, Any] = {}
    if args is not None:
        for name in ("format", "H", "freq", "omega", "layout", "max_bytes"):
            value = getattr(args, name, None)
            if value is not None:
                options[name] = value
    progress(f"reading {path}")
    frf = load(path, **options)
    progress(f"read {path}: {frf.n_out} outputs x {frf.n_in} inputs, {frf.n_freq} frequencies "
             f"{frf.freq[0]:g}-{frf.freq[-1]:g} Hz")
    return frf


def output_path(path: str | os.PathLike[str] | None, args: argparse.Namespace,
                inputs: tuple[str, ...] = ()) -> Path | None:
    """Validate an output path up front (folder exists, no overwrite unless --force).

    ``-`` is refused: it is the usual spelling of stdout, which no output option writes
    (results are printed on stdout anyway); a file named ``-`` is ``./-``.
    """
    if path is None:
        return None
    if os.fspath(path) == "-":
        raise CLIError("output '-': writing an output file to stdout is not supported (the "
                       "summary is printed there); give a file name (./- for a file named '-')")
    return check_output_path(path, force=bool(getattr(args, "force", False)), inputs=inputs)


#: Extensions of the figures the command line writes (``--plot``).
PLOT_SUFFIXES = (".png", ".pdf", ".svg")


def plot_path(path: str | None, args: argparse.Namespace, inputs: tuple[str, ...] = (),
              flag: str = "--plot") -> Path | None:
    """:func:`output_path` for a figure: its extension must be one of :data:`PLOT_SUFFIXES`
    (checked before anything is computed or written)."""
    out = output_path(path, args, inputs=inputs)
    if out is not None and out.suffix.lower() not in PLOT_SUFFIXES:
        raise CLIError(f"{flag} output must end in .png, .pdf or .svg, got {str(out)!r}")
    return out


def save_figure(fig: Any, path: Path, dpi: int = 110) -> None:
    """Write a pyplot figure atomically in the format of ``path``'s extension, and close it,
    also when the write fails (no figure is left open: ``plt.get_fignums()``)."""
    import matplotlib.pyplot as plt

    from ..io import atomic_path

    try:
        with atomic_path(path) as tmp:
            fig.savefig(tmp, dpi=dpi, format=path.suffix.lstrip(".").lower())
    finally:
        plt.close(fig)


def transforms_prefix(prefix: str | None, flag: str = "--transforms") -> str | None:
    """The prefix of the transform CSV files, refused when it names a folder (``out/``
    would write ``out/_Ty.csv``); ``out/axis`` writes ``out/axis_Ty.csv``."""
    if prefix is None:
        return None
    if prefix.endswith(("/", os.sep)) or Path(prefix).is_dir():
        raise CLIError(f"{flag} {prefix!r} names a folder; give a file prefix inside it such "
                       f"as {os.path.join(prefix, 'axis')!r} (writes ..._Ty.csv, ..._Tu.csv, "
                       "...)")
    return prefix


def distinct_outputs(*paths: Path | None) -> None:
    """Refuse two output options that name the same file."""
    seen: dict[str, Path] = {}
    for p in paths:
        if p is None:
            continue
        key = os.path.abspath(p)
        if key in seen:
            raise CLIError(f"two outputs name the same file {str(p)!r}")
        seen[key] = p


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"invalid int value: {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be a whole number >= 1, got {value}")
    return value


def add_fit_options(p: argparse.ArgumentParser) -> None:
    """The tensor-decoupling options shared by decouple, compare, report, experiment."""
    g = p.add_argument_group("fit options")
    g.add_argument("--rank", type=_positive_int, default=None, metavar="N",
                   help="number of channels (default min(n_out, n_in))")
    g.add_argument("--band", type=float, nargs=2, metavar=("LO", "HI"), default=None,
                   help="fit band in Hz (edges inclusive; default all frequencies)")
    g.add_argument("--integrator", type=int, default=0, metavar="P",
                   help="multiply H by (j 2 pi f)^P before the fit, P from -4 to 4 (1 removes "
                        "the integrator of velocity sensors; with P > 0 a 0 Hz bin gets no "
                        "weight, with P < 0 it is refused)")
    g.add_argument("--butter", type=float, nargs=3, metavar=("ORDER", "LO", "HI"),
                   default=None, help="Butterworth band-pass weighting: order and edges in Hz")
    g.add_argument("--seed", type=int, default=0, help="random seed (default 0)")


def fit_options(args: argparse.Namespace) -> dict[str, Any]:
    """Keyword arguments for :func:`frfdecouple.decouple` from the parsed options."""
    opts: dict[str, Any] = {"rank": args.rank, "integrator": args.integrator, "seed": args.seed}
    if args.band is not None:
        opts["band"] = tuple(args.band)
    if args.butter is not None:
        order, lo, hi = args.butter
        if order != int(order):
            raise CLIError(f"--butter ORDER must be a whole number, got {order:g}")
        try:
            opts["weighting"] = Butterworth(order=int(order), low=lo, high=hi)
        except ValueError as exc:
            raise CLIError(f"--butter {order:g} {lo:g} {hi:g}: {exc}") from None
    return opts
