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
``|E_ij| = |G_ij| / |G_jj|`` and ``G = A G0 B``. The penalty gradient is by
finite differences (it costs a few small SVDs).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["refine_transforms", "RefineOutcome", "perron_root"]

#: The optimisation uses at most ``MAX_ENTRIES / r^2`` frequencies of the band (an evenly
#: spaced subset; 3000 for 2x2, 333 for 6x6) to stay fast.
MAX_ENTRIES = 12000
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
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(mag > 0, G / np.where(mag > 0, mag, 1.0), 0.0)


def perron_root(G: np.ndarray, *, gradient: bool = False
                ) -> tuple[np.ndarray, np.ndarray | None]:
    """``rho(|E|)`` per frequency of ``G`` ``(n_freq, r, r)`` and, optionally, ``d rho / d G``.

    Returns ``(rho, Gamma)`` with ``d rho_k = Re sum_ij conj(Gamma[k, i, j]) dG[k, i, j]``;
    frequencies with a zero diagonal element give ``rho = inf`` and a zero gradient.
    """
    nf, r, _ = G.shape
    mag = np.abs(G)
    idx = np.arange(r)
    d = mag[:, idx, idx]  # (nf, r)
    ok = np.all(d > 0, axis=1)
    rho = np.full(nf, np.inf)
    Gamma = np.zeros_like(G) if gradient else None
    if r == 1:
        rho[:] = 0.0
        return rho, Gamma
    if not ok.any():
        return rho, Gamma
    m = mag[ok]
    dk = d[ok]
    E = m / dk[:, None, :]
    E[:, idx, idx] = 0.0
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
        w, V = np.linalg.eig(E)
        k = np.argmax(w.real, axis=1)
        rr = np.maximum(w.real[np.arange(w.shape[0]), k], 0.0)
        rho[ok] = rr
        if gradient:
            u = np.abs(V[np.arange(V.shape[0]), :, k])  # right Perron vectors
            wl, Vl = np.linalg.eig(np.swapaxes(E, 1, 2))
            kl = np.argmax(wl.real, axis=1)
            v = np.abs(Vl[np.arange(Vl.shape[0]), :, kl])  # left Perron vectors
            vu = np.sum(v * u, axis=1)
            vu[vu == 0] = np.inf
            Q = v[:, :, None] * u[:, None, :] / vu[:, None, None]
            Q[:, idx, idx] = 0.0
    if Gamma is not None:
        ph = _phase(G[ok], m)
        Gk = Q / dk[:, None, :] * ph  # off-diagonal entries
        Gk[:, idx, idx] = 0.0
        diag_coef = -np.sum(Q * m, axis=1) / dk**2  # (n, r): sum_i Q_ij |G_ij| / d_j^2
        Gk[:, idx, idx] = diag_coef * ph[:, idx, idx]
        Gamma[ok] = Gk
    return rho, Gamma


def _cond_unit(M: np.ndarray, axis: int) -> float:
    n = np.linalg.norm(M, axis=axis, keepdims=True)
    n[n == 0] = 1.0
    s = np.linalg.svd(M / n, compute_uv=False)
    return float(s[0] / s[-1]) if s[-1] > 0 else float("inf")


def refine_transforms(
    G0: np.ndarray,
    Ty0: np.ndarray,
    Tu0: np.ndarray,
    *,
    max_cond: float,
    max_iter: int = 60,
) -> RefineOutcome:
    """Minimise the surrogate from ``(Ty0, Tu0)``; see the module docstring.

    ``G0`` is ``(n_band, r, r)``: the decoupled plant over the band for the
    starting transforms. Conditioning is measured on unit-norm columns of
    ``Ty`` and rows of ``Tu`` (the documented normalisation).
    """
    nf, r, _ = G0.shape
    rho0, _ = perron_root(G0)
    finite = np.isfinite(rho0)
    scale = float(np.median(rho0[finite])) if finite.any() else 1.0
    delta = max(1e-3 * scale, 1e-12)
    G0 = G0[finite]
    n_keep = max(MAX_ENTRIES // (r * r), 50)
    if G0.shape[0] > n_keep:  # evenly spaced subset: the acceptance test uses the whole band
        G0 = G0[np.unique(np.linspace(0, G0.shape[0] - 1, n_keep).round().astype(int))]
    q90_0 = float(np.quantile(rho0[finite], 0.9)) if finite.any() else 1.0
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

    def penalty(x: np.ndarray) -> float:
        A, B = split(x)
        try:
            Ty = Ty0 @ np.linalg.inv(A)
            Tu = np.linalg.inv(B) @ Tu0
        except np.linalg.LinAlgError:
            return 1e6
        p = 0.0
        for c in (_cond_unit(Ty, 0), _cond_unit(Tu, 1)):
            if not np.isfinite(c):
                return 1e6
            excess = np.log(c) - (log_max - 0.05)
            if excess > 0:
                p += pen_w * excess**2
        return p

    def fun(x: np.ndarray) -> tuple[float, np.ndarray]:
        A, B = split(x)
        G0B = G0 @ B
        G = A @ G0B
        rho, Gam = perron_root(G, gradient=True)
        fin = np.isfinite(rho)
        if not fin.all():
            return 1e6, np.zeros_like(x)
        # smoothed median of log(rho): an L-estimator, weights by rank around the middle
        order = np.argsort(rho)
        c = np.empty_like(rho)
        c[order] = kernel
        f = float(np.sum(c * np.log(rho + delta)))
        dw = c / (rho + delta)
        # hinge on the 90th percentile (linear interpolation of two order statistics)
        pos = 0.9 * (rho.size - 1)
        lo = int(np.floor(pos))
        hi = min(lo + 1, rho.size - 1)
        t = pos - lo
        q = (1 - t) * rho[order[lo]] + t * rho[order[hi]]
        excess = np.log(max(q, 1e-300)) - np.log(P90_TARGET * q90_0)
        if excess > 0:
            f += P90_WEIGHT * excess**2
            c = 2 * P90_WEIGHT * excess / q
            dw[order[lo]] += c * (1 - t)
            dw[order[hi]] += c * t
        wgt = dw[:, None, None]
        Gw = np.zeros_like(G) if Gam is None else Gam * wgt
        gA = np.real(np.einsum("kij,klj->il", Gw, np.conj(G0B)))
        AG0 = A @ G0
        gB = np.real(np.einsum("kil,kij->lj", np.conj(AG0), Gw))
        g = np.concatenate([gA.ravel(), gB.ravel()])
        # penalty (finite differences) and a tiny ridge against drifting along the gauge
        p0 = penalty(x)
        f += p0 + reg * float(x @ x)
        g = g + 2 * reg * x
        if p0 > 0:
            h = 1e-6
            gp = np.empty_like(x)
            for i in range(x.size):
                xi = x.copy()
                xi[i] += h
                gp[i] = (penalty(xi) - p0) / h
            g = g + gp
        return f, g

    x0 = np.zeros(2 * r * r)
    f0, _ = fun(x0)
    from scipy.optimize import minimize  # imported here: CLI start-up

    res = minimize(fun, x0, jac=True, method="L-BFGS-B",
                   options={"maxiter": max_iter, "gtol": 1e-9, "ftol": 1e-12})
    x = np.asarray(res.x, dtype=float)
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
