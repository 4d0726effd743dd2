"""Adversarial checks of the interaction measures and the FRF type: known answers, float64
edges, memory layouts, and the defects found by the interaction correctness pass (each
test named after the defect fails on the code before its fix)."""

from __future__ import annotations

import copy
import pickle
import warnings

import numpy as np
import pytest

from frfdecouple import (
    FRF,
    block_interaction_bound,
    gershgorin_ratio,
    interaction_bound,
    interaction_summary,
    offblock_energy,
    offdiagonal_energy,
    rga,
    rga_number,
)
from frfdecouple._linalg import perron_root
from frfdecouple.interaction import MEASURES, criterion_band_stats, criterion_values


def one(G, f=None) -> FRF:
    """An FRF of one or more frequencies from a matrix ``(n, m)`` or a stack ``(n, m, k)``."""
    G = np.asarray(G, dtype=complex)
    if G.ndim == 2:
        G = G[:, :, None]
    return FRF(np.arange(1.0, G.shape[2] + 1) if f is None else f, G)


def random_plant(n: int, n_freq: int, seed: int, m: int | None = None) -> np.ndarray:
    rng = np.random.default_rng(seed)
    m = n if m is None else m
    H = rng.standard_normal((n, m, n_freq)) + 1j * rng.standard_normal((n, m, n_freq))
    H[np.arange(min(n, m)), np.arange(min(n, m))] += 3.0
    return H


@pytest.fixture
def no_runtime_warning():
    """Every numpy RuntimeWarning an error (the measures promise none leaks)."""
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        yield


# -- known answers ---------------------------------------------------------------------------
def test_2x2_closed_forms():
    H = random_plant(2, 40, seed=1)
    k = H[0, 1] * H[1, 0] / (H[0, 0] * H[1, 1])
    L = rga(one(H))
    np.testing.assert_allclose(L[0, 0], 1.0 / (1.0 - k), rtol=1e-12)
    np.testing.assert_allclose(L[0, 1], -k / (1.0 - k), rtol=1e-12)
    np.testing.assert_allclose(interaction_bound(one(H)), np.sqrt(np.abs(k)), rtol=1e-14)


@pytest.mark.parametrize("n", [3, 4, 5, 7])
def test_cyclic_interaction_has_the_geometric_mean_root(n):
    # G = I + diag(c) P (P a cyclic permutation): |E| is a weighted n-cycle, periodic with
    # eigenvalues rho e^(2 pi i k / n), rho = (prod c)^(1/n)
    rng = np.random.default_rng(n)
    c = rng.uniform(0.1, 5.0, (n, 30))
    P = np.roll(np.eye(n), 1, axis=1)
    H = np.eye(n)[:, :, None] + P[:, :, None] * c[:, None, :]
    expect = np.exp(np.mean(np.log(c), axis=0))
    np.testing.assert_allclose(interaction_bound(one(H)), expect, rtol=1e-11)


def test_triangular_and_diagonal_plants():
    H = np.triu(random_plant(5, 20, seed=2).transpose(2, 0, 1)).transpose(1, 2, 0)
    assert np.array_equal(interaction_bound(one(H)), np.zeros(20))
    np.testing.assert_allclose(rga_number(one(H)), 0.0, atol=1e-13)
    D = np.eye(4)[:, :, None] * np.arange(1.0, 4.0)
    frf = one(D)
    for values in (interaction_bound(frf), rga_number(frf), offdiagonal_energy(frf),
                   gershgorin_ratio(frf), gershgorin_ratio(frf, "column")):
        assert np.array_equal(values, np.zeros_like(values))


def test_relabelling_channels_permutes_every_measure():
    H = random_plant(5, 12, seed=3)
    p = np.array([3, 0, 4, 1, 2])
    a, b = one(H), one(H[p][:, p])
    np.testing.assert_allclose(interaction_bound(b), interaction_bound(a), rtol=1e-12)
    np.testing.assert_allclose(rga(b), rga(a)[p][:, p], rtol=1e-11, atol=1e-13)
    np.testing.assert_allclose(gershgorin_ratio(b), gershgorin_ratio(a)[p], rtol=1e-13)
    np.testing.assert_allclose(offdiagonal_energy(b), offdiagonal_energy(a), rtol=1e-13)


@pytest.mark.parametrize("spread", [1e3, 1e60, 1e140])
def test_diagonal_scalings_leave_rga_and_rho_unchanged(spread):
    H = random_plant(4, 10, seed=4)
    rng = np.random.default_rng(5)
    d1 = spread ** np.linspace(-1, 1, 4) * np.exp(1j * rng.uniform(0, 6, 4))
    d2 = spread ** rng.permutation(np.linspace(-1, 1, 4))
    S = d1[:, None, None] * H * d2[None, :, None]
    np.testing.assert_allclose(interaction_bound(one(S)), interaction_bound(one(H)), rtol=1e-12)
    np.testing.assert_allclose(rga(one(S)), rga(one(H)), rtol=1e-10, atol=1e-12)


def test_non_square_rga_sums_over_the_longer_dimension():
    W = random_plant(2, 6, seed=6, m=4)  # wide
    L = rga(one(W))
    np.testing.assert_allclose(L.sum(axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(rga(one(W.transpose(1, 0, 2))).sum(axis=0), 1.0, atol=1e-12)


def test_singular_plant_rga_is_nan_with_a_warning():
    with pytest.warns(UserWarning, match="singular at 1 frequency"):
        L = rga(one(np.stack([[[1.0, 2.0], [2.0, 4.0]], np.eye(2)], axis=2)))
    assert np.isnan(L[:, :, 0]).all() and np.array_equal(L[:, :, 1], np.eye(2))


def test_perron_root_matches_eigvals_on_adversarial_stacks():
    rng = np.random.default_rng(7)
    n = 5
    sparse = rng.random((300, n, n)) * (rng.random((300, n, n)) < 0.3)  # often reducible
    bip = np.zeros((50, 6, 6))  # period 2
    bip[:, :3, 3:], bip[:, 3:, :3] = rng.random((50, 3, 3)), rng.random((50, 3, 3))
    jordan = np.tile(np.eye(4) + np.eye(4, k=1), (20, 1, 1))  # defective, rho = 1
    near = np.zeros((20, 4, 4))  # two blocks with Perron roots 1e-9 apart, coupled one way
    near[:, :2, :2] = [[0, 1], [1, 0]]
    near[:, 2:, 2:] = [[0, 1 + 1e-9], [1, 0]]
    near[:, 0, 2] = 1.0
    for A in (sparse, bip, jordan, near):
        ref = np.max(np.abs(np.linalg.eigvals(A)), axis=-1)
        got = perron_root(A)
        # the Collatz-Wielandt tolerance (PERRON_RTOL / 2 of the root), plus eigvals' own
        # rounding on the defective matrices (eps^(1/4) for a 4x4 Jordan block)
        tol = 1e-3 if A is jordan else 1e-11
        np.testing.assert_allclose(got, ref, rtol=tol, atol=1e-300)
        assert np.array_equal(perron_root(A[::-1])[::-1], got)  # no coupling in the stack


# -- defects: memory layout --------------------------------------------------------------------
@pytest.mark.parametrize("layout", ["fortran", "frequency_first"])
def test_offdiagonal_energy_does_not_depend_on_the_memory_layout(layout):
    # was: an FRF built from a Fortran-ordered or frequency-first H summed |G_ij|^2 over
    # (out, in) in another order, so the energy (and its summary statistics, and the
    # criterion "offdiagonal_energy") differed from the C-ordered copy in the last bits
    H = random_plant(4, 300, seed=8)
    arr = (np.asfortranarray(H) if layout == "fortran"
           else np.ascontiguousarray(np.moveaxis(H, 2, 0)).transpose(1, 2, 0))
    a, c = FRF(np.arange(1.0, 301), arr), FRF(np.arange(1.0, 301), H)
    assert not a.H.flags.c_contiguous
    assert np.array_equal(offdiagonal_energy(a), offdiagonal_energy(c))
    assert np.array_equal(criterion_values(a, "offdiagonal_energy"),
                          criterion_values(c, "offdiagonal_energy"))
    assert dict(interaction_summary(a).stats) == dict(interaction_summary(c).stats)
    for key in MEASURES:
        assert np.array_equal(criterion_values(a, key), criterion_values(c, key),
                              equal_nan=True)


# -- defects: RGA near the float64 limits ------------------------------------------------------
@pytest.mark.parametrize("scale", [1e-308, 1e-310, 1e-320])
def test_rga_of_a_tiny_regular_plant_is_its_rga(scale, no_runtime_warning):
    # was: NaN without a warning at 1e-310 (the inverse overflowed), wrong digits at 1e-308
    # (a relative gain of -2.5e-309 for -1/3)
    A = np.array([[1.0, 0.5, 0.0], [0.5, 1.0, 0.0], [0.0, 0.0, 1.0]])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        L = rga(one(np.stack([scale * A, A], axis=2)))
    expect = np.array([[4 / 3, -1 / 3, 0], [-1 / 3, 4 / 3, 0], [0, 0, 1]])
    # subnormal entries carry fewer digits: 1e-320 keeps about four
    np.testing.assert_allclose(L[:, :, 0], expect, atol=1e-3 if scale < 1e-315 else 1e-12)
    assert np.array_equal(L[:, :, 1], rga(one(A))[:, :, 0])  # the ordinary slice keeps its bits
    np.testing.assert_allclose(rga_number(one(scale * A)), 4 / 3, rtol=1e-3)


def test_rga_of_a_tiny_non_square_plant(no_runtime_warning):
    # was: NaN, with numpy's "overflow encountered in divide" and two more RuntimeWarnings
    W = random_plant(2, 1, seed=9, m=3)
    L = rga(one(1e-310 * W))
    np.testing.assert_allclose(L, rga(one(W)), rtol=1e-9, atol=1e-12)
    assert np.array_equal(rga(one(1e-300 * W)), rga(one(1e-300 * W)))


# -- defects: interaction_bound and its block form at the float64 limits -----------------------
def test_rho_of_2x2_with_a_ratio_below_the_float64_range(no_runtime_warning):
    # |E_01| = 1e-300 / 1e300 = 1e-600 underflows, |E_10| = 1: rho = 1e-300 (was 0)
    G = np.array([[1e-300, 1e-300], [1e-300, 1e300]])
    assert interaction_bound(one(G))[0] == pytest.approx(1e-300, rel=1e-14, abs=0)
    assert interaction_summary(one(G)).stats["interaction_bound"].max == pytest.approx(
        1e-300, rel=1e-14, abs=0)
    # a subnormal ratio: its digits kept (sqrt(1e-310 * 1))
    G = np.array([[1.0, 1e-310], [1.0, 1.0]])
    assert interaction_bound(one(G))[0] == pytest.approx(1e-155, rel=1e-12, abs=0)


def test_block_bound_of_blocks_of_one_equals_rho_for_channels_far_apart(no_runtime_warning):
    # was: inf (one power-of-two unit for the whole stack let the small diagonal entries
    # underflow to a "singular" block) at a 1e100 spread, a relative error of 0.7 from
    # eigvals at 1e150
    H = random_plant(4, 10, seed=10)
    for s in (1e100, 1e150):
        d1 = s ** np.linspace(-1, 1, 4)
        d2 = s ** np.linspace(1, -1, 4)[[2, 0, 3, 1]]
        S = one(d1[:, None, None] * H * d2[None, :, None])
        np.testing.assert_allclose(block_interaction_bound(S, (1, 1, 1, 1)),
                                   interaction_bound(one(H)), rtol=1e-11)


def test_block_bound_of_two_blocks_whose_product_leaves_the_range(no_runtime_warning):
    # was: inf with numpy's "overflow encountered in multiply" (N_01 N_10 = 1e340), and 0
    # for N_01 N_10 = 1e-340; interaction_bound gave 1e170 and 1e-170
    for x, y in ((1e160, 1e-10), (1e-170, 1.0)):
        G = one(np.array([[y, x], [x, y]]))
        assert block_interaction_bound(G, (1, 1))[0] == pytest.approx(
            interaction_bound(G)[0], rel=1e-12, abs=0)


def test_block_bound_keeps_its_bits_on_ordinary_data():
    H = random_plant(5, 30, seed=11)
    frf = one(H)
    from frfdecouple.interaction._blocks import block_norms
    N = block_norms(frf, (2, 1, 2))
    # the norms from one unit for the whole stack, as before the fix (data in range)
    G = np.moveaxis(H, 2, 0) / 4.0  # pow2_unit of this stack
    G11 = G[:, :2, :2]
    ref = np.linalg.norm(G[:, 2:3, :2] @ np.linalg.inv(G11), ord=2, axis=(1, 2))
    assert np.array_equal(N[1, 0], ref)


# -- summary honesty ---------------------------------------------------------------------------
def test_summary_statistics_are_the_per_frequency_measures():
    H = random_plant(4, 400, seed=12)
    H[0, 0, ::37] = 0.0  # zero diagonal: inf
    H[1, 2, 5::41], H[2, 2, 5::41] = 1e300, 1e-300  # overflowing ratio: inf
    frf = one(H, np.linspace(1.0, 50.0, 400))
    band = (3.0, 40.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        s = interaction_summary(frf, band)
        sub = frf.band(*band)
        per = {k: criterion_values(sub, k) for k in MEASURES}
    for key, v in per.items():
        v = v[~np.isnan(v)]
        st = s.stats[key]
        assert st.max == v.max()
        for q, got in ((0.5, st.median), (0.9, st.p90)):
            pos = q * (v.size - 1)
            b = np.sort(v)[int(np.ceil(pos))]  # an inf neighbour gives inf (documented)
            assert got == (b if not np.isfinite(b) else np.quantile(v, q))
    assert s.dominant_fraction == np.mean(per["interaction_bound"] < 1.0)
    assert s.n_freq == sub.n_freq and s.freq_range == (sub.freq[0], sub.freq[-1])
    assert criterion_band_stats(sub, "interaction_bound") == (
        s.stats["interaction_bound"].median, s.stats["interaction_bound"].p90)
    text = s.summary()
    assert f"band 3-40 Hz ({sub.n_freq} frequencies" in text
    assert f"{100 * s.dominant_fraction:.1f}% of the frequencies" in text


# -- FRF -------------------------------------------------------------------------------------
def small_frf() -> FRF:
    return FRF([0.0, 1.0, 2.0, 3.0], np.ones((2, 3, 4), complex), std=np.ones((2, 3, 4)),
               coherence=np.ones((2, 4)))


@pytest.mark.parametrize("how", ["pickle", "deepcopy", "copy"])
def test_frf_copies_stay_read_only(how):
    # was: pickle.loads(pickle.dumps(frf)) and copy.deepcopy(frf) had writeable arrays
    frf = small_frf()
    dup = {"pickle": lambda f: pickle.loads(pickle.dumps(f)), "deepcopy": copy.deepcopy,
           "copy": copy.copy}[how](frf)
    assert dup == frf and type(dup) is FRF
    for arr in (dup.freq, dup.H, dup.std, dup.coherence):
        with pytest.raises(ValueError, match="read-only"):
            arr[(0,) * arr.ndim] = 5.0
    with pytest.raises(AttributeError, match="immutable"):
        dup._H = None


def test_frf_attributes_cannot_be_deleted():
    frf = small_frf()
    with pytest.raises(AttributeError, match="FRF is immutable"):
        del frf._H
    assert frf.H.shape == (2, 3, 4)


def test_frf_names_of_the_wrong_type_are_named():
    H = np.ones((2, 3, 4), complex)
    f = [1.0, 2.0, 3.0, 4.0]
    with pytest.raises(TypeError, match=r"inputs must be a sequence of 3 strings, got 5 \(int\)"):
        FRF(f, H, inputs=5)
    with pytest.raises(TypeError, match="outputs must be a sequence of 2 strings, got the "
                                        "single bytes object b'ab'"):
        FRF(f, H, outputs=b"ab")
    frf = FRF(f, H, inputs=np.array(["a", "b", "c"]))
    assert all(type(name) is str for name in frf.inputs)
    assert "inputs=['a', 'b', 'c']" in repr(frf)


def test_negative_zero_hz_is_zero_hz():
    frf = FRF([-0.0, 1.0], np.ones((1, 1, 2)))
    assert not np.signbit(frf.freq[0]) and "0-1 Hz" in repr(frf)


def test_frf_select_refuses_bad_indices_by_name():
    frf = small_frf()
    with pytest.raises(IndexError, match=r"boolean mask must have one entry per frequency"):
        frf.select(np.array([True, False]))
    with pytest.raises(IndexError, match="position 7 is outside the 4 frequencies"):
        frf.select([0, 7])
    with pytest.raises(TypeError, match="index must be a boolean mask or a 1-D array"):
        frf.select([1.0])
    with pytest.raises(TypeError, match="index must be a boolean mask"):
        frf.select(2)
    with pytest.raises(ValueError, match="freq is empty"):
        frf.select([])
    sub = frf.select([1, 3])
    assert sub.inputs == frf.inputs and sub.std.shape == (2, 3, 2) and not sub.H.flags.writeable
    assert np.array_equal(frf.select([-1]).freq, [3.0])


# -- defects: the Perron root batch --------------------------------------------------------
def test_perron_root_of_entries_spanning_the_float64_range():
    # was 0: scaled by its largest entry 1e300, the entry 1e-200 underflowed, and the 3-cycle
    # 1e200 * 1e-300 * 1e300 (rho = 1e200^(1/3)) with it
    A = np.array([[0.0, 1e200, 0.0], [1e-200, 0.0, 1e-300], [1e300, 0.0, 0.0]])
    got = perron_root(np.stack([A, np.ones((3, 3)), A.T]))
    np.testing.assert_allclose(got, [1e200 ** (1 / 3), 3.0, 1e200 ** (1 / 3)], rtol=1e-12)
    assert perron_root(np.ones((3, 3)))[()] == got[1]  # the ordinary matrix keeps its bits
    # 2x2 with a diagonal: lambda^2 - 3 lambda - 1 = 0 (b c = 1 lost below the range)
    B = np.array([[3.0, 1e200], [1e-200, 0.0]])
    assert perron_root(B)[()] == pytest.approx((3 + np.sqrt(13)) / 2, rel=1e-14)


def test_perron_root_arguments_at_their_edges():
    with pytest.raises(ValueError, match=r"A must hold matrices of at least 1 x 1, got shape "
                                         r"\(3, 0, 0\)"):
        perron_root(np.zeros((3, 0, 0)))
    # a numpy float32 tolerance is a number in (0, 1) (was refused)
    assert perron_root(np.eye(3), rtol=np.float32(1e-6))[()] == 1.0
    with pytest.raises(ValueError, match="rtol must be a number in"):
        perron_root(np.eye(3), rtol=True)


def test_band_between_two_frequencies_is_named():
    frf = FRF([1.0, 2.0, 3.0], np.ones((2, 2, 3)))
    with pytest.raises(ValueError, match=r"band \(1.2, 1.8\) Hz holds no frequency of the data: "
                                         r"it lies between 1 Hz and 2 Hz; widen the band"):
        interaction_summary(frf, (1.2, 1.8))


# -- defects: sums and units of the Gershgorin and energy ratios -------------------------------
def test_gershgorin_ratio_whose_sum_overflows(no_runtime_warning):
    # was inf with numpy's "overflow encountered in reduce": 1e308 + 1e308 over 1e308 is 2
    G = one(np.full((3, 3), 1e308))
    assert np.array_equal(gershgorin_ratio(G), np.full((3, 1), 2.0))
    assert np.array_equal(gershgorin_ratio(G, "column"), np.full((3, 1), 2.0))
    # a ratio that does overflow stays inf: (1e308 + 1e308) / 1e-300
    G = one(np.array([[1e308, 1e308, 1e308], [1e308, 1e308, 1e308], [1.0, 1.0, 1e-300]]))
    np.testing.assert_allclose(gershgorin_ratio(G)[:, 0], [2.0, 2.0, 2e300], rtol=1e-15)
    assert np.array_equal(gershgorin_ratio(G, "column")[:, 0], [1.0, 1.0, np.inf])


@pytest.mark.parametrize("low", [1e-158, 1e-200])
def test_energy_ratios_of_a_frequency_far_below_the_others(low):
    # was: one power-of-two unit for the whole grid; a frequency 1e-158 below the largest
    # had subnormal squares (offdiagonal_energy off by 5e-8, offblock_energy by 5e-7) and
    # at 1e-200 offblock_energy was inf
    A = np.array([[2.0, 1.0, 0.5], [0.3, 1.0, 0.2], [0.1, 0.4, 3.0]])
    H = one(np.stack([low * A, A, 1e100 * A], axis=2))
    ref = one(A)
    np.testing.assert_allclose(offdiagonal_energy(H), offdiagonal_energy(ref)[0], rtol=1e-15)
    np.testing.assert_allclose(offblock_energy(H, (2, 1)), offblock_energy(ref, (2, 1))[0],
                               rtol=1e-15)


def test_criterion_values_of_an_array_is_a_type_error():
    # was AttributeError: 'numpy.ndarray' object has no attribute 'n_out'
    with pytest.raises(TypeError, match="frf must be an FRF"):
        criterion_values(np.ones((2, 2, 3)), "interaction_bound")
    with pytest.raises(TypeError, match="frf must be an FRF"):
        criterion_band_stats(np.ones((2, 2, 3)), "interaction_bound")


def test_perron_roots_do_not_depend_on_the_rest_of_the_stack():
    # was: a Noda solve that met one exactly singular s I - A sent the whole Noda stack to
    # the power step, so a root's last digits depended on the other matrices (1486 of 2700
    # sparse matrices differed from their root alone), and the 90th percentile of rho(|E|)
    # in interaction_summary differed by 4e-13 from the one of interaction_bound
    rng = np.random.default_rng(2)
    A = rng.random((120, 4, 4)) * (rng.random((120, 4, 4)) < 0.35)
    r = perron_root(A)
    assert np.array_equal(r, [perron_root(a)[()] for a in A])
    H = (rng.random((3, 3, 600)) < 0.3) * rng.standard_normal((3, 3, 600)) + np.eye(3)[:, :, None]
    frf = one(H)
    rho = interaction_bound(frf)
    st = interaction_summary(frf).stats["interaction_bound"]
    v = np.sort(rho)
    pos = 0.9 * 599
    lo = int(pos)
    assert st.p90 == v[lo] + (v[lo + 1] - v[lo]) * (pos - lo)
    assert st.median == np.median(rho) and st.max == rho.max()
