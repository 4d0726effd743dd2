"""Adversarial tests of the generic solver and the preprocessing: odd data and odd options.

Each case below broke before its fix (a raw numpy/scipy exception instead of a documented
error naming the parameter, a crash, a silently wrong value, or an exact CPD tensor fitted
far above the rounding floor while reported converged); the invariance and honesty checks
at the end hold the reported fields to what the returned factors give.
"""

from __future__ import annotations

import numpy as np
import pytest

from frfdecouple.solver import cpd, reconstruct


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
