"""The robust search's shared precomputation: the same results as computing everything anew.

Each weighting strategy's stacked tensor is built once for its first fit and its restarts,
the slice weights are computed per frequency, the ``"relative"`` smoothing without copies,
the weighted Gauss-Newton's per-frequency Gram matrices from their distinct columns (and kept
for the next call at the same point), and the identity candidate is scored on the band's plant
itself. Each is checked against the direct computation it replaces.
"""

from __future__ import annotations

import numpy as np
import pytest

import frfdecouple as fd
from frfdecouple import FRF
from frfdecouple.decoupling import _candidates
from frfdecouple.decoupling._tensor import StackedFit, fit_tensor, stack_for_fit
from frfdecouple.examples import planted_system
from frfdecouple.preprocessing import slice_weighting, strategy_weights
from frfdecouple.preprocessing._strategies import _normalised, _smooth_log
from frfdecouple.solver._diagnostics import khatri_rao
from frfdecouple.solver._gn import WeightedData


def _plant(n: int = 4, n_freq: int = 120, seed: int = 0) -> FRF:
    return planted_system(n, n, n_freq, noise=1e-3, seed=seed).frf


# -- the stacked tensor, built once ------------------------------------------------------------
@pytest.mark.parametrize("weighted", [False, True])
def test_fit_of_a_given_stack_is_the_fit_of_the_rebuilt_one(weighted: bool) -> None:
    frf = _plant()
    entry = strategy_weights(frf, "relative") if weighted else None
    kw = {"band": (2.0, 80.0), "integrator": 0, "weighting": None, "entry_weights": entry}
    stacked = stack_for_fit(frf, 4, **kw)
    for seed, init in ((0, "gevd"), (3, "random")):
        Ty, Tu, res, X, fit_w = fit_tensor(frf, 4, seed=seed, init=init, **kw)
        Ty2, Tu2, res2, X2, fit_w2 = fit_tensor(frf, 4, seed=seed, init=init, stacked=stacked,
                                                **kw)
        assert np.array_equal(Ty, Ty2) and np.array_equal(Tu, Tu2)
        assert res.rel_error == res2.rel_error and X2 is stacked.X
        assert np.array_equal(X, X2) and np.array_equal(fit_w, fit_w2)
    assert (stacked.W is None) == (not weighted)


def test_stack_errors_are_those_of_the_fit() -> None:
    frf = FRF(np.linspace(1.0, 10.0, 5), np.zeros((2, 2, 5), complex))
    with pytest.raises(ValueError, match="all zero over the fit band"):
        stack_for_fit(frf, 2, band=None, integrator=0, weighting=None, entry_weights=None)
    frf = _plant(2, 30)
    with pytest.raises(ValueError, match="zero weight to every frequency"):
        stack_for_fit(frf, 2, band=None, integrator=0, weighting=lambda f: 0 * f,
                      entry_weights=None)


def test_each_strategy_builds_its_stack_once(monkeypatch: pytest.MonkeyPatch) -> None:
    calls: list[bool] = []
    real = _candidates.stack_for_fit

    def counting(*args, **kwargs):  # type: ignore[no-untyped-def]
        calls.append(kwargs["entry_weights"] is not None)
        return real(*args, **kwargs)

    monkeypatch.setattr(_candidates, "stack_for_fit", counting)
    res = fd.robust_decouple(_plant(), restarts=2, refine=False)
    fits = [c for c in res.candidates if c.name.startswith("tensor/")]
    # none, none#1, none#2, slice, slice#1, slice#2, relative: three stacks for seven fits
    assert len(fits) == 7 and all(c.admissible for c in fits)
    assert calls == [False, False, True]


def test_search_result_is_that_of_a_fresh_stack_for_every_fit(
        monkeypatch: pytest.MonkeyPatch) -> None:
    frf = _plant(3, 90, seed=2)
    res = fd.robust_decouple(frf, restarts=2)

    def fresh(state, name, seed, init, *, stacked, **kw):  # type: ignore[no-untyped-def]
        if not isinstance(stacked, str):  # a copy for every fit: none sees another's memory
            stacked = StackedFit(*(None if a is None else np.array(a) for a in stacked))
        return real(state, name, seed, init, stacked=stacked, **kw)

    real = _candidates._fit_one
    monkeypatch.setattr(_candidates, "_fit_one", fresh)
    again = fd.robust_decouple(frf, restarts=2)
    assert [c.name for c in res.candidates] == [c.name for c in again.candidates]
    for a, b in zip(res.candidates, again.candidates, strict=True):
        assert (a.median, a.p90) == (b.median, b.p90) or (np.isnan(a.median)
                                                          and np.isnan(b.median))
    assert np.array_equal(res.best.Ty, again.best.Ty)


def test_a_stack_that_cannot_be_built_fails_every_fit_of_its_strategy(
        monkeypatch: pytest.MonkeyPatch) -> None:
    # a weighted strategy whose stack is refused: its first fit fails, which calls for
    # restarts; they fail for the same reason (never an unweighted fit under its name)
    real = _candidates.stack_for_fit

    def refuse_weighted(*args, **kwargs):  # type: ignore[no-untyped-def]
        if kwargs["entry_weights"] is not None:
            raise ValueError("the entry weights are zero wherever the data are non-zero")
        return real(*args, **kwargs)

    monkeypatch.setattr(_candidates, "stack_for_fit", refuse_weighted)
    res = fd.robust_decouple(_plant(), strategies=("none", "relative"), restarts=2,
                             refine=False, classical=False)
    rows = {c.name: c for c in res.candidates}
    for name in ("tensor/relative", "tensor/relative#1", "tensor/relative#2"):
        assert rows[name].rejected == ("fit failed: the entry weights are zero wherever the "
                                       "data are non-zero")
    assert rows["tensor/none"].admissible


def test_progress_reports_every_row_in_table_order() -> None:
    seen: list[tuple[int, str]] = []
    res = fd.robust_decouple(_plant(), restarts=1,
                             progress=lambda done, total, name: seen.append((done, name)))
    assert seen == [(k + 1, c.name) for k, c in enumerate(res.candidates)]


# -- the weights ------------------------------------------------------------------------------
def _slice_broadcast(H: np.ndarray) -> np.ndarray:
    """The ``"slice"`` weights as defined: per slice, broadcast, normalised over every entry."""
    norm = np.sqrt(np.sum(np.abs(H) ** 2, axis=(0, 1)))
    w = np.where(norm > 0, 1.0 / np.where(norm > 0, norm, 1.0), 0.0)
    return _normalised(np.broadcast_to(w, H.shape).copy())


@pytest.mark.parametrize("shape", [(3, 3, 7), (4, 2, 10), (2, 3, 11), (1, 1, 4)])
def test_slice_weights_are_the_broadcast_definition(shape: tuple[int, int, int]) -> None:
    rng = np.random.default_rng(sum(shape))
    H = rng.standard_normal(shape) + 1j * rng.standard_normal(shape)
    H[:, :, 1] = 0  # an all-zero slice gets weight 0
    frf = FRF(np.arange(1.0, shape[2] + 1), H)
    W = strategy_weights(frf, "slice")
    assert np.array_equal(W, _slice_broadcast(H)) and W.flags.c_contiguous and W.flags.writeable
    assert np.array_equal(slice_weighting(frf, None)(frf.freq), W[0, 0])


def _smooth_reference(freq: np.ndarray, values: np.ndarray, h: float) -> np.ndarray:
    """The moving average over ``[f 2^-h, f 2^h]`` by running sums, positive frequencies only."""
    out = np.array(values, dtype=float)
    pos = freq > 0
    if h <= 0 or not pos.any():
        return out
    fp, vp = freq[pos], values[..., pos]
    lo = np.searchsorted(fp, fp / 2.0**h, side="left")
    hi = np.searchsorted(fp, fp * 2.0**h, side="right")
    csum = np.concatenate([np.zeros(vp.shape[:-1] + (1,)), np.cumsum(vp, axis=-1)], axis=-1)
    out[..., pos] = (csum[..., hi] - csum[..., lo]) / (hi - lo)
    return out


@pytest.mark.parametrize("freq", [np.geomspace(1.0, 100.0, 50), np.linspace(0.0, 50.0, 40),
                                  np.array([0.0, 0.0, 1.0, 2.0, 3.0]), np.zeros(3)])
@pytest.mark.parametrize("h", [1 / 12, 0.5, 0.0])
def test_relative_smoothing_is_the_running_mean(freq: np.ndarray, h: float) -> None:
    rng = np.random.default_rng(freq.size)
    values = np.abs(rng.standard_normal((2, 3, freq.size)))
    got = _smooth_log(freq, values, h)
    assert np.array_equal(got, _smooth_reference(freq, values, h))
    assert not np.shares_memory(got, values)
    # a brute-force mean over each window, to rounding
    if h > 0 and (freq > 0).all():
        for k, f in enumerate(freq):
            inside = (freq >= f / 2.0**h) & (freq <= f * 2.0**h)
            np.testing.assert_allclose(got[..., k], values[..., inside].mean(axis=-1),
                                       rtol=1e-12)


# -- the weighted Gauss-Newton's Gram matrices -------------------------------------------------
def test_per_frequency_gram_matrices_and_their_reuse() -> None:
    rng = np.random.default_rng(5)
    I, J, K, r = 3, 4, 25, 3
    data = WeightedData(rng.standard_normal((I, J, K)), rng.uniform(0.2, 2.0, (I, J, K)))
    A, B = rng.standard_normal((I, r)), rng.standard_normal((J, r))
    M = khatri_rao(A, B)
    G = data._gcc(M)
    W2 = data.W2
    direct = np.einsum("pk,pr,ps->krs", W2, M, M, optimize=True)
    ridge = np.maximum(np.einsum("krr->k", direct), 1e-300) * 1e-13
    np.testing.assert_allclose(G, direct + ridge[:, None, None] * np.eye(r), rtol=1e-12)
    assert np.array_equal(G, G.transpose(0, 2, 1))  # exactly symmetric
    assert data._gcc(M.copy()) is G  # the same point: kept
    G2 = data._gcc(khatri_rao(A + 1.0, B))
    assert G2 is not G and not np.allclose(G2, G)


# -- the identity candidate --------------------------------------------------------------------
def test_identity_is_scored_on_the_plant_itself() -> None:
    frf = _plant(3, 80, seed=4)
    state = _candidates.SearchState(frf, (2.0, 60.0), "rga_number", 100.0)
    row = _candidates.identity_candidate(state, 3)
    G = _candidates.transform_stack(np.eye(3), state._Hb_c, np.eye(3))
    dec = FRF(state.fb, G)
    assert (row.median, row.p90) == fd.interaction.criterion_band_stats(dec, "rga_number")
    assert state._Hb_c.flags.writeable and not state._Hb_ro.flags.writeable


# -- the restarts' budget ----------------------------------------------------------------------
def test_restart_budget_never_binds_on_small_plants_and_is_in_flops() -> None:
    # the validation pages' plants (up to 6 x 8, 237 band frequencies), 8 x 8 and 16 x 16 x
    # 2000: the budget is above max_iter (8 x 8: the dense P^3 / 3 solve; 16 x 16, P = 512:
    # 30 PCG products of 4 P r); 32 x 32 x 10^4: as many iterations as the budget allows
    for n_out, n_in, k in ((2, 2, 1200), (3, 3, 1200), (6, 8, 474), (8, 8, 4000),
                           (16, 16, 4000)):
        assert _candidates.restart_plan(n_out, n_in, k, min(n_out, n_in), 500)[0] == 500
    n, per = _candidates.restart_plan(8, 8, 4000, 8, 500)
    assert (16 * 8) ** 3 / 3 < per < 1.5 * (16 * 8) ** 3 / 3  # the solve, and the core passes
    n, per = _candidates.restart_plan(16, 16, 4000, 16, 500)
    assert per == pytest.approx(30 * 4 * 512 * 16, rel=0.5)
    n, per = _candidates.restart_plan(32, 32, 20000, 32, 500)
    assert n == int(_candidates.RESTART_MAX_FLOPS // per) < 500
    assert _candidates.restart_plan(64, 64, 20000, 64, 500)[0] == _candidates.RESTART_MIN_ITER
    assert _candidates.restart_plan(16, 16, 4000, 16, 5)[0] == 5  # never above max_iter


def test_restart_stopped_by_its_budget_stays_a_candidate_and_is_said(
        monkeypatch: pytest.MonkeyPatch) -> None:
    frf = _plant()
    monkeypatch.setattr(_candidates, "RESTART_MAX_FLOPS", 1.0)
    monkeypatch.setattr(_candidates, "RESTART_MIN_ITER", 1)
    res = fd.robust_decouple(frf, restarts=2, refine=False)
    names = [c.name for c in res.candidates]
    assert {"tensor/none#1", "tensor/none#2", "tensor/slice#1", "tensor/slice#2"} <= set(names)
    notes = " ".join(res.best.diagnostics.notes)
    assert "the budget of a restart (1 Gauss-Newton iteration of about" in notes
    assert "stopped tensor/none#1, tensor/none#2 before convergence" in notes
    assert res.candidate("tensor/none").admissible and res.candidate("tensor/none#1").admissible
    # max_iter given by the user: the restarts run to the user's stopping rule, unbudgeted
    free = fd.robust_decouple(frf, restarts=2, refine=False,
                              decouple_options={"max_iter": 500})
    assert "the budget of a restart" not in " ".join(free.best.diagnostics.notes)
    free_rows = {c.name: c for c in free.candidates}
    capped = {c.name: c for c in res.candidates}
    assert free_rows["tensor/none#1"].median < capped["tensor/none#1"].median


def test_weighted_gradient_after_the_residual_at_the_same_point_is_the_same() -> None:
    rng = np.random.default_rng(6)
    I, J, K, r = 3, 4, 20, 2
    X, W = rng.standard_normal((I, J, K)), rng.uniform(0.2, 2.0, (I, J, K))
    A, B, C = rng.standard_normal((I, r)), rng.standard_normal((J, r)), rng.standard_normal((K, r))
    fresh = WeightedData(X, W).gradient(A, B, C)
    data = WeightedData(X, W)
    data.residual_norm2(A, B, C)
    kept = data.gradient(A, B, C)  # from the kept weighted residual
    assert all(np.array_equal(a, b) for a, b in zip(fresh, kept, strict=True))
    data.residual_norm2(A, B, C)
    moved = data.gradient(A, B, 2 * C)  # another point: computed anew
    again = WeightedData(X, W).gradient(A, B, 2 * C)
    assert all(np.array_equal(a, b) for a, b in zip(moved, again, strict=True))
    # the gradient is that of 0.5 ||W (X - [[A, B, C]])||^2, by central differences
    def f(A_: np.ndarray) -> float:
        return 0.5 * WeightedData(X, W).residual_norm2(A_, B, C)
    h, num = 1e-6, np.zeros_like(A)
    for idx in np.ndindex(A.shape):
        d = np.zeros_like(A)
        d[idx] = h
        num[idx] = (f(A + d) - f(A - d)) / (2 * h)
    np.testing.assert_allclose(kept[0], num, rtol=1e-6, atol=1e-8)


@pytest.mark.parametrize("half", [False, True])
def test_symmetric_gram_is_the_weighted_gram_of_every_row(half: bool,
                                                          monkeypatch: pytest.MonkeyPatch) -> None:
    from frfdecouple.solver import _als

    if half:  # the r (r + 1) / 2 distinct columns only, whatever the size
        monkeypatch.setattr(_als, "SYMMETRIC_GRAM_MIN", 0.0)
    rng = np.random.default_rng(7)
    W, M = rng.uniform(0.1, 2.0, (9, 40)), rng.standard_normal((40, 4))
    G = _als.symmetric_gram(W, M)
    np.testing.assert_allclose(G, np.einsum("np,pr,ps->nrs", W, M, M, optimize=True),
                               rtol=1e-12)
    assert np.array_equal(G, G.transpose(0, 2, 1))


def test_weighted_als_with_half_gramians_fits_the_weighted_optimum(
        monkeypatch: pytest.MonkeyPatch) -> None:
    from frfdecouple.solver import _als

    rng = np.random.default_rng(8)
    A, B, C = rng.standard_normal((4, 3)), rng.standard_normal((5, 3)), rng.standard_normal((90, 3))
    X = np.einsum("ir,jr,kr->ijk", A, B, C, optimize=True)
    W = rng.uniform(0.5, 2.0, X.shape)
    full = fd.cpd(X, 3, weights=W, method="als", max_iter=400, tol=1e-14)
    monkeypatch.setattr(_als, "SYMMETRIC_GRAM_MIN", 0.0)
    half = fd.cpd(X, 3, weights=W, method="als", max_iter=400, tol=1e-14)
    assert full.rel_error < 1e-8 and half.rel_error < 1e-8  # exact data: the planted model
    np.testing.assert_allclose(half.rel_error, full.rel_error, atol=1e-10)


# -- the paired Gram matrices of the stacked real and imaginary parts ------------------------
def _paired_data(I: int, J: int, K: int, r: int, seed: int = 11
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Data and weights as ``stack_for_fit`` stacks them: ``W = [W_f, W_f]`` along ``K``."""
    rng = np.random.default_rng(seed)
    A, B = rng.standard_normal((I, r)), rng.standard_normal((J, r))
    X = np.einsum("ir,jr,kr->ijk", A, B, rng.standard_normal((K, r)), optimize=True)
    X += 0.05 * rng.standard_normal(X.shape)
    Wf = rng.uniform(0.2, 2.0, (I, J, K // 2))
    return X, np.concatenate([Wf, Wf], axis=2), A, B


def test_paired_gram_matrices_are_the_whole_product(monkeypatch: pytest.MonkeyPatch) -> None:
    """Above SYMMETRIC_GRAM_MIN the Gram matrices of rows k and k + K/2 (the same weights) are
    computed once: the same matrices, C and inverses as the whole product, to rounding."""
    from frfdecouple.solver import _gn

    X, W, A, B = _paired_data(4, 5, 60, 3)
    M = khatri_rao(A, B)
    whole = WeightedData(X, W)
    assert whole._half(3) is None  # 4 * 5 * 60 * 9 multiply-adds: below, the whole product
    G0, C0 = whole._gcc(M), whole.project_C(A, B)
    inv0 = whole._gcc_inv(M)
    monkeypatch.setattr(_gn, "SYMMETRIC_GRAM_MIN", 0.0)
    paired = WeightedData(X, W)
    assert paired._half(3) == 30
    Gh, is_paired = paired._gcc_pair(M)
    assert is_paired and Gh.shape == (30, 3, 3)
    np.testing.assert_allclose(paired._gcc(M), G0, rtol=1e-13)
    np.testing.assert_allclose(paired.project_C(A, B), C0, rtol=1e-11, atol=1e-13)
    np.testing.assert_allclose(paired._gcc_inv(M), inv0, rtol=1e-11, atol=1e-13)
    # weights whose halves differ: never paired
    W2 = W.copy()
    W2[0, 0, -1] *= 1.5
    assert WeightedData(X, W2)._half(3) is None


def test_relative_weights_are_the_where_formula_bit_for_bit() -> None:
    """The in-place ``"relative"`` weights are the where/where/divide formula's, normalised by
    the median of the positive ones (the formula kept here as the oracle)."""
    rng = np.random.default_rng(21)
    f = np.concatenate([[0.0], np.logspace(0, 2, 79)])
    H = rng.standard_normal((3, 4, 80)) + 1j * rng.standard_normal((3, 4, 80))
    H[0, 1, :30] = 0.0
    H[:, :, 40] = 0.0
    frf = FRF(f, H)
    for window, floor in ((1.0 / 12.0, 0.1), (0.0, 0.1), (0.25, 1e-9)):
        m = _smooth_log(f, np.abs(H), window)
        den = np.maximum(m, floor * np.sqrt(np.mean(m**2, axis=(0, 1))))
        with np.errstate(divide="ignore"):
            W = np.where(den > 0, 1.0 / np.where(den > 0, den, 1.0), 0.0)
        W = W / float(np.median(W[W > 0]))
        got = strategy_weights(frf, "relative", window=window, floor=floor)
        assert got.tobytes() == W.tobytes() and got.flags.c_contiguous
    # _normalised leaves the caller's array alone unless told otherwise
    A = rng.uniform(0.0, 2.0, (2, 3, 5))
    before = A.copy()
    out = _normalised(A)
    assert np.array_equal(A, before) and out is not A
    assert _normalised(A, in_place=True) is A
    assert np.array_equal(A, out)


def test_batched_weighted_gramian_is_the_einsum_one(monkeypatch: pytest.MonkeyPatch) -> None:
    """From GRAMIAN_BATCHED_MIN_PARAMS parameters on, G_CC^-1 G_CX by batched matrix products
    and the Schur complement by a symmetric rank-k update through the Cholesky factors of
    G_CC^-1 (the plain product where a factorisation fails): the einsum's Gramian to
    rounding either way; the validation pages' plants (at most 84 parameters) stay below
    the threshold."""
    from frfdecouple.solver import _gn

    assert _gn.GRAMIAN_BATCHED_MIN_PARAMS > 84
    X, W, A, B = _paired_data(4, 5, 60, 3, seed=13)
    data = WeightedData(X, W)
    C = data.project_C(A, B)
    monkeypatch.setattr(_gn, "GRAMIAN_BATCHED_MIN_PARAMS", 10**9)
    loops = data.gramian(A, B, C)
    monkeypatch.setattr(_gn, "GRAMIAN_BATCHED_MIN_PARAMS", 1)
    batched = data.gramian(A, B, C)

    def fail(M: np.ndarray) -> np.ndarray:
        raise np.linalg.LinAlgError("Matrix is not positive definite")

    monkeypatch.setattr(_gn.np.linalg, "cholesky", fail)
    plain = data.gramian(A, B, C)
    for got in (batched, plain):
        np.testing.assert_allclose(got, loops, rtol=1e-12, atol=1e-12 * np.abs(loops).max())
        assert np.array_equal(got, got.T)
    assert not np.array_equal(batched, plain)  # two ways, not one taken twice


def test_batched_weighted_gramian_blocks(monkeypatch: pytest.MonkeyPatch) -> None:
    """The batched Gramian sums blocks of GRAMIAN_BATCHED_BLOCK_BYTES, never fewer than
    ``P / r`` frequency rows (the last block excepted): the one-block sum to rounding."""
    from frfdecouple.solver import _gn

    I, J, K, r = 4, 5, 60, 3
    P = (I + J) * r
    X, W, A, B = _paired_data(I, J, K, r, seed=17)
    data = WeightedData(X, W)
    C = data.project_C(A, B)
    monkeypatch.setattr(_gn, "GRAMIAN_BATCHED_MIN_PARAMS", 1)
    whole = data.gramian(A, B, C)  # 60 rows of 1.9 KiB: one block of 1 MiB
    rows: list[int] = []
    real_syrk = _gn.dsyrk

    def syrk(alpha: float, a: np.ndarray, **kw: object) -> np.ndarray:
        rows.append(a.shape[0] // r)  # a: the (Kb r, P) update of one block
        return real_syrk(alpha, a, **kw)

    monkeypatch.setattr(_gn, "dsyrk", syrk)
    monkeypatch.setattr(_gn, "GRAMIAN_BATCHED_BLOCK_BYTES", 1)  # the floor: P / r rows
    blocked = data.gramian(A, B, C)
    assert rows == [P // r] * (K // (P // r)) + ([K % (P // r)] if K % (P // r) else [])
    np.testing.assert_allclose(blocked, whole, rtol=1e-12, atol=1e-12 * np.abs(whole).max())
    assert np.array_equal(blocked, blocked.T)
    rows.clear()
    monkeypatch.setattr(_gn, "GRAMIAN_BATCHED_BLOCK_BYTES", 8 * 3 * (I + J) * r * r * 20)
    data.gramian(A, B, C)
    assert rows == [20, 20, 20]


def test_weighted_gramian_runs_blas_on_one_thread(monkeypatch: pytest.MonkeyPatch) -> None:
    """The Gramian's many small products run on one BLAS thread (OpenBLAS's threads cost more
    than they gain there), whatever the caller's setting, and give the same bits under it."""
    from threadpoolctl import threadpool_info, threadpool_limits

    from frfdecouple.solver import _gn

    X, W, A, B = _paired_data(6, 7, 80, 8, seed=19)  # P = 104: the batched path
    data = WeightedData(X, W)
    C = data.project_C(A, B)
    seen: list[int] = []
    real_syrk = _gn.dsyrk

    def syrk(alpha: float, a: np.ndarray, **kw: object) -> np.ndarray:
        seen.extend(lib["num_threads"] for lib in threadpool_info()
                    if lib["user_api"] == "blas")
        return real_syrk(alpha, a, **kw)

    monkeypatch.setattr(_gn, "dsyrk", syrk)
    with threadpool_limits(2, user_api="blas"):
        two = data.gramian(A, B, C)
    with threadpool_limits(1, user_api="blas"):
        one = data.gramian(A, B, C)
    assert seen and set(seen) == {1}
    assert np.array_equal(one, two)
    seen.clear()
    monkeypatch.setattr(_gn, "GRAMIAN_ONE_THREAD", False)  # the caller's setting stands
    with threadpool_limits(2, user_api="blas"):
        expect = {lib["num_threads"] for lib in threadpool_info() if lib["user_api"] == "blas"}
        data.gramian(A, B, C)
    assert seen and set(seen) == expect  # two threads where the BLAS has them
