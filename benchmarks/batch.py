"""Throughput of ``decouple_many``: serial, local processes, a 2-worker Dask LocalCluster.

Measured in one run on the same planted plants (``examples.planted_system``,
8x8 x 2000 frequencies by default, 1 % noise, one seed per plant). For each
runner: wall-clock time, sets per second, and the overhead per item, i.e. the
worker-seconds spent per item beyond the serial run's time per item
(``wall * workers / n - serial_wall / n``: start-up, pickling, scheduling).
It also checks that every runner returned results bit-identical to the serial
run. Every item runs with single-threaded BLAS in every runner.

Usage (the lead runs it on a quiet machine; writes a Markdown section to stdout
and, with --json, the raw numbers)::

    .venv/bin/python benchmarks/batch.py                     # 200 plants, method tensor
    .venv/bin/python benchmarks/batch.py --n-items 20 --json batch.json
    .venv/bin/python benchmarks/batch.py --smoke             # seconds: checks the script
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from typing import Any

import numpy as np

import frfdecouple as fd
from frfdecouple.analysis._batch import blas_signature
from frfdecouple.examples import planted_system


def _plants(n_items: int, size: int, n_freq: int) -> list[fd.FRF]:
    return [planted_system(size, n_freq=n_freq, noise=0.01, seed=k).frf for k in range(n_items)]


def _identical(a: fd.BatchResult, b: fd.BatchResult) -> bool:
    return all(
        x.error == y.error and x.decoupling is not None and y.decoupling is not None
        and np.array_equal(x.decoupling.Ty, y.decoupling.Ty)
        and np.array_equal(x.decoupling.Tu, y.decoupling.Tu)
        for x, y in zip(a, b, strict=True))


def _row(name: str, run: fd.BatchResult, wall: float, workers: int, serial_wall: float,
         n: int, identical: bool | None) -> dict[str, Any]:
    return {"runner": name, "workers": workers, "wall_s": wall, "sets_per_s": n / wall,
            "overhead_per_item_s": wall * workers / n - serial_wall / n,
            "errors": len(run.errors), "distinct_workers": len(run.workers),
            "identical_to_serial": identical}


def measure(n_items: int, size: int, n_freq: int, method: str, workers: int) -> dict[str, Any]:
    plants = _plants(n_items, size, n_freq)
    rows = []
    t0 = time.perf_counter()
    serial = fd.decouple_many(plants, method=method, max_workers=0)
    serial_wall = time.perf_counter() - t0
    rows.append(_row("serial (this process)", serial, serial_wall, 1, serial_wall, n_items, None))
    t0 = time.perf_counter()
    local = fd.decouple_many(plants, method=method, max_workers=workers)
    wall = time.perf_counter() - t0
    rows.append(_row(f"local processes ({workers})", local, wall, workers, serial_wall, n_items,
                     _identical(serial, local)))
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        print("dask.distributed not installed: no LocalCluster row", file=sys.stderr)
    else:
        t0 = time.perf_counter()
        with LocalCluster(n_workers=workers, processes=True, host="127.0.0.1",
                          threads_per_worker=1, dashboard_address=None) as cluster, \
                Client(cluster) as client:
            start = time.perf_counter() - t0
            t1 = time.perf_counter()
            dask = fd.decouple_many(plants, method=method, client=client)
            wall = time.perf_counter() - t1
        row = _row(f"Dask LocalCluster ({workers} workers)", dask, wall, workers, serial_wall,
                   n_items, _identical(serial, dask))
        row["cluster_start_s"] = start
        rows.append(row)
    return {"n_items": n_items, "shape": [size, size, n_freq], "method": method,
            "cpu_count": os.cpu_count(), "machine": platform.machine(),
            "blas": blas_signature(), "rows": rows}


def markdown(res: dict[str, Any]) -> str:
    n, (a, b, k) = res["n_items"], res["shape"]
    lines = [
        "## Batch runs (decouple_many)",
        "",
        f"{n} planted {a}x{b} x {k} plants, method `{res['method']}`, single-threaded BLAS per "
        f"item ({res['blas']}; {res['cpu_count']} CPUs). Measured in one run by "
        "`benchmarks/batch.py`. Overhead per item: worker-seconds per item beyond the serial "
        "time per item.",
        "",
        "| runner | wall s | sets/s | overhead per item s | identical to serial |",
        "| --- | --- | --- | --- | --- |",
    ]
    for r in res["rows"]:
        same = "-" if r["identical_to_serial"] is None else (
            "yes" if r["identical_to_serial"] else "NO")
        extra = f" (cluster start {r['cluster_start_s']:.1f} s)" if "cluster_start_s" in r else ""
        lines.append(f"| {r['runner']}{extra} | {r['wall_s']:.2f} | {r['sets_per_s']:.2f} | "
                     f"{r['overhead_per_item_s']:.3f} | {same} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--n-items", type=int, default=200)
    p.add_argument("--size", type=int, default=8, help="n_out = n_in of the plants")
    p.add_argument("--n-freq", type=int, default=2000)
    p.add_argument("--method", default="tensor", choices=("tensor", "robust", "svd", "static"))
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--json", default=None, metavar="OUT.json")
    p.add_argument("--smoke", action="store_true", help="6 small plants: checks the script")
    args = p.parse_args(argv)
    if args.smoke:
        args.n_items, args.size, args.n_freq = 6, 3, 200
    res = measure(args.n_items, args.size, args.n_freq, args.method, args.workers)
    print(markdown(res))
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump(res, fh, indent=2)
    ok = all(r["identical_to_serial"] in (None, True) and r["errors"] == 0 for r in res["rows"])
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
