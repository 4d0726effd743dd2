"""Generality of the decoupling core on planted systems it was not tuned on.

Every case builds ``H = Ty diag(s(f)) Tu`` from random real ``Ty``, ``Tu`` and
SISO channels (second-order sections and scipy.signal analogue filters), then
checks recovery by factor congruence and by the interaction of the decoupled
plant. Tolerances are stated at each assertion; they are set from the
rounding floor of exact data (double precision), not from what a run gave.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from scipy import signal

from frfdecouple import FRF, DecouplingWarning, apply, cpd, decouple, interaction_bound
from frfdecouple.decoupling._result import offdiagonal_ratio
from frfdecouple.solver._diagnostics import congruence


# -- planted ground truth ------------------------------------------------------
def second_order(f: np.ndarray, fn: float, zeta: float) -> np.ndarray:
    """``wn^2 / (s^2 + 2 zeta wn s + wn^2)`` at ``s = j 2 pi f``."""
    s = 2j * np.pi * f
    w = 2 * np.pi * fn
    return w**2 / (s**2 + 2 * zeta * w * s + w**2)


def scipy_channel(f: np.ndarray, kind: int, fc: float) -> np.ndarray:
    """An analogue filter from scipy.signal (three kinds, different orders)."""
    wc = 2 * np.pi * fc
    if kind == 0:
        b, a = signal.butter(3, wc, analog=True)
    elif kind == 1:
        b, a = signal.cheby1(2, 1.0, wc, analog=True)
    else:
        b, a = signal.bessel(4, wc, analog=True)
    _, h = signal.freqs(b, a, worN=2 * np.pi * f)
    return np.asarray(h)


def planted(n_out: int, n_in: int, r: int, *, n_freq: int = 200, seed: int = 0,
            fmin: float = 1.0, fmax: float = 1e3, scipy_channels: bool = False):
    """``(f, H, Ty, Tu, S)`` with distinct, log-spread channel dynamics."""
    rng = np.random.default_rng(seed)
    Ty = rng.standard_normal((n_out, r))
    Tu = rng.standard_normal((r, n_in))
    f = np.geomspace(fmin, fmax, n_freq)
    fns = np.geomspace(fmin * 3, fmax / 3, r) if r > 1 else np.array([np.sqrt(fmin * fmax)])
    if scipy_channels:
        S = np.stack([scipy_channel(f, m % 3, fn) for m, fn in enumerate(fns)])
    else:
        S = np.stack([second_order(f, fn, 0.05 + 0.1 * m) for m, fn in enumerate(fns)])
    H = np.einsum("im,mf,mj->ijf", Ty, S, Tu)
    return f, H, Ty, Tu, S


def quiet_decouple(frf, *args, **kwargs):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DecouplingWarning)
        return decouple(frf, *args, **kwargs)


def rho_median(d) -> float:
    return float(np.median(interaction_bound(d.decoupled)))


# -- 1. shapes and ranks ----------------------------------------------------------
SHAPES = [(1, 1), (1, 5), (5, 1), (2, 3), (3, 2), (6, 8), (12, 12), (16, 4)]


def _ranks(n_out: int, n_in: int) -> list[int]:
    m = min(n_out, n_in)
    return sorted({1, max(1, m // 2), m})


@pytest.mark.parametrize(
    "n_out, n_in, r", [(o, i, r) for o, i in SHAPES for r in _ranks(o, i)]
)
def test_planted_shapes_and_ranks_recovered(n_out, n_in, r):
    f, H, Ty, Tu, _ = planted(n_out, n_in, r, seed=10 * n_out + n_in + r)
    d = quiet_decouple(FRF(f, H), r)
    assert d.Ty.shape == (n_out, r) and d.Tu.shape == (r, n_in)
    # exact data: factors up to permutation/scale to 1e-10, fit at the rounding floor
    assert 1 - congruence(Ty, d.Ty) <= 1e-10
    assert 1 - congruence(Tu.T, d.Tu.T) <= 1e-10
    assert d.rel_error <= 1e-10
    assert d.decoupled.H.shape == (r, r, f.size)
    if r > 1:
        assert offdiagonal_ratio(d.decoupled.H) <= 1e-8


def test_scipy_signal_channels_recovered():
    f, H, Ty, Tu, _ = planted(4, 5, 4, seed=3, scipy_channels=True)
    d = quiet_decouple(FRF(f, H))
    assert 1 - congruence(Ty, d.Ty) <= 1e-10 and 1 - congruence(Tu.T, d.Tu.T) <= 1e-10
    assert rho_median(d) <= 1e-9


@pytest.mark.parametrize("n_out, n_in", [(2, 2), (3, 5), (4, 1)])
def test_rank_above_min_dims_is_refused(n_out, n_in):
    f, H, *_ = planted(n_out, n_in, min(n_out, n_in), seed=1)
    m = min(n_out, n_in)
    with pytest.raises(ValueError, match=rf"rank must be <= {m} = min\(n_out, n_in\)"):
        decouple(FRF(f, H), m + 1)


def test_cpd_allows_rank_above_min_dims():
    # the generic CPD may use more terms than a mode's size (no left inverse needed there)
    f, H, *_ = planted(2, 2, 2, seed=1)
    X = np.concatenate([H.real, H.imag], axis=2)
    res = cpd(X, 3)
    assert res.factors[0].shape == (2, 3) and res.rel_error <= 1e-10


@pytest.mark.parametrize("n_out, n_in, r", [(3, 3, 4), (2, 4, 3), (4, 2, 3)])
def test_apply_refuses_more_channels_than_a_side_can_invert(n_out, n_in, r):
    # r > min(n_out, n_in): pinv(Ty) is not a left inverse of Ty (or pinv(Tu) not a right
    # inverse of Tu), so the r x r "decoupled plant" cannot be diagonal: refuse, clearly
    f, H, *_ = planted(n_out, n_in, min(n_out, n_in), seed=2)
    rng = np.random.default_rng(0)
    with pytest.raises(ValueError, match=r"r = \d+ channels.*min\(n_out, n_in\)"):
        apply(FRF(f, H), rng.standard_normal((n_out, r)), rng.standard_normal((r, n_in)))


def test_apply_at_min_dims_is_accepted():
    f, H, Ty, Tu, _ = planted(2, 4, 2, seed=2)
    d = apply(FRF(f, H), Ty, Tu)
    assert d.rank == 2 and d.rel_error <= 1e-12


# -- small n_freq ---------------------------------------------------------------------
def test_one_frequency_is_refused():
    f, H, *_ = planted(2, 2, 2, n_freq=1)
    with pytest.raises(ValueError, match="the FRF has 1 frequencies; a rank-2 fit needs at "
                                         "least 2"):
        decouple(FRF(f, H))
    with pytest.raises(ValueError, match="a rank-1 fit needs at least 2"):
        decouple(FRF(f, H[:1, :1]))


def test_fewer_frequencies_than_rank_is_refused():
    f, H, *_ = planted(4, 4, 4, n_freq=3)
    with pytest.raises(ValueError, match="the FRF has 3 frequencies; a rank-4 fit needs at "
                                         "least 4"):
        decouple(FRF(f, H))


@pytest.mark.parametrize("r", [2, 3])
def test_as_many_frequencies_as_rank_recovers(r):
    # 2 n_freq real slices for r terms: Kruskal's condition holds generically
    f, H, Ty, Tu, _ = planted(r, r, r, n_freq=r, seed=5)
    d = quiet_decouple(FRF(f, H))
    assert 1 - congruence(Ty, d.Ty) <= 1e-10 and 1 - congruence(Tu.T, d.Tu.T) <= 1e-10


def test_weighting_leaving_too_few_frequencies_is_refused():
    # a weighting that is zero at all but one frequency leaves one complex slice: a
    # rank-3 fit is then not determined, exactly as for a one-frequency FRF
    f, H, *_ = planted(3, 3, 3, n_freq=50, seed=4)
    only_last = lambda fr: (fr >= f[-1]).astype(float)  # noqa: E731
    with pytest.raises(ValueError, match="non-zero weight at 1 of the 50 frequencies"):
        decouple(FRF(f, H), weighting=only_last)


def test_integrator_on_a_two_point_grid_with_zero_hz_is_refused():
    f = np.array([0.0, 10.0])
    H = np.ones((1, 1, 2), complex)
    with pytest.raises(ValueError, match="non-zero weight at 1 of the 2 frequencies"):
        decouple(FRF(f, H), integrator=1)


def test_entry_weights_leaving_too_few_frequencies_are_refused():
    f, H, *_ = planted(2, 2, 2, n_freq=20, seed=4)
    W = np.zeros(H.shape)
    W[:, :, 7] = 1.0
    with pytest.raises(ValueError, match="non-zero weight at 1 of the 20 frequencies"):
        decouple(FRF(f, H), weights=W)


# -- repeated SISO shapes --------------------------------------------------------------
def test_exactly_proportional_channels_warn():
    f, H, Ty, Tu, S = planted(3, 3, 3, seed=4)
    S = S.copy()
    S[1] = 2.5 * S[0]  # not unique: any mix of channels 1 and 2 fits
    H = np.einsum("im,mf,mj->ijf", Ty, S, Tu)
    with pytest.warns(DecouplingWarning, match="nearly proportional"):
        d = decouple(FRF(f, H))
    assert d.diagnostics.max_channel_cosine > 0.99
    assert d.diagnostics.max_channel_cosine <= 1.0  # a cosine, rounding clipped


def test_complex_multiple_is_not_proportional():
    # s2 = (1 + 1j) s1 is not a real multiple: as stacked real vectors they differ,
    # the real CPD is unique and recovers the factors without a warning
    f, H, Ty, Tu, S = planted(3, 3, 3, seed=4)
    S = S.copy()
    S[1] = (1 + 1j) * S[0]
    H = np.einsum("im,mf,mj->ijf", Ty, S, Tu)
    with warnings.catch_warnings():
        warnings.simplefilter("error", DecouplingWarning)
        d = decouple(FRF(f, H))
    assert 1 - congruence(Ty, d.Ty) <= 1e-10


@pytest.mark.parametrize("p", [1, 2])
def test_proportionality_is_judged_on_the_fitted_weighting(p):
    # an integrator of order p over 1e-3..1e6 Hz: below every resonance all channels
    # are ~ 1/(j w)^p, so the unweighted SISO are nearly parallel; the fit removes the
    # integrator, where the channels differ, so there is no ill-posedness to report
    f, H, Ty, Tu, _ = planted(3, 3, 3, n_freq=400, seed=7, fmin=1e-3, fmax=1e6)
    Hp = H / (2j * np.pi * f) ** p
    d0 = quiet_decouple(FRF(f, H))
    with warnings.catch_warnings():
        warnings.simplefilter("error", DecouplingWarning)
        d = decouple(FRF(f, Hp), integrator=p)
    assert d.diagnostics.max_channel_cosine < 0.99
    assert abs(d.diagnostics.max_channel_cosine - d0.diagnostics.max_channel_cosine) <= 1e-9
    assert 1 - congruence(Ty, d.Ty) <= 1e-10 and 1 - congruence(Tu.T, d.Tu.T) <= 1e-10


# -- 2. numerical range ----------------------------------------------------------------
@pytest.mark.parametrize("scale", [1e-9, 1e9])
def test_unit_scaling_gives_the_same_decoupling(scale):
    f, H, *_ = planted(3, 4, 3, seed=5)
    d1 = quiet_decouple(FRF(f, H))
    d2 = quiet_decouple(FRF(f, scale * H))
    # Ty, Tu are scale free: equal to 1e-12 (rounding of the scaled data)
    np.testing.assert_allclose(d2.Ty, d1.Ty, rtol=0, atol=1e-12)
    np.testing.assert_allclose(d2.Tu, d1.Tu, rtol=0, atol=1e-12)
    np.testing.assert_allclose(d2.siso, scale * d1.siso, rtol=1e-10,
                               atol=1e-10 * scale * np.abs(d1.siso).max())
    assert d2.rel_error <= 1e-12


def test_cpd_outside_the_safe_range_solves_the_exactly_rescaled_data():
    # data whose squares under/overflow are solved as X / 2^k (exact): with max|X| = 1 the
    # factors of 2^-1000 X and 2^600 X are those of X, C scaled, bit for bit
    f, H, *_ = planted(3, 3, 3, seed=6)
    X = np.concatenate([H.real, H.imag], axis=2)
    X = X / np.abs(X).max()
    ref = cpd(X, 3)
    for k in (-1000, 600):
        res = cpd(2.0**k * X, 3)
        assert np.array_equal(res.factors[0], ref.factors[0])
        assert np.array_equal(res.factors[1], ref.factors[1])
        assert np.array_equal(res.factors[2], 2.0**k * ref.factors[2])
        assert res.rel_error == ref.rel_error


@pytest.mark.parametrize("scale", [1e-300, 1e-160, 1e150, 1e300])
def test_extreme_units_neither_crash_nor_lose_the_fit(scale):
    # squares of such data under/overflow double precision; the result must not
    f, H, Ty, Tu, _ = planted(3, 3, 3, seed=5)
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)  # no overflow / invalid on the way
        d = quiet_decouple(FRF(f, scale * H))
    assert 1 - congruence(Ty, d.Ty) <= 1e-10 and 1 - congruence(Tu.T, d.Tu.T) <= 1e-10
    # the relative error is measured, not lost to underflow (0) or overflow (nan/inf)
    assert 0 < d.rel_error <= 1e-12
    assert np.all(np.isfinite(d.siso)) and np.all(np.isfinite(d.decoupled.H))


def _channel_scaled(n: int, seed: int, side: str, span: float):
    f, H, Ty, Tu, _ = planted(n, n, n, seed=seed)
    sy = np.geomspace(1 / np.sqrt(span), np.sqrt(span), n) if side != "u" else np.ones(n)
    su = np.geomspace(1 / np.sqrt(span), np.sqrt(span), n) if side != "y" else np.ones(n)
    if side == "both":
        su = su[::-1]
    H2 = sy[:, None, None] * H * su[None, :, None]
    return f, H2, Ty, Tu, sy, su


@pytest.mark.parametrize("n, seed, side", [
    (2, 6, "y"), (2, 11, "y"), (3, 12, "y"), (4, 6, "y"), (4, 12, "u"), (3, 6, "u"),
    (4, 6, "both"), (6, 12, "both"),
])
def test_channel_scalings_spanning_1e6_give_the_same_decoupling(n, seed, side):
    """Sensor / actuator units differing by 1e6 (per side, or 1e6 on each side).

    ``H' = Dy H Du`` is decoupled by ``Dy Ty``, ``Tu Du``: mapped back, the factors
    must match the truth, and the decoupled plant must be as decoupled as the exact
    transforms allow (median rho(|E|) <= 1e-6; the exact factors give ~1e-10 here,
    and the entries span 1e6 to 1e12, so the unweighted fit resolves the smallest
    ones to about eps * 1e12 relative)."""
    f, H2, Ty, Tu, sy, su = _channel_scaled(n, seed, side, 1e6)
    d = quiet_decouple(FRF(f, H2))
    assert 1 - congruence(Ty, d.Ty / sy[:, None]) <= 1e-9
    assert 1 - congruence(Tu.T, (d.Tu / su[None, :]).T) <= 1e-9
    assert rho_median(d) <= 1e-6


@pytest.mark.parametrize("p", [0, 1, 2])
def test_wide_frequency_grid_with_integrators(p):
    # 1e-3 Hz to 1e6 Hz, plant with an integrator of order p removed by integrator=p
    f, H, Ty, Tu, _ = planted(3, 3, 3, n_freq=400, seed=7, fmin=1e-3, fmax=1e6)
    Hp = H / (2j * np.pi * f) ** p
    d = quiet_decouple(FRF(f, Hp), integrator=p)
    assert 1 - congruence(Ty, d.Ty) <= 1e-10 and 1 - congruence(Tu.T, d.Tu.T) <= 1e-10
    # the channels fall by (f / fn)^-2 over 9 decades: rounding of the weakest
    # entries bounds the decoupled off-diagonals (p = 0, 1, 2: 1.2e-9, 6.1e-10, 1.7e-10
    # with numpy's AVX-512 loops on an AMD EPYC, below 1e-9 on AVX2 machines); transforms
    # off by 1e-6 relative give 0.047 here, the raw plant 2.0
    assert rho_median(d) <= 1e-8
    # the integrator is a scalar per frequency: same factors as without it
    d0 = quiet_decouple(FRF(f, H))
    np.testing.assert_allclose(d.Ty, d0.Ty, rtol=0, atol=1e-10)
    np.testing.assert_allclose(d.Tu, d0.Tu, rtol=0, atol=1e-10)


# -- 3. inputs ---------------------------------------------------------------------------
@pytest.fixture(scope="module")
def ref_case():
    f, H, Ty, Tu, _ = planted(3, 3, 3, n_freq=50, seed=8)
    return f, H, quiet_decouple(FRF(f, H))


def test_lists_give_identical_results(ref_case):
    f, H, ref = ref_case
    d = quiet_decouple(FRF(list(f), H.tolist()))
    assert np.array_equal(d.Ty, ref.Ty) and np.array_equal(d.Tu, ref.Tu)


def test_fortran_and_strided_views_give_identical_results(ref_case):
    f, H, ref = ref_case
    big = np.zeros((6, 3, 100), complex)
    big[::2, :, ::2] = H
    for arr in (np.asfortranarray(H), big[::2, :, ::2],
                np.ascontiguousarray(H.transpose(2, 1, 0)).transpose(2, 1, 0)):
        d = quiet_decouple(FRF(f, arr))
        assert np.array_equal(d.Ty, ref.Ty) and np.array_equal(d.Tu, ref.Tu)


def test_single_precision_input_is_promoted(ref_case):
    f, H, ref = ref_case
    f32, H64 = f.astype(np.float32), H.astype(np.complex64)
    frf = FRF(f32, H64)
    assert frf.H.dtype == np.complex128 and frf.freq.dtype == np.float64
    d = quiet_decouple(frf)
    # the same as the float64 fit of the rounded data, bit for bit
    d64 = quiet_decouple(FRF(f32.astype(float), H64.astype(complex)))
    assert np.array_equal(d.Ty, d64.Ty) and np.array_equal(d.Tu, d64.Tu)
    # and within the float32 rounding (~1e-7 relative, amplified by the conditioning) of
    # the float64 data
    np.testing.assert_allclose(d.Ty, ref.Ty, rtol=0, atol=1e-5)


def test_unsorted_and_duplicate_frequencies_are_refused(ref_case):
    f, H, _ = ref_case
    with pytest.raises(ValueError, match="strictly increasing, got decreasing frequencies"):
        FRF(f[::-1], H[:, :, ::-1])
    f2 = f.copy()
    f2[5] = f2[4]
    with pytest.raises(ValueError, match="got duplicate frequencies at indices 4 and 5"):
        FRF(f2, H)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf, complex(np.nan, 0.0)])
def test_non_finite_H_is_refused(ref_case, bad):
    f, H, _ = ref_case
    H = H.copy()
    H[0, 1, 3] = bad
    with pytest.raises(ValueError, match=r"H contains 1 non-finite value\(s\).*\(0, 1, 3\)"):
        FRF(f, H)


def test_band_with_too_few_frequencies_is_refused(ref_case):
    f, H, _ = ref_case
    frf = FRF(f, H)
    with pytest.raises(ValueError, match="contains 1 frequencies; the fit needs at least 3"):
        decouple(frf, band=(f[3] * (1 - 1e-9), f[3] * (1 + 1e-9)))
    with pytest.raises(ValueError, match="contains 2 frequencies; the fit needs at least 3"):
        decouple(frf, band=(f[3], f[4]))
    with pytest.raises(ValueError, match="band must satisfy low < high"):
        decouple(frf, band=(f[3], f[3]))
    with pytest.raises(ValueError, match="contains 1 frequencies; the fit needs at least 2"):
        decouple(frf, 1, band=(f[3] * (1 - 1e-9), f[3] * (1 + 1e-9)))


@pytest.mark.parametrize("shape", [(3, 3), (3, 3, 49), (3, 3, 1), (1, 3, 50), ()])
def test_weights_of_the_wrong_shape_are_refused(ref_case, shape):
    f, H, _ = ref_case
    with pytest.raises(ValueError, match=r"weights must have the shape of H \(3, 3, 50\)"):
        decouple(FRF(f, H), weights=np.ones(shape))


# -- 5. determinism ----------------------------------------------------------------------
@pytest.mark.parametrize("n_out, n_in, r, method", [
    (3, 3, 3, "gn"),     # Gram square-root core
    (12, 12, 3, "gn"),   # randomised compression (seeded sketch)
    (3, 4, 2, "als"),
])
def test_same_seed_is_bit_identical(n_out, n_in, r, method):
    f, H, *_ = planted(n_out, n_in, r, seed=9)
    rng = np.random.default_rng(1)
    H = H + 1e-3 * np.abs(H).max() * (rng.standard_normal(H.shape)
                                      + 1j * rng.standard_normal(H.shape))
    frf = FRF(f, H)
    a = quiet_decouple(frf, r, seed=3, method=method)
    b = quiet_decouple(frf, r, seed=3, method=method)
    assert np.array_equal(a.Ty, b.Ty) and np.array_equal(a.Tu, b.Tu)
    assert np.array_equal(a.siso, b.siso)


@pytest.mark.parametrize("scale", [1e-300, 1e300])
def test_classical_decouplers_in_extreme_units(scale):
    # the ALIGN phase depends only on each row's direction: no overflow of its sums of
    # squares (1e300 gave NaN and "SVD did not converge")
    from frfdecouple import real_approximation, static_decouple, svd_decouple

    rng = np.random.default_rng(4)
    M = rng.standard_normal((3, 3)) + 1j * rng.standard_normal((3, 3))
    np.testing.assert_allclose(real_approximation(scale * M) / scale, real_approximation(M),
                               rtol=1e-14, atol=0)
    f, H, *_ = planted(3, 3, 3, seed=3)
    for fn in (lambda frf: svd_decouple(frf, at=f[50]), lambda frf: static_decouple(frf, at=f[50])):
        d1, d2 = (fn(FRF(f, s * H)) for s in (1.0, scale))
        np.testing.assert_allclose(d2.Ty, d1.Ty, rtol=0, atol=1e-13)
        np.testing.assert_allclose(d2.Tu, d1.Tu, rtol=0, atol=1e-13)
