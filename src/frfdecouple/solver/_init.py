"""Initialisations for the CPD: GEVD (algebraic), truncated SVD, random."""

from __future__ import annotations

import numpy as np
import scipy.linalg

from ._diagnostics import _khatri_rao

__all__ = ["gevd_init", "svd_init", "random_init"]


def _leading(M: np.ndarray, r: int) -> np.ndarray:
    U, _, _ = np.linalg.svd(M, full_matrices=False)
    return U[:, :r]


def _real_eigvecs(V: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Real basis from possibly complex eigenvectors: a conjugate pair gives Re and Im."""
    out = np.empty(V.shape)
    k = 0
    n = V.shape[1]
    while k < n:
        if abs(w[k].imag) > 1e-12 * max(1.0, abs(w[k])) and k + 1 < n:
            out[:, k] = V[:, k].real
            out[:, k + 1] = V[:, k].imag
            k += 2
        else:
            out[:, k] = V[:, k].real
            k += 1
    return out


def gevd_init(T: np.ndarray, r: int, rng: np.random.Generator, n_try: int = 3
              ) -> tuple[np.ndarray, np.ndarray] | None:
    """Algebraic initialisation by a generalised eigenvalue decomposition.

    Needs ``r <= I``, ``r <= J`` and ``K >= 2``. Both modes are projected on
    their dominant ``r``-dimensional subspaces; two random combinations of the
    frequency-mode slices give the pencil ``(S1, S2) = (A D1 B^T, A D2 B^T)``
    whose generalised eigenvectors give ``A``; each slice of
    ``T x1 pinv(A)`` is then rank one, giving ``B``. Exact for exact data when
    the eigenvalues are distinct (Kruskal-type uniqueness). The first pencil
    uses the two dominant frequency-mode directions; when its spectrum is
    not real (noise or nearly proportional channels), up to ``n_try - 1``
    random combinations are tried as well and the start with the smallest
    residual is kept.

    References
    ----------
    S. E. Leurgans, R. T. Ross, R. B. Abel, "A decomposition for three-way
    arrays", SIAM J. Matrix Anal. Appl. 14 (1993) 1064-1083.
    L. De Lathauwer, "A link between the canonical decomposition in
    multilinear algebra and simultaneous matrix diagonalization", SIAM J.
    Matrix Anal. Appl. 28 (2006) 642-666.
    """
    I, J, K = T.shape
    if r > I or r > J or K < 2:
        return None
    U1 = _leading(T.reshape(I, J * K), r)
    U2 = _leading(T.transpose(1, 0, 2).reshape(J, I * K), r)
    # Tp = T x1 U1^T x2 U2^T, (r, r, K), by two matrix products
    T1 = (U1.T @ T.reshape(I, J * K)).reshape(r, J, K)
    Tp = np.ascontiguousarray((T1.transpose(0, 2, 1) @ U2).transpose(0, 2, 1))
    del T1  # (r, J, K): recomputed, the same product, only where every pencil fails
    T3 = T.reshape(I * J, K)
    best = _pencil_start(T, T3, U1, Tp, np.ones(r), r, rng, n_try)
    if best is None:
        # every pencil failed (infinite or complex eigenvalues, a singular basis): retried
        # once on Tp with its mode-1 and mode-2 slices brought to comparable norms by
        # exact powers of two (the pencil's eigenvalues are unchanged, its eigenvectors
        # scaled). QZ's backward error is eps times the pencil's norm, so a sensor (or
        # actuator) 1e16 times larger than another drowned the small one's rows: exact
        # rank-2 data fell back to the SVD start and stopped there at 43 % error.
        d1 = _balancing(np.sqrt(np.einsum("ijk,ijk->i", Tp, Tp)))
        d2 = _balancing(np.sqrt(np.einsum("ijk,ijk->j", Tp, Tp)))
        Tb = Tp * d1[:, None, None] * d2[None, :, None]
        best = _pencil_start(T, T3, U1, Tb, d1, r, rng, n_try, T1=U1.T @ T.reshape(I, J * K))
    if best is None:
        return None
    return best[1], best[2]


def _balancing(norms: np.ndarray) -> np.ndarray:
    """Powers of two that bring positive ``norms`` near the largest (1 for a zero norm)."""
    out = np.ones(norms.shape)
    pos = norms > 0
    if pos.any():
        out[pos] = np.exp2(-np.round(np.log2(norms[pos]) - np.log2(norms[pos].max())))
    return out


def _pencil_start(T: np.ndarray, T3: np.ndarray, U1: np.ndarray, Tp: np.ndarray,
                  d1: np.ndarray, r: int, rng: np.random.Generator, n_try: int,
                  T1: np.ndarray | None = None
                  ) -> tuple[float, np.ndarray, np.ndarray] | None:
    """The best start ``(err, A, B)`` of up to ``n_try`` pencils of ``Tp`` (``None``: all
    failed). ``T1``: ``None`` for ``Tp`` as projected; else ``Tp`` is balanced, ``d1`` the
    scaling of its first mode (undone on ``A``) and ``T1`` the ``(r, J K)`` projection
    ``U1^T T`` the slices that give ``B`` are solved from."""
    I, J, K = T.shape
    _, _, Vt = np.linalg.svd(Tp.reshape(r * r, K), full_matrices=False)
    # dominant frequency-mode directions (K, <=r): a copy of the rows used (the same values
    # and strides as the view), so that the (r^2, K) factor is not held through the loop
    V = Vt[: min(r, K)].copy().T
    del Vt
    best: tuple[float, np.ndarray, np.ndarray] | None = None
    for t in range(n_try):
        if t == 0 and V.shape[1] >= 2:
            w1, w2 = V[:, 1], V[:, 0]  # the dominant slice as the (invertible) denominator
        else:
            w1 = V @ rng.standard_normal(V.shape[1])
            w2 = V @ rng.standard_normal(V.shape[1])
        S1 = Tp @ w1
        S2 = Tp @ w2
        try:
            w, X = scipy.linalg.eig(S1.T, S2.T, check_finite=False)
        except (np.linalg.LinAlgError, ValueError):
            continue
        if not np.all(np.isfinite(w)):
            continue
        Xr = _real_eigvecs(X, w)
        try:
            Asmall = np.linalg.inv(Xr.T)
        except np.linalg.LinAlgError:
            continue
        if T1 is None:
            A = U1 @ Asmall
            R = (np.linalg.pinv(A) @ T.reshape(I, J * K)).reshape(r, J, K)
        else:  # balanced: A's columns can be nearly parallel (a row 1e16 times the others),
            # so pinv(A) would cut them; the same slices from the balanced small problem
            A = U1 @ (Asmall / d1[:, None])
            R = np.linalg.solve(Asmall, d1[:, None] * T1).reshape(r, J, K)
        u, sv, vt = np.linalg.svd(R, full_matrices=False)  # batched over the r slices
        del R
        B = (u[:, :, 0] * sv[:, :1]).T
        Cm = vt[:, 0, :].copy().T  # (the same values as the view of vt)
        del u, vt  # vt is (r, min(J, K), K): the size of the data for r = I
        # T3 - model formed in one array (the same values as the expression)
        E = _khatri_rao(A, B) @ Cm.T
        np.subtract(T3, E, out=E)
        err = float(np.einsum("pk,pk->", E, E))
        del E
        if best is None or err < best[0]:
            best = (err, A, B)
        if t == 0 and np.all(np.abs(w.imag) <= 1e-12 * np.abs(w)):
            break  # a real spectrum: the deterministic pencil is well posed
    return best


def svd_init(T: np.ndarray, r: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Leading singular vectors of the mode unfoldings, padded randomly when ``r`` is larger."""
    I, J, K = T.shape
    out = []
    for M, n in ((T.reshape(I, J * K), I), (T.transpose(1, 0, 2).reshape(J, I * K), J)):
        U = _leading(M, min(r, n))
        # padded to r columns: the unfolding can have fewer singular vectors than
        # min(r, n) (a 1 x 4 x 2 tensor: B's unfolding is 4 x 2), which left B with 2 of
        # its 4 columns and the fit raised a broadcasting error
        if U.shape[1] < r:
            U = np.concatenate([U, rng.standard_normal((n, r - U.shape[1]))], axis=1)
        out.append(U)
    return out[0], out[1]


def random_init(shape: tuple[int, int, int], r: int, rng: np.random.Generator
                ) -> tuple[np.ndarray, np.ndarray]:
    """Standard normal ``A``, ``B``."""
    return rng.standard_normal((shape[0], r)), rng.standard_normal((shape[1], r))
