"""Public entry point of the solver: :func:`cpd` and :class:`CPDResult`."""

from __future__ import annotations

import contextlib
import dataclasses
import logging
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from .._errors import as_float_array, check_finite, check_int, check_real
from .._scaling import pow2_unit, pow2_unit_outside
from ._als import als, symmetric_gram
from ._diagnostics import Outcome, _khatri_rao
from ._gn import UnweightedData, WeightedData, _one_blas_thread, lm_vp, unit_columns
from ._init import gevd_init, random_init, svd_init

__all__ = ["cpd", "CPDResult", "blas_threads_for", "cpd_unreported_error"]

log = logging.getLogger("frfdecouple.solver")

#: The Gram square-root core (size ``I J``) is used when ``I J`` is at most this
#: many times the randomised core size ``r + min(r, 10)``.
LOSSLESS_FACTOR = 4

#: After the Gram square-root core, the full-data refinement runs only when the
#: core's relative error is below this (only then can the root's rounding matter).
GRAM_REFINE_BELOW = 1e-5

#: Relative decrease of the objective per iteration below which the refinement
#: on the full (uncompressed) data stops: it no longer pays.
REFINE_TOL = 1e-8

Method = Literal["gn", "als"]
Init = Literal["gevd", "svd", "random"]


@dataclass(frozen=True)
class CPDResult:
    """Result of a real rank-``r`` CPD ``X ~ [[A, B, C]]``.

    Attributes
    ----------
    factors : tuple of ndarray
        ``(A, B, C)`` with shapes ``(I, r)``, ``(J, r)``, ``(K, r)``; columns
        of ``A`` and ``B`` have unit norm, ``C`` carries the scale.
    rel_error : float
        ``||W * (X - [[A, B, C]])|| / ||W * X||`` (``W = 1`` unweighted),
        computed explicitly on the full data.
    n_iter : int
        Iterations of the main solver (core plus refinement for ``"gn"``).
    converged : bool
        Whether the stopping tolerance was met before ``max_iter``.
    history : tuple of float
        Relative error after each iteration (on the compressed core first,
        then on the full data for ``"gn"``; a fit of near-exact data that
        stalled and was restarted from the GEVD start of the full data appends
        that start's error and its iterations, ALS sweeps that polished it
        their errors).
    method, init : str
        What was run.
    compressed : int or None
        Size of the compressed frequency mode (``None``: no compression).
    seconds : float
        Wall time.
    """

    factors: tuple[np.ndarray, np.ndarray, np.ndarray] = field(repr=False)
    rel_error: float
    n_iter: int
    converged: bool
    history: tuple[float, ...] = field(repr=False)
    method: str = "gn"
    init: str = "gevd"
    compressed: int | None = None
    seconds: float = 0.0

    @property
    def rank(self) -> int:
        """Number of rank-one terms."""
        return int(self.factors[0].shape[1])

    def summary(self) -> str:
        """A readable one-line account of the fit (the text of ``str(result)``)."""
        return str(self)

    def __str__(self) -> str:
        A, B, C = self.factors
        comp = ("" if self.compressed is None
                else f", frequency mode compressed to {self.compressed}")
        return (
            f"CPD rank {self.rank} of a {A.shape[0]}x{B.shape[0]}x{C.shape[0]} tensor "
            f"({self.method}, init {self.init}{comp}): relative error {self.rel_error:.3e} after "
            f"{self.n_iter} iterations, converged={self.converged}, {self.seconds:.3g} s"
        )


def _validate(X: Any, rank: Any, weights: Any, method: Any, init: Any, max_iter: Any,
              tol: Any, callback: Any = None
              ) -> tuple[np.ndarray, int, np.ndarray | None, float, Any]:
    X = as_float_array(X, "X")
    if X.ndim != 3:
        raise ValueError(f"X must be a real 3-way array (I, J, K), got {X.ndim}-D shape {X.shape}")
    if min(X.shape) < 1:
        raise ValueError(f"X must not have an empty mode, got shape {X.shape}")
    hi, lo = float(X.max()), float(X.min())  # NaN and Inf show in these: no |X| or mask
    if not (np.isfinite(hi) and np.isfinite(lo)):
        check_finite(X, "X")
    if hi == 0.0 and lo == 0.0:
        raise ValueError("X is all zero: there is nothing to decompose")
    rank = check_int(rank, "rank", minimum=1)
    if method not in ("gn", "als"):
        raise ValueError(f"method must be 'gn' or 'als', got {method!r}")
    # a string compared with the names, not ``init in (...)``: an array given as init made
    # that comparison elementwise and numpy raised "the truth value of an array is ambiguous"
    if not ((isinstance(init, str) and init in ("gevd", "svd", "random"))
            or isinstance(init, (tuple, list))):
        what = (f"an array of shape {np.shape(init)}" if isinstance(init, np.ndarray)
                else repr(init))
        raise ValueError(
            f"init must be 'gevd', 'svd', 'random' or a tuple of factors (A, B[, C]), got {what}"
        )
    check_int(max_iter, "max_iter", minimum=1)
    check_real(tol, "tol", nonnegative=True)
    if callback is not None and not callable(callback):
        raise TypeError(f"callback must be callable (iteration, rel_error), got "
                        f"{type(callback).__name__}")
    if isinstance(init, (tuple, list)):
        init = _given_factors(init, X.shape, rank)
    W = None
    if weights is not None:
        W = as_float_array(weights, "weights")
        if W.shape != X.shape:
            raise ValueError(f"weights must have the shape of X {X.shape}, got {W.shape}")
        check_finite(W, "weights")
        if np.any(W < 0):
            raise ValueError("weights must be non-negative")
        # entry by entry, not W * X: the product underflows to zero (weights of 1e-200 on
        # data of 1e-200 were refused as leaving nothing to fit) or overflows, while the fit
        # itself handles such units by exact scaling
        if not np.any((W != 0) & (X != 0)):
            raise ValueError("weights * X is all zero: the weights leave nothing to fit")
        X = np.ascontiguousarray(X)
    return np.ascontiguousarray(X), rank, W, max(hi, -lo), init


def _given_factors(init: Any, shape: tuple[int, ...], rank: int
                   ) -> tuple[np.ndarray, np.ndarray]:
    """The start ``(A, B)`` of ``init=(A, B)`` or ``(A, B, C)``, checked: real, finite, of
    shapes ``(I, rank)``, ``(J, rank)`` (and ``(K, rank)`` for ``C``, which is checked but
    not used: the fit eliminates ``C``, recomputed from ``A`` and ``B``)."""
    if len(init) not in (2, 3):
        raise ValueError("init factors must be (A, B) or (A, B, C)")
    I, J, K = shape
    A0 = as_float_array(init[0], "init A")
    B0 = as_float_array(init[1], "init B")
    if A0.shape != (I, rank) or B0.shape != (J, rank):
        raise ValueError(
            f"init factors must have shapes {(I, rank)} and {(J, rank)}, got "
            f"{A0.shape} and {B0.shape}"
        )
    check_finite(A0, "init A")
    check_finite(B0, "init B")
    if len(init) == 3:
        C0 = as_float_array(init[2], "init C")
        if C0.shape != (K, rank):
            raise ValueError(f"init C must have shape {(K, rank)}, got {C0.shape}")
        check_finite(C0, "init C")
    return _given_start(A0, "init A"), _given_start(B0, "init B")


def _compress(X: np.ndarray, rank: int, rng: np.random.Generator
              ) -> tuple[np.ndarray, int | None, bool]:
    """Compress the long (third) mode.

    Returns the core ``(I, J, L)``, ``L`` (``None`` without compression) and
    whether the core is the Gram square root (lossless up to rounding).

    The objective in ``A``, ``B`` (``C`` eliminated) depends on the data only
    through the Gram matrix ``G = X3 X3^T`` of the ``(I J) x K`` unfolding
    ``X3``, so any core ``T3`` with ``T3 T3^T = G`` gives the same problem.

    - When ``I J`` is at most ``LOSSLESS_FACTOR`` times ``r + min(r, 10)``,
      the core is a square root of ``G`` (``L = I J``): one product over the
      data, lossless up to rounding (``sqrt(eps)`` relative in the directions
      the data do not span, which the refinement on the full data removes).
      ``G`` is Jacobi-scaled before its eigendecomposition (``D G D`` with
      ``D`` powers of two bringing its diagonal within a factor 2 of its
      largest entry; the core is ``D^-1`` times the root of ``D G D``): the
      eigensolver's error is ``eps ||G||`` absolute, so without the scaling
      the rows of small norm (sensors or actuators in small units) lose
      ``||G|| / G_pp`` times more digits (van der Sluis: the diagonal
      scaling is near optimal).
    - Otherwise a randomised range finder (Halko, Martinsson, Tropp, "Finding
      structure with randomness", SIAM Review 53 (2011) 217-288, algorithm
      4.1) keeps ``L = r + min(r, 10)`` directions of the frequency mode:
      ``Q`` orthonormal with ``X3 ~ X3 Q Q^T``, core ``X3 Q``; the refinement
      on the full data corrects what it lost.
    - No compression (``None``) when ``K <= L``.
    """
    I, J, K = X.shape
    m = I * J
    L = min(m, K, rank + min(rank, 10))
    X3 = X.reshape(m, K)
    if m <= LOSSLESS_FACTOR * L:
        if m >= K:
            return X, None, False
        G = X3 @ X3.T
        d = np.diag(G)
        e = np.zeros(m)
        pos = d > 0
        if pos.any():  # exponents relative to the largest row: balanced data unchanged
            dp = d[pos]
            ratio = dp / dp.max()
            # a ratio below the normal range (rows more than about 1e150 apart) underflowed
            # to 0 and gave log2 = -inf, an infinite scaling and NaN for eigh ("Eigenvalues
            # did not converge"): there, the difference of the logarithms
            far = ratio < np.finfo(float).tiny
            if far.any():
                ratio[far] = 1.0
                lg = np.log2(ratio)
                lg[far] = np.log2(dp[far]) - np.log2(dp.max())
            else:
                lg = np.log2(ratio)
            e[pos] = np.round(0.5 * lg)
        s = np.exp2(-e)  # powers of two: the scaling itself is exact
        w, V = np.linalg.eigh(G * s[:, None] * s[None, :])
        core = (V * np.sqrt(np.clip(w, 0.0, None))) / s[:, None]
        return np.ascontiguousarray(core).reshape(I, J, m), m, True
    if L >= K:
        return X, None, False
    Q = _orthonormal_basis(X3.T @ rng.standard_normal((m, L)))
    return (X3 @ Q).reshape(I, J, Q.shape[1]), int(Q.shape[1]), False


def _orthonormal_basis(Z: np.ndarray) -> np.ndarray:
    """Orthonormal basis of the range of a tall ``Z`` by two Gram/eigen passes.

    Like CholeskyQR2 (Fukaya, Nakatsukasa, Yanagisawa, Yamamoto, "CholeskyQR2:
    a simple and communication-avoiding algorithm for computing a tall-skinny
    QR factorization", ScalA 2014) but with an eigendecomposition of the small
    Gram matrix, so directions below ``sqrt(eps)`` of the largest are dropped
    (a rank-revealing basis) instead of breaking down. Two passes over ``Z``
    each time, much faster than Householder QR for very tall ``Z``; the
    second round restores orthogonality to working precision.
    """
    W = Z
    for _ in range(2):
        w, V = np.linalg.eigh(W.T @ W)
        keep = w > w[-1] * 1e3 * W.shape[1] * np.finfo(float).eps
        W = W @ (V[:, keep] / np.sqrt(w[keep]))
    return W


def cpd(
    X: Any,
    rank: int,
    *,
    weights: Any = None,
    init: Init | tuple[np.ndarray, ...] = "gevd",
    method: Method = "gn",
    max_iter: int = 500,
    tol: float = 1e-12,
    seed: int = 0,
    callback: Callable[[int, float], None] | None = None,
) -> CPDResult:
    """Real rank-``r`` canonical polyadic decomposition of a 3-way array.

    Minimises ``sum (weights * (X - [[A, B, C]]))**2`` over real ``A``
    ``(I, r)``, ``B`` ``(J, r)``, ``C`` ``(K, r)``. Generic: nothing here
    knows about control engineering; the third mode is treated as the long
    one.

    Parameters
    ----------
    X : array_like, shape (I, J, K)
        Real data.
    rank : int
        Number of rank-one terms, ``>= 1``.
    weights : array_like, shape (I, J, K), optional
        Non-negative residual weights; ``weights = 1/sigma`` is the maximum
        likelihood fit for independent Gaussian noise of standard deviation
        ``sigma``. Weighted fits are not compressed (cost ``O(I J K r^2)``
        per iteration).
    init : {"gevd", "svd", "random"} or tuple
        ``"gevd"``: algebraic generalised-eigenvalue initialisation (exact for
        exact data; falls back to ``"svd"`` when ``rank > min(I, J)``);
        ``"svd"``: leading singular vectors; ``"random"``: seeded normal;
        or given factors ``(A, B)`` or ``(A, B, C)``. A weighted Gauss-Newton
        fit from an algebraic start runs twice, from the start of
        ``weights * X`` and from that of ``X``, and keeps the fit of lower
        weighted error (``callback`` sees both; ALS starts from ``X``).
    method : {"gn", "als"}
        ``"gn"`` (default): compression of the long mode, initialisation on
        the core, Levenberg-Marquardt with variable projection (the long
        mode's factor eliminated) on the core, then on the full data as far
        as it pays. ``"als"``: plain alternating least squares, for
        comparison.
    max_iter : int
        Iteration cap (for ``"gn"``, shared by the core and the refinement; after a
        compressed core that used them all the refinement on the full data still takes
        one, so ``n_iter`` can be ``max_iter + 1`` there).
    tol : float
        Stop when the relative decrease of the objective or the relative step
        is below ``tol`` (default ``1e-12``), or the relative error reaches
        the rounding floor (``16 eps``). Data that match a rank-``r`` CPD to
        better than about ``1e-8``: a Gauss-Newton fit with ``init="gevd"`` that
        stalls above ``1e-13`` is restarted from the GEVD start of the full data
        and then polished by up to 100 ALS sweeps (each kept only when it lowers
        the error), a weighted fit gets the least-squares ``C`` without
        the solver's ridge, and weighted ALS also stops when its error changes
        by less than ``16 eps``.
    seed : int
        Seed of every random choice (compression sketch, GEVD slice
        combinations, random init): identical results for the same seed.
    callback : callable, optional
        ``callback(iteration, rel_error)`` after each iteration (progress).

    Returns
    -------
    CPDResult

    Raises
    ------
    ValueError
        For ``X`` that is not 3-way or holds NaN/Inf, a rank below 1, an unknown
        ``method`` or ``init``, factors of ``init`` of the wrong shape, ``max_iter``
        below 1, a negative ``tol``, and weights of the wrong shape, negative or leaving
        nothing to fit.
    TypeError
        For a non-numeric ``X`` or weights, a non-integer ``rank``, ``max_iter`` or
        ``seed``, and a ``callback`` that is not callable.

    Notes
    -----
    Tensors with fewer than ``2**20`` entries are solved with BLAS limited to
    one thread (via threadpoolctl, restored on return): for such sizes the
    threading overhead dominates. Larger ones use the BLAS default.

    References
    ----------
    L. Sorber, M. Van Barel, L. De Lathauwer, "Optimization-based algorithms
    for tensor decompositions: canonical polyadic decomposition,
    decomposition in rank-(Lr, Lr, 1) terms, and a new generalization", SIAM
    J. Optim. 23 (2013) 695-720. N. Vervliet, O. Debals, L. De Lathauwer,
    Tensorlab 3.0 (2016): compression, GEVD initialisation and GN refinement
    pipeline. T. G. Kolda and B. W. Bader, "Tensor decompositions and
    applications", SIAM Review 51 (2009) 455-500 (ALS).

    Examples
    --------
    >>> import numpy as np
    >>> from frfdecouple import cpd
    >>> rng = np.random.default_rng(1)
    >>> A, B = rng.standard_normal((3, 2)), rng.standard_normal((4, 2))
    >>> C = rng.standard_normal((50, 2))
    >>> X = np.einsum("ir,jr,kr->ijk", A, B, C, optimize=True)
    >>> res = cpd(X, 2)
    >>> res.rel_error < 1e-13, res.converged
    (True, True)
    """
    return _run(X, rank, weights=weights, init=init, method=method, max_iter=max_iter,
                tol=tol, seed=seed, callback=callback, explicit_error=True,
                refine_tol=REFINE_TOL)


def cpd_unreported_error(X: Any, rank: int, *, weights: Any = None,
                         init: Init | tuple[np.ndarray, ...] = "gevd", method: Method = "gn",
                         max_iter: int = 500, tol: float = 1e-12, seed: int = 0,
                         callback: Callable[[int, float], None] | None = None,
                         refine_tol: float = REFINE_TOL) -> CPDResult:
    """:func:`cpd` for a caller that does not report ``rel_error`` (the robust search's
    candidate fits, scored by their decoupled plants, never by their error): the same
    checks, iterations and factors, bit for bit; only the unweighted Gauss-Newton fit's
    ``rel_error`` differs, taken from the objective its last iteration evaluated instead of
    one more explicit pass over the full data.

    That objective is the expanded formula ``||X||^2 - <C, X3^T M>`` of
    ``UnweightedData.evaluate``, recomputed from the explicit residual below
    ``EXPLICIT_BELOW`` (relative, squared): within ``UnweightedData.resolution``, so
    ``rel_error`` to about ``1e-5`` relative at worst (far better at the usual noise levels).
    Where no iteration ran on the full data (a Gram square-root core not refined), the
    frequency factor and the error come from one :meth:`UnweightedData.evaluate` pass instead
    of a projection and an explicit residual (then ``C`` is the same least-squares solve).

    ``refine_tol``: the relative decrease of the objective per iteration below which the
    refinement on the full data stops (``REFINE_TOL``, as :func:`cpd`, by default: then the
    factors are :func:`cpd`'s); a caller that needs the factors to fewer digits (the robust
    search) passes a larger one and stops sooner.
    """
    return _run(X, rank, weights=weights, init=init, method=method, max_iter=max_iter,
                tol=tol, seed=seed, callback=callback, explicit_error=False,
                refine_tol=check_real(refine_tol, "refine_tol", positive=True))


def _run(X: Any, rank: int, *, weights: Any, init: Any, method: Any, max_iter: Any, tol: Any,
         seed: Any, callback: Callable[[int, float], None] | None,
         explicit_error: bool, refine_tol: float) -> CPDResult:
    """:func:`cpd` after its signature: the checks, the range scaling and the fit."""
    t0 = time.perf_counter()
    X, rank, W, top, init = _validate(X, rank, weights, method, init, max_iter, tol, callback)
    seed = check_int(seed, "seed", minimum=0)
    unit = _range_scale(X, top)
    if W is not None:
        fit = W != 0  # a mask (one byte an entry), no copy of the data
        top_fit = max(float(np.max(X, where=fit, initial=-np.inf)),
                      -float(np.min(X, where=fit, initial=np.inf)))  # > 0: see _validate
        if not 2.0**-RANGE_EXP <= top_fit / unit <= 2.0**RANGE_EXP:
            # the largest values lie under zero weights and would scale the weighted data
            # out of the safe range (1e300 where the weights are 0, data of 1 elsewhere: the
            # squares of the fitted entries underflowed, GN stopped at 100 % error and ALS
            # divided by zero): those values do not enter the objective, so they are set to
            # zero and the range taken from the weighted entries
            X = np.where(fit, X, 0.0)
            top = top_fit
            unit = _range_scale(X, top)
    if unit != 1.0:  # data whose squares under/overflow: solve on 2^k X, exact scaling
        X = X / unit
    if W is not None:
        unit_w = _weight_scale(W, X, top / unit)
        if unit_w != 1.0:
            W = W / unit_w  # the objective is homogeneous in W: same minimiser
    with _blas_threads(X.size):
        res = _cpd(X, rank, W, init=init, method=method, max_iter=max_iter, tol=tol, seed=seed,
                   callback=callback, t0=t0, explicit_error=explicit_error,
                   refine_tol=refine_tol)
    if unit != 1.0:
        A, B, C = res.factors
        Cu = C * unit
        if unit < 1.0:
            # data in subnormal units: C rounded to the subnormal grid (a few bits) is not the
            # C the error was computed for. Where that rounding moves the model (each term's
            # norm is its column of C: A, B have unit columns) by more than eps ||X||, the
            # error of the returned factors instead (the rounded C scaled back exactly)
            Cb = Cu / unit
            moved = float(np.sum(np.linalg.norm(Cb - C, axis=0)))
            if moved > np.finfo(float).eps * float(np.linalg.norm(X)):
                res = dataclasses.replace(res, rel_error=_returned_error(X, A, B, Cb, W))
        res = dataclasses.replace(res, factors=(A, B, Cu))
    return res


def _returned_error(X: np.ndarray, A: np.ndarray, B: np.ndarray, C: np.ndarray,
                    W: np.ndarray | None) -> float:
    """``||W (X - [[A, B, C]])|| / ||W X||`` of the scaled data (``W = 1``: unweighted)."""
    E = X - (_khatri_rao(A, B) @ C.T).reshape(X.shape)
    if W is None:
        return float(np.sqrt(np.sum(E * E) / np.sum(X * X)))
    res2, unit_r = _sum_squares(W * E)
    den, unit_d = _sum_squares(W * X)
    return float(np.sqrt(res2 / den)) * unit_r / unit_d


#: A Gauss-Newton fit from the GEVD start whose relative error on the full data ends between
#: these bounds (data that match a rank-r CPD to better than about sqrt(eps), above the
#: rounding floor) is retried from the GEVD start of the data themselves (see :func:`_cpd`);
#: a weighted fit ending below the upper bound gets the exact least-squares ``C``
#: (:func:`_unridged_C`). Measured data lie far above (their noise), exact CPD data at the
#: floor normally: only fits stalled by a lossy core or the solver's ridge are affected.
EXACT_RETRY_ABOVE = 1e-13
EXACT_RETRY_BELOW = 1e-8
#: Largest number of ALS sweeps that polish an unweighted fit still stalled between those
#: bounds after the restart (within what is left of ``max_iter``).
ALS_POLISH_SWEEPS = 100


def _unridged_C(X: np.ndarray, W: np.ndarray, A: np.ndarray, B: np.ndarray, C: np.ndarray
                ) -> np.ndarray:
    """The weighted least-squares ``C`` for ``A``, ``B`` without the solver's ridge, when its
    weighted residual is lower than that of ``C`` (else ``C``).

    The weighted solvers regularise each frequency row's ``r x r`` normal equations by
    ``1e-13`` of their trace (so that a row of zero weights stays solvable), which bounds a
    weighted fit of exact CPD data at about ``1e-13`` (``2e-13`` for weights of one, against
    ``5e-16`` unweighted; ALS never met its tolerance there). Here each row is solved by the
    pseudo-inverse of its Gram matrix (eigenvalues below ``r eps`` of the largest cut): the
    minimum-norm solution, zero for a row without weight.
    """
    I, J, K = X.shape
    r = A.shape[1]
    M = _khatri_rao(A, B)
    W2 = (W * W).reshape(I * J, K)
    G = symmetric_gram(np.ascontiguousarray(W2.T), M)  # (K, r, r)
    rhs = (W2 * X.reshape(I * J, K)).T @ M  # (K, r)
    w, V = np.linalg.eigh(G)
    keep = w > (r * np.finfo(float).eps) * w[:, -1:]
    inv = np.where(keep, 1.0 / np.where(keep, w, 1.0), 0.0)
    Cu = np.einsum("kab,kb,kcb,kc->ka", V, inv, V, rhs, optimize=True)

    if not np.all(np.isfinite(Cu)):
        return C
    W3 = W.reshape(I * J, K)
    s_u, unit_u = _sum_squares(W3 * (M @ Cu.T - X.reshape(I * J, K)))
    s_c, unit_c = _sum_squares(W3 * (M @ C.T - X.reshape(I * J, K)))
    return Cu if s_u * (unit_u / unit_c) ** 2 < s_c else C


def _weight_scale(W: np.ndarray, X: np.ndarray, top_x: float) -> float:
    """The power of two that the weights are divided by (1: as given).

    The weights' own largest magnitude is brought into the safe range (as the data's, see
    :func:`_range_scale`); then the weighted data's: ``max |W X|`` outside it (weights and
    data each within it, their products up to ``2^(2 RANGE_EXP)``, whose squares overflow)
    is brought near 1 too. The cheap bound ``max |W| max |X|`` decides; ``max |W X|`` itself
    (one pass) only when the bound lies above the range.
    """
    top_w = max(float(W.max()), -float(W.min()))
    unit_w = _range_scale(W, top_w)
    bound = top_w / unit_w * top_x
    if bound == 0.0 or 2.0**-RANGE_EXP <= bound <= 2.0**RANGE_EXP:
        return unit_w
    top_wx = bound if bound < 2.0**-RANGE_EXP else float(np.max(np.abs(W * X))) / unit_w
    return unit_w * pow2_unit_outside(top_wx, RANGE_EXP)


def _sum_squares(Z: np.ndarray) -> tuple[float, float]:
    """``sum(Z ** 2)`` as ``(s, unit)`` with the sum equal to ``s unit^2``: the plain sum
    and ``unit = 1`` when it is a normal number (the common case: the same bits as before,
    no further pass), else the sum of ``(Z / unit) ** 2`` with ``unit`` the power of two
    nearest ``max |Z|`` (exact), whose squares neither under- nor overflow. Weighted data
    can lie far from the data's own safe range (weights of 1e-200 on data of 1e-150)."""
    with np.errstate(over="ignore", under="ignore"):
        s = float(np.sum(Z**2))
    if np.finfo(float).tiny <= s < np.inf or not np.any(Z):
        return s, 1.0
    unit = pow2_unit(Z)
    return float(np.sum((Z / unit) ** 2)), unit


#: Data whose largest magnitude lies in ``[2^-RANGE_EXP, 2^RANGE_EXP]`` are
#: solved as given; outside, on ``X / 2^k`` (exact): the solver forms sums of
#: squares of the data and of residuals ``eps`` times smaller, which must
#: neither overflow nor underflow.
RANGE_EXP = 400


def _range_scale(X: np.ndarray, top: float | None = None) -> float:
    """Power of two bringing ``max |X|`` (``top`` when already known) near 1 when it lies
    outside the safe range, else 1."""
    if top is None:
        top = max(float(X.max()), -float(X.min()))  # two passes, no temporary copy of X
    return pow2_unit_outside(top, RANGE_EXP)


#: Tensors with fewer entries than this are solved with single-threaded BLAS:
#: there the thread start-up and synchronisation of multi-threaded BLAS cost
#: more than they gain (measured in BENCHMARKS.md), badly so on a loaded machine.
SINGLE_THREAD_BELOW = 2**20


@contextlib.contextmanager
def _blas_threads(size: int) -> Iterator[None]:
    """Limit BLAS to one thread for the duration of a small solve (restored after)."""
    if size >= SINGLE_THREAD_BELOW:
        yield
        return
    with _one_blas_thread():
        yield


def blas_threads_for(size: int) -> contextlib.AbstractContextManager[None]:
    """Context: BLAS limited to one thread while working on ``size`` entries below
    ``SINGLE_THREAD_BELOW`` (restored on exit), the BLAS default otherwise. For callers that
    run many small products around the solver (decoupled plants, interaction measures).
    ``size`` is a whole number of entries, ``>= 0``."""
    return _blas_threads(check_int(size, "size", minimum=0))


def _given_start(M: np.ndarray, name: str) -> np.ndarray:
    """A copy of a given factor; a zero column refused (a stationary point: the fit stayed
    there and gave zero transforms), a column whose largest magnitude leaves the safe range
    divided by an exact power of two (the model's own scaling freedom; a start of 1e300
    overflowed the objective, one of 1e-300 underflowed it and the fit did not move)."""
    out = M.copy()
    top = np.max(np.abs(out), axis=0)
    for k, t in enumerate(top):
        if t == 0:
            raise ValueError(f"{name} has an all-zero column {k}: a zero start is a stationary "
                             "point of the fit; give a non-zero start or init='gevd'")
        unit = pow2_unit_outside(float(t))
        if unit != 1.0:
            out[:, k] /= unit
    return out


def _cpd(X: np.ndarray, rank: int, W: np.ndarray | None, *, init: Any, method: str,
         max_iter: int, tol: float, seed: int, callback: Callable[[int, float], None] | None,
         t0: float, explicit_error: bool = True, refine_tol: float = REFINE_TOL
         ) -> CPDResult:
    rng = np.random.default_rng(seed)

    def start(T: np.ndarray) -> tuple[np.ndarray, np.ndarray, str]:
        if isinstance(init, tuple):  # checked and copied by _given_factors
            return init[0], init[1], "given"
        if init == "gevd":
            got = gevd_init(T, rank, rng)
            if got is not None:
                return got[0], got[1], "gevd"
            log.info("GEVD initialisation not applicable (rank %d, shape %s): using SVD",
                     rank, T.shape)
            A0, B0 = svd_init(T, rank, rng)
            return A0, B0, "svd"
        if init == "svd":
            A0, B0 = svd_init(T, rank, rng)
            return A0, B0, "svd"
        A0, B0 = random_init(T.shape, rank, rng)  # type: ignore[arg-type]
        return A0, B0, "random"

    out: Outcome
    if method == "als":
        A0, B0, used = start(X)
        out = als(X, A0, B0, W, max_iter=max_iter, tol=tol, callback=callback)
        A, B, C = out.A, out.B, out.C
        n_iter, converged, history, compressed = out.n_iter, out.converged, out.history, None
        if W is None:
            res2, den = UnweightedData(X).residual_norm2(A, B, C), float(np.sum(X * X))
    elif W is not None:
        data = WeightedData(X, W)
        A0, B0, used = start(X * W)
        out = lm_vp(data, A0, B0, max_iter=max_iter, tol=tol, callback=callback)
        if used in ("gevd", "svd") and out.history[-1] > 16 * np.finfo(float).eps:
            # a second fit (none after an exact one, at the rounding floor) from the
            # algebraic start of the data (as ALS starts), the one of
            # lower final weighted error kept (the first on a tie): per-entry weights break
            # the trilinear structure of W * X, whose start led to a worse stationary point
            # in 6 of 48 planted weighted fits measured (4 to 20 times the error), while
            # W * X is the safer start where zero weights hide wild values of X, and either
            # start can end lower on real data
            data.forget()  # the first fit's cached products: not held beside the start
            A1, B1, used1 = start(X)
            if not (np.array_equal(A0, A1) and np.array_equal(B0, B1)):
                out1 = lm_vp(data, A1, B1, max_iter=max_iter, tol=tol, callback=callback)
                if out1.history[-1] < out.history[-1]:
                    out, used = out1, used1
        # the weighted data (the squared weights, the weighted data and the kept residuals:
        # three or four arrays of the data's size) are not needed for the final residual
        del data
        A, B, C = out.A, out.B, out.C
        n_iter, converged, history, compressed = out.n_iter, out.converged, out.history, None
    else:
        core, compressed, gram_root = _compress(X, rank, rng)
        # the core is small even when X is not: multi-threaded BLAS on its small products
        # costs more in thread start-up and spinning than it gains (badly on a loaded machine)
        with _blas_threads(core.size):
            A0, B0, used = start(core)
            out = lm_vp(UnweightedData(core), A0, B0, max_iter=max_iter, tol=tol,
                        callback=callback)
        A, B = out.A, out.B
        n_iter, converged, history = out.n_iter, out.converged, list(out.history)
        full = UnweightedData(X)
        den = full.norm2
        err_full: float | None = None  # the last relative error on the full data
        # refine on the full data as far as it pays: always after the randomised
        # compression; after the Gram square root only when the fit is so close
        # that its rounding (sqrt(eps) relative) could matter
        if compressed is not None and (not gram_root or history[-1] < GRAM_REFINE_BELOW):
            budget = max(1, min(10, max_iter - n_iter))
            ref = lm_vp(full, A, B, max_iter=budget, tol=max(tol, refine_tol), callback=callback)
            A, B, C = ref.A, ref.B, ref.C
            n_iter += ref.n_iter
            history.extend(ref.history[1:])
            converged = converged and (ref.converged or ref.n_iter < budget)
            last = ref.history[-1] ** 2 * max(den, 1e-300)  # 2 f of its last evaluation
            err_full = ref.history[-1]
            if init == "gevd" and EXACT_RETRY_ABOVE < ref.history[-1] < EXACT_RETRY_BELOW:
                # data matching a rank-r CPD to better than sqrt(eps) whose fit stalled
                # above the rounding floor: the core (the Gram root squares the data's
                # spread: one frequency slice 1e6 times the others left the others fitted
                # to 4e-6, "converged" at 0 iterations) gave a start the refinement could
                # not correct (its Gauss-Newton system loses the same digits). Retried from
                # the algebraic start of the data themselves, the better fit kept.
                got = gevd_init(X, rank, rng)
                if got is not None:
                    alt = lm_vp(full, got[0], got[1], max_iter=max(0, max_iter - n_iter),
                                tol=tol, callback=callback)
                    if alt.history[-1] < ref.history[-1]:
                        used = "gevd"  # the fit kept came from the data's own GEVD start
                        A, B, C = alt.A, alt.B, alt.C
                        n_iter += alt.n_iter
                        history.extend(alt.history)
                        converged = alt.converged
                        last = alt.history[-1] ** 2 * max(den, 1e-300)
                        err_full = alt.history[-1]
        elif explicit_error:
            C = full.project_C(A, B)
        else:  # C and the objective in one pass (evaluate: the same solve as project_C)
            C, f = full.evaluate(A, B)
            last = 2.0 * f
        if compressed is None:
            err_full = history[-1]  # the fit ran on the data themselves
        budget = min(ALS_POLISH_SWEEPS, max_iter - n_iter)
        if init == "gevd" and err_full is not None and budget >= 1 and \
                EXACT_RETRY_ABOVE < err_full < EXACT_RETRY_BELOW:
            # still stalled above the floor: the Gauss-Newton system, formed as a Schur
            # complement, loses the digits of badly scaled exact data (rows 1e4 apart:
            # 4.5e-11, "converged"), where ALS's exact least-squares solves in each factor
            # do not: a few ALS sweeps from the fit, kept when they lower the error
            pol = als(X, A, B, None, max_iter=budget, tol=tol, callback=callback)
            Cp, fp = full.evaluate(pol.A, pol.B)  # C for the final A, B (one solve)
            if 2.0 * fp < err_full**2 * max(den, 1e-300):
                A, B, C = pol.A, pol.B, Cp
                n_iter += pol.n_iter
                history.extend(pol.history)
                converged = pol.converged
                last = 2.0 * fp
        # the reported error: explicit residual on the full data (one more pass), unless the
        # caller does not report it (cpd_unreported_error)
        res2 = full.residual_norm2(A, B, C) if explicit_error else last
    ratio_unit = 1.0
    if W is not None:
        if history[-1] < EXACT_RETRY_BELOW:
            C = _unridged_C(X, W, A, B, C)
        # W * (X - model), formed in one array (the same operations and values as the
        # expression, without its two temporaries of the data's size)
        E = (_khatri_rao(A, B) @ C.T).reshape(X.shape)
        np.subtract(X, E, out=E)
        np.multiply(W, E, out=E)
        res2, unit_r = _sum_squares(E)
        del E
        den, unit_d = _sum_squares(W * X)  # > 0: _validate refuses W * X all zero
        ratio_unit = unit_r / unit_d
    A, B, C = unit_columns(A, B, C)
    rel = float(np.sqrt(res2 / den)) * ratio_unit
    seconds = time.perf_counter() - t0
    log.info("cpd rank %d %s: rel error %.3e, %d iterations, %.3g s", rank, method, rel, n_iter,
             seconds)
    return CPDResult(
        factors=(A, B, C), rel_error=rel, n_iter=int(n_iter), converged=bool(converged),
        history=tuple(float(h) for h in history), method=method, init=used,
        compressed=compressed, seconds=seconds,
    )
