"""``frfdecouple analyze``, ``compare`` and ``report``: interaction analysis and comparison."""

from __future__ import annotations

import argparse

from ..analysis import compare
from ..interaction import interaction_summary
from ..io import atomic_path
from ..presentation import report
from ._common import (
    CLIError,
    add_command,
    add_fit_options,
    add_input_options,
    distinct_outputs,
    fit_options,
    note,
    output_path,
    progress,
    read_frf,
)

__all__ = ["register"]

#: The CLI compares the robust search (its recommended path) with the
#: plain published method, the classical decouplers and no decoupling.
_METHODS = ("robust", "tensor", "svd", "static", "none")


def _comparison_options(p: argparse.ArgumentParser) -> None:
    add_input_options(p)
    add_fit_options(p)
    p.add_argument("--at", type=float, default=None, metavar="F0",
                   help="frequency in Hz for the SVD and static decouplers (default: the grid "
                        "frequency nearest the band's geometric centre)")
    p.add_argument("--methods", nargs="+", default=list(_METHODS), metavar="NAME",
                   help=f"methods to compare (default: {' '.join(_METHODS)})")
    p.add_argument("--criterion", default="interaction_bound",
                   help="measure whose band median names the best method (default "
                        "interaction_bound, i.e. rho(|E|))")


def register(subparsers: argparse._SubParsersAction) -> None:
    p = add_command(
        subparsers, "analyze",
        help="interaction summary of the raw FRF (RGA, Gershgorin, rho(|E|))",
        description="Print the median, 90th percentile and maximum over the band of the "
                    "interaction measures of a square FRF, and the fraction of frequencies with "
                    "generalised diagonal dominance (rho(|E|) < 1).",
        examples=("frfdecouple analyze plant.npz",
                  "frfdecouple analyze plant.mat --H frf --freq f --band 1 60 --json raw.json"),
    )
    p.add_argument("input", metavar="IN", help="FRF file")
    add_input_options(p)
    p.add_argument("--band", type=float, nargs=2, metavar=("LO", "HI"), default=None,
                   help="band in Hz (edges inclusive; default all frequencies)")
    p.add_argument("--json", default=None, metavar="OUT", help="also write the summary as JSON")
    p.add_argument("--force", action="store_true", help="overwrite existing output files")
    p.set_defaults(func=run_analyze)

    p = add_command(
        subparsers, "compare",
        help="compare the robust search, tensor, SVD, static and no decoupling on one FRF",
        description="Run each decoupler on the same FRF and print the band's interaction "
                    "statistics of each decoupled plant, the condition numbers of the "
                    "transforms, the time taken and the best method.",
        examples=("frfdecouple compare plant.npz --band 1 60",
                  "frfdecouple compare plant.npz --band 1 60 --methods tensor svd none \\\n"
                  "      --csv table.csv --json table.json"),
    )
    p.add_argument("input", metavar="IN", help="FRF file")
    _comparison_options(p)
    p.add_argument("--csv", default=None, metavar="OUT", help="write the table as CSV")
    p.add_argument("--json", default=None, metavar="OUT", help="write the table as JSON")
    p.add_argument("--force", action="store_true", help="overwrite existing output files")
    p.set_defaults(func=run_compare)

    p = add_command(
        subparsers, "report",
        help="write one self-contained HTML report (analysis, comparison, plots, transforms)",
        description="Compare the decouplers and write one HTML page with the data description, "
                    "options, raw interaction summary, comparison table, interaction plots, "
                    "Bode matrices before and after (above 8 channels: the interaction map "
                    "and the decoupled loops), the recovered Ty and Tu, the diagnostics "
                    "and every warning. Images are embedded; the page has no external links. "
                    "The comparison table is also printed on stdout.",
        examples=("frfdecouple report plant.npz -o report.html",
                  "frfdecouple report plant.npz --band 1 60 --integrator 1 \\\n"
                  "      --title 'x-y stage' -o stage.html --force"),
    )
    p.add_argument("input", metavar="IN", help="FRF file")
    p.add_argument("-o", "--output", default="report.html", metavar="OUT",
                   help="output HTML file (default report.html)")
    _comparison_options(p)
    p.add_argument("--title", default=None, help="page title")
    p.add_argument("--bandwidth", type=float, default=None, metavar="HZ",
                   help="add a loops section: independent loops at this crossover (Hz)")
    p.add_argument("--force", action="store_true", help="overwrite an existing output file")
    p.set_defaults(func=run_report)


def run_analyze(args: argparse.Namespace) -> int:
    import json

    out = output_path(args.json, args, inputs=(args.input,))
    frf = read_frf(args.input, args)
    band = None if args.band is None else tuple(args.band)
    summary = interaction_summary(frf, band=band)
    print(f"{args.input}: {frf.n_out} outputs x {frf.n_in} inputs, {frf.n_freq} frequencies "
          f"{frf.freq[0]:g}-{frf.freq[-1]:g} Hz")
    print(summary)
    if out is not None:
        with atomic_path(out) as tmp:
            tmp.write_text(json.dumps(summary.to_dict(), indent=2, allow_nan=False) + "\n",
                           encoding="utf-8")
        note(f"wrote {out}")
    return 0


#: The methods the fit options (--rank, --integrator, --butter, --seed) apply to.
_FITTED = ("robust", "tensor")


def _split(args: argparse.Namespace) -> tuple[object, dict[str, object]]:
    opts = fit_options(args)
    band = opts.pop("band", None)
    given = [flag for flag, on in (("--rank", opts.get("rank") is not None),
                                   ("--integrator", bool(opts.get("integrator"))),
                                   ("--butter", "weighting" in opts),
                                   ("--seed", bool(opts.get("seed")))) if on]
    if given and not any(m in _FITTED for m in args.methods):
        raise CLIError(f"{', '.join(given)} set the tensor fit of the robust and tensor methods; "
                       f"--methods {' '.join(args.methods)} has neither (svd, static and none "
                       "have no fit)")
    return band, opts


def run_compare(args: argparse.Namespace) -> int:
    csv_out = output_path(args.csv, args, inputs=(args.input,))
    json_out = output_path(args.json, args, inputs=(args.input,))
    distinct_outputs(csv_out, json_out)
    frf = read_frf(args.input, args)
    band, opts = _split(args)
    progress(f"comparing {', '.join(args.methods)}")
    result = compare(frf, band=band, at=args.at, methods=tuple(args.methods),  # type: ignore[arg-type]
                     criterion=args.criterion, decouple_options=opts)
    print(result)
    if csv_out is not None:
        result.to_csv(csv_out, force=True)
        note(f"wrote {csv_out}")
    if json_out is not None:
        result.to_json(json_out, force=True)
        note(f"wrote {json_out}")
    return 0


def run_report(args: argparse.Namespace) -> int:
    import os

    import matplotlib

    matplotlib.use("Agg")

    out = output_path(args.output, args, inputs=(args.input,))
    if out is not None and out.suffix.lower() not in (".html", ".htm"):
        raise CLIError(f"-o/--output must end in .html or .htm (the report is one HTML page), "
                       f"got {str(out)!r}")
    frf = read_frf(args.input, args)
    band, opts = _split(args)
    progress(f"comparing {', '.join(args.methods)} and drawing the report")
    result = report(frf, out, band=band, at=args.at, methods=tuple(args.methods),  # type: ignore[arg-type]
                    criterion=args.criterion, decouple_options=opts, title=args.title,
                    source=os.path.basename(args.input), force=True,
                    bandwidth=args.bandwidth)
    print(result)
    note(f"wrote {out}")
    return 0
