"""The independence certificate ``rho(E T~) < 1`` on arrays, and a decoupler's loop score.

With ``Lam = G diag(k)``, ``T~ = diag(lam_ii / (1 + lam_ii))`` and ``E = (G -
diag G) diag(G)^-1``, ``(E T~)_ij = lam_ij / (1 + lam_jj)`` off the diagonal
(Grosdidier and Morari 1986). See
[method, section 8](../../../docs/method.md#8-loops-and-stability).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, overload

import numpy as np

from ._nyquist import spectral_radius
from ._siso import design_channels

__all__ = ["certificate_radius", "loops_score", "LoopsScore"]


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
    Nyquist verdict and ``rho(E T~) < 1`` at every grid frequency;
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
    r = G.shape[0]
    trusted = np.ones(freq.size, bool) if trusted is None else np.asarray(trusted, bool)
    d = design_channels(freq, np.einsum("iif->if", G), np.full(r, float(bandwidth)),
                        trusted=trusted)
    rho = certificate_radius(G[:, :, trusted], d.k[:, trusted])
    kw = int(np.argmax(rho))
    margin = float(1.0 - rho[kw])
    f_w = float(freq[trusted][kw])

    bad = [f"c{i + 1}" for i, (c, v) in enumerate(zip(d.controllers, d.siso_stable, strict=True))
           if not c.feasible or v is not True]
    if bad:
        out = LoopsScore(False, margin, f_w, "the loop of " + ", ".join(bad) + " is refused "
                         "or not stable by its own Nyquist verdict")
    elif not rho[kw] < 1.0:
        out = LoopsScore(False, margin, f_w, f"rho(E T~) reaches {rho[kw]:.3g} >= 1 at "
                         f"{f_w:.4g} Hz")
    else:
        out = LoopsScore(True, margin, f_w, f"certified, rho(E T~) <= {rho[kw]:.3g}")
    return (out, rho) if with_radius else out
