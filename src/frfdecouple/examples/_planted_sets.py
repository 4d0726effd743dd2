"""A planted family of FRF sets sharing ``Ty``, ``Tu``, each set alone rank deficient."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .._errors import as_float_array, check_int, check_real
from ..data._frf import FRF
from ._compose import noise_factor
from ._planted import _mixing, factor_congruence

__all__ = ["PlantedSets", "planted_sets"]


@dataclass(frozen=True)
class PlantedSets:
    """Sets ``H_s = Ty diag(s_s) Tu + noise`` with common ``Ty``, ``Tu`` (see :func:`planted_sets`).

    Attributes
    ----------
    frfs : tuple of FRF
        The noisy sets, each on its own frequency grid.
    Ty : ndarray (n, n)
    Tu : ndarray (n, n)
        The common mixing matrices.
    siso : tuple of ndarray
        Per set, the noise-free SISO FRFs ``(n, n_freq_s)``.
    resonance : ndarray (n,)
        Natural frequency (Hz) of the resonant channel of each set.
    noise_std : ndarray (n_sets,)
        Standard deviation of each set's complex noise per entry.
    seed : int
    """

    frfs: tuple[FRF, ...]
    Ty: np.ndarray
    Tu: np.ndarray
    siso: tuple[np.ndarray, ...] = field(repr=False)
    resonance: np.ndarray
    noise_std: np.ndarray
    seed: int

    def congruence(self, Ty: Any, Tu: Any) -> float:
        """Factor congruence of estimated ``Ty``, ``Tu`` to the common ones (1: exact)."""
        # as_float_array: a complex Ty lost its imaginary part with a ComplexWarning
        Ty, Tu = as_float_array(Ty, "Ty"), as_float_array(Tu, "Tu")
        if Ty.ndim != 2 or Tu.ndim != 2:
            raise ValueError(f"Ty and Tu must be 2-D (n, r) and (r, n), got shapes {Ty.shape} "
                             f"and {Tu.shape}")
        return factor_congruence((self.Ty, self.Tu.T), (Ty, Tu.T))


def planted_sets(n: int = 3, *, snr_db: float = 60.0, cond: float = 5.0, seed: int = 0
                 ) -> PlantedSets:
    """``n`` sets with exactly common ``Ty``, ``Tu``; set ``k`` resonates only in channel ``k``.

    Set ``k`` has ``s_k(s) = w_k^2 / (s^2 + 2 zeta w_k s + w_k^2)`` (``zeta =
    0.02``, ``w_k`` spread over 8-60 Hz) and, in every other channel ``m``,
    the same first-order low-pass ``g_m / (1 + s / (2 pi 30))`` up to a
    gain ``g_m``: those channels are proportional within the set, so each set
    alone is rank deficient (its frequency-mode rank is 2, its own CPD is
    not unique), while the stacked sets determine ``Ty`` and ``Tu``. The
    grids differ: set ``k`` has ``300 + 50 k`` linear frequencies from
    ``1 + k`` to ``100 + 10 k`` Hz. Complex Gaussian noise with standard
    deviation ``10^(-snr_db/20)`` times the set's RMS magnitude is added.

    Parameters
    ----------
    n : int
        Number of channels and of sets, ``2 <= n <= 8``.
    snr_db : float
        Signal-to-noise ratio in dB, ``>= -5000`` (``inf``: exact data).
    cond : float
        Condition number of ``Ty`` and of ``Tu`` (>= 1).
    seed : int
        Seeds the mixing matrices, gains and noise.

    Returns
    -------
    PlantedSets

    Examples
    --------
    >>> from frfdecouple.examples import planted_sets
    >>> p = planted_sets(3, seed=1)
    >>> len(p.frfs), p.frfs[0].H.shape, p.frfs[2].n_freq
    (3, (3, 3, 300), 400)
    """
    n = check_int(n, "n", minimum=2, maximum=8)
    if isinstance(snr_db, bool) or not isinstance(snr_db, (int, float, np.integer, np.floating)):
        raise TypeError(f"snr_db must be a real number (dB), got {snr_db!r}")
    snr_db = float(snr_db)
    if np.isnan(snr_db) or snr_db == -np.inf:
        raise ValueError(f"snr_db must be a real number or inf (no noise), got {snr_db}")
    if not np.isinf(snr_db):
        noise_factor(snr_db)  # an SNR whose noise level overflows: raised OverflowError
    cond = check_real(cond, "cond", positive=True)
    if cond < 1:
        raise ValueError(f"cond must be >= 1, got {cond:g}")
    seed = check_int(seed, "seed", minimum=0)
    rng = np.random.default_rng(seed)
    Ty = _mixing(rng, n, n, cond)
    Tu = _mixing(rng, n, n, cond)
    gains = rng.uniform(0.5, 2.0, size=(n, n))
    resonance = np.geomspace(8.0, 60.0, n)
    frfs, sisos, stds = [], [], []
    for k in range(n):
        f = np.linspace(1.0 + k, 100.0 + 10.0 * k, 300 + 50 * k)
        s = 2j * np.pi * f
        w = 2 * np.pi * resonance[k]
        low = 1.0 / (1.0 + s / (2 * np.pi * 30.0))
        S = gains[k][:, None] * low[None, :]
        S[k] = w**2 / (s**2 + 2 * 0.02 * w * s + w**2)
        H0 = np.einsum("im,mf,mj->ijf", Ty, S, Tu, optimize=True)
        std = 0.0 if np.isinf(snr_db) else 10.0 ** (-snr_db / 20.0) * float(
            np.sqrt(np.mean(np.abs(H0) ** 2)))
        noise = rng.standard_normal(H0.shape) + 1j * rng.standard_normal(H0.shape)
        frfs.append(FRF(f, H0 + std * noise / np.sqrt(2.0)))
        sisos.append(S)
        stds.append(std)
    return PlantedSets(frfs=tuple(frfs), Ty=Ty, Tu=Tu, siso=tuple(sisos), resonance=resonance,
                       noise_std=np.array(stds), seed=seed)
