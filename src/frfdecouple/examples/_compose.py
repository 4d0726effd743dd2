"""Plants assembled from known factors: ``H(f) = Ty diag(s(f)) Tu`` and rank-one terms."""

from __future__ import annotations

import numpy as np

__all__ = ["mix_channels", "outer_term"]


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
