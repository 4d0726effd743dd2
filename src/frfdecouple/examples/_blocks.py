"""Planted block-decouplable plants: random blocks, and a gyroscopic rotor in a larger plant.

``H(f) = Ty blockdiag(S_1(f), ..., S_n(f)) Tu + E(f)`` with known ``Ty``,
``Tu`` and blocks that no static transform can diagonalise, for the tests,
the validation page and the documentation of
:func:`frfdecouple.decouple_blocks`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .._errors import as_float_array, check_finite, check_int, check_real
from ..data._frf import FRF
from ._compose import check_plant_finite, check_plant_size, real_pair

__all__ = ["PlantedBlockSystem", "planted_block_system", "gyroscopic_plant",
           "largest_block_angle"]


def _bounds(blocks: Sequence[int]) -> list[slice]:
    out, c = [], 0
    for L in blocks:
        out.append(slice(c, c + L))
        c += L
    return out


def _angle(P: np.ndarray, Q: np.ndarray) -> float:
    """Largest principal angle (rad) between the column spaces of ``P`` and ``Q``."""
    import scipy.linalg

    return float(np.max(scipy.linalg.subspace_angles(P, Q)))


def largest_block_angle(true: tuple[np.ndarray, np.ndarray, Sequence[int]],
                        estimated: tuple[np.ndarray, np.ndarray, Sequence[int]]) -> float:
    """Largest principal angle between true and estimated block subspaces, blocks matched.

    Parameters
    ----------
    true, estimated : (Ty, Tu, blocks)
        ``Ty`` ``(n_out, r)``, ``Tu`` ``(r, n_in)`` and the block sizes. The
        blocks may come in any order: they are matched (equal sizes only) by
        the assignment minimising the largest angle.

    Returns
    -------
    float
        ``max`` over blocks of the largest principal angle (rad) between the
        column spaces of ``Ty_k`` and between the row spaces of ``Tu_k``;
        ``pi / 2`` when the multisets of block sizes differ.

    Examples
    --------
    >>> import numpy as np
    >>> Ty = Tu = np.eye(3)
    >>> Ty2 = np.array([[0.0, 1.0, 0.0], [0.0, 1.0, 1.0], [1.0, 0.0, 0.0]])  # (1, 2): swapped
    >>> round(largest_block_angle((Ty, Tu, (2, 1)), (Ty2, Ty2.T, (1, 2))), 12)
    0.0
    """
    from scipy.optimize import linear_sum_assignment

    Ty0, Tu0, b0 = _block_triple(true, "true")
    Ty1, Tu1, b1 = _block_triple(estimated, "estimated")
    if Ty0.shape[0] != Ty1.shape[0] or Tu0.shape[1] != Tu1.shape[1]:
        raise ValueError(
            f"true and estimated must have the same outputs and inputs: Ty {Ty0.shape} and "
            f"{Ty1.shape}, Tu {Tu0.shape} and {Tu1.shape}")
    if sorted(b0) != sorted(b1):
        return float(np.pi / 2)
    s0, s1 = _bounds(b0), _bounds(b1)
    n = len(b0)
    cost = np.full((n, n), np.pi)
    for i in range(n):
        for j in range(n):
            if b0[i] == b1[j]:
                cost[i, j] = max(_angle(Ty0[:, s0[i]], Ty1[:, s1[j]]),
                                 _angle(Tu0[s0[i]].T, Tu1[s1[j]].T))
    rows, cols = linear_sum_assignment(cost)
    return float(cost[rows, cols].max())


def _block_triple(value: Any, name: str) -> tuple[np.ndarray, np.ndarray, tuple[int, ...]]:
    """``(Ty, Tu, blocks)`` checked: real finite ``Ty (n_out, r)``, ``Tu (r, n_in)`` and block
    sizes >= 1 summing to ``r`` (a mismatch sliced past the factors and scored empty blocks
    0, a perfect match; an empty partition or wrong shapes raised NumPy's and SciPy's errors)."""
    if isinstance(value, (str, bytes)) or not hasattr(value, "__len__") or len(value) != 3:
        what = (f"{type(value).__name__} of length {len(value)}"
                if hasattr(value, "__len__") else type(value).__name__)
        raise TypeError(f"{name} must be a triple (Ty, Tu, blocks), got a {what}")
    Ty = as_float_array(value[0], f"{name} Ty")
    Tu = as_float_array(value[1], f"{name} Tu")
    if Ty.ndim != 2 or Tu.ndim != 2 or Ty.shape[1] != Tu.shape[0]:
        raise ValueError(f"{name}: need Ty (n_out, r) and Tu (r, n_in), got shapes {Ty.shape} "
                         f"and {Tu.shape}")
    check_finite(Ty, f"{name} Ty")
    check_finite(Tu, f"{name} Tu")
    blocks = value[2]
    if isinstance(blocks, (str, bytes)) or not hasattr(blocks, "__iter__"):
        raise TypeError(f"{name} blocks must be a sequence of block sizes (int), got {blocks!r}")
    sizes = tuple(check_int(L, f"{name} blocks entry", minimum=1) for L in blocks)
    if not sizes or sum(sizes) != Ty.shape[1]:
        raise ValueError(f"{name} blocks {sizes} must be non-empty and sum to the {Ty.shape[1]} "
                         "columns of Ty (rows of Tu)")
    return Ty, Tu, sizes


@dataclass(frozen=True)
class PlantedBlockSystem:
    """A synthetic plant ``H = Ty blockdiag(S_k) Tu + noise`` with its ground truth.

    Attributes
    ----------
    frf : FRF
        The (noisy) FRF on a log-spaced Hz grid.
    Ty : ndarray (n_out, r)
    Tu : ndarray (r, n_in)
        True mixing matrices.
    blocks : tuple of int
        True block sizes.
    block_frfs : tuple of ndarray
        True blocks ``S_k``, complex ``(L_k, L_k, n_freq)`` (noise-free).
    noise_std : float
        Standard deviation of the complex noise per entry (0 for exact data).
    seed : int
    description : str
        What the plant models.
    """

    frf: FRF
    Ty: np.ndarray
    Tu: np.ndarray
    blocks: tuple[int, ...]
    block_frfs: tuple[np.ndarray, ...] = field(repr=False)
    noise_std: float
    seed: int
    description: str = ""

    def largest_angle(self, Ty: Any, Tu: Any, blocks: Sequence[int]) -> float:
        """:func:`largest_block_angle` of estimated transforms against the planted ones."""
        return largest_block_angle((self.Ty, self.Tu, self.blocks),
                                   (np.asarray(Ty), np.asarray(Tu), tuple(blocks)))


def _mixing(rng: np.random.Generator, n_rows: int, n_cols: int, cond: float) -> np.ndarray:
    k = min(n_rows, n_cols)
    U, _ = np.linalg.qr(rng.standard_normal((n_rows, k)))
    V, _ = np.linalg.qr(rng.standard_normal((n_cols, k)))
    sv = np.logspace(0.0, -np.log10(cond), k) if k > 1 else np.ones(1)
    return (U * sv) @ V.T


def _second_order(freq: np.ndarray, fn: np.ndarray, zeta: np.ndarray) -> np.ndarray:
    s = 2j * np.pi * freq
    wn = 2.0 * np.pi * fn[:, None]
    return wn**2 / (s**2 + 2.0 * zeta[:, None] * wn * s + wn**2)  # type: ignore[no-any-return]


def _finish(rng: np.random.Generator, freq: np.ndarray, Ty: np.ndarray, Tu: np.ndarray,
            S: list[np.ndarray], blocks: tuple[int, ...], noise: float, seed: int,
            description: str, inputs: Sequence[str] | None = None,
            outputs: Sequence[str] | None = None) -> PlantedBlockSystem:
    H = np.zeros((Ty.shape[0], Tu.shape[1], freq.size), dtype=complex)
    for s, Sk in zip(_bounds(blocks), S, strict=True):
        H += np.einsum("ia,abf,bj->ijf", Ty[:, s], Sk, Tu[s], optimize=True)
    noise_std = 0.0
    if noise > 0.0:
        noise_std = noise * float(np.mean(np.abs(H)))
        H += noise_std / np.sqrt(2.0) * (rng.standard_normal(H.shape)
                                         + 1j * rng.standard_normal(H.shape))
    for a in (Ty, Tu, *S):
        a.setflags(write=False)
    return PlantedBlockSystem(frf=FRF(freq, H, inputs=inputs, outputs=outputs), Ty=Ty, Tu=Tu,
                              blocks=blocks, block_frfs=tuple(S), noise_std=noise_std,
                              seed=seed, description=description)


def planted_block_system(n_out: int, n_in: int | None = None, *,
                         blocks: Sequence[int] = (2, 2, 1), n_freq: int = 1000,
                         cond: float = 10.0, noise: float = 0.0,
                         f_range: tuple[float, float] = (1.0, 1000.0),
                         seed: int = 0) -> PlantedBlockSystem:
    """Random block-decouplable plant with known ``Ty``, ``Tu`` and blocks.

    Block ``k`` of size ``L`` is ``S_k(s) = sum_m phi_m psi_m^T g_m(s)`` over
    ``2 L`` lightly damped modes ``g_m(s) = w_m^2 / (s^2 + 2 zeta_m w_m s +
    w_m^2)`` (one for ``L = 1``) with random real residue vectors, so its
    entries have different dynamics and no static transform diagonalises a
    block of two or more channels. All natural frequencies are distinct,
    log-spaced over the inner part of ``f_range`` in a random order; damping
    ratios 0.02-0.08. ``Ty``, ``Tu``: random, singular values log-spaced from
    1 to ``1/cond``. Noise as in :func:`planted_system`: complex Gaussian of
    standard deviation ``noise`` times the mean ``|H|``.

    Parameters
    ----------
    n_out, n_in : int
        Outputs and inputs (``n_in`` defaults to ``n_out``).
    blocks : sequence of int
        Block sizes, ``sum(blocks) <= min(n_out, n_in)``.
    n_freq : int
        Number of log-spaced frequencies over ``f_range`` (Hz).
    cond : float
        Condition number (>= 1) of ``Ty`` and ``Tu``.
    noise : float
        Relative noise level (>= 0).
    f_range : (float, float)
        Grid edges in Hz.
    seed : int

    Returns
    -------
    PlantedBlockSystem

    Examples
    --------
    >>> from frfdecouple.examples import planted_block_system
    >>> p = planted_block_system(6, 5, blocks=(3, 1, 1), n_freq=100, seed=2)
    >>> p.frf.H.shape, p.Ty.shape, p.Tu.shape, [S.shape for S in p.block_frfs]
    ((6, 5, 100), (6, 5), (5, 5), [(3, 3, 100), (1, 1, 100), (1, 1, 100)])
    """
    n_out = check_int(n_out, "n_out", minimum=1)
    n_in = n_out if n_in is None else check_int(n_in, "n_in", minimum=1)
    if isinstance(blocks, (str, bytes)) or not hasattr(blocks, "__iter__"):
        raise TypeError(f"blocks must be a sequence of block sizes (int), got {blocks!r}")
    sizes = tuple(check_int(L, "blocks entry", minimum=1) for L in blocks)
    r = sum(sizes)
    if not sizes or r > min(n_out, n_in):
        raise ValueError(f"blocks {sizes} must be non-empty with sum <= min(n_out, n_in) = "
                         f"{min(n_out, n_in)}")
    n_freq = check_int(n_freq, "n_freq", minimum=2)
    check_plant_size(n_out, n_in, n_freq, f"n_out={n_out}, n_in={n_in}, n_freq={n_freq}")
    cond = check_real(cond, "cond")
    if cond < 1.0:
        raise ValueError(f"cond must be >= 1, got {cond}")
    noise = check_real(noise, "noise", nonnegative=True)
    seed = check_int(seed, "seed", minimum=0)
    f_lo, f_hi = real_pair(f_range, "f_range")
    if not 0.0 < f_lo < f_hi:
        raise ValueError(f"f_range must be (low, high) Hz with 0 < low < high, got {f_range}")
    rng = np.random.default_rng(seed)
    Ty = _mixing(rng, n_out, r, cond)
    Tu = _mixing(rng, r, n_in, cond)
    n_modes = [1 if L == 1 else 2 * L for L in sizes]
    lg_lo, lg_hi = np.log10(f_lo), np.log10(f_hi)
    inner = 0.15 * (lg_hi - lg_lo)
    fn = 10.0 ** rng.permutation(np.linspace(lg_lo + inner, lg_hi - inner, sum(n_modes)))
    zeta = rng.uniform(0.02, 0.08, fn.size)
    freq = np.logspace(lg_lo, lg_hi, n_freq)
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):  # checked below
        g = _second_order(freq, fn, zeta)
    check_plant_finite(g, f"f_range={f_range}")
    S, m = [], 0
    for L, nm in zip(sizes, n_modes, strict=True):
        if L == 1:
            S.append(g[m:m + 1][None].copy())
        else:
            phi = rng.standard_normal((L, nm))
            psi = rng.standard_normal((L, nm))
            S.append(np.einsum("am,bm,mf->abf", phi, psi, g[m:m + nm], optimize=True))
        m += nm
    return _finish(rng, freq, Ty, Tu, S, sizes, noise, seed,
                   f"planted {n_out}x{n_in} plant with blocks {sizes}")


def gyroscopic_plant(*, spin_hz: float = 60.0, n_freq: int = 1200, noise: float = 1e-3,
                     cond: float = 5.0, seed: int = 0) -> PlantedBlockSystem:
    """A rotor on two bearing planes with gyroscopic tilt coupling, inside a 6x6 plant.

    Each bearing plane ``p`` has two tilt coordinates (about x and y) with
    ``J_t q'' + (c I + Omega J_p G) q' + K_p q = tau``, ``G = [[0, 1], [-1,
    0]]``: at spin ``Omega`` the gyroscopic term splits each tilt mode into a
    forward and a backward whirl whose mode shapes are circular (complex),
    so the plane's 2x2 compliance ``S_p(s) = (J_t s^2 + (c I + Omega J_p G) s
    + K_p)^-1`` cannot be diagonalised by any real static transform. Plane 1
    has tilt modes near 40 Hz (``K`` anisotropic by 10 %), plane 2 near 90
    Hz (5 %); ``J_p / J_t = 0.6``. Two further SISO channels (an axial mode
    at 12 Hz, a torsional mode at 220 Hz) complete the ``(2, 2, 1, 1)``
    structure; random ``Ty``, ``Tu`` of condition number ``cond`` mix the six
    channels into six sensors and six actuators. Grid 2-500 Hz, log-spaced.

    Parameters
    ----------
    spin_hz : float
        Rotor speed in revolutions per second (0: no gyroscopic coupling).
    n_freq : int
        Number of frequencies.
    noise : float
        Relative noise level (complex Gaussian, times the mean ``|H|``).
    cond : float
        Condition number of the mixing matrices.
    seed : int

    Returns
    -------
    PlantedBlockSystem
        With blocks ``(2, 2, 1, 1)``.

    Examples
    --------
    >>> from frfdecouple.examples import gyroscopic_plant
    >>> g = gyroscopic_plant(n_freq=200)
    >>> g.frf.H.shape, g.blocks
    ((6, 6, 200), (2, 2, 1, 1))
    """
    spin = check_real(spin_hz, "spin_hz", nonnegative=True)
    n_freq = check_int(n_freq, "n_freq", minimum=2)
    check_plant_size(6, 6, n_freq, f"n_freq={n_freq}")
    noise = check_real(noise, "noise", nonnegative=True)
    cond = check_real(cond, "cond")
    if cond < 1.0:
        raise ValueError(f"cond must be >= 1, got {cond}")
    seed = check_int(seed, "seed", minimum=0)
    rng = np.random.default_rng(seed)
    freq = np.logspace(np.log10(2.0), np.log10(500.0), n_freq)
    s = 2j * np.pi * freq
    Jt, ratio = 1.0, 0.6
    Gy = np.array([[0.0, 1.0], [-1.0, 0.0]])
    S = []
    for f0, aniso, zeta in ((40.0, 0.10, 0.03), (90.0, 0.05, 0.02)):
        w0 = 2 * np.pi * f0
        K = Jt * w0**2 * np.diag([1.0 + aniso, 1.0 - aniso])
        Dm = 2 * zeta * Jt * w0 * np.eye(2) + 2 * np.pi * spin * ratio * Jt * Gy
        Z = (Jt * s[:, None, None] ** 2 * np.eye(2) + s[:, None, None] * Dm + K)
        Sp = np.linalg.inv(Z) * (Jt * w0**2)  # unit static compliance scale
        S.append(np.ascontiguousarray(np.moveaxis(Sp, 0, 2)))
    for fn, zeta in ((12.0, 0.05), (220.0, 0.02)):
        S.append(_second_order(freq, np.array([fn]), np.array([zeta]))[None])
    Ty = _mixing(rng, 6, 6, cond)
    Tu = _mixing(rng, 6, 6, cond)
    return _finish(rng, freq, Ty, Tu, S, (2, 2, 1, 1), noise, seed,
                   f"gyroscopic rotor (two bearing planes, spin {spin:g} Hz) in a 6x6 plant",
                   inputs=[f"u{j + 1}" for j in range(6)], outputs=[f"y{i + 1}" for i in range(6)])
