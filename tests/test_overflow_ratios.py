"""Finite plants whose ratio ``|G_ij| / |G_jj|`` overflows float64 at some frequencies.

The interaction matrix ``|E|`` has no finite entry to take there, and the convention of a
zero diagonal element holds: ``rho(|E|) = inf`` at those frequencies, on every path that
computes it or its statistics (the exact roots of :func:`interaction_bound`, the closed forms
of 2x2 plants, the Collatz-Wielandt bounds of more than 64 frequencies, the shared bounds of
several FRFs, the row pass of large plants and the magnitudes alone), with the values of the
other frequencies unchanged to the bit. Reference: the FRF with those frequencies' data
replaced by the ordinary values they had before the overflow was planted (each frequency's
root depends on its own matrix only), and the direct definition
``max |eig(|E|)|`` (``np.linalg.eigvals``, to ``1e-10`` relative: the roots are computed to
``PERRON_RTOL = 1e-12``).

Also: the block measure (``inf`` there with blocks of size 1), the Gershgorin ratios, the
off-diagonal energy and the RGA on the same inputs (no internal error; the other
frequencies unchanged), frequencies whose ratios are finite but whose diagonal is tiny
enough for the power steps to overflow (their exact roots), and numpy's overflow warnings,
which stay inside the library (every test runs with ``RuntimeWarning`` as an error).
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import frfdecouple as fd
from frfdecouple import DecouplingWarning, MeasureStats
from frfdecouple.decoupling._result import offdiagonal_ratio
from frfdecouple.interaction import _measures as M
from frfdecouple.interaction import criterion_band_stats, criterion_values

SIZES = (2, 3, 5)
LENGTHS = (10, 100, 3000)


def _plant(n: int, N: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.standard_normal((n, n, N)) + 1j * rng.standard_normal((n, n, N))


def _overflow(H: np.ndarray, freqs: list[int], kind: str = "big") -> np.ndarray:
    """A copy of ``H`` whose ratio ``|G_10| / |G_00|`` (``kind="big"``: ``1e300 / 1e-300``;
    ``"tiny"``: ``1 / 1e-310``, a subnormal diagonal entry) overflows at ``freqs``;
    ``"zero"``: as ``"big"`` with ``G_01 = 0``, so that the 2x2 closed form meets ``inf * 0``.
    Every other entry keeps its value."""
    G = H.copy()
    for f in freqs:
        if kind == "tiny":
            G[0, 0, f], G[1, 0, f] = 1e-310, 1.0
        else:
            G[0, 0, f], G[1, 0, f] = 1e-300, 1e300
            if kind == "zero":
                G[0, 1, f] = 0.0
    return G


def _frf(H: np.ndarray) -> fd.FRF:
    return fd.FRF(np.linspace(1.0, 100.0, H.shape[2]), H)


def _freqs(N: int, several: bool) -> list[int]:
    return sorted({0, 3, N // 2, N - 1}) if several else [3]


def _direct(H: np.ndarray) -> np.ndarray:
    """``rho(|E|)`` by its definition, one frequency at a time (``inf`` at a zero diagonal
    element or an overflowing ratio)."""
    out = np.empty(H.shape[2])
    for f in range(H.shape[2]):
        a = np.abs(H[:, :, f])
        d = np.diag(a).copy()
        if np.any(d == 0):
            out[f] = np.inf
            continue
        with np.errstate(over="ignore"):
            E = a / d[None, :]
        np.fill_diagonal(E, 0.0)
        out[f] = np.inf if not np.isfinite(E).all() else np.max(np.abs(np.linalg.eigvals(E)))
    return out


def _quiet_bound(frf: fd.FRF) -> np.ndarray:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DecouplingWarning)
        return fd.interaction_bound(frf)


def _same_stats(got: MeasureStats, want: MeasureStats, tail: bool = True) -> None:
    """The same statistics to the bit (``tail=False``: the median and 90th percentile)."""
    assert got.median == want.median and got.p90 == want.p90
    if tail:
        assert got.max == want.max


def _largest_ratio(H: np.ndarray) -> float:
    """:func:`offdiagonal_ratio` (the function the cached ratio stands for), its overflow
    warning silenced (it is inf where the ratio overflows)."""
    with np.errstate(over="ignore"):
        return offdiagonal_ratio(H)


@pytest.fixture(autouse=True)
def _no_runtime_warnings():
    """numpy's overflow and invalid-value warnings stay inside the library."""
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        yield


# -- rho(|E|) per frequency ------------------------------------------------------------
@pytest.mark.parametrize("several", [False, True])
@pytest.mark.parametrize("N", LENGTHS)
@pytest.mark.parametrize("n", SIZES)
def test_interaction_bound_is_inf_exactly_where_a_ratio_overflows(n, N, several) -> None:
    H = _plant(n, N, seed=10 * n + N)
    at = _freqs(N, several)
    frf = _frf(_overflow(H, at))
    with pytest.warns(DecouplingWarning, match="overflows float64"):
        rho = fd.interaction_bound(frf)
    other = np.setdiff1d(np.arange(N), at)
    assert np.all(rho[at] == np.inf)
    assert np.all(np.isfinite(rho[other]))
    assert np.array_equal(rho[other], fd.interaction_bound(_frf(H))[other])
    np.testing.assert_allclose(rho[other], _direct(H)[other], rtol=1e-10)
    assert np.array_equal(criterion_values(frf, "interaction_bound"), rho)


@pytest.mark.parametrize("kind", ["tiny", "zero"])
@pytest.mark.parametrize("N", LENGTHS)
@pytest.mark.parametrize("n", SIZES)
def test_other_overflow_patterns_give_inf(n, N, kind) -> None:
    H = _plant(n, N, seed=7 * n + N)
    at = _freqs(N, True)
    frf = _frf(_overflow(H, at, kind))
    rho = _quiet_bound(frf)
    assert np.all(rho[at] == np.inf)
    other = np.setdiff1d(np.arange(N), at)
    assert np.array_equal(rho[other], fd.interaction_bound(_frf(H))[other])
    stats, frac, _ = M._rho_stats_ratio(frf)
    _same_stats(stats, MeasureStats.of(rho))
    assert frac == np.mean(rho < 1.0)


def test_no_overflow_warning_for_zero_diagonals_alone() -> None:
    H = _plant(3, 100, seed=1)
    H[1, 1, 5] = 0.0
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", DecouplingWarning)
        fd.interaction_bound(_frf(H))
        fd.interaction_summary(_frf(H))
    texts = [str(w.message) for w in caught]
    assert texts and all("is zero" in t for t in texts)


# -- statistics --------------------------------------------------------------------------
@pytest.mark.parametrize("several", [False, True])
@pytest.mark.parametrize("N", LENGTHS)
@pytest.mark.parametrize("n", SIZES)
def test_summary_statistics_are_those_of_the_values(n, N, several) -> None:
    at = _freqs(N, several)
    frf = _frf(_overflow(_plant(n, N, seed=3 * n + N), at))
    rho = _quiet_bound(frf)
    with pytest.warns(DecouplingWarning, match="interaction_summary: .* overflows float64"):
        s = fd.interaction_summary(frf)
    _same_stats(s.stats["interaction_bound"], MeasureStats.of(rho))
    assert s.stats["interaction_bound"].max == np.inf
    assert s.dominant_fraction == np.mean(rho < 1.0)
    # the other measures are read from their own per-frequency values, without an error
    row = np.max(fd.gershgorin_ratio(frf, "row"), axis=0)
    assert s.stats["gershgorin_row"] == MeasureStats.of(row)
    assert s.stats["offdiagonal_energy"] == MeasureStats.of(fd.offdiagonal_energy(frf))
    # a band that holds only part of the grid
    band = (10.0, 90.0)
    mask = frf.band_mask(*band)
    sb = fd.interaction_summary(frf, band=band, _quiet=True)
    _same_stats(sb.stats["interaction_bound"], MeasureStats.of(rho[mask]))
    assert sb.dominant_fraction == np.mean(rho[mask] < 1.0)


@pytest.mark.parametrize("several", [False, True])
@pytest.mark.parametrize("N", LENGTHS)
@pytest.mark.parametrize("n", SIZES)
def test_rho_stats_paths(n, N, several) -> None:
    at = _freqs(N, several)
    H = _overflow(_plant(n, N, seed=5 * n + N), at)
    frf = _frf(H)
    rho = _quiet_bound(frf)
    want = MeasureStats.of(rho)
    stats, frac = M._rho_stats(frf)
    _same_stats(stats, want)
    assert frac == np.mean(rho < 1.0)
    stats, frac = M._rho_stats(frf, tail=False)
    _same_stats(stats, want, tail=False)
    if n >= 3 and N > 64:  # the bounds: the tail is not computed
        assert np.isnan(stats.max) and np.isnan(frac)
    stats, frac, top = M._rho_stats_ratio(frf, ratio=True)
    _same_stats(stats, want)
    if top is not None:  # computed with the bounds: n >= 3, more than 64 frequencies
        assert top == _largest_ratio(H)
    assert criterion_band_stats(frf, "interaction_bound") == (want.median, want.p90)


@pytest.mark.parametrize("N", [100, 3000])
@pytest.mark.parametrize("n", [3, 5])
def test_largest_ratio_overflowing_too(n, N) -> None:
    """``|G_ij| / max(|G_ii|, |G_jj|)`` overflows only where both diagonal entries are tiny:
    then the cached largest ratio is inf, as :func:`offdiagonal_ratio` finds it."""
    H = _overflow(_plant(n, N, seed=n + N), [3])
    H[1, 1, 3] = 1e-300
    _, _, top = M._rho_stats_ratio(_frf(H), ratio=True)
    assert top == np.inf == _largest_ratio(H)


@pytest.mark.parametrize("N", [100, 3000])
@pytest.mark.parametrize("n", [3, 5])
def test_rows_path_and_magnitudes_alone(n, N, monkeypatch) -> None:
    """The one-row-at-a-time pass of large plants, here on small ones (its threshold
    lowered): the same statistics from the FRF and from its magnitudes alone."""
    monkeypatch.setattr(M, "_ROW_PASS_MIN", 64)
    at = _freqs(N, True)
    H = _overflow(_plant(n, N, seed=11 * n + N), at)
    H[2, 2, N // 3] = 0.0  # a zero diagonal element beside them
    rho = _quiet_bound(_frf(H))
    assert rho[N // 3] == np.inf and np.all(rho[at] == np.inf)
    want = MeasureStats.of(rho)
    stats, frac, top = M._rho_stats_ratio(_frf(H), ratio=True)
    _same_stats(stats, want)
    assert frac == np.mean(rho < 1.0)
    assert top is None  # a zero diagonal element: not computed
    Hn = _overflow(_plant(n, N, seed=11 * n + N), at)
    _, _, top = M._rho_stats_ratio(_frf(Hn), ratio=True)
    assert top == _largest_ratio(Hn)
    assert M._magnitude_rows_usable(H.shape)
    _same_stats(M._rho_stats_magnitudes(np.abs(H)), want, tail=False)


def test_magnitudes_alone_of_a_large_plant() -> None:
    n, N = 16, 4100  # 2^20 entries and more: the row pass without a lowered threshold
    at = [3, 2000, 4099]
    H = _overflow(_plant(n, N, seed=2), at)
    assert M._magnitude_rows_usable(H.shape)
    rho = _quiet_bound(_frf(H))
    assert np.all(rho[at] == np.inf)
    want = MeasureStats.of(rho)
    _same_stats(M._rho_stats_magnitudes(np.abs(H)), want, tail=False)
    stats, frac = M._rho_stats(_frf(H))
    _same_stats(stats, want)
    assert frac == np.mean(rho < 1.0)


@pytest.mark.parametrize(("n", "N", "k"), [(3, 100, 4), (5, 100, 3), (3, 10, 3), (2, 100, 3),
                                           (5, 3000, 3)])
def test_rho_stats_many(n, N, k) -> None:
    """Several FRFs of one size: bounds shared in one stack (small ones) or one at a time
    reusing the previous magnitudes (5 x 5 x 3000), each result the one it gets alone."""
    frfs, rhos = [], []
    for i in range(k):
        at = [] if i == 1 else _freqs(N, several=i % 2 == 0)
        H = _overflow(_plant(n, N, seed=100 * i + n + N), at)
        frfs.append(_frf(H))
        rhos.append(_quiet_bound(frfs[-1]))
    got = M._rho_stats_many(frfs, ratio=[True] * k)
    for frf, rho, (stats, frac, top) in zip(frfs, rhos, got, strict=True):
        _same_stats(stats, MeasureStats.of(rho))
        assert frac == np.mean(rho < 1.0)
        alone = M._rho_stats_ratio(frf, ratio=True)
        assert (stats, frac, top) == alone
        if top is not None:
            assert top == _largest_ratio(np.asarray(frf.H))


def test_decoupling_reports_of_an_overflowing_plant() -> None:
    n, N = 3, 300
    frf = _frf(_overflow(_plant(n, N, seed=4), [3, 200]))
    d = fd.apply(frf, np.eye(n), np.eye(n))
    rho = _quiet_bound(frf)
    for s in (d.diagnostics.interaction_before, d.diagnostics.interaction_after):
        _same_stats(s.stats["interaction_bound"], MeasureStats.of(rho))
    assert d.__dict__["_offdiagonal_ratio"] == _largest_ratio(d.decoupled.H)


# -- diagonal entries so small that 1 / |G_jj| overflows, ratios finite -----------------
@pytest.mark.parametrize("rows", [False, True])
@pytest.mark.parametrize("scale", [1e-280, 1e-306, 1e-310])
@pytest.mark.parametrize(("n", "N"), [(3, 100), (5, 3000), (8, 2000)])
def test_tiny_frequencies_with_finite_ratios(n, N, scale, rows, monkeypatch) -> None:
    """Every seventh frequency scaled by ``scale``: the ratios stay finite (rho is scale
    invariant), but ``1 / |G_jj|`` or the power steps' ``x / |G_jj|`` could overflow: those
    frequencies leave the bounds for the exact roots (``rows``: through the row pass)."""
    if rows:
        monkeypatch.setattr(M, "_ROW_PASS_MIN", 64)
    H = _plant(n, N, seed=n * N)
    H[:, :, ::7] *= scale
    rho = fd.interaction_bound(_frf(H))
    assert np.all(np.isfinite(rho))
    np.testing.assert_allclose(rho, _direct(H), rtol=1e-10)
    stats, frac = M._rho_stats(_frf(H))
    _same_stats(stats, MeasureStats.of(rho))
    assert frac == np.mean(rho < 1.0)


# -- the other measures on the same inputs -----------------------------------------------
@pytest.mark.parametrize("kind", ["big", "tiny"])
@pytest.mark.parametrize("N", [10, 100])
@pytest.mark.parametrize("n", SIZES)
def test_other_measures(n, N, kind) -> None:
    H = _plant(n, N, seed=n + 3 * N)
    at = _freqs(N, True)
    G = _overflow(H, at, kind)
    frf, ref = _frf(G), _frf(H)
    other = np.setdiff1d(np.arange(N), at)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DecouplingWarning)
        for axis in ("row", "column"):
            g = fd.gershgorin_ratio(frf, axis)
            assert np.array_equal(g[:, other], fd.gershgorin_ratio(ref, axis)[:, other])
        # column 0 holds the overflowing ratio |G_10| / |G_00|
        assert np.all(fd.gershgorin_ratio(frf, "column")[0, at] == np.inf)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", DecouplingWarning)
            e = fd.offdiagonal_energy(frf)
        assert not caught  # no diagonal is zero: no "every diagonal element is zero"
        assert np.array_equal(e[other], fd.offdiagonal_energy(ref)[other])
        if kind == "big":  # 1e300 over a diagonal of about 1
            assert np.all((e[at] > 1e299) & (e[at] < np.inf))
        else:  # 1 over a diagonal of about 1 (the other entries): finite
            assert np.all(np.isfinite(e[at]))
        r = fd.rga(frf)
        assert np.array_equal(r[:, :, other], fd.rga(ref)[:, :, other], equal_nan=True)
        rn = fd.rga_number(frf)
        assert np.array_equal(rn[other], fd.rga_number(ref)[other], equal_nan=True)
    blocks = (1,) * n
    b = fd.block_interaction_bound(frf, blocks)
    assert np.all(b[at] == np.inf)
    # the block norms scale the whole stack by one power of two: exact, the same bits
    assert np.array_equal(b[other], fd.block_interaction_bound(ref, blocks)[other])
    np.testing.assert_allclose(b, _quiet_bound(frf), rtol=1e-10)
    if n >= 3:
        b2 = fd.block_interaction_bound(frf, (2,) + (1,) * (n - 2))
        # "big": the first 2x2 block [[1e-300, g01], [1e300, g11]] has condition about 1e300
        # but is regular (its determinant about -1e300 g01), as it is once its rows are
        # balanced: its block norms are finite (they read inf before session 15), the
        # definition's values; "tiny": well conditioned (1e-310 beside entries of about 1)
        assert np.all(np.isfinite(b2[at]))
        np.testing.assert_allclose(b2[at], [_block_bound_2(G[:, :, f]) for f in at],
                                   rtol=1e-8)
        ref2 = fd.block_interaction_bound(ref, (2,) + (1,) * (n - 2))
        assert np.array_equal(b2[other], ref2[other])


def test_block_norm_overflow_without_a_singular_block() -> None:
    """A 1x1 diagonal block small enough for its inverse to overflow, not singular by the
    singular-value test: the block norm is inf (the SVD of an inf product is not taken).
    Within a 2x2 block ``[[1e-10, g01], [1e300, g11]]``, regular, the ratio stays inside
    the block: the block norms are the definition's, finite (inf before session 15)."""
    H = _plant(3, 10, seed=0)
    H[0, 0, 3], H[1, 0, 3] = 1e-10, 1e300
    b = fd.block_interaction_bound(_frf(H), (1, 1, 1))
    assert b[3] == np.inf and np.all(np.isfinite(np.delete(b, 3)))
    b = fd.block_interaction_bound(_frf(H), (2, 1))
    assert np.all(np.isfinite(b))
    np.testing.assert_allclose(b[3], _block_bound_2(H[:, :, 3]), rtol=1e-8)


def _block_bound_2(G: np.ndarray) -> float:
    """The block interaction of one frequency's ``G`` for blocks ``(2, 1, ..., 1)`` by the
    definition: ``N_ij = ||G_ij G_jj^-1||_2``, the first block's inverse by the 2x2 closed
    form (its determinant formed without cancellation for the plants here), and the
    spectral radius of ``N``."""
    n = G.shape[0]
    sl = [slice(0, 2)] + [slice(k, k + 1) for k in range(2, n)]
    a, b, c, d = G[0, 0], G[0, 1], G[1, 0], G[1, 1]
    invs = [np.array([[d, -b], [-c, a]]) / (a * d - b * c)]
    invs += [np.array([[1.0 / G[k, k]]]) for k in range(2, n)]
    m = len(sl)
    N = np.zeros((m, m))
    for i in range(m):
        for j in range(m):
            if i != j:
                N[i, j] = np.linalg.norm(G[sl[i], sl[j]] @ invs[j], 2)
    return float(np.max(np.abs(np.linalg.eigvals(N))))


def test_offdiagonal_energy_of_frequencies_far_below_the_largest_entry() -> None:
    """One huge entry used to let every other frequency's squares underflow on the
    plant's common unit (inf everywhere); each such frequency now gets its own units."""
    H = _plant(3, 20, seed=9)
    ref = fd.offdiagonal_energy(_frf(H))
    H[0, 1, 5] = 1e300
    H[:, :, 7] *= 1e-250
    e = fd.offdiagonal_energy(_frf(H))
    keep = np.setdiff1d(np.arange(20), [5])
    np.testing.assert_allclose(e[keep], ref[keep], rtol=1e-14)
    assert 1e299 < e[5] < np.inf


# -- ordinary plants: the fast paths against the definition ------------------------------
@pytest.mark.parametrize(("n", "N"), [(2, 50), (3, 10), (3, 100), (5, 3000), (8, 700)])
def test_ordinary_plants_match_the_definition(n, N) -> None:
    H = _plant(n, N, seed=N)
    H *= 10.0 ** np.random.default_rng(n).uniform(-3, 3, (1, 1, N))
    rho = fd.interaction_bound(_frf(H))
    np.testing.assert_allclose(rho, _direct(H), rtol=1e-10)
    stats, frac = M._rho_stats(_frf(H))
    _same_stats(stats, MeasureStats.of(rho))
    assert frac == np.mean(rho < 1.0)


@settings(max_examples=30, deadline=None)
@given(n=st.integers(2, 5), N=st.sampled_from([10, 65, 150, 400]), seed=st.integers(0, 10**6),
       kind=st.sampled_from(["big", "tiny", "zero"]), data=st.data())
def test_overflow_property(n, N, seed, kind, data) -> None:
    at = sorted(data.draw(st.sets(st.integers(0, N - 1), min_size=1, max_size=5)))
    H = _plant(n, N, seed)
    frf = _frf(_overflow(H, at, kind))
    rho = _quiet_bound(frf)
    other = np.setdiff1d(np.arange(N), at)
    assert np.all(rho[at] == np.inf)
    assert np.array_equal(rho[other], fd.interaction_bound(_frf(H))[other])
    stats, frac = M._rho_stats(frf)
    _same_stats(stats, MeasureStats.of(rho))
    assert frac == np.mean(rho < 1.0)


def test_perron_root_unchecked_is_perron_root() -> None:
    from frfdecouple._linalg import perron_root, perron_root_unchecked

    A = np.random.default_rng(0).random((300, 5, 5)) * 10.0 ** np.arange(-150, 150)[:, None, None]
    assert np.array_equal(perron_root_unchecked(A, A.max(axis=(1, 2))), perron_root(A))
    A[7, 1, 2] = np.inf
    with pytest.raises(ValueError, match="internal error: perron_root_unchecked needs finite"):
        perron_root_unchecked(A, A.max(axis=(1, 2)))


def test_nan_bounds_are_left_to_the_exact_roots(monkeypatch) -> None:
    """Were a power step to overflow (``_RHO_STEP_MAX`` raised so that the tiny frequencies
    take the steps), its NaN bounds send those frequencies to the exact roots."""
    monkeypatch.setattr(M, "_RHO_STEP_MAX", 2.0**1023)
    H = _plant(5, 3000, seed=1)
    H[:, :, ::7] *= 1e-306
    rho = fd.interaction_bound(_frf(H))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # numpy's, from the overflowing steps
        stats, frac = M._rho_stats(_frf(H))
    _same_stats(stats, MeasureStats.of(rho))
    assert frac == np.mean(rho < 1.0)


@pytest.mark.parametrize("e", [1e200, 1e-200, 1e300, 1e-300])
def test_two_by_two_root_of_ratios_whose_product_leaves_the_range(e) -> None:
    # |E_01| = |E_10| = e: rho = e exactly, though e * e over- or underflows float64
    G = np.array([[1.0, e], [e, 1.0]], dtype=complex)[:, :, None] * np.ones(4)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # and no numpy overflow / underflow warning
        rho = fd.interaction_bound(fd.FRF([1.0, 2.0, 3.0, 4.0], G))
    np.testing.assert_allclose(rho, e, rtol=4e-16)


def test_two_by_two_root_keeps_the_plain_product_in_range() -> None:
    rng = np.random.default_rng(5)
    a, b = rng.uniform(0, 3, 1000), rng.uniform(0, 3, 1000)
    a[:10] = 0.0
    b[5:15] = np.inf
    got = M._sqrt_product(a, b)
    with np.errstate(invalid="ignore"):
        want = np.sqrt(a * b)
    want[np.isnan(want)] = np.inf
    assert np.array_equal(got, want)  # bit for bit where the product is representable


def test_offdiagonal_ratio_beyond_the_range_is_inf_without_a_warning() -> None:
    G = np.full((3, 3, 4), 1e-300, dtype=complex)
    G[0, 1] = 1e300
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert offdiagonal_ratio(G) == np.inf
        assert offdiagonal_ratio(G[:, :2]) == np.inf  # non-square: the masked path
