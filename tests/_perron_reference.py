"""The Perron-vector iteration of ``frfdecouple._linalg`` as it was at 5bc8a42, kept verbatim
as the test oracle of the faster one (``tests/test_perron_vectors_identity.py`` checks that
the two agree bit for bit). Not used by the library.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from frfdecouple._linalg import (
    _NODA_BELOW,
    _SUPPORT_CUT,
    PERRON_MAX_ITER,
    PERRON_RTOL,
    _checked_nonnegative_stack,
    _perron_fallback,
)


def perron_vectors_reference(A: Any, *, rtol: float = PERRON_RTOL,
                             max_iter: int = PERRON_MAX_ITER,
                             start: tuple[Any, Any] | None = None
                             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``perron_vectors`` of 5bc8a42 (the docstring is there)."""
    A = _checked_nonnegative_stack(A, rtol, max_iter)
    batch = A.shape[:-2]
    n = A.shape[-1]
    M = A.reshape(-1, n, n)
    N = M.shape[0]
    if start is None:
        x = np.ones((2 * N, n))
    else:
        if len(start) != 2:
            raise ValueError(f"start must be a pair (u, v) of arrays {batch + (n,)}")
        u0, v0 = (np.asarray(s, dtype=float) for s in start)
        for nm, s in (("u", u0), ("v", v0)):
            if s.shape != batch + (n,) or not np.all(np.isfinite(s)) or (s.size and s.min() < 0):
                raise ValueError(f"start {nm} must be a finite nonnegative array of shape "
                                 f"{batch + (n,)}, got shape {s.shape}")
        x = np.concatenate([u0.reshape(N, n), v0.reshape(N, n)])
        top = np.max(x, axis=1, keepdims=True) if x.size else np.ones((0, 1))
        x = np.where(top > 0, x / np.where(top > 0, top, 1.0), 1.0)
        np.maximum(x, 1e-150, out=x)
    if N == 0:
        return np.zeros(batch), np.zeros(batch + (n,)), np.zeros(batch + (n,))
    # scaled by an exact power of two near the largest entry (as perron_root)
    _, expo = np.frexp(M.max(axis=(1, 2)))
    unit = np.ldexp(1.0, np.clip(expo, -1021, 1023))
    M = M / unit[:, None, None]
    S = np.concatenate([M, np.swapaxes(M, 1, 2)])  # right problems, then left ones
    vec = x.copy()
    open_ = np.ones(2 * N, dtype=bool)  # over the whole stack
    live = np.ones(2 * N, dtype=bool)  # over the working stack Sa
    active = np.arange(2 * N)
    Sa = S
    eye = np.eye(n)
    noda_below = _NODA_BELOW if start is None else np.inf  # a start is taken as near
    for _ in range(max_iter):
        Ax = np.matmul(Sa, x[:, :, None])[:, :, 0]
        # the residual of the best multiple of x (theta = x^T A x / x^T x), normwise
        theta = np.einsum("ij,ij->i", x, Ax) / np.einsum("ij,ij->i", x, x)
        res = np.max(np.abs(Ax - theta[:, None] * x), axis=1)
        done = (res <= rtol * theta) & live
        if done.any():
            vec[active[done]] = x[done]
            open_[active[done]] = False
            live &= ~done
            if not live.any():
                break
            if live.sum() <= 0.5 * live.size:  # compact: copying the stack pays now
                active, Sa, x, Ax = active[live], Sa[live], x[live], Ax[live]
                live = np.ones(active.size, dtype=bool)
        ratio = Ax / x
        upper = np.max(ratio, axis=1)
        lower = np.min(ratio, axis=1)
        # shifted power step x <- (A / s + I) x (s the midpoint of the bounds: cheap, and
        # convergent on periodic matrices); within 10 % of the root (from a given start:
        # from the first step), a Noda step x <- (s I - A)^-1 x with s = upper >= rho
        # instead: the inverse is nonnegative (Neumann series), so x stays positive, and
        # the convergence is quadratic. Where the solve fails (s equal to rho in floating
        # point) the power step stands.
        near = (upper - lower <= noda_below * upper) & live
        if not near.all():
            shift = np.maximum(0.5 * (upper + lower), np.finfo(float).tiny)
            x = np.where(near[:, None], x, Ax / shift[:, None] + x)
        if near.any():
            with np.errstate(all="ignore"):
                try:
                    y = np.linalg.solve(upper[near, None, None] * eye - Sa[near],
                                        x[near, :, None])[:, :, 0]
                except np.linalg.LinAlgError:
                    y = np.full((int(near.sum()), n), np.nan)
            y = np.abs(y)
            top = np.max(y, axis=1)
            good = np.isfinite(top) & (top > 0)
            if not good.all():  # the power step instead
                xn = x[near]
                sh = np.maximum(0.5 * (upper[near] + lower[near]), np.finfo(float).tiny)
                y[~good] = Ax[near][~good] / sh[~good, None] + xn[~good]
            x[near] = y
        x /= np.max(x, axis=1, keepdims=True)
        np.maximum(x, 1e-150, out=x)
    # rigorous Collatz-Wielandt bounds of the returned vectors (the lower one on the support
    # of the entries above 1e-8 of the largest: it closes on reducible matrices)
    V = np.maximum(vec, 1e-150)
    AV = np.matmul(S, V[:, :, None])[:, :, 0]
    up_all = np.max(AV / V, axis=1)
    keep = V >= _SUPPORT_CUT * np.max(V, axis=1, keepdims=True)
    Vs = np.where(keep, V, 0.0)
    AVs = np.matmul(S, Vs[:, :, None])[:, :, 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        lo_all = np.min(np.where(keep, AVs / np.where(keep, Vs, 1.0), np.inf), axis=1)
    lo = np.maximum(lo_all[:N], lo_all[N:])
    up = np.minimum(up_all[:N], up_all[N:])
    u, v = vec[:N], vec[N:]
    # the quotient v^T A u / v^T u: second-order accurate in the vectors' error, kept inside
    # the bounds (the midpoint where v^T u vanishes: a root that is not simple)
    vu = np.sum(v * u, axis=1)
    vAu = np.sum(v * np.matmul(M, u[:, :, None])[:, :, 0], axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        quo = np.where(vu > 0, vAu / np.where(vu > 0, vu, 1.0), 0.5 * (lo + up))
    rho = np.clip(quo, lo, up)
    late = open_[:N] | open_[N:]
    if late.any():
        rho[late], u[late], v[late] = _perron_fallback(M[late])
    return ((rho * unit).reshape(batch), u.reshape(batch + (n,)), v.reshape(batch + (n,)))

