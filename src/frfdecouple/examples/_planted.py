"""Planted (synthetic) decouplable systems with known ground truth.

``H(w) = Ty diag(s_1(w), ..., s_r(w)) Tu + E(w)`` with random real mixing
matrices of controlled condition number, lightly damped second-order SISO
channels and optional complex Gaussian noise, all from one seed. Used by the
tests and by the benchmark suite (``benchmarks/``), so both share one
definition of each case.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from .._errors import as_float_array, check_int, check_real
from .._scaling import pow2_unit_outside
from ..data._frf import FRF
from ._compose import check_plant_finite, check_plant_size, mix_channels, real_pair

__all__ = ["PlantedSystem", "planted_system", "swamp_system", "modal_system",
           "factor_congruence"]


@dataclass(frozen=True)
class PlantedSystem:
    """A synthetic system ``H = Ty diag(siso) Tu + noise`` with its ground truth.

    Attributes
    ----------
    frf : FRF
        The (noisy) FRF, ``H`` of shape ``(n_out, n_in, n_freq)``, log-spaced Hz grid.
    Ty : ndarray (n_out, rank)
        True output mixing matrix.
    Tu : ndarray (rank, n_in)
        True input mixing matrix.
    siso : ndarray (rank, n_freq)
        True SISO FRFs (noise-free).
    natural_freq : ndarray (rank,)
        Natural frequency of each channel in Hz.
    damping : ndarray (rank,)
        Damping ratio of each channel.
    noise_std : float
        Standard deviation of the complex noise added to each entry
        (``E|e|^2 = noise_std**2``; 0 for exact data).
    seed : int
        The seed that generated everything.
    """

    frf: FRF
    Ty: np.ndarray
    Tu: np.ndarray
    siso: np.ndarray = field(repr=False)
    natural_freq: np.ndarray
    damping: np.ndarray
    noise_std: float
    seed: int

    @property
    def rank(self) -> int:
        """Number of planted channels."""
        return int(self.Ty.shape[1])

    def congruence(self, Ty: Any, Tu: Any) -> float:
        """Factor congruence of estimated ``Ty``, ``Tu`` to the planted ones.

        The smallest, over channels, ``|cos|`` between a true column of ``Ty``
        (row of ``Tu``) and its matched estimated one, the matching chosen
        optimally over permutations (see :func:`factor_congruence`). 1 means
        exact recovery up to the CPD's permutation and scaling ambiguity.
        """
        # as_float_array: a complex Ty lost its imaginary part with a ComplexWarning
        Ty = as_float_array(Ty, "Ty")
        Tu = as_float_array(Tu, "Tu")
        if Ty.ndim != 2 or Tu.ndim != 2:
            raise ValueError(f"Ty and Tu must be 2-D (n_out, r) and (r, n_in), got shapes "
                             f"{Ty.shape} and {Tu.shape}")
        return factor_congruence((self.Ty, self.Tu.T), (Ty, Tu.T))


def factor_congruence(true: Sequence[Any], estimated: Sequence[Any]) -> float:
    """Smallest ``|cos|`` between true and optimally matched estimated columns.

    Parameters
    ----------
    true, estimated : sequence of ndarray
        Factor matrices ``(A, B, ...)``, each ``(n_k, r)`` (true) and
        ``(n_k, r_est)`` (estimated, ``r_est >= r``). The same column
        permutation is used for every factor (a CPD's terms permute jointly);
        it maximises the sum over channels of the product over factors of
        ``|cos|``.

    Returns
    -------
    float
        ``min over channels, min over factors |cos(true_m, estimated_p(m))|``,
        in [0, 1]. A zero column, or one holding NaN or Inf (a diverged fit), gives 0.

    Raises
    ------
    TypeError
        For ``true`` or ``estimated`` that is not a sequence, or a factor that is not a
        real numeric array.
    ValueError
        For different numbers of factors, wrong shapes, or a true factor without columns.

    Examples
    --------
    >>> import numpy as np
    >>> A = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]])
    >>> factor_congruence([A], [-3.0 * A[:, ::-1]])
    1.0
    """
    for name, seq in (("true", true), ("estimated", estimated)):
        if isinstance(seq, (str, bytes, np.ndarray)) or not hasattr(seq, "__len__"):
            raise TypeError(f"{name} must be a sequence (list or tuple) of factor matrices, got "
                            f"{type(seq).__name__}")
    if len(true) != len(estimated) or len(true) == 0:
        raise ValueError(
            f"true and estimated must hold the same non-zero number of factors, got "
            f"{len(true)} and {len(estimated)}")
    cosines = []
    for k, (t, e) in enumerate(zip(true, estimated, strict=True)):
        t = as_float_array(t, f"true[{k}]")
        e = as_float_array(e, f"estimated[{k}]")
        if t.ndim != 2 or e.ndim != 2 or t.shape[0] != e.shape[0] or e.shape[1] < t.shape[1]:
            raise ValueError(
                f"factor {k}: need true (n, r) and estimated (n, r_est >= r), got shapes "
                f"{t.shape} and {e.shape}")
        if t.shape[1] == 0:
            raise ValueError(f"factor {k}: true has no columns (r = 0): nothing to score")
        # factors far from magnitude 1 overflowed (or underflowed) the product of the norms:
        # identical factors of 1e200 scored 0. An exact power of two per matrix keeps the bits
        # of factors in the safe range (no division at all there)
        ut = pow2_unit_outside(float(np.abs(t).max()) if t.size else 0.0)
        ue = pow2_unit_outside(float(np.abs(e).max()) if e.size else 0.0)
        if ut != 1.0:
            t = t / ut
        if ue != 1.0:
            e = e / ue
        tn = np.linalg.norm(t, axis=0)
        en = np.linalg.norm(e, axis=0)
        with np.errstate(divide="ignore", invalid="ignore"):
            c = np.abs(t.T @ e) / np.outer(tn, en)
        cosines.append(np.nan_to_num(np.clip(c, 0.0, 1.0), nan=0.0))
    score = np.prod(cosines, axis=0)
    from scipy.optimize import linear_sum_assignment  # imported here: CLI start-up

    rows, cols = linear_sum_assignment(score, maximize=True)
    return float(min(c[rows, cols].min() for c in cosines))


def _mixing(rng: np.random.Generator, n_rows: int, n_cols: int, cond: float) -> np.ndarray:
    """Random real ``n_rows x n_cols`` matrix with singular values from 1 to ``1/cond``."""
    k = min(n_rows, n_cols)
    U, _ = np.linalg.qr(rng.standard_normal((n_rows, k)))
    V, _ = np.linalg.qr(rng.standard_normal((n_cols, k)))
    sv = np.logspace(0.0, -np.log10(cond), k) if k > 1 else np.ones(1)
    return (U * sv) @ V.T


def planted_system(n_out: int, n_in: int | None = None, n_freq: int = 2000, *,
                   rank: int | None = None, cond: float = 10.0, noise: float = 0.0,
                   separation: float | None = None,
                   damping: tuple[float, float] = (0.01, 0.05),
                   f_range: tuple[float, float] = (1.0, 1000.0),
                   seed: int = 0) -> PlantedSystem:
    """Random exactly decouplable system with known ``Ty``, ``Tu`` and SISO channels.

    ``H(w) = Ty diag(s_1(w), ..., s_r(w)) Tu + E(w)`` on ``n_freq`` log-spaced
    frequencies. ``Ty = U diag(sigma) V^T`` with random orthonormal ``U``,
    ``V`` and singular values log-spaced from 1 to ``1/cond`` (``Tu`` alike,
    independently). Each channel is ``s_m(s) = w_m^2 / (s^2 + 2 zeta_m w_m s +
    w_m^2)``: damping ``zeta_m`` uniform in ``damping``, natural frequencies
    distinct and log-spaced over the inner 70 % (in decades) of ``f_range`` (one
    random permutation over the channels, a random jitter of at most a quarter of
    the spacing; a single channel sits at the inner part's lower end; with two
    channels the jitter can reach up to 2.5 % of the decades past the grid's
    edges, for example 1001 Hz on the default 1-1000 Hz grid with ``seed=4``), or,
    when ``separation`` is given, a geometric cluster
    ``f_c (1 + separation)^k`` around the grid's centre (a "swamp": nearly
    proportional channels). Noise: ``E = noise_std (N1 + j N2) / sqrt(2)``,
    ``N1``, ``N2`` standard normal, ``noise_std = noise * mean |H_clean|``.

    Parameters
    ----------
    n_out, n_in : int
        Numbers of outputs and inputs (``n_in`` defaults to ``n_out``).
    n_freq : int
        Number of frequencies (log-spaced over ``f_range`` Hz).
    rank : int, optional
        Number of channels, ``1 <= rank <= min(n_out, n_in)`` (default the minimum).
    cond : float
        Condition number (>= 1) of the generated ``Ty`` and ``Tu``.
    noise : float
        Noise level relative to the mean magnitude of the clean ``H`` (>= 0).
    separation : float, optional
        Relative spacing of the clustered natural frequencies (> 0), or None for
        distinct, well-separated modes.
    damping : (float, float)
        Range of the damping ratios (``0 < low <= high``).
    f_range : (float, float)
        Frequency grid edges in Hz (``0 < low < high``).
    seed : int
        Seed of the random generator (everything is deterministic for a seed).

    Returns
    -------
    PlantedSystem

    Examples
    --------
    >>> from frfdecouple.examples import planted_system
    >>> p = planted_system(3, 4, n_freq=50, rank=2, seed=1)
    >>> p.frf.H.shape, p.Ty.shape, p.Tu.shape
    ((3, 4, 50), (3, 2), (2, 4))
    >>> round(p.congruence(2.0 * p.Ty, -p.Tu), 12)
    1.0
    """
    n_out = check_int(n_out, "n_out", minimum=1)
    n_in = n_out if n_in is None else check_int(n_in, "n_in", minimum=1)
    n_freq = check_int(n_freq, "n_freq", minimum=2)
    check_plant_size(n_out, n_in, n_freq, f"n_out={n_out}, n_in={n_in}, n_freq={n_freq}")
    r_max = min(n_out, n_in)
    rank = r_max if rank is None else check_int(rank, "rank", minimum=1, maximum=r_max)
    cond = check_real(cond, "cond")
    if cond < 1.0:
        raise ValueError(f"cond must be >= 1, got {cond}")
    noise = check_real(noise, "noise", nonnegative=True)
    seed = check_int(seed, "seed", minimum=0)
    if separation is not None:
        separation = check_real(separation, "separation", positive=True)
    z_lo, z_hi = real_pair(damping, "damping")
    if not 0.0 < z_lo <= z_hi:
        raise ValueError(f"damping must be (low, high) with 0 < low <= high, got {damping}")
    f_lo, f_hi = real_pair(f_range, "f_range")
    if not 0.0 < f_lo < f_hi:
        raise ValueError(f"f_range must be (low, high) Hz with 0 < low < high, got {f_range}")

    rng = np.random.default_rng(seed)
    Ty = _mixing(rng, n_out, rank, cond)
    Tu = _mixing(rng, rank, n_in, cond)
    lg_lo, lg_hi = np.log10(f_lo), np.log10(f_hi)
    if separation is None:
        inner = 0.15 * (lg_hi - lg_lo)
        grid = np.linspace(lg_lo + inner, lg_hi - inner, rank)
        step = grid[1] - grid[0] if rank > 1 else 0.0
        logf = grid + rng.uniform(-0.25, 0.25, rank) * step
    else:
        k = np.arange(rank) - (rank - 1) / 2.0
        logf = 0.5 * (lg_lo + lg_hi) + k * np.log10(1.0 + separation)
    with np.errstate(over="ignore"):  # a huge separation: the plant is checked below
        natural_freq = 10.0 ** rng.permutation(logf)
    zeta = rng.uniform(z_lo, z_hi, rank)

    freq = np.logspace(lg_lo, lg_hi, n_freq)
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):  # checked below
        s = 2j * np.pi * freq
        wn = 2.0 * np.pi * natural_freq[:, None]
        siso = wn**2 / (s**2 + 2.0 * zeta[:, None] * wn * s + wn**2)
        H = mix_channels(Ty, siso, Tu)
    check_plant_finite(H, f"f_range={f_range}, separation={separation}, damping={damping}")
    noise_std = 0.0
    if noise > 0.0:
        noise_std = noise * float(np.mean(np.abs(H)))
        E = rng.standard_normal(H.shape) + 1j * rng.standard_normal(H.shape)
        E *= noise_std / np.sqrt(2.0)
        H += E
        del E
    for a in (Ty, Tu, siso, natural_freq, zeta):
        a.setflags(write=False)
    return PlantedSystem(frf=FRF(freq, H), Ty=Ty, Tu=Tu, siso=siso, natural_freq=natural_freq,
                         damping=zeta, noise_std=noise_std, seed=seed)


def swamp_system(n: int = 6, n_freq: int = 400, *, separation: float = 0.01,
                 noise: float = 1e-3, seed: int = 0) -> PlantedSystem:
    """The "swamp" case: ``n`` channels whose natural frequencies are 1 % apart.

    Nearly proportional SISO channels make the CPD ill-conditioned: plain
    ALS crawls ("swamps"), a Gauss-Newton solver recovers the factors. A
    :func:`planted_system` with ``separation`` 1 %, damping ratios in
    [0.05, 0.1], mixing condition numbers 30, ``f_range`` 1 to 1000 Hz and
    complex noise ``noise`` (1e-3) of the mean magnitude. Calibrated so that
    TensorLy's ALS with line search (1000 iterations) stops with wrong factors
    (congruence well below 0.999) while a Gauss-Newton CPD (pytensorlab
    ``cpd``) recovers them to better than 0.9999, for seeds 0 to 2.

    Parameters
    ----------
    n : int
        Number of inputs, outputs and channels.
    n_freq : int
        Number of frequencies.
    separation : float
        Relative spacing of the clustered natural frequencies.
    noise : float
        Noise level relative to the mean magnitude of the clean ``H``.
    seed : int
        Seed of the random generator.

    Examples
    --------
    >>> from frfdecouple.examples import swamp_system
    >>> p = swamp_system()
    >>> p.frf.H.shape
    (6, 6, 400)
    >>> bool(abs(p.natural_freq.max() / p.natural_freq.min() - 1.01**5) < 1e-12)
    True
    """
    return planted_system(n, n, n_freq, cond=30.0, noise=noise, separation=separation,
                          damping=(0.05, 0.1), seed=seed)


#: Frequency grids of :func:`modal_system`.
GRIDS = ("log", "linear", "random")


def modal_system(n: int, n_freq: int = 2000, *, modes: tuple[float, float] = (2.0, 200.0),
                 f_range: tuple[float, float] = (0.5, 1000.0),
                 grid: Literal["log", "linear", "random"] = "log", weak: float = 1.0,
                 cond: float = 10.0, noise: float = 1e-3,
                 damping: tuple[float, float] = (0.01, 0.05), seed: int = 0) -> PlantedSystem:
    """Square planted system of modal channels seen by velocity sensors.

    Harder for the CPD than :func:`planted_system`: each channel is the velocity
    response of a mode of unit modal stiffness, ``s_m(s) = s w_m^2 / (s^2 + 2 zeta_m w_m
    s + w_m^2)`` divided by ``w_top = 2 pi modes[1]``, so its resonance peak
    ``w_m / (2 zeta_m w_top)`` grows with the natural frequency: the channels' magnitudes
    spread over as many decades as their natural frequencies, and the low-frequency
    channels are the weak ones of the fit (the algebraic start lands further from the
    optimum than on :func:`planted_system`).
    ``H = Ty diag(s) Tu + E`` with ``Ty``, ``Tu`` of condition number ``cond`` (as in
    :func:`planted_system`) and complex noise ``E`` of ``noise`` times the mean magnitude.

    Parameters
    ----------
    n : int
        Number of inputs, outputs and channels (``>= 1``).
    n_freq : int
        Number of frequencies (``>= 2``).
    modes : (float, float)
        Range of the natural frequencies in Hz (log-spaced with a random jitter of a
        quarter of the spacing, randomly assigned to the channels); the default spans
        two decades.
    f_range : (float, float)
        Frequency grid edges in Hz (``0 < low < high``).
    grid : {"log", "linear", "random"}
        ``"log"``: log-spaced; ``"linear"``: evenly spaced in Hz (an FFT grid, few points
        on the low-frequency resonances); ``"random"``: sorted uniform draws in Hz
        (irregular spacing, the edges included).
    weak : float
        Gain (``> 0``) of one randomly chosen channel relative to its modal response: a
        weakly excited channel for ``weak < 1``.
    cond : float
        Condition number (``>= 1``) of ``Ty`` and ``Tu``.
    noise : float
        Noise level relative to the mean magnitude of the clean ``H`` (``>= 0``).
    damping : (float, float)
        Range of the damping ratios (``0 < low <= high``).
    seed : int
        Seed of the random generator.

    Returns
    -------
    PlantedSystem

    Examples
    --------
    >>> from frfdecouple.examples import modal_system
    >>> p = modal_system(4, 300, grid="random", weak=0.01, seed=2)
    >>> p.frf.H.shape, bool(p.frf.freq[0] == 0.5 and p.frf.freq[-1] == 1000.0)
    ((4, 4, 300), True)
    >>> bool(2.0 <= p.natural_freq.min() and p.natural_freq.max() <= 200.0)
    True
    """
    n = check_int(n, "n", minimum=1)
    n_freq = check_int(n_freq, "n_freq", minimum=2)
    check_plant_size(n, n, n_freq, f"n={n}, n_freq={n_freq}")
    cond = check_real(cond, "cond")
    if cond < 1.0:
        raise ValueError(f"cond must be >= 1, got {cond}")
    noise = check_real(noise, "noise", nonnegative=True)
    weak = check_real(weak, "weak", positive=True)
    seed = check_int(seed, "seed", minimum=0)
    if not isinstance(grid, str) or grid not in GRIDS:
        raise ValueError(f"grid must be one of {GRIDS}, got {grid!r}")
    m_lo, m_hi = real_pair(modes, "modes")
    f_lo, f_hi = real_pair(f_range, "f_range")
    if not 0.0 < f_lo < f_hi:
        raise ValueError(f"f_range must be (low, high) Hz with 0 < low < high, got {f_range}")
    if not f_lo <= m_lo <= m_hi <= f_hi:
        raise ValueError(f"modes must be (low, high) Hz inside f_range {f_range} with "
                         f"low <= high, got {modes}")
    z_lo, z_hi = real_pair(damping, "damping")
    if not 0.0 < z_lo <= z_hi:
        raise ValueError(f"damping must be (low, high) with 0 < low <= high, got {damping}")

    rng = np.random.default_rng(seed)
    Ty = _mixing(rng, n, n, cond)
    Tu = _mixing(rng, n, n, cond)
    logf = np.linspace(np.log10(m_lo), np.log10(m_hi), n)
    step = logf[1] - logf[0] if n > 1 else 0.0
    logf = logf + rng.uniform(-0.25, 0.25, n) * step
    natural_freq = np.clip(10.0 ** rng.permutation(logf), m_lo, m_hi)
    zeta = rng.uniform(z_lo, z_hi, n)
    gain = np.ones(n)
    gain[rng.integers(n)] = weak
    if grid == "log":
        freq = np.logspace(np.log10(f_lo), np.log10(f_hi), n_freq)
    elif grid == "linear":
        freq = np.linspace(f_lo, f_hi, n_freq)
    else:
        inner = np.sort(rng.uniform(f_lo, f_hi, n_freq - 2))
        freq = np.concatenate([[f_lo], inner, [f_hi]])
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):  # checked below
        s = 2j * np.pi * freq
        wn = 2.0 * np.pi * natural_freq[:, None]
        w_top = 2.0 * np.pi * m_hi
        siso = gain[:, None] * s * wn**2 / (w_top * (s**2 + 2.0 * zeta[:, None] * wn * s
                                                     + wn**2))
        H = np.einsum("im,mf,mj->ijf", Ty, siso, Tu, optimize=True)
    check_plant_finite(H, f"f_range={f_range}, modes={modes}, weak={weak}, damping={damping}")
    noise_std = 0.0
    if noise > 0.0:
        noise_std = noise * float(np.mean(np.abs(H)))
        E = rng.standard_normal(H.shape) + 1j * rng.standard_normal(H.shape)
        E *= noise_std / np.sqrt(2.0)
        H += E
        del E
    for a in (Ty, Tu, siso, natural_freq, zeta):
        a.setflags(write=False)
    return PlantedSystem(frf=FRF(freq, H), Ty=Ty, Tu=Tu, siso=siso, natural_freq=natural_freq,
                         damping=zeta, noise_std=noise_std, seed=seed)
