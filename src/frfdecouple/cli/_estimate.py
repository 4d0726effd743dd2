"""``frfdecouple estimate``: an FRF from measured time records (multi-experiment H1)."""

from __future__ import annotations

import argparse
import logging

from ..data import estimate_frf
from ..io import FORMATS, read_time_record, sampling_frequency, save
from ._common import CLIError, add_max_bytes_option, note, output_path, progress_bar

__all__ = ["register"]

log = logging.getLogger("frfdecouple.cli")

_DESCRIPTION = """\
Estimate the MIMO FRF from measured time records with frfdecouple.estimate_frf
(multi-experiment H1: the cross-spectra of all segments of all RECORD files are
summed, so several runs that each excite one input direction combine into the
full FRF). Each RECORD is one experiment: a MAT-file (v4 to v7.3), an .npz or a
CSV file. --u / --y / --time name the variables (MAT, NPZ) or columns (CSV);
a comma-separated list stacks several as channels in that order; a 2-D
variable is (n_samples, n_channels) or (n_channels, n_samples): time runs
along the axis matching --time, else the longer one; a struct field is
named struct.field. CSV layout: optional '#' comment lines,
one header line naming every column, then one row per sample (',' ';' or tab
separated). The sampling frequency is --fs, or comes from the time stamps
--time (mean interval; they must be uniform; all files must agree). The FRF
(with std and coherence) is written to OUT (.npz; other FRF formats by
extension), atomically; an existing OUT is kept unless --force."""


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "estimate",
        help="estimate an FRF from measured time records (MAT, NPZ, CSV)",
        description=_DESCRIPTION,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("records", nargs="+", metavar="RECORD",
                   help="time-record files (.mat, .npz, .csv), one experiment each")
    p.add_argument("--u", required=True, metavar="NAME[,NAME...]",
                   help="input signal variable(s) / column(s)")
    p.add_argument("--y", required=True, metavar="NAME[,NAME...]",
                   help="output signal variable(s) / column(s)")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--fs", type=float, metavar="HZ", help="sampling frequency in Hz")
    src.add_argument("--time", metavar="NAME", help="variable / column of time stamps in seconds")
    p.add_argument("--nperseg", type=int, default=None, metavar="N",
                   help="segment length in samples: resolution fs/N (default: the largest power "
                        "of two not above an eighth of the shortest record, at least 8)")
    p.add_argument("--detrend", choices=("mean", "constant", "linear", "none"), default="mean",
                   help="what is removed before the spectra: the record mean (default), each "
                        "segment's mean or least-squares line (for sensor drift; broadband "
                        "inputs only), or nothing")
    p.add_argument("--band", type=float, nargs=2, metavar=("LO", "HI"), default=None,
                   help="estimate only the lines from LO to HI Hz (edges inclusive), for "
                        "band-limited excitation: the lines above a low-pass excitation's "
                        "cut-off carry no input power (default: every line up to fs/2)")
    p.add_argument("-o", "--output", required=True, metavar="OUT",
                   help="FRF file to write (.npz recommended)")
    p.add_argument("--force", action="store_true", help="overwrite OUT if it exists")
    add_max_bytes_option(p)
    p.set_defaults(func=run_estimate)


def run_estimate(args: argparse.Namespace) -> int:
    out = output_path(args.output, args, inputs=tuple(args.records))
    if out is None:  # pragma: no cover - argparse makes -o required
        raise CLIError("-o OUT is required")
    if out.suffix.lower() not in FORMATS:
        raise CLIError(f"output {str(out)!r}: the extension must be one of {sorted(FORMATS)} "
                       "(.npz recommended)")
    if args.fs is not None and not args.fs > 0:
        raise CLIError(f"--fs must be > 0 (Hz), got {args.fs:g}")
    limit = {} if args.max_bytes is None else {"max_bytes": args.max_bytes}
    records = [read_time_record(path, u=args.u, y=args.y, time=args.time, **limit)
               for path in args.records]
    if args.fs is not None:
        fs = float(args.fs)
    else:
        rates = [sampling_frequency(r.time, r.path) for r in records]  # type: ignore[arg-type]
        fs = rates[0]
        for r, rate in zip(records, rates, strict=True):
            if abs(rate - fs) > 1e-9 * fs:
                raise CLIError(f"{r.path!r} is sampled at {rate:.12g} Hz but {records[0].path!r} "
                               f"at {fs:.12g} Hz; all records must share one sampling frequency")
    first = records[0]
    for r in records[1:]:
        if r.inputs != first.inputs or r.outputs != first.outputs:
            raise CLIError(f"{r.path!r} has channels {r.inputs} -> {r.outputs} but "
                           f"{first.path!r} has {first.inputs} -> {first.outputs}")
    with progress_bar("estimate_frf", "segment") as bar:
        frf = estimate_frf([(r.u, r.y) for r in records], fs, nperseg=args.nperseg,
                           detrend=args.detrend, progress=bar,
                           band=None if args.band is None else tuple(args.band))
    frf = frf.replace(inputs=first.inputs, outputs=first.outputs)
    save(frf, out, force=True)
    print(f"estimated {frf.n_out}x{frf.n_in} FRF from {len(records)} record(s) at fs = {fs:g} Hz: "
          f"{frf.n_freq} frequencies {frf.freq[0]:g}-{frf.freq[-1]:g} Hz "
          f"(resolution {frf.freq[1] - frf.freq[0] if frf.n_freq > 1 else frf.freq[0]:g} Hz)")
    note(f"wrote {out}")
    return 0
