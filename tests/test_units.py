"""The fit and the search in any units: noisy plants scaled by factors from 1e-30 to 1e30.

Exact planted data (tests/test_generality.py) converge from their algebraic start in any
units; noisy data need Gauss-Newton iterations, whose damping (Levenberg-Marquardt) must not
depend on the units. The optimum of ``c H`` is that of ``H`` with ``siso`` scaled by ``c``,
so the relative error, ``Ty`` and ``Tu`` are the same to what the iteration resolves: its
stopping rule resolves the objective ``f = r^2 ||X||^2 / 2`` (``r`` the relative error) to
``64 eps ||X||^2``, so two converged runs may differ in ``r`` by ``64 eps / r^2`` relative
(1.1e-7 here, and measured at that from 1e-12); the tests allow twice that.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from frfdecouple import FRF, DecouplingWarning, cpd, decouple, robust_decouple
from frfdecouple.examples import planted_system
from frfdecouple.preprocessing import equilibrate
from frfdecouple.solver._diagnostics import congruence
from frfdecouple.solver._gn import DAMPING_START_MAX, DAMPING_START_MIN, _start_damping

PLANT = planted_system(4, 4, 200, noise=1e-3, seed=0)  # noisy: the fit iterates
X0 = np.concatenate([PLANT.frf.H.real, PLANT.frf.H.imag], axis=2)
REF = cpd(X0, 4)
#: Twice the relative difference of two converged runs' errors the stopping rule allows.
ERR_RTOL = 2 * 64 * np.finfo(float).eps / REF.rel_error**2


@pytest.mark.parametrize("scale", [1e-30, 1e-9, 1e-3, 1e3, 1e9, 1e30, 2.0**-300, 2.0**300])
def test_cpd_of_noisy_data_reaches_the_same_optimum_in_any_units(scale):
    res = cpd(scale * X0, 4)
    assert res.converged and res.n_iter >= 1  # before the bounds: 0 iterations from 1e9 up
    # the same optimum: the relative error to ERR_RTOL of itself (unbounded damping left
    # the start's 0.022 against the optimum's 3.6e-4), the factors to a cosine of 1e-9
    assert abs(res.rel_error / REF.rel_error - 1) <= ERR_RTOL
    assert 1 - congruence(REF.factors[0], res.factors[0]) <= 1e-9
    assert 1 - congruence(REF.factors[1], res.factors[1]) <= 1e-9


@pytest.mark.parametrize("scale", [1e-12, 1e9])
def test_decouple_of_noisy_data_is_independent_of_the_units(scale):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DecouplingWarning)
        d0 = decouple(PLANT.frf)
        d = decouple(FRF(PLANT.frf.freq, scale * PLANT.frf.H))
    assert abs(d.rel_error / d0.rel_error - 1) <= ERR_RTOL
    # the factors to a cosine of 1e-9 (an angle of 4.5e-5): the stopping rule resolves the
    # objective, not the factors, whose last digits follow the path (measured: 1.5e-6 apart
    # in their entries from 1e9)
    assert 1 - congruence(d0.Ty, d.Ty) <= 1e-9
    assert 1 - congruence(d0.Tu.T, d.Tu.T) <= 1e-9


def test_the_start_damping_is_the_rule_inside_its_bounds_and_clipped_outside():
    for d in (1e-8, 1e3, 1.0e4, 2.5e5, 6.3e7):  # 1e-14 .. 63 measured: the rule, bit for bit
        assert _start_damping(d) == 1e-6 * d
    assert _start_damping(0.0) == DAMPING_START_MIN
    assert _start_damping(1e-300) == DAMPING_START_MIN
    assert _start_damping(1e30) == DAMPING_START_MAX
    assert _start_damping(float(np.finfo(float).max)) == DAMPING_START_MAX


@pytest.mark.parametrize("scale", [1e-300, 1e-200, 1e200, 1e300])
def test_equilibration_of_data_whose_squares_under_or_overflow(scale):
    H = PLANT.frf.H * scale
    d_out, d_in = equilibrate(H)
    assert np.all(np.isfinite(d_out)) and np.all(np.isfinite(d_in))
    assert np.all(d_out > 0) and np.all(d_in > 0)
    # the equilibrated plant is that of the unscaled data: entries' RMS of magnitude ~1
    Heq = d_out[:, None, None] * H * d_in[None, :, None]
    e_out, e_in = equilibrate(PLANT.frf.H)
    ref = e_out[:, None, None] * PLANT.frf.H * e_in[None, :, None]
    np.testing.assert_allclose(np.abs(Heq), np.abs(ref), rtol=1e-12)


def test_equilibration_keeps_the_bits_of_ordinary_data():
    # the RMS over an exact power of two is the unscaled RMS, bit for bit, while the squares
    # neither under- nor overflow (the previous formula, kept here as the reference)
    rng = np.random.default_rng(3)
    for shape, spread in (((3, 4, 50), 1.0), ((6, 6, 300), 1e6), ((2, 2, 7), 1e-80)):
        H = (rng.standard_normal(shape) + 1j * rng.standard_normal(shape)) * spread
        H *= np.exp(rng.uniform(-20, 20, shape[:2]))[:, :, None]
        n_out, n_in = shape[:2]
        M = np.sqrt(np.mean(np.abs(H) ** 2, axis=2))
        pos = np.argwhere(M > 0)
        D = np.zeros((len(pos), n_out + n_in))
        D[np.arange(len(pos)), pos[:, 0]] = 1.0
        D[np.arange(len(pos)), n_out + pos[:, 1]] = 1.0
        x = np.linalg.pinv(D, rcond=max(D.shape) * np.finfo(float).eps) @ -np.log(M[pos[:, 0],
                                                                                 pos[:, 1]])
        d_out, d_in = equilibrate(H)
        assert np.array_equal(d_out, np.exp(x[:n_out]))
        assert np.array_equal(d_in, np.exp(x[n_out:]))


@pytest.mark.parametrize("scale", [1e-300, 1e300])
def test_the_search_runs_on_plants_whose_squares_under_or_overflow(scale):
    # before: the equilibration's squares gave inf (or 0) scalings and the search stopped
    # with numpy's "matrix contains invalid numeric entries"
    p = planted_system(3, 3, 60, noise=1e-3, seed=1)
    frf = FRF(p.frf.freq, scale * p.frf.H)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DecouplingWarning)
        r = robust_decouple(frf)
        r0 = robust_decouple(p.frf)
    # the same decoupling to the refinement's sensitivity to the last bits of its start
    # (docs/validation.md): the chosen median to 5 %, far below the raw plant's
    assert r.chosen_candidate.median <= 1.05 * r0.chosen_candidate.median
    assert r.chosen_candidate.median < 0.1 * r.raw_median


# -- weighted data far from the data's own range ------------------------------------------
W0 = np.random.default_rng(4).uniform(0.5, 2.0, X0.shape)
WREF = cpd(X0, 4, weights=W0)


@pytest.mark.parametrize("w_scale, x_scale", [(1e-100, 1e-100), (1e100, 1e100), (1e-180, 1.0),
                                              (1e110, 1e100)])
def test_weighted_fit_whose_weighted_squares_under_or_overflow(w_scale, x_scale):
    # weights and data each inside the safe range, their products' squares outside it:
    # before, the weighted objective underflowed to 0 (ZeroDivisionError in the reported
    # error) or overflowed (NaN steps); the objective is homogeneous in the weights
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        res = cpd(x_scale * X0, 4, weights=w_scale * W0)
    assert abs(res.rel_error / WREF.rel_error - 1) <= ERR_RTOL
    assert 1 - congruence(WREF.factors[0], res.factors[0]) <= 1e-9


def test_weights_in_ordinary_ranges_are_used_as_given():
    from frfdecouple.solver._cpd import _weight_scale
    assert _weight_scale(W0, X0, float(np.abs(X0).max())) == 1.0
    assert _weight_scale(W0 * 1e-100, X0 * 1e-100, float(np.abs(X0).max()) * 1e-100) != 1.0


def test_sum_of_squares_is_the_plain_sum_in_range_and_scaled_outside():
    from frfdecouple.solver._cpd import _sum_squares
    Z = np.random.default_rng(5).standard_normal((3, 4, 50))
    assert _sum_squares(Z) == (float(np.sum(Z**2)), 1.0)
    for c in (1e-200, 1e200):
        s, u = _sum_squares(c * Z)
        assert u != 1.0 and 0 < s < np.inf
        np.testing.assert_allclose(np.sqrt(s) * u, c * np.sqrt(np.sum(Z**2)), rtol=1e-14)
    assert _sum_squares(np.zeros(3)) == (0.0, 1.0)


def test_a_gauss_newton_system_with_nan_is_refused_before_lapack(capfd):
    from scipy.linalg import LinAlgError

    from frfdecouple.solver._gn import _solve_spd
    for n in (3, 80):  # numpy's solve, and the Cholesky path
        M = np.eye(n)
        M[0, 1] = M[1, 0] = np.nan
        with pytest.raises(LinAlgError, match="NaN or Inf entries"):
            _solve_spd(M, np.ones(n))
    out, err = capfd.readouterr()
    assert "DLASCL" not in out + err  # LAPACK's complaint about an illegal value


def _nan_lbfgs(monkeypatch):
    """L-BFGS returning a NaN optimum, as it does when the objective overflows on the way."""
    import scipy.optimize
    real = scipy.optimize.minimize

    def broken(*args, **kwargs):
        res = real(*args, **kwargs)
        res.x = np.full_like(res.x, np.nan)
        return res

    monkeypatch.setattr(scipy.optimize, "minimize", broken)


def test_a_refinement_whose_optimum_is_not_finite_raises(monkeypatch):
    from frfdecouple.decoupling._refine import refine_transforms
    _nan_lbfgs(monkeypatch)
    G0 = np.random.default_rng(8).standard_normal((60, 3, 3)) + 3 * np.eye(3) + 0j
    with pytest.raises(ValueError, match="the L-BFGS optimum is not finite"):
        refine_transforms(G0, np.eye(3), np.eye(3), max_cond=100.0)


def test_a_refinement_whose_optimum_is_not_finite_is_a_failed_candidate(monkeypatch):
    _nan_lbfgs(monkeypatch)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DecouplingWarning)
        r = robust_decouple(PLANT.frf)
    row = next(c for c in r.candidates if c.strategy == "refine")
    assert row.rejected is not None
    assert row.rejected.startswith("refinement failed: the L-BFGS optimum is not finite")
    assert not r.chosen.startswith("refined")


def test_the_refinement_of_a_start_in_units_of_1e_300():
    # the surrogate reads G through ratios only: an exactly rescaled start, the same steps
    from frfdecouple.decoupling._refine import _in_safe_range, refine_transforms
    G0 = np.random.default_rng(9).standard_normal((80, 3, 3)) + 3 * np.eye(3) + 0.3j
    ref = refine_transforms(G0, np.eye(3), np.eye(3), max_cond=100.0)
    for c in (2.0**-1000, 2.0**900):
        Z = c * G0
        assert _in_safe_range(Z) is not Z  # rescaled
        got = refine_transforms(Z, np.eye(3), np.eye(3), max_cond=100.0)
        assert np.array_equal(got.x, ref.x)
    assert _in_safe_range(G0) is G0


def test_the_sets_search_in_units_of_1e_300():
    # before: the refinement's optimum came out NaN and the search stopped with numpy's
    # "matrix contains invalid numeric entries"
    from frfdecouple import robust_decouple_sets
    p = planted_system(3, 3, 100, noise=1e-3, seed=0)
    sets = [FRF(p.frf.freq, p.frf.H * (1 + 0.05 * s) * 1e-300) for s in range(3)]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DecouplingWarning)
        r = robust_decouple_sets(sets)
    assert np.all(np.isfinite(r.best.Ty)) and np.all(np.isfinite(r.best.Tu))


# -- block decoupling ---------------------------------------------------------------------
@pytest.mark.parametrize("scale", [1e-300, 1e300])
def test_block_decoupling_in_units_whose_squares_under_or_overflow(scale):
    # the block term decomposition solves on exactly rescaled data; the blocks' rotations
    # (sums of squares of the fitted blocks over the band) overflowed into NaN transforms
    from frfdecouple import decouple_blocks, suggest_blocks
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DecouplingWarning)
        d0 = decouple_blocks(PLANT.frf, [2, 2])
        d = decouple_blocks(FRF(PLANT.frf.freq, scale * PLANT.frf.H), [2, 2])
        suggest_blocks(FRF(PLANT.frf.freq, scale * PLANT.frf.H))
    np.testing.assert_allclose(d.Ty, d0.Ty, rtol=0, atol=1e-9)
    np.testing.assert_allclose(d.Tu, d0.Tu, rtol=0, atol=1e-9)
    assert abs(d.rel_error / d0.rel_error - 1) <= 1e-9


def test_block_rotation_input_is_rescaled_only_outside_the_safe_range():
    from frfdecouple.decoupling._blocks import _in_safe_range
    S = np.random.default_rng(6).standard_normal((2, 2, 30)) + 0j
    assert _in_safe_range(S) is S
    assert _in_safe_range(np.zeros((2, 2, 3))).shape == (2, 2, 3)
    big = _in_safe_range(1e300 * S)
    assert 0.5 <= np.abs(big).max() <= 2.0


def test_pair_interaction_of_blocks_in_units_of_1e300():
    from frfdecouple.decoupling._suggest import _pair_interaction
    G = np.random.default_rng(7).standard_normal((3, 3, 40)) + 1j
    ref = _pair_interaction(G)
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        big = _pair_interaction(1e300 * G)  # the products |G_ij G_ji| overflow
    np.testing.assert_allclose(big, ref, rtol=1e-14)


def test_equilibration_of_tiny_data_with_an_all_zero_entry():
    H = PLANT.frf.H * 1e-300
    H[0, 1] = 0.0  # a zero entry stays out of the balance, the others are rescaled
    d_out, d_in = equilibrate(H)
    H0 = PLANT.frf.H.copy()
    H0[0, 1] = 0.0
    e_out, e_in = equilibrate(H0)
    Heq = d_out[:, None, None] * H * d_in[None, :, None]
    ref = e_out[:, None, None] * H0 * e_in[None, :, None]
    np.testing.assert_allclose(np.abs(Heq), np.abs(ref), rtol=1e-12)


# -- estimation from time records ---------------------------------------------------------
def _records(n=20000, seed=0):
    rng = np.random.default_rng(seed)
    u = rng.standard_normal((n, 2))
    y = u @ np.array([[1.0, 0.5], [0.3, -1.0]]).T + 1e-3 * rng.standard_normal((n, 2))
    return u, y


@pytest.mark.parametrize("cu, cy", [(2.0**1000, 2.0**990), (2.0**-1000, 2.0**-1010),
                                    (2.0**600, 1.0), (2.0**-700, 2.0**-650)])
def test_h1_estimate_in_power_of_two_units_beyond_the_range_is_exact(cu, cy):
    # before: S_uu overflowed (underflowed) and the inputs were reported as not
    # persistently exciting at every frequency; records scaled by powers of two are
    # estimated on exactly rescaled records: the same bits, H and std scaled by cy / cu
    from frfdecouple import estimate_frf
    u, y = _records()
    ref = estimate_frf((u, y), fs=1000.0)
    got = estimate_frf((cu * u, cy * y), fs=1000.0)
    assert np.array_equal(got.H, ref.H * (cy / cu))
    assert np.array_equal(got.std, ref.std * (cy / cu))
    assert np.array_equal(got.coherence, ref.coherence)


@pytest.mark.parametrize("cu, cy", [(1e300, 1e300), (1e-300, 1e-300), (1e160, 1.0)])
def test_h1_estimate_in_units_whose_spectral_sums_under_or_overflow(cu, cy):
    from frfdecouple import estimate_frf
    u, y = _records()
    ref = estimate_frf((u, y), fs=1000.0)
    got = estimate_frf((cu * u, cy * y), fs=1000.0)
    np.testing.assert_allclose(got.H, ref.H * (cy / cu), rtol=1e-12)
    # std and coherence come from the residual spectrum S_yy - H S_uy, whose cancellation
    # turns the records' rounding (eps) into about eps / (1 - coherence) relative
    rtol = 100 * np.finfo(float).eps / float(np.min(1 - ref.coherence))
    np.testing.assert_allclose(got.std, ref.std * (cy / cu), rtol=rtol)
    np.testing.assert_allclose(got.coherence, ref.coherence, rtol=0, atol=1e-12)


def test_h1_estimate_in_ordinary_units_is_used_as_given():
    from frfdecouple.data._estimate import _in_safe_units
    u, y = _records(200)
    exps = [(u, y)]
    tops = ([float(np.abs(u).max())], [float(np.abs(y).max())])
    assert _in_safe_units(exps, tops) == (exps, 1.0, 1.0)


@pytest.mark.parametrize("cu, cy, match", [
    (1e-300, 1e300, "exceeds the float64 range"),
    (1e200, 1e-200, "lies below the float64 range"),
])
def test_h1_estimate_beyond_the_float_range_is_refused(cu, cy, match):
    from frfdecouple import estimate_frf
    u, y = _records()
    with pytest.raises(ValueError, match=match):
        estimate_frf((cu * u, cy * y), fs=1000.0)


@pytest.mark.parametrize("c", [1e300, 1e-300])
def test_periodic_estimate_in_units_of_1e300(c):
    from frfdecouple import estimate_frf_periodic
    rng = np.random.default_rng(1)
    period = 128
    one = [rng.standard_normal((period, 2)) for _ in range(2)]
    A = np.array([[1.0, 0.5], [0.3, -1.0]])
    exps = [(np.tile(p, (4, 1)), np.tile(p, (4, 1)) @ A.T) for p in one]
    ref = estimate_frf_periodic(exps, fs=128.0, period=period)
    got = estimate_frf_periodic([(c * u, c * y) for u, y in exps], fs=128.0, period=period)
    np.testing.assert_allclose(got.H, ref.H, rtol=1e-12, atol=1e-12)


# -- the invariance, as a property ---------------------------------------------------------
PLANTS = [planted_system(3, 3, 80, noise=1e-3, seed=s) for s in range(4)]
REFS = [cpd(np.concatenate([p.frf.H.real, p.frf.H.imag], axis=2), 3) for p in PLANTS]


@settings(max_examples=25, deadline=None)
@given(e=st.integers(min_value=-1000, max_value=1000), seed=st.integers(0, 3))
def test_cpd_reaches_the_same_optimum_at_any_power_of_two_scale(e, seed):
    # the optimum of 2^e X is that of X, C scaled: the same error to what the stopping rule
    # resolves and the same factors, from 2^-1000 to 2^1000
    X = np.concatenate([PLANTS[seed].frf.H.real, PLANTS[seed].frf.H.imag], axis=2)
    ref = REFS[seed]
    res = cpd(2.0**e * X, 3)
    tol = 2 * 64 * np.finfo(float).eps / ref.rel_error**2
    assert res.converged
    assert abs(res.rel_error / ref.rel_error - 1) <= tol
    assert 1 - congruence(ref.factors[0], res.factors[0]) <= 1e-9
    assert 1 - congruence(ref.factors[1], res.factors[1]) <= 1e-9
