"""Plain alternating least squares for the CPD (the classic baseline)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from .._errors import check_int
from ._diagnostics import Outcome, _khatri_rao

__all__ = ["als", "symmetric_gram", "SYMMETRIC_GRAM_MIN", "weighted_sweep_bytes", "EXACT_BELOW"]

#: Relative error below which a weighted ALS fit also stops when its error changes by less
#: than ``16 eps`` in a sweep (data that match a rank-r CPD to better than sqrt(eps)).
EXACT_BELOW = 1e-8


def _lstsq_spd(G: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """Solve ``G x = rhs`` for symmetric ``G``, falling back to least squares."""
    try:
        return np.linalg.solve(G, rhs)
    except np.linalg.LinAlgError:
        return np.linalg.lstsq(G, rhs, rcond=None)[0]


def als(X: np.ndarray, A: np.ndarray, B: np.ndarray, W: np.ndarray | None, *, max_iter: int,
        tol: float, callback: Callable[[int, float], None] | None = None) -> Outcome:
    """Alternating least squares (Carroll & Chang 1970; Harshman 1970; Kolda & Bader 2009).

    Each sweep solves exactly for ``C``, then ``A``, then ``B``; with weights
    each row of a factor solves its own weighted normal equations. Stops when
    the relative change of the relative error is below ``tol``.
    """
    I, J, K = X.shape
    r = A.shape[1]
    X3 = X.reshape(I * J, K)
    norm = float(np.linalg.norm(X if W is None else W * X))
    W2 = None if W is None else W * W
    history: list[float] = []
    converged = False
    it = 0
    prev = np.inf
    C = np.zeros((K, r))
    for it in range(1, max_iter + 1):
        if W2 is None:
            M = _khatri_rao(A, B)
            C = _lstsq_spd((A.T @ A) * (B.T @ B), M.T @ X3).T
            Y = (X3 @ C).reshape(I, J, r)
            A = _lstsq_spd((B.T @ B) * (C.T @ C), np.einsum("ijr,jr->ri", Y, B)).T
            B = _lstsq_spd((A.T @ A) * (C.T @ C), np.einsum("ijr,ir->rj", Y, A)).T
            E = X3 - _khatri_rao(A, B) @ C.T
            err = float(np.linalg.norm(E)) / norm
        else:
            C = _rowwise(W2.transpose(2, 0, 1), X.transpose(2, 0, 1), A, B)
            A = _rowwise(W2, X, B, C)
            B = _rowwise(W2.transpose(1, 0, 2), X.transpose(1, 0, 2), A, C)
            E = X - np.einsum("ir,jr,kr->ijk", A, B, C, optimize=True)
            err = float(np.sqrt(np.sum(W2 * E * E))) / norm
        history.append(err)
        if callback is not None:
            callback(it, err)
        if (np.isfinite(prev) and abs(prev - err) <= tol * prev) or err < 16 * np.finfo(float).eps:
            converged = True
            break
        if W2 is not None and err < EXACT_BELOW and abs(prev - err) <= 16 * np.finfo(float).eps:
            # weighted data fitted to better than sqrt(eps) whose error changes by less than
            # its resolution: the row solves' ridge (1e-13 of the trace) holds exact data at
            # about 1e-13, where the error wanders by 1e-3 of itself and the relative test
            # above never held (every weighted ALS fit of exact data ran max_iter sweeps)
            converged = True
            break
        prev = err
    return Outcome(A=A, B=B, C=C, n_iter=it, converged=converged, history=history)


#: From this many multiply-adds on, :func:`symmetric_gram` multiplies only the
#: ``r (r + 1) / 2`` distinct columns (the cost that matters: 2e10 for a 32 x 32 plant with
#: 10^4 frequencies). Below, the whole product: it costs at most about 10 ms there, and BLAS
#: may round a product with fewer columns differently (another kernel for a narrow right-hand
#: side, seen on 6 x 8 plants with a few hundred frequencies), which would move small fits in
#: their last bits for no measurable gain.
SYMMETRIC_GRAM_MIN = 1e8


def symmetric_gram(W: np.ndarray, M: np.ndarray) -> np.ndarray:
    """``G[n, r, s] = sum_p W[n, p] M[p, r] M[p, s]``, ``(N, r, r)``, by one matrix product.

    ``W`` ``(N, p)``, ``M`` ``(p, r)``. The matrices are symmetric: column ``(r, s)`` of the
    products ``M_r M_s`` is column ``(s, r)``, so above ``SYMMETRIC_GRAM_MIN`` multiply-adds
    only the columns ``r <= s`` are multiplied (half the flops and the memory of the
    ``(p, r^2)`` products) and the others copied; every ``G[n]`` is exactly symmetric.
    """
    N, p = W.shape
    r = M.shape[1]
    if float(N) * p * r * r < SYMMETRIC_GRAM_MIN:
        return (W @ (M[:, :, None] * M[:, None, :]).reshape(p, r * r)).reshape(N, r, r)
    iu, ju = np.triu_indices(r)  # row by row: (0, 0..r-1), (1, 1..r-1), ...
    pos = np.empty((r, r), dtype=np.intp)
    pos[iu, ju] = pos[ju, iu] = np.arange(iu.size)
    # the products M_a M_b (b >= a) as rows of a contiguous (r (r + 1) / 2, p) array, a row
    # block of broadcast products per a (a gather of columns would cost several times more)
    Mt = np.ascontiguousarray(M.T)
    Zt = np.empty((iu.size, p))
    o = 0
    for a in range(r):
        np.multiply(Mt[a], Mt[a:], out=Zt[o:o + r - a])
        o += r - a
    return np.take(W @ Zt.T, pos.ravel(), axis=1).reshape(N, r, r)


#: Largest products of the Khatri-Rao columns (``J K`` rows of ``r (r + 1) / 2`` floats, in
#: bytes) :func:`_rowwise` forms for a row-wise Gramian; above, the long mode is contracted
#: first (a matrix product with the ``K x r (r + 1) / 2`` products of ``Q``'s columns), so
#: that no intermediate the size of the data times ``r`` is written (16 x 16 with 4000
#: stacked frequencies: 70 MB of products, three times slower than the structured form).
ROWWISE_KR_MAX_BYTES = 4.0e6


def weighted_sweep_bytes(I: int, J: int, K: int, r: int) -> float:
    """An upper estimate of the temporaries (bytes) of one weighted :func:`als` sweep on an
    ``I x J x K`` tensor at rank ``r``, beyond the data and the weights.

    Each mode's solve (:func:`_rowwise`) holds about four stacks the size of the tensor (its
    transposed copies of the squared weights and the data, their product, and the
    contraction's operands: ``np.einsum`` with ``optimize=True`` keeps its intermediates
    within the largest operand), the error of the sweep a fifth; the Gramians and their
    regularised copies two ``(n, r, r)`` stacks of the longest mode; the Khatri-Rao products
    of the small-product path at most ``ROWWISE_KR_MAX_BYTES`` (and their products with
    ``r`` columns). Measured with ``tracemalloc`` (tests/test_als_memory.py): 5.0 times the
    tensor on 16 x 16 x 8000 and on 32 x 32 x 20000 at full rank, within this estimate on
    every path.
    """
    # whole positive sizes: a negative or fractional one gave a meaningless estimate
    I, J, K, r = (check_int(v, n, minimum=1) for v, n in ((I, "I"), (J, "J"), (K, "K"),
                                                          (r, "r")))
    size = 8.0 * I * J * K
    gram = 2 * 8.0 * max(I, J, K) * r * r
    return 5.0 * size + gram + 3.0 * ROWWISE_KR_MAX_BYTES


def _rowwise(W2: np.ndarray, X: np.ndarray, P: np.ndarray, Q: np.ndarray) -> np.ndarray:
    """Weighted LS for every row ``n`` of the first mode: ``X[n] ~ P diag(f_n) Q^T``.

    Row ``n`` solves ``G_n f_n = rhs_n`` with ``G_n = sum_jk W2[n, j, k] (p_j * q_k)
    (p_j * q_k)^T`` and ``rhs_n = sum_jk W2[n, j, k] X[n, j, k] (p_j * q_k)`` (Kolda and
    Bader 2009, section 3.4, with per-entry weights). Three ways to the same sums: when the
    Khatri-Rao products are small, one matrix product with them (:func:`symmetric_gram`);
    when the last mode is long, the structured form ``G_n = sum_j (p_j p_j^T) * (sum_k
    W2[n, j, k] q_k q_k^T)`` (the inner sums one matrix product over ``k``); else einsum.
    """
    r = P.shape[1]
    n, J, K = W2.shape
    q = r * (r + 1) // 2
    if 8.0 * J * K * q <= ROWWISE_KR_MAX_BYTES:  # small products: one matrix product
        KR = (P[:, None, :] * Q[None, :, :]).reshape(J * K, r)  # KR[(j, k)] = P[j] * Q[k]
        W2f = np.ascontiguousarray(W2).reshape(n, J * K)
        G = symmetric_gram(W2f, KR)
        rhs = (W2f * np.ascontiguousarray(X).reshape(n, J * K)) @ KR
    elif K > 4 * J:  # long last mode: contracted first, against the products of Q's columns
        iu, ju = np.triu_indices(r)
        pos = np.empty((r, r), dtype=np.intp)
        pos[iu, ju] = pos[ju, iu] = np.arange(iu.size)
        W2f = np.ascontiguousarray(W2).reshape(n * J, K)
        T = (W2f @ (Q[:, iu] * Q[:, ju])).reshape(n, J, q)  # sum_k W2 Q_kr Q_ks
        Gq = np.einsum("njq,jq->nq", T, P[:, iu] * P[:, ju])
        G = np.take(Gq, pos.ravel(), axis=1).reshape(n, r, r)
        Y = ((W2f * np.ascontiguousarray(X).reshape(n * J, K)) @ Q).reshape(n, J, r)
        rhs = np.einsum("njr,jr->nr", Y, P)
    else:
        G = np.einsum("njk,jr,kr,js,ks->nrs", W2, P, Q, P, Q, optimize=True)
        rhs = np.einsum("njk,jr,kr->nr", W2 * X, P, Q, optimize=True)
    scale = np.maximum(np.einsum("nrr->n", G), 1e-300) * 1e-13
    G = G + scale[:, None, None] * np.eye(r)
    return np.linalg.solve(G, rhs[..., None])[..., 0]
