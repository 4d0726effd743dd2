"""The solvers compared: ours (frfdecouple.cpd) and the peers, behind one interface.

Each solver is a :class:`Solver` with ``available()`` (None when importable,
else the reason), ``prepare(X)`` (untimed conversion to the solver's own
tensor type) and ``run(prepared, rank, cap_seconds, max_iter)`` returning an
:class:`Outcome`. Peers with an iteration callback (TensorLy) check the time
cap between iterations and return what they have; the others are stopped by
the harness killing the worker process at the cap.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

#: Relative tolerance handed to every solver that takes one.
TOL = 1e-12


@dataclass
class Outcome:
    """What one run returned: factors, iterations and why it stopped."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    n_iter: int | None
    status: str  # "converged", "iteration cap", "time cap", "stopped"


@dataclass(frozen=True)
class Solver:
    name: str
    label: str
    settings: str
    available: Callable[[], str | None]
    prepare: Callable[[np.ndarray], Any]
    run: Callable[[Any, int, float, int], Outcome]
    peer: bool = True


def _importable(module: str) -> Callable[[], str | None]:
    def check() -> str | None:
        try:
            __import__(module)
        except Exception as exc:  # noqa: BLE001 - any import failure means "not installed"
            return f"not installed ({type(exc).__name__}: {exc})".splitlines()[0][:120]
        return None
    return check


def _identity(X: np.ndarray) -> np.ndarray:
    return X


# -- ours ---------------------------------------------------------------------
def _ours(method: str) -> Callable[[Any, int, float, int], Outcome]:
    def run(X: np.ndarray, rank: int, cap: float, max_iter: int) -> Outcome:
        import frfdecouple

        kwargs: dict[str, Any] = {"method": method}
        if method == "als":
            kwargs["max_iter"] = max_iter
        res = frfdecouple.cpd(X, rank, **kwargs)
        A, B, C = res.factors
        status = "converged" if res.converged else "iteration cap"
        return Outcome(A, B, C, int(res.n_iter), status)
    return run


# -- TensorLy -----------------------------------------------------------------
def _tensorly(linesearch: bool) -> Callable[[Any, int, float, int], Outcome]:
    def run(X: np.ndarray, rank: int, cap: float, max_iter: int) -> Outcome:
        from tensorly.decomposition import parafac

        t0 = time.perf_counter()
        state = {"calls": 0, "capped": False}

        def callback(cp: Any, err: float) -> bool:
            state["calls"] += 1
            if time.perf_counter() - t0 > cap:
                state["capped"] = True
                return True
            return False

        cp = parafac(X, rank, n_iter_max=max_iter, init="svd", tol=TOL,
                     linesearch=linesearch, callback=callback)
        w = np.asarray(cp.weights)
        A, B, C = (np.asarray(f) for f in cp.factors)
        n_iter = state["calls"] - 1  # the first call is before the first iteration
        if state["capped"]:
            status = "time cap"
        elif n_iter >= max_iter:
            status = "iteration cap"
        else:
            status = "converged"
        return Outcome(A, B, C * w, n_iter, status)
    return run


# -- pyttb --------------------------------------------------------------------
def _pyttb_prepare(X: np.ndarray) -> Any:
    import pyttb

    return pyttb.tensor(X)


def _pyttb_run(T: Any, rank: int, cap: float, max_iter: int) -> Outcome:
    import pyttb

    M, _, out = pyttb.cp_als(T, rank, stoptol=TOL, maxiters=max_iter, init="nvecs", printitn=0)
    A, B, C = (np.asarray(f) for f in M.factor_matrices)
    # out["iters"] is the 0-based index of the last iteration
    n_iter = int(out["iters"]) + 1 if isinstance(out, dict) and "iters" in out else None
    status = "iteration cap" if n_iter is not None and n_iter >= max_iter else "converged"
    return Outcome(A, B, C * np.asarray(M.weights), n_iter, status)


# -- pytensorlab --------------------------------------------------------------
def _pytensorlab_run(X: np.ndarray, rank: int, cap: float, max_iter: int) -> Outcome:
    import pytensorlab

    U, info = pytensorlab.cpd(X, rank, print_steps=False)
    A, B, C = (np.asarray(f) for f in U.factors)
    n_iter = 0
    status = "converged"
    for part in ("optimization_info", "refinement_info"):
        log = getattr(getattr(info, part, None), "log", None)
        if log is None:
            continue
        n_iter += int(getattr(log, "niterations", 0))
        reason = getattr(log, "reason_termination", None)
        if reason is not None and "iteration" in type(reason).__name__.lower():
            status = "iteration cap"
    return Outcome(A, B, C, n_iter, status)


def all_solvers() -> list[Solver]:
    """Ours first, then the peers, in table order."""
    return [
        Solver("ours-gn", "frfdecouple cpd (gn)", 'cpd(X, r) defaults: method="gn", '
               'init="gevd", max_iter=500, tol=1e-12', _importable("frfdecouple"), _identity,
               _ours("gn"), peer=False),
        Solver("ours-als", "frfdecouple cpd (als)", 'cpd(X, r, method="als", '
               "max_iter=ITER_CAP), tol=1e-12; starts from the same GEVD initialisation as gn "
               "(TensorLy and pyttb start from SVD-based ones)", _importable("frfdecouple"),
               _identity, _ours("als"), peer=False),
        Solver("tensorly-als", "TensorLy parafac", "parafac(init='svd', n_iter_max=ITER_CAP, "
               f"tol={TOL:g}), time cap checked between iterations (callback)",
               _importable("tensorly"), _identity, _tensorly(False)),
        Solver("tensorly-ls", "TensorLy parafac + line search", "as above with linesearch=True",
               _importable("tensorly"), _identity, _tensorly(True)),
        Solver("pyttb", "pyttb cp_als", f"cp_als(init='nvecs', maxiters=ITER_CAP, stoptol={TOL:g})"
               "; pyttb.tensor conversion untimed; stopped by killing at the time cap",
               _importable("pyttb"), _pyttb_prepare, _pyttb_run),
        Solver("pytensorlab", "pytensorlab cpd", "cpd(X, r, print_steps=False), its defaults "
               "(compression, GEVD init, cpd_nls max 200 iterations, refinement); stopped by "
               "killing at the time cap. Academic non-commercial licence: never a dependency",
               _importable("pytensorlab"), _identity, _pytensorlab_run),
    ]
