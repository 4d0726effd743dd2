"""The published 2x2 simulation example.

See [method, section 4](../../../docs/method.md#4-reference-results).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .._errors import check_int, check_real
from ..data._frf import FRF
from ._compose import check_plant_finite, check_plant_size, mix_channels

__all__ = ["PaperExample", "paper_example", "PAPER_TY", "PAPER_TU"]

#: Output mixing matrix printed in the paper (section 5.1).
PAPER_TY = np.array([[0.1298, 0.0032], [0.4304, 0.5103]])
#: Input mixing matrix printed in the paper (section 5.1).
PAPER_TU = np.array([[0.3206, 0.6716], [0.9439, 0.0064]])


@dataclass(frozen=True)
class PaperExample:
    """The simulated example: ``H(w) = Ty diag(s_1, s_2) Tu``.

    Attributes
    ----------
    frf : FRF
        2x2 FRF on a log-spaced grid.
    Ty, Tu : ndarray (2, 2)
        The published mixing matrices.
    siso : ndarray (2, n_freq)
        The true SISO FRFs ``s_1`` (about 10 Hz) and ``s_2`` (about 100 Hz).
    """

    frf: FRF
    Ty: np.ndarray
    Tu: np.ndarray
    siso: np.ndarray = field(repr=False)


def paper_example(n_freq: int = 2000, f_min: float = 0.1, f_max: float = 1000.0) -> PaperExample:
    """The 2x2 simulation of the tensor-decoupling paper (IFAC SYSID 2016, section 5.1).

    ``s_1(s) = 3948 / (s^2 + 25.13 s + 3948)`` (about 10 Hz, damping 0.2) and
    ``s_2(s) = 3.948e5 / (s^2 + 251.3 s + 3.948e5)`` (about 100 Hz, damping
    0.2), mixed by the published ``Ty`` and ``Tu``.

    Parameters
    ----------
    n_freq : int
        Number of log-spaced frequencies between ``f_min`` and ``f_max`` Hz
        (default 2000).
    f_min, f_max : float
        Grid edges in Hz (default 0.1 to 1000 Hz).

    Returns
    -------
    PaperExample
        ``frf`` (the mixed 2x2 plant), ``Ty``, ``Tu`` (the published
        matrices) and ``siso`` (the two SISO FRFs, ``(2, n_freq)``).

    Examples
    --------
    >>> from frfdecouple.examples import paper_example
    >>> ex = paper_example(n_freq=100)
    >>> ex.frf.H.shape
    (2, 2, 100)
    """
    n_freq = check_int(n_freq, "n_freq", minimum=2)
    check_plant_size(2, 2, n_freq, f"n_freq={n_freq}")
    # checked as numbers first: a string or None raised Python's comparison TypeError, an
    # inf edge gave a grid of NaN with RuntimeWarnings
    f_min = check_real(f_min, "f_min", positive=True)
    f_max = check_real(f_max, "f_max", positive=True)
    if not (0 < f_min < f_max):
        raise ValueError(f"need 0 < f_min < f_max (Hz), got f_min={f_min}, f_max={f_max}")
    f = np.logspace(np.log10(f_min), np.log10(f_max), n_freq)
    s = 2j * np.pi * f
    with np.errstate(over="ignore", invalid="ignore"):  # f_max past 1e150 Hz: checked below
        s1 = 3948.0 / (s**2 + 25.13 * s + 3948.0)
        s2 = 3.948e5 / (s**2 + 251.3 * s + 3.948e5)
    S = np.stack([s1, s2])
    check_plant_finite(S, f"f_min={f_min:g}, f_max={f_max:g}")
    H = mix_channels(PAPER_TY, S, PAPER_TU)
    Ty, Tu = PAPER_TY.copy(), PAPER_TU.copy()
    for a in (Ty, Tu, S):
        a.setflags(write=False)
    return PaperExample(frf=FRF(f, H), Ty=Ty, Tu=Tu, siso=S)
