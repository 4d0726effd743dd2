"""Batched small-matrix linear algebra: Perron roots and inverses of stacks of matrices.

Generic kernels on arrays of shape ``(..., n, n)``: every operation is one
vectorised call over the whole stack (no Python loop over the matrices), so a
stack of ``10^4`` frequency slices costs a few passes over the data. Nothing
here knows what the matrices mean.
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["perron_root", "perron_bounds", "inverse_stack", "relative_gain_stack", "PERRON_RTOL"]

#: Default relative tolerance of :func:`perron_root`: the returned value is within
#: ``PERRON_RTOL / 2`` times the Perron root of the exact one (Collatz-Wielandt bounds).
PERRON_RTOL = 1e-12

#: Power iterations after which the matrices whose bounds have not met the tolerance
#: (reducible matrices with a defective Perron root, or nearly equal dominant moduli) are
#: handed to ``np.linalg.eigvals``.
PERRON_MAX_ITER = 300

#: Entries of the iterate below this fraction of its largest are left out of the
#: support-restricted lower bound (rigorous for any support; it lets the bound close on
#: reducible matrices whose Perron vector has zeros).
_SUPPORT_CUT = 1e-8

#: Relative gap of the bounds below which a matrix takes Noda steps (shifted inverse
#: iteration, quadratically convergent) instead of power steps.
_NODA_BELOW = 0.1


def _check_square_stack(A: np.ndarray, name: str) -> None:
    if A.ndim < 2 or A.shape[-1] != A.shape[-2]:
        raise ValueError(f"{name} must be a stack of square matrices (..., n, n), got shape "
                         f"{A.shape}")


def _checked_nonnegative_stack(A: Any, rtol: Any, max_iter: Any) -> np.ndarray:
    """``A`` as a float stack of square, finite, nonnegative matrices, with the Perron
    kernels' ``rtol`` and ``max_iter`` checked (the documented ``ValueError`` otherwise)."""
    A = np.asarray(A, dtype=float)
    _check_square_stack(A, "A")
    if A.shape[-1] == 0:  # (was numpy's "cannot reshape array of size 0 into shape (0,0)")
        raise ValueError(f"A must hold matrices of at least 1 x 1, got shape {A.shape}")
    if (isinstance(rtol, (bool, np.bool_))
            or not (isinstance(rtol, (int, float, np.integer, np.floating))
                    and 0.0 < rtol < 1.0)):
        raise ValueError(f"rtol must be a number in (0, 1), got {rtol!r}")
    if isinstance(max_iter, bool) or not isinstance(max_iter, (int, np.integer)) or max_iter < 1:
        raise ValueError(f"max_iter must be an integer >= 1, got {max_iter!r}")
    # two reductions decide the common case (NaN propagates through both); the messages
    # below keep their order: NaN or Inf first, then a negative entry
    if A.size and not (float(A.min()) >= 0.0 and np.isfinite(A.max())):
        if not np.all(np.isfinite(A)):
            raise ValueError("A must be finite, got NaN or Inf entries")
        raise ValueError(f"A must be nonnegative, got a smallest entry {float(A.min()):g}")
    return A


def _perron_small(A: np.ndarray) -> np.ndarray | None:
    """Closed forms for ``n <= 2`` (``None`` for larger ``n``)."""
    n = A.shape[-1]
    if n == 1:
        return np.array(A[..., 0, 0], dtype=float)
    if n == 2:
        a, b = A[..., 0, 0], A[..., 1, 1]
        half = 0.5 * (a - b)
        return 0.5 * (a + b) + np.sqrt(half * half + A[..., 0, 1] * A[..., 1, 0])
    return None


def perron_root(A: Any, *, rtol: float = PERRON_RTOL,
                max_iter: int = PERRON_MAX_ITER) -> np.ndarray:
    """Perron root (spectral radius) of each matrix of a stack of nonnegative matrices.

    Shifted power iteration ``x <- (A / s + I) x`` from the positive vector of ones, with
    ``s`` the current Collatz-Wielandt upper bound (the iteration on ``A + I`` of the
    reference, made independent of the scale of ``A``). The shift keeps the iteration
    convergent on periodic (cyclic) matrices, whose spectrum holds ``rho e^{2 pi i k / p}``
    (a 2x2 matrix with zero diagonal has ``+-sqrt(ab)``): for every eigenvalue
    ``lambda != rho`` of modulus at most ``rho``, ``|lambda + s| < rho + s``. Each step
    gives the rigorous bounds

    - ``max_i (A x)_i / x_i >= rho(A)`` (``x > 0``),
    - ``min_{i in S} (A x_S)_i / (x_S)_i <= rho(A)`` for ``x_S``, ``x`` restricted to any
      support ``S`` (the full one, and the entries above ``1e-8`` of the largest, which
      closes the bound on reducible matrices whose Perron vector has zeros),

    and a matrix is done when they agree to ``rtol`` relative; the midpoint is returned.
    Matrices still open after ``max_iter`` steps (a defective Perron root of a reducible
    matrix, or eigenvalues of nearly the Perron root's modulus) are finished by
    ``np.linalg.eigvals``. Sizes 1 and 2 use the closed form
    ``(a + d) / 2 + sqrt(((a - d) / 2)^2 + b c)``. A matrix whose positive off-diagonal
    entries reach below ``2^-500`` times its largest entry is first balanced by an exact
    diagonal similarity of powers of two (the same eigenvalues): scaled by its largest
    entry, its small entries would underflow, and the cycles they close with them.

    Parameters
    ----------
    A : array_like, shape (..., n, n)
        Real nonnegative finite matrices.
    rtol : float
        Relative tolerance of the result (``> 0``; default ``1e-12``): the bounds meet
        ``upper - lower <= rtol * upper``.
    max_iter : int
        Power iterations before the eigenvalue fallback (``>= 1``).

    Returns
    -------
    ndarray, shape (...)
        ``rho(A)`` for each matrix (0 for a nilpotent one such as a zero matrix).

    Raises
    ------
    ValueError
        When ``A`` is not a stack of square matrices, holds a negative, NaN or Inf entry,
        or ``rtol`` / ``max_iter`` are out of range.

    References
    ----------
    R. A. Horn and C. R. Johnson, *Matrix Analysis*, 2nd ed., Cambridge University Press
    2013, sections 8.1-8.5 (Collatz-Wielandt bounds, primitivity of ``A + I`` for
    irreducible ``A``, eigenvectors of reducible nonnegative matrices).
    L. Collatz, "Einschliessungssatz fuer die charakteristischen Zahlen von Matrizen",
    Math. Z. 48 (1942) 221-226.

    Examples
    --------
    >>> import numpy as np
    >>> perron_root(np.array([[0.0, 4.0], [1.0, 0.0]]))  # periodic: eigenvalues +-2
    array(2.)
    >>> A = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [8.0, 0.0, 0.0]])  # 3-cycle
    >>> float(np.round(perron_root(A), 12))
    2.0
    """
    A = _checked_nonnegative_stack(A, rtol, max_iter)
    top = A.max(axis=(-2, -1)) if A.size else np.zeros(A.shape[:-2])
    n = A.shape[-1]
    M, flat = A.reshape(-1, n, n), top.reshape(-1)
    wide = _wide_mask(M, flat)
    if wide is None:  # usually: every matrix as it is
        return _perron_root_stack(A, top, rtol, max_iter)
    # entries spanning more than 2^500 (a 3-cycle 1e200 * 1e-300 * 1e300 beside a 2-cycle
    # of product 1 had the root 0, its small entries lost to the scaling by the largest):
    # those matrices from an exact diagonal similarity by powers of two (the same
    # eigenvalues), the others as they are (each root depends on its own matrix only)
    out = np.empty(M.shape[0])
    if (~wide).any():
        out[~wide] = _perron_root_stack(np.ascontiguousarray(M[~wide]), flat[~wide], rtol,
                                        max_iter)
    B, s = _balanced(np.ascontiguousarray(M[wide]))
    out[wide] = np.ldexp(_perron_root_stack(B, B.max(axis=(1, 2)), rtol, max_iter), s)
    return out.reshape(top.shape)


def _balanced(E: np.ndarray, sweeps: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """``2^-s D E D^-1`` with ``D = diag(2^t)`` balancing the largest entries of each row
    and column (max-balancing by Gauss-Seidel sweeps on the exponents), and ``s``.

    The same eigenvalues times ``2^-s`` (an exact similarity: every entry is multiplied by
    a power of two), entries within a range that float64 represents whatever the units;
    ``s >= 0`` per matrix only keeps the largest entry below ``2^1000``. ``E`` ``(k, n, n)``
    nonnegative, finite; the exponents are whole numbers, found in the log domain (no
    overflow).
    """
    k, n, _ = E.shape
    idx = np.arange(n)
    with np.errstate(divide="ignore"):
        L = np.log2(E)  # -inf at the zeros
    L[:, idx, idx] = -np.inf  # the diagonal is not moved by D
    t = np.zeros((k, n))
    for _ in range(4 * n + 8 if sweeps is None else sweeps):
        moved = 0.0
        for i in range(n):
            r = np.max(L[:, i, :] - t, axis=1)  # row i's largest, less t_i
            c = np.max(L[:, :, i] + t, axis=1)  # column i's largest, plus t_i
            ok = np.isfinite(r) & np.isfinite(c)  # an empty row or column: t_i kept
            with np.errstate(invalid="ignore"):  # -inf - -inf where not ok
                new = np.where(ok, np.rint(0.5 * (c - r)), t[:, i])  # then equal, to 2^0.5
            moved = max(moved, float(np.max(np.abs(new - t[:, i]))))
            t[:, i] = new
        if moved <= 1.0:
            break
    shift = t[:, :, None] - t[:, None, :]  # entry (i, j) times 2^(t_i - t_j)
    with np.errstate(invalid="ignore"):  # -inf + finite: -inf at the zeros
        top = np.max(L + shift, axis=(1, 2))
    s = np.maximum(np.ceil(np.where(np.isfinite(top), top, 0.0)) - 1000.0, 0.0)
    with np.errstate(under="ignore"):
        B = np.ldexp(E, (shift - s[:, None, None]).astype(np.int64))
    return np.ascontiguousarray(B), s.astype(np.int64)


#: Spread (largest entry over the smallest positive off-diagonal one) of a matrix above which
#: :func:`perron_root` takes its root from a balanced copy (:func:`_balanced`): scaled by its
#: largest entry, such a matrix can lose its small entries below the float64 range, and with
#: them the cycles whose products decide the root.
_PERRON_WIDE = 2.0**500


def _wide_mask(M: np.ndarray, top: np.ndarray) -> np.ndarray | None:
    """Mask of the matrices of ``M`` ``(k, n, n)`` (nonnegative, finite, largest entries
    ``top``) whose positive off-diagonal entries reach below ``top / 2^500``, or ``None``
    when there are none (or ``n < 2``)."""
    n = M.shape[-1]
    if n < 2 or M.shape[0] == 0:
        return None
    off = M[:, ~np.eye(n, dtype=bool)]  # (k, n (n - 1)), a copy
    low = np.where(off > 0, off, np.inf).min(axis=1)
    with np.errstate(over="ignore"):
        wide = top > low * _PERRON_WIDE  # low inf (no positive entry): False
    return wide if wide.any() else None


def perron_root_unchecked(M: np.ndarray, top: np.ndarray, *, rtol: float = PERRON_RTOL,
                          max_iter: int = PERRON_MAX_ITER) -> np.ndarray:
    """:func:`perron_root` of a stack known nonnegative and finite, given the largest entry
    of each matrix: the same roots, bit for bit, without the checks' passes over the stack,
    for matrices whose positive off-diagonal entries span at most ``2^500`` (wider ones are
    not balanced here: the caller balances them, as ``interaction_bound`` does).

    An internal entry for callers that built the stack and have its maxima on the way (the
    interaction measures, which also read them to find the matrices with an infinite
    entry). ``M`` is a float64 array ``(..., n, n)`` with nonnegative finite entries (not
    checked), ``top`` the array ``M.max(axis=(-2, -1))`` (checked finite: a cheap test on
    one value per matrix); ``rtol`` and ``max_iter`` are not checked.
    """
    if top.size and not np.isfinite(top).all():
        raise ValueError("internal error: perron_root_unchecked needs finite matrices; "
                         "leave out those whose largest entry is not finite")
    return _perron_root_stack(M, top, rtol, max_iter)


def _perron_root_stack(A: np.ndarray, top: np.ndarray, rtol: float,
                       max_iter: int) -> np.ndarray:
    """The iteration of :func:`perron_root` on a checked float stack ``A`` with its
    per-matrix maxima ``top``."""
    batch = A.shape[:-2]
    # each matrix divided by an exact power of two near its largest entry: the products, and
    # the closed form's b c, neither under- nor overflow whatever the units (bit-identical
    # results, scaled back, for data in the normal range)
    _, expo = np.frexp(top)
    unit = np.ldexp(1.0, np.clip(expo, -1021, 1023))
    A = A / unit[..., None, None]
    small = _perron_small(A)
    if small is not None:
        return np.asarray(small * unit)
    n = A.shape[-1]
    M = A.reshape(-1, n, n)
    out = np.empty(M.shape[0])
    if M.shape[0] == 0:
        return out.reshape(batch)
    active = np.arange(M.shape[0])
    Ma = M
    x = np.ones((M.shape[0], n))
    live = np.ones(M.shape[0], dtype=bool)  # not yet done, within the working stack Ma
    eye = np.eye(n)
    tiny = np.finfo(float).tiny
    for _ in range(max_iter):
        Ax = np.matmul(Ma, x[:, :, None])[:, :, 0]
        ratio = Ax / x
        upper = ratio.max(axis=1)
        lower = ratio.min(axis=1)
        # every row of x has the largest entry exactly 1 (ones, then divided by its largest
        # below; a NaN row compares false either way): the cut needs no reduction
        keep = x >= _SUPPORT_CUT
        if not keep.all():  # the bound on the support of the large entries only
            cut = ~keep.all(axis=1)
            xs = np.where(keep[cut], x[cut], 0.0)
            Axs = np.matmul(Ma[cut], xs[:, :, None])[:, :, 0]
            with np.errstate(divide="ignore", invalid="ignore"):
                ratio = np.where(keep[cut], Axs / np.where(keep[cut], xs, 1.0), np.inf)
            lower[cut] = np.maximum(lower[cut], ratio.min(axis=1))
        gap = upper - lower
        done = (gap <= rtol * upper) & live
        if done.any():
            out[active[done]] = 0.5 * (upper[done] + lower[done])
            live &= ~done
            if not live.any():
                break
            if live.sum() <= 0.5 * live.size:  # compact: copying the stack pays now
                active, Ma, x, Ax = active[live], Ma[live], x[live], Ax[live]
                upper, lower, gap = upper[live], lower[live], gap[live]
                live = np.ones(active.size, dtype=bool)
        # shifted power step x <- (A / s + I) x, s the midpoint of the bounds (> 0 here)
        shift = np.maximum(0.5 * (upper + lower), tiny)  # finished rows: 0
        x = Ax / shift[:, None] + x
        # close to the root, a Noda step x <- (s I - A)^-1 x with s = upper >= rho: the
        # inverse is nonnegative (Neumann series), and the bounds converge quadratically
        near = (gap <= _NODA_BELOW * upper) & live
        if near.any():
            with np.errstate(all="ignore"):
                D = upper[near, None, None] * eye - Ma[near]
                try:
                    y = np.linalg.solve(D, x[near, :, None])[:, :, 0]
                except np.linalg.LinAlgError:
                    y = _solve_regular(D, x[near])
            y = np.abs(y)
            bad = ~np.isfinite(y).all(axis=1)
            if bad.any():
                y[bad] = x[near][bad]
            x[near] = y
        x /= x.max(axis=1, keepdims=True)
        np.maximum(x, 1e-150, out=x)  # every ratio stays defined; the bounds hold for any x > 0
    else:
        if live.any():
            out[active[live]] = np.max(np.abs(np.linalg.eigvals(Ma[live])), axis=1)
    return np.asarray(out.reshape(batch) * unit)


def _solve_regular(D: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``D^-1 b`` for the matrices of ``D`` ``(k, n, n)`` that are not exactly singular, ``b``
    itself (the power step stands) for the others.

    Called when the batched solve raised ``LinAlgError``: that used to send every matrix of
    the Noda stack to the power step, so one singular ``s I - A`` (``s`` equal to the root in
    floating point) changed the iterates, and the last digits of the roots, of the other
    matrices of the stack (a root of ``interaction_bound`` differed by 5e-13 from the same
    matrix's root in the stack of the summary statistics). The sign of ``slogdet`` is 0
    exactly where the LU factorisation of the solve meets a zero pivot (the same
    factorisation), so the regular ones are solved as the batched solve would have.
    """
    sign, _ = np.linalg.slogdet(D)
    reg = sign != 0
    y = b.copy()
    if reg.any():
        try:
            y[reg] = np.linalg.solve(D[reg], b[reg][:, :, None])[:, :, 0]
        except np.linalg.LinAlgError:  # not expected (the same factorisation): power steps
            pass
    return y


def perron_bounds(A: Any, steps: int) -> tuple[np.ndarray, np.ndarray]:
    """Rigorous lower and upper bounds on the Perron root of each nonnegative matrix.

    ``steps`` shifted power steps ``x <- (A / s + I) x`` from the vector of ones, as in
    :func:`perron_root` (no Noda steps, no eigenvalue fallback), keeping the tightest
    Collatz-Wielandt bounds ``min_i (A x)_i / x_i <= rho(A) <= max_i (A x)_i / x_i``
    seen. Cheap (one batched matrix-vector product a step); callers that need the exact
    root only for some matrices (an order statistic, a threshold) refine those with
    :func:`perron_root`.

    Parameters
    ----------
    A : array_like, shape (..., n, n)
        Real nonnegative finite matrices (not checked: an internal kernel).
    steps : int
        Power steps after the bounds of ``x = 1`` (the smallest and largest row sums).

    Returns
    -------
    lower, upper : ndarray, shape (...)
        ``lower <= rho(A) <= upper`` for each matrix.

    References
    ----------
    L. Collatz, "Einschliessungssatz fuer die charakteristischen Zahlen von Matrizen",
    Math. Z. 48 (1942) 221-226.

    Examples
    --------
    >>> import numpy as np
    >>> lo, up = perron_bounds(np.array([[0.0, 4.0, 0.0], [1.0, 0.0, 1.0], [0.0, 1.0, 0.0]]), 30)
    >>> bool(lo <= np.sqrt(5.0) <= up), bool(up - lo < 1e-6)
    (True, True)
    """
    A = np.asarray(A, dtype=float)
    batch = A.shape[:-2]
    n = A.shape[-1]
    M = A.reshape(-1, n, n)
    x = np.ones((M.shape[0], n))
    lower = np.zeros(M.shape[0])
    upper = np.full(M.shape[0], np.inf)
    for k in range(steps + 1):
        Ax = np.matmul(M, x[:, :, None])[:, :, 0]
        ratio = Ax / x
        np.maximum(lower, np.min(ratio, axis=1), out=lower)
        np.minimum(upper, np.max(ratio, axis=1), out=upper)
        if k == steps:
            break
        shift = np.maximum(0.5 * (upper + lower), np.finfo(float).tiny)
        x = Ax / shift[:, None] + x
        x /= np.max(x, axis=1, keepdims=True)
        np.maximum(x, 1e-150, out=x)
    return lower.reshape(batch), upper.reshape(batch)


#: Power steps of the first round of bounds of :func:`perron_root_ranked` (on every matrix),
#: and of each further round (on the matrices still undecided, from the vector of ones).
_RANKED_STEPS = (4, 16, 48)
#: Undecided matrices few enough to take their exact roots without a further round.
_RANKED_FEW = 32
#: Relative (to the largest row sum) widening of the bounds of :func:`perron_root_ranked`:
#: the computed roots are within ``rtol`` of the exact ones and the computed bounds within
#: rounding of theirs, so every computed root stays inside its widened interval.
_RANKED_MARGIN = 1e-8


def perron_root_ranked(A: Any, ranks: Any, *, rtol: float = PERRON_RTOL,
                       max_iter: int = PERRON_MAX_ITER) -> np.ndarray:
    """Perron roots of a stack, exact only where they decide the order statistics ``ranks``.

    Returns ``rho`` of shape ``(N,)`` for ``A`` ``(N, n, n)`` whose sorted values at the
    positions ``ranks`` are those of :func:`perron_root` (``A``, ``rtol``, ``max_iter``)
    bit for bit, so ``np.median`` and ``np.quantile`` of ``rho`` that read only those
    positions are too. The other entries are the midpoints of rigorous bounds that lie
    entirely below or above every wanted order statistic: ranked correctly, not exact.

    For rank ``k`` the ``k``-th smallest root lies in ``[sort(lower)[k], sort(upper)[k]]``
    for any lower and upper bounds; a matrix whose interval misses that range is below or
    above it without being computed. Bounds come from :func:`perron_bounds` (a few
    batched power steps on every matrix, more on the undecided ones), widened by
    ``1e-8`` times the largest row sum; the exact roots of the undecided matrices from
    :func:`perron_root` on their stack (each matrix's root does not depend on the others
    in the stack). Sizes ``n <= 2`` use the closed forms on the whole stack.

    Parameters
    ----------
    A : array_like, shape (N, n, n)
        Real nonnegative finite matrices.
    ranks : iterable of int
        Positions in ``0 .. N - 1`` of the sorted roots that must be exact.
    rtol, max_iter
        As for :func:`perron_root`.

    Returns
    -------
    ndarray, shape (N,)

    Raises
    ------
    ValueError
        As :func:`perron_root`, or when a rank is outside ``0 .. N - 1``.

    References
    ----------
    L. Collatz, "Einschliessungssatz fuer die charakteristischen Zahlen von Matrizen",
    Math. Z. 48 (1942) 221-226.

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> A = rng.random((200, 4, 4))
    >>> rho = perron_root_ranked(A, [99, 100])
    >>> bool(np.median(rho) == np.median(perron_root(A)))
    True
    """
    A = _checked_nonnegative_stack(A, rtol, max_iter)
    if A.ndim != 3:
        raise ValueError(f"A must be a stack (N, n, n), got shape {A.shape}")
    N, n = A.shape[0], A.shape[-1]
    want = sorted({int(k) for k in ranks})
    if want and not (0 <= want[0] and want[-1] < N):
        raise ValueError(f"ranks must lie in 0 .. {N - 1}, got {want[0]} .. {want[-1]}")
    if n <= 2 or N <= _RANKED_FEW:
        return perron_root(A, rtol=rtol, max_iter=max_iter)
    margin = _RANKED_MARGIN * A.sum(axis=2).max(axis=1)
    lower, upper = perron_bounds(A, _RANKED_STEPS[0])
    lower, upper = lower - margin, upper + margin

    def undecided() -> np.ndarray:
        lo_s, up_s = np.sort(lower), np.sort(upper)
        need = np.zeros(N, dtype=bool)
        for k in want:
            need |= (upper >= lo_s[k]) & (lower <= up_s[k])
        return np.flatnonzero(need)

    idx = undecided()
    for steps in _RANKED_STEPS[1:]:
        if idx.size <= _RANKED_FEW:
            break
        lo2, up2 = perron_bounds(A[idx], steps)
        lower[idx] = np.maximum(lower[idx], lo2 - margin[idx])
        upper[idx] = np.minimum(upper[idx], up2 + margin[idx])
        idx = undecided()
    rho = 0.5 * (lower + upper)
    if idx.size:
        rho[idx] = perron_root(np.ascontiguousarray(A[idx]), rtol=rtol, max_iter=max_iter)
    return rho


def inverse_stack(G: Any) -> tuple[np.ndarray, np.ndarray]:
    """Inverses of a stack of square matrices by one batched solve, with a singularity mask.

    A matrix counts as numerically singular when its smallest singular value is at most
    ``n * eps`` times its largest. The test is decided cheaply from the inverse: the
    Frobenius condition number ``||G||_F ||G^-1||_F`` is at least the 2-norm one, so below
    ``1 / (n eps)`` the matrix is regular; only the matrices above it (rare) get the exact
    singular-value test.

    Parameters
    ----------
    G : array_like, shape (..., n, n)
        Real or complex matrices (finite).

    Returns
    -------
    inv : ndarray, shape (..., n, n)
        ``G^-1``, NaN where ``G`` is numerically singular.
    regular : ndarray of bool, shape (...)
        False where ``G`` is numerically singular.

    Raises
    ------
    ValueError
        When ``G`` is not a stack of square matrices.

    Examples
    --------
    >>> import numpy as np
    >>> G = np.array([[[2.0, 0.0], [0.0, 4.0]], [[1.0, 2.0], [2.0, 4.0]]])
    >>> inv, regular = inverse_stack(G)
    >>> inv[0], regular
    (array([[0.5 , 0.  ],
           [0.  , 0.25]]), array([ True, False]))
    """
    G = np.asarray(G)
    _check_square_stack(G, "G")
    dtype = np.result_type(G.dtype, np.float64)
    G = G.astype(dtype, copy=False)
    batch = G.shape[:-2]
    n = G.shape[-1]
    Gs = G.reshape(-1, n, n)
    eps = np.finfo(float).eps
    with np.errstate(all="ignore"):
        try:
            inv = np.linalg.inv(Gs)
        except np.linalg.LinAlgError:  # an exactly singular member: invert one by one below
            inv = np.full(Gs.shape, np.nan, dtype=dtype)
            suspect = np.ones(Gs.shape[0], dtype=bool)
        else:
            cond_f = np.linalg.norm(Gs, axis=(1, 2)) * np.linalg.norm(inv, axis=(1, 2))
            suspect = ~(cond_f < 1.0 / (n * eps))  # NaN or Inf included
    regular = np.ones(Gs.shape[0], dtype=bool)
    if suspect.any():
        idx = np.flatnonzero(suspect)
        s = np.linalg.svd(Gs[idx], compute_uv=False)
        ok = s[:, -1] > n * eps * s[:, 0]
        regular[idx[~ok]] = False
        good = idx[ok]
        if good.size:
            inv[good] = np.linalg.inv(Gs[good])
        inv[idx[~ok]] = np.nan
    return inv.reshape(G.shape), regular.reshape(batch)


def relative_gain_stack(G: Any) -> tuple[np.ndarray, np.ndarray]:
    """``G * (G^-1)^T`` (element-wise) for a stack of square matrices, by one batched solve.

    Parameters
    ----------
    G : array_like, shape (..., n, n)
        Real or complex matrices (finite).

    Returns
    -------
    gain : ndarray, shape (..., n, n)
        ``G * (G^-1)^T``; NaN where ``G`` is numerically singular (see
        :func:`inverse_stack`).
    regular : ndarray of bool, shape (...)
        False where ``G`` is numerically singular.

    Raises
    ------
    ValueError
        When ``G`` is not a stack of square matrices.

    References
    ----------
    E. H. Bristol, "On a new measure of interaction for multivariable process control",
    IEEE Trans. Automatic Control 11(1), 1966 (the Hadamard product ``G * G^-T``).

    Examples
    --------
    >>> import numpy as np
    >>> gain, regular = relative_gain_stack(np.array([[1.0, 0.5], [0.5, 1.0]]))
    >>> np.round(gain, 4)
    array([[ 1.3333, -0.3333],
           [-0.3333,  1.3333]])
    """
    G = np.asarray(G)
    inv, regular = inverse_stack(G)
    with np.errstate(over="ignore", invalid="ignore"):  # an inverse beyond float64: inf, NaN
        return G * np.swapaxes(inv, -1, -2), regular


def _perron_fallback(M: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Root and right / left vectors by ``np.linalg.eig`` (dominant real part, moduli taken)."""
    k = np.arange(M.shape[0])
    w, V = np.linalg.eig(M)
    j = np.argmax(w.real, axis=1)
    wl, Vl = np.linalg.eig(np.swapaxes(M, 1, 2))
    jl = np.argmax(wl.real, axis=1)
    u = np.abs(V[k, :, j])
    v = np.abs(Vl[k, :, jl])
    u /= np.maximum(np.max(u, axis=1, keepdims=True), np.finfo(float).tiny)
    v /= np.maximum(np.max(v, axis=1, keepdims=True), np.finfo(float).tiny)
    return np.maximum(w.real[k, j], 0.0), u, v


def perron_vectors(A: Any, *, rtol: float = PERRON_RTOL, max_iter: int = PERRON_MAX_ITER,
                   start: tuple[Any, Any] | None = None
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Perron root and right and left Perron vectors of each matrix of a nonnegative stack.

    The right vector ``u`` (``A u = rho u``) and the left one ``v`` (``A^T v = rho v``)
    are found together, as one batched iteration on the stack of ``A`` and ``A^T``: the
    shifted power steps ``x <- (A / s + I) x`` of :func:`perron_root` (convergent on
    periodic matrices) until the Collatz-Wielandt bounds are within 10 %, then Noda steps
    ``x <- (s I - A)^-1 x`` with ``s`` the upper bound (``(s I - A)^-1 >= 0``, so ``x``
    stays positive; quadratic convergence). With a ``start`` (a warm start, assumed near)
    the Noda steps begin at once. A vector is done when its normwise residual meets

    ``||A x - theta x||_inf <= rtol * theta * ||x||_inf``, ``theta = x^T A x / x^T x``

    (the residual a backward-stable eigensolver guarantees; a componentwise test would
    stall on vectors whose entries span many decades). The returned root is the two-sided
    quotient ``v^T A u / v^T u`` (second order in the vectors' error: about ``rtol^2``
    over ``v^T u`` plus rounding), clipped to the rigorous Collatz-Wielandt bounds of the
    returned vectors (the lower one on the support of the entries above ``1e-8`` of the
    largest, as in :func:`perron_root`). Vectors still open after ``max_iter`` steps (a
    defective Perron root, or eigenvalues of nearly its modulus) are taken from
    ``np.linalg.eig`` (the eigenvalue of largest real part, moduli of its vector), as is
    the root. Vectors are scaled to a largest entry of 1.

    For a simple Perron root the derivative follows, ``d rho = v^T dA u / v^T u`` (Horn and
    Johnson, section 6.3). Where ``v^T u`` is 0 relative to ``||u|| ||v||`` the root is not
    simple (a reducible matrix with a defective root) and that formula does not apply:
    callers test it. For a semisimple multiple root (``diag(B, B)``) the formula gives a
    convex combination of the blocks' derivatives.

    Parameters
    ----------
    A : array_like, shape (..., n, n)
        Real nonnegative finite matrices.
    rtol : float
        Relative tolerance of each vector's normwise residual (in ``(0, 1)``; default
        ``1e-12``).
    max_iter : int
        Iterations before the ``np.linalg.eig`` fallback (``>= 1``).
    start : (array_like, array_like), optional
        Right and left starting vectors, each ``(..., n)`` (for example the previous
        solution of a nearby stack: a warm start, deterministic for the same input).
        Entries are floored at ``1e-150`` times the largest (any positive vector gives
        rigorous bounds). Default: vectors of ones.

    Returns
    -------
    rho : ndarray, shape (...)
        ``rho(A)`` (0 for a nilpotent matrix).
    u, v : ndarray, shape (..., n)
        Nonnegative right and left Perron vectors, largest entry 1.

    Raises
    ------
    ValueError
        When ``A`` is not a stack of square matrices, holds a negative, NaN or Inf entry,
        ``rtol`` / ``max_iter`` are out of range, or ``start`` does not match ``A``.

    References
    ----------
    R. A. Horn and C. R. Johnson, *Matrix Analysis*, 2nd ed., Cambridge University Press
    2013, sections 6.3 (derivative of a simple eigenvalue) and 8.1-8.5.
    T. Noda, "Note on the computation of the maximal eigenvalue of a non-negative
    irreducible matrix", Numer. Math. 17 (1971) 382-386.

    Examples
    --------
    >>> import numpy as np
    >>> A = np.array([[0.0, 4.0], [1.0, 0.0]])  # periodic: eigenvalues +-2
    >>> rho, u, v = perron_vectors(A)
    >>> float(rho), np.round(u, 12), np.round(v, 12)
    (2.0, array([1. , 0.5]), array([0.5, 1. ]))
    """
    A = _checked_nonnegative_stack(A, rtol, max_iter)
    batch = A.shape[:-2]
    n = A.shape[-1]
    M = A.reshape(-1, n, n)
    N = M.shape[0]
    x0 = None
    if start is not None:
        if len(start) != 2:
            raise ValueError(f"start must be a pair (u, v) of arrays {batch + (n,)}")
        u0, v0 = (np.asarray(s, dtype=float) for s in start)
        for nm, s in (("u", u0), ("v", v0)):
            if s.shape != batch + (n,) or not np.all(np.isfinite(s)) or (s.size and s.min() < 0):
                raise ValueError(f"start {nm} must be a finite nonnegative array of shape "
                                 f"{batch + (n,)}, got shape {s.shape}")
        x0 = (u0.reshape(N, n), v0.reshape(N, n))
    if N == 0:
        return np.zeros(batch), np.zeros(batch + (n,)), np.zeros(batch + (n,))
    rho, u, v = _perron_vectors_stack(M, M.max(axis=(1, 2)), rtol, max_iter, x0)
    return rho.reshape(batch), u.reshape(batch + (n,)), v.reshape(batch + (n,))


def _row_max(a: np.ndarray) -> np.ndarray:
    """``np.max(a, axis=1)`` of a 2-D array (exact: the same values), by a reduction over the
    leading axis of its transposed copy (one pass of long vector operations instead of one
    short reduction per row; several times faster for rows of a few entries)."""
    return np.ascontiguousarray(a.T).max(axis=0)


def _row_min(a: np.ndarray) -> np.ndarray:
    """``np.min(a, axis=1)`` of a 2-D array, as :func:`_row_max`."""
    return np.ascontiguousarray(a.T).min(axis=0)


def perron_vectors_unchecked(M: np.ndarray, *, rtol: float, max_iter: int,
                             start: tuple[np.ndarray, np.ndarray] | None = None
                             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`perron_vectors` of a flat stack without its checks of ``rtol``, ``max_iter``
    and ``start`` (an internal entry for callers that built them, such as the refinement's
    warm-started evaluations); the result is the same, bit for bit.

    ``M`` is a float64 stack ``(N, n, n)`` known nonnegative (the largest entry of each
    matrix is still checked finite: NaN or Inf raise :func:`perron_vectors`'s
    ``ValueError``); ``start`` two ``(N, n)`` finite nonnegative arrays or ``None``.
    """
    if M.shape[0] == 0:
        return perron_vectors(M, rtol=rtol, max_iter=max_iter, start=start)
    top = M.max(axis=(1, 2))  # NaN propagates
    if not np.all(np.isfinite(top)):
        raise ValueError("A must be finite, got NaN or Inf entries")
    return _perron_vectors_stack(M, top, rtol, max_iter, start)


def _perron_vectors_stack(M: np.ndarray, top: np.ndarray, rtol: float, max_iter: int,
                          start: tuple[np.ndarray, np.ndarray] | None
                          ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The iteration of :func:`perron_vectors` on a checked nonempty stack ``M`` ``(N, n, n)``
    with its largest entries ``top`` ``(N,)`` and the starting vectors ``start`` (or None).

    Each vector's iterates depend on its own matrix only (every batched operation here is
    one per matrix: ``np.matmul``, the row dot products and ``np.linalg.solve`` give the
    same bits whatever the other matrices of the stack; maxima and minima are exact), so
    the working stack is compacted to the open vectors after every step that closes some.
    The one coupling is kept: a solve that raises ``LinAlgError`` (a matrix exactly
    singular) sends every vector of that step's Noda stack to the power step.

    The bounds of a step are taken before its compaction (on every row of the step: the
    same values row by row, and two short vectors to compact instead of two stacks), and
    the Noda matrix ``s I - A`` is built as ``(0 - A) + s`` on the diagonal (the same
    roundings as ``s * I - A``: ``s * 0 = +0`` for the finite ``s >= 0`` of a positive
    ``x``, and ``(0 - a) + s`` rounds ``s - a`` once), by copies and additions over the
    stack instead of a broadcast product.
    """
    N, n = M.shape[0], M.shape[-1]
    tiny = np.finfo(float).tiny
    if start is None:
        x = np.ones((2 * N, n))
    else:
        x = np.concatenate([start[0], start[1]])
        xtop = _row_max(x)[:, None]
        if xtop.min() > 0:  # the same divisions, without the masks (False for a NaN)
            x /= xtop
        else:
            x = np.where(xtop > 0, x / np.where(xtop > 0, xtop, 1.0), 1.0)
        np.maximum(x, 1e-150, out=x)
    # scaled by an exact power of two near the largest entry (as perron_root; the clip by
    # maximum and minimum: the same integers without np.clip's bound checks)
    _, expo = np.frexp(top)
    unit = np.ldexp(1.0, np.minimum(np.maximum(expo, -1021), 1023))
    M = M / unit[:, None, None]
    S = np.concatenate([M, np.swapaxes(M, 1, 2)])  # right problems, then left ones
    vec = x.copy()
    open_ = np.ones(2 * N, dtype=bool)  # over the whole stack
    active = np.arange(2 * N)  # the open vectors: rows of the working stack Sa
    Sa = S
    noda_below = _NODA_BELOW if start is None else np.inf  # a start is taken as near
    with np.errstate(all="ignore"):  # only the solves can produce Inf or NaN
        for _ in range(max_iter):
            Ax = np.matmul(Sa, x[:, :, None])[:, :, 0]
            # the residual of the best multiple of x (theta = x^T A x / x^T x), normwise
            theta = np.einsum("ij,ij->i", x, Ax) / np.einsum("ij,ij->i", x, x)
            xT, AxT = np.ascontiguousarray(x.T), np.ascontiguousarray(Ax.T)
            dev = theta * xT
            np.subtract(AxT, dev, out=dev)
            done = np.abs(dev, out=dev).max(axis=0) <= rtol * theta
            n_done = np.count_nonzero(done)
            if n_done == done.size:
                vec[active] = x
                open_[active] = False
                break
            ratio = AxT / xT  # (AxT may be a view of Ax: a single row)
            upper = ratio.max(axis=0)
            lower = ratio.min(axis=0)
            if n_done:
                closed = active[done]
                vec[closed] = x[done]
                open_[closed] = False
                live = ~done
                active, upper, lower = active[live], upper[live], lower[live]
                Sa, x, Ax = (np.compress(live, Z, axis=0) for Z in (Sa, x, Ax))
            # shifted power step x <- (A / s + I) x (s the midpoint of the bounds: cheap, and
            # convergent on periodic matrices); within 10 % of the root (from a given start:
            # from the first step), a Noda step x <- (s I - A)^-1 x with s = upper >= rho
            # instead: the inverse is nonnegative (Neumann series), so x stays positive, and
            # the convergence is quadratic. Where the solve fails (s equal to rho in floating
            # point) the power step stands.
            near = upper - lower <= noda_below * upper
            every = near.all()
            if not every:
                shift = np.maximum(0.5 * (upper + lower), tiny)
                x = np.where(near[:, None], x, Ax / shift[:, None] + x)
            if every or near.any():
                if every:
                    Sn, xn, sn = Sa, x, upper
                    D = np.subtract(0.0, Sn)
                else:
                    Sn, xn, sn = Sa[near], x[near], upper[near]
                    D = np.subtract(0.0, Sn, out=Sn)  # Sn is a copy
                dg = D.reshape(D.shape[0], n * n)[:, :: n + 1].T  # the diagonals, (n, k)
                dg += sn
                try:
                    y = np.linalg.solve(D, xn[:, :, None])[:, :, 0]
                except np.linalg.LinAlgError:
                    y = np.full(xn.shape, np.nan)
                np.abs(y, out=y)
                ytop = _row_max(y)
                if not (ytop.min() > 0 and ytop.max() < np.inf):  # some not finite, > 0
                    bad = ~(np.isfinite(ytop) & (ytop > 0))  # the power step instead
                    sh = np.maximum(0.5 * (upper[near][bad] + lower[near][bad]), tiny)
                    y[bad] = Ax[near][bad] / sh[:, None] + xn[bad]
                    ytop[bad] = _row_max(y[bad])
                if every:
                    x = y / ytop[:, None]
                else:
                    x[near] = y
                    x /= _row_max(x)[:, None]
            else:
                x /= _row_max(x)[:, None]
            np.maximum(x, 1e-150, out=x)
    # rigorous Collatz-Wielandt bounds of the returned vectors (the lower one on the support
    # of the entries above 1e-8 of the largest: it closes on reducible matrices)
    V = np.maximum(vec, 1e-150)
    AV = np.matmul(S, V[:, :, None])[:, :, 0]
    ratio = AV / V
    up_all = _row_max(ratio)
    keep = V >= _SUPPORT_CUT * _row_max(V)[:, None]
    if keep.all():  # the support is every entry: the restricted bound is the full one
        lo_all = _row_min(ratio)
    else:
        Vs = np.where(keep, V, 0.0)
        AVs = np.matmul(S, Vs[:, :, None])[:, :, 0]
        with np.errstate(divide="ignore", invalid="ignore"):
            lo_all = _row_min(np.where(keep, AVs / np.where(keep, Vs, 1.0), np.inf))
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
    return rho * unit, u, v


__all__ += ["perron_vectors", "perron_root_ranked", "perron_root_unchecked"]
