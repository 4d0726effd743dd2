"""BENCHMARKS.md writer and the log-log scaling plots."""

from __future__ import annotations

import datetime as _dt
import functools
import os
import platform
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from cases import Case
from harness import Measurement
from solvers import Solver

SECTIONS = (
    "## How to reproduce",
    "## Machine and versions",
    "## Settings and caps",
    "## What the columns mean",
    "## Targets",
    "## Named cases",
    "## Harder plants",
    "## User path",
    "## Scaling with n",
    "## Scaling with n_freq",
    "## Peers not installed",
)


# -- environment ----------------------------------------------------------------
def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def _mem_total_gb() -> str:
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemTotal"):
                    return f"{int(line.split()[1]) / 2**20:.1f} GiB"
    except OSError:
        pass
    return "unknown"


def _blas() -> str:
    try:
        cfg: Any = np.show_config(mode="dicts")  # type: ignore[func-returns-value]
        b = cfg["Build Dependencies"]["blas"]
        return f"{b.get('name', '?')} {b.get('version', '')}".strip()
    except Exception:  # noqa: BLE001
        return "unknown"


def _version(module: str) -> str:
    try:
        mod = __import__(module)
    except Exception:  # noqa: BLE001
        return "not installed"
    return str(getattr(mod, "__version__", "installed (version unknown)"))


@functools.lru_cache(maxsize=1)
def _git_commit() -> str:
    """The commit measured, read once: ``run.py`` asks at its start, before it writes its
    own outputs (which are tracked files, so asking at the end always saw changes)."""
    try:
        root = Path(__file__).resolve().parent.parent
        sha = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=root, text=True,
                             capture_output=True, timeout=10).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"],
                               cwd=root, text=True, capture_output=True, timeout=10).stdout
        return (sha or "unknown") + (" (with uncommitted changes)" if dirty.strip() else "")
    except Exception:  # noqa: BLE001
        return "unknown"


def environment() -> list[tuple[str, str]]:
    threads = [f"{k}={os.environ[k]}" for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS",
                                                "MKL_NUM_THREADS") if k in os.environ]
    return [
        ("CPU", f"{_cpu_model()}, {os.cpu_count()} logical cores"),
        ("memory", _mem_total_gb()),
        ("OS", platform.platform()),
        ("Python", sys.version.split()[0]),
        ("numpy", f"{np.__version__} (BLAS: {_blas()}; "
                  f"{', '.join(threads) if threads else 'default BLAS threads'})"),
        ("scipy", _version("scipy")),
        ("frfdecouple", f"{_version('frfdecouple')}, git {_git_commit()}"),
        ("TensorLy", _version("tensorly")),
        ("pyttb", _version("pyttb")),
        ("pytensorlab", _version("pytensorlab")),
    ]


# -- formatting -----------------------------------------------------------------
def _fmt_t(x: float) -> str:
    if not np.isfinite(x):
        return "-"
    if x >= 100:
        return f"{x:.0f}"
    if x >= 1:
        return f"{x:.2f}"
    return f"{x:.3g}"


def _fmt_e(x: float | None) -> str:
    return "-" if x is None or not np.isfinite(x) else f"{x:.1e}"


def _status(m: Measurement) -> str:
    runs = m.runs
    if not runs:
        return "-"
    counts: dict[str, int] = {}
    for r in runs:
        counts[r.status] = counts.get(r.status, 0) + 1
    parts = []
    for st, c in counts.items():
        label = {"time cap": "not converged at the time cap",
                 "iteration cap": "not converged at the iteration cap"}.get(st, st)
        parts.append(label if c == len(runs) else f"{label} ({c}/{len(runs)})")
    errors = [r.message for r in runs if r.status == "error" and r.message]
    if errors:
        parts.append(f"`{errors[0][:80]}`")
    return "; ".join(parts)


def summary(m: Measurement) -> dict[str, Any]:
    """Median/min/max time, median error, worst congruence, largest peak of a measurement."""
    ok = m.ok_runs
    t = np.array([r.seconds for r in ok], dtype=float)
    errs = [r.rel_error for r in ok if r.rel_error is not None]
    congs = [r.congruence for r in ok if r.congruence is not None]
    peaks = [r.peak_mb for r in ok if r.peak_mb is not None]
    iters = [r.n_iter for r in ok if r.n_iter is not None]
    return {
        "n": len(ok),
        "median": float(np.median(t)) if t.size else np.nan,
        "min": float(t.min()) if t.size else np.nan,
        "max": float(t.max()) if t.size else np.nan,
        "err": float(np.median(errs)) if errs else None,
        "cong": float(min(congs)) if congs else None,
        "peak": float(max(peaks)) if peaks else None,
        "iters": int(np.median(iters)) if iters else None,
        "capped": any(r.status in ("time cap", "iteration cap") for r in ok),
        "timecap": any(r.status == "time cap" for r in ok),
        "killed": sum(r.status == "time cap" and r.rel_error is None for r in ok),
    }


def _time_cell(s: dict[str, Any]) -> str:
    if s["n"] == 0:
        return "-"
    if s["killed"] == s["n"]:
        return f">= {_fmt_t(s['min'])} (killed at the cap)"
    cell = f"{_fmt_t(s['median'])} [{_fmt_t(s['min'])}, {_fmt_t(s['max'])}]"
    if s["killed"]:
        cell += f" ({s['killed']} killed at the cap)"
    return cell


# -- the document -----------------------------------------------------------------
def write_markdown(path: Path, *, cases: Sequence[Case], solvers: Sequence[Solver],
                   results: dict[tuple[str, str], Measurement],
                   one_pass: dict[str, float], sizes: dict[str, int],
                   figures: dict[str, Path], smoke: bool, iter_cap: int, command: str,
                   wall: float, overrides: str,
                   load: tuple[tuple[float, ...], tuple[float, ...]] | None = None,
                   user: dict[str, Any] | None = None) -> None:
    lines: list[str] = []
    add = lines.append
    today = _dt.datetime.now().strftime("%Y-%m-%d %H:%M")
    add("# Benchmarks: frfdecouple's CPD against TensorLy, pyttb and pytensorlab")
    add("")
    if smoke:
        add("**Smoke run** (tiny sizes, one repeat): checks that the script works; the "
            "numbers mean nothing.")
        add("")
    add(f"Written by `benchmarks/run.py` on {today}; the whole run took {wall:.0f} s of "
        "wall time. Every solver runs on the same stacked real tensor "
        "`X = concat(Re H, Im H)` (frequency axis), built once in the benchmark process; "
        "each solver runs in a worker forked from it (same array in memory, so the time cap "
        "can be enforced by killing the worker).")
    add("")
    add("## How to reproduce")
    add("")
    add("```")
    add("make bench            # = .venv/bin/python benchmarks/run.py --output BENCHMARKS.md")
    add(f"# this file: {command}")
    add("```")
    add("")
    add("Options: `--smoke` (tiny sizes, seconds), `--cases NAME,...` (names below or the "
        "groups `named`, `hard`, `n`, `nfreq`, `user`: the user-path section, run by "
        "default), `--solvers NAME,...`, `--repeats N`, "
        "`--cap-seconds S`, `--iter-cap N`, `--blas-threads N`, `--peer-path DIR` (extra "
        "import path, e.g. for a pytensorlab installed outside the venv), `--output FILE`.")
    add("")
    add("## Machine and versions")
    add("")
    add("| what | value |")
    add("| --- | --- |")
    for k, v in environment():
        add(f"| {k} | {v} |")
    if load is not None:
        add(f"| load average (1, 5, 15 min) at start / end | "
            f"{', '.join(f'{x:.2f}' for x in load[0])} / "
            f"{', '.join(f'{x:.2f}' for x in load[1])} |")
    add("")
    add("Other work running on the machine at the same time inflates the numbers (a load "
        "average above the number of cores means the solvers shared the CPU); the min "
        "column is the least disturbed. With OpenBLAS, a loaded machine hurts multi-threaded "
        "BLAS badly (spinning threads): compare runs made under similar load only.")
    add("")
    add("## Settings and caps")
    add("")
    add(f"- Iteration cap `ITER_CAP = {iter_cap}` for every solver that takes one (ours with "
        "`method=\"gn\"` keeps its default `max_iter=500`; pytensorlab keeps its defaults).")
    add("- Time cap per run: the `cap` column of the case table below. TensorLy checks it "
        "between iterations (callback) and returns its current factors; the other solvers are "
        "killed at the cap plus a grace of 2 s + 2 % (their run then has no factors). A run "
        "that hits the time cap is not repeated.")
    add("- Repeats: up to `repeats` timed runs per solver and case; no further repeat starts "
        "once the solver has spent `budget` seconds on the case (so slow peers on the large "
        "cases get fewer runs: the `runs` column says how many). Each worker first runs its "
        "solver once on a tiny tensor, untimed (imports, JIT).")
    add("- Run length: the full run is sized to finish within about an hour on the 2-core "
        "machine (about 40 minutes when the peers hit their caps on the large cases): 5 "
        "repeats for the three small named cases (30 s budget per solver), 3 for 32x32 "
        "(300 s cap, 60 s budget, so a peer that needs a minute runs once) and for the "
        "scaling series (60 s cap, 30 s budget), 1 for n_freq = 10^6.")
    if overrides:
        add(f"- Overrides from the command line: {overrides}.")
    add("")
    add("| case | what | rank | X size (MB) | repeats | budget (s) | cap (s) | one pass (s) |")
    add("| --- | --- | --- | --- | --- | --- | --- | --- |")
    for c in cases:
        add(f"| {c.name} | {c.title} | {c.n} | {sizes.get(c.name, 0) / 1e6:.1f} | {c.repeats} "
            f"| {c.budget:g} | {c.cap:g} | {_fmt_t(one_pass.get(c.name, np.nan))} |")
    add("")
    add("| solver | settings |")
    add("| --- | --- |")
    for s in solvers:
        add(f"| {s.label} | {s.settings} |")
    add("")
    add("Cases are planted: `frfdecouple.examples.planted_system(n, n, n_freq, noise=..., "
        "cond=..., seed=0)` (random mixing matrices with the condition number in the case "
        "title: 3 for the easy cases, 10 for 32x32; lightly damped "
        "second-order channels with distinct natural frequencies, complex noise of the given "
        "fraction of the mean magnitude), `swamp_system()` (6x6, 400 frequencies, modes 1 % "
        "apart, cond 30, damping 0.05-0.1, noise 1e-3) and `paper_example(n_freq=4000)`.")
    add("")
    add("## What the columns mean")
    add("")
    add("- **runs**: timed runs that finished (errors excluded).")
    add("- **time (s)**: wall time of the solver call, median [min, max] over the runs; "
        "`>= t (killed at the cap)` when the run was killed at the time cap (t: how long it "
        "had run, cap plus grace).")
    add("- **status**: converged by the solver's own criterion, or not converged at the "
        "iteration / time cap.")
    add("- **iters**: iterations reported by the solver (median).")
    add("- **rel. error**: `||X - [[A, B, C]]||_F / ||X||_F`, computed by the harness from "
        "the returned factors (median).")
    add("- **congruence**: smallest over channels of `|cos|` between a planted column of "
        "`Ty` (row of `Tu`) and the optimally matched recovered column of A (B); the worst "
        "over A and B and over the runs. 1 = right factors; >= 0.999 is the target.")
    add("- **peak MB**: peak extra resident memory of the run (the worker's `VmHWM` minus "
        "its `VmRSS` before the run, high-water mark reset by `/proc/self/clear_refs`), all "
        "allocations, largest over the runs; `(x X)` divides by the stacked tensor's size.")
    add("- **x one pass**: median time divided by the one-pass reference time of the case: "
        "the fastest of 5 products of the `(2 n_freq) x n^2` unfolding of X with an "
        "`n^2 x n` matrix, timed in the same run.")
    add("- **vs ours**: the solver's median time divided by that of `frfdecouple cpd (gn)` "
        "(> 1: ours is faster).")
    add("")
    add("## Targets")
    add("")
    lines.extend(_targets(cases, results, one_pass, sizes))
    add("")
    add("## Named cases")
    add("")
    for c in [c for c in cases if c.group == "named"]:
        add(f"### {c.name}: {c.title}")
        add("")
        lines.extend(_case_table(c, solvers, results, one_pass, sizes))
        add("")
    add("## Harder plants")
    add("")
    hard = [c for c in cases if c.group == "hard"]
    if hard:
        add("Plants from `frfdecouple.examples.modal_system(n, n_freq, seed=0, ...)`: modal "
            "channels seen by velocity sensors (unit modal stiffness, so the resonance peaks "
            "grow with the natural frequency and the channels' magnitudes spread over two "
            "decades), mixing condition 10, noise 1e-3 of the mean magnitude. The algebraic "
            "start lands further from the optimum than on `planted_system`. Ours only: the "
            "peers' times at this size are in the 32x32 case above.")
        add("")
        for c in hard:
            add(f"### {c.name}: {c.title}")
            add("")
            lines.extend(_case_table(c, solvers, results, one_pass, sizes))
            add("")
    else:
        add("(not run)")
        add("")
    add("## User path")
    add("")
    if user is None:
        add("(not run)")
        add("")
    else:
        lines.extend(user_section(user))
        add("")
    for group, heading, var in (("n", "## Scaling with n", "n"),
                                ("nfreq", "## Scaling with n_freq", "n_freq")):
        add(heading)
        add("")
        sub = [c for c in cases if c.group == group]
        if not sub:
            add("(not run)")
            add("")
            continue
        if group in figures:
            rel = os.path.relpath(figures[group], path.parent)
            add(f"![time against {var}]({rel})")
            add("")
        lines.extend(_series_table(sub, solvers, results, one_pass, var))
        add("")
        for c in sub:
            add(f"<details><summary>{c.name}: {c.title}</summary>")
            add("")
            lines.extend(_case_table(c, solvers, results, one_pass, sizes))
            add("")
            add("</details>")
            add("")
    add("## Peers not installed")
    add("")
    missing = {s.label: m.unavailable for s in solvers for (sn, _), m in results.items()
               if sn == s.name and m.unavailable}
    if missing:
        for label, why in missing.items():
            add(f"- {label}: {why}; reported as such in every table, not silently skipped.")
    else:
        add("None: every solver was importable.")
    add("")
    path.write_text("\n".join(lines))


def _case_table(c: Case, solvers: Sequence[Solver], results: dict[tuple[str, str], Measurement],
                one_pass: dict[str, float], sizes: dict[str, int]) -> list[str]:
    out = ["| solver | runs | time (s) | status | iters | rel. error | congruence | peak MB "
           "(x X) | x one pass | vs ours |",
           "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    ours = results.get(("ours-gn", c.name))
    t_ours = summary(ours)["median"] if ours and ours.runs else np.nan
    op = one_pass.get(c.name, np.nan)
    xsize = sizes.get(c.name, 0) / 2**20
    for s in solvers:
        m = results.get((s.name, c.name))
        if m is None:
            continue
        if m.unavailable:
            out.append(f"| {s.label} | 0 | - | {m.unavailable} | - | - | - | - | - | - |")
            continue
        if not m.runs:
            out.append(f"| {s.label} | 0 | - | not run | - | - | - | - | - | - |")
            continue
        st = summary(m)
        peak = "-" if st["peak"] is None else (
            f"{st['peak']:.1f} ({st['peak'] / xsize:.2f})" if xsize else f"{st['peak']:.1f}")
        mult = st["median"] / op if op > 0 else np.nan
        vs = st["median"] / t_ours if t_ours > 0 else np.nan
        cong = "-" if st["cong"] is None else f"{st['cong']:.6f}"
        iters = "-" if st["iters"] is None else str(st["iters"])
        out.append(f"| {s.label} | {st['n']} | {_time_cell(st)} | {_status(m)} | {iters} | "
                   f"{_fmt_e(st['err'])} | {cong} | {peak} | {_fmt_t(mult)} | {_fmt_t(vs)} |")
    return out


def _series_table(cases: Sequence[Case], solvers: Sequence[Solver],
                  results: dict[tuple[str, str], Measurement], one_pass: dict[str, float],
                  var: str) -> list[str]:
    present = [s for s in solvers if any(((s.name, c.name) in results) for c in cases)]
    labels = " | ".join(s.label for s in present)
    head = f"| {var} | one pass (s) | {labels} | ours / one pass |"
    out = [head, "| " + " | ".join(["---"] * (len(present) + 3)) + " |"]
    for c in cases:
        x = c.n if var == "n" else c.n_freq
        cells = []
        t_ours = np.nan
        for s in present:
            m = results.get((s.name, c.name))
            if m is None or m.unavailable or not m.runs:
                cells.append("n/a" if m is not None and m.unavailable else "-")
                continue
            st = summary(m)
            mark = ""
            if st["timecap"]:
                mark = " (time cap)"
            elif st["capped"]:
                mark = " (iter cap)"
            if st["cong"] is not None and st["cong"] < 0.999:
                mark += f" cong {st['cong']:.2f}"
            cells.append(f"{_fmt_t(st['median'])}{mark}")
            if s.name == "ours-gn":
                t_ours = st["median"]
        op = one_pass.get(c.name, np.nan)
        out.append(f"| {x} | {_fmt_t(op)} | " + " | ".join(cells)
                   + f" | {_fmt_t(t_ours / op if op > 0 else np.nan)} |")
    return out


def _median(results: dict[tuple[str, str], Measurement], solver: str, case: str
            ) -> dict[str, Any] | None:
    m = results.get((solver, case))
    if m is None or m.unavailable or not m.ok_runs:
        return None
    return summary(m)


def _targets(cases: Sequence[Case], results: dict[tuple[str, str], Measurement],
             one_pass: dict[str, float], sizes: dict[str, int]) -> list[str]:
    names = {c.name for c in cases}
    out = ["Ratios from this run against the solver's performance targets. `met` / `NOT met` / "
           "`n/a` (a solver or case missing from the run).", "",
           "| target | measured | verdict |", "| --- | --- | --- |"]

    def verdict(ok: bool | None) -> str:
        return "n/a" if ok is None else ("met" if ok else "NOT met")

    for case in ("paper", "8x8"):
        if case not in names:
            continue
        ours = _median(results, "ours-gn", case)
        tls = [s for s in (_median(results, "tensorly-als", case),
                           _median(results, "tensorly-ls", case)) if s is not None]
        ptl = _median(results, "pytensorlab", case)
        if ours is None or not tls:
            out.append(f"| {case}: >= 10x faster than TensorLy's best, error <= | - | n/a |")
        else:
            best = min(tls, key=lambda s: s["median"])
            ratio = best["median"] / ours["median"]
            fast = ratio >= 10 and (ours["err"] or 0) <= (best["err"] or 0) * (1 + 1e-6) + 1e-15
            out.append(f"| {case}: >= 10x faster than TensorLy's best setting at equal or "
                       f"better rel. error | {ratio:.1f}x (ours {_fmt_t(ours['median'])} s, "
                       f"err {_fmt_e(ours['err'])}; TensorLy {_fmt_t(best['median'])} s, err "
                       f"{_fmt_e(best['err'])}) | {verdict(fast)} |")
        if ours is not None and ptl is not None:
            r = ptl["median"] / ours["median"]
            out.append(f"| {case}: no slower than pytensorlab | {r:.2f}x | {verdict(r >= 1)} |")
        else:
            out.append(f"| {case}: no slower than pytensorlab | - | n/a |")
    if "swamp" in names:
        ours = _median(results, "ours-gn", "swamp")
        ptl = _median(results, "pytensorlab", "swamp")
        if ours is None:
            out.append("| swamp: congruence >= 0.999 at <= pytensorlab's time | - | n/a |")
        else:
            cong_ok = ours["cong"] is not None and ours["cong"] >= 0.999
            txt = f"congruence {ours['cong']:.6f}, {_fmt_t(ours['median'])} s"
            ok: bool | None = cong_ok
            if ptl is not None:
                txt += f" (pytensorlab {_fmt_t(ptl['median'])} s)"
                ok = cong_ok and ours["median"] <= ptl["median"]
            out.append(f"| swamp: congruence >= 0.999 at <= pytensorlab's time | {txt} | "
                       f"{verdict(ok)} |")
    if "32x32" in names:
        ours = _median(results, "ours-gn", "32x32")
        ptl = _median(results, "pytensorlab", "32x32")
        op = one_pass.get("32x32", np.nan)
        if ours is None:
            out.append("| 32x32: within 20 one-pass times, right factors | - | n/a |")
        else:
            mult = ours["median"] / op
            passes = mult <= 20 and ours["cong"] is not None and ours["cong"] >= 0.999
            out.append(f"| 32x32: within 20 one-pass times, right factors | {mult:.1f} passes "
                       f"({_fmt_t(ours['median'])} s, one pass {_fmt_t(op)} s), congruence "
                       f"{ours['cong']:.6f} | {verdict(passes)} |")
            if ptl is not None:
                r = ptl["median"] / ours["median"]
                out.append(f"| 32x32: >= 20x faster than pytensorlab | {r:.1f}x | "
                           f"{verdict(r >= 20)} |")
            else:
                out.append("| 32x32: >= 20x faster than pytensorlab | - | n/a |")
    for c in [c for c in cases if c.group == "hard"]:
        ours = _median(results, "ours-gn", c.name)
        op = one_pass.get(c.name, np.nan)
        label = f"{c.name}: within 20 one-pass times, right factors"
        if ours is None:
            out.append(f"| {label} | - | n/a |")
            continue
        mult = ours["median"] / op
        passes = mult <= 20 and ours["cong"] is not None and ours["cong"] >= 0.999
        cong = "-" if ours["cong"] is None else f"{ours['cong']:.6f}"
        out.append(f"| {label} | {mult:.1f} passes ({_fmt_t(ours['median'])} s, "
                   f"{ours['iters']} iterations), congruence {cong} | {verdict(passes)} |")
    fser = [c for c in cases if c.group == "nfreq"]
    pts: list[tuple[int, float]] = []
    for c in fser:
        st = _median(results, "ours-gn", c.name)
        if st is not None and st["median"] > 0:
            pts.append((c.n_freq, st["median"]))
    if len(pts) >= 2:
        lf = np.log10([p[0] for p in pts])
        lt = np.log10([p[1] for p in pts])
        slope = float(np.polyfit(lf, lt, 1)[0])
        out.append(f"| time linear in n_freq (log-log slope <= 1.1) | slope {slope:.2f} over "
                   f"n_freq {pts[0][0]:g} to {pts[-1][0]:g} | {verdict(slope <= 1.1)} |")
    else:
        out.append("| time linear in n_freq | - | n/a |")
    ratios = []
    for c in cases:
        s = _median(results, "ours-gn", c.name)
        if s is not None and s["peak"] is not None and sizes.get(c.name):
            ratios.append((s["peak"] * 2**20 / sizes[c.name], c.name))
    big = [r for r in ratios if sizes.get(r[1], 0) >= 50e6]
    use = big or ratios
    if use:
        worst = max(use)
        scope = "cases with X >= 50 MB" if big else "all cases (none >= 50 MB)"
        out.append(f"| peak extra memory <= 3x the stacked tensor ({scope}) | worst "
                   f"{worst[0]:.2f}x ({worst[1]}) | {verdict(worst[0] <= 3)} |")
    else:
        out.append("| peak extra memory <= 3x the stacked tensor | - | n/a |")
    out.append("")
    out.append("Small tensors' peak memory is dominated by fixed costs (BLAS buffers, Python "
               "objects), so the memory target is judged on the large cases.")
    return out


# -- plots ----------------------------------------------------------------------
def plot_series(path: Path, cases: Sequence[Case], solvers: Sequence[Solver],
                results: dict[tuple[str, str], Measurement], one_pass: dict[str, float],
                var: str) -> Path | None:
    """Log-log plot of median time against ``var`` ("n" or "n_freq"); None if nothing to plot."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if not cases:
        return None
    xs_all = [c.n if var == "n" else c.n_freq for c in cases]
    fig, ax = plt.subplots(figsize=(7, 4.8))
    drawn = False
    for s in solvers:
        xs: list[float] = []
        ys: list[float] = []
        cx: list[float] = []
        cy: list[float] = []
        for c, x in zip(cases, xs_all, strict=True):
            st = _median(results, s.name, c.name)
            if st is None or not np.isfinite(st["median"]):
                continue
            (cx if st["capped"] else xs).append(x)
            (cy if st["capped"] else ys).append(st["median"])
        if not xs and not cx:
            continue
        line = ax.plot(xs, ys, "o-", label=s.label)[0] if xs else None
        color = line.get_color() if line is not None else None
        if cx:
            ax.plot(cx, cy, "x", color=color, markersize=9,
                    label=None if line is not None else f"{s.label} (capped)")
        drawn = True
    op = [(x, one_pass[c.name]) for c, x in zip(cases, xs_all, strict=True) if c.name in one_pass]
    if op:
        ax.plot([p[0] for p in op], [p[1] for p in op], "k--", label="one pass (reference)")
        drawn = True
    if not drawn:
        plt.close(fig)
        return None
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("n (square n x n, 2000 frequencies)" if var == "n"
                  else "n_freq (8x8)")
    ax.set_ylabel("wall time, median (s)")
    ax.set_title(f"CPD time against {var} (x: stopped at a cap)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


# -- the user path ------------------------------------------------------------------------------
#: What each step of the user path runs.
USER_STEPS = {
    "cpd": "`cpd(X, r)` on the stacked tensor of the plant (the reference)",
    "decouple": "`decouple(frf)`",
    "decouple+summary": "`decouple(frf)` then `summary()` (what is reported is computed)",
    "robust": "`robust_decouple(frf, band=None)` (every frequency)",
    "peer": "TensorLy `parafac` (its faster setting of linesearch off / on) + our "
            "`normalise` + the decoupled plant `pinv(Ty) H pinv(Tu)`",
    "cli": "`frfdecouple decouple plant.npz --json out.json` as a process (start-up, read, "
           "robust search, write; the package's bytecode cached after the first run, as in a "
           "user's installation: the benchmark lifts PYTHONDONTWRITEBYTECODE for it)",
    "report": "`report(frf, 'report.html')` (compare robust / tensor / svd / static / none, "
              "the HTML page with its plots: the Bode matrices of every pair on 8x8, the "
              "interaction map and the loops on 16x16; not in the smoke run)",
    "estimate_frf": "`estimate_frf((u, y), 2000, nperseg=2048)`",
}


def _load_baseline() -> dict[str, Any] | None:
    import json

    path = Path(__file__).resolve().parent / "userpath_baseline.json"
    if not path.exists():
        return None
    try:
        return dict(json.loads(path.read_text()))
    except (OSError, ValueError):
        return None


def user_section(user: dict[str, Any]) -> list[str]:
    """The user-path tables and targets (issue 12)."""
    timings = user["timings"]
    one_pass = user["one_pass"]
    titles = user["titles"]
    base = _load_baseline()
    by: dict[tuple[str, str], dict[str, Any]] = {(t["case"], t["step"]): t for t in timings}
    out = ["What users run, timed in the same run as `cpd` on the same plant. Each step runs in "
           "a worker forked from the benchmark process, which has already paid the imports and "
           "first calls (one untimed `cpd`, `decouple` + `summary()` and robust search on a tiny"
           " plant). The worker repeats the step: up to 7 timed runs, no further run once 10 s "
           "were spent and 3 runs are done (or after a single run of 10 s or more); **time** is "
           "the median of the runs, **first** the first run's time (which pays the fresh "
           "worker's first large allocations), **runs** their number, **peak MB** the peak extra"
           " resident memory of the first run (as in the tables above). The peer runs both of "
           "TensorLy's settings in each run and keeps the one with the lower median. **x cpd**: "
           "time over `cpd`'s on the same plant, measured the same way; **x one pass**: time "
           "over the case's one-pass reference (for `estimate_frf`: one product of the records "
           "with a 14 x 14 matrix).", ""]
    out += ["| step | what |", "| --- | --- |"]
    out += [f"| {k} | {v} |" for k, v in USER_STEPS.items()]
    out.append("")
    cases = list(dict.fromkeys(t["case"] for t in timings))
    out += ["| case | step | time (s) | first (s) | runs | peak MB | x cpd | x one pass | "
            "result |", "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for c in cases:
        cpd_t = by.get((c, "cpd"), {}).get("seconds")
        op = one_pass.get(c)
        for t in [t for t in timings if t["case"] == c]:
            sec = t["seconds"]
            if sec is None:
                out.append(f"| {c} | {t['step']} | - | - | - | - | - | - | {t['error'][:90]} |")
                continue
            xc = "-" if not cpd_t or t["step"] == "cpd" else f"{sec / cpd_t:.1f}"
            xo = "-" if not op else f"{sec / op:.0f}"
            info = t["info"]
            res = ""
            if "median" in info:
                res = f"median rho(abs(E)) {info['median']:.4g}"
                if "chosen" in info:
                    res = f"chosen {info['chosen']}, " + res
            elif "best_seconds" in info:
                res = (f"parafac + construction {info['best_seconds']:.3g} s (linesearch "
                       f"{info['linesearch']})")
            elif "rel_error" in info:
                res = f"rel. error {info['rel_error']:.2e}, {info['n_iter']} iterations"
            peak = "-" if t["peak_mb"] is None else f"{t['peak_mb']:.0f}"
            runs = t.get("repeats") or 1
            times = t.get("times") or [sec]
            out.append(f"| {c} | {t['step']} | {_fmt_t(sec)} | {_fmt_t(times[0])} | {runs} | "
                       f"{peak} | {xc} | {xo} | {res} |")
    out.append("")
    out += ["| case | what |", "| --- | --- |"]
    out += [f"| {c} | {titles.get(c, '')} |" for c in cases]
    out.append("")
    out += ["### Robust search: chosen median against main's", ""]
    if base is not None and bool(base.get("smoke")) != bool(user.get("smoke")):
        out.append("The recorded baseline (`benchmarks/userpath_baseline.json`) is for the "
                   f"{'smoke' if base.get('smoke') else 'full'} sizes: not comparable with "
                   "this run.")
        base = None
    elif base is None:
        out.append("No baseline recorded (`benchmarks/userpath_baseline.json`, written by "
                   "`python benchmarks/userpath.py --record-baseline ...` on main).")
    else:
        out.append(f"Main's figures recorded at commit {base.get('commit', '?')} by "
                   "`benchmarks/userpath.py --record-baseline` (same plants, same call); the "
                   "medians must not rise.")
        out.append("")
        out += ["| case | main: chosen, median | main: time (s) | this run: chosen, median | "
                "verdict |", "| --- | --- | --- | --- | --- |"]
        for c in cases:
            t = by.get((c, "robust"))
            b = base.get("cases", {}).get(c)
            if t is None:
                continue
            now = (f"{t['info'].get('chosen')}, {t['info']['median']:.4g}"
                   if t["seconds"] is not None else "-")
            if b is None or b.get("median") is None:
                why = "not recorded" if b is None else (b.get("error") or "-")
                out.append(f"| {c} | {why[:60]} | - | {now} | n/a |")
                continue
            ok = (t["seconds"] is not None
                  and t["info"]["median"] <= b["median"] * (1 + 1e-9) + 1e-15)
            out.append(f"| {c} | {b.get('chosen')}, {b['median']:.4g} | "
                       f"{_fmt_t(b.get('seconds') or float('nan'))} | {now} | "
                       f"{'met' if ok else 'NOT met'} |")
    out.append("")
    out += ["### User-path targets", "", "| target | measured | verdict |",
            "| --- | --- | --- |"]

    def ratio(case: str, step: str) -> float | None:
        a = by.get((case, step), {}).get("seconds")
        b = by.get((case, "cpd"), {}).get("seconds")
        return None if not a or not b else a / b

    for case in ("8x8", "32x32"):
        r = ratio(case, "decouple+summary")
        out.append(f"| {case}: decouple + summary() <= 1.5x cpd | "
                   f"{'-' if r is None else f'{r:.2f}x'} | "
                   f"{'n/a' if r is None else ('met' if r <= 1.5 else 'NOT met')} |")
    for case in ("8x8", "16x16", "32x32"):
        r = ratio(case, "robust")
        out.append(f"| {case}: robust_decouple <= 20x cpd | {'-' if r is None else f'{r:.1f}x'} "
                   f"| {'n/a' if r is None else ('met' if r <= 20 else 'NOT met')} |")
    t64 = by.get(("64x64", "robust"))
    if t64 is not None and t64["seconds"] is not None:
        x_mb = 64 * 64 * 2 * 10_000 * 8 / 2**20
        peak = t64["peak_mb"]
        ok = t64["seconds"] < 600 and (peak is None or peak <= 3 * x_mb)
        out.append(f"| 64x64: robust_decouple < 10 min, peak <= 3x the stacked tensor | "
                   f"{_fmt_t(t64['seconds'])} s, peak "
                   f"{'-' if peak is None else f'{peak / x_mb:.2f}x'} | "
                   f"{'met' if ok else 'NOT met'} |")
    elif t64 is not None:
        out.append(f"| 64x64: robust_decouple < 10 min | {t64['error'][:60]} | NOT met |")
    peer = by.get(("paper", "peer"))
    dec = by.get(("paper", "decouple"))
    if peer and dec and peer["seconds"] is not None and dec["seconds"]:
        r = peer["info"]["best_seconds"] / dec["seconds"]
        out.append(f"| paper: decouple >= 10x faster than TensorLy's best pipeline | {r:.1f}x "
                   f"| {'met' if r >= 10 else 'NOT met'} |")
    else:
        why = peer["error"][:60] if peer else "not run"
        out.append(f"| paper: decouple >= 10x faster than TensorLy's best pipeline | {why} "
                   "| n/a |")
    return out
