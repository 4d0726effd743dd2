"""The published experimental protocol: couple a nearly decoupled plant, decouple, compare."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .._errors import as_float_array, check_finite
from .._scaling import pow2_unit_outside
from ..data import FRF, _check_band, _coerce_frf
from ..decoupling import Decoupling, decouple
from ..interaction import MeasureStats, interaction_bound

__all__ = ["CouplingExperiment", "coupling_experiment", "PAPER_L", "PAPER_R"]

#: Output-side coupling of the paper's experiment, see
#: [method, section 4](../../../docs/method.md#4-reference-results).
PAPER_L = np.array([[1.0, 0.07], [0.031, 1.0]])
#: Input-side coupling of the paper's experiment, see
#: [method, section 4](../../../docs/method.md#4-reference-results).
PAPER_R = np.array([[1.0, 0.1], [0.05, 1.0]])
PAPER_L.setflags(write=False)
PAPER_R.setflags(write=False)


@dataclass(frozen=True)
class CouplingExperiment:
    """Result of :func:`coupling_experiment`.

    Attributes
    ----------
    G : FRF
        The nearly decoupled plant that was coupled.
    H : FRF
        The coupled plant ``L G R``.
    L, R : ndarray (n, n)
        The coupling matrices.
    decoupling : Decoupling
        The decoupling of ``H``.
    aligned : FRF
        The decoupled plant ``pinv(Ty) H pinv(Tu)`` with its channels permuted
        to ``G``'s and scaled: ``aligned[i, j] = a_i b_j S[p(i), p(j)]`` with
        ``a_i b_i = scale[i]`` (``a_i = sign(scale_i) sqrt|scale_i|``,
        ``b_i = sqrt|scale_i|``; only the diagonal is compared, and
        ``rho(|E|)`` does not depend on this split).
    permutation : tuple of int
        ``permutation[i]`` is the decoupled channel matched to channel ``i``
        of ``G``.
    scale : ndarray (n,)
        Real least-squares scale of each matched decoupled channel over the
        band.
    rel_diff : ndarray (n,)
        ``||scale_i s_p(i)(f) - g_ii(f)|| / ||g_ii(f)||`` over the band
        (2-norm over the band's frequencies): the relative difference of
        each recovered channel from the original one.
    rho_G, rho_H, rho_decoupled : MeasureStats
        Median, 90th percentile and maximum of ``rho(|E|)``
        (:func:`frfdecouple.interaction_bound`) over the band for ``G``, the
        coupled ``H`` and the decoupled ``H``.
    band : tuple of float or None
        The band in Hz (edges inclusive), ``None`` for all frequencies.
    """

    G: FRF = field(repr=False)
    H: FRF = field(repr=False)
    L: np.ndarray
    R: np.ndarray
    decoupling: Decoupling = field(repr=False)
    aligned: FRF = field(repr=False)
    permutation: tuple[int, ...]
    scale: np.ndarray
    rel_diff: np.ndarray
    rho_G: MeasureStats
    rho_H: MeasureStats
    rho_decoupled: MeasureStats
    band: tuple[float, float] | None = None

    def summary(self) -> str:
        """A readable report of the experiment."""
        band = "all frequencies" if self.band is None else f"{self.band[0]:g}-{self.band[1]:g} Hz"
        n = self.L.shape[0]
        lines = [
            f"Coupling experiment on a {n}x{n} plant over {band}: H = L G R, decoupled, "
            "aligned with G",
            "  L =",
            *("    [" + " ".join(f"{v + 0.0:+.4f}" for v in row) + "]" for row in self.L),
            "  R =",
            *("    [" + " ".join(f"{v + 0.0:+.4f}" for v in row) + "]" for row in self.R),
            "  relative difference of each recovered channel from G (over the band):",
        ]
        rows = zip(self.permutation, self.scale, self.rel_diff, strict=True)
        for i, (p, c, r) in enumerate(rows):
            lines.append(
                f"    channel {i + 1} <- decoupled c{p + 1} (scale {c:+.4g}): {100 * r:.3g} %"
            )
        lines.append("  rho(|E|) over the band       median        p90        max")
        for name, st in (("G (nearly decoupled)", self.rho_G), ("H = L G R (coupled)", self.rho_H),
                         ("decoupled H", self.rho_decoupled)):
            lines.append(f"    {name:<24} {st.median:>9.4g} {st.p90:>10.4g} {st.max:>10.4g}")
        for w in self.decoupling.diagnostics.warnings:
            lines.append(f"  WARNING: {w}")
        return "\n".join(lines)

    def __str__(self) -> str:
        return self.summary()

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable dictionary (the decoupling in the JSON result format)."""
        return {
            "band": None if self.band is None else [float(self.band[0]), float(self.band[1])],
            "L": self.L.tolist(),
            "R": self.R.tolist(),
            "permutation": [int(p) for p in self.permutation],
            "scale": [float(c) for c in self.scale],
            "rel_diff": [float(r) for r in self.rel_diff],
            "rho_G": self.rho_G.to_dict(),
            "rho_H": self.rho_H.to_dict(),
            "rho_decoupled": self.rho_decoupled.to_dict(),
            "decoupling": self.decoupling.to_dict(),
        }


def _coupling_matrix(M: Any, name: str, n: int) -> np.ndarray:
    if M is None:
        if n != 2:
            raise ValueError(
                f"{name} is required for a {n}x{n} plant: the paper's default coupling matrices "
                f"are 2x2; pass an invertible real {n}x{n} {name}"
            )
        return np.array(PAPER_L if name == "L" else PAPER_R)
    A = as_float_array(M, name)
    if A.shape != (n, n):
        raise ValueError(
            f"{name} must be a real {n}x{n} matrix for a {n}x{n} plant, got shape {A.shape}"
        )
    check_finite(A, name)
    s = np.linalg.svd(A, compute_uv=False)
    if s[-1] <= n * np.finfo(float).eps * s[0]:
        raise ValueError(
            f"{name} must be invertible (singular values {np.array2string(s, precision=3)}): a "
            "singular coupling destroys information no decoupling can restore"
        )
    return np.array(A, dtype=float)


def _coupled_std(Lm: np.ndarray, std: np.ndarray, Rm: np.ndarray) -> np.ndarray:
    """``sqrt(sum_kl L_ik^2 std_kl^2 R_lj^2)``: the std of ``L G R`` for independent errors.

    The squares underflowed (a std of 1e-172 gave ``H`` a std of exactly 0) or overflowed (a
    RuntimeWarning and ``inf``) for values far from 1: each factor is brought near 1 by an
    exact power of two, while factors in the safe range keep their bits (no division).
    """
    uL = pow2_unit_outside(float(np.abs(Lm).max()))
    us = pow2_unit_outside(float(std.max()) if std.size else 0.0)
    uR = pow2_unit_outside(float(np.abs(Rm).max()))
    if uL == us == uR == 1.0:
        return np.sqrt(np.einsum("ik,klf,lj->ijf", Lm**2, std**2, Rm**2, optimize=True))
    inner = np.einsum("ik,klf,lj->ijf", (Lm / uL) ** 2, (std / us) ** 2, (Rm / uR) ** 2,
                      optimize=True)
    return (uL * us * uR) * np.sqrt(inner)  # type: ignore[no-any-return]


def _stats(frf: FRF, mask: np.ndarray) -> MeasureStats:
    return MeasureStats.of(interaction_bound(frf.select(mask)))


def _align(S: np.ndarray, Gd: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Match decoupled channels to ``G``'s: ``(perm, scale, rel_diff)``.

    ``S``, ``Gd``: diagonals ``(n, n_band)``. ``perm[i]`` is the decoupled
    channel for channel ``i``; ``scale`` the real least-squares factor.
    """
    n = Gd.shape[0]
    # the sums of squares below over/underflow for data in units far from 1 (rel_diff became
    # 1, or 0 whatever the recovery): each array is brought near 1 by an exact power of two,
    # data in the safe range keep their bits, and the scale is given back in G's units over S's
    uS = pow2_unit_outside(float(np.abs(S).max()) if S.size else 0.0)
    uG = pow2_unit_outside(float(np.abs(Gd).max()) if Gd.size else 0.0)
    if uS != 1.0 or uG != 1.0:
        perm, scale, rel = _align(S / uS, Gd / uG)
        return perm, scale * (uG / uS), rel
    num = np.real(np.conj(S) @ Gd.T)  # [m, i] = Re <s_m, g_i>
    den = np.sum(np.abs(S) ** 2, axis=1)  # [m]
    gnorm = np.linalg.norm(Gd, axis=1)
    gnorm_safe = np.where(gnorm > 0, gnorm, 1.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        c = np.where(den[:, None] > 0, num / den[:, None], 0.0)  # [m, i]
    resid = np.linalg.norm(c[:, :, None] * S[:, None, :] - Gd[None, :, :], axis=2)
    cost = resid / gnorm_safe[None, :]
    from scipy.optimize import linear_sum_assignment  # imported here: CLI start-up

    rows, cols = linear_sum_assignment(cost)  # rows: decoupled m, cols: G channel i
    perm = np.empty(n, dtype=int)
    perm[cols] = rows
    scale = c[perm, np.arange(n)]
    rel = cost[perm, np.arange(n)]
    return perm, scale, rel


def coupling_experiment(
    frf: Any,
    L: Any = None,
    R: Any = None,
    *,
    band: tuple[float, float] | None = None,
    decouple_options: Mapping[str, Any] | None = None,
) -> CouplingExperiment:
    """The paper's experimental protocol: ``H = L G R``, decouple ``H``, compare with ``G``.

    Takes a nearly decoupled square plant ``G`` (for example measured data
    after a good physical decoupling), couples it by known real matrices,
    decouples the result with :func:`frfdecouple.decouple` and measures how
    well ``G``'s channels are recovered: the decoupled plant's channels are
    matched to ``G``'s (a permutation, by an assignment problem on the
    relative differences) and scaled by a real least-squares factor each
    (exact recovery differs from ``G`` only by a permutation and a real
    diagonal scaling, since the transforms are real; a complex factor would
    hide phase errors), then

        ``rel_diff_i = ||scale_i s_p(i) - g_ii|| / ||g_ii||``

    over the band (2-norm over its frequencies). Alongside, the median, 90th
    percentile and maximum over the band of ``rho(|E|)`` for ``G``, ``H``
    and the decoupled ``H``.

    Parameters
    ----------
    frf : FRF
        The nearly decoupled plant ``G``, square ``n x n``. When it carries
        ``std``, ``H`` gets ``std_H[i, j] = sqrt(sum_kl L_ik^2 std_kl^2 R_lj^2)``
        (independent entry errors).
    L, R : array_like (n, n), optional
        Real invertible coupling matrices. Default (2x2 plants only) the
        paper's ``L = [[1, 0.07], [0.031, 1]]``, ``R = [[1, 0.1], [0.05, 1]]``
        (see [method, section 4](../../../docs/method.md#4-reference-results)); required for
        other sizes.
    band : (float, float), optional
        Fit and comparison band in Hz (edges inclusive); default all
        frequencies. Passed to :func:`frfdecouple.decouple`.
    decouple_options : mapping, optional
        Further keyword arguments of :func:`frfdecouple.decouple`, for
        example ``{"integrator": 1, "weighting": Butterworth(5, 0.5, 60.0)}``
        as in the paper. Not ``band`` (pass it directly); ``rank``, if given,
        must be ``n``.

    Returns
    -------
    CouplingExperiment

    Raises
    ------
    ValueError
        For a non-square plant, missing ``L``/``R`` on a plant that is not
        2x2, coupling matrices of the wrong shape or singular, a diagonal
        entry of ``G`` that is zero over the whole band (nothing to recover),
        or bad ``decouple_options``.
    TypeError
        For ``frf`` that is not an FRF or ``decouple_options`` that is not a
        mapping.

    References
    ----------
    The protocol of section 5.2 of the tensor decoupling paper (IFAC SYSID
    2016), applied there to a 2x2 sub-block of the AVIS FRF.

    Examples
    --------
    >>> import numpy as np
    >>> from frfdecouple import FRF, coupling_experiment
    >>> f = np.linspace(1.0, 100.0, 200)
    >>> s = 2j * np.pi * f
    >>> g = np.stack([1 / (s**2 + 5 * s + 4e3), 1 / (s**2 + 40 * s + 2e5)])
    >>> G = FRF(f, np.einsum("kf,kl->klf", g, np.eye(2)))  # exactly diagonal
    >>> e = coupling_experiment(G)
    >>> bool(np.all(e.rel_diff < 1e-8))
    True
    """
    G = _coerce_frf(frf)
    if G.n_out != G.n_in:
        raise ValueError(
            f"coupling_experiment needs a square nearly decoupled plant G (n_out == n_in), got "
            f"{G.n_out}x{G.n_in}; select a square sub-block first (frf.H[idx][:, idx])"
        )
    n = G.n_out
    if n < 2:
        raise ValueError(
            "coupling_experiment needs at least a 2x2 plant; a 1x1 plant has no coupling"
        )
    Lm = _coupling_matrix(L, "L", n)
    Rm = _coupling_matrix(R, "R", n)
    if band is not None:
        band = _check_band(G, band)
    if decouple_options is None:
        opts: dict[str, Any] = {}
    elif isinstance(decouple_options, Mapping):
        opts = dict(decouple_options)
    else:
        raise TypeError(
            f"decouple_options must be a mapping of decouple() keyword arguments, got "
            f"{type(decouple_options).__name__}"
        )
    if "band" in opts:
        raise ValueError(
            "decouple_options must not contain 'band'; pass band= to coupling_experiment"
        )
    rank = opts.get("rank")
    if rank is not None:
        # an array rank raised NumPy's "truth value of an array ... is ambiguous"
        if isinstance(rank, (bool, np.bool_)) or not isinstance(rank, (int, np.integer)):
            raise TypeError(
                f"decouple_options rank must be an integer (n = {n}), got {rank!r} "
                f"({type(rank).__name__})"
            )
        if rank != n:
            raise ValueError(
                f"decouple_options rank must be n = {n} (every channel of G is compared), got "
                f"{rank!r}"
            )

    mask = np.ones(G.n_freq, dtype=bool) if band is None else G.band_mask(band[0], band[1])
    idx = np.arange(n)
    dead = np.flatnonzero(~np.any(G.H[idx, idx][:, mask] != 0, axis=1))
    if dead.size:
        # its relative difference was 0 / 0, reported as 0 (a perfect recovery) with scale 0
        names = ", ".join(f"({G.outputs[i]}, {G.inputs[i]})" for i in dead)
        where = "all frequencies" if band is None else f"the band {band[0]:g}-{band[1]:g} Hz"
        raise ValueError(
            f"coupling_experiment: the diagonal {'entry' if dead.size == 1 else 'entries'} "
            f"{names} of G {'is' if dead.size == 1 else 'are'} zero over {where}: nothing to "
            "recover there, so the relative difference is undefined (it was reported as 0); "
            "select the channels that carry signal (or another band)"
        )

    Hc = np.einsum("ik,klf,lj->ijf", Lm, G.H, Rm, optimize=True)
    std = None
    if G.std is not None:
        std = _coupled_std(Lm, G.std, Rm)
    H = FRF(G.freq, Hc, inputs=G.inputs, outputs=G.outputs, std=std)
    dec = decouple(H, band=band, **opts)
    if dec.rank != n:  # pragma: no cover - decouple honours rank
        raise ValueError(f"decouple returned {dec.rank} channels, expected {n}")

    S = dec.decoupled.H
    perm, scale, rel = _align(S[idx, idx][:, mask], G.H[idx, idx][:, mask])
    a = np.sign(scale) * np.sqrt(np.abs(scale))
    b = np.sqrt(np.abs(scale))
    aligned_H = a[:, None, None] * S[np.ix_(perm, perm)] * b[None, :, None]
    aligned = FRF(G.freq, aligned_H, inputs=G.inputs, outputs=G.outputs)
    for arr in (Lm, Rm, scale, rel):
        arr.setflags(write=False)
    return CouplingExperiment(
        G=G, H=H, L=Lm, R=Rm, decoupling=dec, aligned=aligned,
        permutation=tuple(int(p) for p in perm), scale=scale, rel_diff=rel,
        rho_G=_stats(G, mask), rho_H=_stats(H, mask), rho_decoupled=_stats(dec.decoupled, mask),
        band=band,
    )
