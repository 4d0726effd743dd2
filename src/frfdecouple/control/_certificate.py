"""The independence certificate ``rho(E T~) < 1`` on arrays, and a decoupler's loop score.

With ``Lam = G diag(k)``, ``T~ = diag(lam_ii / (1 + lam_ii))`` and ``E = (G -
diag G) diag(G)^-1``, ``(E T~)_ij = lam_ij / (1 + lam_jj)`` off the diagonal
(Grosdidier and Morari 1986). See
[method, section 8](../../../docs/method.md#8-loops-and-stability).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal, overload

import numpy as np

from .._errors import as_complex_array, as_float_array, check_real
from ._nyquist import LOW_SLOPE_TOL, high_slope, low_slope, octave_index, spectral_radius
from ._siso import design_channels

__all__ = ["certificate_radius", "loops_score", "LoopsScore", "certificate_low_closure",
           "certificate_high_closure", "interaction_rises_below", "dc_rise",
           "CERTIFICATE_ROUNDING"]

#: A certificate measure ``rho(E T~)`` at most this over the lowest octave is rounding (an
#: exactly decoupled plant computed in floating point), not interaction: the closure at 0
#: below does not ask it to be in an asymptote.
CERTIFICATE_ROUNDING = 1e-12


def dc_rise(freq: np.ndarray, rho: np.ndarray) -> float | None:
    """How a measure ``rho`` ``(n,)`` on the positive increasing ``freq`` rises toward DC.

    Its least-squares log-log slope over the lowest octave where it rises (below
    ``-LOW_SLOPE_TOL``, with ``rho`` above :data:`CERTIFICATE_ROUNDING` somewhere there);
    ``None`` where it does not; NaN where ``rho`` is not finite over the lowest octave. The
    closures of the certificate and of the Nyquist count below the grid read it.

    Examples
    --------
    >>> import numpy as np
    >>> f = np.geomspace(1.0, 100.0, 41)
    >>> round(dc_rise(f, 0.1 / f), 6), dc_rise(f, np.full(f.size, 0.2))
    (-1.0, None)
    """
    low = rho[:octave_index(freq) + 1]
    if not np.all(np.isfinite(low)):
        return math.nan
    if float(low.max()) <= CERTIFICATE_ROUNDING:
        return None
    slope = float(low_slope(freq, low[None, :])[0])
    return slope if slope < -LOW_SLOPE_TOL else None


def certificate_high_closure(freq: np.ndarray, rho: np.ndarray) -> str | None:
    """Why ``rho(E T~) < 1`` on the grid says nothing above it, or ``None`` when it does.

    ``rho`` ``(n,)`` on the positive increasing ``freq``: above the grid it is taken to
    keep falling (the loops roll off); a ``rho`` that still rises over the highest octave
    (log-log slope above ``LOW_SLOPE_TOL``, and above ``CERTIFICATE_ROUNDING`` there: the
    grid stops on the flank of a coupling resonance) gives the reason.

    Examples
    --------
    >>> import numpy as np
    >>> f = np.geomspace(1.0, 100.0, 41)
    >>> certificate_high_closure(f, 0.3 / f) is None  # falling at the top: known above
    True
    >>> certificate_high_closure(f, 0.01 * f)[:31]
    'rho(E T~) rises toward 100 Hz ('
    """
    n = max(3, int(freq.size - np.searchsorted(freq, 0.5 * freq[-1], side="left")))
    top = rho[-n:]
    if not np.all(np.isfinite(top)):
        return "rho(E T~) is not finite over the highest octave"
    if float(top.max()) <= CERTIFICATE_ROUNDING:
        return None
    slope = float(high_slope(freq, rho[None, :])[0])
    if slope <= LOW_SLOPE_TOL:
        return None
    return (f"rho(E T~) rises toward {freq[-1]:g} Hz (log-log slope {slope:.2f} over the "
            f"highest octave, where it is {top[-1]:.3g}): the grid stops on the flank of a "
            "resonance of the coupling, and rho(E T~) need not stay below 1 above it")


def _low_interaction(f_oct: np.ndarray, Lam_low: np.ndarray
                     ) -> tuple[str | None, np.ndarray, float]:
    """The plant's interaction over the lowest octave: ``(why, E, s_E)`` with ``E = (Lam -
    diag Lam) diag(Lam)^-1`` ``(n_oct, r, r)`` and ``s_E`` the log-log slope of its spectral
    radius (clipped below at :data:`CERTIFICATE_ROUNDING`), or ``why`` (the tail of a reason)
    where ``E`` cannot be formed: a loop zero there, or ``E`` not finite."""
    r = Lam_low.shape[1]
    lam = np.einsum("fii->fi", Lam_low)
    if np.any(lam == 0):
        return " and a loop is zero there", Lam_low, np.nan
    E = Lam_low / lam[:, None, :]
    E[:, np.arange(r), np.arange(r)] = 0.0
    if not np.all(np.isfinite(E)):
        return " and E = (G - G~) G~^-1 is not finite there", E, np.nan
    rho_E = spectral_radius(E)
    return None, E, float(low_slope(f_oct, np.maximum(rho_E, CERTIFICATE_ROUNDING)[None, :])[0])


def interaction_rises_below(freq: np.ndarray, rho: np.ndarray, Lam_low: np.ndarray
                            ) -> str | None:
    """Why a Nyquist count of ``det(I + L)`` closed at 0 is not known, or ``None``.

    ``det(I + L) = prod_i (1 + l_i) det(I + E T~)``. The SISO factors follow their own
    asymptotes below the grid, and ``det(I + E T~)`` stays near its value at the lowest bin
    while ``rho(E T~)`` does not rise toward DC, or tends to ``det(I + E(0) T~(0))`` with
    ``E`` near its lowest-bin value while the plant's interaction does not rise either.
    Where both rise over the lowest octave (log-log slopes below ``-LOW_SLOPE_TOL``, above
    :data:`CERTIFICATE_ROUNDING`: coupling that still integrates at the lowest bin while
    the diagonal is flat), ``det(I + L)`` leaves its apparent asymptote below the grid, and
    the reason is returned. Arguments as :func:`certificate_low_closure`.

    A 2 x 2 plant with flat diagonal and coupling ``2 w0 / (s + w0)``, ``w0`` two decades
    below the grid, under pure integral action: ``det G(0) < 0``, so the closed loop is
    unstable (Niederlinski), while ``det(I + L)`` sits in an ``s^-2`` asymptote over the
    lowest octave and the count closed there read 0 encirclements, stable.

    Examples
    --------
    Integrators on the diagonal, coupling still rising toward DC at the lowest bin:

    >>> import numpy as np
    >>> f = np.geomspace(1.0, 100.0, 41)
    >>> lam = 10.0 / (2j * np.pi * f)
    >>> Lam = np.array([[lam, 0.5 * lam / f], [0.5 * lam / f, lam]])  # (r, r, n)
    >>> rho = certificate_radius(Lam, np.ones((2, f.size)))
    >>> low = np.moveaxis(Lam, 2, 0)[:octave_index(f) + 1]  # the lowest octave, (n_oct, r, r)
    >>> interaction_rises_below(f, rho, low)[:57]
    'the grid does not reach low enough for the closure at 0: '
    >>> flat = np.array([[lam, 0.05 * lam], [0.05 * lam, lam]])  # constant coupling
    >>> interaction_rises_below(f, certificate_radius(flat, np.ones((2, f.size))),
    ...                         np.moveaxis(flat, 2, 0)[:octave_index(f) + 1]) is None
    True
    """
    slope = dc_rise(freq, rho)
    if slope is None or math.isnan(slope):
        return None
    k = octave_index(freq)
    unformed, _, s_E = _low_interaction(freq[:k + 1], Lam_low)
    if unformed is not None or not s_E < -LOW_SLOPE_TOL:
        return None
    return (f"the grid does not reach low enough for the closure at 0: rho(E T~) rises toward "
            f"DC (log-log slope {slope:.2f} over the lowest octave from {freq[0]:g} Hz, where "
            f"it is {rho[0]:.3g}), and so does the plant's interaction rho(E) (slope "
            f"{s_E:.2f}), so det(I + L) leaves its apparent asymptote below the grid")


def certificate_low_closure(freq: np.ndarray, rho: np.ndarray, Lam_low: np.ndarray
                            ) -> str | None:
    """Why ``rho(E T~) < 1`` on the grid says nothing below it, or ``None`` when it does.

    The certificate needs ``rho(E T~(jw)) < 1`` at every frequency down to 0, the
    grid gives it from ``freq[0]`` up. ``freq`` ``(n,)`` positive and increasing,
    ``rho`` ``(n,)`` the measure on it, ``Lam_low`` ``(n_oct, r, r)`` the loop in the
    SISO loops' coordinates on the lowest octave (bins ``0..octave_index(freq)``).
    Below the grid either

    - ``rho`` does not rise toward DC (log-log slope at least ``-LOW_SLOPE_TOL`` over
      the lowest octave, or at most ``CERTIFICATE_ROUNDING`` there): it stays as small;
    - or it rises only toward a known limit: the plant's interaction ``E = (Lam - diag
      Lam) diag(Lam)^-1 = (G - G~) G~^-1`` does not rise toward DC (its spectral radius
      with slope at least ``-LOW_SLOPE_TOL``), each loop ``lam_ii`` is in a power-law
      asymptote ``s^p`` (slope within ``LOW_SLOPE_TOL`` of a whole ``p``: ``t~_i -> 1``
      for ``p < 0``, an integrator; ``0`` for ``p > 0``; its lowest-bin value for
      ``p = 0``), and ``rho(E(f_0) T~(0)) < 1``.

    Otherwise (for example coupling that still integrates at the lowest bin while the
    diagonal is flat, so that ``E`` keeps growing below the grid) the reason is returned.

    Examples
    --------
    >>> import numpy as np
    >>> f = np.geomspace(1.0, 100.0, 41)
    >>> lam = 10.0 / (2j * np.pi * f)
    >>> Lam = np.array([[lam, 0.5 * lam / f], [0.5 * lam / f, lam]])  # coupling rising to DC
    >>> rho = certificate_radius(Lam, np.ones((2, f.size)))
    >>> certificate_low_closure(f, rho, np.moveaxis(Lam, 2, 0)[:octave_index(f) + 1])[:36]
    'rho(E T~) rises toward DC below the '
    """
    slope = dc_rise(freq, rho)
    if slope is None:
        return None
    if math.isnan(slope):
        return "rho(E T~) is not finite over the lowest octave"
    k = octave_index(freq)
    f_oct = freq[:k + 1]
    lam = np.einsum("fii->fi", Lam_low)
    why = (f"rho(E T~) rises toward DC below the grid (log-log slope {slope:.2f} over the "
           f"lowest octave from {freq[0]:g} Hz, where it is {rho[0]:.3g})")
    unformed, E, s_E = _low_interaction(f_oct, Lam_low)
    if unformed is not None:
        return why + unformed
    if s_E < -LOW_SLOPE_TOL:
        return why + (f", and so does the plant's interaction rho(E) (slope {s_E:.2f}): the "
                      "grid does not reach low enough to bound it")
    p_lam = low_slope(f_oct, np.abs(lam).T)
    p = np.rint(p_lam)
    if np.any(np.abs(p_lam - p) > LOW_SLOPE_TOL):
        i = int(np.argmax(np.abs(p_lam - p)))
        return why + (f", and the loop c{i + 1} is not in a power-law asymptote there (slope "
                      f"{p_lam[i]:.2f}): its limit at DC is unknown")
    with np.errstate(divide="ignore", invalid="ignore"):
        t_bottom = lam[0] / (1.0 + lam[0])
    t0 = np.where(p < 0, 1.0 + 0j, np.where(p > 0, 0.0j, t_bottom))
    rho0 = float(spectral_radius((E[0] * t0[None, :])[None])[0]) if np.all(
        np.isfinite(t0)) else np.inf
    if rho0 < 1.0:
        return None
    return why + (f" to rho(E T~(0)) = {rho0:.3g} >= 1 (E from {freq[0]:g} Hz, each loop "
                  "from its asymptote)")


def _square_stack(G: object, name: str) -> np.ndarray:
    """``G`` as a complex ``(r, r, n)`` array of finite numbers, or a ``ValueError`` naming it."""
    A = as_complex_array(G, name)
    if A.ndim != 3 or A.shape[0] != A.shape[1] or A.shape[0] == 0:
        raise ValueError(f"{name} must be a square plant of shape (r, r, n_freq), got shape "
                         f"{A.shape}")
    if not np.all(np.isfinite(A)):
        raise ValueError(f"{name} contains {int((~np.isfinite(A)).sum())} non-finite value(s)")
    return A


def certificate_radius(G: np.ndarray, k: np.ndarray) -> np.ndarray:
    """``rho(E T~)`` per frequency, square plant ``G`` ``(r, r, n)``, loops ``k`` ``(r, n)``.

    ``inf`` where some ``1 + g_jj k_j`` vanishes.

    References
    ----------
    P. Grosdidier and M. Morari, "Interaction measures for systems under
    decentralized control", Automatica 22 (1986).

    Examples
    --------
    >>> import numpy as np
    >>> from frfdecouple.control import certificate_radius
    >>> G = np.array([[1.0, 0.5], [0.5, 1.0]])[:, :, None]
    >>> k = np.array([[1.0], [1.0]])
    >>> certificate_radius(G, k)  # (E T~)_ij = 0.5 / 2
    array([0.25])
    """
    G = _square_stack(G, "G")
    k = as_complex_array(k, "k")
    if k.shape != (G.shape[0], G.shape[2]):
        raise ValueError(f"k must have shape (r, n_freq) = ({G.shape[0]}, {G.shape[2]}) for G of "
                         f"shape {G.shape}, got {k.shape}")
    with np.errstate(over="ignore", invalid="ignore"):  # an overflowing loop: inf, refused
        Lam = np.moveaxis(G * k[None, :, :], 2, 0)  # (n, r, r)
    r = Lam.shape[1]
    lam = np.einsum("fii->fi", Lam)
    with np.errstate(divide="ignore", invalid="ignore"):
        ET = Lam / (1.0 + lam)[:, None, :]
    ET[:, np.arange(r), np.arange(r)] = 0.0
    bad = ~np.all(np.isfinite(ET), axis=(1, 2))
    out = np.full(lam.shape[0], np.inf)
    if (~bad).any():
        out[~bad] = spectral_radius(ET[~bad])
    return out


@dataclass(frozen=True)
class LoopsScore:
    """A decoupled plant's loops at one bandwidth (see :func:`loops_score`).

    ``certified``: every channel's loop feasible and stable by its own
    Nyquist verdict, ``rho(E T~) < 1`` at every grid frequency and, below the
    grid, :func:`certificate_low_closure`;
    ``worst_margin = 1 - max rho(E T~)`` (``-inf`` where unbounded);
    ``reason`` says which condition failed, or that all hold.
    """

    certified: bool
    worst_margin: float
    worst_margin_freq: float
    reason: str


@overload
def loops_score(freq: np.ndarray, G: np.ndarray, bandwidth: float, *,
                trusted: np.ndarray | None = ..., with_radius: Literal[False] = ...
                ) -> LoopsScore: ...
@overload
def loops_score(freq: np.ndarray, G: np.ndarray, bandwidth: float, *,
                trusted: np.ndarray | None = ..., with_radius: Literal[True]
                ) -> tuple[LoopsScore, np.ndarray]: ...
def loops_score(freq: np.ndarray, G: np.ndarray, bandwidth: float, *,
                trusted: np.ndarray | None = None, with_radius: bool = False
                ) -> LoopsScore | tuple[LoopsScore, np.ndarray]:
    """Design the SISO loops on ``diag(G)`` at ``bandwidth`` (Hz) and score the certificate.

    ``freq`` ``(n,)`` positive and increasing, ``G`` ``(r, r, n)`` the
    decoupled plant; the loops are those of :func:`design_channels` with its
    defaults (45 deg phase margin, integral action, roll-off), and the
    certificate is evaluated on the ``trusted`` bins (all by default). The
    plant is taken as stable. ``with_radius=True`` also returns ``rho(E T~)``
    on the trusted bins.

    Examples
    --------
    >>> import numpy as np
    >>> from frfdecouple.control import loops_score
    >>> f = np.geomspace(0.1, 100.0, 400)
    >>> g = 1.0 / (1 + 2j * np.pi * f / 5.0) ** 2
    >>> G = np.array([[g, 0.1 * g], [0.1 * g, g]])
    >>> s = loops_score(f, G, 2.0)
    >>> s.certified, bool(0.0 < s.worst_margin < 1.0)
    (True, True)
    """
    freq = as_float_array(freq, "freq")
    if freq.ndim != 1 or freq.size < 3:
        raise ValueError(f"freq must be a 1-D grid of at least 3 frequencies (Hz), got shape "
                         f"{freq.shape}")
    if not (np.all(np.isfinite(freq)) and freq[0] > 0 and np.all(np.diff(freq) > 0)):
        raise ValueError("freq must be finite, positive and strictly increasing (Hz)")
    G = _square_stack(G, "G")
    if G.shape[2] != freq.size:
        raise ValueError(f"G must have one matrix per frequency: shape (r, r, {freq.size}), got "
                         f"{G.shape}")
    bandwidth = check_real(bandwidth, "bandwidth", positive=True)
    r = G.shape[0]
    if trusted is None:
        trusted = np.ones(freq.size, bool)
    else:
        t = np.asarray(trusted)
        if t.shape != freq.shape or t.dtype != bool:
            raise ValueError(f"trusted must be a boolean mask of shape {freq.shape}, got "
                             f"{t.dtype} of shape {t.shape}")
        if t.sum() < 3:
            raise ValueError(f"trusted must keep at least 3 frequencies, got {int(t.sum())}")
        trusted = t
    d = design_channels(freq, np.einsum("iif->if", G), np.full(r, float(bandwidth)),
                        trusted=trusted)
    rho = certificate_radius(G[:, :, trusted], d.k[:, trusted])
    kw = int(np.argmax(rho))
    margin = float(1.0 - rho[kw])
    f_w = float(freq[trusted][kw])

    bad = [f"c{i + 1}" for i, (c, v) in enumerate(zip(d.controllers, d.siso_stable, strict=True))
           if not c.feasible or v is not True]
    low = None
    if not bad and rho[kw] < 1.0:
        f_t = freq[trusted]
        n_oct = octave_index(f_t) + 1
        with np.errstate(over="ignore", invalid="ignore"):
            Lam_low = np.moveaxis(G[:, :, trusted][:, :, :n_oct]
                                  * d.k[None, :, trusted][:, :, :n_oct], 2, 0)
        low = certificate_low_closure(f_t, rho, Lam_low)
        if low is None:
            high = certificate_high_closure(f_t, rho)
            if high is not None:
                out = LoopsScore(False, margin, f_w, "the grid does not reach high enough "
                                 f"for the certificate: {high}")
                return (out, rho) if with_radius else out
    if bad:
        out = LoopsScore(False, margin, f_w, "the loop of " + ", ".join(bad) + " is refused "
                         "or not stable by its own Nyquist verdict")
    elif not rho[kw] < 1.0:
        out = LoopsScore(False, margin, f_w, f"rho(E T~) reaches {rho[kw]:.3g} >= 1 at "
                         f"{f_w:.4g} Hz")
    elif low is not None:
        out = LoopsScore(False, margin, f_w, f"the grid does not reach low enough for the "
                         f"certificate: {low}")
    else:
        out = LoopsScore(True, margin, f_w, f"certified, rho(E T~) <= {rho[kw]:.3g}")
    return (out, rho) if with_radius else out
