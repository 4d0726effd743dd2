"""Benchmark cases: planted ground truth, stacked real tensors, run budgets.

Every case is built from ``frfdecouple.examples`` (``paper_example``,
``planted_system``, ``swamp_system``), so the tests and the benchmarks share
one definition of each system. The tensor every solver sees is
``X = concat(Re H, Im H)`` along the frequency axis, shape
``(n_out, n_in, 2 n_freq)``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from frfdecouple.examples import modal_system, paper_example, planted_system, swamp_system
from frfdecouple.preprocessing._weighting import stack_real_imag


@dataclass(frozen=True)
class Built:
    """A built case: the tensor, the rank and the planted factors (A = Ty, B = Tu^T)."""

    X: np.ndarray
    rank: int
    A: np.ndarray
    B: np.ndarray


@dataclass(frozen=True)
class Case:
    """One benchmark case.

    ``repeats`` is the wanted number of timed runs per solver; ``budget`` the
    seconds after which no further repeat of one solver is started (a run that
    hits the time cap is never repeated); ``cap`` the time cap of one run;
    ``solvers`` the names of the solvers run on it (``None``: every solver).
    """

    name: str
    title: str
    group: str  # "named", "n", "nfreq"
    n: int
    n_freq: int
    noise: float
    build_fn: Callable[[], Built] = field(repr=False)
    repeats: int = 3
    budget: float = 60.0
    cap: float = 300.0
    solvers: tuple[str, ...] | None = None

    def build(self) -> Built:
        return self.build_fn()


def _paper(n_freq: int) -> Callable[[], Built]:
    def build() -> Built:
        ex = paper_example(n_freq=n_freq)
        X = np.ascontiguousarray(stack_real_imag(ex.frf.H))
        return Built(X, 2, np.array(ex.Ty), np.array(ex.Tu).T)
    return build


def _planted(n: int, n_freq: int, noise: float, cond: float = 3.0,
             seed: int = 0) -> Callable[[], Built]:
    def build() -> Built:
        p = planted_system(n, n, n_freq, noise=noise, cond=cond, seed=seed)
        X = np.ascontiguousarray(stack_real_imag(p.frf.H))
        return Built(X, n, np.array(p.Ty), np.array(p.Tu).T)
    return build


def _swamp(n: int, n_freq: int) -> Callable[[], Built]:
    def build() -> Built:
        p = swamp_system(n, n_freq)
        X = np.ascontiguousarray(stack_real_imag(p.frf.H))
        return Built(X, n, np.array(p.Ty), np.array(p.Tu).T)
    return build


def _modal(n: int, n_freq: int, seed: int = 0, **kwargs: object) -> Callable[[], Built]:
    def build() -> Built:
        p = modal_system(n, n_freq, seed=seed, **kwargs)  # type: ignore[arg-type]
        X = np.ascontiguousarray(stack_real_imag(p.frf.H))
        return Built(X, n, np.array(p.Ty), np.array(p.Tu).T)
    return build


#: The harder plants (issue 12): ``modal_system`` variants, ours only (the peers' times on
#: 32x32 x 10^4 are in the named 32x32 case).
HARD: tuple[tuple[str, str, dict[str, Any]], ...] = (
    ("modal", "velocity sensors, modes over two decades (2-200 Hz), log grid", {}),
    ("grid", "as modal, on an irregular grid (sorted uniform draws in Hz)", {"grid": "random"}),
    ("weak", "as modal, one channel excited 100x weaker", {"weak": 0.01}),
)


def _hard_cases(n: int, n_freq: int, smoke: bool) -> list[Case]:
    out = []
    for key, what, kwargs in HARD:
        title = f"{n}x{n}, {n_freq} frequencies, {what}, noise 1e-3, cond 10"
        if smoke:
            out.append(Case(f"hard-{key}", title + " (smoke stand-in for 32x32)", "hard", n,
                            n_freq, 1e-3, _modal(n, n_freq, **kwargs), repeats=1, budget=2.0,
                            cap=5.0, solvers=("ours-gn",)))
        else:
            out.append(Case(f"hard-{key}", title, "hard", n, n_freq, 1e-3,
                            _modal(n, n_freq, **kwargs), repeats=3, budget=60.0, cap=300.0,
                            solvers=("ours-gn",)))
    return out


def all_cases(smoke: bool = False) -> list[Case]:
    """The case list of the full benchmark, or tiny versions of it (``smoke``)."""
    if smoke:
        cases = [
            Case("paper", "published 2x2 example, 100 frequencies, exact", "named", 2, 100, 0.0,
                 _paper(100), repeats=1, budget=2.0, cap=5.0),
            Case("8x8", "4x4, 100 frequencies, noise 1e-3 (smoke stand-in for 8x8)", "named",
                 4, 100, 1e-3, _planted(4, 100, 1e-3), repeats=1, budget=2.0, cap=5.0),
            Case("swamp", "3x3 swamp, 60 frequencies, modes 1 % apart, noise 1e-3", "named",
                 3, 60, 1e-3, _swamp(3, 60), repeats=1, budget=2.0, cap=5.0),
            Case("32x32", "5x5, 200 frequencies, noise 1e-3 (smoke stand-in for 32x32)", "named",
                 5, 200, 1e-3, _planted(5, 200, 1e-3), repeats=1, budget=2.0, cap=5.0),
        ]
        cases += [Case(f"n{n}", f"{n}x{n}, 100 frequencies, noise 1e-3", "n", n, 100, 1e-3,
                       _planted(n, 100, 1e-3), repeats=1, budget=2.0, cap=5.0) for n in (2, 3)]
        cases += [Case(f"f{f}", f"3x3, {f} frequencies, noise 1e-3", "nfreq", 3, f, 1e-3,
                       _planted(3, f, 1e-3), repeats=1, budget=2.0, cap=5.0) for f in (50, 100)]
        return cases + _hard_cases(5, 200, smoke=True)
    cases = [
        Case("paper", "published 2x2 example, 4000 frequencies, exact", "named", 2, 4000, 0.0,
             _paper(4000), repeats=5, budget=30.0),
        Case("8x8", "8x8, 2000 frequencies, noise 1e-3, cond 3", "named", 8, 2000, 1e-3,
             _planted(8, 2000, 1e-3), repeats=5, budget=30.0),
        Case("swamp", "6x6 swamp, 400 frequencies, SISO modes 1 % apart, noise 1e-3",
             "named", 6, 400, 1e-3, _swamp(6, 400), repeats=5, budget=30.0),
        Case("32x32", "32x32, 10^4 frequencies, noise 1e-3, cond 10", "named", 32, 10_000,
             1e-3, _planted(32, 10_000, 1e-3, cond=10.0), repeats=3, budget=60.0, cap=300.0),
    ]
    for n in (2, 4, 8, 16, 32, 64):
        cases.append(Case(f"n{n}", f"{n}x{n}, 2000 frequencies, noise 1e-3, cond 3", "n", n,
                          2000, 1e-3, _planted(n, 2000, 1e-3), repeats=3, budget=30.0,
                          cap=60.0))
    for f in (1_000, 10_000, 100_000, 1_000_000):
        title = f"8x8, {f:.0e} frequencies, noise 1e-3, cond 3".replace("e+0", "e")
        cases.append(Case(f"f{f}", title,
                          "nfreq", 8, f, 1e-3, _planted(8, f, 1e-3),
                          repeats=3 if f <= 100_000 else 1, budget=30.0, cap=60.0))
    return cases + _hard_cases(32, 10_000, smoke=False)
