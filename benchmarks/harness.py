"""Run one solver on one case in a forked worker: timing, caps, memory, accuracy.

The benchmark process builds each case's tensor once; every solver then runs
in a child forked from it, so all solvers see the very same array (inherited
by ``fork``, never regenerated or copied) and the harness can enforce the time
cap by killing the child. The child first runs the solver once on a tiny
tensor (untimed: imports, JIT compilation), then does the timed repeats.

Peak memory: the child resets its resident-set high-water mark
(``/proc/self/clear_refs``, value 5) before each run and reports
``VmHWM - VmRSS`` (from ``/proc/self/status``) after it: the peak extra
resident memory of the run, all allocations included (numpy, BLAS, Python).
"""

from __future__ import annotations

import gc
import multiprocessing as mp
import time
import traceback
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from cases import Built
from solvers import Solver

from frfdecouple.examples import factor_congruence

_CTX = mp.get_context("fork")


@dataclass
class Run:
    """One timed run."""

    seconds: float
    status: str  # converged / iteration cap / time cap / stopped / error
    n_iter: int | None = None
    rel_error: float | None = None
    congruence: float | None = None
    peak_mb: float | None = None
    message: str = ""


@dataclass
class Measurement:
    """All runs of one solver on one case (or why there are none)."""

    solver: str
    case: str
    runs: list[Run] = field(default_factory=list)
    unavailable: str | None = None

    def times(self) -> np.ndarray:
        return np.array([r.seconds for r in self.runs], dtype=float)

    @property
    def ok_runs(self) -> list[Run]:
        return [r for r in self.runs if r.status != "error"]


def _status_kb() -> dict[str, int]:
    out: dict[str, int] = {}
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith(("VmRSS:", "VmHWM:")):
                    key, val = line.split(":")
                    out[key] = int(val.split()[0])
    except OSError:
        pass
    return out


def _reset_peak() -> bool:
    try:
        with open("/proc/self/clear_refs", "w") as fh:
            fh.write("5")
        return True
    except OSError:
        return False


def rel_error(X: np.ndarray, A: np.ndarray, B: np.ndarray, C: np.ndarray,
              chunk: int = 1 << 16) -> float:
    """``||X - [[A, B, C]]||_F / ||X||_F``, by frequency chunks (exact, no cancellation)."""
    n1, n2, n3 = X.shape
    Xm = X.reshape(n1 * n2, n3)
    KR = (A[:, None, :] * B[None, :, :]).reshape(n1 * n2, -1)
    num = 0.0
    for k in range(0, n3, chunk):
        R = Xm[:, k:k + chunk] - KR @ C[k:k + chunk].T
        num += float(np.einsum("ij,ij->", R, R))
    return float(np.sqrt(num) / np.linalg.norm(Xm))


def one_pass_seconds(X: np.ndarray, repeats: int = 5) -> float:
    """Fastest of ``repeats`` products of the ``(2 n_freq) x n^2`` unfolding with an ``n^2 x n``
    matrix: the cost of reading the data once."""
    n1, n2, n3 = X.shape
    unfolding = X.reshape(n1 * n2, n3).T  # (2 n_freq, n1 n2), a view
    M = np.random.default_rng(0).standard_normal((n1 * n2, min(n1, n2)))
    best = np.inf
    for _ in range(repeats):
        t = time.perf_counter()
        unfolding @ M
        best = min(best, time.perf_counter() - t)
    return float(best)


def _warm_up(solver: Solver, rank: int) -> None:
    rng = np.random.default_rng(1)
    n = max(2, rank if rank <= 3 else 3)
    A, B, C = (rng.standard_normal((m, n)) for m in (n, n, 12))
    X = np.einsum("ir,jr,kr->ijk", A, B, C)
    try:
        solver.run(solver.prepare(X), n, 10.0, 20)
    except Exception:  # noqa: BLE001 - a failing warm-up shows up in the timed runs
        pass


def _child(conn: Any, solver: Solver, built: Built, repeats: int, cap: float,
           max_iter: int) -> None:
    try:
        _warm_up(solver, built.rank)
        prepared = solver.prepare(built.X)
        for _ in range(repeats):
            gc.collect()
            has_peak = _reset_peak()
            rss0 = _status_kb().get("VmRSS")
            t = time.perf_counter()
            try:
                out = solver.run(prepared, built.rank, cap, max_iter)
            except Exception as exc:  # noqa: BLE001 - report, do not crash the benchmark
                dt = time.perf_counter() - t
                msg = f"{type(exc).__name__}: {exc}".splitlines()[0][:200]
                conn.send(Run(dt, "error", message=msg))
                continue
            dt = time.perf_counter() - t
            st = _status_kb()
            peak = None
            if has_peak and rss0 is not None and "VmHWM" in st:
                peak = max(st["VmHWM"] - rss0, 0) / 1024.0
            err = rel_error(built.X, out.A, out.B, out.C)
            cong = factor_congruence((built.A, built.B), (out.A, out.B))
            conn.send(Run(dt, out.status, out.n_iter, err, cong, peak))
    except Exception:  # noqa: BLE001
        conn.send(Run(0.0, "error", message=traceback.format_exc().splitlines()[-1][:200]))
    finally:
        conn.send(None)
        conn.close()


def measure(solver: Solver, case_name: str, built: Built, *, repeats: int, cap: float,
            budget: float, max_iter: int, log: Any = None) -> Measurement:
    """Run ``solver`` up to ``repeats`` times on ``built`` in one forked worker.

    No further repeat starts once ``budget`` seconds were spent (at least one
    run always happens); a run still going after ``cap`` (+ grace) seconds is
    killed and recorded as ``time cap``; a run that hit the cap ends the series,
    and so does a worker that died (recorded as ``error``).
    """
    m = Measurement(solver.name, case_name)
    reason = solver.available()
    if reason is not None:
        m.unavailable = reason
        return m
    spent = 0.0
    remaining = repeats
    parent, child = _CTX.Pipe(duplex=False)
    proc = _CTX.Process(target=_child, args=(child, solver, built, repeats, cap, max_iter),
                        daemon=True)
    proc.start()
    child.close()
    grace = 2.0 + 0.02 * cap
    warm_allowance = 120.0  # imports, JIT and input conversion before the first run
    start_wait = time.perf_counter()
    finished = False
    while remaining > 0:
        limit = cap + grace + (warm_allowance if not m.runs else 0.0)
        if not parent.poll(max(limit - (time.perf_counter() - start_wait), 0.0)):
            waited = time.perf_counter() - start_wait
            m.runs.append(Run(waited, "time cap", message="killed at the time cap"))
            if log is not None:
                log(f"    {solver.name:13s} {case_name:8s} killed at the time cap ({cap:g} s)")
            break
        try:
            msg = parent.recv()
        except EOFError:
            code = proc.exitcode if not proc.is_alive() else None
            m.runs.append(Run(0.0, "error", message=f"worker died (exit code {code})"))
            if log is not None:
                log(f"    {solver.name:13s} {case_name:8s} worker died (exit code {code})")
            break
        if msg is None:
            finished = True
            break
        m.runs.append(msg)
        spent += msg.seconds
        remaining -= 1
        if log is not None:
            log(f"    {solver.name:13s} {case_name:8s} {msg.seconds:9.4f} s  {msg.status}"
                + (f"  err {msg.rel_error:.2e} cong {msg.congruence:.6f}"
                   if msg.rel_error is not None else f"  {msg.message}"))
        if msg.status == "time cap" or spent >= budget:
            break
        start_wait = time.perf_counter()
    if not finished and remaining == 0:
        # all runs received: let the worker send its end marker and exit
        parent.poll(10.0)
    if proc.is_alive():
        proc.join(timeout=0.5 if finished or remaining == 0 else 0.0)
    if proc.is_alive():
        proc.kill()
    proc.join()
    parent.close()
    return m
