"""Nyquist encirclement counts and small-gain bounds from sampled frequency responses.

Pure maths on arrays, batched over frequency (and over curves): the
generalized Nyquist count of ``det(I + L(jw))`` with its closures at 0 and
at infinity, and the D-scaled upper bound of the structured singular value
for a diagonal structure. See
[method, section 8](../../../docs/method.md#8-loops-and-stability).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "MAX_PHASE_STEP_DEG",
    "MAX_LOOP_PHASE_STEP_DEG",
    "UNRESOLVED_LOOP_FLOOR",
    "unresolved_loop",
    "HIGH_LOOP_MAX",
    "LOW_LOOP_MAX",
    "LOW_SLOPE_TOL",
    "LOW_ANGLE_TOL_DEG",
    "Winding",
    "low_slope",
    "high_slope",
    "winding",
    "siso_windings",
    "first_order_low",
    "spectral_radius",
    "mu_upper_bound",
]

#: Largest step (deg) of the phase of ``det(I + L)`` between neighbouring bins
#: for which the count is trusted: a larger step could hide a turn round the
#: origin between the bins, and the verdict is then undetermined.
MAX_PHASE_STEP_DEG = 45.0
#: The spectral radius of ``L`` at the top of the grid must be below this:
#: every ``1 + lambda_i`` then has a positive real part (each within
#: ``asin(0.5) = 30`` deg of the real axis), so ``det(I + L)`` cannot turn
#: round the origin above the grid as long as ``|lambda_i|`` keeps falling.
HIGH_LOOP_MAX = 0.5
#: Below the grid the loop may instead be small: spectral radius of ``L``
#: below this at the lowest bin and not rising toward DC (a zero at DC, as
#: velocity sensors give); every ``1 + lambda_i`` then keeps a positive real
#: part down to 0 and ``det(I + L)`` cannot turn round the origin there.
LOW_LOOP_MAX = 0.9
#: The low-frequency log-log slope of ``|det(I + L)|`` must lie this close to
#: an integer ``p`` (the curve is then in its asymptote ``c s^p``, and the
#: closure at 0 and the indentation are known); otherwise undetermined.
LOW_SLOPE_TOL = 0.15
#: A loop ``l`` whose own phase steps by more than this (deg) between neighbouring bins
#: where ``|l|`` is at least ``UNRESOLVED_LOOP_FLOOR`` at one of them has a feature the grid
#: does not resolve (a lightly damped mode between the bins flips the phase of ``l`` by
#: about 180 deg and can carry ``|l|`` far above 1 there, round -1, while ``1 + l`` at the
#: bins moves little): the count is undetermined.
MAX_LOOP_PHASE_STEP_DEG = 90.0
#: See ``MAX_LOOP_PHASE_STEP_DEG``: below this ``|l|`` an unresolved mode would need a
#: quality factor above 10 to reach -1 between the bins, and the step is not held against
#: the count.
UNRESOLVED_LOOP_FLOOR = 0.1
#: ... and the phase at the lowest bin this close (deg) to that asymptote's,
#: ``p * 90 deg`` or ``p * 90 + 180 deg`` (``c`` is real for a real system).
LOW_ANGLE_TOL_DEG = 15.0


@dataclass(frozen=True)
class Winding:
    """The encirclement count of one curve, or why there is none.

    Attributes
    ----------
    count : int or None
        Anticlockwise encirclements of the origin over the whole Nyquist
        contour (positive and mirrored negative frequencies, closures at 0
        and infinity, indentation to the right of 0); ``None`` when the data
        cannot decide.
    reason : str or None
        Why ``count`` is ``None``.
    low_order : int or None
        The power ``p`` of the low-frequency asymptote ``c s^p`` (``-m`` for
        ``m`` integrators left in ``det(I + L)``).
    """

    count: int | None
    reason: str | None
    low_order: int | None


def low_slope(freq: np.ndarray, mag: np.ndarray) -> np.ndarray:
    """Least-squares log-log slope of ``mag`` over the lowest octave of ``freq`` (>= 3 bins).

    ``freq`` (n_freq,) positive, increasing; ``mag`` (..., n_freq) positive.
    Returns the slope per curve, shape ``mag.shape[:-1]``.
    """
    n = octave_index(freq) + 1
    x = np.log(freq[:n])
    y = np.log(np.maximum(mag[..., :n], np.finfo(float).tiny))
    xc = x - x.mean()
    with np.errstate(invalid="ignore"):  # an infinite mag: NaN slope (its curve is refused)
        return np.asarray(((y - y.mean(axis=-1, keepdims=True)) * xc).sum(axis=-1) / (xc @ xc))


def high_slope(freq: np.ndarray, mag: np.ndarray) -> np.ndarray:
    """Least-squares log-log slope of ``mag`` over the highest octave of ``freq`` (>= 3 bins).

    The mirror of :func:`low_slope` at the top of the grid: ``freq`` (n_freq,) positive,
    increasing; ``mag`` (..., n_freq) positive. Returns the slope per curve.

    Examples
    --------
    >>> import numpy as np
    >>> f = np.geomspace(1.0, 100.0, 41)
    >>> np.round(high_slope(f, np.stack([1.0 / f, f**2])), 6).tolist()
    [-1.0, 2.0]
    """
    n = max(3, int(freq.size - np.searchsorted(freq, 0.5 * freq[-1], side="left")))
    n = min(n, freq.size)
    x = np.log(freq[-n:])
    y = np.log(np.maximum(mag[..., -n:], np.finfo(float).tiny))
    xc = x - x.mean()
    with np.errstate(invalid="ignore"):
        return np.asarray(((y - y.mean(axis=-1, keepdims=True)) * xc).sum(axis=-1) / (xc @ xc))


def _wrap_deg(a: np.ndarray | float) -> np.ndarray:
    """Angles in degrees wrapped into ``(-180, 180]``."""
    return 180.0 - np.mod(180.0 - np.asarray(a, dtype=float), 360.0)


def winding(freq: np.ndarray, phase: np.ndarray, mag: np.ndarray,
            top_phase: np.ndarray, top_radius: np.ndarray,
            bottom_phase: np.ndarray, bottom_radius: np.ndarray,
            bottom_radius_slope: np.ndarray, bottom_first_order: np.ndarray,
            first_order_phase: np.ndarray, first_order_index: int, *,
            unbounded_low: np.ndarray | None = None,
            top_radius_slope: np.ndarray | None = None) -> list[Winding]:
    """Generalized Nyquist counts of sampled curves ``F(j 2 pi f) = mag * exp(j phase)``.

    Parameters
    ----------
    freq : ndarray (n_freq,)
        Positive, strictly increasing grid (Hz).
    phase : ndarray (m, n_freq)
        Phase (rad, any branch) of each curve ``F = det(I + L)``.
    mag : ndarray (m, n_freq)
        ``|F|``.
    top_phase : ndarray (m,)
        ``sum_i arg(1 + lambda_i)`` at the top bin, each term principal: the
        phase of ``F`` there on the branch that joins it to ``F(inf) = 1``.
    top_radius : ndarray (m,)
        Spectral radius of ``L`` at the top bin.
    bottom_phase, bottom_radius : ndarray (m,)
        The same at the lowest bin.
    bottom_radius_slope : ndarray (m,)
        Log-log slope of the spectral radius of ``L`` over the lowest octave.
    bottom_first_order : ndarray of bool (m,)
        Whether ``L`` is in a first-order asymptote ``L ~ s M`` over the lowest
        octave (every eigenvalue's magnitude with slope within
        ``LOW_SLOPE_TOL`` of 1: a zero at DC in every loop and no integrator).
    first_order_phase : ndarray (m,)
        ``sum_i arg(1 + lambda_i)`` at bin ``first_order_index`` (the top of
        the lowest octave): with a first-order asymptote the count starts
        there, the asymptote accounting for the octave below it.
    first_order_index : int
    unbounded_low : ndarray of bool (m,), optional
        Curves known to grow without bound toward DC (a controller's integrator in
        the loop): the small-loop closure, which assumes the loop stays small below
        the grid, is not used for them.
    top_radius_slope : ndarray (m,), optional
        Log-log slope of the spectral radius of ``L`` over the highest octave
        (:func:`high_slope`). The closure at infinity assumes ``|lambda_i|`` keeps
        falling above the grid; a curve whose radius still rises there (slope above
        ``LOW_SLOPE_TOL``: the grid stops on the flank of a resonance) is undetermined.

    Returns
    -------
    list of Winding, one per curve.

    Notes
    -----
    With the contour going up the imaginary axis and closing through the
    right half plane at infinity (where a strictly proper ``L`` vanishes and
    ``F = 1``), the total change of ``arg F`` is
    ``2 (d_low + d_grid + d_high) + p pi``: the positive frequencies and their
    conjugate mirror contribute alike, ``d_grid`` is the sum of the wrapped
    steps between bins, ``d_high = -top_phase`` joins the top bin to 1, and
    below the grid either the loop is small (spectral radius below
    ``LOW_LOOP_MAX`` at the lowest bin and not rising toward DC: as at the
    top, ``F`` cannot turn round the origin, ``p = 0`` and ``d_low =
    bottom_phase``), or the loop is in a first-order asymptote ``L ~ s M``
    (then ``det(I + L) = prod(1 + j w mu_i)`` and each factor runs on a
    straight segment from 1: again ``p = 0``, ``d_low = bottom_phase``), or
    ``F ~ c (j w)^p`` with real ``c``, so ``d_low`` is the
    small angle between ``F`` at the lowest bin and that asymptote and the
    indentation ``s = eps exp(j theta)``, ``theta`` from ``-pi/2`` to
    ``pi/2``, adds ``p pi``.
    """
    m = phase.shape[0]
    steps = _wrap_deg(np.rad2deg(np.diff(phase, axis=1)))
    slope = low_slope(freq, mag)
    def one(c: int, allow_small: bool) -> Winding:
        start = 0
        small_low = bool(bottom_first_order[c]) or (
            allow_small and bottom_radius[c] < LOW_LOOP_MAX
            and bottom_radius_slope[c] >= -LOW_SLOPE_TOL)
        p = 0 if small_low else int(np.rint(slope[c]))
        if bottom_first_order[c]:
            start = first_order_index
            d_low = float(np.rad2deg(first_order_phase[c]))
        elif small_low:
            d_low = float(np.rad2deg(bottom_phase[c]))
        elif abs(slope[c] - p) > LOW_SLOPE_TOL:
            return Winding(None, (
                f"the grid does not reach low enough for the closure at 0: |det(I + L)| has a "
                f"log-log slope of {slope[c]:.2f} over the lowest octave from {freq[0]:g} Hz, "
                f"not within {LOW_SLOPE_TOL} of a whole power of s"), None)
        ph0 = np.rad2deg(phase[c, 0])
        if not small_low:
            dev0 = float(_wrap_deg(ph0 - 90.0 * p))
            dev180 = float(_wrap_deg(ph0 - 90.0 * p - 180.0))
            d_low = dev0 if abs(dev0) <= abs(dev180) else dev180
        if not small_low and abs(d_low) > LOW_ANGLE_TOL_DEG:
            return Winding(None, (
                f"the grid does not reach low enough for the closure at 0: the phase of "
                f"det(I + L) at {freq[0]:g} Hz is {float(_wrap_deg(ph0)):.1f} deg, "
                f"{abs(d_low):.1f} deg from its s^{p} asymptote (at most {LOW_ANGLE_TOL_DEG:g})"),
                p)
        if top_radius[c] >= HIGH_LOOP_MAX:
            return Winding(None, (
                f"the grid does not reach high enough for |L| to be small: the spectral radius "
                f"of L at {freq[-1]:g} Hz is {top_radius[c]:.3g} (needs < {HIGH_LOOP_MAX:g})"),
                p)
        if top_radius_slope is not None and top_radius_slope[c] > LOW_SLOPE_TOL:
            return Winding(None, (
                f"the grid does not reach high enough for |L| to be small: the spectral radius "
                f"of L rises toward {freq[-1]:g} Hz (log-log slope {top_radius_slope[c]:.2f} "
                f"over the highest octave, where it is {top_radius[c]:.3g}): the grid stops on "
                "the flank of a resonance, and |L| need not stay small above it"), p)
        worst_c = float(np.abs(steps[c, start:]).max()) if start < steps.shape[1] else 0.0
        if worst_c > MAX_PHASE_STEP_DEG:
            k = start + int(np.argmax(np.abs(steps[c, start:])))
            return Winding(None, (
                f"the phase of det(I + L) steps by {abs(steps[c, k]):.0f} deg between "
                f"{freq[k]:g} and {freq[k + 1]:g} Hz (more than {MAX_PHASE_STEP_DEG:g} deg: "
                f"the grid is too coarse to follow it)"), p)
        if not small_low and p == 0 and bottom_radius_slope[c] < -LOW_SLOPE_TOL:
            # |det(I + L)| flat only because L is still small: L grows toward DC, and where
            # it passes 1 below the grid det(I + L) leaves that asymptote (a negative
            # integral gain, -K/s, hides a right-half-plane pole there)
            return Winding(None, (
                f"the grid does not reach low enough for the closure at 0: the loop grows "
                f"toward DC (its spectral radius has a log-log slope of "
                f"{bottom_radius_slope[c]:.2f} over the lowest octave) but is "
                f"{bottom_radius[c]:.3g} at {freq[0]:g} Hz, not yet in its asymptote"), p)
        total = 2.0 * (d_low + steps[c, start:].sum() - np.rad2deg(top_phase[c])) + 180.0 * p
        turns = total / 360.0
        return Winding(int(np.rint(turns)), None, p)

    out: list[Winding] = []
    for c in range(m):
        if not np.all(np.isfinite(mag[c])) or np.any(mag[c] == 0):
            out.append(Winding(None, "det(I + L) is zero or not finite on the grid", None))
            continue
        w = one(c, True)
        small = (not bottom_first_order[c] and bottom_radius[c] < LOW_LOOP_MAX
                 and bottom_radius_slope[c] >= -LOW_SLOPE_TOL)
        if w.count is not None and small and unbounded_low is not None and unbounded_low[c]:
            # the count closed the loop at 0 as small, but an integrator makes it grow without
            # bound below the grid: the closure must come from the integrator's asymptote
            # (a negative integral gain, -K/s, hides a right-half-plane pole there)
            w = one(c, False)
            if w.count is None and w.reason is not None:
                w = Winding(None, w.reason + " (the loop's integrator rules out closing it as "
                            "a small loop below the grid)", w.low_order)
        out.append(w)
    return out


def unresolved_loop(freq: np.ndarray, loops: np.ndarray) -> list[str | None]:
    """Per loop ``l`` ``(m, n_freq)``: why the grid does not resolve it, or ``None``.

    A step of the phase of ``l`` itself above ``MAX_LOOP_PHASE_STEP_DEG`` between
    neighbouring bins where ``|l| >= UNRESOLVED_LOOP_FLOOR`` at one of them: a lightly
    damped mode between the bins (its phase flips by 180 deg) can take ``l`` round -1
    unseen, while ``1 + l`` at the bins moves little.

    Examples
    --------
    >>> import numpy as np
    >>> f = np.geomspace(1.0, 100.0, 41)
    >>> unresolved_loop(f, (5.0 / (1j * f))[None])  # an integrator: resolved
    [None]
    >>> l = 0.5 * np.exp(-1j * np.pi * np.arange(f.size) * 0.6)  # 108 deg per bin
    >>> unresolved_loop(f, l[None])[0][:44]
    'the phase of the loop itself steps by 108 de'
    """
    out: list[str | None] = []
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = loops[:, 1:] / loops[:, :-1]
    st = np.abs(np.rad2deg(np.angle(ratio)))
    big = np.maximum(np.abs(loops[:, 1:]), np.abs(loops[:, :-1])) >= UNRESOLVED_LOOP_FLOOR
    bad = big & np.isfinite(st) & (st > MAX_LOOP_PHASE_STEP_DEG)
    for c in range(loops.shape[0]):
        if not bad[c].any():
            out.append(None)
            continue
        k = int(np.nonzero(bad[c])[0][np.argmax(st[c][bad[c]])])
        out.append(
            f"the phase of the loop itself steps by {st[c, k]:.0f} deg between {freq[k]:g} and "
            f"{freq[k + 1]:g} Hz where |l| is {max(abs(loops[c, k]), abs(loops[c, k + 1])):.3g} "
            f"(more than {MAX_LOOP_PHASE_STEP_DEG:g} deg at |l| >= {UNRESOLVED_LOOP_FLOOR:g}): "
            "a lightly damped mode between the bins can take it round -1 unseen; the grid is "
            "too coarse to follow it")
    return out


def siso_windings(freq: np.ndarray, loops: np.ndarray, *,
                  integrators: np.ndarray | None = None) -> list[Winding]:
    """:func:`winding` of ``1 + l`` for SISO loops ``l`` ``(m, n_freq)`` on positive ``freq``.

    ``integrators`` (bool per loop): loops whose controller has a pole at ``s = 0``; their
    ``|l|`` grows without bound toward DC, so the closure at 0 needs the grid to reach the
    integrator's asymptote (the small-loop closure is not used).
    """
    F = 1.0 + loops
    mag_l = np.abs(loops)
    slope = low_slope(freq, mag_l)
    quarter = np.abs(_wrap_deg(np.abs(np.rad2deg(np.angle(loops[:, 0]))) - 90.0))
    first = (np.abs(slope - 1.0) <= LOW_SLOPE_TOL) & (quarter <= LOW_ANGLE_TOL_DEG)
    k = octave_index(freq)
    out = winding(freq, np.unwrap(np.angle(F), axis=1), np.abs(F), np.angle(F[:, -1]),
                  mag_l[:, -1], np.angle(F[:, 0]), mag_l[:, 0], slope, first,
                  np.angle(F[:, k]), k, unbounded_low=integrators,
                  top_radius_slope=high_slope(freq, mag_l))
    return [w if w.count is None or u is None else Winding(None, u, w.low_order)
            for w, u in zip(out, unresolved_loop(freq, loops), strict=True)]


def octave_index(freq: np.ndarray) -> int:
    """Index of the last bin of the lowest octave used by :func:`low_slope`."""
    n = max(3, int(np.searchsorted(freq, 2.0 * freq[0], side="right")))
    return min(n, freq.size) - 1


def first_order_low(freq: np.ndarray, eig_low: np.ndarray) -> bool:
    """Whether eigenvalues ``(n_oct, n)`` of ``L`` over the lowest octave all grow like ``s``."""
    mags = np.sort(np.abs(eig_low), axis=1).T  # (n, n_oct)
    if np.any(mags == 0):
        return False
    return bool(np.all(np.abs(low_slope(freq[:eig_low.shape[0]], mags) - 1.0) <= LOW_SLOPE_TOL))


def spectral_radius(M: np.ndarray) -> np.ndarray:
    """``max |eig|`` of each matrix of a stack ``(n_freq, n, n)``."""
    return np.abs(np.linalg.eigvals(M)).max(axis=-1)


def _perron_scaling(A: np.ndarray) -> np.ndarray:
    """``d = sqrt(y / x)`` from the Perron vectors of nonnegative ``A`` ``(n_freq, n, n)``.

    ``D A D^-1`` then has equal left and right Perron vectors, so its largest
    singular value equals the Perron root (for irreducible ``A``).
    """
    def perron(B: np.ndarray) -> np.ndarray:
        w, V = np.linalg.eig(B)
        k = np.argmax(w.real, axis=-1)
        v = np.abs(np.take_along_axis(V, k[:, None, None], axis=2)[:, :, 0])
        return v / np.maximum(v.max(axis=1, keepdims=True), np.finfo(float).tiny)

    x = perron(A)
    y = perron(np.swapaxes(A, 1, 2))
    floor = 1e-8
    return np.sqrt(np.maximum(y, floor) / np.maximum(x, floor))


def mu_upper_bound(E: np.ndarray, *, iterations: int = 40) -> np.ndarray:
    """Upper bound ``min_D sigma_max(D E D^-1)`` of ``mu(E)`` for diagonal structure.

    ``E`` ``(n_freq, n, n)`` complex. Started from the Perron scaling of
    ``|E|`` (which gives at most ``rho(|E|)``) and improved by gradient steps
    on ``log d`` (``d sigma / d log d_i = sigma (|u_i|^2 - |v_i|^2)`` with the
    top singular vectors ``u``, ``v``, estimated by power iteration), each
    frequency accepting a step only when it lowers ``sigma``. Any positive
    ``D`` gives a valid bound, and the final ``sigma_max(D E D^-1)`` is
    computed exactly (SVD); the result is also capped by ``rho(|E|)``,
    itself an upper bound of ``mu``.
    Returns ``(n_freq,)``.

    References
    ----------
    J. C. Doyle, "Analysis of feedback systems with structured
    uncertainties", IEE Proceedings D 129 (1982); S. Skogestad and
    I. Postlethwaite, *Multivariable Feedback Control*, 2nd ed., Wiley 2005,
    section 8.8 (the D-scaled upper bound and the Perron root).
    """
    E = np.asarray(E)
    if E.ndim != 3 or E.shape[1] != E.shape[2]:
        raise ValueError(f"E must be a stack of square matrices (n_freq, n, n), got shape "
                         f"{E.shape}")
    if not np.all(np.isfinite(E)):
        raise ValueError(f"E contains {int((~np.isfinite(E)).sum())} non-finite value(s); the "
                         "bound is defined for finite matrices")
    n_f, n, _ = E.shape
    A = np.abs(E)
    rho_abs = spectral_radius(A)
    if n == 1:
        return A[:, 0, 0].copy()
    logd = np.log(_perron_scaling(A))

    def scaled(ld: np.ndarray, idx: np.ndarray | slice) -> np.ndarray:
        d = np.exp(ld - ld.mean(axis=1, keepdims=True))
        return d[:, :, None] * E[idx] / d[:, None, :]

    def sigma(ld: np.ndarray, idx: np.ndarray | slice, v: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        # top singular triplet by warm-started power iteration on M^H M (an estimate
        # that steers the search; the bound returned is evaluated exactly below)
        M = scaled(ld, idx)
        for _ in range(6):
            v = np.einsum("fji,fj->fi", M.conj(), np.einsum("fij,fj->fi", M, v))
            v = v / np.maximum(np.linalg.norm(v, axis=1, keepdims=True), np.finfo(float).tiny)
        w = np.einsum("fij,fj->fi", M, v)
        sv = np.linalg.norm(w, axis=1)
        u = w / np.maximum(sv, np.finfo(float).tiny)[:, None]
        return sv, np.abs(u) ** 2, np.abs(v) ** 2, v

    v0 = np.ones((n_f, n), complex) / np.sqrt(n)
    s, u2, v2, vec = sigma(logd, slice(None), v0)
    step = np.full(n_f, 0.5)
    active = np.ones(n_f, bool)
    for _ in range(iterations):
        idx = np.nonzero(active)[0]
        if idx.size == 0:
            break
        trial = logd[idx] - step[idx, None] * (u2[idx] - v2[idx])
        # a nearly triangular E drives the steps toward an infinite scaling: a trial whose
        # exp overflows gives a non-finite sigma and is rejected like any that does not lower it
        with np.errstate(over="ignore", invalid="ignore"):
            s_t, u2_t, v2_t, vec_t = sigma(trial, idx, vec[idx])
        better = s_t < s[idx] * (1.0 - 1e-9)
        b = idx[better]
        logd[b], s[b], u2[b], v2[b] = trial[better], s_t[better], u2_t[better], v2_t[better]
        vec[b] = vec_t[better]
        step[idx] = np.where(better, step[idx] * 1.5, step[idx] * 0.25)
        active[idx] = step[idx] > 1e-3
    s = np.linalg.svd(scaled(logd, slice(None)), compute_uv=False)[:, 0]
    return np.minimum(s, rho_abs)
