"""``frfdecouple batch``: decouple many FRF files, locally or on a Dask cluster."""

from __future__ import annotations

import argparse
import glob
import logging
import sys
from pathlib import Path
from typing import Any

from ..analysis import decouple_many
from ._common import CLIError, add_command, add_fit_options, fit_options, note, progress

__all__ = ["register"]

log = logging.getLogger("frfdecouple.cli")

#: Seconds to wait for a Dask scheduler before calling it unreachable.
SCHEDULER_TIMEOUT = 10


def register(subparsers: argparse._SubParsersAction) -> None:
    p = add_command(
        subparsers, "batch",
        help="decouple many FRF files independently (local processes or a Dask cluster)",
        description=(
            "Decouple every FRF file in FILES (each on its own; formats by extension; shell "
            "patterns such as 'runs/*.npz' are expanded here too) and write one result JSON per "
            "file, DIR/<name>.json, and DIR/summary.csv (item, method chosen, median and p90 of "
            "rho(|E|) before and after, cond, time, worker, error). Runs in local worker "
            "processes, or on the Dask cluster at --scheduler (the [dask] extra; the workers "
            "must see the files). A file that cannot be read or decoupled gets an error line "
            "in summary.csv and no JSON (with --force, an earlier run's DIR/<name>.json of it "
            "is removed); the others are still written, and the exit status is then 2. "
            "Nothing is overwritten without --force."
        ),
        examples=(
            "frfdecouple batch runs/*.npz --out results --band 1 60",
            "frfdecouple batch 'fleet/*.mat' --out results --scheduler tcp://10.0.0.5:8786",
            "frfdecouple batch a.npz b.npz --out results --method tensor --workers 2",
        ),
    )
    p.add_argument("files", metavar="FILES", nargs="+", help="FRF files or shell patterns")
    p.add_argument("--out", required=True, metavar="DIR",
                   help="output folder (created if missing; its parent must exist)")
    p.add_argument("--method", choices=("robust", "tensor", "cpd", "svd", "static"),
                   default="robust",
                   help="robust: candidate search (default); tensor: the published method (cpd: "
                        "its old name); svd, static: classical decouplers at the grid frequency "
                        "nearest the band's geometric centre")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--scheduler", default=None, metavar="ADDRESS",
                       help="address of a Dask scheduler, e.g. tcp://host:8786")
    where.add_argument("--workers", type=int, default=None, metavar="N",
                       help="local worker processes (default one per CPU; 0: serial, in this "
                            "process)")
    add_fit_options(p)
    p.add_argument("--force", action="store_true", help="overwrite existing output files")
    p.set_defaults(func=run_batch)


def _expand(patterns: list[str]) -> list[str]:
    files: list[str] = []
    for pat in patterns:
        if glob.has_magic(pat):
            hits = sorted(glob.glob(pat))
            if not hits:
                raise CLIError(f"no file matches {pat!r}")
            files.extend(hits)
        elif Path(pat).is_dir():
            raise CLIError(f"{pat!r} is a folder, not an FRF file; pass its files, e.g. "
                           f"{str(Path(pat) / '*.npz')!r}")
        elif not Path(pat).is_file():
            raise CLIError(f"FRF file {pat!r} does not exist")
        else:
            files.append(pat)
    return files


def _outputs(files: list[str], out: Path, force: bool) -> list[Path]:
    if out.exists() and not out.is_dir():
        raise CLIError(f"--out {str(out)!r} exists and is not a folder")
    if not out.parent.is_dir():
        raise CLIError(f"--out {str(out)!r}: the folder {str(out.parent)!r} does not exist")
    paths: list[Path] = []
    seen: dict[str, str] = {}
    for f in files:
        target = out / (Path(f).stem + ".json")
        if target.name in seen:
            raise CLIError(f"{seen[target.name]!r} and {f!r} would both write {str(target)!r}; "
                           "give the files distinct names")
        seen[target.name] = f
        paths.append(target)
    if not force:
        for target in [*paths, out / "summary.csv"]:
            if target.exists():
                raise CLIError(f"output file {str(target)!r} exists; pass --force to overwrite")
    return paths


def _method_options(args: argparse.Namespace) -> tuple[str, dict[str, Any]]:
    opts = fit_options(args)
    if args.method in ("tensor", "cpd"):
        return "tensor", opts
    if args.method == "robust":
        band = opts.pop("band", None)
        seed = opts.pop("seed")
        return "robust", {"band": band, "seed": seed, "decouple_options": opts}
    if any(opts.get(k) for k in ("rank", "integrator", "seed")) or "weighting" in opts:
        raise CLIError(f"--method {args.method} takes --band only (no --rank, --integrator, "
                       "--butter, --seed: the classical decouplers have no fit)")
    return args.method, {"band": opts.get("band")}


def _client(address: str) -> Any:
    try:
        from distributed import Client
    except ImportError:
        raise CLIError("--scheduler needs dask.distributed: pip install 'frfdecouple[dask]'"
                       ) from None
    try:
        return Client(address, timeout=SCHEDULER_TIMEOUT)
    except (OSError, TimeoutError, ValueError) as exc:
        text = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise CLIError(f"cannot reach the Dask scheduler at {address!r} within "
                       f"{SCHEDULER_TIMEOUT} s: {text}") from None


def _progress_bar(total: int) -> Any:
    """A tqdm bar on a terminal (when tqdm is installed and not -q), else progress lines."""
    show = logging.getLogger("frfdecouple.cli.progress").isEnabledFor(logging.INFO)
    if show and sys.stderr.isatty():
        try:
            from tqdm import tqdm

            bar = tqdm(total=total, unit="file", file=sys.stderr)

            def update(done: int, n: int, item: Any) -> None:
                bar.set_postfix_str(Path(item.item).name, refresh=False)
                bar.update(1)

            return update, bar.close
        except ImportError:
            pass

    def lines(done: int, n: int, item: Any) -> None:
        progress(f"[{done}/{n}] {item.item}: " + ("ok" if item.ok else "error"))

    return lines, lambda: None


def run_batch(args: argparse.Namespace) -> int:
    files = _expand(args.files)
    out = Path(args.out)
    targets = _outputs(files, out, args.force)
    method, options = _method_options(args)
    client = _client(args.scheduler) if args.scheduler is not None else None
    if args.workers is not None and args.workers < 0:
        raise CLIError(f"--workers must be >= 0, got {args.workers}")
    update, close = _progress_bar(len(files))
    try:
        run = decouple_many(files, method=method, options=options, client=client,
                            max_workers=args.workers, progress=update)
    finally:
        close()
        if client is not None:
            client.close()
    out.mkdir(exist_ok=True)
    for item, target in zip(run, targets, strict=True):
        if item.decoupling is not None:
            item.decoupling.save(target, force=True)
            note(f"wrote {target}")
        else:
            log.warning("%s: %s", item.item, item.error)
            if target.is_file():  # a result of an earlier run (--force): not this file's now
                target.unlink()
                note(f"removed {target}: an earlier run's result; this run has none for "
                     f"{item.item}")
    run.to_csv(out / "summary.csv", force=True)
    note(f"wrote {out / 'summary.csv'}")
    print(run.table())
    if run.errors:
        print(f"error: {len(run.errors)} of {len(run)} files failed (see {out / 'summary.csv'}); "
              "the others were written", file=sys.stderr)
        return 2
    return 0
