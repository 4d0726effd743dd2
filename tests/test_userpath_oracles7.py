"""Bit-identity of session 7's user-path changes against the formulas they replace.

The oracles are the previous implementations, kept verbatim: the changed kernels must give
the same bits (the reported numbers of ``decouple`` do not move).
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np
import pytest
from test_userpath_oracles import _transform_stack_oracle

from frfdecouple import FRF, Butterworth, DecouplingWarning, decouple
from frfdecouple._linalg import _NODA_BELOW, _SUPPORT_CUT, perron_root
from frfdecouple.decoupling._result import transform_stack
from frfdecouple.examples import planted_system
from frfdecouple.interaction import _measures
from frfdecouple.interaction._measures import _rho_stats_many, _undecided
from frfdecouple.preprocessing import stack_real_imag


def _undecided_oracle(lower: np.ndarray, upper: np.ndarray, ranks: set[int]) -> np.ndarray:
    """The previous ``_undecided``: one test per rank."""
    lo_s, up_s = np.sort(lower), np.sort(upper)
    need = np.zeros(lower.size, dtype=bool)
    for k in ranks:
        need |= (upper >= lo_s[k]) & (lower <= up_s[k])
    return need


@pytest.mark.parametrize("seed", range(40))
def test_undecided_with_merged_windows_is_the_per_rank_mask(seed):
    rng = np.random.default_rng(seed)
    N = int(rng.integers(2, 400))
    centre = rng.lognormal(0.0, 1.0, N)
    if seed % 3 == 0:  # ties and repeated values
        centre = np.round(centre, 1)
    width = rng.uniform(0.0, 0.5, N) * centre * (seed % 4 != 1)  # some points (width 0)
    lower, upper = centre - width, centre + width
    if seed % 5 == 0:  # zero-diagonal frequencies: infinite bounds
        bad = rng.random(N) < 0.1
        lower[bad], upper[bad] = np.inf, np.inf
    q = lambda p: int(np.floor(p * (N - 1)))  # noqa: E731
    ranks = {q(0.5), min(q(0.5) + 1, N - 1), q(0.9), min(q(0.9) + 1, N - 1), N - 1}
    if seed % 2:
        ranks |= {int(k) for k in rng.integers(0, N, 3)}
    assert np.array_equal(_undecided(lower, upper, ranks), _undecided_oracle(lower, upper, ranks))


def _perron_root_oracle(A: Any, *, rtol: float = 1e-12, max_iter: int = 300) -> np.ndarray:
    """The previous ``perron_root`` loop (support cut against the largest entry of each row)."""
    A = np.asarray(A, dtype=float)
    batch = A.shape[:-2]
    _, expo = np.frexp(A.max(axis=(-2, -1)))
    unit = np.ldexp(1.0, np.clip(expo, -1021, 1023))
    A = A / unit[..., None, None]
    n = A.shape[-1]
    M = A.reshape(-1, n, n)
    out = np.empty(M.shape[0])
    active = np.arange(M.shape[0])
    Ma = M
    x = np.ones((M.shape[0], n))
    live = np.ones(M.shape[0], dtype=bool)
    eye = np.eye(n)
    tiny = np.finfo(float).tiny
    for _ in range(max_iter):
        Ax = np.matmul(Ma, x[:, :, None])[:, :, 0]
        ratio = Ax / x
        upper = ratio.max(axis=1)
        lower = ratio.min(axis=1)
        keep = x >= _SUPPORT_CUT * x.max(axis=1, keepdims=True)
        cut = ~keep.all(axis=1)
        if cut.any():
            xs = np.where(keep[cut], x[cut], 0.0)
            Axs = np.matmul(Ma[cut], xs[:, :, None])[:, :, 0]
            with np.errstate(divide="ignore", invalid="ignore"):
                ratio = np.where(keep[cut], Axs / np.where(keep[cut], xs, 1.0), np.inf)
            lower[cut] = np.maximum(lower[cut], ratio.min(axis=1))
        gap = upper - lower
        done = (gap <= rtol * upper) & live
        if done.any():
            out[active[done]] = 0.5 * (upper[done] + lower[done])
            live &= ~done
            if not live.any():
                break
            if live.sum() <= 0.5 * live.size:
                active, Ma, x, Ax = active[live], Ma[live], x[live], Ax[live]
                upper, lower, gap = upper[live], lower[live], gap[live]
                live = np.ones(active.size, dtype=bool)
        shift = np.maximum(0.5 * (upper + lower), tiny)
        x = Ax / shift[:, None] + x
        near = (gap <= _NODA_BELOW * upper) & live
        if near.any():
            with np.errstate(all="ignore"):
                D = upper[near, None, None] * eye - Ma[near]
                try:
                    y = np.linalg.solve(D, x[near, :, None])[:, :, 0]
                except np.linalg.LinAlgError:
                    # session 15: the regular matrices solved, the singular ones keep the
                    # power step (every matrix of the stack kept it before, so a root's last
                    # digits depended on the other matrices of its stack)
                    y = x[near].copy()
                    reg = np.linalg.slogdet(D)[0] != 0
                    if reg.any():
                        y[reg] = np.linalg.solve(D[reg], x[near][reg][:, :, None])[:, :, 0]
            y = np.abs(y)
            bad = ~np.isfinite(y).all(axis=1)
            if bad.any():
                y[bad] = x[near][bad]
            x[near] = y
        x /= x.max(axis=1, keepdims=True)
        np.maximum(x, 1e-150, out=x)
    else:
        if live.any():
            out[active[live]] = np.max(np.abs(np.linalg.eigvals(Ma[live])), axis=1)
    return np.asarray(out.reshape(batch) * unit)


@pytest.mark.parametrize("n", [3, 4, 8, 16])
def test_perron_root_bits_equal_the_previous_loop(n):
    rng = np.random.default_rng(n)
    dense = rng.random((60, n, n))
    sparse = dense * (rng.random((60, n, n)) < 0.3)  # reducible ones: the support cut
    tri = np.triu(dense[:20])  # triangular: Perron vectors with zeros
    block = dense[:20].copy()
    block[:, : n // 2, n // 2:] = 0.0
    scaled = dense[:20] * np.logspace(-200, 200, 20)[:, None, None]
    for A in (dense, sparse, tri, block, scaled, np.zeros((3, n, n))):
        got, want = perron_root(A), _perron_root_oracle(A)
        assert np.array_equal(got, want, equal_nan=True)


def test_transform_stack_in_scratch_memory_gives_the_same_bits():
    for n_out, n_in, r, n_freq in ((6, 6, 6, 300), (6, 4, 4, 200), (4, 6, 4, 200),
                                   (5, 5, 3, 100), (1, 1, 1, 30)):
        frf = planted_system(n_out, n_in, n_freq, noise=1e-3, cond=5.0, seed=2).frf
        rng = np.random.default_rng(n_out + n_in)
        for b in sorted({r, n_in}):
            L, R = rng.standard_normal((r, n_out)), rng.standard_normal((n_in, b))
            scratch = np.full(r * n_in * 2 * n_freq, np.nan)
            mag = np.empty((r, b, n_freq))
            got = transform_stack(L, frf.H, R, magnitudes=mag, scratch=scratch)
            want = _transform_stack_oracle(L, frf.H, R)
            assert got.flags.c_contiguous and np.shares_memory(got, scratch)
            assert np.array_equal(got.view(np.float64), want.view(np.float64))
            assert np.array_equal(mag, np.abs(want))
            # a scratch of another size is not used
            other = np.empty(scratch.size + 2)
            again = transform_stack(L, frf.H, R, scratch=other)
            assert not np.shares_memory(again, other)
            assert np.array_equal(again.view(np.float64), want.view(np.float64))


def _fields(d: Any) -> tuple[Any, ...]:
    di = d.diagnostics
    stats = [None if s is None else (dict(s.stats), s.dominant_fraction)
             for s in (di.interaction_before, di.interaction_after)]
    return (d.Ty.tobytes(), d.Tu.tobytes(), d.siso.tobytes(), d.decoupled.H.tobytes(),
            d.rel_error, di.core_consistency, di.max_channel_cosine, di.warnings, stats,
            d.summary())


@pytest.mark.parametrize("case", ["square", "nonsquare", "rank", "band", "weighted", "weighting"])
def test_decouple_is_unchanged_by_the_given_up_tensor(case, monkeypatch):
    """The decoupled plant formed in the fit's stacked tensor (square plants on their whole
    grid) gives every field and the summary of the plant formed in a fresh stack."""
    shape = {"nonsquare": (6, 4)}.get(case, (6, 6))
    p = planted_system(*shape, 400, noise=1e-3, cond=5.0, seed=4)
    kw: dict[str, Any] = {"rank": {"rank": 4}, "band": {"band": (1.0, 30.0)},
                          "weighted": {"weights": "relative"},
                          "weighting": {"weighting": Butterworth(3, 0.5, 20.0)}}.get(case, {})
    import frfdecouple.decoupling._result as result

    monkeypatch.setattr(result, "SCRATCH_MIN", 0)  # the given-up tensor at any size
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        got = decouple(p.frf, **kw)
        fresh = result.transform_stack

        def no_scratch(*a: Any, **k: Any) -> np.ndarray:
            k.pop("scratch", None)
            return fresh(*a, **k)

        monkeypatch.setattr(result, "transform_stack", no_scratch)
        want = decouple(p.frf, **kw)
    assert _fields(got) == _fields(want)


def _root_base(a: np.ndarray) -> Any:
    base = a.base
    while getattr(base, "base", None) is not None:
        base = base.base
    return base


def test_stacked_tensor_is_given_up_by_large_plants(monkeypatch):
    import frfdecouple.decoupling._result as result

    p = planted_system(5, 5, 300, noise=1e-3, cond=5.0, seed=5)
    X = stack_real_imag(p.frf.H)
    assert X.size == 5 * 5 * 2 * 300 and p.frf.H.size < result.SCRATCH_MIN
    small = decouple(p.frf)  # below the threshold: a fresh stack of r + 1 rows
    assert _root_base(small.decoupled.H).size == 6 * 5 * 2 * 300
    monkeypatch.setattr(result, "SCRATCH_MIN", 0)
    large = decouple(p.frf)
    assert _root_base(large.decoupled.H).size == X.size  # the stacked tensor's memory
    assert _fields(large) == _fields(small)
    monkeypatch.setattr(result, "SCRATCH_MIN", 0)
    ranked = decouple(p.frf, rank=3)  # of another size than r n_in 2 n_freq: not used
    assert _root_base(ranked.decoupled.H).size != X.size


@pytest.mark.parametrize(("n", "n_freq"), [(32, 600), (12, 3000)])
def test_compacted_bounds_give_the_exact_statistics(n, n_freq, monkeypatch):
    """Large stacks (the compress path of the bounds, rows of ``_magnitude_rows``): the
    statistics equal those of every exact root."""
    monkeypatch.setattr(_measures, "_ROW_PASS_MIN", 1)
    frf = planted_system(n, n, n_freq, noise=1e-3, cond=10.0, seed=0).frf
    d = decouple(frf)
    for plant in (frf, d.decoupled):
        rho = _measures._interaction_bound(plant, quiet=True)
        (stats, frac, _), = _rho_stats_many([plant], ratio=[False])
        want = _measures.MeasureStats.of(rho)
        assert (stats.median, stats.p90, stats.max) == (want.median, want.p90, want.max)
        assert frac == float(np.mean(rho < 1.0))


def test_zero_diagonal_message_from_the_entries_is_that_of_the_moduli():
    rng = np.random.default_rng(7)
    H = rng.standard_normal((3, 3, 50)) + 1j * rng.standard_normal((3, 3, 50))
    H[1, 1, [4, 9]] = 0.0
    H[2, 2, 9] = -0.0 + 0.0j
    H[0, 0, 20] = 5e-324  # a subnormal entry is not zero, nor is its modulus

    frf = FRF(np.arange(1.0, 51.0), H)
    idx = np.arange(3)
    got = _measures._zero_diag_message(frf, frf.H[idx, idx], "x")
    assert got is not None and got == _measures._zero_diag_message(frf, _measures._diag(frf), "x")
    H[0, 0, 20] = 1.0
    with pytest.warns(DecouplingWarning, match=r"\(y2, u2\) is zero at 5 Hz \(2 frequency"):
        _measures.interaction_summary(FRF(frf.freq, H))


@pytest.mark.parametrize(("n", "n_freq", "seed"), [(8, 2000, 0), (5, 300, 1), (12, 900, 2)])
def test_finish_order_statistics_are_those_of_order_stats(n, n_freq, seed):
    """finish() reads the order statistics from the exact roots of wanted() and its sorted
    bounds: the values of the general _order_stats on the same bounds."""
    frf = planted_system(n, n, n_freq, noise=1e-3, cond=5.0, seed=seed).frf
    for plant in (frf, decouple(frf).decoupled):
        st = _measures._RhoBounds(plant, tail=True, ratio=False)
        _measures._group_bounds([st])
        idx = st.wanted()
        st.known[idx] = _measures._perron_of(st.matrices(idx))
        stats, _, _ = st.finish()
        want = _measures._order_stats(st.lower, st.upper, st.ranks, lambda i, k=st.known: k[i])
        N = st.N
        assert stats.median == _measures._quantile_ranked(want, N, 0.5)
        assert stats.p90 == _measures._quantile_ranked(want, N, 0.9)
        assert stats.max == want[N - 1]
        rho = _measures._interaction_bound(plant, quiet=True)
        full = _measures.MeasureStats.of(rho)
        assert (stats.median, stats.p90, stats.max) == (full.median, full.p90, full.max)
