"""Direct refinement of static transforms on a smooth surrogate of ``rho(|E|)``.

Given transforms ``Ty0`` ``(n_out, r)`` and ``Tu0`` ``(r, n_in)`` and the
decoupled plant ``G0 = pinv(Ty0) H pinv(Tu0)`` over a band, search
``G = A G0 B`` (``A``, ``B`` real ``r x r`` near the identity) minimising the
mean over the band of ``log(rho(|E(G)|) + delta)`` (``rho`` the Perron root
of the interaction, see [method, section 6](../../../docs/method.md#6-interaction-measures); the
log-mean follows the median
rather than the few worst frequencies; ``delta`` is 1e-3 times the start's
median), plus a quadratic hinge on ``log`` of the 90th percentile of ``rho``
above 0.98 times the start's (so the tail is not traded for the median), plus
a quadratic penalty on the part of ``log cond`` of the new transforms above
the bound. Then
``Ty = Ty0 A^-1`` and ``Tu = B^-1 Tu0`` (for full-rank ``Ty0``, ``Tu0``
``pinv(Ty) H pinv(Tu) = A G0 B`` exactly).

The gradient of the Perron root is analytic: for a simple Perron root with
right and left Perron vectors ``u``, ``v``, ``d rho = v^T d|E| u / v^T u``
(the derivative of a simple eigenvalue, e.g. Horn and Johnson, *Matrix
Analysis*, 2nd ed., Cambridge 2013, section 6.3), chained through
``|E_ij| = |G_ij| / |G_jj|`` and ``G = A G0 B``. The root and both vectors come
from the batched Noda iteration ``frfdecouple._linalg.perron_vectors``, warm-started
from the previous evaluation's vectors (deterministic: the L-BFGS sequence of points
is); a root that is not simple gets a zero gradient at that frequency. The
penalty's gradient is analytic too (the derivative of ``log(s_1 / s_n)`` of the
unit-normalised transforms through ``A^-1``, see ``_log_cond_columns``). The budget
is ``MAX_ITER`` L-BFGS iterations, never wall-clock time.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._linalg import _RANKED_FEW, perron_root_ranked, perron_vectors_unchecked
from .._scaling import pow2_unit_outside
from ..solver import blas_threads_for

__all__ = ["refine_transforms", "RefineOutcome", "perron_root"]

#: The optimisation uses at most ``MAX_ENTRIES / r^2`` frequencies of the band (an evenly
#: spaced subset; 3000 for 2x2, 333 for 6x6) to stay fast.
MAX_ENTRIES = 12000
#: L-BFGS iterations of the refinement (the budget; each takes one or a few evaluations).
MAX_ITER = 60
#: Width (in quantile) of the rank kernel of the smoothed median.
MEDIAN_WIDTH = 0.1
#: Weight of the quadratic hinge on ``log p90`` above its target.
P90_WEIGHT = 100.0
#: Target of the 90th percentile, relative to the start's (aim slightly below it).
P90_TARGET = 0.98


@dataclass(frozen=True)
class RefineOutcome:
    """What the refinement returned (before the acceptance test).

    ``Ty``, ``Tu`` are the transforms at the optimum; :meth:`at` gives those
    a fraction ``alpha`` of the way from the start (for backtracking).
    """

    Ty: np.ndarray
    Tu: np.ndarray
    Ty0: np.ndarray
    Tu0: np.ndarray
    x: np.ndarray
    objective_start: float
    objective_end: float
    n_iter: int
    message: str

    def at(self, alpha: float) -> tuple[np.ndarray, np.ndarray]:
        """Transforms ``alpha`` of the way from the start (``alpha = 1``: the optimum)."""
        r = self.Ty0.shape[1]
        x = alpha * self.x
        A = np.eye(r) + x[: r * r].reshape(r, r)
        B = np.eye(r) + x[r * r:].reshape(r, r)
        return self.Ty0 @ np.linalg.inv(A), np.linalg.inv(B) @ self.Tu0


def _phase(G: np.ndarray, mag: np.ndarray) -> np.ndarray:
    if mag.size and mag.min() > 0:  # the same divisions, without the masks
        return G / mag
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(mag > 0, G / np.where(mag > 0, mag, 1.0), 0.0)


#: Relative tolerance of the Perron vectors of the refinement (``perron_vectors``): the
#: objective and its gradient to about ``1e-14`` relative, as ``np.linalg.eig`` gave them.
REFINE_PERRON_RTOL = 1e-14
#: Below this cosine of the right and left Perron vectors the root counts as not simple
#: (``v^T u = 0`` for a reducible ``|E|`` with a defective root; ``1 / cosine`` is the
#: root's condition number): ``rho`` is not differentiable there (or its derivative is not
#: to be trusted) and that frequency's gradient is set to 0.
SIMPLE_COSINE = 1e-6
#: Iterations of ``perron_vectors`` per evaluation before its ``eig`` fallback (warm starts
#: take a few; a defective root never converges, and goes to the fallback at this count).
REFINE_PERRON_MAX_ITER = 60


def _stacked_transposed(Z: np.ndarray) -> np.ndarray:
    """``np.concatenate([Z.real, Z.imag]).transpose(1, 0, 2)`` of a complex stack ``Z``
    ``(nf, r, r)`` as a C-contiguous ``(r, 2 nf, r)`` array (the same values; written by
    two strided copies, many times faster than the transposed copy of the concatenation
    for ``r = 32``)."""
    nf, r, _ = Z.shape
    out = np.empty((r, 2 * nf, r))
    out[:, :nf] = Z.real.transpose(1, 0, 2)
    out[:, nf:] = Z.imag.transpose(1, 0, 2)
    return out


def _interaction(G: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``|G|``, its diagonal, the rows with a nonzero diagonal and ``|E|`` on those rows."""
    nf, r, _ = G.shape
    mag = np.abs(G)
    d = np.diagonal(mag, axis1=1, axis2=2)  # (nf, r), a view
    if d.min() > 0:  # every row (False for a NaN): no masks
        ok = np.ones(nf, dtype=bool)
        E = mag / d[:, None, :]
    else:
        ok = np.all(d > 0, axis=1)
        E = mag[ok] / d[ok][:, None, :]  # the same divisions
    _diagonal(E)[...] = 0.0
    return mag, d, ok, E


def _diagonal(Z: np.ndarray) -> np.ndarray:
    """The diagonals of a C-contiguous stack ``Z`` ``(k, r, r)``: a writable ``(k, r)`` view."""
    k, r, _ = Z.shape
    return Z.reshape(k, r * r)[:, :: r + 1]


#: Frequencies and entries per tile of :func:`_magnitudes_frequency_first` (a block of
#: ``512 x 16`` complex inputs, 128 KiB, and its 64 KiB of outputs: within the L2 cache).
_TILE = (512, 16)


def _magnitudes_frequency_first(G: np.ndarray) -> np.ndarray:
    """``np.abs(G)`` as a C-contiguous (frequency-first) stack, for a frequency-last view
    ``G`` ``(nf, r, r)`` (the layout of the robust search's large bands): the same values,
    written tile by tile (two to three times faster than the transposed copy of the
    frequency-last magnitudes)."""
    nf, r, _ = G.shape
    out = np.empty((nf, r * r))
    Gv = G.reshape(nf, r * r)  # a view for the frequency-last layout
    bf, be = _TILE
    for a in range(0, nf, bf):
        for c in range(0, r * r, be):
            np.abs(Gv[a:a + bf, c:c + be], out=out[a:a + bf, c:c + be])
    return out.reshape(nf, r, r)


def _interaction_only(G: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The rows with a nonzero diagonal and ``|E|`` on those rows, as :func:`_interaction`
    gives them (the same divisions) with one stack of magnitudes fewer (the band's start).

    ``|E|`` is C-contiguous for a frequency-last ``G`` too when the band has more than
    ``_RANKED_FEW`` frequencies (:func:`frfdecouple._linalg.perron_root_ranked` then
    bounds the roots by power steps, about twice as fast on a C-contiguous stack, and takes
    its exact roots on a C-contiguous copy either way: the same order statistics)."""
    nf, r, _ = G.shape
    # the layout of np.moveaxis(T, 2, 0) for a C-contiguous T (r, r, nf)
    frequency_last = G.strides == (G.itemsize, r * nf * G.itemsize, nf * G.itemsize)
    E = _magnitudes_frequency_first(G) if frequency_last and nf > _RANKED_FEW else np.abs(G)
    idx = np.arange(r)
    d = E[:, idx, idx]  # (nf, r), a copy
    ok = np.all(d > 0, axis=1)
    if ok.all():
        E /= d[:, None, :]
    else:
        E = E[ok] / d[ok][:, None, :]
    E[:, idx, idx] = 0.0
    return ok, E


def _perron(G: np.ndarray, *, gradient: bool, start: tuple[np.ndarray, np.ndarray] | None
            ) -> tuple[np.ndarray, np.ndarray | None, tuple[np.ndarray, np.ndarray] | None]:
    """``rho``, ``d rho / d G`` and the Perron vectors of the rows with a nonzero diagonal.

    ``start``: the vectors of a previous call on a stack of the same shape (a warm start;
    ignored when the rows with a nonzero diagonal differ).
    """
    nf, r, _ = G.shape
    mag, d, ok, E = _interaction(G)
    every = E.shape[0] == nf  # every frequency has a nonzero diagonal: views, not copies
    rho = np.full(nf, np.inf)
    Gamma = np.zeros_like(G) if gradient and not (every and r > 1) else None
    if r == 1:
        rho[:] = 0.0
        return rho, Gamma, None
    if not ok.any():
        return rho, Gamma, None
    m, dk, Gok = (mag, d, G) if every else (mag[ok], d[ok], G[ok])
    vecs = None
    if r == 2:
        p = E[:, 0, 1] * E[:, 1, 0]
        rr = np.sqrt(p)
        rho[ok] = rr
        if gradient:
            Q = np.zeros_like(E)
            with np.errstate(divide="ignore", invalid="ignore"):
                Q[:, 0, 1] = np.where(rr > 0, E[:, 1, 0] / (2 * rr), 0.0)
                Q[:, 1, 0] = np.where(rr > 0, E[:, 0, 1] / (2 * rr), 0.0)
    else:
        warm = start if start is not None and start[0].shape == (E.shape[0], r) else None
        # E is a float64 stack, nonnegative by construction (finiteness is still checked)
        rr, u, v = perron_vectors_unchecked(E, rtol=REFINE_PERRON_RTOL,
                                            max_iter=REFINE_PERRON_MAX_ITER, start=warm)
        if every:
            rho = rr
        else:
            rho[ok] = rr
        vecs = (u, v)
        if gradient:
            vu = np.sum(v * u, axis=1)
            # the norms as np.linalg.norm(., axis=1) computes them (without its checks)
            nu, nv = np.sqrt(np.sum(u * u, axis=1)), np.sqrt(np.sum(v * v, axis=1))
            simple = vu > SIMPLE_COSINE * nu * nv
            if not simple.all():
                vu = np.where(simple, vu, np.inf)  # not simple: no derivative, a zero gradient
            Q = v[:, :, None] * u[:, None, :] / vu[:, None, None]
            _diagonal(Q)[...] = 0.0
    if gradient:
        ph = _phase(Gok, m)
        Gk = Q / dk[:, None, :] * ph  # off-diagonal entries
        diag_coef = -np.sum(Q * m, axis=1) / dk**2  # (n, r): sum_i Q_ij |G_ij| / d_j^2
        _diagonal(Gk)[...] = diag_coef * np.diagonal(ph, axis1=1, axis2=2)
        if Gamma is None:  # every frequency: Gk is the whole gradient
            Gamma = Gk
        else:
            Gamma[ok] = Gk
    return rho, Gamma, vecs


def perron_root(G: np.ndarray, *, gradient: bool = False
                ) -> tuple[np.ndarray, np.ndarray | None]:
    """``rho(|E|)`` per frequency of ``G`` ``(n_freq, r, r)`` and, optionally, ``d rho / d G``.

    Returns ``(rho, Gamma)`` with ``d rho_k = Re sum_ij conj(Gamma[k, i, j]) dG[k, i, j]``;
    frequencies with a zero diagonal element give ``rho = inf`` and a zero gradient, and
    so do (for the gradient only) those whose Perron root is not simple. The root and the
    right and left Perron vectors come from the batched
    :func:`frfdecouple._linalg.perron_vectors` (to ``REFINE_PERRON_RTOL``); ``r = 2`` by
    the closed form ``sqrt(E_01 E_10)``.
    """
    rho, Gamma, _ = _perron(G, gradient=gradient, start=None)
    return rho, Gamma


def _cond_unit(M: np.ndarray, axis: int) -> float:
    n = np.linalg.norm(M, axis=axis, keepdims=True)
    n[n == 0] = 1.0
    s = np.linalg.svd(M / n, compute_uv=False)
    return float(s[0] / s[-1]) if s[-1] > 0 else float("inf")


def _log_cond_columns(T0: np.ndarray, A: np.ndarray) -> tuple[float, np.ndarray]:
    """``log cond`` of ``T = T0 A^-1`` with unit-norm columns, and its gradient in ``A``.

    With ``N = T D^-1`` (``D`` the column norms) and ``N = U S V^T``,
    ``d log(s_1 / s_n) = <u_1 v_1^T / s_1 - u_n v_n^T / s_n, dN>`` (simple extreme singular
    values), ``dN_j = (I - N_j N_j^T) dT_j / D_j`` and ``dT = -T dA A^-1``. Raises
    ``LinAlgError`` for a singular ``A``; returns ``inf`` (and a zero gradient) for a
    rank-deficient ``T``.
    """
    Ainv = np.linalg.inv(A)
    T = T0 @ Ainv
    c = np.linalg.norm(T, axis=0)
    c[c == 0] = 1.0
    N = T / c
    U, s, Vt = np.linalg.svd(N, full_matrices=False)
    if not (s[-1] > 0 and np.isfinite(s[0])):
        return float("inf"), np.zeros_like(A)
    GN = np.outer(U[:, 0], Vt[0]) / s[0] - np.outer(U[:, -1], Vt[-1]) / s[-1]
    GT = (GN - N * np.sum(N * GN, axis=0)) / c
    return float(np.log(s[0] / s[-1])), -(T.T @ GT) @ Ainv.T


def _stat_ranks(n: int) -> set[int]:
    """Positions of the sorted values that ``np.median`` and ``np.quantile(., 0.9)`` of
    ``n`` values read (with their neighbours, whatever the rounding of the position)."""
    out = {n // 2 - 1, n // 2}
    for q in (0.5, 0.9):
        lo = int(np.floor(q * (n - 1)))
        out |= {lo - 1, lo, lo + 1}
    return {k for k in out if 0 <= k < n}


#: Margin (in ``log cond``) by which :func:`_log_cond_below` must find a transform below the
#: hinge: far above the rounding of singular values computed with or without vectors.
_HINGE_MARGIN = 1e-6


def _log_cond_below(T0: np.ndarray, A: np.ndarray, limit: float) -> bool:
    """Whether ``log cond`` of ``T0 A^-1`` with unit-norm columns is clearly below ``limit``
    (singular values only: the cheap test before :func:`_log_cond_columns` and its
    gradient, needed only when the hinge is active). False when in doubt or singular."""
    try:
        T = T0 @ np.linalg.inv(A)
    except np.linalg.LinAlgError:
        return False
    c = np.linalg.norm(T, axis=0)
    c[c == 0] = 1.0
    s = np.linalg.svd(T / c, compute_uv=False)
    if not (s[-1] > 0 and np.isfinite(s[0])):
        return False
    return bool(np.log(s[0] / s[-1]) < limit - _HINGE_MARGIN)


#: Slack (in ``log cond``) of :func:`_log_cond_bounded_below` beyond ``_HINGE_MARGIN``: many
#: orders of magnitude above the rounding of the singular values that
#: :func:`_log_cond_below` computes (relative ``~ r eps cond``, below ``1e-11`` here).
_BOUND_SLACK = 1e-3


def _cond_bound_start(T0: np.ndarray) -> tuple[np.ndarray, float] | None:
    """The column norms ``c0`` of ``T0`` and ``log(sqrt(r) cond(N0))`` (``N0 = T0`` with unit
    columns), for :func:`_log_cond_bounded_below`; ``None`` for a zero column or a
    rank-deficient ``T0``."""
    c0 = np.linalg.norm(T0, axis=0)
    k0 = _cond_unit(T0, 0)
    if not (np.all(c0 > 0) and np.isfinite(k0)):
        return None
    return c0, float(np.log(np.sqrt(T0.shape[1]) * k0))


def _log_cond_bounded_below(X: np.ndarray, start: tuple[np.ndarray, float] | None,
                            limit: float) -> bool:
    """A sufficient condition for :func:`_log_cond_below` ``(T0, I + X, limit)``, from a
    bound and without a singular value decomposition: True only where that test is True.

    With ``T = T0 (I + X)^-1``, ``D0`` the column norms of ``T0`` and ``N0 = T0 D0^-1``:
    ``T D0^-1 = N0 (I + Y)^-1`` with ``Y = D0 X D0^-1``, so ``cond(T D0^-1) <= cond(N0)
    (1 + ||Y||) / (1 - ||Y||)`` for ``||Y||_2 <= ||Y||_F < 1``, and by van der Sluis's
    theorem the unit-column scaling is within ``sqrt(r)`` of the best column scaling:
    ``cond(T D^-1) <= sqrt(r) cond(T D0^-1)`` (N. J. Higham, *Accuracy and Stability of
    Numerical Algorithms*, 2nd ed., SIAM 2002, theorem 7.5). The bound is tested below
    ``limit`` with the margin of :func:`_log_cond_below` plus ``_BOUND_SLACK``; ``||Y||_F``
    is kept below 1/2 (``I + X`` far from singular, where the computed test is exact to
    rounding).
    """
    if start is None:
        return False
    c0, log_bound0 = start
    Y = c0[:, None] * X / c0[None, :]
    d = float(np.sqrt(np.sum(Y * Y)))
    if not d < 0.5:  # NaN too
        return False
    return log_bound0 + float(np.log((1.0 + d) / (1.0 - d))) < limit - _HINGE_MARGIN - _BOUND_SLACK


def _in_safe_range(G0: np.ndarray) -> np.ndarray:
    """``G0`` itself when its diagonal's largest magnitude lies in ``[2^-SAFE_EXP,
    2^SAFE_EXP]`` (:func:`frfdecouple._scaling.pow2_unit_outside`), else ``G0`` divided by
    the power of two nearest it (exact).

    The surrogate depends on ``G`` through the ratios ``|G_ij| / |G_jj|`` only, so the
    scaling changes no iterate; squares of the magnitudes of a plant in units of 1e-300
    underflowed, and the L-BFGS optimum came out NaN (seen in ``robust_decouple_sets``,
    which refines on the sets as measured). The diagonal alone is read (``r`` entries a
    frequency, not ``r^2``): off it, the entries are the diagonal's times ratios.
    """
    r = G0.shape[1]
    if G0.size == 0:
        return G0
    unit = pow2_unit_outside(float(np.abs(G0[:, np.arange(r), np.arange(r)]).max()))
    return G0 if unit == 1.0 else G0 / unit


def refine_transforms(
    G0: np.ndarray,
    Ty0: np.ndarray,
    Tu0: np.ndarray,
    *,
    max_cond: float,
    max_iter: int | None = None,
) -> RefineOutcome:
    """Minimise the surrogate from ``(Ty0, Tu0)``; see the module docstring.

    ``G0`` is ``(n_band, r, r)``: the decoupled plant over the band for the
    starting transforms. Conditioning is measured on unit-norm columns of
    ``Ty`` and rows of ``Tu`` (the documented normalisation).
    """
    nf, r, _ = G0.shape
    G0 = _in_safe_range(G0)
    if r >= 3:  # only the median and the 90th percentile over the band are read
        ok0, E0 = _interaction_only(G0)
        rho0 = np.full(nf, np.inf)
        n_ok = E0.shape[0]
        if n_ok:
            rho0[ok0] = perron_root_ranked(E0, _stat_ranks(n_ok))
        del E0
    else:
        rho0, _ = perron_root(G0)
    finite = np.isfinite(rho0)
    if not finite.any():  # (the L-BFGS then failed in numpy: "zero-size array to reduction")
        raise ValueError("rho(|E|) of the start is infinite at every frequency of the band "
                         "(a zero diagonal element of its decoupled plant): nothing to refine")
    scale = float(np.median(rho0[finite]))
    delta = max(1e-3 * scale, 1e-12)
    keep = np.flatnonzero(finite)
    n_keep = max(MAX_ENTRIES // (r * r), 50)
    if keep.size > n_keep:  # evenly spaced subset: the acceptance test uses the whole band
        keep = keep[np.unique(np.linspace(0, keep.size - 1, n_keep).round().astype(int))]
    G0 = np.ascontiguousarray(G0[keep])  # one copy of the frequencies used, not of the band
    q90_0 = float(np.quantile(rho0[finite], 0.9))
    # an exactly decoupled start (rho = 0 over the band) has q90_0 = 0: log(0) warned
    target = P90_TARGET * q90_0
    log_target = np.log(target) if target > 0 else np.log(1e-300)
    nb = max(G0.shape[0], 1)
    qr = np.linspace(0.0, 1.0, nb)
    kernel = np.exp(-0.5 * ((qr - 0.5) / MEDIAN_WIDTH) ** 2)
    kernel /= kernel.sum()
    eye = np.eye(r)
    log_max = np.log(max_cond)
    pen_w = 10.0
    reg = 1e-6

    def split(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return eye + x[: r * r].reshape(r, r), eye + x[r * r:].reshape(r, r)

    bound_y, bound_u = _cond_bound_start(Ty0), _cond_bound_start(Tu0.T)

    def penalty(x: np.ndarray) -> tuple[float, np.ndarray]:
        """The hinge on ``log cond`` of both transforms and its (analytic) gradient in ``x``."""
        A, B = split(x)
        hinge = log_max - 0.05
        # A - I and B^T - I exactly (Sterbenz: the diagonals stay within [1/2, 2] wherever
        # the bound can hold), for the bound; the exact test where it does not decide
        if ((_log_cond_bounded_below(A - eye, bound_y, hinge)
             or _log_cond_below(Ty0, A, hinge))
                and (_log_cond_bounded_below(B.T - eye, bound_u, hinge)
                     or _log_cond_below(Tu0.T, B.T, hinge))):
            return 0.0, np.zeros_like(x)  # both hinges inactive: no gradient to compute
        try:
            lc_y, g_y = _log_cond_columns(Ty0, A)
            lc_u, g_u = _log_cond_columns(Tu0.T, B.T)  # unit rows of Tu: columns of Tu^T
        except np.linalg.LinAlgError:
            return 1e6, np.zeros_like(x)
        if not (np.isfinite(lc_y) and np.isfinite(lc_u)):
            return 1e6, np.zeros_like(x)
        p = 0.0
        gp = np.zeros_like(x)
        for lc, gm, sl in ((lc_y, g_y, slice(0, r * r)), (lc_u, g_u.T, slice(r * r, None))):
            excess = lc - (log_max - 0.05)
            if excess > 0:
                p += pen_w * excess**2
                gp[sl] = 2 * pen_w * excess * gm.ravel()
        return p, gp

    warm: list[tuple[np.ndarray, np.ndarray] | None] = [None]  # the last evaluation's vectors

    # the start's real and imaginary parts stacked, (2 nf, r, r): the real transforms act on
    # them by real matrix products, half the flops of the complex products of the complex
    # stack by a real matrix (which multiply by its zero imaginary parts) and, with
    # OpenBLAS's kernels, the same bits (each entry the same sequence of fused
    # multiply-adds; checked from 3 to 64 channels)
    S0 = np.concatenate([G0.real, G0.imag])
    nk = G0.shape[0]

    def fun(x: np.ndarray) -> tuple[float, np.ndarray]:
        A, B = split(x)
        S0B = S0 @ B  # G0 B, stacked
        SG = A @ S0B  # A G0 B, stacked
        G = np.empty(G0.shape, dtype=np.complex128)
        G.real = SG[:nk]
        G.imag = SG[nk:]
        rho, Gam, vecs = _perron(G, gradient=True, start=warm[0])
        if vecs is not None:
            warm[0] = vecs
        fin = np.isfinite(rho)
        if not fin.all():
            return 1e6, np.zeros_like(x)
        # smoothed median of log(rho): an L-estimator, weights by rank around the middle
        order = np.argsort(rho)
        c = np.empty_like(rho)
        c[order] = kernel
        rd = rho + delta
        f = float(np.sum(c * np.log(rd)))
        dw = c / rd
        # hinge on the 90th percentile (linear interpolation of two order statistics)
        pos = 0.9 * (rho.size - 1)
        lo = int(np.floor(pos))
        hi = min(lo + 1, rho.size - 1)
        t = pos - lo
        q = (1 - t) * rho[order[lo]] + t * rho[order[hi]]
        excess = np.log(max(q, 1e-300)) - log_target
        if excess > 0:
            f += P90_WEIGHT * excess**2
            c = 2 * P90_WEIGHT * excess / q
            dw[order[lo]] += c * (1 - t)
            dw[order[hi]] += c * t
        wgt = dw[:, None, None]
        Gw = np.zeros_like(G) if Gam is None else Gam * wgt
        # the two contractions as one real matrix product each (sums over frequency and one
        # index): gA = Re sum_k Gw_k G0B_k^H, gB = Re sum_k (A G0_k)^H Gw_k
        # (the operands of gA written in their (r, 2 nf, r) layout by two strided copies each:
        # the same arrays as the transposed copies of the stacked real and imaginary parts)
        Gw_r = np.concatenate([Gw.real, Gw.imag], axis=0)  # (2 nf, r, r)
        gA = (np.ascontiguousarray(S0B.transpose(1, 0, 2)).reshape(r, -1)
              @ _stacked_transposed(Gw).reshape(r, -1).T).T
        gB = (A @ S0).reshape(-1, r).T @ Gw_r.reshape(-1, r)  # A G0, stacked
        g = np.concatenate([gA.ravel(), gB.ravel()])
        # penalty (analytic gradient) and a tiny ridge against drifting along the gauge
        p0, gp = penalty(x)
        f += p0 + reg * float(x @ x)
        g = g + 2 * reg * x
        if p0 > 0:
            g = g + gp
        return f, g

    x0 = np.zeros(2 * r * r)
    from scipy.optimize import minimize  # imported here: CLI start-up

    # the subset's products and L-BFGS's vector operations are small: BLAS threads only
    # add synchronisation (a no-op under robust_decouple's own limit for small plants)
    with blas_threads_for(2 * G0.size):
        f0, _ = fun(x0)
        res = minimize(fun, x0, jac=True, method="L-BFGS-B",
                       options={"maxiter": MAX_ITER if max_iter is None else max_iter,
                                "gtol": 1e-9, "ftol": 1e-12})
    x = np.asarray(res.x, dtype=float)
    if not np.all(np.isfinite(x)):
        # the objective overflowed on the way (a start spanning most of the float64 range:
        # one corrupted sample of 1e300 beside entries of 1): L-BFGS stopped on a NaN gradient
        raise ValueError("the L-BFGS optimum is not finite (the objective overflowed: the "
                         "band's decoupled plant spans most of the float64 range)")
    A, B = split(x)
    try:
        Ty = Ty0 @ np.linalg.inv(A)
        Tu = np.linalg.inv(B) @ Tu0
    except np.linalg.LinAlgError:
        x = np.zeros_like(x)
        Ty, Tu = np.array(Ty0, dtype=float), np.array(Tu0, dtype=float)
    return RefineOutcome(Ty=Ty, Tu=Tu, Ty0=np.array(Ty0, dtype=float),
                         Tu0=np.array(Tu0, dtype=float), x=x, objective_start=float(f0),
                         objective_end=float(res.fun), n_iter=int(res.nit),
                         message=str(res.message))
