"""``frfdecouple decouple A.npz B.npz ... --sets``: one decoupler for several FRF sets."""

from __future__ import annotations

import argparse
from collections import Counter
from pathlib import Path

from ..analysis import decouple_sets, robust_decouple_sets
from ..io import export_transforms, transform_paths
from ..presentation import plot_sets
from ._common import (
    CLIError,
    distinct_outputs,
    fit_options,
    note,
    output_path,
    plot_path,
    progress,
    read_frf,
    save_figure,
    transforms_prefix,
    warn_deprecated_method,
)

__all__ = ["run_decouple_sets"]


def _labels(inputs: tuple[str, ...]) -> list[str]:
    """A distinct name per file: its stem, or the path as given where stems collide (and
    ``#k`` after the k-th repeat of a path given more than once)."""
    stems = [Path(p).stem for p in inputs]
    many = {s for s, n in Counter(stems).items() if n > 1}
    labels = [p if s in many else s for p, s in zip(inputs, stems, strict=True)]
    seen: dict[str, int] = {}
    out = []
    for x in labels:
        seen[x] = seen.get(x, 0) + 1
        out.append(x if seen[x] == 1 else f"{x} #{seen[x]}")
    return out


def run_decouple_sets(args: argparse.Namespace) -> int:
    """The ``decouple`` command with several input files (``--sets``)."""
    inputs = tuple(args.input)
    if getattr(args, "blocks", None) is not None:
        raise CLIError("--blocks decouples one FRF; it does not apply with --sets")
    if not args.sets:
        raise CLIError(f"decouple got {len(inputs)} files; pass --sets to decouple them "
                       "together (one decoupler for all), or use `frfdecouple batch` to "
                       "decouple each on its own")
    if args.decoupled is not None:
        raise CLIError("--decoupled writes one plant; with --sets use --plot, --json or "
                       "--transforms")
    json_out = output_path(args.json, args, inputs=inputs)
    plot_out = plot_path(args.plot, args, inputs=inputs)
    if json_out is not None and json_out.suffix.lower() != ".json":
        raise CLIError(f"--json output must end in .json, got {str(json_out)!r}")
    transforms = []
    if transforms_prefix(args.transforms) is not None:
        transforms = [output_path(p, args, inputs=inputs)
                      for p in transform_paths(args.transforms).values()]
    distinct_outputs(json_out, plot_out, *transforms)
    warn_deprecated_method(args)
    frfs = [read_frf(path, args) for path in inputs]
    labels = _labels(inputs)
    opts = fit_options(args)
    if args.method == "robust":
        band = opts.pop("band", None)
        where = ("the span every set covers" if band is None
                 else f"{band[0]:g}-{band[1]:g} Hz")
        progress(f"robust search over {len(frfs)} sets, {where}")
        search = robust_decouple_sets(frfs, band=band, seed=opts.pop("seed"),
                                         decouple_options=opts, labels=labels)
        result = search.best
        print(search.table())
        print()
    else:
        progress(f"common tensor decoupling of {len(frfs)} sets (cpd)")
        result = decouple_sets(frfs, labels=labels, **opts)
    print(result.summary())
    if json_out is not None:
        result.save(json_out, force=True)
        note(f"wrote {json_out}")
    if transforms:
        for path in export_transforms(result.sets[0], args.transforms, force=True):
            note(f"wrote {path}")
    if plot_out is not None:
        import matplotlib

        matplotlib.use("Agg")
        save_figure(plot_sets(result).figure, plot_out)
        note(f"wrote {plot_out}")
    return 0
