"""Damped Gauss-Newton (Levenberg-Marquardt) with variable projection for the CPD.

The frequency-mode factor ``C`` enters linearly; it is eliminated (variable
projection): for given ``A``, ``B`` the optimal ``C`` is a linear
least-squares solution, and the Gauss-Newton step for ``(A, B)`` is the
Schur complement of the full Gauss-Newton system onto ``(A, B)``.

For unweighted data the Gramian of the Jacobian has Kronecker structure
(it depends only on ``A``, ``B`` and ``C^T C``) and every product with it
costs ``O((I + J) r^2)``; the data enter only through two products of the
``(I J) x K`` unfolding with an ``(I J) x r`` or ``K x r`` matrix per
iteration. The system is solved directly when small and by block-Jacobi
preconditioned conjugate gradients otherwise.

References
----------
L. Sorber, M. Van Barel, L. De Lathauwer, "Optimization-based algorithms for
tensor decompositions: canonical polyadic decomposition, decomposition in
rank-(Lr, Lr, 1) terms, and a new generalization", SIAM J. Optim. 23(2)
(2013) 695-720 (structured Gramian, PCG, Tensorlab's ``cpd_nls``).
G. H. Golub and V. Pereyra, "Separable nonlinear least squares: the variable
projection method and its applications", Inverse Problems 19 (2003) R1-R26.
K. Madsen, H. B. Nielsen, O. Tingleff, "Methods for non-linear least squares
problems", 2nd ed., DTU (2004), section 3.2 (damping update).
"""

from __future__ import annotations

import contextlib
import functools
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np
from scipy.linalg import LinAlgError, cho_factor, cho_solve
from scipy.linalg.blas import dsyrk

from ._als import SYMMETRIC_GRAM_MIN, symmetric_gram
from ._diagnostics import Outcome, _khatri_rao

__all__ = ["lm_vp", "UnweightedData", "WeightedData", "unit_columns", "structured_gramian",
           "DENSE_MAX_PARAMS", "STRUCTURED_DENSE_MAX_PARAMS"]


@functools.lru_cache(maxsize=1)
def _threadpool_controller() -> Any:
    """threadpoolctl's controller of the BLAS libraries loaded (``None`` without it)."""
    try:
        from threadpoolctl import ThreadpoolController
    except ImportError:  # pragma: no cover - threadpoolctl is a core dependency
        return None
    return ThreadpoolController()


@contextlib.contextmanager
def _one_blas_thread() -> Iterator[None]:
    """BLAS limited to one thread for the duration of the block (restored after)."""
    ctl = _threadpool_controller()
    if ctl is None:  # pragma: no cover - threadpoolctl is a core dependency
        yield
        return
    with ctl.limit(limits=1, user_api="blas"):
        yield


#: Largest number of (A, B) parameters for which the weighted Gauss-Newton system is
#: assembled and factorised directly; above it PCG is used (its matrix-free product costs
#: about ``6 I J K r`` flops and its preconditioner is the unweighted one, approximate).
DENSE_MAX_PARAMS = 900
#: The same for unweighted data, whose Schur complement has Kronecker structure: its exact
#: product costs ``O((I + J) r^2)`` (:func:`_structured_matvec`), against ``O(P^2 r)`` to
#: assemble and ``P^3 / 3`` to factorise it (once per damping trial) for ``P = (I + J) r``.
#: Measured on planted plants with 2000 frequencies (one BLAS thread): about equal at
#: ``P = 200`` (10 x 10), PCG 1.2x faster at ``P = 288`` (12 x 12), 2.3x at 512 (16 x 16), 6x
#: at 800 (20 x 20), to the same optimum (relative errors equal to about 1e-9).
STRUCTURED_DENSE_MAX_PARAMS = 200


#: Largest unfolding (entries) whose explicit residual :meth:`UnweightedData.residual_norm2`
#: forms in one product (the planted plants up to 16 x 16 with 4000 stacked frequencies and
#: every plant of the validation pages: the same single product as before the row blocks).
RESIDUAL_WHOLE_MAX = 2_000_000
#: Entries of one row block of that residual above ``RESIDUAL_WHOLE_MAX`` (8 MB: within
#: the last-level cache, and few enough blocks that their Python overhead does not count;
#: on 32 x 32 x 20000, 2^18 to 2^21 entries took 47, 33, 30 and 34 ms).
RESIDUAL_BLOCK = 1 << 20


def _solve_spd(M: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """Solve with a symmetric positive (semi)definite matrix, robustly."""
    if M.shape[0] <= 64:  # small: numpy's solve has far less call overhead
        try:
            sol = np.linalg.solve(M, rhs)
            if np.all(np.isfinite(sol)):
                return sol
        except np.linalg.LinAlgError:
            pass
    else:
        try:
            sol = cho_solve(cho_factor(M, lower=False, check_finite=False), rhs,
                            check_finite=False)
            if np.all(np.isfinite(sol)):
                return sol
        except (LinAlgError, ValueError):
            pass
    if not (np.all(np.isfinite(M)) and np.all(np.isfinite(rhs))):
        # raised before LAPACK's least squares sees it: its dlascl prints a complaint of an
        # "illegal value" on NaN input, and then fails anyway
        raise LinAlgError("the Gauss-Newton system has NaN or Inf entries (the objective "
                          "overflowed: data or weights spanning most of the float64 range)")
    sol, *_ = np.linalg.lstsq(M, rhs, rcond=None)
    return sol


class UnweightedData:
    """Unweighted data as its ``(I J) x K`` unfolding (a view, no copy)."""

    #: Below this value of ``f / ||X||^2`` the objective is recomputed from the
    #: explicit residual (the expanded formula loses digits by cancellation).
    EXPLICIT_BELOW = 1e-9

    def __init__(self, X: np.ndarray) -> None:
        self.shape = X.shape
        self.X3 = X.reshape(X.shape[0] * X.shape[1], X.shape[2])
        self.norm2 = float(np.einsum("pk,pk->", self.X3, self.X3))

    def evaluate(self, A: np.ndarray, B: np.ndarray) -> tuple[np.ndarray, float]:
        """Optimal ``C = X3^T M (M^T M)^-1`` for given ``A``, ``B`` and ``0.5 ||X - [[A,B,C]]||^2``.

        One pass over the data; the residual is formed explicitly only when
        it is so small that the expanded formula would lose digits.
        """
        M = _khatri_rao(A, B)
        Z = self.X3.T @ M
        W = (A.T @ A) * (B.T @ B)
        C = _solve_spd(W, Z.T).T
        f = 0.5 * (self.norm2 - float(np.einsum("kr,kr->", C, Z)))
        if f < self.EXPLICIT_BELOW * self.norm2:
            f = 0.5 * self.residual_norm2(A, B, C)
        return C, f

    def resolution(self, f: float) -> float:
        """Absolute precision of an objective value ``f`` from :meth:`evaluate`."""
        eps = 64 * np.finfo(float).eps
        return eps * (self.norm2 if f >= self.EXPLICIT_BELOW * self.norm2 else f)

    def project_C(self, A: np.ndarray, B: np.ndarray) -> np.ndarray:
        """Optimal ``C`` for given ``A``, ``B``."""
        M = _khatri_rao(A, B)
        W = (A.T @ A) * (B.T @ B)
        return _solve_spd(W, (self.X3.T @ M).T).T

    def residual_norm2(self, A: np.ndarray, B: np.ndarray, C: np.ndarray) -> float:
        """``||X - [[A, B, C]]||^2`` computed explicitly (no cancellation).

        Up to ``RESIDUAL_WHOLE_MAX`` entries of ``X`` in one product; above, by blocks of
        whole rows of the ``(I J) x K`` unfolding of about ``RESIDUAL_BLOCK`` entries, each
        formed, subtracted and summed in one preallocated buffer while it is in cache (a row
        block is contiguous in ``X3``; measured on 32 x 32 x 20000: 0.03 s against 0.055 s for
        the blocks of whole columns that it replaces, whose 16 MB residual went to memory and
        back twice).
        """
        M = _khatri_rao(A, B)
        rows, K = self.X3.shape
        if rows * K <= RESIDUAL_WHOLE_MAX:
            E = M @ C.T
            E -= self.X3
            return float(np.vdot(E, E))
        step = max(1, RESIDUAL_BLOCK // max(K, 1))
        Ct = np.ascontiguousarray(C.T)
        buf = np.empty((min(step, rows), K))
        n = 0.0
        for i0 in range(0, rows, step):
            i1 = min(rows, i0 + step)
            E = buf[:i1 - i0]
            np.matmul(M[i0:i1], Ct, out=E)
            E -= self.X3[i0:i1]
            n += float(np.vdot(E, E))
        return n

    def gradient(self, A: np.ndarray, B: np.ndarray, C: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray]:
        """Gradient of ``0.5 ||[[A, B, C]] - X||^2`` with respect to ``A`` and ``B``."""
        I, J = A.shape[0], B.shape[0]
        r = A.shape[1]
        Y = (self.X3 @ C).reshape(I, J, r)  # MTTKRP core: sum_k X_ijk C_kr
        CtC = C.T @ C
        gA = A @ ((B.T @ B) * CtC) - np.einsum("ijr,jr->ir", Y, B)
        gB = B @ ((A.T @ A) * CtC) - np.einsum("ijr,ir->jr", Y, A)
        return gA, gB


class WeightedData:
    """Data with a residual weight per entry: minimise ``||W * (X - [[A, B, C]])||^2``.

    Every operation is a handful of matrix products over the ``(I J) x K``
    unfolding; the Gauss-Newton Schur complement costs ``O(I J K r^2 +
    K P^2 r)`` for ``P = (I + J) r`` parameters.
    """

    def __init__(self, X: np.ndarray, W: np.ndarray) -> None:
        self.shape = X.shape
        I, J, K = X.shape
        self.X3 = np.ascontiguousarray(X.reshape(I * J, K))
        self.W2 = np.ascontiguousarray((W * W).reshape(I * J, K))
        # the weighted data W^2 X are formed where they are used (project_C), not held: one
        # array of the data's size fewer for the whole fit
        self.norm2 = float(np.einsum("pk,pk->", self.W2 * self.X3, self.X3))
        #: Mean squared weight: scales the unweighted block-Jacobi preconditioner of PCG.
        self.mean_w2 = float(np.mean(self.W2))
        self._gcc_last: tuple[np.ndarray, np.ndarray, bool] | None = None
        self._res_last: tuple[tuple[np.ndarray, ...], np.ndarray] | None = None
        self._paired: bool | None = None  # whether the two halves of the rows' weights agree

    def forget(self) -> None:
        """Drop the cached Gram matrices and residual of the last point (each as large as
        the data for a full-rank square fit): they serve only the next call at that very
        point, so results are unchanged."""
        self._gcc_last = None
        self._res_last = None

    def _half(self, r: int) -> int | None:
        """``K / 2`` when frequency rows ``k`` and ``k + K / 2`` have the same weights and the
        Gram product costs at least ``SYMMETRIC_GRAM_MIN`` multiply-adds, else ``None``.

        The stacked real and imaginary parts of a frequency (``decoupling/_tensor.py``
        ``stack_for_fit``: ``W = [W_f, W_f]`` along the frequency mode) share their weights,
        so their ``r x r`` Gram matrices ``sum_p W2[p, k] M[p, r] M[p, s]`` are the same
        matrix: it is computed, inverted and factorised once for both (half the
        ``I J K r^2 / 2`` of :meth:`_gcc`). Below the threshold the whole product, as before,
        bit for bit (the validation pages' fits). The comparison of the halves, one pass over
        the weights, is made once.
        """
        IJ, K = self.W2.shape
        if K % 2 or float(K) * IJ * r * r < SYMMETRIC_GRAM_MIN:
            return None
        if self._paired is None:
            h = K // 2
            self._paired = bool(np.array_equal(self.W2[:, :h], self.W2[:, h:]))
        return K // 2 if self._paired else None

    def _gcc_pair(self, M: np.ndarray) -> tuple[np.ndarray, bool]:
        """Per-frequency-row Gram matrices ``sum_p W2[p, k] M[p, r] M[p, s]``, ``(K, r, r)``,
        or only their first half (``K / 2`` rows, ``True``) when the two halves are the
        same matrices (:meth:`_half`).

        The ``(K, I J) x (I J, r^2)`` product is the cost (``I J K r^2``); on large problems
        only its ``r (r + 1) / 2`` distinct columns are multiplied (:func:`symmetric_gram`),
        for half the rows when the weights of the stacked real and imaginary parts agree.
        The last result is kept for the next call with the same ``M`` (a Gauss-Newton
        iteration evaluates ``C`` and then assembles its step at the same point).
        """
        if self._gcc_last is not None and self._gcc_last[0].shape == M.shape and \
                np.array_equal(self._gcc_last[0], M):
            return self._gcc_last[1], self._gcc_last[2]
        r = M.shape[1]
        h = self._half(r)
        G = symmetric_gram(self.W2.T if h is None else self.W2.T[:h], M)
        # a ridge of 1e-13 of the trace, and at least 1e-300: a frequency row whose weights
        # are all zero (a zero Gram matrix) then gets a finite inverse and a zero row of C,
        # where a ridge of 1e-313 overflowed its inverse into NaN steps (the same ridge as
        # before wherever the trace is 1e-287 or more)
        scale = np.maximum(np.einsum("krr->k", G) * 1e-13, 1e-300)
        G += scale[:, None, None] * np.eye(r)
        self._gcc_last = (M.copy(), G, h is not None)
        return G, h is not None

    def _gcc(self, M: np.ndarray) -> np.ndarray:
        """Per-frequency-row Gram matrices ``(K, r, r)`` (:meth:`_gcc_pair`, whole)."""
        G, paired = self._gcc_pair(M)
        return np.concatenate([G, G]) if paired else G

    def _gcc_inv(self, M: np.ndarray) -> np.ndarray:
        """The inverses of :meth:`_gcc`, each pair of equal matrices inverted once."""
        G, paired = self._gcc_pair(M)
        inv = np.linalg.inv(G)
        return np.concatenate([inv, inv]) if paired else inv

    def project_C(self, A: np.ndarray, B: np.ndarray) -> np.ndarray:
        """Row-wise weighted least-squares ``C``.

        With paired rows (:meth:`_half`) each shared matrix is factorised once, for the two
        right-hand sides of its pair.
        """
        M = _khatri_rao(A, B)
        rhs = (self.W2 * self.X3).T @ M
        G, paired = self._gcc_pair(M)
        if not paired:
            return np.linalg.solve(G, rhs[..., None])[..., 0]
        h = G.shape[0]
        sol = np.linalg.solve(G, np.stack([rhs[:h], rhs[h:]], axis=-1))
        return np.concatenate([sol[..., 0], sol[..., 1]])

    def resolution(self, f: float) -> float:
        """Absolute precision of an objective value (computed from the explicit residual)."""
        return 64 * np.finfo(float).eps * f

    def evaluate(self, A: np.ndarray, B: np.ndarray) -> tuple[np.ndarray, float]:
        """Optimal ``C`` and the objective ``0.5 ||W * (X - [[A, B, C]])||^2``."""
        C = self.project_C(A, B)
        return C, 0.5 * self.residual_norm2(A, B, C)

    def residual_norm2(self, A: np.ndarray, B: np.ndarray, C: np.ndarray) -> float:
        """Weighted squared residual norm.

        The weighted residual ``W^2 E`` is kept for :meth:`gradient` at the same point (the
        first Gauss-Newton iteration takes the gradient where the start was evaluated): the
        same array it would compute, one product and two passes over the data fewer.
        """
        self._res_last = None  # the previous point's residual is not held beside this one
        E = _khatri_rao(A, B) @ C.T
        E -= self.X3  # in place: the same values as the expression, one temporary fewer
        WE = self.W2 * E
        self._res_last = ((A.copy(), B.copy(), C.copy()), WE)
        return float(np.einsum("pk,pk->", WE, E))

    def _kept_residual(self, A: np.ndarray, B: np.ndarray, C: np.ndarray) -> np.ndarray | None:
        """The weighted residual :meth:`residual_norm2` kept, when it was at ``A, B, C``."""
        if self._res_last is None:
            return None
        point, WE = self._res_last
        self._res_last = None  # used at most once: not held longer than one step
        same = all(p.shape == x.shape and np.array_equal(p, x) for p, x in zip(point, (A, B, C),
                                                                                  strict=True))
        return WE if same else None

    def gradient(self, A: np.ndarray, B: np.ndarray, C: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray]:
        """Gradient of the weighted objective with respect to ``A`` and ``B``."""
        I, J = A.shape[0], B.shape[0]
        E = self._kept_residual(A, B, C)
        if E is None:
            E = self.W2 * (_khatri_rao(A, B) @ C.T - self.X3)
        Y = (E @ C).reshape(I, J, -1)
        return np.einsum("ijr,jr->ir", Y, B), np.einsum("ijr,ir->jr", Y, A)

    def schur_matvec(self, A: np.ndarray, B: np.ndarray, C: np.ndarray
                     ) -> Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]:
        """Matrix-free product with the Schur complement of :meth:`gramian`.

        ``S v = J_X^T W^2 (J_X v - J_C c)`` with ``c = G_CC^-1 J_C^T W^2 J_X v``
        (``J_X`` the Jacobian in ``A``, ``B``; ``G_CC`` block diagonal, one
        ``r x r`` block per frequency row): a few products over the
        ``(I J) x K`` unfolding, ``O(I J K r)`` a product and no ``P x P``
        matrix, for the preconditioned conjugate gradients of large problems.
        """
        I, r = A.shape
        J = B.shape[0]
        M = _khatri_rao(A, B)
        GCC_inv = self._gcc_inv(M)
        W2 = self.W2

        def mv(dA: np.ndarray, dB: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            WY = W2 * ((_khatri_rao(dA, B) + _khatri_rao(A, dB)) @ C.T)  # W^2 J_X v
            c = np.einsum("kst,kt->ks", GCC_inv, WY.T @ M)
            Y = ((WY - W2 * (M @ c.T)) @ C).reshape(I, J, r)
            return np.einsum("ijr,jr->ir", Y, B), np.einsum("ijr,ir->jr", Y, A)

        return mv

    def gramian(self, A: np.ndarray, B: np.ndarray, C: np.ndarray) -> np.ndarray:
        """Schur complement (onto ``A``, ``B``) of the weighted Gauss-Newton Gramian.

        Every term is a sum over the frequency rows ``k``; they are accumulated over blocks
        of rows whose intermediates (about ``3 (I + J) r^2`` floats a row) fit in
        ``GRAMIAN_BLOCK_BYTES``, so the memory does not grow with ``K`` (one block, the
        whole sum at once, for small problems). From ``GRAMIAN_BATCHED_MIN_PARAMS``
        parameters on, the blocks are smaller (``GRAMIAN_BATCHED_BLOCK_BYTES``, at least
        ``P / r`` rows): their intermediates stay in cache.

        BLAS runs on one thread here (``GRAMIAN_ONE_THREAD``): the products are many and
        small (one ``P x r`` by ``r x r`` product per frequency row, and a rank-``Kb r``
        update of a ``P x P`` matrix per block), and OpenBLAS's threads cost more than they
        gain on them.
        """
        if not GRAMIAN_ONE_THREAD:
            return self._gramian(A, B, C)
        with _one_blas_thread():
            return self._gramian(A, B, C)

    def _gramian(self, A: np.ndarray, B: np.ndarray, C: np.ndarray) -> np.ndarray:
        I, r = A.shape
        J = B.shape[0]
        K = C.shape[0]
        q = r * r
        P = (I + J) * r
        W2 = self.W2.reshape(I, J, K)
        AA = (A[:, :, None] * A[:, None, :]).reshape(I, q)
        BB = (B[:, :, None] * B[:, None, :]).reshape(J, q)
        GCC_inv = self._gcc_inv(_khatri_rao(A, B))
        batched = P >= GRAMIAN_BATCHED_MIN_PARAMS
        row_bytes = 8 * 3 * (I + J) * q
        step = max(1, int(GRAMIAN_BLOCK_BYTES // row_bytes))
        if batched:  # at least P / r rows: the update's P x P matrix is read once a block
            step = min(step, max(int(GRAMIAN_BATCHED_BLOCK_BYTES // row_bytes), -(-P // r)))
        GAA = np.zeros((I, q))
        GBB = np.zeros((J, q))
        Uq = np.zeros((I * J, q))
        schur = np.zeros((P, P))
        # batched: sum_k G_XC,k G_CC,k^-1 G_CX,k as V V^T with V_k = G_XC,k L_k, G_CC,k^-1 =
        # L_k L_k^T (Cholesky), by the symmetric rank-k update (half the flops of the product;
        # its upper triangle, accumulated in Fortran order and mirrored once at the end)
        upper = np.zeros((P, P), order="F") if batched else None
        for k0 in range(0, K, step):
            ks = slice(k0, min(K, k0 + step))
            Cb = C[ks]
            Kb = Cb.shape[0]
            CC = (Cb[:, :, None] * Cb[:, None, :]).reshape(Kb, q)
            Wb = W2[:, :, ks]
            T1 = (Wb.transpose(0, 2, 1) @ BB).reshape(I, Kb, r, r)  # sum_j W2 B_jr B_js
            T2 = (Wb.transpose(1, 2, 0) @ AA).reshape(J, Kb, r, r)  # sum_i W2 A_ir A_is
            GAA += np.einsum("ikq,kq->iq", T1.reshape(I, Kb, q), CC)
            GBB += np.einsum("jkq,kq->jq", T2.reshape(J, Kb, q), CC)
            Uq += Wb.reshape(I * J, Kb) @ CC  # sum_k W2 C_kr C_ks
            # G_AC and G_BC written straight into their rows of G_XC (no concatenation copy;
            # the same products, (T * C) * A, in the same order)
            GXC = np.empty((P, Kb, r))
            for T, F, rows in ((T1, A, slice(0, I * r)), (T2, B, slice(I * r, P))):
                dst = GXC[rows].reshape(F.shape[0], r, Kb, r).transpose(0, 2, 1, 3)
                np.multiply(T, Cb[None, :, :, None], out=dst)
                dst *= F[:, None, None, :]
            if batched:
                try:
                    Lc = np.linalg.cholesky(GCC_inv[ks])
                except np.linalg.LinAlgError:  # not numerically definite: the plain product
                    Lc = None
                if Lc is not None:  # V_k = G_XC,k L_k, one small product per frequency row,
                    # written straight into the (P, Kb, r) layout of the update (no copy)
                    V = np.empty_like(GXC)
                    np.matmul(GXC.transpose(1, 0, 2), Lc, out=V.transpose(1, 0, 2))
                    upper = dsyrk(1.0, V.reshape(P, Kb * r).T, beta=1.0, c=upper, trans=1,
                                  overwrite_c=1)
                    continue
                # G_CC^-1 G_CX, per frequency row: one small matrix product each,
                # written straight into the (P, Kb, r) layout of the product below (no copy)
                Q = np.empty_like(GXC)
                np.matmul(GXC.transpose(1, 0, 2), GCC_inv[ks].transpose(0, 2, 1),
                          out=Q.transpose(1, 0, 2))
            elif r <= 2:  # the sum over t of einsum's loops below, element-wise (see _small_q)
                Q = _small_q(GCC_inv[ks], GXC)
            else:  # the same products by einsum's loops, as the validation pages were computed
                Q = np.einsum("kst,pkt->pks", GCC_inv[ks], GXC)
            schur += GXC.reshape(P, Kb * r) @ Q.reshape(P, Kb * r).T
        if upper is not None:
            schur += np.triu(upper) + np.triu(upper, 1).T
        U = Uq.reshape(I, J, r, r)
        GAB = (U * B[None, :, :, None] * A[:, None, None, :]).transpose(0, 2, 1, 3)
        S = np.zeros((P, P))
        GAA3 = GAA.reshape(I, r, r)
        GBB3 = GBB.reshape(J, r, r)
        for i in range(I):
            S[i * r:(i + 1) * r, i * r:(i + 1) * r] = GAA3[i]
        for j in range(J):
            S[I * r + j * r:I * r + (j + 1) * r, I * r + j * r:I * r + (j + 1) * r] = GBB3[j]
        S[: I * r, I * r:] = GAB.reshape(I * r, J * r)
        S[I * r:, : I * r] = S[: I * r, I * r:].T
        S -= schur
        return 0.5 * (S + S.T)


def _small_q(G: np.ndarray, X: np.ndarray) -> np.ndarray:
    """``np.einsum("kst,pkt->pks", G, X)`` for ``r = G.shape[-1] <= 2``, element-wise.

    ``G`` ``(Kb, r, r)``, ``X`` ``(P, Kb, r)``. Each entry is ``G[k, s, 0] X[p, k, 0]`` (plus
    ``G[k, s, 1] X[p, k, 1]`` for ``r = 2``): one product, or two products and their sum,
    which is the same in any order, so the same numbers as einsum's loops wherever they
    round each product and the sum (they do with this project's numpy builds: checked bit
    for bit in tests/test_cpd.py). einsum's loops over axes of length 2 cost
    most of a weighted fit of a 2 x 2 plant on a long grid: measured on ``P = 8``, ``Kb =
    4 10^5``, 0.26 s against 0.039 s element-wise. From ``r = 3`` on, einsum's sums follow
    its SIMD reduction (on this machine ``(t0 + t2) + t1`` for ``r = 3``), which depends
    on the CPU; those keep the einsum.
    """
    r = G.shape[-1]
    if r not in (1, 2):
        raise ValueError(f"internal error: _small_q takes rank 1 or 2, not {r}")
    Q = G[None, :, :, 0] * X[:, :, None, 0]
    if r == 2:
        Q += G[None, :, :, 1] * X[:, :, None, 1]
    return Q


def _spd_inverse(M: np.ndarray) -> np.ndarray:
    """Inverse of a symmetric positive definite matrix (pseudo-inverse if singular)."""
    try:
        c = cho_factor(M, lower=False, check_finite=False)
        return cho_solve(c, np.eye(M.shape[0]), check_finite=False)
    except (LinAlgError, ValueError):
        return np.linalg.pinv(M, rcond=1e-13, hermitian=True)


def _structured_matvec(A: np.ndarray, B: np.ndarray, CtC: np.ndarray
                       ) -> Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]:
    """Product with the Schur complement of the unweighted Gauss-Newton Gramian."""
    AtA = A.T @ A
    BtB = B.T @ B
    WA = BtB * CtC
    WB = AtA * CtC
    WC = AtA * BtB
    WC_inv = _spd_inverse(WC)

    def mv(dA: np.ndarray, dB: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        # works on single (I, r), (J, r) blocks or on stacks (n, I, r), (n, J, r)
        dAtA = np.swapaxes(dA, -1, -2) @ A
        dBtB = np.swapaxes(dB, -1, -2) @ B
        # G_XX v
        yA = dA @ WA + A @ (CtC * dBtB)
        yB = dB @ WB + B @ (CtC * dAtA)
        # - G_XC G_CC^-1 G_CX v, using C^T C only
        Qm = BtB * dAtA + AtA * dBtB  # C^T (G_CX v) = CtC @ Qm
        CtU = CtC @ Qm @ WC_inv
        yA = yA - A @ np.swapaxes(BtB * CtU, -1, -2)
        yB = yB - B @ np.swapaxes(AtA * CtU, -1, -2)
        return yA, yB

    return mv


def _balance(A: np.ndarray, B: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    na = np.linalg.norm(A, axis=0)
    nb = np.linalg.norm(B, axis=0)
    na[na == 0] = 1.0
    nb[nb == 0] = 1.0
    return A / na, B / nb


def unit_columns(A: np.ndarray, B: np.ndarray, C: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Unit-norm columns of ``A`` and ``B``; ``C`` absorbs the scale (the model is unchanged)."""
    na = np.linalg.norm(A, axis=0)
    nb = np.linalg.norm(B, axis=0)
    na[na == 0] = 1.0
    nb[nb == 0] = 1.0
    return A / na, B / nb, C * (na * nb)


def lm_vp(
    data: UnweightedData | WeightedData,
    A: np.ndarray,
    B: np.ndarray,
    *,
    max_iter: int,
    tol: float,
    callback: Callable[[int, float], None] | None = None,
    dense_max: int = DENSE_MAX_PARAMS,
    structured_dense_max: int = STRUCTURED_DENSE_MAX_PARAMS,
) -> Outcome:
    """Levenberg-Marquardt on ``(A, B)`` with ``C`` eliminated.

    The step's system is assembled and solved directly up to ``dense_max`` parameters for
    weighted data and ``structured_dense_max`` for unweighted data, by preconditioned
    conjugate gradients above. Stops when the relative decrease of the objective, the
    relative step, or the relative gradient falls below ``tol``, or the relative error
    reaches the rounding floor, or after ``max_iter`` iterations.
    """
    I, r = A.shape
    J = B.shape[0]
    P = (I + J) * r
    norm2 = max(data.norm2, 1e-300)
    A, B = _balance(A, B)
    C, f = data.evaluate(A, B)
    history = [float(np.sqrt(2 * f / norm2))]
    lam: float | None = None
    nu = 2.0
    converged = False
    floor = (16 * np.finfo(float).eps) ** 2
    it = 0
    weighted = isinstance(data, WeightedData)
    for it in range(1, max_iter + 1):
        if 2 * f / norm2 <= floor:
            converged = True
            it -= 1
            break
        gA, gB = data.gradient(A, B, C)
        g = np.concatenate([gA.ravel(), gB.ravel()])
        pcg_weight = 1.0
        if weighted:
            if P <= dense_max:
                S = data.gramian(A, B, C)  # type: ignore[union-attr]
                mv_dense = None
            else:  # matrix-free: the dense Schur complement costs O(K P^2 r)
                S = None
                mv_dense = data.schur_matvec(A, B, C)  # type: ignore[union-attr]
                pcg_weight = data.mean_w2  # type: ignore[union-attr]
        else:
            CtC = C.T @ C
            mv = _structured_matvec(A, B, CtC)
            S = None
            if P <= structured_dense_max:
                S = structured_gramian(A, B, CtC)
            mv_dense = mv
        diag_ref = np.diag(S) if S is not None else pcg_weight * _diag_blocks(A, B, C)
        if lam is None:
            lam = _start_damping(float(np.max(diag_ref)))
        stationary = False
        while True:
            if S is not None:
                Sd = S + lam * np.diag(_damping_floor(np.diag(S)))
                step = -_solve_spd(Sd, g)
            else:
                step = -_pcg(mv_dense, g, A, B, C, lam, I, J, r,  # type: ignore[arg-type]
                             weight=pcg_weight)
            dA = step[: I * r].reshape(I, r)
            dB = step[I * r:].reshape(J, r)
            # predicted decrease of the Gauss-Newton model
            if S is not None:
                Sstep = S @ step
            else:
                yA, yB = mv_dense(dA, dB)  # type: ignore[misc]
                Sstep = np.concatenate([yA.ravel(), yB.ravel()])
            pred = -(g @ step) - 0.5 * (step @ Sstep)
            # the objective is resolved to about eps ||X||^2 (the expanded formula of
            # evaluate()), so a smaller predicted decrease cannot be measured
            if not pred > max(tol * f, data.resolution(f)):
                # the model promises no measurable decrease: stationary
                stationary = True
                break
            An, Bn = A + dA, B + dB
            Cn, fn = data.evaluate(An, Bn)
            rho = (f - fn) / pred
            if fn < f and rho > 0:
                lam *= max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3)
                nu = 2.0
                break
            lam *= nu
            nu *= 2.0
            if nu > 2.0**30:
                stationary = True
                break
        if stationary:
            converged = True
            it -= 1
            break
        rel_dec = (f - fn) / max(f, 1e-300)
        step_rel = float(np.linalg.norm(step)) / max(
            float(np.sqrt(np.sum(A * A) + np.sum(B * B))), 1e-300)
        A, B, C = unit_columns(An, Bn, Cn)
        f = fn
        history.append(float(np.sqrt(2 * f / norm2)))
        if callback is not None:
            callback(it, history[-1])
        if rel_dec < tol or step_rel < tol:
            converged = True
            break
    return Outcome(A=A, B=B, C=C, n_iter=it, converged=converged, history=history)


def structured_gramian(A: np.ndarray, B: np.ndarray, CtC: np.ndarray) -> np.ndarray:
    """The Schur complement onto ``(A, B)`` of the unweighted Gauss-Newton Gramian, assembled.

    Parameters are ordered ``vec(A)`` (row-major, ``(i, r)``) then ``vec(B)``.
    With ``W_A = B^T B * C^T C``, ``W_B = A^T A * C^T C``,
    ``W_C = A^T A * B^T B``: the Gramian blocks are ``I (x) W_A``,
    ``I (x) W_B`` and ``[A_is B_jr (C^T C)_rs]``, and the eliminated-``C``
    correction is ``(P W_C^-1 P^T) * tile(C^T C)`` with
    ``P[(i, r), s] = A_is (B^T B)_rs`` (and likewise for ``B``). Costs
    ``O(P^2 r)`` for ``P = (I + J) r`` parameters.
    """
    I, r = A.shape
    J = B.shape[0]
    AtA = A.T @ A
    BtB = B.T @ B
    WA = BtB * CtC
    WB = AtA * CtC
    WC_inv = _spd_inverse(AtA * BtB)
    nA, nB = I * r, J * r
    S = np.zeros((nA + nB, nA + nB))
    for i in range(I):
        S[i * r:(i + 1) * r, i * r:(i + 1) * r] = WA
    for j in range(J):
        S[nA + j * r:nA + (j + 1) * r, nA + j * r:nA + (j + 1) * r] = WB
    # GAB[i, r, j, s] = A[i, s] B[j, r] CtC[r, s]: an outer product (no index summed), in
    # the order einsum multiplied it, (A B) CtC, so the Gramian is bit for bit the same
    GAB = ((A[:, None, None, :] * B.T[None, :, :, None])
           * CtC[None, :, None, :]).reshape(nA, nB)
    S[:nA, nA:] = GAB
    S[nA:, :nA] = GAB.T
    PX = np.concatenate([(A[:, None, :] * BtB[None, :, :]).reshape(nA, r),
                         (B[:, None, :] * AtA[None, :, :]).reshape(nB, r)])
    S -= (PX @ WC_inv @ PX.T) * np.tile(CtC, (I + J, I + J))
    return 0.5 * (S + S.T)


def _diag_blocks(A: np.ndarray, B: np.ndarray, C: np.ndarray) -> np.ndarray:
    CtC = C.T @ C
    return np.concatenate([np.diag((B.T @ B) * CtC), np.diag((A.T @ A) * CtC)])


#: Memory budget (bytes) of the per-block intermediates of the weighted Gauss-Newton Gramian.
GRAMIAN_BLOCK_BYTES = 64 * 2**20
#: From this many parameters ``P = (I + J) r`` on, :meth:`WeightedData.gramian` forms the
#: products ``G_CC,k^-1 G_CX,k`` by batched matrix products instead of ``np.einsum``'s loops
#: (the same sums in another order, so equal to rounding): the Gramian of 8 x 8 with 2000
#: frequencies (``P = 128``, ``K = 4000``) took 0.52 s with the einsum, 0.34 s batched (one
#: BLAS thread, median of 7, interleaved, on a machine loaded by other jobs); the Schur
#: complement's sum is then a symmetric rank-k update through the Cholesky factors of
#: ``G_CC^-1`` (half the flops of the product: 95 -> 84 ms the Gramian there). The validation
#: pages' weighted fits have at most 84 parameters (their largest Gramian, 6 x 8 at rank 6
#: with 7980 stacked frequencies, 3.4e8 flops) and keep the einsum, bit for bit.
GRAMIAN_BATCHED_MIN_PARAMS = 100
#: Memory budget (bytes) of the per-block intermediates of that batched Gramian (at least
#: ``P / r`` frequency rows a block): 1 MiB stays in cache. Measured on random weighted
#: problems with paired weights (one BLAS thread, best of 3): 8 x 8 at rank 8 with 10^5
#: stacked frequencies 1.38 s with the 64 MiB blocks -> 0.99 s, 10 x 10 with 6 10^4
#: 1.96 -> 1.29 s, 16 x 16 with 4000 0.74 -> 0.68 s, 8 x 8 with 4000 0.070 -> 0.038 s; 20 x 20
#: with 4000 (``P = 800``, 40 rows a block) 1.83 -> 1.60 s. The Schur complement agrees with
#: the 64 MiB blocks' to about 5e-15 of its largest entry (the same sums, grouped otherwise).
GRAMIAN_BATCHED_BLOCK_BYTES = 2**20
#: Whether :meth:`WeightedData.gramian` limits BLAS to one thread. Measured as above, the
#: 64 MiB blocks on two cores (two threads -> one): 8 x 8 with 10^5 stacked frequencies
#: 3.11 -> 1.33 s, 10 x 10 with 6 10^4 3.73 -> 1.71 s, 16 x 16 with 4000 0.98 -> 0.64 s,
#: 20 x 20 with 4000 2.84 -> 1.88 s, and no slower on the small ones (6 x 8 at rank 6 with
#: 7980, 0.11 -> 0.09 s). The validation pages run on one thread already (``examples/_pinned.py``).
GRAMIAN_ONE_THREAD = True


#: Smallest Levenberg-Marquardt damping of a parameter, relative to the largest diagonal entry
#: of the Gramian: a parameter the data does not determine (the Gramian's diagonal about 0, as
#: the free scale of a rank-1 fit of a 1 x N slice) is damped like a weakly determined one
#: instead of taking a trial step of 1e290 and overflowing.
_DAMPING_FLOOR = float(np.finfo(float).eps)


#: Bounds of the first iteration's damping ``lam`` (the factor of ``diag(S)`` in Marquardt's
#: scaled form ``S + lam diag(S)``, a pure number): see :func:`_start_damping`. Above, the
#: rule in the data's units over-damps; below, the bound only keeps ``lam`` positive.
DAMPING_START_MIN = 2.0**-100
DAMPING_START_MAX = 2.0**10


def _start_damping(diag_max: float) -> float:
    """The first iteration's damping: ``1e-6 max diag(S)``, within ``[DAMPING_START_MIN,
    DAMPING_START_MAX]``.

    The rule ``1e-6 max diag(S)`` is in the data's units: ``lam`` multiplies ``diag(S)`` and
    is a pure number (Marquardt 1963), but ``max diag(S)`` grows with the square of the
    data's scale. Unbounded above, data in large units (a noisy plant with ``H`` about 1e9:
    ``lam`` about 1e15) took a first step so damped that its predicted decrease was below
    the objective's resolution, and the fit stopped at its start as stationary (0
    iterations, "converged", the GEVD start's error: 60 times the optimum's). From
    ``2^10`` (a first step about 1/1000 of a Gauss-Newton step) the adaptive update (a
    factor of at least 1/3 per accepted step) reaches the undamped regime in a few
    iterations, and the fit the same optimum in any units. The bound below only keeps
    ``lam`` positive, so that the multiplicative updates can raise it (29 rejected steps
    raise it by ``2^435``); a start that small takes Gauss-Newton steps, as the rule's
    small values do.

    Inside the bounds the rule is kept bit for bit. Measured: ``1e-14`` to ``5.4`` on the
    validation pages' fits, ``1e-3`` to ``63`` on the benchmarks' plants (paper, 8 x 8 to
    64 x 64; ``decouple``, ``robust_decouple`` and ``cpd``).
    """
    return min(max(1e-6 * diag_max, DAMPING_START_MIN), DAMPING_START_MAX)


def _damping_floor(d: np.ndarray) -> np.ndarray:
    """The Gramian's diagonal ``d`` with entries below ``eps * max(d)`` raised to that floor."""
    return np.maximum(d, _DAMPING_FLOOR * max(float(d.max()), 1e-300))


def _pcg(mv: Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]], g: np.ndarray,
         A: np.ndarray, B: np.ndarray, C: np.ndarray, lam: float, I: int, J: int, r: int,
         max_cg: int = 30, rtol: float = 1e-6, weight: float = 1.0) -> np.ndarray:
    """Block-Jacobi preconditioned CG on ``(S + lam D) x = g`` (Sorber et al. 2013).

    The blocks (and ``D``) are those of the unweighted Gramian times ``weight``
    (for weighted data its mean squared weight: an approximate but SPD
    preconditioner, and damping on the data's scale).
    """
    CtC = C.T @ C
    WA = (B.T @ B) * CtC * weight
    WB = (A.T @ A) * CtC * weight
    dA_diag = np.diag(WA)
    dB_diag = np.diag(WB)
    floor = _DAMPING_FLOOR * max(float(dA_diag.max()), float(dB_diag.max()), 1e-300)
    PA = np.linalg.inv(WA + lam * np.diag(np.maximum(dA_diag, floor)))
    PB = np.linalg.inv(WB + lam * np.diag(np.maximum(dB_diag, floor)))
    D = np.concatenate([np.tile(dA_diag, I), np.tile(dB_diag, J)])

    def op(x: np.ndarray) -> np.ndarray:
        yA, yB = mv(x[: I * r].reshape(I, r), x[I * r:].reshape(J, r))
        return np.concatenate([yA.ravel(), yB.ravel()]) + lam * D * x

    def prec(x: np.ndarray) -> np.ndarray:
        return np.concatenate([(x[: I * r].reshape(I, r) @ PA).ravel(),
                               (x[I * r:].reshape(J, r) @ PB).ravel()])

    x = np.zeros_like(g)
    res = g.copy()
    z = prec(res)
    p = z.copy()
    rz = float(res @ z)
    g0 = float(np.linalg.norm(g))
    for _ in range(max_cg):
        Ap = op(p)
        denom = float(p @ Ap)
        if denom <= 0:
            break
        alpha = rz / denom
        x += alpha * p
        res -= alpha * Ap
        if float(np.linalg.norm(res)) <= rtol * g0:
            break
        z = prec(res)
        rz_new = float(res @ z)
        p = z + (rz_new / rz) * p
        rz = rz_new
    return x
