"""Command-line interface: a thin layer over the public API.

Each subcommand lives in its own module with ``register(subparsers)``; bad
input prints one ``error: ...`` line to stderr and exits 2.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys
from collections.abc import Sequence

from ._common import CLIError

__all__ = ["main", "build_parser"]

#: Modules that register subcommands, in the order shown by ``--help``.
_COMMAND_MODULES = ("_core", "_experiment", "_analysis", "_estimate")


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # type: ignore[override]
        raise CLIError(message)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every subcommand registered."""
    from .. import __version__

    parser = _Parser(
        prog="frfdecouple",
        description="Static decoupling of MIMO systems from measured FRFs (tensor / CPD method).",
    )
    parser.add_argument("--version", action="version", version=f"frfdecouple {__version__}")
    parser.add_argument("-v", "--verbose", action="store_true", help="log progress to stderr")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name in _COMMAND_MODULES:
        importlib.import_module(f"{__name__}.{name}").register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; returns the exit status (0 success, 2 bad input)."""
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
        if args.command is None:
            parser.print_help()
            return 2
        logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING,
                            format="%(name)s: %(message)s")
        result = args.func(args)
        return int(result or 0)
    except CLIError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except (ValueError, TypeError, FileNotFoundError, FileExistsError, IsADirectoryError,
            PermissionError, ImportError, KeyError) as exc:
        msg = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        print(f"error: {msg}", file=sys.stderr)
        return 2
