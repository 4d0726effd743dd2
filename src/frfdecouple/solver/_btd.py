"""Block term decomposition in multilinear rank-``(L_k, L_k, .)`` terms: :func:`btd`.

The model of a real 3-way array ``X`` (``I x J x K``) is

    X ~ sum_k D_k x1 A_k x2 B_k,

``A_k`` ``(I, L_k)``, ``B_k`` ``(J, L_k)`` and a core ``D_k`` ``(L_k, L_k, K)``
whose third mode is unrestricted. Unfolded along the third mode this is
``X3 ~ M C^T`` with ``M = [kron(A_1, B_1), ..., kron(A_n, B_n)]`` (``I J x R``,
``R = sum L_k^2``) and ``C`` (``K x R``) the unfolded cores: linear in ``C``,
which is eliminated (variable projection) exactly as for the CPD (the CPD is
the case ``L_k = 1``). Generic: nothing here knows about control engineering.

The objective in ``(A, B)`` depends on the data only through the Gram matrix
of the unfolding, so an unweighted fit is solved on a lossless core (the
thin SVD ``X3 = U s V^T`` gives the core ``U s``, at most ``I J`` long in the
third mode), and weighted fits on the data themselves.
"""

from __future__ import annotations

import itertools
import logging
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .._errors import as_float_array, check_finite, check_int, check_real
from .._scaling import pow2_unit
from ._cpd import _blas_threads, cpd

__all__ = ["btd", "BTDResult", "MAX_GROUPINGS"]

log = logging.getLogger("frfdecouple.solver")

#: Largest number of ways of grouping the initial directions into blocks that are
#: scored one by one; beyond it the first this many (in a fixed order) are scored.
MAX_GROUPINGS = 2000

#: Largest cost (multiply-adds) of scoring the groupings of a weighted start on the weighted
#: objective; above it they are scored on the unweighted problem (:func:`_scoring_problem`).
#: Small block plants stay well below it (4 x 4 x 2000 in blocks (2, 1, 1): 3e7).
GROUPING_MAX_FLOPS = 2e10

#: A fit whose relative error ends below this gets the least-squares third-mode cores
#: without the ridge of the iterations (:meth:`_Problem.project_exact`), kept when lower.
EXACT_BELOW = 1e-8

#: Largest memory (bytes) of the per-iteration Jacobian products (``R K P`` floats);
#: a larger problem is refused with the sizes named (the BTD targets plants with a
#: few dozen channels at most).
MAX_WORK_BYTES = 1 << 29


@dataclass(frozen=True)
class BTDResult:
    """Result of a block term decomposition ``X ~ sum_k D_k x1 A_k x2 B_k``.

    Attributes
    ----------
    factors : tuple of (ndarray, ndarray, ndarray)
        One ``(A_k, B_k, D_k)`` per block, shapes ``(I, L_k)``, ``(J, L_k)``,
        ``(L_k, L_k, K)``. ``A_k`` and ``B_k`` have orthonormal columns (QR of
        each block, the sign of each ``R`` diagonal positive); ``D_k`` carries
        the scale. Within a block the decomposition is unique only up to
        ``A_k -> A_k M_k``, ``B_k -> B_k N_k``, ``D_k -> D_k x1 M_k^-1 x2
        N_k^-1``: a caller fixes that freedom by its own convention.
    blocks : tuple of int
        The block sizes ``L_k`` in the order given.
    rel_error : float
        ``||W * (X - model)|| / ||W * X||`` on the full data (``W = 1``
        unweighted).
    n_iter : int
        Levenberg-Marquardt iterations.
    converged : bool
        Whether the tolerance was met before ``max_iter``.
    history : tuple of float
        Relative error after each iteration (the start first).
    init : str
        ``"gevd"``, ``"cpd"`` or ``"given"``: where the accepted start came from
        (``"gevd-data"``: a weighted fit's start from the pencil of the data themselves,
        not of the weighted data; see :func:`btd`).
    compressed : int or None
        Length of the third mode of the lossless core the fit ran on (``None``:
        the data themselves).
    seconds : float
        Wall time.
    """

    factors: tuple[tuple[np.ndarray, np.ndarray, np.ndarray], ...] = field(repr=False)
    blocks: tuple[int, ...]
    rel_error: float
    n_iter: int
    converged: bool
    history: tuple[float, ...] = field(repr=False)
    init: str = "gevd"
    compressed: int | None = None
    seconds: float = 0.0

    @property
    def A(self) -> np.ndarray:
        """``[A_1, ..., A_n]``, shape ``(I, sum L_k)``."""
        return np.concatenate([f[0] for f in self.factors], axis=1)

    @property
    def B(self) -> np.ndarray:
        """``[B_1, ..., B_n]``, shape ``(J, sum L_k)``."""
        return np.concatenate([f[1] for f in self.factors], axis=1)

    def reconstruct(self) -> np.ndarray:
        """The model ``sum_k D_k x1 A_k x2 B_k``, shape ``(I, J, K)``."""
        return sum(np.einsum("ia,jb,abk->ijk", A, B, D, optimize=True)
                   for A, B, D in self.factors)  # type: ignore[return-value]

    def summary(self) -> str:
        """A readable one-line account of the fit (the text of ``str(result)``)."""
        return str(self)

    def __str__(self) -> str:
        A, B, D = self.factors[0]
        comp = "" if self.compressed is None else f", core of length {self.compressed}"
        return (f"BTD in rank-(L, L, .) blocks {self.blocks} of a {A.shape[0]}x{B.shape[0]}x"
                f"{D.shape[2]} tensor (init {self.init}{comp}): relative error "
                f"{self.rel_error:.3e} after {self.n_iter} iterations, "
                f"converged={self.converged}, {self.seconds:.3g} s")


# -- the model and its derivatives --------------------------------------------------------
def _offsets(blocks: Sequence[int]) -> tuple[list[slice], list[slice]]:
    """Column slices of each block in ``A``/``B`` (``L_k`` wide) and in ``M``/``C`` (``L_k^2``)."""
    cols, cores = [], []
    c = q = 0
    for L in blocks:
        cols.append(slice(c, c + L))
        cores.append(slice(q, q + L * L))
        c += L
        q += L * L
    return cols, cores


def _design(A: np.ndarray, B: np.ndarray, blocks: Sequence[int]) -> np.ndarray:
    """``M = [kron(A_k, B_k)]``, ``(I J, R)``: row ``i J + j``, column ``a L_k + b`` of block k."""
    cols, _ = _offsets(blocks)
    return np.concatenate([np.kron(A[:, s], B[:, s]) for s in cols], axis=1)


class _Problem:
    """The data of a (weighted) fit as the ``(I J, K)`` unfolding and squared weights."""

    def __init__(self, X: np.ndarray, W: np.ndarray | None, blocks: tuple[int, ...]) -> None:
        I, J, K = X.shape
        self.shape = (I, J, K)
        self.blocks = blocks
        self.X3 = np.ascontiguousarray(X.reshape(I * J, K))
        self.W2 = None if W is None else np.ascontiguousarray((W * W).reshape(I * J, K))
        WX = self.X3 if self.W2 is None else self.W2 * self.X3
        self.norm2 = float(np.vdot(WX, self.X3))

    def project(self, M: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Optimal ``C`` (``K x R``) for the design ``M`` and the Cholesky factors of its Gramians.

        Returns ``(C, L)`` with ``L`` ``(1, R, R)`` (unweighted: one Gramian) or
        ``(K, R, R)`` (one per third-mode index), lower triangular.
        """
        R = M.shape[1]
        if self.W2 is None:
            G = M.T @ M
            rhs = M.T @ self.X3  # (R, K)
        else:
            G = np.einsum("pc,pk,pd->kcd", M, self.W2, M, optimize=True)
            rhs = M.T @ (self.W2 * self.X3)
        # a tiny relative ridge keeps a rank-deficient design (colinear blocks) solvable
        tr = np.maximum(np.einsum("...cc->...", G), 1e-300)
        G = G + np.multiply.outer(tr * 1e-14, np.eye(R))
        Lc = np.linalg.cholesky(G)
        if self.W2 is None:
            C = np.linalg.solve(Lc.T, np.linalg.solve(Lc, rhs)).T
            return C, Lc[None]
        y = np.linalg.solve(Lc, rhs.T[..., None])
        return np.linalg.solve(np.swapaxes(Lc, 1, 2), y)[..., 0], Lc

    def project_exact(self, M: np.ndarray) -> np.ndarray:
        """The least-squares ``C`` for ``M`` without :meth:`project`'s ridge: the minimum-norm
        solution (each Gramian's pseudo-inverse, eigenvalues below ``R eps`` of its largest
        cut). The ridge (``1e-14`` of the trace) holds fits of exact block data at about
        ``5e-14``; this ``C`` reaches the rounding floor."""
        R = M.shape[1]
        if self.W2 is None:
            G = (M.T @ M)[None]
            rhs = (M.T @ self.X3).T[:, None, :]  # (K, 1, R)
        else:
            G = np.einsum("pc,pk,pd->kcd", M, self.W2, M, optimize=True)
            rhs = (M.T @ (self.W2 * self.X3)).T[:, None, :]
        w, V = np.linalg.eigh(G)
        keep = w > (R * np.finfo(float).eps) * w[:, -1:]
        inv = np.where(keep, 1.0 / np.where(keep, w, 1.0), 0.0)
        # C[k] = V diag(inv) V^T rhs[k], by batched products (V shared when unweighted)
        y = np.matmul(rhs, V) * inv[:, None, :]
        return np.matmul(y, np.swapaxes(V, -1, -2))[:, 0, :]

    def residual(self, M: np.ndarray, C: np.ndarray) -> np.ndarray:
        """``model - X`` as the ``(I J, K)`` unfolding."""
        return M @ C.T - self.X3

    def objective(self, E: np.ndarray) -> float:
        """``0.5 ||W * E||^2``."""
        return 0.5 * float(np.vdot(E, E if self.W2 is None else self.W2 * E))


def _partials(A: np.ndarray, B: np.ndarray, C: np.ndarray, blocks: Sequence[int]
              ) -> tuple[np.ndarray, np.ndarray]:
    """``Y_A[j, k, a] = sum_b B[j, b] D[a, b, k]`` and ``Y_B[i, k, b] = sum_a A[i, a] D[a, b, k]``.

    The derivative of the model entry ``(i, j, k)`` with respect to ``A[i', a]``
    is ``delta(i, i') Y_A[j, k, a]`` (``a`` and ``b`` in the same block), and
    with respect to ``B[j', b]`` it is ``delta(j, j') Y_B[i, k, b]``.
    """
    I, J, K = A.shape[0], B.shape[0], C.shape[0]
    r = A.shape[1]
    YA = np.empty((J, K, r))
    YB = np.empty((I, K, r))
    cols, cores = _offsets(blocks)
    for L, s, q in zip(blocks, cols, cores, strict=True):
        D = C[:, q].reshape(K, L, L)  # D[k, a, b]
        YA[:, :, s] = np.einsum("jb,kab->jka", B[:, s], D)
        YB[:, :, s] = np.einsum("ia,kab->ikb", A[:, s], D)
    return YA, YB


def gradient_and_gramian(prob: _Problem, A: np.ndarray, B: np.ndarray, C: np.ndarray,
                         Lc: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Gradient in ``(vec A, vec B)`` and the Gauss-Newton Gramian with ``C`` eliminated.

    ``g = J_t^T W^2 (model - X)`` and ``S = J_t^T W^2 J_t - F^T G^-1 F`` summed
    over the third mode, ``J_t`` the Jacobian in the parameters ``t = (vec A,
    vec B)`` (row-major: ``A[i, a]`` is parameter ``i r + a``), ``G_k = M^T
    W_k^2 M`` and ``F_k = M^T W_k^2 J_t``: the Schur complement of the full
    Gauss-Newton system onto ``t`` (Kaufman's variable-projection Gramian).
    Built from the structure of the Jacobian, never assembled: ``O(I J K r^2 +
    R K P^2)`` for ``P = (I + J) r`` parameters.
    """
    I, J, K = prob.shape
    r = A.shape[1]
    blocks = prob.blocks
    YA, YB = _partials(A, B, C, blocks)
    M = _design(A, B, blocks)
    E = prob.residual(M, C)  # (I J, K)
    W2 = prob.W2
    WE = (E if W2 is None else W2 * E).reshape(I, J, K)
    gA = np.einsum("ijk,jka->ia", WE, YA, optimize=True)
    gB = np.einsum("ijk,ikb->jb", WE, YB, optimize=True)
    g = np.concatenate([gA.ravel(), gB.ravel()])
    P = (I + J) * r
    S = np.zeros((P, P))
    nA = I * r
    if W2 is None:
        YAf = YA.reshape(J * K, r)
        YBf = YB.reshape(I * K, r)
        GAA = YAf.T @ YAf
        GBB = YBf.T @ YBf
        for i in range(I):
            S[i * r:(i + 1) * r, i * r:(i + 1) * r] = GAA
        for j in range(J):
            S[nA + j * r:nA + (j + 1) * r, nA + j * r:nA + (j + 1) * r] = GBB
        GAB = np.einsum("jka,ikb->iajb", YA, YB, optimize=True).reshape(nA, J * r)
        w3 = None
    else:
        w3 = W2.reshape(I, J, K)
        GAA3 = np.einsum("ijk,jka,jkc->iac", w3, YA, YA, optimize=True)
        GBB3 = np.einsum("ijk,ikb,ikc->jbc", w3, YB, YB, optimize=True)
        for i in range(I):
            S[i * r:(i + 1) * r, i * r:(i + 1) * r] = GAA3[i]
        for j in range(J):
            S[nA + j * r:nA + (j + 1) * r, nA + j * r:nA + (j + 1) * r] = GBB3[j]
        GAB = np.einsum("ijk,jka,ikb->iajb", w3, YA, YB, optimize=True).reshape(nA, J * r)
    S[:nA, nA:] = GAB
    S[nA:, :nA] = GAB.T
    # F_k[c, (i, a)] = sum_j M[(i, j), c] W2[i, j, k] Y_A[j, k, a]; likewise for B
    R = M.shape[1]
    M3 = M.reshape(I, J, R)
    if w3 is None:
        FA = np.einsum("ijc,jka->kcia", M3, YA, optimize=True)
        FB = np.einsum("ijc,ikb->kcjb", M3, YB, optimize=True)
    else:
        FA = np.einsum("ijc,ijk,jka->kcia", M3, w3, YA, optimize=True)
        FB = np.einsum("ijc,ijk,ikb->kcjb", M3, w3, YB, optimize=True)
    F = np.concatenate([FA.reshape(K, R, nA), FB.reshape(K, R, J * r)], axis=2)  # (K, R, P)
    if Lc.shape[0] == 1:  # one Gramian: L^-1 applied to every F_k at once
        Zf = np.linalg.solve(Lc[0], F.transpose(1, 0, 2).reshape(R, K * P)).reshape(R * K, P)
    else:
        Zf = np.linalg.solve(Lc, F).reshape(K * R, P)  # L_k^-1 F_k
    S -= Zf.T @ Zf
    return g, 0.5 * (S + S.T)


def _orthonormal_blocks(A: np.ndarray, blocks: Sequence[int]) -> np.ndarray:
    """QR of each block of columns, the signs of ``R``'s diagonal made positive."""
    out = np.empty_like(A)
    cols, _ = _offsets(blocks)
    for s in cols:
        Q, Rm = np.linalg.qr(A[:, s])
        sg = np.sign(np.diag(Rm))
        sg[sg == 0] = 1.0
        out[:, s] = Q * sg
    return out


def _evaluate(prob: _Problem, A: np.ndarray, B: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray, float]:
    M = _design(A, B, prob.blocks)
    C, Lc = prob.project(M)
    return C, Lc, prob.objective(prob.residual(M, C))


def _lm(prob: _Problem, A: np.ndarray, B: np.ndarray, *, max_iter: int, tol: float,
        callback: Callable[[int, float], None] | None
        ) -> tuple[np.ndarray, np.ndarray, int, bool, list[float]]:
    """Levenberg-Marquardt on ``(A, B)`` with ``C`` eliminated; the blocks re-orthonormalised.

    The objective is invariant under ``A_k -> A_k M_k``, ``B_k -> B_k N_k``, so
    the Gramian is singular along those directions; the damping makes every
    step well defined and the QR after each accepted step removes the drift
    along them. Damping update after Madsen, Nielsen and Tingleff (2004), 3.2.
    """
    blocks = prob.blocks
    I, J, _ = prob.shape
    r = A.shape[1]
    A = _orthonormal_blocks(A, blocks)
    B = _orthonormal_blocks(B, blocks)
    C, Lc, f = _evaluate(prob, A, B)
    norm2 = prob.norm2
    history = [float(np.sqrt(2 * f / norm2))]
    lam = -1.0
    nu = 2.0
    converged = False
    floor = 0.5 * (16 * np.finfo(float).eps) ** 2 * norm2
    it = 0
    while it < max_iter:
        if f <= floor:
            converged = True
            break
        g, S = gradient_and_gramian(prob, A, B, C, Lc)
        dmax = float(np.max(np.diag(S)))
        if lam < 0:
            lam = 1e-3 * max(dmax, 1e-300)
        lam = max(lam, 1e-15 * dmax)
        accepted = False
        while not accepted:
            try:
                step = np.linalg.solve(S + lam * np.eye(S.shape[0]), -g)
            except np.linalg.LinAlgError:
                step = np.zeros_like(g)
            if not np.all(np.isfinite(step)):
                step = np.zeros_like(g)
            pred = -float(g @ step) - 0.5 * float(step @ S @ step)
            A1 = A + step[:I * r].reshape(I, r)
            B1 = B + step[I * r:].reshape(J, r)
            C1, Lc1, f1 = _evaluate(prob, A1, B1)
            gain = (f - f1) / pred if pred > 0 else -1.0
            if f1 < f and gain > 0:
                accepted = True
                lam *= max(1.0 / 3.0, 1.0 - (2.0 * gain - 1.0) ** 3)
                nu = 2.0
            else:
                lam *= nu
                nu *= 2.0
                if lam > 1e16 * max(dmax, 1e-300) or nu > 2.0**60:
                    break
        it += 1
        if not accepted:
            history.append(history[-1])
            converged = True  # no descent direction left at working precision
            break
        rel_dec = (f - f1) / max(f, 1e-300)
        step_rel = float(np.linalg.norm(step)) / max(
            float(np.sqrt(np.sum(A * A) + np.sum(B * B))), 1e-300)
        A = _orthonormal_blocks(A1, blocks)
        B = _orthonormal_blocks(B1, blocks)
        C, Lc, f = _evaluate(prob, A, B)
        history.append(float(np.sqrt(max(2 * f, 0.0) / norm2)))
        if callback is not None:
            callback(it, history[-1])
        if rel_dec < tol or step_rel < tol:
            converged = True
            break
    return A, B, it, converged, history


# -- starts ------------------------------------------------------------------------------
def _leading(M: np.ndarray, r: int) -> np.ndarray:
    U, _, _ = np.linalg.svd(M, full_matrices=False)
    return U[:, :r]


def _units_from_eig(w: np.ndarray, V: np.ndarray) -> tuple[np.ndarray, list[list[int]]]:
    """Real basis of eigenvectors and its units: a conjugate pair (Re, Im) is one unit of two."""
    n = V.shape[1]
    out = np.empty((V.shape[0], n))
    units: list[list[int]] = []
    k = 0
    while k < n:
        if abs(w[k].imag) > 1e-12 * max(1.0, abs(w[k])) and k + 1 < n:
            out[:, k] = V[:, k].real
            out[:, k + 1] = V[:, k].imag
            units.append([k, k + 1])
            k += 2
        else:
            out[:, k] = V[:, k].real
            units.append([k])
            k += 1
    return out, units


def _groupings(units: list[list[int]], blocks: Sequence[int]) -> Iterator[list[list[int]]]:
    """Every assignment of the units to the blocks that fills each block exactly.

    Blocks of equal size are interchangeable: each grouping is produced once
    (the groups of equal-size blocks in increasing order of their first unit).
    """
    sizes = [len(u) for u in units]

    def rec(b: int, free: tuple[int, ...], prev_first: int) -> Iterator[list[list[int]]]:
        if b == len(blocks):
            if not free:
                yield []
            return
        L = blocks[b]
        same_as_prev = b > 0 and blocks[b - 1] == L
        for n in range(1, L + 1):
            for combo in itertools.combinations(free, n):
                if sum(sizes[u] for u in combo) != L:
                    continue
                if same_as_prev and combo[0] < prev_first:
                    continue
                rest = tuple(u for u in free if u not in combo)
                for tail in rec(b + 1, rest, combo[0]):
                    yield [[i for u in combo for i in units[u]]] + tail

    yield from rec(0, tuple(range(len(units))), -1)


def _b_from_a(T: np.ndarray, A: np.ndarray, blocks: Sequence[int]) -> np.ndarray:
    """Best ``B`` for a grouped ``A``: per block, the dominant mode-2 subspace of ``pinv(A) T``."""
    I, J, K = T.shape
    Rm = (np.linalg.pinv(A) @ T.reshape(I, J * K)).reshape(A.shape[1], J, K)
    cols, _ = _offsets(blocks)
    B = np.empty((J, A.shape[1]))
    for L, s in zip(blocks, cols, strict=True):
        Bk = Rm[s].transpose(1, 0, 2).reshape(J, L * K)
        B[:, s] = _leading(Bk, L)
    return B


def _scoring_problem(prob: _Problem, T: np.ndarray, n_groupings: int) -> _Problem:
    """The problem the groupings of a start are scored on: ``prob`` itself, unless it is
    weighted and scoring ``n_groupings`` on it would cost more than
    ``GROUPING_MAX_FLOPS`` (each score is a weighted projection, ``I J K R^2``
    multiply-adds: 2000 groupings of a 12 x 12 x 1000 plant in blocks (4, 4, 4) took 550 s);
    then the unweighted problem of ``T``, the tensor whose directions are grouped (its
    lossless core: one Gramian a score)."""
    if prob.W2 is None:
        return prob
    I, J, K = prob.shape
    R = sum(L * L for L in prob.blocks)
    if float(n_groupings) * I * J * K * R * R <= GROUPING_MAX_FLOPS:
        return prob
    core, _ = _lossless_core(np.ascontiguousarray(T))
    return _Problem(core, None, prob.blocks)


def _best_grouping(prob: _Problem, T: np.ndarray, A: np.ndarray, B: np.ndarray | None,
                   units: list[list[int]], blocks: tuple[int, ...]
                   ) -> tuple[float, np.ndarray, np.ndarray] | None:
    """Score every grouping of the start's directions into blocks by the eliminated objective
    (of the problem :func:`_scoring_problem` chooses)."""
    best: tuple[float, np.ndarray, np.ndarray] | None = None
    groupings = list(itertools.islice(_groupings(units, blocks), MAX_GROUPINGS + 1))
    if len(groupings) > MAX_GROUPINGS:
        log.info("btd: more than %d groupings of the start; scored the first ones",
                 MAX_GROUPINGS)
        del groupings[MAX_GROUPINGS:]
    scorer = _scoring_problem(prob, T, len(groupings))
    for grouping in groupings:
        order = [i for g in grouping for i in g]
        Ag = A[:, order]
        Bg = _b_from_a(T, Ag, blocks) if B is None else B[:, order]
        try:
            _, _, f = _evaluate(scorer, _orthonormal_blocks(Ag, blocks),
                                _orthonormal_blocks(Bg, blocks))
        except np.linalg.LinAlgError:
            continue
        if np.isfinite(f) and (best is None or f < best[0]):
            best = (f, Ag, Bg)
    if best is not None and scorer is not prob:  # the chosen one's own (weighted) objective,
        # so that the scores of several starts compare on the problem they are fitted on
        try:
            f = _evaluate(prob, _orthonormal_blocks(best[1], blocks),
                          _orthonormal_blocks(best[2], blocks))[2]
        except np.linalg.LinAlgError:
            return None
        best = (f, best[1], best[2]) if np.isfinite(f) else None
    return best


def _gevd_start(prob: _Problem, T: np.ndarray, blocks: tuple[int, ...],
                rng: np.random.Generator, n_try: int = 3
                ) -> tuple[float, np.ndarray, np.ndarray] | None:
    """Algebraic start: eigenvectors of a pencil of two slice combinations, grouped into blocks.

    Project both small modes on their dominant ``r``-dimensional subspaces;
    two combinations of the third-mode slices give ``S1 = A D1 B^T`` and
    ``S2 = A D2 B^T`` with block-diagonal ``D1``, ``D2``; the eigenvectors of
    ``S1^T`` against ``S2^T`` are the columns of ``A^-T`` up to a transform
    within each block (De Lathauwer 2008, Part II; exact for exact data when
    the blocks' eigenvalues differ). A complex pair can only belong to one
    block; the grouping of the eigenvectors into blocks is chosen by the
    objective (every grouping scored), and ``B`` follows from ``A``.
    """
    import scipy.linalg

    I, J, K = T.shape
    r = sum(blocks)
    if r > I or r > J or K < 2:
        return None
    U1 = _leading(T.reshape(I, J * K), r)
    U2 = _leading(T.transpose(1, 0, 2).reshape(J, I * K), r)
    T1 = (U1.T @ T.reshape(I, J * K)).reshape(r, J, K)
    Tp = np.ascontiguousarray((T1.transpose(0, 2, 1) @ U2).transpose(0, 2, 1))
    _, _, Vt = np.linalg.svd(Tp.reshape(r * r, K), full_matrices=False)
    V = Vt[: min(sum(L * L for L in blocks), K)].T
    best: tuple[float, np.ndarray, np.ndarray] | None = None
    for t in range(n_try):
        if t == 0 and V.shape[1] >= 2:
            w1, w2 = V[:, 1], V[:, 0]
        else:
            w1 = V @ rng.standard_normal(V.shape[1])
            w2 = V @ rng.standard_normal(V.shape[1])
        S1, S2 = Tp @ w1, Tp @ w2
        try:
            w, X = scipy.linalg.eig(S1.T, S2.T, check_finite=False)
        except (np.linalg.LinAlgError, ValueError):
            continue
        if not np.all(np.isfinite(w)):
            continue
        Xr, units = _units_from_eig(w, X)
        try:
            A = U1 @ np.linalg.inv(Xr.T)
        except np.linalg.LinAlgError:
            continue
        got = _best_grouping(prob, T, A, None, units, blocks)
        if got is not None and (best is None or got[0] < best[0]):
            best = got
    return best


def _cpd_start(prob: _Problem, T: np.ndarray, blocks: tuple[int, ...], seed: int
               ) -> tuple[float, np.ndarray, np.ndarray] | None:
    """Start from a rank-``r`` CPD of the core, its components grouped into blocks."""
    r = sum(blocks)
    try:
        res = cpd(T, r, seed=seed, max_iter=200)
    except (ValueError, np.linalg.LinAlgError):
        return None
    A, B, _ = res.factors
    return _best_grouping(prob, T, A, B, [[m] for m in range(r)], blocks)


# -- validation and the public entry point ------------------------------------------------
def _validate(X: Any, blocks: Any, weights: Any, init: Any, max_iter: Any, tol: Any,
              callback: Any = None) -> tuple[np.ndarray, tuple[int, ...], np.ndarray | None]:
    X = as_float_array(X, "X")
    if X.ndim != 3:
        raise ValueError(f"X must be a real 3-way array (I, J, K), got {X.ndim}-D shape {X.shape}")
    if min(X.shape) < 1:
        raise ValueError(f"X must not have an empty mode, got shape {X.shape}")
    check_finite(X, "X")
    if not np.any(X):
        raise ValueError("X is all zero: there is nothing to decompose")
    if isinstance(blocks, np.ndarray) and blocks.ndim == 1:
        blocks = blocks.tolist()  # an integer array such as np.array([2, 1]) was refused
    if isinstance(blocks, (int, np.integer)) or not isinstance(blocks, Sequence) or not blocks:
        raise TypeError(f"blocks must be a non-empty sequence of block sizes such as (2, 1), "
                        f"got {blocks!r}")
    sizes = tuple(check_int(L, "block size", minimum=1) for L in blocks)
    I, J, _ = X.shape
    if sum(sizes) > min(I, J):
        raise ValueError(
            f"blocks {sizes} need sum L_k = {sum(sizes)} <= min(I, J) = {min(I, J)} for a "
            f"{I}x{J}x{X.shape[2]} tensor (the block columns of A and of B must be independent)")
    # a string compared with the names: ``init in (...)`` with an array raised numpy's
    # "the truth value of an array is ambiguous"
    if not ((isinstance(init, str) and init in ("auto", "gevd", "cpd"))
            or isinstance(init, (tuple, list))):
        what = (f"an array of shape {np.shape(init)}" if isinstance(init, np.ndarray)
                else repr(init))
        raise ValueError(f"init must be 'auto', 'gevd', 'cpd' or a pair of factors (A, B), "
                         f"got {what}")
    check_int(max_iter, "max_iter", minimum=1)
    check_real(tol, "tol", nonnegative=True)
    if callback is not None and not callable(callback):
        raise TypeError(f"callback must be callable (iteration, rel_error), got "
                        f"{type(callback).__name__}")
    W = None
    if weights is not None:
        W = as_float_array(weights, "weights")
        if W.shape != X.shape:
            raise ValueError(f"weights must have the shape of X {X.shape}, got {W.shape}")
        check_finite(W, "weights")
        if np.any(W < 0):
            raise ValueError("weights must be non-negative")
        # entry by entry, not W * X: the product underflows to zero (or overflows) for data
        # and weights in units far from 1, which the fit itself handles by exact scaling
        if not np.any((W != 0) & (X != 0)):
            raise ValueError("weights * X is all zero: the weights leave nothing to fit")
    return np.ascontiguousarray(X), sizes, W


def _lossless_core(X: np.ndarray) -> tuple[np.ndarray, int | None]:
    """``U s`` of the thin SVD of the ``(I J, K)`` unfolding when it is shorter than ``K``."""
    I, J, K = X.shape
    if I * J >= K:
        return X, None
    U, s, _ = np.linalg.svd(X.reshape(I * J, K), full_matrices=False)
    return np.ascontiguousarray((U * s).reshape(I, J, I * J)), I * J


def btd(
    X: Any,
    blocks: Sequence[int],
    *,
    weights: Any = None,
    init: str | tuple[np.ndarray, np.ndarray] = "auto",
    max_iter: int = 200,
    tol: float = 1e-12,
    seed: int = 0,
    callback: Callable[[int, float], None] | None = None,
) -> BTDResult:
    """Real block term decomposition of a 3-way array in rank-``(L_k, L_k, .)`` terms.

    Minimises ``sum (weights * (X - sum_k D_k x1 A_k x2 B_k))**2`` over real
    ``A_k`` ``(I, L_k)``, ``B_k`` ``(J, L_k)``, ``D_k`` ``(L_k, L_k, K)``. With
    every ``L_k = 1`` it is the CPD of :func:`frfdecouple.cpd`.

    Parameters
    ----------
    X : array_like, shape (I, J, K)
        Real data.
    blocks : sequence of int
        Block sizes ``L_k >= 1`` with ``sum L_k <= min(I, J)``.
    weights : array_like, shape (I, J, K), optional
        Non-negative residual weights (``1/sigma`` for the maximum-likelihood
        fit). A weighted fit runs on the data, not on a core.
    init : {"auto", "gevd", "cpd"} or (A, B)
        ``"gevd"``: the algebraic start of a pencil of two slice combinations
        (see Notes); ``"cpd"``: a rank-``sum L_k`` CPD of the core with its
        components grouped into blocks; ``"auto"`` (default): both, refined,
        the better kept (a weighted fit that is not exact also refines the
        pencil of ``X`` itself, kept when it lowers the error); or given
        ``A`` ``(I, sum L_k)`` and ``B``
        ``(J, sum L_k)``, columns in block order.
    max_iter : int
        Levenberg-Marquardt iteration cap (per start).
    tol : float
        Stop when the relative decrease of the objective or the relative step
        falls below ``tol``, or the relative error reaches ``16 eps``.
    seed : int
        Seed of the random slice combinations and of the CPD start.
    callback : callable, optional
        ``callback(iteration, rel_error)`` after each accepted iteration.

    Returns
    -------
    BTDResult

    Raises
    ------
    ValueError
        For ``X`` that is not 3-way or holds NaN/Inf, block sizes that are not positive
        or exceed the data, an unknown ``init``, and other invalid options.
    TypeError
        For a non-numeric ``X`` and options of the wrong type.

    Notes
    -----
    The third mode is eliminated by variable projection; the Gauss-Newton
    system in ``(A, B)`` is the Schur complement of the full one (built from
    the Jacobian's structure, tested against an assembled Jacobian), damped
    by Levenberg-Marquardt. The objective does not change under ``A_k -> A_k
    M_k``, ``B_k -> B_k N_k``: those are the decomposition's own freedom, and
    after each step every block is brought back to orthonormal columns.
    Cost per iteration ``O(I J K r^2 + R K P^2)`` with ``P = (I + J) r``,
    ``R = sum L_k^2`` (``K <= I J`` for an unweighted fit, which runs on the
    lossless core): meant for plants of a few dozen channels at most.

    Uniqueness (De Lathauwer 2008, Part II): for ``A``, ``B`` of full column
    rank the decomposition is essentially unique (up to the order of equal
    blocks and the transforms within each block) when the blocks' third-mode
    cores are generic, in particular when no block is itself a sum of
    smaller blocks.

    References
    ----------
    L. De Lathauwer, "Decompositions of a higher-order tensor in block terms
    -- Part I: lemmas for partitioned matrices", "Part II: definitions and
    uniqueness", "Part III: alternating least squares algorithms", SIAM J.
    Matrix Anal. Appl. 30(3) (2008) 1022-1032, 1033-1066, 1067-1083.
    L. Sorber, M. Van Barel, L. De Lathauwer, "Optimization-based algorithms
    for tensor decompositions: canonical polyadic decomposition,
    decomposition in rank-(Lr, Lr, 1) terms, and a new generalization", SIAM
    J. Optim. 23 (2013) 695-720 (Gauss-Newton for block terms; Tensorlab's
    ``btd_nls``). G. H. Golub and V. Pereyra, "Separable nonlinear least
    squares: the variable projection method and its applications", Inverse
    Problems 19 (2003) R1-R26.

    Examples
    --------
    >>> import numpy as np
    >>> from frfdecouple import btd
    >>> rng = np.random.default_rng(0)
    >>> A, B = rng.standard_normal((4, 3)), rng.standard_normal((5, 3))
    >>> D2, D1 = rng.standard_normal((2, 2, 60)), rng.standard_normal((1, 1, 60))
    >>> X = (np.einsum("ia,jb,abk->ijk", A[:, :2], B[:, :2], D2, optimize=True)
    ...      + np.einsum("ia,jb,abk->ijk", A[:, 2:], B[:, 2:], D1, optimize=True))
    >>> res = btd(X, (2, 1))
    >>> res.rel_error < 1e-12, res.blocks
    (True, (2, 1))
    """
    t0 = time.perf_counter()
    X, sizes, W = _validate(X, blocks, weights, init, max_iter, tol, callback)
    seed = check_int(seed, "seed", minimum=0)
    with _blas_threads(X.size):
        return _btd(X, sizes, W, init=init, max_iter=max_iter, tol=tol, seed=seed,
                    callback=callback, t0=t0)


def _btd(X: np.ndarray, sizes: tuple[int, ...], W: np.ndarray | None, *, init: Any,
         max_iter: int, tol: float, seed: int, callback: Callable[[int, float], None] | None,
         t0: float) -> BTDResult:
    unit = pow2_unit(X)
    X = X / unit  # exact: the squares neither overflow nor underflow
    if W is not None:
        W = W / pow2_unit(W)
    I, J, K = X.shape
    r = sum(sizes)
    R = sum(L * L for L in sizes)
    if W is None:
        T, compressed = _lossless_core(X)
    else:
        T, compressed = X, None
    work = 8 * R * T.shape[2] * (I + J) * r
    if work > MAX_WORK_BYTES:
        raise ValueError(
            f"a BTD with blocks {sizes} of a {I}x{J}x{K} tensor"
            f"{' (weighted)' if W is not None else ''} "
            f"needs about {work / 2**20:.0f} MiB per iteration (limit "
            f"{MAX_WORK_BYTES / 2**20:.0f} MiB): use fewer channels, fewer frequencies for a "
            "weighted fit, or no weights")
    prob = _Problem(T, W, sizes)
    rng = np.random.default_rng(seed)
    starts: list[tuple[str, np.ndarray, np.ndarray]] = []
    if isinstance(init, (tuple, list)):
        if len(init) != 2:
            raise ValueError("init factors must be a pair (A, B)")
        A0 = as_float_array(init[0], "init A")
        B0 = as_float_array(init[1], "init B")
        if A0.shape != (I, r) or B0.shape != (J, r):
            raise ValueError(f"init factors must have shapes {(I, r)} and {(J, r)}, got "
                             f"{A0.shape} and {B0.shape}")
        check_finite(A0, "init A")
        check_finite(B0, "init B")
        starts.append(("given", A0, B0))
    else:
        Tz = T if W is None else T * W
        if init in ("auto", "gevd"):
            got = _gevd_start(prob, Tz, sizes, rng)
            if got is not None:
                starts.append(("gevd", got[1], got[2]))
        if init == "cpd" or (init == "auto") or not starts:
            got = _cpd_start(prob, Tz, sizes, seed)
            if got is not None:
                starts.append(("cpd", got[1], got[2]))
        if not starts:  # pragma: no cover - the CPD start always exists for valid input
            raise np.linalg.LinAlgError("btd: no start could be formed")
    best = None
    for name, A0, B0 in starts:
        A, B, n_iter, conv, hist = _lm(prob, A0, B0, max_iter=max_iter, tol=tol,
                                       callback=callback)
        if best is None or hist[-1] < best[5][-1]:
            best = (name, A, B, n_iter, conv, hist)
        if hist[-1] <= 16 * np.finfo(float).eps:
            break  # exact: no other start can do better
    if best is None:  # pragma: no cover - starts is never empty here
        raise np.linalg.LinAlgError("btd: no start could be refined")
    if W is not None and init == "auto" and best[5][-1] > 16 * np.finfo(float).eps:
        # the model is one of X, not of W * X: with weights that vary per entry the starts
        # above (pencils of W * X) can lead to a local minimum (exact block data, 'relative'
        # weights: relative error 0.17 for 1e-12). The pencil of X itself, kept only when
        # it lowers the error by more than rounding (the fits above stay as they were).
        got = _gevd_start(prob, X, sizes, rng)
        if got is not None:
            A, B, n_iter, conv, hist = _lm(prob, got[1], got[2], max_iter=max_iter, tol=tol,
                                           callback=callback)
            if hist[-1] < best[5][-1] * (1 - 1e-6):
                best = ("gevd-data", A, B, n_iter, conv, hist)
    name, A, B, n_iter, conv, hist = best
    full = _Problem(X, W, sizes)
    M = _design(A, B, sizes)
    C, _ = full.project(M)
    rel = float(np.sqrt(2 * full.objective(full.residual(M, C)) / full.norm2))
    if rel < EXACT_BELOW:  # data matching the model to better than sqrt(eps): no ridge
        Ce = full.project_exact(M)
        if np.all(np.isfinite(Ce)):
            rel_e = float(np.sqrt(2 * full.objective(full.residual(M, Ce)) / full.norm2))
            if rel_e < rel:
                C, rel = Ce, rel_e
    cols, cores = _offsets(sizes)
    factors = tuple(
        (A[:, s].copy(), B[:, s].copy(), (C[:, q] * unit).reshape(K, L, L).transpose(1, 2, 0))
        for L, s, q in zip(sizes, cols, cores, strict=True))
    seconds = time.perf_counter() - t0
    log.info("btd blocks %s: rel error %.3e, %d iterations (start %s), %.3g s", sizes, rel,
             n_iter, name, seconds)
    return BTDResult(factors=factors, blocks=sizes, rel_error=rel, n_iter=int(n_iter),
                     converged=bool(conv), history=tuple(hist), init=name,
                     compressed=compressed, seconds=seconds)
