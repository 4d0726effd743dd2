"""Plants assembled from known factors: ``H(f) = Ty diag(s(f)) Tu`` and rank-one terms."""

from __future__ import annotations

from typing import Any

import numpy as np

from .._errors import check_real
from ..io._limits import DEFAULT_MAX_BYTES

__all__ = ["mix_channels", "outer_term", "real_pair", "noise_factor", "check_plant_finite",
           "check_plant_size", "MAX_PLANT_BYTES", "MIN_SNR_DB"]

#: Largest plant a generator builds, in bytes of its complex ``H`` (the file readers' default
#: bound, 2 GiB: the largest benchmark plant, 64 x 64 x 10^4, takes 0.66 GB). A size beyond
#: it (``n_freq=10**10``) tried to allocate it, and NumPy's ``MemoryError`` named no parameter.
MAX_PLANT_BYTES = DEFAULT_MAX_BYTES


def check_plant_size(n_out: int, n_in: int, n_freq: int, what: str) -> None:
    """``ValueError`` naming the parameters ``what`` when ``H`` would exceed
    :data:`MAX_PLANT_BYTES` (checked before anything of that size is allocated)."""
    n_bytes = 16 * n_out * n_in * n_freq  # Python ints: no overflow
    if n_bytes > MAX_PLANT_BYTES:
        raise ValueError(
            f"{what} ask for a {n_out} x {n_in} plant on {n_freq} frequencies: {n_bytes:,} "
            f"bytes of complex H, more than the {MAX_PLANT_BYTES:,} (2 GiB) an example "
            "generator builds; use fewer frequencies or channels")


def real_pair(value: Any, name: str) -> tuple[float, float]:
    """``value`` as two finite reals ``(low, high)``: ``TypeError`` naming ``name`` for anything
    that is not a pair (a scalar, ``None``, a string, three numbers), as ``check_real`` for
    each entry. The order of the two is the caller's to check."""
    if isinstance(value, (str, bytes)) or not hasattr(value, "__len__") or len(value) != 2:
        raise TypeError(f"{name} must be a pair (low, high) of real numbers, got {value!r}")
    lo, hi = value
    return check_real(lo, name), check_real(hi, name)


#: Lowest signal-to-noise ratio (dB) the generators take: a noise 10^250 times the signal.
#: Below about -6165 dB Python's power ``10.0 ** (-snr_db / 20)`` raised ``OverflowError``,
#: and a little above it the noise times the signal's RMS overflowed to ``inf``.
MIN_SNR_DB = -5000.0


def noise_factor(snr_db: float) -> float:
    """``10^(-snr_db / 20)``; a ``ValueError`` naming ``snr_db`` below :data:`MIN_SNR_DB`."""
    if snr_db < MIN_SNR_DB:
        raise ValueError(f"snr_db must be >= {MIN_SNR_DB:g} dB (a noise 10^250 times the "
                         f"signal; lower, the noise level overflows float64), got {snr_db:g}")
    return float(10.0 ** (-snr_db / 20.0))


def check_plant_finite(H: np.ndarray, what: str) -> None:
    """``ValueError`` naming the parameters ``what`` when the generated plant is not finite
    (parameters at the edge of float64: natural frequencies or gains near 1e300)."""
    if not np.all(np.isfinite(H)):
        raise ValueError(f"the parameters {what} give a plant with non-finite (overflowed or "
                         "undefined) entries; bring them nearer to 1")


def mix_channels(Ty: np.ndarray, S: np.ndarray, Tu: np.ndarray) -> np.ndarray:
    """``H[i, j, f] = sum_m Ty[i, m] S[m, f] Tu[m, j]``, shape ``(n_out, n_in, n_freq)``.

    One broadcast product over every frequency per channel (``O(n_out n_in r F)``), summed
    over the channels in increasing order with the factors multiplied as
    ``(Ty S) Tu``: the order of NumPy's plain ``einsum("im,mf,mj->ijf")``, so the bundled
    plants (and the validation pages computed from them) are bit for bit what they were. A
    contraction by matrix products would round differently in the last bit.

    Examples
    --------
    >>> import numpy as np
    >>> H = mix_channels(np.eye(2), np.array([[1.0, 2.0], [3.0, 4.0]]) + 0j, np.eye(2))
    >>> H[:, :, 1].real.tolist()
    [[2.0, 0.0], [0.0, 4.0]]
    """
    out = np.zeros((Ty.shape[0], Tu.shape[1], S.shape[1]), dtype=np.result_type(Ty, S, Tu))
    for m in range(Ty.shape[1]):  # channels, not frequencies
        out += (Ty[:, m, None, None] * S[m, None, None, :]) * Tu[m, None, :, None]
    return out


def outer_term(phi: np.ndarray, psi: np.ndarray, g: np.ndarray) -> np.ndarray:
    """``T[i, j, f] = phi[i] psi[j] g[f]``, multiplied as ``(phi psi) g`` (as ``einsum``)."""
    return (phi[:, None, None] * psi[None, :, None]) * g[None, None, :]
