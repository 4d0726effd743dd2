"""``frfdecouple experiment``: the paper's coupling experiment on a nearly decoupled FRF."""

from __future__ import annotations

import argparse
import json
import math

from ..analysis import coupling_experiment
from ..io import atomic_path, jsonable
from ._common import (
    CLIError,
    add_command,
    add_fit_options,
    add_input_options,
    fit_options,
    note,
    output_path,
    progress,
    read_frf,
)

__all__ = ["register"]


def register(subparsers: argparse._SubParsersAction) -> None:
    p = add_command(
        subparsers, "experiment",
        help="couple a nearly decoupled plant by known L, R, decouple it, compare",
        description=(
            "The published experimental protocol: H = L G R for a nearly decoupled square FRF "
            "G (file IN), decoupled by the tensor method, its channels aligned with G's; prints "
            "the relative difference per channel and rho(|E|) of G, H and the decoupled H over "
            "the band. L and R default to the paper's 2x2 matrices."
        ),
        examples=("frfdecouple experiment nearly_diagonal.npz --band 1 60",
                  "frfdecouple experiment g3.npz --L 1 .1 0 0 1 .05 .02 0 1 \\\n"
                  "      --R 1 0 .1 .05 1 0 0 .1 1 --json exp.json"),
    )
    p.add_argument("input", metavar="IN", help="FRF file of the nearly decoupled plant G")
    add_input_options(p)
    p.add_argument("--L", type=float, nargs="+", default=None, metavar="A",
                   help="output-side coupling, n*n numbers row by row (default, 2x2: the paper's "
                        "1 0.07 0.031 1)")
    p.add_argument("--R", type=float, nargs="+", default=None, metavar="A",
                   help="input-side coupling, n*n numbers row by row (default, 2x2: the paper's "
                        "1 0.1 0.05 1)")
    add_fit_options(p)
    p.add_argument("--json", default=None, metavar="OUT", help="write the result as JSON")
    p.add_argument("--force", action="store_true", help="overwrite existing output files")
    p.set_defaults(func=run)


def _matrix(values: list[float] | None, flag: str) -> list[list[float]] | None:
    if values is None:
        return None
    n = math.isqrt(len(values))
    if n * n != len(values) or n < 2:
        raise CLIError(
            f"{flag} needs n*n numbers (row by row) for an n x n plant, n >= 2; got "
            f"{len(values)} number(s)"
        )
    return [list(values[i * n:(i + 1) * n]) for i in range(n)]


def run(args: argparse.Namespace) -> int:
    out = output_path(args.json, args, inputs=(args.input,))
    L = _matrix(args.L, "--L")
    R = _matrix(args.R, "--R")
    frf = read_frf(args.input, args)
    opts = fit_options(args)
    band = opts.pop("band", None)
    progress("coupling by L, R and decoupling")
    result = coupling_experiment(frf, L, R, band=band, decouple_options=opts)
    print(result.summary())
    if out is not None:
        with atomic_path(out) as tmp:
            tmp.write_text(json.dumps(jsonable(result.to_dict()), indent=2) + "\n",
                           encoding="utf-8")
        note(f"wrote {out}")
    return 0
