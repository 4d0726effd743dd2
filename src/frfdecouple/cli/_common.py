"""Helpers shared by the CLI subcommands (no decoupling logic lives here)."""

from __future__ import annotations

import argparse
import os
from pathlib import Path
from typing import Any

__all__ = ["CLIError", "read_frf", "output_path", "add_fit_options", "fit_options"]


class CLIError(Exception):
    """Bad command-line input: printed as one ``error: ...`` line, exit status 2."""


def read_frf(path: str, **options: Any) -> Any:
    """Read an FRF file with :func:`frfdecouple.load` (format by extension)."""
    from ..io._load import load

    return load(path, **options)


def output_path(path: str | os.PathLike[str] | None, args: argparse.Namespace,
                inputs: tuple[str, ...] = ()) -> Path | None:
    """Validate an output path up front (folder exists, no overwrite unless --force)."""
    if path is None:
        return None
    from ..io._atomic import check_output_path

    return check_output_path(path, force=bool(getattr(args, "force", False)), inputs=inputs)


def add_fit_options(p: argparse.ArgumentParser) -> None:
    """The tensor-decoupling options shared by decouple, compare, report, experiment."""
    p.add_argument("--rank", type=int, default=None,
                   help="number of channels (default min(n_out, n_in))")
    p.add_argument("--band", type=float, nargs=2, metavar=("LO", "HI"), default=None,
                   help="fit band in Hz (edges inclusive)")
    p.add_argument("--integrator", type=int, default=0, metavar="P",
                   help="multiply H by (j 2 pi f)^P before the fit (integrator removal)")
    p.add_argument("--butter", type=float, nargs=3, metavar=("ORDER", "LO", "HI"), default=None,
                   help="Butterworth band-pass weighting: order and edges in Hz")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")


def fit_options(args: argparse.Namespace) -> dict[str, Any]:
    """Keyword arguments for :func:`frfdecouple.decouple` from the parsed options."""
    from .. import Butterworth

    opts: dict[str, Any] = {"rank": args.rank, "integrator": args.integrator, "seed": args.seed}
    if args.band is not None:
        opts["band"] = tuple(args.band)
    if args.butter is not None:
        order, lo, hi = args.butter
        if order != int(order):
            raise CLIError(f"--butter ORDER must be a whole number, got {order:g}")
        opts["weighting"] = Butterworth(order=int(order), low=lo, high=hi)
    return opts
