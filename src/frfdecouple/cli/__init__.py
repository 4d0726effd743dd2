"""Command-line interface: a thin layer over the public API.

Each subcommand lives in its own module with ``register(subparsers)``. A
command's result goes to stdout; messages (``wrote FILE``, progress,
warnings, errors) go to stderr. Exit status: 0 success, 2 refused input
(one ``error: ...`` line), 1 unexpected failure, 130 interrupted; see
:data:`._common.EXIT_STATUS`.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import re
import sys
import traceback
import warnings
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from typing import Any

from .._version import __version__
from ._common import EXIT_STATUS, CLIError

__all__ = ["main", "build_parser"]

#: Modules that register subcommands, in the order shown by ``--help``.
_COMMAND_MODULES = ("_core", "_experiment", "_analysis", "_estimate", "_loops", "_batch")

#: Examples for commands whose module does not give its own (``--help`` epilog).
_EXAMPLES = {
    "estimate": (
        "frfdecouple estimate run1.mat run2.mat run3.mat --u u --y y --fs 1000 -o plant.npz",
        "frfdecouple estimate a.csv b.csv --u f1,f2 --y a1,a2 --time t \\\n"
        "      --nperseg 1024 -o plant.npz",
    ),
}

_EPILOG = """\
examples:
  frfdecouple estimate run1.mat run2.mat --u u --y y --fs 1000 -o plant.npz
  frfdecouple analyze plant.npz --band 1 60
  frfdecouple decouple plant.npz --band 1 60 --json result.json --transforms axis
  frfdecouple compare plant.npz --band 1 60 --csv table.csv
  frfdecouple report plant.npz --band 1 60 -o report.html
  frfdecouple batch runs/*.npz --out results --band 1 60
  frfdecouple COMMAND --help        options and examples of one command

""" + EXIT_STATUS

#: ``exit status`` codes.
EXIT_OK, EXIT_FAILURE, EXIT_REFUSED, EXIT_INTERRUPTED = 0, 1, 2, 130

#: Exceptions that mean "the input was refused": one line, exit status 2.
_REFUSED = (CLIError, ValueError, TypeError, KeyError, FileNotFoundError, FileExistsError,
            IsADirectoryError, NotADirectoryError, PermissionError, ImportError)


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # type: ignore[override]
        raise CLIError(message)


def _add_output_flags(p: argparse.ArgumentParser, *, top: bool) -> None:
    # on the subcommands the flags only set a value when given, so that
    # `frfdecouple -v decouple ...` and `frfdecouple decouple ... -v` both work
    default = {} if top else {"default": argparse.SUPPRESS}
    g = p.add_argument_group("output control")
    g.add_argument("-v", "--verbose", action="store_true",
                   help="progress and the library's log on stderr", **default)  # type: ignore[arg-type]
    g.add_argument("-q", "--quiet", action="store_true",
                   help="only warnings and errors on stderr", **default)  # type: ignore[arg-type]
    g.add_argument("--debug", action="store_true",
                   help="show the traceback of an error", **default)  # type: ignore[arg-type]


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every subcommand registered."""
    parser = _Parser(
        prog="frfdecouple",
        description="Static decoupling of MIMO systems from measured FRFs (the tensor method).",
        epilog=_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"frfdecouple {__version__}")
    _add_output_flags(parser, top=True)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name in _COMMAND_MODULES:
        importlib.import_module(f"{__name__}.{name}").register(sub)
    for name, p in sub.choices.items():
        _add_output_flags(p, top=False)
        p.set_defaults(command_parser=p)  # for _refuse_empty: the command's own options
        if p.epilog is None:
            examples = "\n".join(f"  {ex}" for ex in _EXAMPLES.get(name, ()))
            p.epilog = (f"examples:\n{examples}\n\n" if examples else "") + EXIT_STATUS
            if p.formatter_class is argparse.HelpFormatter:
                # keep the epilog's lines; the description is a single paragraph
                import textwrap

                p.description = textwrap.fill(p.description or "", width=79)
                p.formatter_class = argparse.RawDescriptionHelpFormatter
    return parser


class _StderrHandler(logging.StreamHandler):  # type: ignore[type-arg]
    """Writes to the current ``sys.stderr`` (which tests and callers may replace)."""

    def emit(self, record: logging.LogRecord) -> None:
        self.setStream(sys.stderr)
        super().emit(record)


class _Format(logging.Formatter):
    def format(self, record: logging.LogRecord) -> str:
        msg = record.getMessage()
        if record.name.startswith("frfdecouple.cli"):
            return f"warning: {msg}" if record.levelno >= logging.WARNING else msg
        return f"{record.name}: {msg}"


@contextmanager
def _output(verbose: bool, quiet: bool) -> Iterator[None]:
    """Route messages, progress, the library's log and warnings to stderr."""
    root = logging.getLogger("frfdecouple")
    cli = logging.getLogger("frfdecouple.cli")
    prog = logging.getLogger("frfdecouple.cli.progress")
    saved = [(lg, lg.level, lg.propagate) for lg in (root, cli, prog)]
    handler = _StderrHandler()
    handler.setFormatter(_Format())
    root.addHandler(handler)
    root.propagate = False
    root.setLevel(logging.INFO if verbose else logging.WARNING)
    cli.setLevel(logging.WARNING if quiet else logging.INFO)
    show_progress = not quiet and (verbose or _isatty(sys.stderr))
    prog.setLevel(logging.INFO if show_progress else logging.WARNING)

    def show(message, category, filename, lineno, file=None, line=None):  # type: ignore[no-untyped-def]
        cli.warning("%s", str(message).strip())

    try:
        with warnings.catch_warnings():
            warnings.showwarning = show
            yield
    finally:
        root.removeHandler(handler)
        for lg, level, propagate in saved:
            lg.setLevel(level)
            lg.propagate = propagate


def _isatty(stream: object) -> bool:
    try:
        return bool(stream.isatty())  # type: ignore[attr-defined]
    except (AttributeError, ValueError):
        return False


#: Load options the command line spells as flags (``--H NAME`` for ``H='NAME'``).
_FLAGS = "H|freq|omega|layout|format"


def _flag_list(match: re.Match[str]) -> str:
    names = re.findall(r"'(\w+)'", match.group(1))
    known = [n for n in re.findall(r"'(\w+)'", match.group(3)) if n in _FLAGS.split("|")]
    return (f"{', '.join('--' + n for n in names)} cannot be used with the {match.group(2)!r} "
            f"format; it accepts {', '.join('--' + n for n in known) or 'none of them'}")


#: Library hints in keyword-argument form, and their command-line spelling.
_HINTS: tuple[tuple[re.Pattern[str], Any], ...] = (
    (re.compile(r"load\(\) got unknown option\(s\) \[([^\]]*)\] for the '(\w+)' format; "
                r"it accepts (\[[^\]]*\]|no options)"), _flag_list),
    (re.compile(r"pass H=/freq="), "pass --H/--freq"),
    (re.compile(rf"pass ({_FLAGS})=(?=[\s)]|$)"), r"pass --\1"),
    (re.compile(r"\(or 'auto'\)"), "(or auto)"),
    (re.compile(r"pass --force \(force=True\)"), "pass --force"),
    (re.compile(r"pass an invertible real (\d+)x(\d+) (L|R)\b"),
     r"pass --\3 with \1x\2 numbers, row by row, of an invertible matrix"),
)


_KEYWORD = re.compile(rf"(?<![\w-])({_FLAGS})='([^']*)'")


def _message(exc: BaseException) -> str:
    """The first line of the error, with the library's keyword hints spelled as flags."""
    text = str(exc).strip()
    if isinstance(exc, KeyError) and exc.args:
        text = str(exc.args[0])
    msg = text.splitlines()[0] if text else type(exc).__name__
    for pattern, repl in _HINTS:
        msg = pattern.sub(repl, msg)
    if "pass " in msg:  # a hint: every keyword it names is a flag here
        msg = _KEYWORD.sub(r"--\1 \2", msg)
    return msg


#: Options whose empty value means "the default" (every other string names a file, a
#: variable or a choice, where '' is a mistake such as an unset shell variable).
_MAY_BE_EMPTY = frozenset({"title"})


def _refuse_empty(args: argparse.Namespace) -> None:
    """Refuse an empty file name or value: ``--out ""`` wrote into the working folder, ``""``
    as IN or --result was reported as the folder '.'."""
    for action in args.command_parser._actions:
        if action.dest in _MAY_BE_EMPTY or not hasattr(args, action.dest):
            continue
        value = getattr(args, action.dest)
        values = value if isinstance(value, list) else [value]
        if any(isinstance(v, str) and not v.strip() for v in values):
            name = "/".join(action.option_strings) or str(action.metavar or action.dest)
            raise CLIError(f"argument {name}: empty value {value!r}; give a file name or value")


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI and return its exit status.

    0 success; 2 the input was refused (command line, files or data; one
    ``error: ...`` line on stderr, nothing written); 1 an unexpected
    failure (one line; ``--debug`` adds the traceback); 130 interrupted.
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in argv
    try:
        parser = build_parser()
        try:
            args = parser.parse_args(argv)
        except SystemExit as exc:  # --help, --version
            return int(exc.code or 0) if not isinstance(exc.code, str) else EXIT_REFUSED
        if args.command is None:
            parser.print_help(sys.stderr)
            return EXIT_REFUSED
        if args.verbose and args.quiet:
            raise CLIError("-v/--verbose and -q/--quiet exclude each other")
        _refuse_empty(args)
        debug = args.debug
        with _output(args.verbose, args.quiet):
            return int(args.func(args) or EXIT_OK)
    except _REFUSED as exc:
        if debug:
            traceback.print_exc(file=sys.stderr)
        print(f"error: {_message(exc)}", file=sys.stderr)
        return EXIT_REFUSED
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:
        # the reader of stdout went away (`frfdecouple compare x.npz | head`)
        import os

        try:
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, sys.stdout.fileno())
        except (OSError, ValueError):
            pass
        return EXIT_FAILURE
    except Exception as exc:  # one line instead of a traceback
        if debug:
            traceback.print_exc(file=sys.stderr)
        hint = "" if debug else "; rerun with --debug for the traceback"
        print(f"error: {type(exc).__name__}: {_message(exc)}{hint}", file=sys.stderr)
        return EXIT_FAILURE
