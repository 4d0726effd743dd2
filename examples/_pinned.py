"""Pinned numerics of the generated pages, so that every x86-64 machine writes the same bits.

The validation pages end in robust searches whose refinement is a capped L-BFGS, and some of
their plants have several equally good optima (block plants under a diagonal model, nearly
equal candidates): the pages' last digits, and on the block page which channels merge,
follow the last bits of the BLAS kernels and of numpy's SIMD loops. Those differ between
CPUs: OpenBLAS picks SkylakeX kernels on an AVX-512 Intel and Haswell ones on an AVX2 AMD,
numpy dispatches its X86_V4 (AVX-512) or X86_V3 (AVX2) loops, and BLAS threads split some
reductions. Regenerated unpinned on an AMD EPYC, the pages committed from an Intel Xeon
differed in 18 lines (for example a refined median 0.0204 against 0.0205, and 3.07 against
3.01 on the block page).

So the page scripts run under one fixed set, :data:`PINNED_ENV`: OpenBLAS's Haswell kernels
on one thread, and numpy's loops up to X86_V3. Every x86-64 machine with AVX2 and FMA runs
those the same way; :func:`unreproducible` says why another machine cannot (then the drift
tests compare nothing and say so). The environment must be set before numpy is first
imported, so a script calls :func:`pin` at its top, before its imports, when run as a
program, and the drift tests run the scripts in a child process that has it
(``tests/_pages.py``).

Not pinned: the versions of numpy, SciPy and OpenBLAS (the project's dependency ranges).
"""

from __future__ import annotations

import os
import platform
import subprocess
import sys

#: The environment of a page run: OpenBLAS kernels and threads, numpy's dispatch ceiling.
PINNED_ENV = {
    "OPENBLAS_CORETYPE": "Haswell",
    "OPENBLAS_NUM_THREADS": "1",
    "OMP_NUM_THREADS": "1",
    "NPY_DISABLE_CPU_FEATURES": "X86_V4 AVX512_ICL AVX512_SPR",
}

#: The sentence every page ends with.
NOTE = ("*Numerics: generated with OpenBLAS's Haswell kernels on one thread and numpy's SIMD "
        "loops up to X86_V3, pinned by `examples/_pinned.py`, so any x86-64 machine with AVX2 "
        "and FMA regenerates this page bit for bit; unpinned, the last digits of the refined "
        "searches follow the CPU's own kernels.*")


def pinned() -> bool:
    """Whether this process runs under :data:`PINNED_ENV`."""
    return all(os.environ.get(k) == v for k, v in PINNED_ENV.items())


def pin() -> None:
    """Rerun this script under :data:`PINNED_ENV` unless it already runs so; then exit.

    Call it first, before numpy is imported, from a script run as a program.
    """
    if pinned():
        return
    env = {**os.environ, **PINNED_ENV}
    sys.exit(subprocess.call([sys.executable, *sys.argv], env=env))


def unreproducible() -> str | None:
    """Why this machine cannot reproduce the committed pages bit for bit, or ``None``.

    Needs an x86-64 CPU with AVX2 and FMA (numpy's X86_V3 loops, OpenBLAS's Haswell
    kernels) and numpy linked to OpenBLAS (whose kernels :data:`PINNED_ENV` selects).
    """
    machine = platform.machine().lower()
    if machine not in ("x86_64", "amd64"):
        return f"the pages are pinned to x86-64 numerics; this machine is {machine}"
    from numpy._core._multiarray_umath import __cpu_features__

    missing = [f for f in ("AVX2", "FMA3") if not __cpu_features__.get(f)]
    if missing:
        return f"the pinned numerics need AVX2 and FMA; this CPU lacks {', '.join(missing)}"
    from threadpoolctl import threadpool_info

    apis = {d.get("internal_api") for d in threadpool_info() if d.get("user_api") == "blas"}
    if apis != {"openblas"}:
        return f"the pinned numerics need numpy on OpenBLAS; its BLAS is {sorted(apis)}"
    return None


def check() -> None:
    """Raise ``RuntimeError`` unless this process runs the pinned numerics (call after numpy)."""
    from numpy._core._multiarray_umath import __cpu_features__
    from threadpoolctl import threadpool_info

    if not pinned():
        raise RuntimeError("not run under examples/_pinned.PINNED_ENV")
    if __cpu_features__.get("X86_V4"):
        raise RuntimeError("numpy still dispatches its X86_V4 loops")
    for d in threadpool_info():
        if d.get("internal_api") == "openblas" and d.get("architecture") != "Haswell":
            raise RuntimeError(f"OpenBLAS runs {d.get('architecture')} kernels, not Haswell")
