"""``frfdecouple loops``: independent SISO loops on a decoupled plant and the MIMO verdict."""

from __future__ import annotations

import argparse
import csv
import io
import json
from pathlib import Path
from typing import Any

import numpy as np

from ..analysis import check_loops, design_loops
from ..decoupling import load_decoupling
from ..io import atomic_path
from ..presentation import plot_loops
from ._common import (
    CLIError,
    add_command,
    add_input_options,
    distinct_outputs,
    note,
    output_path,
    plot_path,
    progress,
    read_frf,
    save_figure,
)

__all__ = ["register", "run_loops", "controllers_json", "controllers_csv"]


def register(subparsers: argparse._SubParsersAction) -> None:
    p = add_command(
        subparsers, "loops",
        help="tune one SISO loop per decoupled channel and check the MIMO loop",
        description="""
        Tune one classical controller per decoupled channel of RESULT (a decoupling
        written by 'decouple --json') on the measured plant IN, at the target crossover
        --bandwidth, and judge the closed MIMO loop on the raw, coupled plant: the
        generalized Nyquist verdict and the independence certificate rho(E T~) < 1.
        Prints a per-channel table and a one-line verdict: certified, stable but not
        certified, unstable, or undetermined.

        An unstable or undetermined verdict is a result, not an error: the exit status
        is 0 whatever the verdict, 2 when the input is refused.
        """,
        examples=("frfdecouple loops plant.npz --result result.json --bandwidth 20",
                  "frfdecouple loops plant.npz --result result.json --bandwidth 10 20 \\\n"
                  "      --sample-time 0.0005 --plot loops.png --controllers ctrl.json"))
    p.add_argument("input", metavar="IN", help="FRF file of the plant")
    add_input_options(p)
    p.add_argument("--result", required=True, metavar="RESULT",
                   help="decoupling result (.json or .npz from 'decouple')")
    p.add_argument("--bandwidth", type=float, nargs="+", required=True, metavar="HZ",
                   help="target crossover in Hz: one for all channels or one per channel")
    p.add_argument("--phase-margin", type=float, default=45.0, metavar="DEG",
                   help="requested phase margin (default 45)")
    p.add_argument("--max-lead", type=float, default=60.0, metavar="DEG",
                   help="most phase one lead may add (default 60)")
    p.add_argument("--kind", choices=("lead_lag", "pid"), default="lead_lag",
                   help="controller form (default lead_lag)")
    p.add_argument("--no-integral", action="store_true", help="no integral action")
    p.add_argument("--sample-time", type=float, default=None, metavar="S",
                   help="design a digital controller with this period (s)")
    p.add_argument("--rhp-poles", type=int, default=0, metavar="N",
                   help="open-loop right-half-plane poles of the plant (default 0)")
    p.add_argument("--plot", default=None, metavar="FILE",
                   help="draw the loops figure (.png, .pdf or .svg)")
    p.add_argument("--json", default=None, metavar="FILE",
                   help="write the design and the verdict as JSON")
    p.add_argument("--controllers", default=None, metavar="FILE",
                   help="write the SISO coefficients and the static matrices as FILE.json "
                        "and FILE.csv (FILE's own extension, if .json or .csv, is replaced)")
    p.add_argument("--force", action="store_true", help="overwrite existing output files")
    p.set_defaults(func=run_loops)


def _stem(path: str) -> tuple[str, str]:
    low = path.lower()  # ctrl.JSON is ctrl.json's spelling, not a stem ending in .JSON
    base = path[:-5] if low.endswith(".json") else path[:-4] if low.endswith(".csv") else path
    return base + ".json", base + ".csv"


def _floats(a: Any) -> Any:
    """A list of floats, or ``None`` (JSON null) when absent or not finite (strict JSON
    has no NaN: the Tustin coefficients of a sampling decades faster than fc overflow)."""
    if a is None:
        return None
    arr = np.asarray(a, dtype=float)
    return arr.tolist() if np.all(np.isfinite(arr)) else None


def controllers_json(design: Any) -> dict[str, Any]:
    """The design's controllers and static matrices as a JSON-ready dict."""
    dec = design.decoupling
    chans = []
    for c in design.controllers:
        chans.append({
            "channel": f"c{c.channel + 1}", "feasible": c.feasible, "reason": c.reason,
            "kind": c.kind, "bandwidth_hz": float(c.bandwidth), "gain": float(c.gain),
            "integrator_hz": c.integrator_freq, "lag_hz": c.lag_freq,
            "lead_zero_hz": c.lead_zero_freq, "lead_pole_hz": c.lead_pole_freq,
            "rolloff_hz": c.rolloff_freq, "num": _floats(c.num), "den": _floats(c.den),
            "num_z": _floats(c.num_z), "den_z": _floats(c.den_z),
            "kp": c.kp, "ki": c.ki, "kd": c.kd, "tf": c.tf,
        })
    return {
        "convention": "u = input_transform @ diag(k_i(s)) @ output_transform @ (r - y); "
                      "num/den in s (highest power first), num_z/den_z in z (Tustin)",
        "sample_time": design.sample_time,
        "plant_inputs": list(dec.frf.inputs), "plant_outputs": list(dec.frf.outputs),
        "input_transform": _floats(dec.input_transform),
        "output_transform": _floats(dec.output_transform),
        "channels": chans,
    }


def controllers_csv(design: Any) -> str:
    """The same as CSV: one row per channel, then the two static matrices."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["channel", "feasible", "gain", "integrator_hz", "lag_hz", "lead_zero_hz",
                "lead_pole_hz", "rolloff_hz", "num", "den", "num_z", "den_z"])

    def poly(a: Any) -> str:
        return "" if a is None else " ".join(repr(float(v)) for v in np.asarray(a))

    def opt(v: float | None) -> str:
        return "" if v is None else repr(float(v))

    for c in design.controllers:
        w.writerow([f"c{c.channel + 1}", c.feasible, repr(float(c.gain)), opt(c.integrator_freq),
                    opt(c.lag_freq), opt(c.lead_zero_freq), opt(c.lead_pole_freq),
                    opt(c.rolloff_freq), poly(c.num), poly(c.den), poly(c.num_z),
                    poly(c.den_z)])
    dec = design.decoupling
    r = len(design.controllers)
    w.writerow([])
    w.writerow(["input_transform (plant input x channel)"] + [f"c{i + 1}" for i in range(r)])
    for name, row in zip(dec.frf.inputs, dec.input_transform, strict=True):
        w.writerow([name] + [repr(float(v)) for v in row])
    w.writerow([])
    w.writerow(["output_transform (channel x plant output)"] + list(dec.frf.outputs))
    for i, row in enumerate(dec.output_transform):
        w.writerow([f"c{i + 1}"] + [repr(float(v)) for v in row])
    return buf.getvalue()


def _finite(x: float) -> float | None:
    return float(x) if np.isfinite(x) else None


def _report_json(design: Any, check: Any) -> dict[str, Any]:
    chans = []
    for i, c in enumerate(design.controllers):
        chans.append({
            "channel": f"c{i + 1}", "feasible": c.feasible, "reason": c.reason,
            "nearest_bandwidth_hz": c.nearest_bandwidth, "target_hz": float(c.bandwidth),
            "crossover_hz": _finite(design.crossover[i]),
            "phase_margin_deg": _finite(design.phase_margin[i]),
            "gain_margin_db": _finite(design.gain_margin[i]),
            "modulus_margin": _finite(design.modulus_margin[i]),
            "siso_stable": check.siso_stable[i], "notes": list(c.notes),
        })
    return {
        "verdict": check.verdict, "stable": check.stable, "winding": check.winding,
        "reason": check.reason, "open_loop_rhp_poles": check.open_loop_rhp_poles,
        "certified": check.certified, "certificate_reason": check.certificate_reason,
        "worst_margin": _finite(check.worst_margin),
        "worst_margin_hz": float(check.worst_margin_freq),
        "certified_abs": check.certified_abs, "certified_mu": check.certified_mu,
        "min_abs_det": float(check.min_abs_det),
        "min_inverse_sensitivity": float(check.min_inverse_sensitivity),
        "sample_time": design.sample_time, "channels": chans,
    }


def run_loops(args: argparse.Namespace) -> int:
    inputs = (args.input, args.result)
    plot = plot_path(args.plot, args, inputs=inputs)
    js = output_path(args.json, args, inputs=inputs)
    ctrl_json = ctrl_csv = None
    if args.controllers is not None:
        a, b = _stem(args.controllers)
        ctrl_json, ctrl_csv = output_path(a, args, inputs=inputs), output_path(b, args,
                                                                                inputs=inputs)
    distinct_outputs(plot, js, ctrl_json, ctrl_csv)
    frf = read_frf(args.input, args)
    if Path(args.result).is_dir():
        raise CLIError(f"--result {args.result!r} is a folder, not a result file (.json or .npz)")
    if not Path(args.result).is_file():
        raise CLIError(f"--result {args.result!r}: no such file")
    dec = load_decoupling(args.result).apply(frf)
    bw: Any = args.bandwidth[0] if len(args.bandwidth) == 1 else args.bandwidth
    progress(f"designing {dec.rank} loops")
    design = design_loops(dec, bw, phase_margin=args.phase_margin, kind=args.kind,
                          integral_action=not args.no_integral, max_lead=args.max_lead,
                          sample_time=args.sample_time)
    check = check_loops(frf, design, open_loop_rhp_poles=args.rhp_poles)
    print(design.summary())
    print(check.summary())
    if js is not None:
        with atomic_path(js) as tmp:
            tmp.write_text(json.dumps(_report_json(design, check), indent=2) + "\n",
                           encoding="utf-8")
        note(f"wrote {js}")
    if ctrl_json is not None and ctrl_csv is not None:
        with atomic_path(ctrl_json) as tmp:
            tmp.write_text(json.dumps(controllers_json(design), indent=2) + "\n",
                           encoding="utf-8")
        note(f"wrote {ctrl_json}")
        with atomic_path(ctrl_csv) as tmp:
            tmp.write_text(controllers_csv(design), encoding="utf-8")
        note(f"wrote {ctrl_csv}")
    if plot is not None:
        import matplotlib

        matplotlib.use("Agg")
        save_figure(plot_loops(check, design).figure, plot)
        note(f"wrote {plot}")
    return 0
