"""Batch decoupling of many independent FRFs: local worker processes or a Dask cluster.

See [method, section 10](../../../docs/method.md#10-many-sets) for the
conditions under which a batch run is bit-identical to a serial one.
"""

from __future__ import annotations

import inspect
import math
import multiprocessing
import os
import platform
import socket
import sys
import time
import warnings
from collections.abc import Callable, Iterator, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from .._errors import check_int, warn

# -- names of other layers, in one place (issue 11 moves some of them) ---------------------
from ..data import FRF, _check_band, _coerce_frf
from ..decoupling._classical import static_decouple, svd_decouple
from ..decoupling._result import Decoupling
from ..decoupling._robust import robust_decouple
from ..decoupling._tensor import decouple
from ..io._load import load

__all__ = ["decouple_many", "BatchResult", "BatchItem", "BATCH_METHODS", "blas_signature"]

#: Methods of :func:`decouple_many`: name -> the public function it calls.
BATCH_METHODS: dict[str, Callable[..., Any]] = {
    "robust": robust_decouple,
    "tensor": decouple,
    "svd": svd_decouple,
    "static": static_decouple,
}

ProgressCallback = Callable[[int, int, "BatchItem"], None]


@lru_cache(maxsize=1)
def blas_signature() -> str:
    """The BLAS/LAPACK build of this process: library, version, CPU kernel, machine.

    Read with threadpoolctl (the loaded BLAS libraries) and :mod:`platform`;
    two processes with the same signature run the same kernels, so the same
    single-threaded computation gives the same bits.

    Examples
    --------
    >>> from frfdecouple.analysis._batch import blas_signature
    >>> isinstance(blas_signature(), str)
    True
    """
    from threadpoolctl import threadpool_info

    libs = sorted(
        f"{d.get('internal_api', '?')} {d.get('version', '?')} {d.get('architecture', '') or ''}"
        .strip() for d in threadpool_info() if d.get("user_api") == "blas")
    return f"numpy {np.__version__}; {'; '.join(libs) or 'no BLAS found'}; {platform.machine()}"


def _worker_name() -> str:
    """The Dask worker's address inside a Dask worker, else ``host:pid``."""
    if "distributed" in sys.modules:
        try:
            from distributed import get_worker

            return str(get_worker().address)
        except (ImportError, ValueError):
            pass
    return f"{socket.gethostname()}:{os.getpid()}"


@dataclass(frozen=True)
class BatchItem:
    """One item's outcome in a :class:`BatchResult`.

    Attributes
    ----------
    index : int
        Position in the input.
    item : str
        The path, or ``"item <index>"`` for an FRF given directly.
    decoupling : Decoupling or None
        The result (``None`` for an error entry).
    chosen : str or None
        What the method chose (the robust search's candidate; the method
        name otherwise).
    median_before, p90_before : float
        Median and p90 of ``rho(|E|)`` of the raw plant over the band (NaN
        for a non-square plant or an error entry).
    median_after, p90_after : float
        The same for the decoupled plant.
    cond_Ty, cond_Tu : float
        Condition numbers of the transforms.
    seconds : float
        Wall-clock time on the worker (informative only).
    worker : str
        Who computed it: the Dask worker's address, or ``host:pid``.
    blas : str
        That worker's :func:`blas_signature`.
    warnings : tuple of str
        The warnings the item raised on the worker (captured there).
    error : str or None
        Why the item failed (``"ExceptionType: message"``), else ``None``.
    """

    index: int
    item: str
    decoupling: Decoupling | None = field(repr=False)
    chosen: str | None
    median_before: float
    p90_before: float
    median_after: float
    p90_after: float
    cond_Ty: float
    cond_Tu: float
    seconds: float
    worker: str
    blas: str = field(repr=False)
    warnings: tuple[str, ...] = field(default=(), repr=False)
    error: str | None = None

    @property
    def ok(self) -> bool:
        """Whether the item was decoupled."""
        return self.error is None

    def to_dict(self) -> dict[str, Any]:
        """The CSV columns of the item."""
        def num(x: float) -> float | str:
            return "" if math.isnan(x) else (float(x) if math.isfinite(x) else str(float(x)))

        return {"item": self.item, "chosen": self.chosen or "",
                "median_before": num(self.median_before), "p90_before": num(self.p90_before),
                "median_after": num(self.median_after), "p90_after": num(self.p90_after),
                "cond_Ty": num(self.cond_Ty), "cond_Tu": num(self.cond_Tu),
                "seconds": round(float(self.seconds), 4), "worker": self.worker,
                "error": self.error or ""}


@dataclass(frozen=True)
class BatchResult(Sequence[BatchItem]):
    """The outcome of :func:`decouple_many`: one :class:`BatchItem` per input, in input order.

    Attributes
    ----------
    items : tuple of BatchItem
    method : str
    options : dict
    runner : str
        ``"serial"``, ``"processes (N)"`` or ``"dask <scheduler address>"``.
    seconds : float
        Wall-clock time of the whole run (informative only).
    warnings : tuple of str
        Run-level warnings (for example a worker whose BLAS differs), also
        issued as ``DecouplingWarning``.
    """

    items: tuple[BatchItem, ...]
    method: str
    options: dict[str, Any] = field(repr=False)
    runner: str
    seconds: float
    warnings: tuple[str, ...] = ()

    def __len__(self) -> int:
        return len(self.items)

    def __getitem__(self, k: Any) -> Any:
        return self.items[k]

    def __iter__(self) -> Iterator[BatchItem]:
        return iter(self.items)

    @property
    def errors(self) -> tuple[BatchItem, ...]:
        """The error entries."""
        return tuple(r for r in self.items if r.error is not None)

    @property
    def workers(self) -> tuple[str, ...]:
        """The distinct workers that computed items, in order of first appearance."""
        return tuple(dict.fromkeys(r.worker for r in self.items))

    def to_dicts(self) -> list[dict[str, Any]]:
        """One flat dictionary per item (the CSV columns), with the method."""
        return [{"item": d["item"], "method": self.method,
                 **{k: v for k, v in d.items() if k != "item"}}
                for d in (r.to_dict() for r in self.items)]

    def table(self) -> str:
        """Aligned summary table: item, method chosen, medians and p90 before/after, cond, time."""
        head = ["item", "chosen", "med before", "p90 before", "med after", "p90 after",
                "cond Ty", "cond Tu", "time s"]

        def g(x: float, fmt: str = ".4g") -> str:
            return "-" if math.isnan(x) else format(x, fmt)

        rows = []
        for r in self.items:
            if r.error is not None:
                rows.append([r.item, "-", "-", "-", "-", "-", "-", "-", f"{r.seconds:.2f}",
                             f"error: {r.error}"])
            else:
                rows.append([r.item, r.chosen or "-", g(r.median_before), g(r.p90_before),
                             g(r.median_after), g(r.p90_after), g(r.cond_Ty, ".3g"),
                             g(r.cond_Tu, ".3g"), f"{r.seconds:.2f}"])
        widths = [max([len(h), *(len(x[i]) for x in rows)]) for i, h in enumerate(head)]

        def line(cells: Sequence[str]) -> str:
            text = "  ".join(c.ljust(widths[i]) if i < 2 else c.rjust(widths[i])
                             for i, c in enumerate(cells[:len(head)]))
            return (text + ("  " + cells[-1] if len(cells) > len(head) else "")).rstrip()

        return "\n".join([line(head), *(line(r) for r in rows)])

    def summary(self) -> str:
        """The table with a header line (items, errors, runner, workers)."""
        head = (f"decouple_many ({self.method}): {len(self.items)} items, {len(self.errors)} "
                f"error(s), {self.runner}, {len(self.workers)} worker(s), {self.seconds:.2f} s")
        return "\n".join([head, self.table(), *(f"WARNING: {w}" for w in self.warnings)])

    def __str__(self) -> str:
        return self.summary()

    def to_csv(self, path: str | os.PathLike[str], *, force: bool = True) -> None:
        """Write :meth:`to_dicts` as CSV (``summary.csv`` of the CLI), atomically."""
        from ..io._tables import write_csv_rows

        write_csv_rows(self.to_dicts(), path, force=force)


# -- one item ---------------------------------------------------------------------------------
def _stats(summary: Any) -> tuple[float, float]:
    if summary is None:
        return math.nan, math.nan
    s = summary.stats["interaction_bound"]
    return float(s.median), float(s.p90)


def _decouple_one(frf: FRF, method: str, options: Mapping[str, Any]) -> tuple[Decoupling, str]:
    opts = dict(options)
    if method == "robust":
        if opts.get("band") is None:
            opts["band"] = (float(frf.freq[0]), float(frf.freq[-1]))
        res = robust_decouple(frf, **opts)
        return res.best, res.chosen
    if method in ("svd", "static") and opts.get("at") is None:
        if opts.get("band") is not None:
            # the method's own message for a band outside the data or holding no frequency
            # (the centre of an empty band was an IndexError)
            _check_band(frf, opts["band"])
        f = frf.freq if opts.get("band") is None else frf.freq[frf.band_mask(*opts["band"])]
        pos = f[f > 0]
        centre = math.sqrt(float(pos[0]) * float(pos[-1])) if pos.size else float(f[0])
        opts["at"] = float(f[int(np.argmin(np.abs(f - centre)))])
    return BATCH_METHODS[method](frf, **opts), method


def _run_one(task: tuple[int, Any, str, dict[str, Any]]) -> BatchItem:
    """Decouple one item with single-threaded BLAS; every failure becomes an error entry."""
    from threadpoolctl import threadpool_limits

    index, item, method, options = task
    label = str(item) if isinstance(item, (str, os.PathLike)) else f"item {index}"
    worker, blas = _worker_name(), blas_signature()
    t0 = time.perf_counter()
    with warnings.catch_warnings(record=True) as caught, threadpool_limits(limits=1):
        warnings.simplefilter("always")
        try:
            frf = load(item) if isinstance(item, (str, os.PathLike)) else _coerce_frf(item)
            dec, chosen = _decouple_one(frf, method, options)
        except Exception as exc:  # noqa: BLE001 - one bad item must not stop the batch
            return BatchItem(index, label, None, None, math.nan, math.nan, math.nan, math.nan,
                             math.nan, math.nan, time.perf_counter() - t0, worker, blas,
                             tuple(str(w.message) for w in caught),
                             error=f"{type(exc).__name__}: {str(exc).strip() or 'no message'}")
    before = _stats(dec.diagnostics.interaction_before)
    after = _stats(dec.diagnostics.interaction_after)
    return BatchItem(index, label, dec, chosen, *before, *after, dec.diagnostics.cond_Ty,
                     dec.diagnostics.cond_Tu, time.perf_counter() - t0, worker, blas,
                     tuple(dict.fromkeys(str(w.message) for w in caught)))


#: Added to the error of items whose worker process died.
_BROKEN_HINT = ("; a worker process died (out of memory, or a script that calls decouple_many "
                "at its top level without `if __name__ == '__main__':`, which worker processes "
                "started by spawn or forkserver re-run)")


def _failed(task: tuple[int, Any, str, dict[str, Any]], exc: BaseException, worker: str,
            hint: str = "") -> BatchItem:
    index, item = task[0], task[1]
    label = str(item) if isinstance(item, (str, os.PathLike)) else f"item {index}"
    return BatchItem(index, label, None, None, math.nan, math.nan, math.nan, math.nan, math.nan,
                     math.nan, 0.0, worker, "", (),
                     error=f"{type(exc).__name__}: {str(exc).strip() or 'no message'}{hint}")


# -- the run ------------------------------------------------------------------------------------
def _check_items(items: Any) -> list[Any]:
    if isinstance(items, (str, os.PathLike, FRF)) or not isinstance(items, Sequence):
        raise TypeError(
            f"items must be a sequence of FRFs or paths, got {type(items).__name__}")
    out = []
    for k, item in enumerate(items):
        if isinstance(item, os.PathLike):
            item = str(Path(item))
        if not isinstance(item, (str, FRF)) and not (
                hasattr(item, "omega") and hasattr(item, "ninputs")):
            raise TypeError(
                f"items[{k}] must be an FRF or a path (str or os.PathLike), got "
                f"{type(item).__name__}")
        out.append(item)
    return out


def _check_options(method: str, options: Mapping[str, Any] | None) -> dict[str, Any]:
    if method not in BATCH_METHODS:
        raise ValueError(f"method must be one of {list(BATCH_METHODS)}, got {method!r}")
    if options is not None and not isinstance(options, Mapping):
        raise TypeError(f"options must be a mapping of keyword arguments of method {method!r}, "
                        f"got {type(options).__name__}")
    opts = dict(options or {})
    params = inspect.signature(BATCH_METHODS[method]).parameters
    allowed = [p for p in params if p != "frf"]
    bad = sorted(k for k in opts if k not in allowed)
    if bad:
        raise ValueError(
            f"options {bad} are not options of method {method!r}; it accepts {allowed}")
    return opts


def _dask_address(client: Any) -> str:
    try:
        return str(client.scheduler.address)
    except AttributeError:
        return repr(client)


def decouple_many(
    items: Sequence[Any],
    *,
    method: str = "robust",
    options: Mapping[str, Any] | None = None,
    client: Any = None,
    max_workers: int | None = None,
    progress: ProgressCallback | None = None,
) -> BatchResult:
    """Decouple many FRFs independently, in local worker processes or on a Dask cluster.

    Parameters
    ----------
    items : sequence of FRF or path
        FRFs, or files :func:`frfdecouple.load` reads (on the worker: a
        cluster's workers must see the paths).
    method : {"robust", "tensor", "svd", "static"}
        :func:`frfdecouple.robust_decouple` (default; its band defaults to
        each item's whole grid), :func:`frfdecouple.decouple`,
        :func:`frfdecouple.svd_decouple` or :func:`frfdecouple.static_decouple`
        (``at`` defaults to the grid frequency nearest the band's geometric
        centre).
    options : mapping, optional
        Keyword arguments of that function, the same for every item.
    client : dask.distributed.Client, optional
        Submit to this cluster (the ``[dask]`` extra). Default: local
        processes.
    max_workers : int, optional
        Local worker processes (default ``os.cpu_count()``, at most one per
        item); ``0`` runs every item in this process, one after another (the
        serial reference). Ignored with ``client``.
    progress : callable, optional
        ``progress(done, total, item)`` after each item completes (in
        completion order), e.g. to draw a progress bar.

    Returns
    -------
    BatchResult
        One :class:`BatchItem` per input, in input order, each recording the
        worker that computed it; ``summary()``, ``to_csv``.

    Raises
    ------
    ValueError
        For an unknown method, options the method does not take, or a bad
        ``max_workers``. A bad item (a corrupt file, a plant that cannot be
        decoupled) does not raise: it gives an error entry and the others
        finish.
    TypeError
        For items that are neither FRFs nor paths, ``options`` that is not a
        mapping, a ``max_workers`` that is not an integer, or a ``progress``
        that is not callable.

    Notes
    -----
    Every item runs with single-threaded BLAS (threadpoolctl), in the serial
    run too. The results are then bit-identical to a serial run given the
    same seeds and the same CPU and BLAS build on every worker. Each item
    records its worker's :func:`blas_signature`; a worker whose signature
    differs from this process's is warned about. Local workers are started
    with the ``forkserver`` method where available, else ``spawn`` (never
    ``fork``, which can deadlock a threaded BLAS); like every
    :mod:`multiprocessing` program, a script that calls this at its top
    level needs an ``if __name__ == "__main__":`` guard.

    Examples
    --------
    >>> from frfdecouple import decouple_many
    >>> from frfdecouple.examples import paper_example
    >>> run = decouple_many([paper_example(n_freq=200).frf] * 2, method="tensor", max_workers=0)
    >>> len(run), [r.ok for r in run], run[0].median_after < 1e-9
    (2, [True, True], True)
    """
    tasks_items = _check_items(items)
    opts = _check_options(method, options)
    if max_workers is not None:
        max_workers = check_int(max_workers, "max_workers", minimum=0)
    if progress is not None and not callable(progress):
        raise TypeError(f"progress must be callable, got {type(progress).__name__}")
    tasks = [(k, item, method, opts) for k, item in enumerate(tasks_items)]
    total = len(tasks)
    results: dict[int, BatchItem] = {}
    t0 = time.perf_counter()

    def done(r: BatchItem) -> None:
        results[r.index] = r
        if progress is not None:
            progress(len(results), total, r)

    if client is not None:
        if not hasattr(client, "submit"):
            raise TypeError(
                f"client must be a dask.distributed.Client, got {type(client).__name__}")
        from distributed import as_completed as dask_completed

        runner = f"dask {_dask_address(client)}"
        futures = {client.submit(_run_one, t, pure=False): t for t in tasks}
        for fut in dask_completed(list(futures)):
            try:
                done(fut.result())
            except Exception as exc:  # noqa: BLE001 - a lost worker fails one item, not the run
                done(_failed(futures[fut], exc, "dask"))
    elif max_workers == 0 or total == 0:
        runner = "serial"
        for t in tasks:
            done(_run_one(t))
    else:
        n = min(max_workers or os.cpu_count() or 1, total)
        runner = f"processes ({n})"
        methods = multiprocessing.get_all_start_methods()
        ctx = multiprocessing.get_context("forkserver" if "forkserver" in methods else "spawn")
        with ProcessPoolExecutor(max_workers=n, mp_context=ctx) as pool:
            pending = {pool.submit(_run_one, t): t for t in tasks}
            for fut in as_completed(pending):
                try:
                    done(fut.result())
                except BrokenProcessPool as exc:
                    done(_failed(pending[fut], exc, "local process", hint=_BROKEN_HINT))
                except Exception as exc:  # noqa: BLE001 - a crashed worker fails its item
                    done(_failed(pending[fut], exc, "local process"))
    msgs = _blas_warnings(results.values())
    for m in msgs:
        warn(m, stacklevel=2)
    return BatchResult(items=tuple(results[k] for k in range(total)), method=method,
                       options=opts, runner=runner, seconds=time.perf_counter() - t0,
                       warnings=tuple(msgs))


def _blas_warnings(items: Any) -> list[str]:
    here = blas_signature()
    seen: dict[str, str] = {}
    for r in items:
        if r.blas and r.blas != here and r.blas not in seen.values():
            seen[r.worker] = r.blas
    return [f"worker {w} runs {b!r} while this process runs {here!r}: its results may differ "
            "from a serial run in the last bits (same CPU and BLAS build on every worker are "
            "needed for bit-identical results)" for w, b in seen.items()]
