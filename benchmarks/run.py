"""Benchmark frfdecouple's CPD against TensorLy, pyttb and pytensorlab; write BENCHMARKS.md.

Usage (``make bench`` runs the first line)::

    python benchmarks/run.py --output BENCHMARKS.md
    python benchmarks/run.py --smoke --output /tmp/b/BENCHMARKS.md   # seconds
    python benchmarks/run.py --cases paper,swamp --solvers ours-gn,tensorly-ls --repeats 1

The figures go to ``benchmarks/figures/`` next to the output file (``--figures``
overrides) and the raw runs to ``results.json`` beside the figures folder.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import shlex
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
if str(HERE) not in sys.path:
    sys.path.insert(0, str(HERE))


def _blas_threads_from_argv(argv: list[str]) -> str | None:
    """``--blas-threads N`` must act before numpy is imported (BLAS reads it at load)."""
    for i, a in enumerate(argv):
        if a == "--blas-threads" and i + 1 < len(argv):
            return argv[i + 1]
        if a.startswith("--blas-threads="):
            return a.split("=", 1)[1]
    return None


_threads = _blas_threads_from_argv(sys.argv[1:])
if _threads is not None and _threads.isdigit() and int(_threads) > 0:
    for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[_var] = _threads

import cases as _cases  # noqa: E402
import harness  # noqa: E402
import report  # noqa: E402
import solvers as _solvers  # noqa: E402
import userpath  # noqa: E402


def _log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--output", type=Path, default=Path("BENCHMARKS.md"),
                   help="markdown file to write (default BENCHMARKS.md)")
    p.add_argument("--figures", type=Path, default=None,
                   help="folder for the PNG plots (default: benchmarks/figures next to --output)")
    p.add_argument("--smoke", action="store_true", help="tiny sizes, one repeat: seconds")
    p.add_argument("--cases", default=None,
                   help="comma-separated case names or groups (named, n, nfreq)")
    p.add_argument("--solvers", default=None, help="comma-separated solver names")
    p.add_argument("--repeats", type=int, default=None, help="override every case's repeats")
    p.add_argument("--cap-seconds", type=float, default=None,
                   help="override every case's time cap per run (seconds)")
    p.add_argument("--iter-cap", type=int, default=None,
                   help="iteration cap for the solvers that take one (default 2000; smoke 50)")
    p.add_argument("--blas-threads", type=int, default=None,
                   help="BLAS threads for every solver (sets OPENBLAS/OMP/MKL_NUM_THREADS "
                        "before numpy loads; default: the BLAS default)")
    p.add_argument("--peer-path", action="append", default=[],
                   help="extra import path (appended to sys.path), e.g. a pytensorlab "
                        "installed with pip --target outside the venv")
    args = p.parse_args(argv)
    if args.repeats is not None and args.repeats < 1:
        p.error(f"--repeats must be >= 1, got {args.repeats}")
    if args.cap_seconds is not None and args.cap_seconds <= 0:
        p.error(f"--cap-seconds must be > 0, got {args.cap_seconds}")
    if args.blas_threads is not None and args.blas_threads < 1:
        p.error(f"--blas-threads must be >= 1, got {args.blas_threads}")
    if args.iter_cap is not None and args.iter_cap < 1:
        p.error(f"--iter-cap must be >= 1, got {args.iter_cap}")
    return args


#: The ``--cases`` group that selects the user-path section (run by default).
USER_GROUP = "user"


def select_cases(all_cases: list[_cases.Case], spec: str | None) -> list[_cases.Case]:
    if not spec:
        return all_cases
    wanted = [w.strip() for w in spec.split(",") if w.strip()]
    names = {c.name for c in all_cases}
    groups = {c.group for c in all_cases} | {USER_GROUP}
    bad = [w for w in wanted if w not in names and w not in groups]
    if bad:
        raise SystemExit(f"error: unknown case(s) {bad}; known: {sorted(names)} "
                         f"and groups {sorted(groups)}")
    return [c for c in all_cases if c.name in wanted or c.group in wanted]


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    for extra in args.peer_path:
        sys.path.append(str(Path(extra).resolve()))
    report._git_commit()  # the commit measured, before this run writes its outputs
    t_start = time.perf_counter()
    load_start = os.getloadavg()
    iter_cap = args.iter_cap or (50 if args.smoke else 2000)
    cases = select_cases(_cases.all_cases(smoke=args.smoke), args.cases)
    overrides = []
    if args.repeats is not None:
        cases = [dataclasses.replace(c, repeats=args.repeats, budget=float("inf")) for c in cases]
        overrides.append(f"`--repeats {args.repeats}` (budget lifted)")
    if args.cap_seconds is not None:
        cases = [dataclasses.replace(c, cap=args.cap_seconds) for c in cases]
        overrides.append(f"`--cap-seconds {args.cap_seconds:g}`")
    solvers = _solvers.all_solvers()
    if args.solvers:
        wanted = [w.strip() for w in args.solvers.split(",") if w.strip()]
        known = {s.name for s in solvers}
        bad = [w for w in wanted if w not in known]
        if bad:
            raise SystemExit(f"error: unknown solver(s) {bad}; known: {sorted(known)}")
        solvers = [s for s in solvers if s.name in wanted]
    # Import the peers once here, so the forked workers inherit them.
    for s in solvers:
        why = s.available()
        _log(f"{s.name:13s} {'ok' if why is None else why}")

    results: dict[tuple[str, str], harness.Measurement] = {}
    one_pass: dict[str, float] = {}
    sizes: dict[str, int] = {}
    for c in cases:
        t = time.perf_counter()
        built = c.build()
        sizes[c.name] = built.X.nbytes
        one_pass[c.name] = harness.one_pass_seconds(built.X)
        _log(f"case {c.name}: X {built.X.shape} ({built.X.nbytes / 1e6:.1f} MB) built in "
             f"{time.perf_counter() - t:.1f} s; one pass {one_pass[c.name]:.2e} s")
        for s in solvers:
            if c.solvers is not None and s.name not in c.solvers:
                continue
            results[(s.name, c.name)] = harness.measure(
                s, c.name, built, repeats=c.repeats, cap=c.cap, budget=c.budget,
                max_iter=iter_cap, log=_log)
        del built

    user = None
    if not args.cases or USER_GROUP in [w.strip() for w in args.cases.split(",")]:
        _log("user path: decouple, robust_decouple, CLI, estimate_frf, report")
        user = userpath.run_user_path(args.smoke, _log)

    output = args.output.resolve()
    output.parent.mkdir(parents=True, exist_ok=True)
    fig_dir = (args.figures or (output.parent / "benchmarks" / "figures")).resolve()
    figures = {}
    for group, var, fname in (("n", "n", "time_vs_n.png"),
                              ("nfreq", "n_freq", "time_vs_nfreq.png")):
        sub = [c for c in cases if c.group == group]
        p = report.plot_series(fig_dir / fname, sub, solvers, results, one_pass, var)
        if p is not None:
            figures[group] = p
    command = "python benchmarks/run.py " + " ".join(
        shlex.quote(a) for a in (sys.argv[1:] if argv is None else argv))
    report.write_markdown(output, cases=cases, solvers=solvers, results=results,
                          one_pass=one_pass, sizes=sizes, figures=figures, smoke=args.smoke,
                          iter_cap=iter_cap, command=command,
                          wall=time.perf_counter() - t_start, overrides="; ".join(overrides),
                          load=(load_start, os.getloadavg()), user=user)
    raw = {
        "cases": [{"name": c.name, "title": c.title, "n": c.n, "n_freq": c.n_freq,
                   "noise": c.noise, "group": c.group, "repeats": c.repeats,
                   "budget": c.budget, "cap": c.cap,
                   "one_pass_s": one_pass.get(c.name), "x_bytes": sizes.get(c.name)}
                  for c in cases],
        "measurements": [{"solver": m.solver, "case": m.case, "unavailable": m.unavailable,
                          "runs": [dataclasses.asdict(r) for r in m.runs]}
                         for m in results.values()],
        "user_path": user,
        "iter_cap": iter_cap,
        "smoke": args.smoke,
    }
    fig_dir.parent.mkdir(parents=True, exist_ok=True)
    (fig_dir.parent / "results.json").write_text(json.dumps(raw, indent=1))
    _log(f"wrote {output} and {fig_dir} in {time.perf_counter() - t_start:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
