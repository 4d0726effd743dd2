"""Classical static decouplers: the real approximation (ALIGN), static inverse and SVD.

These are the baselines the tensor method has to beat (see
[method, section 7](../../../docs/method.md#7-classical-decouplers)). Each
returns the same :class:`~frfdecouple.Decoupling` as
:func:`~frfdecouple.decouple`, assembled by the shared ``build``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .._errors import as_complex_array, check_finite, check_real
from .._scaling import pow2_equilibrate, pow2_unit
from ..data import FRF, _check_band, _coerce_frf
from ._result import Decoupling, build, normalise

__all__ = ["real_approximation", "static_decouple", "svd_decouple", "static_transforms",
           "svd_transforms", "singular"]


def real_approximation(M: Any) -> np.ndarray:
    """Best real approximation of a complex matrix up to one phase per row (ALIGN).

    Finds the real ``R`` and phases ``theta_i`` minimising
    ``sum_i ||M[i, :] - exp(1j theta_i) R[i, :]||^2``. For fixed
    ``theta_i`` the best row is ``R[i] = Re(exp(-1j theta_i) M[i])``; the
    best phase maximises ``||Re(exp(-1j theta) m)||^2`` and has the closed
    form ``theta = atan2(2 a.b, a.a - b.b) / 2`` with ``m = a + 1j b``
    (the dominant eigenvector of the 2x2 Gram matrix of ``a``, ``b``).

    Parameters
    ----------
    M : array_like, shape (n, m)
        Real or complex matrix, for example ``H(f0)``.

    Returns
    -------
    ndarray, shape (n, m), float
        ``R``. A real ``M`` is returned unchanged (``theta = 0``);
        ``M = diag(exp(1j theta)) R`` gives ``R`` back up to the sign of each
        row (the phase is chosen in ``(-pi/2, pi/2]``). When a row has no
        preferred phase (``a.a == b.b`` and ``a.b == 0``) ``theta = 0`` is used.

    Raises
    ------
    ValueError
        When ``M`` is not 2-D or holds NaN/Inf, or when ``R`` would exceed the float
        range (entries of ``M`` with both parts near 1.7e308).
    TypeError
        When ``M`` is not numeric.

    References
    ----------
    A. G. J. MacFarlane and B. Kouvaritakis, "A design technique for linear
    multivariable feedback systems", Int. J. Control 25(6), 1977 (the ALIGN
    algorithm).
    J. M. Maciejowski, *Multivariable Feedback Design*, Addison-Wesley 1989
    (ALIGN, in the chapter on the characteristic locus method).

    Examples
    --------
    >>> import numpy as np
    >>> from frfdecouple import real_approximation
    >>> R = np.array([[1.0, 2.0], [-3.0, 0.5]])
    >>> M = np.diag(np.exp(1j * np.array([0.3, 2.0]))) @ R
    >>> np.round(real_approximation(M), 6)
    array([[ 1. ,  2. ],
           [ 3. , -0.5]])
    """
    A = as_complex_array(M, "M")
    if A.ndim != 2:
        raise ValueError(f"M must be a 2-D matrix, got an array of shape {A.shape}")
    check_finite(A, "M")
    # the phase depends only on each row's direction: exact power-of-two row scaling first,
    # so the sums of squares neither overflow nor underflow whatever the units
    As = A / pow2_unit(A, axis=1)[:, None]
    a, b = As.real, As.imag
    aa = np.sum(a * a, axis=1)
    bb = np.sum(b * b, axis=1)
    ab = np.sum(a * b, axis=1)
    theta = 0.5 * np.arctan2(2.0 * ab, aa - bb)
    # exact real rows keep theta = 0 (arctan2(0, +x) = 0); guard rounding
    theta = np.where(np.all(b == 0, axis=1), 0.0, theta)
    with np.errstate(over="ignore", invalid="ignore"):
        R = np.real(np.exp(-1j * theta)[:, None] * A)
    if not np.all(np.isfinite(R)):
        # |R_ij| can reach |M_ij|, which exceeds the float range for entries near 1.7e308 in
        # both parts (the complex product raised an overflow RuntimeWarning and gave inf)
        row = int(np.argwhere(~np.isfinite(R))[0, 0])
        top = float(np.max(np.maximum(np.abs(A[row].real), np.abs(A[row].imag))))
        raise ValueError(
            f"the real approximation of M overflows the float range (row {row}: parts up to "
            f"{top:.3g}); scale M down before use"
        )
    return np.asarray(R, dtype=float)


def _at_index(frf: FRF, at: Any, name: str = "at") -> int:
    f0 = check_real(at, name, nonnegative=True)
    lo, hi = float(frf.freq[0]), float(frf.freq[-1])
    tol = 1e-9 * max(hi, 1.0)
    if f0 < lo - tol or f0 > hi + tol:
        raise ValueError(
            f"{name} = {f0:g} Hz lies outside the data, which spans {lo:g}-{hi:g} Hz"
        )
    return int(np.argmin(np.abs(frf.freq - f0)))


def singular(s: np.ndarray, shape: tuple[int, ...]) -> bool:
    """Whether singular values ``s`` (descending) of a matrix of ``shape`` are numerically
    rank deficient: the smallest at most ``max(shape) * eps`` times the largest.

    The one singularity threshold of the classical decouplers (the search's
    SVD and static candidates use it too).
    """
    return bool(s[-1] <= max(shape) * np.finfo(float).eps * s[0])


def _equilibrated_values(M: np.ndarray) -> np.ndarray:
    """Singular values of ``M`` with its rows, then its columns, scaled by powers of two to
    largest entries near 1 (exact): a matrix that is regular in some units of its channels
    is regular here, where the plain singular values of ``diag(1, 1e-20)`` say singular."""
    return np.asarray(np.linalg.svd(pow2_equilibrate(M)[0], compute_uv=False))


def static_transforms(Hr: np.ndarray, f0: float, what: str = "static_decouple"
                      ) -> tuple[np.ndarray, np.ndarray]:
    """``(Ty, Tu) = (I, H_r)`` of the static inverse of a square real gain ``H_r`` at ``f0`` Hz.

    Not normalised. Raises ``ValueError`` (naming ``what``) when ``H_r`` is
    singular (:func:`singular`).
    """
    s = np.linalg.svd(Hr, compute_uv=False)
    if singular(s, Hr.shape) and singular(_equilibrated_values(Hr), Hr.shape):
        raise ValueError(
            f"{what}: the real approximation of H at {f0:g} Hz is singular "
            f"(singular values {np.array2string(s, precision=3)}); choose another frequency "
            "'at' where every loop has gain"
        )
    return np.eye(Hr.shape[0]), Hr


def svd_transforms(Hr: np.ndarray, f0: float, what: str = "svd_decouple"
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(Ty, Tu, s) = (U, V^T, s)`` of the reduced SVD ``H_r = U diag(s) V^T`` at ``f0`` Hz.

    Not normalised; ``r = min(H_r.shape)`` channels. Raises ``ValueError``
    (naming ``what``) when ``H_r`` is rank deficient (:func:`singular`).
    """
    U, s, Vt = np.linalg.svd(Hr, full_matrices=False)
    if singular(s, Hr.shape):
        if not singular(_equilibrated_values(Hr), Hr.shape):
            # regular in comparable units: "rank deficient, choose another 'at'" sent the user
            # to every other frequency, where the channels' units are just as far apart
            raise ValueError(
                f"{what}: the real approximation of H at {f0:g} Hz is rank deficient in the "
                f"units of its channels (singular values {np.array2string(s, precision=3)}) "
                "though regular once its rows and columns are scaled to comparable units: "
                "the SVD depends on the units; rescale the channels (equilibrate) or use "
                "static_decouple or decouple"
            )
        raise ValueError(
            f"{what}: the real approximation of H at {f0:g} Hz is rank deficient "
            f"(singular values {np.array2string(s, precision=3)}); choose another 'at'"
        )
    return U, Vt, s


def static_decouple(frf: Any, at: float | None = None, *,
                    band: tuple[float, float] | None = None) -> Decoupling:
    """Static (DC / rigid-body) decoupling: invert the real gain at one frequency.

    With ``H_r = real_approximation(H(f0))`` at the grid frequency ``f0``
    nearest ``at``, ``Ty = I`` and ``Tu = H_r`` (rows scaled to unit norm and
    signed by the documented convention), so the decoupled plant is
    ``H(f) H_r^-1`` up to a diagonal scaling: an input-side decoupler, exact
    at ``f0`` up to the phases the real approximation drops, and exact at
    every frequency when all channels share one gain shape
    (``H(f) = g(f) M`` with real ``M``).

    Parameters
    ----------
    frf : FRF or control.FrequencyResponseData
        Square plant ``H[out, in, freq]``.
    at : float, optional
        Frequency in Hz; the nearest frequency of the data is used, the lower one
        midway between two (recorded in ``options["at_used"]``; no interpolation).
        Default: the lowest frequency.
    band : (float, float), optional
        Band in Hz (edges inclusive) over which ``rel_error`` and the
        interaction summaries of the result are evaluated; default all
        frequencies.

    Returns
    -------
    Decoupling
        ``method = "static"``.

    Raises
    ------
    ValueError
        For a non-square plant, ``at`` outside the data, or a singular
        ``H_r``.
    TypeError
        For ``frf`` that is not an FRF (or python-control FRD).

    References
    ----------
    S. Skogestad and I. Postlethwaite, *Multivariable Feedback Control*,
    2nd ed., Wiley 2005, section 10.7 (decoupling by a steady-state inverse).

    Examples
    --------
    >>> import numpy as np
    >>> from frfdecouple import FRF, static_decouple, interaction_bound
    >>> f = np.linspace(1.0, 50.0, 50)
    >>> g = 1 / (1 + 1j * f / 10)  # one gain shape for every channel
    >>> M = np.array([[1.0, 0.4], [0.3, 2.0]])
    >>> d = static_decouple(FRF(f, M[:, :, None] * g))
    >>> bool(np.max(interaction_bound(d.decoupled)) < 1e-12)
    True
    """
    frf = _coerce_frf(frf)
    if frf.n_out != frf.n_in:
        raise ValueError(
            f"static_decouple needs a square plant (n_out == n_in), got n_out={frf.n_out}, "
            f"n_in={frf.n_in}; use svd_decouple or decouple for non-square plants"
        )
    k = 0 if at is None else _at_index(frf, at)
    if band is not None:
        band = _check_band(frf, band)
    f0 = float(frf.freq[k])
    Hr = real_approximation(frf.H[:, :, k])
    Ty, Tu, _ = normalise(*static_transforms(Hr, f0))
    options = {"method": "static", "at": None if at is None else float(at), "at_used": f0,
               "band": band}
    return build(frf, Ty, Tu, method="static", options=options, band=band,
                 notes=(f"static inverse of the real approximation of H at {f0:g} Hz",))


def svd_decouple(frf: Any, at: float, *,
                 band: tuple[float, float] | None = None) -> Decoupling:
    """SVD decoupling at one frequency: ``Ty = U``, ``Tu = V^T`` of ``real_approximation(H(f0))``.

    With ``H_r = U S V^T`` the decoupled plant is ``U^T H(f) V``. The
    transforms are orthogonal, so this cannot undo a non-orthogonal
    coupling; it is exact at every frequency for a plant
    ``U0 diag(s(f)) V0^T`` with orthogonal ``U0``, ``V0`` whose channels are
    real at ``f0`` with distinct magnitudes there.

    Parameters
    ----------
    frf : FRF or control.FrequencyResponseData
        Plant ``H[out, in, freq]``; non-square plants give
        ``r = min(n_out, n_in)`` channels (the leading singular vectors).
    at : float
        Frequency in Hz, typically the intended crossover; the nearest
        frequency of the data is used, the lower one midway between two
        (``options["at_used"]``; no interpolation).
    band : (float, float), optional
        Band in Hz (edges inclusive) over which ``rel_error`` and the
        interaction summaries are evaluated; default all frequencies.

    Returns
    -------
    Decoupling
        ``method = "svd"``; channels ordered and signed by the documented
        convention (not by singular value).

    Raises
    ------
    ValueError
        For ``at`` outside the data, or a numerically rank-deficient ``H_r``
        (its smallest singular value at most ``max(n_out, n_in) * eps`` times
        its largest: the trailing singular vectors, and the decoupled channels
        they give, are then rounding). The message says when ``H_r`` is regular
        once its channels are scaled to comparable units (channels in units far
        apart, where the SVD is rounding at every frequency).
    TypeError
        For ``at=None``, or ``frf`` that is not an FRF (or python-control FRD).

    References
    ----------
    J. M. Maciejowski, *Multivariable Feedback Design*, Addison-Wesley 1989
    (pseudo-diagonalisation by the real SVD at a chosen frequency).
    S. Skogestad and I. Postlethwaite, *Multivariable Feedback Control*,
    2nd ed., Wiley 2005, section 10.7 (SVD-controller).

    Examples
    --------
    >>> import numpy as np
    >>> from frfdecouple import FRF, svd_decouple
    >>> f = np.linspace(0.0, 50.0, 51)  # channels real at 0 Hz
    >>> c, s = np.cos(0.4), np.sin(0.4)
    >>> U = np.array([[c, -s], [s, c]])
    >>> S = np.stack([1 / (1 + 1j * f / 5), 0.2 / (1 + 1j * f / 40)])
    >>> H = np.einsum("im,mf,jm->ijf", U, S, U, optimize=True)  # U diag(S) U^T
    >>> d = svd_decouple(FRF(f, H), at=0.0)
    >>> bool(np.allclose(np.abs(d.Ty), np.abs(U)))
    True
    >>> bool(np.max(np.abs(d.decoupled.H[0, 1])) < 1e-12)
    True
    """
    frf = _coerce_frf(frf)
    if at is None:
        raise TypeError("svd_decouple needs the frequency 'at' in Hz (typically the crossover)")
    k = _at_index(frf, at)
    if band is not None:
        band = _check_band(frf, band)
    f0 = float(frf.freq[k])
    Hr = real_approximation(frf.H[:, :, k])
    U, Vt, s = svd_transforms(Hr, f0)
    Ty, Tu, _ = normalise(U, Vt)
    options = {"method": "svd", "at": float(at), "at_used": f0, "band": band}
    notes = (f"SVD of the real approximation of H at {f0:g} Hz, singular values "
             + ", ".join(f"{v:.4g}" for v in s),)
    return build(frf, Ty, Tu, method="svd", options=options, band=band, notes=notes)
