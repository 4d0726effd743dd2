"""``frfdecouple demo`` and ``frfdecouple decouple``."""

from __future__ import annotations

import argparse
from pathlib import Path

from ..decoupling import decouple, load_decoupling, robust_decouple
from ..io import FORMATS, export_transforms, save, transform_paths
from ..presentation import REPORT_BODE_MAX_CHANNELS, plot_bode_matrix, plot_interaction_map
from ._blocks import parse_blocks, run_blocks
from ._common import (
    CLIError,
    add_command,
    add_fit_options,
    add_input_options,
    distinct_outputs,
    fit_options,
    note,
    output_path,
    plot_path,
    progress,
    progress_bar,
    read_frf,
    save_figure,
    transforms_prefix,
    warn_deprecated_method,
)

__all__ = ["register"]


def register(subparsers: argparse._SubParsersAction) -> None:
    d = add_command(
        subparsers, "demo",
        help="run the bundled published and measured examples, write plots and a report",
        description=(
            "Runs the published 2x2 simulation and the bundled measured examples, prints the "
            "summaries and writes Bode matrices (PNG), JSON results and an HTML report into DIR. "
            "The demo owns DIR and replaces its own files there (any other file in DIR is kept); "
            "it refuses a folder it did not make."
        ),
        examples=("frfdecouple demo --quick -o demo    # the published example only, seconds",
                  "frfdecouple demo                    # also the measured data, ~1 minute"),
    )
    d.add_argument("-o", "--output", default="frfdecouple-demo", metavar="DIR",
                   help="output folder (default ./frfdecouple-demo)")
    d.add_argument("--quick", action="store_true",
                   help="only the published simulation (seconds); skip the measured data")
    d.set_defaults(func=run_demo)

    p = add_command(
        subparsers, "decouple",
        help="decouple an FRF file; write the result (JSON), the transforms (CSV), a Bode plot",
        description=(
            "Decouple the FRF in IN (.npz with freq [Hz] and H (n_out, n_in, n_freq); other "
            "formats by extension). Prints the summary (and, for the robust search, its "
            "candidate table) on stdout. --json writes the result format, --transforms the "
            "matrices a controller applies as labelled CSV files, --plot a before/after Bode "
            "matrix. Every output is checked before the fit and written atomically; an "
            "existing file is kept unless --force."
        ),
        examples=(
            "frfdecouple decouple plant.npz --band 1 60 --json result.json",
            "frfdecouple decouple plant.npz --method tensor --band 1 60 --integrator 1 \\\n"
            "      --butter 5 0.5 60 --plot bode.png",
            "frfdecouple decouple plant.mat --H frf --freq f --transforms axis\n"
            "      # writes axis_Ty.csv axis_Tu.csv axis_Ty_pinv.csv axis_Tu_pinv.csv",
            "frfdecouple decouple plant.npz --band 1 60 --decoupled siso.mat   "
            "# the SISO loops",
            "frfdecouple decouple rotor.npz --blocks 2,2,1,1 --plot blocks.png   "
            "# block-diagonal",
            "frfdecouple decouple rotor.npz --blocks auto   # blocks chosen from the data",
            "frfdecouple decouple plant.npz --band 1 60 --criterion loops --bandwidth 20   "
            "# the decoupler whose 20 Hz loops are certified with the widest margin",
            "frfdecouple decouple A.npz B.npz C.npz --sets --band 1 60 --plot sets.png",
        ),
    )
    p.add_argument("input", metavar="IN", nargs="+", help="FRF file (several with --sets)")
    p.add_argument("--sets", action="store_true",
                   help="several files: one decoupler for all the sets (decouple_sets, or "
                        "robust_decouple_sets with --method robust)")
    add_input_options(p)
    add_fit_options(p)
    p.add_argument("--method", choices=("robust", "tensor", "cpd"), default=None,
                   help="robust: candidate search never worse than raw (default); tensor: the "
                        "plain published method (cpd: its old name, deprecated); not with "
                        "--blocks")
    p.add_argument("--criterion", default="interaction_bound", metavar="NAME",
                   help="what the robust search minimises over the band: an interaction "
                        "measure (default interaction_bound, i.e. median rho(|E|)) or 'loops' "
                        "(SISO loops designed at --bandwidth on each candidate, scored by the "
                        "MIMO certificate's worst margin); --method robust only")
    p.add_argument("--bandwidth", type=float, default=None, metavar="HZ",
                   help="crossover of the loops in Hz, required with --criterion loops")
    p.add_argument("--blocks", default=None, metavar="SIZES",
                   help="block-diagonal decoupling: block sizes such as 2,1,1,1,1, or 'auto' "
                        "to choose them from the data (suggest_blocks); --method does not apply "
                        "and is refused")
    p.add_argument("--json", default=None, metavar="OUT.json", help="write the result (JSON)")
    p.add_argument("--transforms", default=None, metavar="PREFIX",
                   help="write Ty, Tu, pinv(Ty), pinv(Tu) as PREFIX_Ty.csv, PREFIX_Tu.csv, "
                        "PREFIX_Ty_pinv.csv, PREFIX_Tu_pinv.csv")
    p.add_argument("--decoupled", default=None, metavar="OUT",
                   help="write the decoupled plant pinv(Ty) H pinv(Tu) as an FRF file (.npz, "
                        ".mat, .uff, .csv by extension), e.g. to tune the SISO loops on it")
    p.add_argument("--plot", default=None, metavar="OUT.png",
                   help="write a before/after Bode matrix (.png, .pdf or .svg); above 8 "
                        "channels, as the report, the interaction map |G_ij| / |G_jj| of the "
                        "raw and the decoupled plant instead (a readable Bode matrix of a "
                        "20x20 plant would be 400 panels)")
    p.add_argument("--force", action="store_true", help="overwrite existing output files")
    p.set_defaults(func=run_decouple)

    e = add_command(
        subparsers, "export",
        help="write the transforms of a saved result (JSON or NPZ) as labelled CSV matrices",
        description=(
            "Read a result written by `frfdecouple decouple --json` (or Decoupling.save) and "
            "write PREFIX_Ty.csv, PREFIX_Tu.csv and the matrices a controller applies, "
            "PREFIX_Ty_pinv.csv (sensors -> decoupled measurements) and PREFIX_Tu_pinv.csv "
            "(decoupled controller outputs -> actuators). Layout in docs/formats.md; "
            "frfdecouple.load_transforms(PREFIX) reads them back bit-identical."
        ),
        examples=("frfdecouple export result.json axis",
                  "frfdecouple export result.json controller/axis --no-inverses --force"),
    )
    e.add_argument("result", metavar="RESULT", help="result file (.json or .npz)")
    e.add_argument("prefix", metavar="PREFIX", help="output path prefix of the CSV files")
    e.add_argument("--no-inverses", action="store_true",
                   help="only Ty and Tu, not their pseudo-inverses")
    e.add_argument("--force", action="store_true", help="overwrite existing output files")
    e.set_defaults(func=run_export)


def _transform_outputs(prefix: str | None, args: argparse.Namespace, inputs: tuple[str, ...],
                       inverses: bool = True, flag: str = "--transforms") -> list[Path]:
    prefix = transforms_prefix(prefix, flag)
    if prefix is None:
        return []

    return [output_path(p, args, inputs=inputs)  # type: ignore[misc]
            for p in transform_paths(prefix, inverses=inverses).values()]


def run_decouple(args: argparse.Namespace) -> int:
    if args.blocks is not None and args.method is not None:
        raise CLIError(f"--method {args.method} does not apply with --blocks (block "
                       "decoupling has its own fit); leave --method out")
    if args.method is None:
        args.method = "robust"
    if args.criterion != "interaction_bound" or args.bandwidth is not None:
        if args.sets or len(args.input) > 1 or args.blocks is not None:
            raise CLIError("--criterion and --bandwidth apply to the robust search of one FRF; "
                           "they do not combine with --sets or --blocks")
    if args.sets or len(args.input) > 1:
        from ._sets import run_decouple_sets

        return run_decouple_sets(args)
    args.input = args.input[0]
    json_out = output_path(args.json, args, inputs=(args.input,))
    plot_out = plot_path(args.plot, args, inputs=(args.input,))
    if json_out is not None and json_out.suffix.lower() != ".json":
        raise CLIError(f"--json output must end in .json, got {str(json_out)!r}")
    plant_out = output_path(args.decoupled, args, inputs=(args.input,))
    if plant_out is not None:
        if plant_out.suffix.lower() not in FORMATS:
            raise CLIError(f"--decoupled output {str(plant_out)!r}: the extension must be one "
                           f"of {sorted(FORMATS)}")
    transforms = _transform_outputs(args.transforms, args, (args.input,))
    distinct_outputs(json_out, plot_out, plant_out, *transforms)
    if args.method != "robust" and (args.criterion != "interaction_bound"
                                    or args.bandwidth is not None):
        raise CLIError("--criterion and --bandwidth choose what the robust search minimises: "
                       f"they need --method robust, got --method {args.method}")
    if args.criterion == "loops" and args.bandwidth is None:  # before reading the file
        raise CLIError("--criterion loops needs --bandwidth HZ, the crossover of the SISO "
                       "loops designed on each candidate")
    if args.bandwidth is not None and args.criterion != "loops":
        raise CLIError(f"--bandwidth is used only with --criterion loops, got --criterion "
                       f"{args.criterion}")
    blocks = None if args.blocks is None else parse_blocks(args.blocks)
    warn_deprecated_method(args)
    frf = read_frf(args.input, args)
    opts = fit_options(args)
    if blocks is not None:
        return run_blocks(args, frf, opts, blocks, json_out=json_out, plot_out=plot_out,
                          plant_out=plant_out, transforms=bool(transforms))
    if args.method == "robust":
        band = opts.pop("band", None)
        if band is None:
            band = (float(frf.freq[0]), float(frf.freq[-1]))
        progress(f"robust search over {band[0]:g}-{band[1]:g} Hz")
        with progress_bar("robust search", "candidate") as bar:
            result = robust_decouple(
                frf, band=band, seed=opts.pop("seed"), decouple_options=opts, progress=bar,
                criterion=args.criterion, bandwidth=args.bandwidth)
        dec = result.best
        print(result.table())
        print()
    else:
        progress("tensor decoupling")
        dec = decouple(frf, **opts)
    print(dec.summary())
    if json_out is not None:
        dec.save(json_out, force=True)
        note(f"wrote {json_out}")
    if transforms:
        for path in export_transforms(dec, args.transforms, force=True):
            note(f"wrote {path}")
    if plant_out is not None:
        save(dec.decoupled, plant_out, force=True)
        note(f"wrote {plant_out}")
    if plot_out is not None:
        progress("drawing the Bode matrix")
        _bode_before_after(dec, plot_out)
        note(f"wrote {plot_out}")
    return 0


def run_export(args: argparse.Namespace) -> int:
    inverses = not args.no_inverses
    _transform_outputs(args.prefix, args, (args.result,), inverses=inverses, flag="PREFIX")
    dec = load_decoupling(args.result)
    for path in export_transforms(dec, args.prefix, force=True, inverses=inverses):
        note(f"wrote {path}")
    return 0


def _bode_before_after(dec, path: Path) -> None:  # type: ignore[no-untyped-def]
    import matplotlib

    matplotlib.use("Agg")

    raw = dec.frf
    if max(raw.n_out, raw.n_in) > REPORT_BODE_MAX_CHANNELS:
        # as the report: the Bode matrix of a large plant is unreadable (and slow: 28 s for
        # a 20x20 one), its interaction map says which couplings are left
        plants = [raw, dec.decoupled] if raw.n_out == raw.n_in else [dec.decoupled]
        names = ["raw H", f"decoupled ({dec.method})"][-len(plants):]
        fig = plot_interaction_map(plants, labels=names, band=dec.band).figure
        note(f"the plant has {max(raw.n_out, raw.n_in)} channels (more than "
             f"{REPORT_BODE_MAX_CHANNELS}): --plot draws the interaction map of the raw and "
             "decoupled plants, not their Bode matrices")
    elif (raw.n_out, raw.n_in) != (dec.decoupled.n_out, dec.decoupled.n_in):
        fig = plot_bode_matrix([dec.decoupled], labels=[f"decoupled ({dec.method})"],
                               band=dec.band, emphasize_diagonal=True,
                               title="decoupled plant pinv(Ty) H pinv(Tu)").figure
    else:
        fig = plot_bode_matrix(
            [raw, dec.decoupled],
            labels=["raw H", f"decoupled ({dec.method})"], band=dec.band,
            emphasize_diagonal=True, title="before / after decoupling").figure
    save_figure(fig, path)


def _clean_demo_dir(out: Path) -> None:
    """The demo owns its folder: remove its own earlier files, keep anything else."""
    from ._demo import DEMO_FILES

    marker = out / ".frfdecouple-demo"
    if out.exists() and not out.is_dir():
        raise CLIError(f"demo output {str(out)!r} exists and is not a folder")
    if out.is_dir() and any(out.iterdir()) and not marker.exists():
        raise CLIError(
            f"demo output folder {str(out)!r} exists and was not made by the demo; choose "
            "another folder with -o"
        )
    if out.is_dir():
        for name in DEMO_FILES:  # only the demo's own files: never the user's
            item = out / name
            if item.is_file() or item.is_symlink():
                item.unlink()
    out.mkdir(parents=True, exist_ok=True)
    marker.write_text("This folder is written by `frfdecouple demo`; it replaces its files.\n")


def run_demo(args: argparse.Namespace) -> int:
    from ._demo import paper_demo, real_data_demo

    out = Path(args.output)
    _clean_demo_dir(out)
    paper_demo(out)
    if not args.quick:
        real_data_demo(out)
    from ._demo import DEMO_FILES

    print(f"\ndemo files written to {out}/")
    for name in sorted(DEMO_FILES):
        if (out / name).is_file():
            print(f"  {name}")
    return 0
