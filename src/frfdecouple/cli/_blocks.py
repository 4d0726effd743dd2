"""``frfdecouple decouple PLANT --blocks 2,1,1`` and ``--blocks auto`` (block decoupling)."""

from __future__ import annotations

import argparse
import re
from pathlib import Path
from typing import Any

from ._common import CLIError, note, progress, save_figure

__all__ = ["parse_blocks", "run_blocks"]


def parse_blocks(text: str) -> tuple[int, ...] | str:
    """``"auto"`` or comma-separated block sizes such as ``2,1,1`` (each a whole number >= 1)."""
    if text.strip().lower() == "auto":
        return "auto"
    parts = [t.strip() for t in text.split(",")]
    # ASCII digits only (a sign for the error below): int() also took '1_0' (10), the
    # Arabic-Indic digit two (2) and '+2'
    if not all(re.fullmatch(r"-?[0-9]+", t) for t in parts):
        raise CLIError(f"--blocks must be 'auto' or block sizes separated by commas such as "
                       f"2,1,1, got {text!r}")
    sizes = tuple(int(t) for t in parts)
    if not sizes or min(sizes) < 1:
        raise CLIError(f"--blocks sizes must be whole numbers >= 1, got {text!r}")
    return sizes


def run_blocks(args: argparse.Namespace, frf: Any, opts: dict[str, Any],
               blocks: tuple[int, ...] | str, *, json_out: Path | None, plot_out: Path | None,
               plant_out: Path | None, transforms: bool) -> int:
    """Fit (or choose and fit) the blocks, print the summary, write the outputs."""
    from ..decoupling import decouple_blocks, suggest_blocks
    from ..io import export_transforms, save

    if opts.pop("rank", None) is not None:
        raise CLIError("--rank does not apply with --blocks: the blocks' sizes add up to the "
                       "number of channels")
    try:
        if blocks == "auto":
            progress("choosing the block structure (suggest_blocks)")
            band = opts.pop("band", None)
            suggestion = suggest_blocks(frf, band, **opts)
            print(suggestion.summary())
            print()
            opts["band"] = band
            blocks = suggestion.blocks
        progress(f"block decoupling {blocks}")
        dec = decouple_blocks(frf, blocks, **opts)  # type: ignore[arg-type]
    except (TypeError, ValueError) as exc:
        raise CLIError(str(exc)) from None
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
        import matplotlib

        matplotlib.use("Agg")

        from ..presentation import plot_block_bode

        progress("drawing the block Bode matrix")
        save_figure(plot_block_bode(dec).figure, plot_out)
        note(f"wrote {plot_out}")
    return 0
