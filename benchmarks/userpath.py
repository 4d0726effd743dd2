"""The user path: what users run (``decouple``, ``robust_decouple``, the CLI, ``estimate_frf``,
``report``), timed against ``cpd`` on the same plant and against one pass over the data.

Every measurement runs in a worker forked from the benchmark process (as in ``harness``):
the plant is built once, the time cap is enforced by killing the worker, and the peak
extra resident memory is read from ``/proc/self/status``. The worker repeats the step (up
to :data:`REPEATS` runs; no further run starts once :data:`BUDGET` seconds were spent and
:data:`MIN_RUNS` runs are done, or once a single run took the whole budget), and the step's
time is the median of the runs, the peak memory that of the first run. The CLI row times
the whole process (``frfdecouple decouple FILE --json OUT``: start-up, read, search,
write).

``python benchmarks/userpath.py --record-baseline FILE`` runs only the robust search of
every user case with whatever ``frfdecouple`` is importable (point ``PYTHONPATH`` at
another checkout's ``src``) and writes each case's chosen median to ``FILE``: the
benchmark prints those figures beside its own ("main's chosen median").
"""

from __future__ import annotations

import argparse
import gc
import json
import multiprocessing as mp
import os
import subprocess
import sys
import tempfile
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

HERE = Path(__file__).resolve().parent
_CTX = mp.get_context("fork")

#: Timed runs of a step at most (the median is reported), as in the solver benchmark.
REPEATS = 7
#: Seconds of timed runs after which no further run of a step starts (once
#: :data:`MIN_RUNS` ran, or after a single run longer than this).
BUDGET = 10.0
#: Runs of a step at least, unless a single run takes :data:`BUDGET` or more: the median of
#: three drops the first run's one-off costs (the fresh worker's first large allocations,
#: which the kernel backs with huge pages by compacting memory: on 32x32 x 10^4 the first
#: run took 5.4 s and the next ones 4.5-5.0 s), as the median of ``cpd``'s seven runs does.
MIN_RUNS = 3

#: Main's figures (``--record-baseline``), read by the report when present.
BASELINE = HERE / "userpath_baseline.json"


@dataclass(frozen=True)
class UserCase:
    """One plant of the user path and what runs on it."""

    name: str
    title: str
    build: Callable[[], Any] = field(repr=False)
    steps: tuple[str, ...] = ("cpd", "decouple", "decouple+summary", "robust")
    cap: float = 900.0


@dataclass
class Timing:
    """One measured step: the median of its runs (``times``), the first run's peak memory."""

    case: str
    step: str
    seconds: float | None
    peak_mb: float | None = None
    info: dict[str, Any] = field(default_factory=dict)
    error: str = ""
    repeats: int = 0
    times: list[float] = field(default_factory=list)


def _planted(n: int, n_freq: int, cond: float = 3.0) -> Callable[[], Any]:
    def build() -> Any:
        from frfdecouple.examples import planted_system

        return planted_system(n, n, n_freq, noise=1e-3, cond=cond, seed=0).frf
    return build


def _paper(n_freq: int) -> Callable[[], Any]:
    def build() -> Any:
        from frfdecouple.examples import paper_example

        return paper_example(n_freq=n_freq).frf
    return build


#: The user case that only runs when asked for (``run.py --user-64x64``): tens of minutes.
LARGE_CASE = "64x64"


def user_cases(smoke: bool = False, large: bool = True) -> list[UserCase]:
    """The plants of the user path (the issue's table), or tiny ones (``smoke``).

    ``large=False`` leaves out the 64x64 x 10^4 case (:data:`LARGE_CASE`).
    """
    if smoke:
        return [
            UserCase("paper", "published 2x2 example, 200 frequencies", _paper(200),
                     steps=("cpd", "decouple", "decouple+summary", "robust", "peer"), cap=60),
            UserCase("8x8", "3x3, 100 frequencies, noise 1e-3 (smoke stand-in for 8x8)",
                     _planted(3, 100), cap=60),
            UserCase("cli", "2x2, 100 frequencies, noise 1e-3 (smoke stand-in for 16x16 x 4000)",
                     _planted(2, 100), steps=("cpd", "cli"), cap=60),
        ]
    cases = [
        UserCase("paper", "published 2x2 example, 4000 frequencies, exact", _paper(4000),
                 steps=("cpd", "decouple", "decouple+summary", "robust", "peer")),
        UserCase("8x8", "8x8, 2000 frequencies, noise 1e-3, cond 3", _planted(8, 2000)),
        UserCase("16x16", "16x16, 2000 frequencies, noise 1e-3, cond 3", _planted(16, 2000)),
        UserCase("32x32", "32x32, 10^4 frequencies, noise 1e-3, cond 10",
                 _planted(32, 10_000, cond=10.0), cap=1800.0),
        UserCase("64x64", "64x64, 10^4 frequencies, noise 1e-3, cond 3",
                 _planted(64, 10_000), steps=("cpd", "decouple", "robust"), cap=1800.0),
        UserCase("cli", "16x16, 4000 frequencies, noise 1e-3, cond 3 (an .npz file)",
                 _planted(16, 4000), steps=("cpd", "cli")),
    ]
    return [c for c in cases if large or c.name != LARGE_CASE]


# -- workers ------------------------------------------------------------------------------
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


def _child(conn: Any, fn: Callable[[], dict[str, Any]], repeats: int, budget: float) -> None:
    """Run ``fn`` up to ``repeats`` times (none starts after ``budget`` seconds of runs once
    :data:`MIN_RUNS` ran, or after one run of ``budget`` seconds or more), each result sent
    as ``(seconds, peak_mb, info, error)``; ``None`` at the end. The peak memory is measured
    on the first run only (later runs reuse what it allocated)."""
    try:
        spent = 0.0
        for k in range(repeats):
            gc.collect()
            has_peak = _reset_peak() if k == 0 else False
            rss0 = _status_kb().get("VmRSS")
            t = time.perf_counter()
            info = fn()
            dt = time.perf_counter() - t
            peak = None
            if has_peak and rss0 is not None:
                st = _status_kb()
                if "VmHWM" in st:
                    peak = max(st["VmHWM"] - rss0, 0) / 1024.0
            conn.send((dt, peak, info, ""))
            spent += dt
            if spent >= budget and (k + 1 >= MIN_RUNS or dt >= budget):
                break
    except Exception:  # noqa: BLE001 - report, do not crash the benchmark
        conn.send((None, None, {}, traceback.format_exc().strip().splitlines()[-1][:200]))
    finally:
        conn.send(None)
        conn.close()


def _merge(infos: list[dict[str, Any]]) -> dict[str, Any]:
    """The info of a step's runs: the first run's, with the peer's setting times as medians
    over the runs and its best setting the one with the lower median."""
    info = dict(infos[0])
    if "setting_seconds" in info:
        med = {key: float(np.median([i["setting_seconds"][key] for i in infos]))
               for key in info["setting_seconds"]}
        best = min(med, key=lambda key: med[key])
        info.update(setting_seconds=med, best_seconds=med[best], linesearch=best == "True")
    return info


def timed(case: str, step: str, fn: Callable[[], dict[str, Any]], cap: float, *,
          repeats: int = REPEATS, budget: float = BUDGET) -> Timing:
    """Run ``fn`` up to ``repeats`` times in a forked worker (see :func:`_child`); the
    median time of the runs. A run still going after ``cap`` seconds is killed: the runs
    finished before it count, and with none the step records the kill."""
    parent, child = _CTX.Pipe(duplex=False)
    proc = _CTX.Process(target=_child, args=(child, fn, repeats, budget), daemon=True)
    t0 = time.perf_counter()
    proc.start()
    child.close()
    times: list[float] = []
    infos: list[dict[str, Any]] = []
    peak = None
    error = ""
    while True:
        if not parent.poll(cap):
            proc.kill()
            if not times:
                error = (f"killed at the time cap ({cap:g} s, ran "
                         f"{time.perf_counter() - t0:.0f} s)")
            break
        try:
            msg = parent.recv()
        except EOFError:
            if not times:
                error = f"worker died (exit code {proc.exitcode})"
            break
        if msg is None:
            break
        dt, pk, info, err = msg
        if err:
            error = err
            continue
        if not times:
            peak = pk
        times.append(float(dt))
        infos.append(info)
    proc.join()
    parent.close()
    if error and not times:
        return Timing(case, step, None, error=error)
    return Timing(case, step, float(np.median(times)), peak, _merge(infos), "",
                  repeats=len(times), times=times)


# -- the steps ------------------------------------------------------------------------------
def _stacked(frf: Any) -> np.ndarray:
    H = np.asarray(frf.H)
    return np.ascontiguousarray(np.concatenate([H.real, H.imag], axis=2))


def _chosen(res: Any) -> dict[str, Any]:
    c = res.chosen_candidate
    return {"chosen": res.chosen, "median": float(c.median), "p90": float(c.p90),
            "candidates": len(res.candidates), "raw_median": float(res.raw_median)}


def step_fn(step: str, frf: Any, workdir: Path) -> Callable[[], dict[str, Any]]:
    """The callable that one step times (runs in the worker)."""
    import frfdecouple as fd

    if step == "cpd":
        X = _stacked(frf)
        r = min(frf.n_out, frf.n_in)

        def run() -> dict[str, Any]:
            res = fd.cpd(X, r)
            return {"rel_error": float(res.rel_error), "n_iter": int(res.n_iter)}
        return run
    if step == "decouple":
        return lambda: {"median": _decouple_median(fd.decouple(frf))}
    if step == "decouple+summary":
        def run_s() -> dict[str, Any]:
            d = fd.decouple(frf)
            text = d.summary()
            return {"median": _decouple_median(d), "summary_chars": len(text)}
        return run_s
    if step == "robust":
        return lambda: _chosen(fd.robust_decouple(frf, band=None))
    if step == "peer":
        return _peer_pipeline(frf)
    if step == "cli":
        path = workdir / "plant.npz"
        fd.save(frf, path)
        out = workdir / "result.json"

        # as installed and run before: the modules' bytecode cached (an environment that sets
        # PYTHONDONTWRITEBYTECODE, as this project's sandbox does, would otherwise compile
        # every module of the package from source at each start-up, about 0.2 s here)
        env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}

        def run_cli() -> dict[str, Any]:
            exe = Path(sys.executable).with_name("frfdecouple")
            cmd = ([str(exe)] if exe.exists() else [sys.executable, "-m", "frfdecouple.cli"])
            proc = subprocess.run([*cmd, "decouple", str(path), "--json", str(out), "--force",
                                   "-q"], capture_output=True, text=True, timeout=3600, env=env)
            if proc.returncode != 0:
                raise RuntimeError(f"exit {proc.returncode}: {proc.stderr.strip()[-200:]}")
            data = json.loads(out.read_text())
            return {"chosen": str(data.get("options", {}).get("chosen", ""))}
        return run_cli
    raise ValueError(f"unknown step {step!r}")


def _decouple_median(d: Any) -> float:
    try:
        return float(d.diagnostics.interaction_after.stats["interaction_bound"].median)
    except AttributeError:
        return float("nan")


def _peer_pipeline(frf: Any) -> Callable[[], dict[str, Any]]:
    """TensorLy ``parafac`` (its faster setting on this plant) + our normalisation and
    decoupled-plant construction: the like-for-like peer of ``decouple``."""
    X = _stacked(frf)
    r = min(frf.n_out, frf.n_in)

    def run() -> dict[str, Any]:
        from tensorly.decomposition import parafac

        from frfdecouple.decoupling._result import normalise

        setting: dict[str, float] = {}
        for linesearch in (False, True):
            t = time.perf_counter()
            cp = parafac(X, r, n_iter_max=2000, init="svd", tol=1e-12, linesearch=linesearch)
            A, B, C = (np.asarray(f) for f in cp.factors)
            C = C * np.asarray(cp.weights)
            Ty, Tu = normalise(A, B.T)[:2]
            np.matmul(np.matmul(np.linalg.pinv(Ty), np.moveaxis(np.asarray(frf.H), 2, 0)),
                      np.linalg.pinv(Tu))
            setting[str(linesearch)] = time.perf_counter() - t
        best = min(setting, key=lambda key: setting[key])
        return {"best_seconds": setting[best], "linesearch": best == "True",
                "setting_seconds": setting}
    return run


def estimate_case(smoke: bool) -> tuple[str, Callable[[], dict[str, Any]], float]:
    """``estimate_frf`` on 10 minutes at 2 kHz of 8 inputs x 6 outputs (smoke: 20 s)."""
    fs = 2000.0
    seconds = 20.0 if smoke else 600.0
    n = int(fs * seconds)
    rng = np.random.default_rng(0)
    u = rng.standard_normal((n, 8))
    from scipy.signal import lfilter

    y = np.empty((n, 6))
    mix = rng.standard_normal((6, 8))
    b, a = [0.05, 0.1, 0.05], [1.0, -1.6, 0.8]
    filtered = lfilter(b, a, u, axis=0)
    y[:] = filtered @ mix.T + 1e-3 * rng.standard_normal((n, 6))
    title = (f"8 inputs x 6 outputs, {seconds:g} s at {fs:g} Hz ({n} samples), nperseg 2048")

    def run() -> dict[str, Any]:
        import frfdecouple as fd

        est = fd.estimate_frf((u, y), fs, nperseg=2048)
        return {"n_freq": int(est.n_freq)}
    return title, run, float(u.nbytes + y.nbytes)


def report_fn(frf: Any, workdir: Path) -> Callable[[], dict[str, Any]]:
    def run() -> dict[str, Any]:
        import frfdecouple as fd

        out = workdir / "report.html"
        fd.report(frf, out, force=True)
        return {"bytes": out.stat().st_size}
    return run


def one_pass_seconds(frf: Any, repeats: int = 25) -> float:
    """The harness's one-pass reference on the stacked tensor of ``frf``: the fastest of 25
    products (5 left the 8x8 reference at 6.6 ms in one run, 70 times its usual 0.095 ms:
    every one of the 5 products of 2 MFlop was slow, for a cause not established)."""
    sys.path.insert(0, str(HERE))
    import harness

    return harness.one_pass_seconds(_stacked(frf), repeats=repeats)


def _warm_up() -> None:
    """Import and first-call costs (lazy imports, BLAS set-up) paid once in the parent, so
    the forked workers inherit them and time only the work."""
    import warnings

    import frfdecouple as fd
    from frfdecouple.examples import planted_system

    frf = planted_system(3, 3, 40, noise=1e-3, seed=1).frf
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fd.cpd(_stacked(frf), 3)
        fd.decouple(frf).summary()
        fd.robust_decouple(frf, band=None, restarts=0)


def run_user_path(smoke: bool, log: Callable[[str], None], *, large: bool = True,
                  only: list[str] | None = None) -> dict[str, Any]:
    """Measure every user case; returns the raw results for the report and results.json.

    ``large=False`` leaves out the 64x64 case; ``only`` (case names, ``"estimate"`` for
    the ``estimate_frf`` row) restricts the run to those.
    """
    _warm_up()
    timings: list[Timing] = []
    one_pass: dict[str, float] = {}
    titles: dict[str, str] = {}
    with tempfile.TemporaryDirectory(prefix="frfdecouple-userpath-") as tmp:
        work = Path(tmp)
        for case in user_cases(smoke, large):
            if only and case.name not in only:
                continue
            frf = case.build()
            titles[case.name] = case.title
            one_pass[case.name] = one_pass_seconds(frf)
            for step in case.steps:
                t = timed(case.name, step, step_fn(step, frf, work), case.cap)
                timings.append(t)
                log(f"    user path {case.name:6s} {step:17s} "
                    + (f"{t.seconds:9.3f} s (median of {t.repeats}) {t.info}"
                       if t.seconds is not None else t.error))
            # the HTML report with its plots: seconds (8x8: the Bode matrices of every pair;
            # 16x16: above REPORT_BODE_MAX_CHANNELS, the interaction map and the loops)
            if case.name in ("8x8", "16x16") and not smoke:
                t = timed(case.name, "report", report_fn(frf, work), case.cap)
                timings.append(t)
                log(f"    user path {case.name:6s} report            "
                    + (f"{t.seconds:9.3f} s" if t.seconds is not None else t.error))
        if only and "estimate" not in only:
            return _user_result(timings, one_pass, titles, smoke)
        title, fn, nbytes = estimate_case(smoke)
        titles["estimate"] = title
        t = timed("estimate", "estimate_frf", fn, 1800.0)
        timings.append(t)
        # one pass over the records: a product of the (n_samples, 14) records with a 14 x 14
        rec = np.random.default_rng(1).standard_normal((int(nbytes // (8 * 14)), 14))
        M = np.ones((14, 14))
        best = np.inf
        for _ in range(5):
            t0 = time.perf_counter()
            rec @ M
            best = min(best, time.perf_counter() - t0)
        one_pass["estimate"] = float(best)
        log("    user path estimate estimate_frf      "
            + (f"{t.seconds:9.3f} s" if t.seconds is not None else t.error))
    return _user_result(timings, one_pass, titles, smoke)


def _user_result(timings: list[Timing], one_pass: dict[str, float], titles: dict[str, str],
                 smoke: bool) -> dict[str, Any]:
    """The user path's results as recorded (a CLI step's peak memory is not measured: the
    work runs in a child process of the worker, which the worker's peak does not see)."""
    for t in timings:
        if t.step == "cli":
            t.peak_mb = None
    return {"timings": [t.__dict__ for t in timings], "one_pass": one_pass, "titles": titles,
            "smoke": smoke}


# -- the baseline ---------------------------------------------------------------------------
def record_baseline(path: Path, smoke: bool, cases: list[str] | None) -> None:
    import frfdecouple as fd

    src = Path(fd.__file__).resolve().parent
    commit = "unknown"
    try:
        commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=src, text=True,
                                capture_output=True, timeout=10).stdout.strip() or "unknown"
    except Exception:  # noqa: BLE001
        pass
    data: dict[str, Any] = {"source": str(src), "commit": os.environ.get("BASELINE_COMMIT",
                                                                       commit),
                            "smoke": smoke, "cases": {}}
    if path.exists():
        data = {**json.loads(path.read_text()), **{k: data[k] for k in ("source", "commit")}}
    for case in user_cases(smoke):
        if "robust" not in case.steps or (cases and case.name not in cases):
            continue
        frf = case.build()
        t = timed(case.name, "robust", step_fn("robust", frf, HERE), case.cap)
        data["cases"][case.name] = {"seconds": t.seconds, "error": t.error, **t.info}
        print(case.name, t.seconds, t.info, t.error, flush=True)
        path.write_text(json.dumps(data, indent=1))


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--record-baseline", type=Path, required=True,
                   help="write the chosen median of every user case's robust search here")
    p.add_argument("--smoke", action="store_true")
    p.add_argument("--cases", default=None, help="comma-separated user case names")
    args = p.parse_args(argv)
    record_baseline(args.record_baseline, args.smoke,
                    [c for c in args.cases.split(",") if c] if args.cases else None)
    return 0


if __name__ == "__main__":
    sys.exit(main())
