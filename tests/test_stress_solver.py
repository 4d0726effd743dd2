"""Adversarial tests of the generic solver and the preprocessing: odd data and odd options.

Each case below broke before its fix (a raw numpy/scipy exception instead of a documented
error naming the parameter, a crash, a silently wrong value, or an exact CPD tensor fitted
far above the rounding floor while reported converged); the invariance and honesty checks
at the end hold the reported fields to what the returned factors give.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from frfdecouple import FRF
from frfdecouple.preprocessing import (
    equilibrate,
    stack_real_imag,
    strategy_weights,
    unstack_real_imag,
)
from frfdecouple.solver import btd, congruence, core_consistency, cpd, khatri_rao, reconstruct


def planted(shape: tuple[int, int, int], r: int, seed: int = 0
            ) -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """An exact rank-``r`` CPD tensor and its factors."""
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((shape[0], r))
    B = rng.standard_normal((shape[1], r))
    C = rng.standard_normal((shape[2], r))
    return np.einsum("ir,jr,kr->ijk", A, B, C, optimize=True), (A, B, C)


def rel_error_of(X: np.ndarray, factors: tuple[np.ndarray, ...],
                 W: np.ndarray | None = None) -> float:
    """The relative error of ``factors`` recomputed independently, scaled so that data in any
    units give it without over- or underflow."""
    s = float(np.max(np.abs(X)))
    E = (X - reconstruct(factors)) / s
    Xs = X / s
    if W is not None:
        w = float(np.max(W))
        E, Xs = E * (W / w), Xs * (W / w)
    return float(np.linalg.norm(E) / np.linalg.norm(Xs))


X0, F0 = planted((3, 4, 50), 2)


# -- cpd: options at the boundary ---------------------------------------------------------
@pytest.mark.parametrize("kwargs, exc, match", [
    # an array as init: numpy's "truth value of an array is ambiguous"
    ({"init": np.zeros((3, 2))}, ValueError,
     r"init must be 'gevd'.*got an array of shape \(3, 2\)"),
    # a non-callable callback: "'int' object is not callable" after the first iteration
    ({"callback": 5}, TypeError, r"callback must be callable \(iteration, rel_error\), got int"),
    # (A, B, C) with a C of the wrong shape or kind was accepted and ignored
    ({"init": (F0[0], F0[1], np.ones((49, 2)))}, ValueError,
     r"init C must have shape \(50, 2\), got \(49, 2\)"),
    ({"init": (F0[0], F0[1], "zzz")}, TypeError, r"init C must be numeric"),
    ({"init": (F0[0], F0[1], np.full((50, 2), np.nan))}, ValueError,
     r"init C contains 100 non-finite"),
])
@pytest.mark.parametrize("method", ["gn", "als"])
def test_cpd_options_refused_with_the_parameter_named(kwargs, exc, match, method) -> None:
    with pytest.raises(exc, match=match):
        cpd(X0, 2, method=method, **kwargs)


def test_cpd_given_init_with_a_valid_C_is_accepted_and_C_is_not_used() -> None:
    A, B, C = F0
    a = cpd(X0, 2, init=(A + 0.01, B - 0.01))
    b = cpd(X0, 2, init=[A + 0.01, B - 0.01, C])
    assert a.init == b.init == "given"
    assert all(np.array_equal(x, y) for x, y in zip(a.factors, b.factors, strict=True))


@pytest.mark.parametrize("method", ["gn", "als"])
def test_cpd_weights_and_data_in_tiny_units_are_not_refused(method) -> None:
    # W * X underflowed to zero (1e-200 * 1e-200) and the fit was refused as leaving
    # nothing to fit; the fit itself scales both exactly
    X = X0 * 1e-200
    W = np.full(X.shape, 1e-200)
    res = cpd(X, 2, weights=W, method=method)
    assert res.rel_error < 1e-11
    assert rel_error_of(X, res.factors, W) == pytest.approx(res.rel_error, rel=1e-3, abs=1e-15)
    with pytest.raises(ValueError, match=r"weights \* X is all zero"):
        cpd(X, 2, weights=np.where(X > 0, 0.0, 0.0), method=method)


# -- cpd: badly scaled exact tensors -------------------------------------------------------
@pytest.mark.parametrize("big, small", [(1e20, 1.0), (1e50, 1e-50), (1e100, 1e-100),
                                        (1e150, 1.0)])
def test_cpd_exact_tensor_with_one_sensor_far_larger(big, small) -> None:
    # one row of the first mode 1e20 times the others: QZ's backward error drowned the
    # small rows, every GEVD pencil failed, the SVD start stopped at once at 43 % error,
    # "converged"; rows 1e200 apart (1e100 and 1e-100) made the Gram core's Jacobi exponent
    # log2(0) = -inf and eigh raised "Eigenvalues did not converge"
    X = X0.copy()
    X[0] *= big
    X[1] *= small
    res = cpd(X, 2)
    assert res.init == "gevd"
    assert res.rel_error < 1e-13
    assert rel_error_of(X, res.factors) < 1e-13


def test_cpd_rows_400_orders_apart_report_their_error_honestly() -> None:
    X = X0.copy()
    X[0] *= 1e200
    X[1] *= 1e-200
    res = cpd(X, 2)  # the fit of data spanning 400 decades is not exact (see the report)
    assert np.isfinite(res.rel_error)
    assert rel_error_of(X, res.factors) == pytest.approx(res.rel_error, rel=1e-6)


@pytest.mark.parametrize("weighted", [False, True])
def test_cpd_in_subnormal_units_reports_the_error_of_its_factors(weighted) -> None:
    # C carries the scale and was rounded to the subnormal grid after the error had been
    # computed for the unrounded C: the reported error was not that of the returned factors
    X = X0 * 1e-310
    W = np.random.default_rng(6).uniform(0.5, 2.0, X.shape) if weighted else None
    res = cpd(X, 2, weights=W)
    u = 2.0**-1030  # exact scaling of data and C back to the normal range
    A, B, C = res.factors
    E = X / u - reconstruct((A, B, C / u))
    Ws = 1.0 if W is None else W
    assert float(np.linalg.norm(Ws * E) / np.linalg.norm(Ws * X / u)) == pytest.approx(
        res.rel_error, rel=1e-9, abs=0.0)


@pytest.mark.parametrize("a", [1e4, 1e6, 1e8])
def test_cpd_exact_tensor_with_one_dominant_frequency_slice(a) -> None:
    # the Gram square-root core squares the spread of the slices: the other slices were
    # fitted to 7e-10 (a = 1e4), 4e-6 (1e6) or 2e-3 (1e8) of their norm, 0 iterations,
    # "converged", while ALS fitted them exactly
    X = X0.copy()
    X[:, :, 0] *= a
    res = cpd(X, 2)
    assert res.rel_error < 1e-14 and res.converged
    E = (X - reconstruct(res.factors))[:, :, 1:]
    assert np.linalg.norm(E) / np.linalg.norm(X[:, :, 1:]) < 1e-13


def test_cpd_exact_tensor_with_sensors_in_units_far_apart() -> None:
    # rows of norms 800, 0.03 and 160: the Gauss-Newton system (a Schur complement) lost
    # the small row's digits and the fit stopped at 7e-13, "converged", where ALS reaches
    # 2e-15 (found by fuzzing badly scaled exact tensors); now polished by ALS sweeps
    g = np.random.default_rng(0)
    A = g.standard_normal((3, 3)) * np.array([800.0, 0.03, 160.0])[:, None]
    X = reconstruct((A, g.standard_normal((6, 3)), g.standard_normal((2000, 3))))
    res = cpd(X, 3)
    assert res.rel_error < 1e-14 and res.converged
    assert rel_error_of(X, res.factors) < 1e-14


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_cpd_exact_tensor_with_a_component_1e8_smaller_in_large_units(seed) -> None:
    # components of norms 2.2e10 and 258: the randomised compression kept one direction,
    # the GEVD start was not applicable on it, and the SVD start's refinement ended at
    # 1e-11 to 1e-9, unconverged, for every one of 300 seeds (in units of 1 the same
    # structure fitted exactly); now restarted from the GEVD start of the data
    g = np.random.default_rng(seed)
    X = reconstruct((g.standard_normal((4, 2)), g.standard_normal((6, 2)),
                     g.standard_normal((10, 2)) * [2.2e10, 258.0]))
    res = cpd(X, 2)
    assert res.rel_error < 1e-13 and res.init == "gevd"


@pytest.mark.parametrize("shape, r", [((3, 4, 50), 2), ((6, 6, 200), 4), ((3, 3, 20), 3)])
def test_cpd_weighted_fit_of_exact_data_reaches_the_rounding_floor(shape, r) -> None:
    # the ridge of 1e-13 of the trace in the weighted normal equations held such fits at
    # 2e-13 to 5e-13 (weights of one: 2e-13, against 5e-16 unweighted)
    X, _ = planted(shape, r, seed=1)
    W = np.random.default_rng(2).uniform(0.5, 2.0, X.shape)
    for weights in (np.ones(X.shape), W):
        res = cpd(X, r, weights=weights)
        assert res.rel_error < 1e-14
        assert rel_error_of(X, res.factors, weights) == pytest.approx(res.rel_error, rel=0.1,
                                                                      abs=1e-15)


@pytest.mark.parametrize("method", ["gn", "als"])
def test_cpd_wild_values_under_zero_weights(method) -> None:
    # values of 1e300 where the weights are zero set the range scaling: the weighted data
    # (of magnitude 1) were divided by 2^997, their squares underflowed, GN stopped at
    # 100 % error and ALS raised ZeroDivisionError
    W = np.ones(X0.shape)
    W[:, :, 10:20] = 0.0
    X = X0.copy()
    X[:, :, 10:20] = 1e300
    res = cpd(X, 2, weights=W, method=method)
    assert res.rel_error < 1e-12
    assert rel_error_of(np.where(W > 0, X, 0.0), res.factors, W) == pytest.approx(
        res.rel_error, rel=0.1, abs=1e-15)


def test_weighted_als_of_exact_data_converges() -> None:
    # the ridge holds the error at about 1e-13, where it wanders by 1e-3 of itself: the
    # relative-change test never held and every such fit ran all max_iter sweeps
    X, _ = planted((6, 6, 200), 4, seed=1)
    W = np.random.default_rng(1).uniform(0.5, 2.0, X.shape)
    res = cpd(X, 4, weights=W, method="als")
    assert res.converged and res.n_iter < 100 and res.rel_error < 1e-11


# -- the diagnostics ------------------------------------------------------------------------
A0, B0, C0 = F0


def test_reconstruct_refuses_factors_of_different_ranks() -> None:
    # B with one column was broadcast against A's two: a wrong tensor, silently
    with pytest.raises(ValueError, match=r"same number of columns \(the rank\), got A \(3, 2\), "
                                         r"B \(4, 1\), C \(50, 2\)"):
        reconstruct((A0, B0[:, :1], C0))
    with pytest.raises(TypeError, match=r"factors must be a sequence of 3 matrices"):
        reconstruct((A0, B0))
    with pytest.raises(ValueError, match=r"A must be a 2-D matrix"):
        khatri_rao(np.ones(2), np.ones(3))
    # lists are array-likes (they raised "list indices must be integers")
    assert reconstruct([[[1.0]], [[2.0]], [[3.0]]]).tolist() == [[[6.0]]]
    assert khatri_rao([[1.0, 2.0]], [[3.0, 4.0]]).tolist() == [[3.0, 8.0]]


def test_khatri_rao_matches_its_definition() -> None:
    M = khatri_rao(A0, B0)
    assert np.array_equal(M[1 * 4 + 2], A0[1] * B0[2])
    assert np.allclose(M @ C0.T, X0.reshape(12, 50), rtol=0, atol=1e-13)


@pytest.mark.parametrize("args, exc, match", [
    ((np.where(X0 > 2, np.nan, X0), F0), ValueError, r"X contains 5 non-finite"),  # gave nan
    ((X0 + 1j, F0), TypeError, r"X must be real"),  # discarded Im H: 102 %
    ((X0[0], F0), ValueError, r"X must be a real 3-way array"),
    ((X0, (A0[:2], B0, C0)), ValueError, r"factors' rows 2, 4, 50 must match X's shape"),
    ((X0, (A0, B0[:, :1], C0)), ValueError, r"same number of columns"),  # IndexError
    ((X0, (A0, B0)), TypeError, r"sequence of 3 matrices"),
])
def test_core_consistency_refuses_bad_input(args, exc, match) -> None:
    with pytest.raises(exc, match=match):
        core_consistency(*args)


@pytest.mark.parametrize("shape, r", [((3, 4, 50), 2), ((5, 6, 100), 5), ((3, 3, 6), 2),
                                      ((1, 1, 5), 1)])
@pytest.mark.parametrize("scale", [1.0, 1e-300, 1e300])
def test_core_consistency_of_an_exact_cpd_is_100(shape, r, scale) -> None:
    X, (A, B, C) = planted(shape, r, seed=3)
    assert core_consistency((X * scale).tolist() if scale == 1.0 else X * scale,
                            (A, B, C * scale)) == pytest.approx(100.0, abs=1e-9)


@pytest.mark.parametrize("true, est, exc, match", [
    (A0, A0 * [1.0, 0.0], ValueError, r"estimate has an all-zero column 1"),  # scipy's error
    (A0, B0, ValueError, r"same number of rows, got \(3, 2\) and \(4, 2\)"),  # matmul's
    (A0, A0[:, :1], ValueError, r"estimate has 1 column\(s\), fewer than the 2 of true"),  # 1.0
    (A0, A0 * np.nan, ValueError, r"estimate contains 6 non-finite"),
    (A0, A0 + 1j, TypeError, r"estimate must be real"),  # Im discarded with a warning
    (A0[:, 0], A0[:, 0], ValueError, r"true must be a 2-D matrix"),
])
def test_congruence_refuses_bad_input(true, est, exc, match) -> None:
    with pytest.raises(exc, match=match):
        congruence(true, est)


def test_congruence_in_any_units() -> None:
    # the columns' squares overflowed (1e200) or underflowed (1e-200) into scipy's
    # "matrix contains invalid numeric entries"
    assert congruence(A0 * 1e200, A0[:, ::-1] * -1e-200) == pytest.approx(1.0, abs=1e-15)
    assert congruence(A0, A0 * [-2.0, 3.0]) == pytest.approx(1.0, abs=1e-15)


# -- btd: options --------------------------------------------------------------------------
def _block_tensor() -> np.ndarray:
    rng = np.random.default_rng(0)
    A, B = rng.standard_normal((4, 3)), rng.standard_normal((5, 3))
    D2, D1 = rng.standard_normal((2, 2, 60)), rng.standard_normal((1, 1, 60))
    return (np.einsum("ia,jb,abk->ijk", A[:, :2], B[:, :2], D2, optimize=True)
            + np.einsum("ia,jb,abk->ijk", A[:, 2:], B[:, 2:], D1, optimize=True))


def test_btd_init_array_and_blocks_array() -> None:
    Y = _block_tensor()
    with pytest.raises(ValueError, match=r"init must be 'auto'.*got an array of shape \(4, 3\)"):
        btd(Y, (2, 1), init=np.zeros((4, 3)))
    # an integer array of block sizes is a sequence of block sizes (it was refused)
    a, b = btd(Y, np.array([2, 1])), btd(Y, (2, 1))
    assert a.blocks == (2, 1) and a.rel_error == b.rel_error < 1e-12
    with pytest.raises(TypeError, match=r"block size must be an integer, got 2.0"):
        btd(Y, np.array([2.0, 1.0]))


@pytest.mark.parametrize("weighted", [False, True])
def test_btd_of_exact_block_data_reaches_the_rounding_floor(weighted) -> None:
    # the ridge of 1e-14 of the trace in the projection held exact block data at 5e-14
    Y = _block_tensor()
    W = np.random.default_rng(5).uniform(0.5, 2.0, Y.shape) if weighted else None
    res = btd(Y, (2, 1), weights=W)
    assert res.rel_error < 5e-15
    Ws = 1.0 if W is None else W
    got = np.linalg.norm(Ws * (Y - res.reconstruct())) / np.linalg.norm(Ws * Y)
    assert got == pytest.approx(res.rel_error, rel=0.05, abs=1e-16)


# -- preprocessing --------------------------------------------------------------------------
H0 = (np.random.default_rng(0).standard_normal((3, 2, 20))
      + 1j * np.random.default_rng(1).standard_normal((3, 2, 20)))


@pytest.mark.parametrize("H, exc, match", [
    (np.where(H0.real > 1, np.nan, H0), ValueError, r"H contains 22 non-finite"),  # ones
    (np.where(H0.real > 1, np.inf, H0), ValueError, r"H contains 22 non-finite"),  # NaN
    (H0[:, :, 0], ValueError, r"H must be 3-D with shape \(n_out, n_in, n_freq\), got 2-D"),
    (H0[:, :, :0], ValueError, r"H must not have an empty axis, got shape \(3, 2, 0\)"),
    (np.array([[["a"]]]), TypeError, r"H must be numeric"),
])
def test_equilibrate_refuses_bad_input(H, exc, match) -> None:
    with pytest.raises(exc, match=match):
        equilibrate(H)


def test_equilibrate_takes_lists_and_is_exact_for_units_far_apart() -> None:
    d, e = equilibrate(H0)
    d2, e2 = equilibrate(H0.tolist())  # AttributeError before
    assert np.array_equal(d, d2) and np.array_equal(e, e2)
    S1 = np.array([1e-150, 1.0, 1e150])
    S2 = np.array([1e150, 1e-150])
    d3, e3 = equilibrate(S1[:, None, None] * H0 * S2[None, :, None])
    # the equilibrated plant does not depend on the channels' units
    with np.errstate(over="ignore", under="ignore"):
        E3 = (d3 * S1)[:, None, None] * H0 * (e3 * S2)[None, :, None]
    E = d[:, None, None] * H0 * e[None, :, None]
    assert np.max(np.abs(E3 - E)) < 1e-12
    # idempotent: an equilibrated plant is its own equilibration
    d4, e4 = equilibrate(E)
    assert np.max(np.abs(np.log(d4))) + np.max(np.abs(np.log(e4))) < 1e-12


def test_stacking_boundaries() -> None:
    with pytest.raises(ValueError, match=r"H must have a frequency axis"):
        stack_real_imag(1 + 2j)  # numpy's "zero-dimensional arrays cannot be concatenated"
    C = stack_real_imag(H0).reshape(6, 40).T
    assert np.array_equal(unstack_real_imag(C, 20).T.reshape(3, 2, 20), H0)
    with pytest.raises(ValueError, match=r"C must have 2 n_freq = 6 rows .*got shape \(5, 2\)"):
        unstack_real_imag(np.ones((5, 2)), 3)  # a broadcasting error before
    with pytest.raises(TypeError, match=r"n_freq must be an integer"):
        unstack_real_imag(np.ones((4, 2)), 2.0)


def _frf(scale: float = 1.0) -> FRF:
    rng = np.random.default_rng(4)
    std = np.abs(rng.standard_normal(H0.shape)) * 0.1
    return FRF(np.linspace(1.0, 100.0, 20), H0 * scale, std=std * scale,
               coherence=rng.uniform(0, 1, (3, 20)))


def test_strategy_weights_boundaries() -> None:
    with pytest.raises(TypeError, match=r"frf must be an FRF, got ndarray"):
        strategy_weights(H0, "slice")  # AttributeError before
    # a window wider than the float range: OverflowError from 2.0 ** 1e300 before; it is
    # the whole grid, as a window of 2000 octaves
    wide = strategy_weights(_frf(), "relative", window=1e300)
    assert np.array_equal(wide, strategy_weights(_frf(), "relative", window=2000.0))
    # std in subnormal units: 1 / 1e-321 overflowed to inf weights
    W = strategy_weights(_frf(1e-320), "std")
    assert np.all(np.isfinite(W)) and np.median(W[W > 0]) == 1.0
    for scale in (1e-300, 1e300):
        assert np.allclose(strategy_weights(_frf(scale), "std"), strategy_weights(_frf(), "std"),
                           rtol=1e-12, atol=0)


# -- invariances and honesty ----------------------------------------------------------------
def noisy(shape: tuple[int, int, int], r: int, seed: int, noise: float = 0.01) -> np.ndarray:
    X, _ = planted(shape, r, seed)
    return X + noise * np.std(X) * np.random.default_rng(seed + 100).standard_normal(shape)


SHAPES = st.sampled_from([((3, 4, 40), 2), ((4, 3, 200), 3), ((2, 2, 30), 2), ((5, 5, 60), 3)])


@settings(max_examples=8, deadline=None)
@given(case=SHAPES, seed=st.integers(0, 2**16), method=st.sampled_from(["gn", "als"]),
       weighted=st.booleans())
def test_reported_fields_are_honest_and_runs_are_deterministic(case, seed, method,
                                                               weighted) -> None:
    shape, r = case
    X = noisy(shape, r, seed)
    W = np.random.default_rng(seed).uniform(0.2, 3.0, shape) if weighted else None
    a = cpd(X, r, method=method, weights=W, seed=seed, max_iter=300)
    b = cpd(X, r, method=method, weights=W, seed=seed, max_iter=300)
    assert all(np.array_equal(x, y) for x, y in zip(a.factors, b.factors, strict=True))
    assert (a.rel_error, a.n_iter, a.converged, a.history) == (
        b.rel_error, b.n_iter, b.converged, b.history)
    # rel_error is that of the returned factors, computed independently
    assert rel_error_of(X, a.factors, W) == pytest.approx(a.rel_error, rel=1e-9)
    A, B, C = a.factors
    assert A.shape == (shape[0], r) and B.shape == (shape[1], r) and C.shape == (shape[2], r)
    assert np.allclose(np.linalg.norm(A, axis=0), 1.0) and np.allclose(np.linalg.norm(B, axis=0),
                                                                       1.0)
    if method == "als":
        assert a.n_iter == len(a.history) <= 300
        assert a.converged or a.n_iter == 300


@pytest.mark.parametrize("c", [2.0**-700, 1e-200, 3.7, 1e250, 2.0**700])
@pytest.mark.parametrize("weighted", [False, True])
def test_scaling_the_data_scales_the_fit(c, weighted) -> None:
    X = noisy((3, 4, 40), 2, seed=7)
    W = np.random.default_rng(8).uniform(0.5, 2.0, X.shape) if weighted else None
    ref = cpd(X, 2, weights=W)
    res = cpd(c * X, 2, weights=W)
    assert res.rel_error == pytest.approx(ref.rel_error, rel=1e-8)
    # the factors to the accuracy the stopping rule gives them (the objective is flat at
    # its minimum: a relative decrease of tol = 1e-12 leaves them about 1e-7 apart)
    for f, g in zip(res.factors[:2], ref.factors[:2], strict=True):
        assert 1 - congruence(f, g) < 1e-10
    # C carries the scale: C(c X) = c C(X) up to the columns' signs and order
    s = np.abs(res.factors[2]).max() / np.abs(ref.factors[2]).max()
    assert s == pytest.approx(c, rel=1e-6, abs=0.0)


def test_permuting_rows_columns_and_slices_permutes_the_factors() -> None:
    X = noisy((4, 5, 60), 3, seed=9)
    ref = cpd(X, 3)
    rng = np.random.default_rng(10)
    p, q, s = rng.permutation(4), rng.permutation(5), rng.permutation(60)
    res = cpd(X[p][:, q][:, :, s], 3)
    assert res.rel_error == pytest.approx(ref.rel_error, rel=1e-9)
    A, B, C = ref.factors
    for f, g in zip(res.factors, (A[p], B[q], C[s]), strict=True):
        assert 1 - congruence(g, f) < 1e-8


def _numpy_als(X: np.ndarray, r: int, n_iter: int = 3000) -> float:
    """A plain ALS (no ridge, no compression), written here from Kolda and Bader (2009):
    the relative error it reaches from the leading singular vectors."""
    I, J, K = X.shape
    A = np.linalg.svd(X.reshape(I, J * K), full_matrices=False)[0][:, :r]
    B = np.linalg.svd(X.transpose(1, 0, 2).reshape(J, I * K), full_matrices=False)[0][:, :r]
    X1, X2, X3 = (X.reshape(I, J * K), X.transpose(1, 0, 2).reshape(J, I * K),
                  X.reshape(I * J, K))
    for _ in range(n_iter):
        C = np.linalg.lstsq((A[:, None, :] * B[None, :, :]).reshape(I * J, r), X3,
                            rcond=None)[0].T
        A = np.linalg.lstsq((B[:, None, :] * C[None, :, :]).reshape(J * K, r), X1.T,
                            rcond=None)[0].T
        B = np.linalg.lstsq((A[:, None, :] * C[None, :, :]).reshape(I * K, r), X2.T,
                            rcond=None)[0].T
    C = np.linalg.lstsq((A[:, None, :] * B[None, :, :]).reshape(I * J, r), X3, rcond=None)[0].T
    return rel_error_of(X, (A, B, C))


@pytest.mark.parametrize("shape, r, seed", [((3, 4, 40), 2, 11), ((4, 4, 30), 3, 12)])
def test_cpd_reaches_the_optimum_of_an_independent_als(shape, r, seed) -> None:
    X = noisy(shape, r, seed, noise=0.05)
    ref = _numpy_als(X, r)
    for method in ("gn", "als"):
        res = cpd(X, r, method=method, max_iter=3000)
        assert res.rel_error <= ref * (1 + 1e-7)
        assert res.rel_error == pytest.approx(ref, rel=1e-5)


def test_cpd_agrees_with_tensorly_when_available() -> None:
    tl = pytest.importorskip("tensorly")
    from tensorly.decomposition import parafac

    X = noisy((3, 4, 40), 2, seed=13, noise=0.05)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        cp = parafac(tl.tensor(X), 2, n_iter_max=3000, tol=1e-14, init="svd",
                     normalize_factors=False)
    ref = rel_error_of(X, tuple(np.asarray(f) for f in cp.factors))
    assert cpd(X, 2).rel_error <= ref * (1 + 1e-7)
    assert cpd(X, 2).rel_error == pytest.approx(ref, rel=1e-5)


@pytest.mark.parametrize("shape", [(1, 1, 5), (3, 1, 5), (1, 3, 5), (1, 1, 1), (2, 2, 1),
                                   (3, 3, 1), (2, 2, 2)])
@pytest.mark.parametrize("method", ["gn", "als"])
@pytest.mark.parametrize("init", ["gevd", "svd", "random"])
def test_degenerate_shapes_fit_exactly(shape, method, init) -> None:
    X, _ = planted(shape, 1, seed=sum(shape))
    res = cpd(X, 1, method=method, init=init)
    assert res.rel_error < 1e-14 and res.converged
    assert rel_error_of(X, res.factors) < 1e-14


@pytest.mark.parametrize("shape, r, weighted, init", [((1, 4, 2), 4, False, "gevd"),
                                                      ((5, 2, 1), 3, True, "svd"),
                                                      ((2, 3, 1), 3, False, "svd")])
def test_rank_above_an_unfoldings_column_count(shape, r, weighted, init) -> None:
    # the SVD start padded to r - n columns, but a 4 x 2 unfolding has only 2 singular
    # vectors, not min(r, n) = 4: B had too few columns and the fit raised a broadcasting
    # error (found by fuzzing shapes and ranks)
    X = np.random.default_rng(15).standard_normal(shape)
    W = np.random.default_rng(16).uniform(0.5, 2.0, shape) if weighted else None
    res = cpd(X, r, init=init, weights=W)
    assert res.factors[1].shape == (shape[1], r)
    assert rel_error_of(X, res.factors, W) == pytest.approx(res.rel_error, rel=1e-6, abs=1e-14)


def test_rank_above_every_dimension_and_one_nonzero_slice() -> None:
    X, _ = planted((3, 4, 50), 2, seed=14)
    assert cpd(X, 6).rel_error < 1e-13  # rank 6 > 3, 4: the SVD start, still exact
    Z = np.zeros((2, 2, 5))
    Z[:, :, 2] = [[1.0, 2.0], [3.0, 4.0]]
    assert cpd(Z, 2).rel_error < 1e-14
    # rank one: the best rank-1 approximation of the slice (Eckart-Young)
    s = np.linalg.svd(Z[:, :, 2], compute_uv=False)
    assert cpd(Z, 1).rel_error == pytest.approx(s[1] / np.linalg.norm(s), rel=1e-12)


def test_integrator_factor_takes_a_list() -> None:
    from frfdecouple.preprocessing import integrator_factor

    f = [0.0, 1.0, 2.0]
    assert np.array_equal(integrator_factor(f, 2), integrator_factor(np.array(f), 2))
    assert integrator_factor(f, 1)[0] == 0


@pytest.mark.parametrize("max_iter", [1, 2, 5])
def test_n_iter_within_the_documented_budget(max_iter) -> None:
    X = noisy((6, 6, 300), 4, seed=17)
    for method, extra in (("gn", 1), ("als", 0)):
        res = cpd(X, 4, init="random", max_iter=max_iter, method=method)
        assert res.n_iter <= max_iter + extra  # the docstring's "max_iter + 1" for gn


def test_size_helpers_refuse_meaningless_sizes() -> None:
    from frfdecouple.solver import blas_threads_for, weighted_sweep_bytes

    # a negative or fractional size gave a positive estimate; a string raised numpy's
    # "can't multiply sequence by non-int of type 'float'"
    with pytest.raises(ValueError, match=r"I must be >= 1, got -1"):
        weighted_sweep_bytes(-1, 2, 3, 4)
    with pytest.raises(TypeError, match=r"I must be an integer, got 2.5"):
        weighted_sweep_bytes(2.5, 2, 3, 4)
    assert weighted_sweep_bytes(np.int64(16), 16, 8000, 16) == weighted_sweep_bytes(16, 16,
                                                                                    8000, 16)
    with pytest.raises(TypeError, match=r"size must be an integer, got 'x'"):
        blas_threads_for("x")  # int('x'): "invalid literal for int() with base 10"
    with pytest.raises(ValueError, match=r"size must be >= 0, got -5"):
        blas_threads_for(-5)
    with blas_threads_for(10):
        pass


@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 2**16), n_out=st.integers(1, 5), n_in=st.integers(1, 5),
       decades=st.floats(0.0, 140.0), zero_row=st.booleans())
def test_equilibrated_plant_does_not_depend_on_the_units(seed, n_out, n_in, decades,
                                                         zero_row) -> None:
    rng = np.random.default_rng(seed)
    H = rng.standard_normal((n_out, n_in, 7)) + 1j * rng.standard_normal((n_out, n_in, 7))
    if zero_row:
        H[0] = 0.0
    S1 = 10.0 ** rng.uniform(-decades, decades, n_out)
    S2 = 10.0 ** rng.uniform(-decades, decades, n_in)
    d, e = equilibrate(H)
    d2, e2 = equilibrate(S1[:, None, None] * H * S2[None, :, None])
    assert np.all(np.isfinite(d2)) and np.all(d2 > 0) and np.all(np.isfinite(e2))
    with np.errstate(over="ignore", under="ignore"):
        E2 = (d2 * S1)[:, None, None] * H * (e2 * S2)[None, :, None]
    E = d[:, None, None] * H * e[None, :, None]
    assert np.max(np.abs(E2 - E)) <= 1e-11 * np.max(np.abs(E))


@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 2**16), exp=st.integers(-1000, 1000),
       name=st.sampled_from(["slice", "relative", "std", "coherence"]))
def test_strategy_weights_do_not_depend_on_a_common_unit(seed, exp, name) -> None:
    # an exact power of two (2^-1000 .. 2^1000) times H and std: the same weights
    rng = np.random.default_rng(seed)
    H = rng.standard_normal((3, 2, 12)) + 1j * rng.standard_normal((3, 2, 12))
    std = np.abs(rng.standard_normal(H.shape)) * 0.1
    coh = rng.uniform(0.0, 1.0, (3, 12))
    f = np.linspace(1.0, 50.0, 12)
    a = strategy_weights(FRF(f, H, std=std, coherence=coh), name)
    c = 2.0**exp
    b = strategy_weights(FRF(f, H * c, std=std * c, coherence=coh), name)
    assert np.all(np.isfinite(b)) and np.allclose(a, b, rtol=1e-12, atol=0)
