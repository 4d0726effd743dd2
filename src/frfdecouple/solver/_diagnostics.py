"""CPD diagnostics: Khatri-Rao product, core consistency, factor congruence."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .._errors import as_float_array, check_finite
from .._scaling import pow2_unit

__all__ = ["khatri_rao", "core_consistency", "congruence", "reconstruct", "Outcome"]


@dataclass
class Outcome:
    """What an iterative CPD solver returns to :func:`frfdecouple.cpd`."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    n_iter: int
    converged: bool
    history: list[float]


def khatri_rao(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """Column-wise Kronecker product ordered like ``X.reshape(I * J, K)``.

    Row ``i * J + j`` of the result is ``A[i] * B[j]``, so for a CPD
    ``X[i, j, k] = sum_r A[i, r] B[j, r] C[k, r]`` one has
    ``X.reshape(I * J, K) = khatri_rao(A, B) @ C.T``. ``A`` ``(I, r)`` and ``B`` ``(J, r)``
    are real matrices with the same number of columns (array-likes are converted).
    """
    A, B = _factors((A, B), ("A", "B"))
    return _khatri_rao(A, B)


def _khatri_rao(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """:func:`khatri_rao` of arrays known to be valid (the solvers' inner loops)."""
    return (A[:, None, :] * B[None, :, :]).reshape(A.shape[0] * B.shape[0], A.shape[1])


def _factors(factors: Sequence[Any], names: tuple[str, ...]) -> list[np.ndarray]:
    """Real finite matrices with one number of columns, one per name; ``ValueError`` or
    ``TypeError`` naming the factor otherwise (a factor of another rank was broadcast into
    a wrong tensor, a list raised AttributeError)."""
    if isinstance(factors, np.ndarray) or not isinstance(factors, Sequence) or \
            len(factors) != len(names):
        raise TypeError(f"factors must be a sequence of {len(names)} matrices "
                        f"({', '.join(names)}), got {type(factors).__name__}"
                        + (f" of length {len(factors)}" if isinstance(factors, Sequence)
                           else ""))
    out = []
    for M, name in zip(factors, names, strict=True):
        M = as_float_array(M, name)
        if M.ndim != 2:
            raise ValueError(f"{name} must be a 2-D matrix (rows, rank), got {M.ndim}-D "
                             f"shape {M.shape}")
        check_finite(M, name)
        out.append(M)
    ranks = [M.shape[1] for M in out]
    if len(set(ranks)) > 1:
        raise ValueError("the factors must have the same number of columns (the rank), got "
                         + ", ".join(f"{n} {M.shape}" for n, M in zip(names, out, strict=True)))
    return out


def reconstruct(factors: Sequence[np.ndarray]) -> np.ndarray:
    """The tensor ``[[A, B, C]]`` of shape ``(I, J, K)``."""
    A, B, C = _factors(factors, ("A", "B", "C"))
    return (_khatri_rao(A, B) @ C.T).reshape(A.shape[0], B.shape[0], C.shape[0])


def core_consistency(X: np.ndarray, factors: Sequence[np.ndarray]) -> float:
    """CORCONDIA (per cent) of a CPD of ``X``.

    The least-squares Tucker core ``G = X x1 A^+ x2 B^+ x3 C^+`` is compared
    with the superdiagonal identity core: ``100 (1 - ||G - I||^2 / r)``. Near
    100 means the trilinear model is appropriate; low or negative values mean
    too many components or a degenerate fit. ``X`` is a real finite ``(I, J, K)`` array,
    ``factors`` ``(A, B, C)`` of shapes ``(I, r)``, ``(J, r)``, ``(K, r)``; the core is
    unique only when every factor has full column rank (``r <= K`` in particular: an exact
    CPD of rank ``r > K`` scores below 100).

    References
    ----------
    R. Bro and H. A. L. Kiers, "A new efficient method for determining the
    number of components in PARAFAC models", J. Chemometrics 17 (2003) 274-286.
    """
    X = as_float_array(X, "X")
    if X.ndim != 3:
        raise ValueError(f"X must be a real 3-way array (I, J, K), got {X.ndim}-D shape "
                         f"{X.shape}")
    check_finite(X, "X")
    A, B, C = _factors(factors, ("A", "B", "C"))
    I, J, K = X.shape
    if (A.shape[0], B.shape[0], C.shape[0]) != (I, J, K):
        raise ValueError(f"the factors' rows {A.shape[0]}, {B.shape[0]}, {C.shape[0]} must "
                         f"match X's shape {X.shape}")
    r = A.shape[1]
    # the contraction mode by mode, largest mode first, by matrix products:
    # X x3 C^+ (the only pass over X), then x1 A^+, then x2 B^+
    Y = _times_pinv_t(np.reshape(X, (I * J, K)), C)  # X3 pinv(C)^T, (I J, r)
    Y = np.linalg.pinv(A) @ Y.reshape(I, J * r)  # (r, J r)
    G = np.matmul(np.linalg.pinv(B), Y.reshape(r, J, r))  # (r, r, r): G[a, b, c]
    idx = np.arange(r)
    G[idx, idx, idx] -= 1.0
    return float(100.0 * (1.0 - np.sum(G * G) / r))


#: Largest condition number of the column-scaled Gram matrix ``C^T C`` for which
#: :func:`_times_pinv_t` uses it (the result then carries a relative error of about
#: ``GRAM_COND_MAX * eps``, 2e-12); above it, the SVD.
GRAM_COND_MAX = 1e4


def _times_pinv_t(M: np.ndarray, C: np.ndarray) -> np.ndarray:
    """``M @ pinv(C).T`` for a tall ``(K, r)`` ``C``, by its ``r x r`` Gram matrix when well
    posed.

    ``pinv(C)^T = C (C^T C)^-1`` for full column rank. The columns are scaled to unit norm
    first (Jacobi: the Gram matrix of the scaled columns is near its best condition), so
    the normal equations lose digits only where the columns are nearly dependent; there,
    and for rank-deficient ``C``, the SVD-based ``np.linalg.pinv``. One product over the
    long mode and a solve with ``r x r`` matrices instead of an SVD of ``C``.
    """
    K, r = C.shape
    if K > 4 * r:
        unit = pow2_unit(C, axis=0)  # exact: the squares of the norms neither over- nor
        Cu = C / unit                # underflow whatever the units of the data
        cn = np.linalg.norm(Cu, axis=0)
        if np.all(cn > 0):
            Cs = Cu / cn
            Gc = Cs.T @ Cs
            w = np.linalg.eigvalsh(Gc)
            if w[0] > w[-1] / GRAM_COND_MAX:
                Y = M @ Cs
                return np.linalg.solve(Gc, Y.T).T / cn / unit
    return M @ np.linalg.pinv(C).T


def congruence(true: np.ndarray, estimate: np.ndarray) -> float:
    """Smallest |cosine| between true columns and optimally matched estimated columns.

    1 means every column is recovered up to scale and sign; the matching is
    the assignment maximising the sum of |cosines|. Both are real finite matrices with the
    same number of rows and no zero column; ``estimate`` has at least as many columns as
    ``true`` (every true column is matched).

    Examples
    --------
    >>> import numpy as np
    >>> round(congruence(np.eye(2), np.array([[0.0, -2.0], [3.0, 0.0]])), 12)
    1.0
    """
    cols = []
    for M, name in ((true, "true"), (estimate, "estimate")):
        a = as_float_array(M, name)
        if a.ndim != 2:
            raise ValueError(f"{name} must be a 2-D matrix (rows, columns), got {a.ndim}-D "
                             f"shape {a.shape}")
        check_finite(a, name)
        # each column over an exact power of two near its largest entry: the same cosines,
        # without the squares of columns of 1e200 (or 1e-200) over- (or under-)flowing
        a = a / pow2_unit(a, axis=0)
        n = np.linalg.norm(a, axis=0)
        if np.any(n == 0):
            raise ValueError(f"{name} has an all-zero column {int(np.argmax(n == 0))}: its "
                             "cosine with any column is undefined")
        cols.append(a / n)
    a, b = cols
    if a.shape[0] != b.shape[0]:
        raise ValueError(f"true and estimate must have the same number of rows, got "
                         f"{a.shape} and {b.shape}")
    if b.shape[1] < a.shape[1]:
        raise ValueError(f"estimate has {b.shape[1]} column(s), fewer than the "
                         f"{a.shape[1]} of true: every true column needs a match")
    cos = np.abs(a.T @ b)
    from scipy.optimize import linear_sum_assignment  # imported here: CLI start-up

    rows, cols_ = linear_sum_assignment(-cos)
    return float(cos[rows, cols_].min())
