"""Realistic simulated plants for testing decouplers on data that is not exactly decouplable.

Each plant is ``H(f) = Ty diag(s(f)) Tu + sum_k phi_k psi_k^T g_k(f) + noise``:
lightly to strongly coupled SISO channels (second-order, resonances 2-20 Hz,
gains spread over two decades as with mixed sensor units), plus flexible
modes whose shapes ``phi_k``, ``psi_k`` are random (no static transform
aligns them), plus complex coloured measurement noise.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .._errors import check_int, check_real
from ..data._frf import FRF
from ._compose import check_plant_size, mix_channels, noise_factor, outer_term

__all__ = ["RealisticPlant", "realistic_plant", "realistic_family", "REALISTIC_KINDS"]

#: Kinds of :func:`realistic_plant`, with a description.
REALISTIC_KINDS: dict[str, str] = {
    "nearly_decoupled": "3x3, couplings of about 10 %, two flexible modes, coloured noise",
    "coupled": "3x3, non-orthogonal couplings of about 50 %, two flexible modes, coloured noise",
    "vanishing_diagonal": "3x3 nearly decoupled; channel 1 has a lightly damped anti-resonance "
                          "(its diagonal almost vanishes) inside the band",
    "diagonal": "3x3 exactly diagonal plant, noise on the diagonal only",
    "nonsquare": "2 outputs x 3 inputs, coupled, one flexible mode, coloured noise",
}


@dataclass(frozen=True)
class RealisticPlant:
    """A simulated plant of :func:`realistic_plant`.

    Attributes
    ----------
    kind : str
    frf : FRF
        Measured FRF with ``std`` (of the added noise) and ``coherence``
        (multiple coherence of each output for uncorrelated unit inputs).
    Ty, Tu : ndarray
        The static coupling of the SISO part (``H ~ Ty diag(s) Tu``).
    band : tuple of float
        The band the plant is meant to be decoupled over (Hz).
    params : dict
        Everything used (resonances, damping, flexible modes, noise level).
    """

    kind: str
    frf: FRF = field(repr=False)
    Ty: np.ndarray = field(repr=False)
    Tu: np.ndarray = field(repr=False)
    band: tuple[float, float]
    params: dict[str, Any] = field(repr=False)


def _second_order(f: np.ndarray, fn: float, zeta: float) -> np.ndarray:
    x = f / fn
    return 1.0 / (1.0 - x**2 + 2j * zeta * x)


def realistic_plant(kind: str = "nearly_decoupled", *, seed: int = 0, n_freq: int = 600,
                    snr_db: float = 40.0) -> RealisticPlant:
    """A realistic simulated plant (see :data:`REALISTIC_KINDS`).

    Parameters
    ----------
    kind : str
        One of :data:`REALISTIC_KINDS`.
    seed : int
        Seed of the random couplings, mode shapes and noise.
    n_freq : int
        Number of log-spaced frequencies between 0.5 and 200 Hz (``>= 20``).
    snr_db : float
        Signal-to-noise ratio of each entry relative to the RMS entry
        magnitude of its frequency slice, at 10 Hz; the noise is coloured:
        its level rises as ``sqrt(1 + 10 Hz / f)`` towards low frequencies
        (drift, 1/f sensor noise). Finite, ``>= -5000``.

    Returns
    -------
    RealisticPlant
        With the FRF, the planted SISO coupling and the intended band
        (1-60 Hz).

    Notes
    -----
    SISO channel ``m``: ``k_m / (1 - (f/f_m)^2 + 2 j zeta_m f/f_m)`` with
    ``f_m`` log-spaced in 2-20 Hz, ``zeta_m`` in 0.05-0.2 and ``k_m`` over two
    decades. Couplings ``Ty = I + e R1``, ``Tu = I + e R2`` (standard normal
    ``R``; ``e = 0.1`` nearly decoupled, 0.5 coupled). Flexible modes at
    70 and 130 Hz (``zeta = 0.01``) with standard normal shapes scaled to
    about 30 % of the mean diagonal gain there: their tails reach into the
    band, and no static transform diagonalises them together with the SISO
    part.

    Examples
    --------
    >>> from frfdecouple.examples import realistic_plant
    >>> p = realistic_plant("vanishing_diagonal", n_freq=100)
    >>> p.frf.n_out, p.frf.n_in, p.frf.std is not None, p.band
    (3, 3, True, (1.0, 60.0))
    """
    if not isinstance(kind, str) or kind not in REALISTIC_KINDS:  # a list: unhashable
        raise ValueError(f"kind must be one of {list(REALISTIC_KINDS)}, got {kind!r}")
    seed = check_int(seed, "seed", minimum=0)
    n_freq = check_int(n_freq, "n_freq", minimum=20)
    check_plant_size(3, 3, n_freq, f"n_freq={n_freq}")
    snr_db = check_real(snr_db, "snr_db")
    noise_factor(snr_db)  # an SNR whose noise level overflows: raised OverflowError
    rng = np.random.default_rng(seed)
    f = np.geomspace(0.5, 200.0, n_freq)
    n_out, n_in = (2, 3) if kind == "nonsquare" else (3, 3)
    r = min(n_out, n_in)
    fm = np.geomspace(2.0, 20.0, r) * rng.uniform(0.9, 1.1, r)
    zeta = rng.uniform(0.05, 0.2, r)
    gain = 10.0 ** rng.uniform(-1.0, 1.0, r)
    S = np.stack([gain[m] * _second_order(f, fm[m], zeta[m]) for m in range(r)])
    fz = None
    if kind == "vanishing_diagonal":
        fz = 30.0
        S[0] = S[0] * (1.0 - (f / fz) ** 2 + 2j * 0.005 * f / fz)
    eps = {"nearly_decoupled": 0.1, "coupled": 0.5, "vanishing_diagonal": 0.1,
           "diagonal": 0.0, "nonsquare": 0.5}[kind]
    Ty = np.eye(n_out, r) + eps * rng.standard_normal((n_out, r))
    Tu = np.eye(r, n_in) + eps * rng.standard_normal((r, n_in))
    H = mix_channels(Ty, S, Tu)
    flex = [] if kind == "diagonal" else ([70.0] if kind == "nonsquare" else [70.0, 130.0])
    diag_level = np.sqrt(np.mean(np.abs(S) ** 2, axis=0))
    modes = []
    for fk in flex:
        phi = rng.standard_normal(n_out)
        psi = rng.standard_normal(n_in)
        k = int(np.argmin(np.abs(f - fk)))
        amp = 0.3 * diag_level[k] * 0.02  # peak (1 / 2 zeta = 50) about 30 % of the diagonal
        H = H + amp * outer_term(phi, psi, _second_order(f, fk, 0.01))
        modes.append({"freq_hz": fk, "zeta": 0.01, "phi": phi.tolist(), "psi": psi.tolist()})
    rms = np.sqrt(np.mean(np.abs(H) ** 2, axis=(0, 1)))
    sigma = rms * 10.0 ** (-snr_db / 20.0) * np.sqrt(1.0 + 10.0 / f)  # (n_freq,)
    std = np.broadcast_to(sigma, H.shape).copy()
    if kind == "diagonal":
        std = std * np.eye(n_out)[:, :, None]
    noise = std * (rng.standard_normal(H.shape) + 1j * rng.standard_normal(H.shape)) / np.sqrt(2)
    Hm = H + noise
    p_sig = np.sum(np.abs(H) ** 2, axis=1)
    p_noise = np.sum(std**2, axis=1)
    coherence = p_sig / (p_sig + p_noise)
    frf = FRF(f, Hm, std=std, coherence=coherence)
    params = {"kind": kind, "seed": seed, "snr_db": snr_db, "siso_freq_hz": fm.tolist(),
              "siso_zeta": zeta.tolist(), "siso_gain": gain.tolist(), "coupling": eps,
              "antiresonance_hz": fz, "flexible_modes": modes}
    return RealisticPlant(kind=kind, frf=frf, Ty=Ty, Tu=Tu, band=(1.0, 60.0), params=params)


def realistic_family(seed: int = 0, *, n_freq: int = 600, snr_db: float = 40.0
                     ) -> tuple[RealisticPlant, ...]:
    """One plant of every kind of :data:`REALISTIC_KINDS` (same seed, grid and noise level).

    Parameters
    ----------
    seed : int
        Seed of every random choice.
    n_freq : int
        Number of frequencies of each plant's grid.
    snr_db : float
        Signal-to-noise ratio of the added measurement noise, in dB (as in
        :func:`realistic_plant`).

    Returns
    -------
    tuple of RealisticPlant

    Examples
    --------
    >>> from frfdecouple.examples import realistic_family
    >>> [p.kind for p in realistic_family(n_freq=50)][:2]
    ['nearly_decoupled', 'coupled']
    """
    return tuple(realistic_plant(k, seed=seed, n_freq=n_freq, snr_db=snr_db)
                 for k in REALISTIC_KINDS)
