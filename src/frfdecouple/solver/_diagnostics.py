"""CPD diagnostics: Khatri-Rao product, core consistency, factor congruence."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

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
    ``X.reshape(I * J, K) = khatri_rao(A, B) @ C.T``.
    """
    return (A[:, None, :] * B[None, :, :]).reshape(A.shape[0] * B.shape[0], A.shape[1])


def reconstruct(factors: Sequence[np.ndarray]) -> np.ndarray:
    """The tensor ``[[A, B, C]]`` of shape ``(I, J, K)``."""
    A, B, C = factors
    return (khatri_rao(A, B) @ C.T).reshape(A.shape[0], B.shape[0], C.shape[0])


def core_consistency(X: np.ndarray, factors: Sequence[np.ndarray]) -> float:
    """CORCONDIA (per cent) of a CPD of ``X``.

    The least-squares Tucker core ``G = X x1 A^+ x2 B^+ x3 C^+`` is compared
    with the superdiagonal identity core: ``100 (1 - ||G - I||^2 / r)``. Near
    100 means the trilinear model is appropriate; low or negative values mean
    too many components or a degenerate fit.

    References
    ----------
    R. Bro and H. A. L. Kiers, "A new efficient method for determining the
    number of components in PARAFAC models", J. Chemometrics 17 (2003) 274-286.
    """
    A, B, C = factors
    I, J, K = X.shape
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
    the assignment maximising the sum of |cosines|.

    Examples
    --------
    >>> import numpy as np
    >>> round(congruence(np.eye(2), np.array([[0.0, -2.0], [3.0, 0.0]])), 12)
    1.0
    """
    a = np.asarray(true, dtype=float)
    b = np.asarray(estimate, dtype=float)
    a = a / np.linalg.norm(a, axis=0)
    b = b / np.linalg.norm(b, axis=0)
    cos = np.abs(a.T @ b)
    from scipy.optimize import linear_sum_assignment  # imported here: CLI start-up

    rows, cols = linear_sum_assignment(-cos)
    return float(cos[rows, cols].min())
