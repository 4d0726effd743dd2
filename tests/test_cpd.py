"""The generic CPD solver: planted ground truth, the swamp, errors, determinism."""

import warnings

import numpy as np
import pytest

from frfdecouple import CPDResult, cpd
from frfdecouple.examples import modal_system, swamp_system
from frfdecouple.preprocessing._weighting import stack_real_imag
from frfdecouple.solver._diagnostics import congruence, core_consistency, khatri_rao, reconstruct


def planted(shape, r, seed, noise=0.0):
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((shape[0], r))
    B = rng.standard_normal((shape[1], r))
    C = rng.standard_normal((shape[2], r))
    X = reconstruct((A, B, C))
    if noise:
        X = X + noise * np.std(X) * rng.standard_normal(X.shape)
    return X, (A, B, C)


@pytest.mark.parametrize("shape, r", [((2, 2, 50), 2), ((3, 5, 200), 3), ((6, 4, 300), 4),
                                      ((10, 10, 400), 10), ((5, 7, 80), 2), ((8, 8, 30), 8)])
@pytest.mark.parametrize("method", ["gn"])
def test_exact_planted_recovered(shape, r, method):
    X, (A, B, C) = planted(shape, r, seed=sum(shape) + r)
    res = cpd(X, r, method=method)
    assert isinstance(res, CPDResult)
    assert res.rel_error < 1e-12
    assert 1 - congruence(A, res.factors[0]) < 1e-10
    assert 1 - congruence(B, res.factors[1]) < 1e-10
    assert 1 - congruence(C, res.factors[2]) < 1e-10
    assert res.converged


def test_rank_above_two_modes_uses_svd_init():
    # rank 4 > min(I, J) = 3: GEVD is not applicable, the SVD start is used
    X, (A, B, C) = planted((3, 3, 60), 4, seed=3)
    res = cpd(X, 4, max_iter=2000)
    assert res.init == "svd"
    assert res.rel_error < 1e-6


def test_noisy_planted_recovered_and_full_data_refined():
    X, (A, B, C) = planted((12, 12, 3000), 12, seed=5, noise=1e-3)
    res = cpd(X, 12)
    assert res.compressed is not None and res.compressed < 12 * 12
    assert 1 - congruence(A, res.factors[0]) < 1e-6
    # the refined fit is at least as good as plain ALS run to convergence from the same start
    als = cpd(X, 12, method="als", max_iter=3000, tol=1e-14)
    assert res.rel_error <= als.rel_error * (1 + 1e-7)


@pytest.mark.parametrize("kwargs", [{}, {"grid": "random"}, {"weak": 0.01}],
                         ids=["modal", "irregular-grid", "weak-channel"])
def test_harder_modal_plants_recovered(kwargs):
    # the benchmark's harder plants at a test size: velocity-sensed modes over two decades
    p = modal_system(10, 3000, seed=1, **kwargs)
    X = stack_real_imag(p.frf.H)
    res = cpd(X, 10)
    assert res.converged
    A, B, _ = res.factors
    assert p.congruence(A, B.T) >= 0.999
    assert res.rel_error < 3 * 1e-3  # the noise floor (noise 1e-3 of the mean magnitude)


def test_weighted_fit_matches_unweighted_for_uniform_weights():
    X, _ = planted((4, 3, 100), 3, seed=2, noise=1e-2)
    a = cpd(X, 3)
    b = cpd(X, 3, weights=np.full(X.shape, 2.0))
    assert abs(a.rel_error - b.rel_error) < 1e-9
    assert 1 - congruence(a.factors[0], b.factors[0]) < 1e-9


def test_weighted_fit_ignores_zero_weight_outliers():
    X, (A, B, C) = planted((4, 4, 200), 3, seed=7)
    W = np.ones(X.shape)
    Xo = X.copy()
    Xo[1, 2, 10:20] += 50.0  # gross outliers ...
    W[1, 2, 10:20] = 0.0  # ... given zero weight
    res = cpd(Xo, 3, weights=W)
    assert 1 - congruence(A, res.factors[0]) < 1e-9
    assert res.rel_error < 1e-10


def test_swamp_gn_recovers_where_als_does_not():
    """6x6, 400 frequencies, modes 1 % apart, noise 1e-3 (see
    [method, section 5](../docs/method.md#5-cpd-algorithms)).

    Plain ALS from an SVD or random start crawls through the swamp and stops at
    1000 iterations with wrong factors; the Gauss-Newton pipeline recovers them.
    (ALS started from the algebraic GEVD solution does recover: the
    initialisation does the heavy lifting there.)
    """
    sw = swamp_system(seed=0)
    X = stack_real_imag(sw.frf.H)
    gn = cpd(X, 6)
    assert sw.congruence(gn.factors[0], gn.factors[1].T) >= 0.999
    for init in ("svd", "random"):
        als = cpd(X, 6, method="als", init=init, max_iter=1000)
        assert sw.congruence(als.factors[0], als.factors[1].T) < 0.999
        assert als.n_iter == 1000 and not als.converged


def test_same_seed_same_result_and_seed_matters_only_through_randomness():
    X, _ = planted((6, 6, 500), 6, seed=11, noise=1e-3)
    a = cpd(X, 6, seed=3)
    b = cpd(X, 6, seed=3)
    for fa, fb in zip(a.factors, b.factors, strict=False):
        np.testing.assert_array_equal(fa, fb)
    assert a.history == b.history


def test_callback_and_history():
    X, _ = planted((5, 5, 100), 5, seed=1, noise=1e-2)
    seen = []
    res = cpd(X, 5, init="random", callback=lambda it, err: seen.append((it, err)))
    assert len(seen) == res.n_iter and len(res.history) == res.n_iter + 1
    assert "relative error" in str(res)
    # without compression (a weighted fit) the objective never increases
    w = cpd(X, 5, init="random", weights=np.ones(X.shape))
    assert all(b <= a * (1 + 1e-12) for a, b in zip(w.history, w.history[1:], strict=False))


def test_given_init():
    X, (A, B, C) = planted((4, 4, 60), 2, seed=4)
    res = cpd(X, 2, init=(A + 0.01, B - 0.01))
    assert res.init == "given" and res.rel_error < 1e-12


def test_core_consistency_exact_model_is_100():
    X, f = planted((4, 4, 50), 3, seed=9)
    assert abs(core_consistency(X, f) - 100.0) < 1e-8


@pytest.mark.parametrize(
    "args, kwargs, exc, match",
    [
        ((np.ones((2, 2)), 1), {}, ValueError, "3-way"),
        ((np.zeros((2, 2, 5)), 1), {}, ValueError, "all zero"),
        ((np.full((2, 2, 5), np.nan), 1), {}, ValueError, "non-finite"),
        ((np.ones((2, 2, 5)), 0), {}, ValueError, "rank must be >= 1"),
        ((np.ones((2, 2, 5)), 1.5), {}, TypeError, "rank must be an integer"),
        ((np.ones((2, 2, 5)) + 0j, 1), {}, TypeError, "X must be real"),
        ((np.ones((2, 2, 5)), 1), {"method": "newton"}, ValueError, "method must be"),
        ((np.ones((2, 2, 5)), 1), {"init": "kmeans"}, ValueError, "init must be"),
        ((np.ones((2, 2, 5)), 1), {"max_iter": 0}, ValueError, "max_iter must be >= 1"),
        ((np.ones((2, 2, 5)), 1), {"tol": -1.0}, ValueError, "tol must be >= 0"),
        ((np.ones((2, 2, 5)), 1), {"weights": np.ones((2, 2))}, ValueError,
         "weights must have the shape"),
        ((np.ones((2, 2, 5)), 1), {"weights": -np.ones((2, 2, 5))}, ValueError, "non-negative"),
        ((np.ones((2, 2, 5)), 1), {"weights": np.zeros((2, 2, 5))}, ValueError, "leave nothing"),
        ((np.ones((2, 2, 5)), 1), {"seed": -1}, ValueError, "seed must be >= 0"),
        ((np.ones((2, 2, 5)), 1), {"init": (np.ones((3, 1)), np.ones((2, 1)))}, ValueError,
         "init factors must have shapes"),
    ],
)
def test_errors(args, kwargs, exc, match):
    with pytest.raises(exc, match=match):
        cpd(*args, **kwargs)


@pytest.mark.parametrize("shape, r", [pytest.param((12, 12, 3000), 12, marks=pytest.mark.slow),
                                      ((6, 6, 800), 6), ((2, 2, 500), 2)])
def test_reported_error_is_the_full_data_error(shape, r):
    X, _ = planted(shape, r, seed=21, noise=1e-3)
    res = cpd(X, r)
    explicit = np.linalg.norm(X - reconstruct(res.factors)) / np.linalg.norm(X)
    assert res.rel_error == pytest.approx(explicit, rel=1e-9)
    w = cpd(X, r, weights=np.ones(X.shape))
    assert w.rel_error == pytest.approx(
        np.linalg.norm(X - reconstruct(w.factors)) / np.linalg.norm(X), rel=1e-9)


def _assemble(mv, I, J, r):
    """Assemble a Gramian column by column from its matrix-free products (the test oracle)."""
    P = (I + J) * r
    E = np.eye(P)
    yA, yB = mv(E[:, : I * r].reshape(P, I, r), E[:, I * r:].reshape(P, J, r))
    S = np.concatenate([yA.reshape(P, I * r), yB.reshape(P, J * r)], axis=1)
    return 0.5 * (S + S.T)


def test_structured_gramian_matches_matrix_free_products():
    from frfdecouple.solver._gn import _structured_matvec, structured_gramian

    rng = np.random.default_rng(0)
    A, B, C = rng.standard_normal((4, 3)), rng.standard_normal((5, 3)), rng.standard_normal((30, 3))
    CtC = C.T @ C
    S = structured_gramian(A, B, CtC)
    S2 = _assemble(_structured_matvec(A, B, CtC), 4, 5, 3)
    np.testing.assert_allclose(S, S2, rtol=1e-12, atol=1e-12 * np.abs(S).max())
    # and it is the Schur complement of the explicit Jacobian's Gram matrix
    J = []
    for M in (A, B, C):
        for idx in np.ndindex(M.shape):
            dM = [np.zeros_like(A), np.zeros_like(B), np.zeros_like(C)]
            k = [A is M, B is M, C is M].index(True)
            dM[k][idx] = 1.0
            f = [dM[0] if k == 0 else A, dM[1] if k == 1 else B, dM[2] if k == 2 else C]
            J.append(reconstruct(f).ravel())
    J = np.array(J).T
    G = J.T @ J
    p = (4 + 5) * 3
    schur = G[:p, :p] - G[:p, p:] @ np.linalg.solve(G[p:, p:], G[p:, :p])
    np.testing.assert_allclose(S, schur, rtol=1e-9, atol=1e-9 * np.abs(S).max())


@pytest.mark.parametrize("block_bytes", [None, 1, 3000])
def test_weighted_gramian_is_the_schur_complement_of_the_weighted_jacobian(
        block_bytes, monkeypatch):
    import frfdecouple.solver._gn as gn
    from frfdecouple.solver._gn import WeightedData

    if block_bytes is not None:  # accumulated over blocks of 1 and of 4 frequency rows
        monkeypatch.setattr(gn, "GRAMIAN_BLOCK_BYTES", block_bytes)

    rng = np.random.default_rng(1)
    A, B, C = rng.standard_normal((3, 2)), rng.standard_normal((4, 2)), rng.standard_normal((7, 2))
    W = rng.uniform(0.2, 2.0, (3, 4, 7))
    data = WeightedData(rng.standard_normal((3, 4, 7)), W)
    S = data.gramian(A, B, C)
    J = []
    for k, M in enumerate((A, B, C)):
        for idx in np.ndindex(M.shape):
            f = [A, B, C]
            f = [np.zeros_like(x) if n == k else x for n, x in enumerate(f)]
            f[k][idx] = 1.0
            J.append((W * reconstruct(f)).ravel())
    J = np.array(J).T
    G = J.T @ J
    p = (3 + 4) * 2
    schur = G[:p, :p] - G[:p, p:] @ np.linalg.solve(G[p:, p:], G[p:, :p])
    np.testing.assert_allclose(S, schur, rtol=1e-8, atol=1e-8 * np.abs(S).max())


@pytest.mark.parametrize("seed", [1, 2, 4])
@pytest.mark.parametrize("weighted", [False, True])
def test_fit_of_an_undetermined_scale_does_not_overflow(seed, weighted):
    # a rank-1 fit of a noisy 1 x 8 plant: the Gramian's diagonal entry of the free scale is
    # about 0; a damping floor relative to the largest entry keeps the trial steps finite
    # (an absolute floor of 1e-300 let these seeds overflow in 30 rejected trial steps)
    rng = np.random.default_rng(seed)
    f = np.linspace(1.0, 100.0, 200)
    H = rng.standard_normal((1, 8))[:, :, None] / (1 + 1j * f / 10.0)
    H = H + 1e-3 * (rng.standard_normal(H.shape) + 1j * rng.standard_normal(H.shape))
    X = np.concatenate([H.real, H.imag], axis=2)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        res = cpd(X, 1, weights=np.ones(X.shape) if weighted else None)
    # the rank-1 least-squares optimum is the leading singular pair of the 8 x 400 unfolding
    sv = np.linalg.svd(X.reshape(8, -1), compute_uv=False)
    assert res.rel_error == pytest.approx(np.sqrt(np.sum(sv[1:] ** 2) / np.sum(sv**2)), rel=1e-6)


def test_weighted_matrix_free_product_equals_the_assembled_gramian():
    from frfdecouple.solver._gn import WeightedData

    rng = np.random.default_rng(3)
    I, J, K, r = 4, 5, 30, 3
    data = WeightedData(rng.standard_normal((I, J, K)), rng.uniform(0.2, 2.0, (I, J, K)))
    A, B, C = rng.standard_normal((I, r)), rng.standard_normal((J, r)), rng.standard_normal((K, r))
    S = data.gramian(A, B, C)
    mv = data.schur_matvec(A, B, C)
    for _ in range(3):
        v = rng.standard_normal((I + J) * r)
        yA, yB = mv(v[: I * r].reshape(I, r), v[I * r:].reshape(J, r))
        np.testing.assert_allclose(np.concatenate([yA.ravel(), yB.ravel()]), S @ v,
                                   rtol=1e-10, atol=1e-10 * np.abs(S @ v).max())


def test_weighted_fit_by_pcg_reaches_the_dense_optimum():
    # above DENSE_MAX_PARAMS the weighted Levenberg-Marquardt uses the matrix-free product and
    # PCG; forced here on a small planted problem, it must find the same optimum
    from frfdecouple.solver._gn import WeightedData, lm_vp

    X, _ = planted((6, 7, 200), 3, seed=5, noise=1e-2)
    rng = np.random.default_rng(5)
    W = rng.uniform(0.3, 3.0, X.shape)
    A0, B0 = rng.standard_normal((6, 3)), rng.standard_normal((7, 3))
    dense = lm_vp(WeightedData(X, W), A0, B0, max_iter=300, tol=1e-12)
    free = lm_vp(WeightedData(X, W), A0, B0, max_iter=300, tol=1e-12, dense_max=0)
    assert dense.converged and free.converged
    assert free.history[-1] == pytest.approx(dense.history[-1], rel=1e-8)
    assert 1 - congruence(dense.A, free.A) < 1e-8 and 1 - congruence(dense.B, free.B) < 1e-8


def test_unweighted_fit_by_pcg_reaches_the_dense_optimum():
    # above STRUCTURED_DENSE_MAX_PARAMS the unweighted Levenberg-Marquardt solves its step by PCG
    # on the structured product; both ways must reach the same optimum from the same start
    from frfdecouple.solver._gn import STRUCTURED_DENSE_MAX_PARAMS, UnweightedData, lm_vp

    X, (A, B, _) = planted((9, 8, 300), 4, seed=7, noise=1e-3)
    assert (9 + 8) * 4 <= STRUCTURED_DENSE_MAX_PARAMS  # the default: assembled here
    rng = np.random.default_rng(7)
    A0, B0 = rng.standard_normal((9, 4)), rng.standard_normal((8, 4))
    dense = lm_vp(UnweightedData(X), A0, B0, max_iter=300, tol=1e-12)
    free = lm_vp(UnweightedData(X), A0, B0, max_iter=300, tol=1e-12, structured_dense_max=0)
    assert dense.converged and free.converged
    assert free.history[-1] == pytest.approx(dense.history[-1], rel=1e-8)
    assert 1 - congruence(dense.A, free.A) < 1e-8 and 1 - congruence(dense.B, free.B) < 1e-8
    assert 1 - congruence(free.A, A) < 1e-3  # and it is the planted one, to the noise


@pytest.mark.parametrize("shape, r, noise", [
    ((8, 8, 400), 3, 1e-3),   # randomised compression: refined on the full data
    ((8, 8, 400), 3, 0.0),    # the same, exact: the explicit residual below EXPLICIT_BELOW
    ((3, 3, 200), 3, 1e-3),   # Gram square-root core, not refined
    ((2, 2, 500), 2, 0.0),    # Gram square-root core, exact: refined
    ((4, 3, 90), 2, 1e-2),
])
def test_unreported_error_fit_has_the_same_factors(shape, r, noise):
    # the search's entry: the same checks, iterations and factors as cpd, bit for bit; only
    # rel_error comes from the last evaluation, within UnweightedData.resolution of the
    # explicit full-data error
    from frfdecouple.solver._cpd import cpd_unreported_error

    X, _ = planted(shape, r, seed=5, noise=noise)
    a = cpd(X, r, seed=3)
    b = cpd_unreported_error(X, r, seed=3)
    for fa, fb in zip(a.factors, b.factors, strict=True):
        assert np.array_equal(fa, fb)
    assert (a.n_iter, a.converged, a.history, a.init, a.compressed) == (
        b.n_iter, b.converged, b.history, b.init, b.compressed)
    explicit = np.linalg.norm(X - reconstruct(b.factors)) / np.linalg.norm(X)
    assert b.rel_error == pytest.approx(explicit, rel=1e-5, abs=1e-15)
    if noise:
        assert b.rel_error == pytest.approx(a.rel_error, rel=1e-6)


def test_unreported_error_fit_keeps_the_weighted_error_and_the_checks():
    from frfdecouple.solver._cpd import cpd_unreported_error

    X, _ = planted((4, 4, 120), 2, seed=8, noise=1e-3)
    W = np.random.default_rng(2).uniform(0.5, 2.0, X.shape)
    a, b = cpd(X, 2, weights=W), cpd_unreported_error(X, 2, weights=W)
    assert a.rel_error == b.rel_error  # weighted: explicit in both
    assert all(np.array_equal(fa, fb) for fa, fb in zip(a.factors, b.factors, strict=True))
    with pytest.raises(ValueError, match="rank"):
        cpd_unreported_error(X, 0)


def _rowwise_oracle(W2, X, P, Q):
    """The previous weighted ALS row solve (``solver/_als.py`` before the structured
    Gramian): the Khatri-Rao products for a long last mode, einsum otherwise."""
    from frfdecouple.solver._als import symmetric_gram

    r = P.shape[1]
    n, J, K = W2.shape
    if K > 4 * J:
        KR = (P[:, None, :] * Q[None, :, :]).reshape(J * K, r)
        W2f = np.ascontiguousarray(W2).reshape(n, J * K)
        G = symmetric_gram(W2f, KR)
        rhs = (W2f * np.ascontiguousarray(X).reshape(n, J * K)) @ KR
    else:
        G = np.einsum("njk,jr,kr,js,ks->nrs", W2, P, Q, P, Q, optimize=True)
        rhs = np.einsum("njk,jr,kr->nr", W2 * X, P, Q, optimize=True)
    scale = np.maximum(np.einsum("nrr->n", G), 1e-300) * 1e-13
    G = G + scale[:, None, None] * np.eye(r)
    return np.linalg.solve(G, rhs[..., None])[..., 0]


@pytest.mark.parametrize("n, J, K, r", [
    (16, 16, 4000, 16),  # long last mode, large products: the structured Gramian
    (4000, 16, 16, 16),  # the frequency step of a 16 x 16 plant: Khatri-Rao products
    (3, 3, 400, 3),      # small: Khatri-Rao products, as before
    (40, 30, 50, 5),     # neither long nor small: einsum, as before
])
def test_weighted_als_row_solve_equals_the_previous_formula(n, J, K, r, monkeypatch):
    from frfdecouple.solver import _als

    if (n, J, K) == (40, 30, 50):
        monkeypatch.setattr(_als, "ROWWISE_KR_MAX_BYTES", 0.0)
    rng = np.random.default_rng(n + J + K)
    W2 = rng.uniform(0.2, 3.0, (n, J, K))
    X = rng.standard_normal((n, J, K))
    P, Q = rng.standard_normal((J, r)), rng.standard_normal((K, r))
    got, want = _als._rowwise(W2, X, P, Q), _rowwise_oracle(W2, X, P, Q)
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-12 * np.max(np.abs(want)))
    if (n, J, K) in ((3, 3, 400), (40, 30, 50)):  # the branches that did not change
        assert np.array_equal(got, want)


def test_unreported_error_fit_stops_refining_at_its_tolerance():
    # a looser refine_tol stops the full-data refinement sooner (the robust search's
    # SEARCH_REFINE_TOL), from the same compressed fit; the default is cpd's REFINE_TOL
    from frfdecouple.examples import planted_system
    from frfdecouple.solver._cpd import REFINE_TOL, cpd_unreported_error

    frf = planted_system(12, 12, 600, noise=1e-2, cond=10, seed=3).frf
    w = 1.0 / np.maximum(np.linalg.norm(frf.H, axis=(0, 1)), 1e-300)  # a slice weighting
    X = stack_real_imag(frf.H * w)
    tight = cpd_unreported_error(X, 12, refine_tol=REFINE_TOL)
    loose = cpd_unreported_error(X, 12, refine_tol=1e-3)
    assert tight.compressed is not None  # randomised compression: refined on the full data
    assert loose.n_iter < tight.n_iter
    assert loose.history == tight.history[:len(loose.history)]
    assert loose.rel_error == pytest.approx(tight.rel_error, rel=1e-3)
    with pytest.raises(ValueError, match="refine_tol must be > 0, got 0"):
        cpd_unreported_error(X, 12, refine_tol=0.0)


@pytest.mark.parametrize("block", [None, 5000, 100])
def test_explicit_residual_by_row_blocks_is_the_residual(monkeypatch: pytest.MonkeyPatch,
                                                         block: int | None) -> None:
    """Above RESIDUAL_WHOLE_MAX entries the explicit residual is summed over blocks of whole
    rows of the unfolding (uneven last block; a block smaller than one row: one row a block):
    the same sum as the residual formed at once, to rounding."""
    from frfdecouple.solver import _gn

    rng = np.random.default_rng(3)
    I, J, K, r = 40, 41, 1300, 4  # 2.1e6 entries: over RESIDUAL_WHOLE_MAX
    A, B, C = (rng.standard_normal((n, r)) for n in (I, J, K))
    X = np.einsum("ir,jr,kr->ijk", A, B, C, optimize=True) + rng.standard_normal((I, J, K))
    assert X.size > _gn.RESIDUAL_WHOLE_MAX
    if block is not None:
        monkeypatch.setattr(_gn, "RESIDUAL_BLOCK", block)
    data = _gn.UnweightedData(X)
    E = (khatri_rao(A, B) @ C.T).reshape(I, J, K) - X
    want = float(np.sum(np.square(E, dtype=np.longdouble)))
    assert data.residual_norm2(A, B, C) == pytest.approx(want, rel=1e-13)


@pytest.mark.parametrize("r", [1, 2])
def test_small_rank_products_of_the_weighted_gramian_are_einsums_bit_for_bit(r):
    # the weighted Gramian's G_CC^-1 G_CX products of ranks 1 and 2 are formed element-wise
    # (einsum's loops over axes of length 2 were most of a weighted 2 x 2 fit on a long
    # grid); the validation pages' weighted fits of 2 x 2 plants keep their bits only if
    # these are the einsum's numbers exactly, on every layout the Gramian hands over
    from frfdecouple.solver._gn import _small_q

    rng = np.random.default_rng(r)
    for P, Kb, scale in ((2 * r, 1, 1.0), (4 * r, 37, 1e-150), (8, 4000, 1e150), (3, 999, 1.0)):
        G = rng.standard_normal((Kb, r, r)) * scale
        X = rng.standard_normal((P, Kb, r))
        for g in (G, np.ascontiguousarray(G.transpose(0, 2, 1)).transpose(0, 2, 1)):
            want = np.einsum("kst,pkt->pks", g, X)
            np.testing.assert_array_equal(_small_q(g, X), want)
    with pytest.raises(ValueError, match="rank 1 or 2, not 3"):
        _small_q(np.ones((4, 3, 3)), np.ones((2, 4, 3)))


def test_weighted_gramian_of_rank_two_is_the_einsum_gramian_bit_for_bit(monkeypatch):
    # the whole Gramian of a weighted rank-2 fit, element-wise products against the einsum
    import frfdecouple.solver._gn as gn

    rng = np.random.default_rng(7)
    A, B, C = (rng.standard_normal((n, 2)) for n in (2, 3, 500))
    data = gn.WeightedData(rng.standard_normal((2, 3, 500)), rng.uniform(0.1, 3.0, (2, 3, 500)))
    S = data.gramian(A, B, C)
    monkeypatch.setattr(gn, "_small_q", lambda G, X: np.einsum("kst,pkt->pks", G, X))
    np.testing.assert_array_equal(S, data.gramian(A, B, C))
