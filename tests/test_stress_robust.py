"""Adversarial pass over the robust search, its refinement, the classical decouplers and compare.

Plants whose answer is known (exactly decouplable ones with real static transforms of known
condition, diagonal plants, plants real at one frequency), plant shapes and options at their
edges, and the honesty of the result: every row of the candidate table recomputed from its
transforms with the public measures, the choice redone by the documented rule, the notes
saying what was skipped and why. ``tests/test_sweep_core.py`` sweeps the options on ordinary
plants; this file does not repeat it.
"""

from __future__ import annotations

import math
import re
import tracemalloc
import warnings
from collections.abc import Iterator

import numpy as np
import pytest

from frfdecouple import (
    FRF,
    apply,
    compare,
    real_approximation,
    robust_decouple,
    static_decouple,
    svd_decouple,
)
from frfdecouple.decoupling import IDENTITY_NOTE
from frfdecouple.interaction import criterion_values


# -- plants ---------------------------------------------------------------------------
def _orthogonal(n: int, rng: np.random.Generator) -> np.ndarray:
    return np.linalg.qr(rng.standard_normal((n, n)))[0]


def _known_transform(n_out: int, r: int, cond: float, rng: np.random.Generator) -> np.ndarray:
    """A real ``(n_out, r)`` matrix of condition number ``cond`` (singular values geometric)."""
    s = np.geomspace(1.0, 1.0 / cond, r)
    return _orthogonal(n_out, rng)[:, :r] @ np.diag(s) @ _orthogonal(r, rng)


def _channels(f: np.ndarray, r: int) -> np.ndarray:
    """``r`` distinct first-order channels with distinct phases, ``(r, n_freq)``."""
    poles = np.geomspace(2.0, 80.0, r)
    return np.stack([(1 + 0.3j * k) / (1 + 1j * f / p) for k, p in enumerate(poles)])


def _exact(n_out: int, n_in: int, r: int | None = None, cond: float = 5.0, n_freq: int = 60,
           seed: int = 0) -> tuple[FRF, np.ndarray, np.ndarray]:
    """``H = Ty diag(s(f)) Tu``, real static ``Ty``, ``Tu`` of condition ``cond``."""
    rng = np.random.default_rng(seed)
    r = min(n_out, n_in) if r is None else r
    f = np.geomspace(1.0, 100.0, n_freq)
    Ty = _known_transform(n_out, r, cond, rng)
    Tu = _known_transform(n_in, r, cond, rng).T
    H = np.einsum("ir,rf,rj->ijf", Ty, _channels(f, r), Tu, optimize=True)
    return FRF(f, H), Ty, Tu


def _noisy(n_out: int, n_in: int, n_freq: int = 50, noise: float = 0.05, seed: int = 1) -> FRF:
    frf, _, _ = _exact(n_out, n_in, n_freq=n_freq, seed=seed)
    rng = np.random.default_rng(seed + 100)
    H = np.asarray(frf.H)
    E = rng.standard_normal(H.shape) + 1j * rng.standard_normal(H.shape)
    return FRF(frf.freq, H + noise * np.abs(H).mean() * E)


def _search(frf: FRF, **kw) -> object:  # type: ignore[no-untyped-def]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return robust_decouple(frf, **kw)


def _column_match(T: np.ndarray, T0: np.ndarray) -> float:
    """``1 -`` the worst |cosine| of a column of ``T`` with its closest column of ``T0``."""
    a = T / np.linalg.norm(T, axis=0)
    b = T0 / np.linalg.norm(T0, axis=0)
    return float(1.0 - np.abs(a.T @ b).max(axis=1).min())


def _offdiagonal(G: np.ndarray) -> float:
    """Largest off-diagonal magnitude of ``G`` relative to its largest entry."""
    return float(np.abs(G - np.diag(np.diag(G))).max() / np.abs(G).max())


# -- 1. plants of every shape with a known answer -------------------------------------------
@pytest.mark.parametrize("shape", [(3, 5), (5, 3)])
def test_non_square_exact_plant_is_recovered_and_the_notes_say_what_was_left_out(shape):
    frf, Ty, Tu = _exact(*shape, cond=10.0)
    res = _search(frf, restarts=1)
    c = res.chosen_candidate
    assert c.median < 1e-12
    assert _column_match(res.best.Ty, Ty) < 1e-12
    assert _column_match(res.best.Tu.T, Tu.T) < 1e-12
    notes = " ".join(res.best.diagnostics.notes)
    assert "the identity is not a candidate" in notes
    assert math.isnan(res.raw_median)
    static = next(x for x in res.candidates if x.strategy == "static")
    assert static.rejected == "needs a square plant decoupled to full rank"


@pytest.mark.parametrize("shape, r", [((4, 4), 2), ((5, 3), 2), ((3, 5), 1)])
def test_rank_below_the_plants_is_recovered_exactly(shape, r):
    frf, Ty, _ = _exact(*shape, r=r, cond=3.0)
    res = _search(frf, decouple_options={"rank": r}, restarts=1)
    assert res.best.rank == r
    assert res.chosen_candidate.median < 1e-12
    assert _column_match(res.best.Ty, Ty) < 1e-12
    svd = next(x for x in res.candidates if x.strategy == "svd")
    assert svd.rejected == f"needs rank = min(n_out, n_in) = {min(shape)}"


@pytest.mark.parametrize("n, cond", [(2, 1.0), (3, 10.0), (4, 30.0), (5, 30.0)])
def test_exact_plant_of_known_condition_is_recovered_to_rounding(n, cond):
    frf, Ty, Tu = _exact(n, n, cond=cond, seed=n)
    res = _search(frf, restarts=1)
    c = res.chosen_candidate
    assert c.admissible and c.median < 1e-12 and c.p90 < 1e-12
    assert _column_match(res.best.Ty, Ty) < 1e-12
    assert _column_match(res.best.Tu.T, Tu.T) < 1e-12
    G = res.best.decoupled.H
    assert max(_offdiagonal(G[:, :, k]) for k in range(G.shape[2])) < 1e-11
    assert res.raw_median > 0.1  # the raw plant is coupled


def test_diagonal_plant_is_recognised_as_decoupled():
    f = np.geomspace(1.0, 100.0, 40)
    H = np.zeros((3, 3, f.size), complex)
    for k, g in enumerate(_channels(f, 3)):
        H[k, k] = g * 10.0 ** (3 * k - 3)  # channels in units 1e3 apart
    res = _search(FRF(f, H))
    assert res.chosen == "identity" and res.chosen_candidate.median == 0.0
    assert res.raw_median == 0.0
    assert f"the identity won: {IDENTITY_NOTE}" in res.best.diagnostics.notes
    np.testing.assert_array_equal(res.best.decoupled.H != 0, H != 0)


def test_one_by_one_plant_says_the_refinement_was_skipped():
    """A 1 x 1 plant (or a decoupling to one channel) has no interaction to lower: before the
    fix the refinement was left out without a word."""
    f = np.linspace(1.0, 10.0, 5)
    res = _search(FRF(f, (1 / (1 + 1j * f))[None, None, :]))
    assert res.chosen == "identity" and res.chosen_candidate.median == 0.0
    assert not any(c.strategy == "refine" for c in res.candidates)
    assert any("refinement was skipped: a decoupling to one channel" in n
               for n in res.best.diagnostics.notes)
    res = _search(FRF(f, (1 / (1 + 1j * f))[None, None, :]), refine=False)
    assert not any("refinement" in n for n in res.best.diagnostics.notes)


def test_two_frequencies_are_enough_and_one_is_refused():
    rng = np.random.default_rng(2)
    H = rng.standard_normal((2, 2, 2)) + 1j * rng.standard_normal((2, 2, 2))
    res = _search(FRF(np.array([1.0, 2.0]), H), restarts=0)
    assert res.chosen_candidate.admissible
    with pytest.raises(ValueError, match=r"^the data hold 1 frequency; a rank-2 search needs "
                                         r"at least 2$"):  # it said "band None contains 1
        robust_decouple(FRF(np.array([1.0]), H[:, :, :1]))  # frequencies"
    with pytest.raises(ValueError, match=r"^band \(1.0, 2.0\) Hz contains 2 frequencies; a "
                                         r"rank-3 search needs at least 3$"):
        robust_decouple(FRF(np.array([1.0, 2.0, 3.0]), np.ones((3, 3, 3)) + 0j),
                        band=(1.0, 2.0))
    frf = _noisy(2, 2)
    f = frf.freq
    with pytest.raises(ValueError, match=r"band \(.*\) Hz contains 1 frequencies; the fit "
                                         r"needs at least 2; widen the band"):
        robust_decouple(frf, band=(f[3] - 1e-6, f[3] + 1e-6))


def test_zero_output_channel_is_not_called_decoupled():
    """A zero output makes ``rho(|E|)`` infinite for every transform (a zero diagonal element):
    before the fix the identity won with median inf and the note said the plant "is already
    as decoupled as a static transform can make it"; nor was the skipped refinement told."""
    frf, _, _ = _exact(3, 3, cond=5.0)
    H = np.array(frf.H)
    H[1] = 0.0
    res = _search(FRF(frf.freq, H))
    assert res.chosen == "identity" and math.isinf(res.chosen_candidate.median)
    notes = res.best.diagnostics.notes
    assert not any(IDENTITY_NOTE in n for n in notes)
    assert any("no admissible candidate has a finite median interaction_bound" in n
               and "decouple_options={'rank': ...}" in n for n in notes)
    assert any("refinement was skipped" in n and "is inf" in n for n in notes)
    # the decoupling it points to: rank 2 has a finite, small interaction
    res2 = _search(FRF(frf.freq, H), decouple_options={"rank": 2})
    assert res2.chosen_candidate.median < 0.5


def test_channel_far_below_the_others_is_decoupled_as_an_ordinary_one():
    frf, Ty, _ = _exact(3, 3, cond=5.0)
    H = np.array(frf.H)
    H[1] *= 1e-12
    res = _search(FRF(frf.freq, H), restarts=1)
    assert res.chosen_candidate.median < 1e-12
    Ty_scaled = Ty.copy()
    Ty_scaled[1] *= 1e-12
    assert _column_match(np.diag([1, 1e12, 1]) @ res.best.Ty,
                         np.diag([1, 1e12, 1]) @ Ty_scaled) < 1e-12


@pytest.mark.parametrize("kind", ["symmetric", "noise"])
def test_plants_no_static_transform_decouples_are_never_worse_than_raw(kind):
    rng = np.random.default_rng(5)
    n, N = 3, 60
    A = rng.standard_normal((n, n, N)) + 1j * rng.standard_normal((n, n, N))
    if kind == "symmetric":
        A = A + A.transpose(1, 0, 2)
    else:
        A *= 1e-3
    res = _search(FRF(np.linspace(1.0, 100.0, N), A))
    assert res.chosen_candidate.median <= res.raw_median
    assert res.chosen_candidate.p90 <= res.raw_p90 * (1 + 1e-12) or res.chosen == "identity"


# -- 2. options at their edges ------------------------------------------------------------
@pytest.mark.parametrize("band, match", [
    ((50.0, 10.0), r"band must satisfy low < high, got \(50, 10\) Hz"),
    ((10.0, 10.0), r"band must satisfy low < high"),
    ((math.nan, 10.0), r"band low edge must be finite, got nan"),
    ((1.0, math.inf), r"band high edge must be finite, got inf"),
    ((200.0, 300.0), r"band \(200, 300\) Hz lies outside the data"),
])
def test_band_edges_are_refused_by_name(band, match):
    with pytest.raises(ValueError, match=match):
        robust_decouple(_noisy(2, 2), band=band)


def test_band_at_and_beyond_the_grid_edges_is_the_whole_grid():
    frf = _noisy(2, 2)
    f = frf.freq
    a = _search(frf, restarts=0)
    b = _search(frf, band=(float(f[0]), float(f[-1])), restarts=0)
    c = _search(frf, band=(0.5 * float(f[0]), 2.0 * float(f[-1])), restarts=0)
    for r in (b, c):
        assert [x.median for x in r.candidates] == [x.median for x in a.candidates]
        np.testing.assert_array_equal(r.best.Ty, a.best.Ty)


@pytest.mark.parametrize("opts, exc, match", [
    ({"max_iter": 0}, ValueError, r"decouple_options\['max_iter'\] must be >= 1, got 0"),
    ({"max_iter": -3}, ValueError, r"decouple_options\['max_iter'\] must be >= 1, got -3"),
    ({"max_iter": 2.5}, TypeError, r"decouple_options\['max_iter'\] must be an integer"),
    ({"tol": -1.0}, ValueError, r"decouple_options\['tol'\] must be >= 0, got -1.0"),
    ({"tol": math.nan}, ValueError, r"decouple_options\['tol'\] must be finite, got nan"),
    ({"tol": "a"}, TypeError, r"decouple_options\['tol'\] must be a real number, got 'a'"),
])
def test_decouple_options_iterations_and_tolerance_are_checked_at_the_boundary(opts, exc,
                                                                               match):
    """Before the fix a bad ``max_iter`` or ``tol`` failed every tensor fit (each row
    "fit failed: ...") and a classical decoupler won by default; ``tol="a"`` escaped as a
    TypeError from inside the first fit."""
    with pytest.raises(exc, match=match):
        robust_decouple(_noisy(2, 2), decouple_options=opts)


def test_valid_iteration_options_still_reach_the_fits():
    res = _search(_noisy(2, 2), decouple_options={"max_iter": np.int64(3), "tol": 0},
                  restarts=0)
    assert res.best.options["decouple_options"]["max_iter"] == 3
    assert all(c.admissible for c in res.candidates if c.strategy == "none")


class _ReversedSet(set):  # type: ignore[type-arg]
    """A set whose iteration order is the reverse of the documented one (as a string set's
    order may be under another hash seed)."""

    def __iter__(self) -> Iterator[str]:
        order = ["none", "slice", "relative", "std", "coherence"]
        return iter(sorted(set.__iter__(self), key=order.index, reverse=True))


def test_a_set_of_strategies_is_searched_in_the_documented_order():
    """A set has no order: before the fix its iteration order (for strings, the hash seed's)
    set the order of the candidates, and with it the ties and the warm start of the
    per-entry weighted fits from "tensor/none"."""
    frf = _noisy(2, 2)
    want = _search(frf, strategies=("none", "slice", "relative"), restarts=0)
    got = _search(frf, strategies=_ReversedSet({"relative", "slice", "none"}), restarts=0)
    assert [c.name for c in got.candidates] == [c.name for c in want.candidates]
    assert [c.median for c in got.candidates] == [c.median for c in want.candidates]
    got = _search(frf, strategies=frozenset({"slice", "none"}), restarts=0)
    assert [c.name for c in got.candidates][1:3] == ["tensor/none", "tensor/slice"]


@pytest.mark.parametrize("strategies, match", [
    (("none", "none"), r"strategies must not repeat a name, got \['none', 'none'\]"),
    (("bogus",), r"unknown weighting strategy 'bogus' in strategies"),
    ({"none", "bogus"}, r"unknown weighting strategy 'bogus' in strategies"),
    (("std",), r"strategy 'std' needs frf.std"),
])
def test_bad_strategies_are_refused_by_name(strategies, match):
    with pytest.raises(ValueError, match=match):
        robust_decouple(_noisy(2, 2), strategies=strategies)


def test_no_strategy_leaves_the_identity_and_the_classical_decouplers():
    res = _search(_noisy(3, 3), strategies=(), refine=False)
    assert [c.strategy for c in res.candidates] == ["identity", "svd", "static"]
    with pytest.raises(ValueError, match="has no candidate to choose from"):
        robust_decouple(_noisy(3, 5), strategies=(), classical=False)


def test_max_cond_is_inclusive_at_its_edge():
    frf = _noisy(2, 2)
    base = _search(frf, strategies=("none",), restarts=0, refine=False, classical=False)
    c = base.candidate("tensor/none")
    edge = max(c.cond_Ty, c.cond_Tu)
    at = _search(frf, strategies=("none",), restarts=0, refine=False, classical=False,
                 max_cond=edge)
    assert at.candidate("tensor/none").admissible
    # below the edge by more than the margin of rounding (COND_RTOL, 1e-12 relative)
    below = _search(frf, strategies=("none",), restarts=0, refine=False, classical=False,
                    max_cond=edge * (1 - 1e-11))
    assert "> max_cond" in (below.candidate("tensor/none").rejected or "")
    one = _search(frf, max_cond=1.0)
    assert max(one.chosen_candidate.cond_Ty, one.chosen_candidate.cond_Tu) <= 1.0 + 1e-12


def test_progress_is_called_once_per_row_with_monotone_counts():
    calls: list[tuple[int, int, str]] = []
    res = _search(_noisy(3, 3), progress=lambda d, t, n: calls.append((d, t, n)))
    assert [c[2] for c in calls] == [c.name for c in res.candidates]
    assert [c[0] for c in calls] == list(range(1, len(res.candidates) + 1))
    totals = [c[1] for c in calls]
    assert totals == sorted(totals) and all(t >= d for d, t, _ in calls)
    assert totals[-1] == len(res.candidates)


def test_a_progress_callback_that_raises_stops_the_search_with_its_error():
    seen: list[int] = []

    def bad(done: int, total: int, name: str) -> None:
        seen.append(done)
        if done == 2:
            raise KeyboardInterrupt("stop")

    with pytest.raises(KeyboardInterrupt, match="stop"):
        robust_decouple(_noisy(2, 2), progress=bad)
    assert seen == [1, 2]


def test_refine_off_and_on():
    frf = _noisy(3, 3)
    off = _search(frf, refine=False)
    on = _search(frf)
    assert not any(c.strategy == "refine" for c in off.candidates)
    assert on.candidates[-1].strategy == "refine"
    assert [c.median for c in on.candidates[:-1]] == [c.median for c in off.candidates]
    assert on.chosen_candidate.median <= off.chosen_candidate.median


# -- 3. honesty of the result -------------------------------------------------------------
def _rule(rows: list) -> object:  # type: ignore[type-arg]
    """The documented choice among the rows before the refinement: the admissible one with
    the smallest median, ties (1e-9 relative, 1e-15 absolute) to the earlier one."""
    best = None
    for c in rows:
        if c.admissible and (best is None or (
                c.median < best.median if math.isinf(best.median)
                else c.median < best.median - (1e-9 * abs(best.median) + 1e-15))):
            best = c
    return best


@pytest.mark.parametrize("shape, criterion, band", [
    ((3, 3), "interaction_bound", None),
    ((3, 3), "gershgorin_row", (5.0, 50.0)),
    ((2, 2), "rga_number", None),
    ((3, 5), "offdiagonal_energy", (3.0, 60.0)),
    ((5, 3), "gershgorin_column", None),
])
def test_every_row_is_its_transforms_scored_by_the_public_measures(shape, criterion, band):
    frf = _noisy(*shape, noise=0.03)
    res = _search(frf, criterion=criterion, band=band, restarts=1)
    mask = np.ones(frf.n_freq, bool) if band is None else frf.band_mask(*band)
    for c in res.candidates:
        if c.Ty is None:
            assert c.rejected and math.isnan(c.median)
            continue
        G = apply(frf, c.Ty, c.Tu).decoupled.H[:, :, mask]
        v = criterion_values(FRF(frf.freq[mask], G), criterion)
        assert c.median == pytest.approx(float(np.median(v)), rel=1e-9, abs=1e-14), c.name
        assert c.p90 == pytest.approx(float(np.percentile(v, 90)), rel=1e-9, abs=1e-14)
    # the choice: the documented rule, then the refinement only if it lowered the median
    rows = [c for c in res.candidates if c.strategy != "refine"]
    start = _rule(rows)
    chosen = res.chosen_candidate
    if chosen.strategy == "refine":
        assert chosen.name == f"refined ({start.name})"
        assert chosen.median < start.median * (1 - 1e-6) - 1e-15
        assert chosen.p90 <= start.p90 * (1 + 1e-12)
    else:
        assert chosen is start
    np.testing.assert_allclose(res.best.decoupled.H,
                               apply(frf, chosen.Ty, chosen.Tu).decoupled.H, rtol=0, atol=0)
    # the summary tells the table, the choice and every note
    text = res.summary()
    assert f"chosen: {res.chosen} (median {chosen.median:.4g}" in text
    for c in res.candidates:
        assert c.name in text
    for n in res.best.diagnostics.notes:
        assert n in text


def _random_exact(shape: tuple[int, int], r: int, seed: int) -> FRF:
    """``Ty diag(s(f)) Tu`` with Gaussian ``Ty``, ``Tu`` and real first-order channels."""
    rng = np.random.default_rng(seed)
    f = np.linspace(1.0, 100.0, 60)
    Ty, Tu = rng.standard_normal((shape[0], r)), rng.standard_normal((r, shape[1]))
    S = np.stack([1 / (1 + 1j * f / p) for p in rng.uniform(2.0, 80.0, r)])
    return FRF(f, np.einsum("ir,rf,rj->ijf", Ty, S, Tu, optimize=True))


@pytest.mark.parametrize("shape, r, seed", [((4, 4), 2, 0), ((3, 5), 3, 7), ((3, 3), 3, 1)])
def test_a_refinement_that_only_rounds_is_not_kept(shape, r, seed):
    """On an exactly decoupled plant the medians are rounding (1e-16): before the fix a
    refinement of 0 iterations "lowered the median from 3.564e-16 to 3.145e-16" (the rounding
    of its re-normalised transforms; 4 x 4 at rank 2, seed 0) and was chosen, though the
    search's own tie margin (1e-15) calls such medians equal."""
    res = _search(_random_exact(shape, r, seed), decouple_options={"rank": r})
    ref = res.candidates[-1]
    assert ref.strategy == "refine"
    start = _rule([c for c in res.candidates if c.strategy != "refine"])
    assert start.median < 1e-13
    assert res.chosen == start.name and ref.rejected is not None
    if ref.median < start.median * (1 - 1e-6):
        assert "the search's margin of a tie" in ref.rejected
    assert not any(n.startswith("direct refinement of Ty, Tu") for n in res.best.diagnostics.notes)
    assert any(n.startswith(f"the direct refinement from {start.name} was not kept")
               for n in res.best.diagnostics.notes)


def test_two_searches_are_bit_identical():
    frf = _noisy(3, 3)
    a, b = _search(frf), _search(frf)
    assert a.chosen == b.chosen
    np.testing.assert_array_equal(a.best.Ty, b.best.Ty)
    np.testing.assert_array_equal(a.best.Tu, b.best.Tu)
    assert [(c.name, c.median, c.p90, c.cond_Ty, c.cond_Tu, c.rejected)
            for c in a.candidates] == [(c.name, c.median, c.p90, c.cond_Ty, c.cond_Tu,
                                        c.rejected) for c in b.candidates]
    assert a.best.diagnostics.notes == b.best.diagnostics.notes


def test_a_long_grid_is_searched_in_bounded_time_and_memory():
    N = 100_000
    f = np.linspace(0.1, 1000.0, N)
    rng = np.random.default_rng(3)
    S = np.stack([1 / (1 + 1j * f / 3), 1 / (1 + 1j * f / 200)])
    M = np.array([[1.0, 0.4], [0.3, 1.0]])
    H = np.einsum("ir,rf,rj->ijf", M, S, M.T, optimize=True)
    H += 1e-3 * (rng.standard_normal(H.shape) + 1j * rng.standard_normal(H.shape))
    tracemalloc.start()
    try:
        res = _search(FRF(f, H), restarts=1)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 40 * H.nbytes  # measured 29x at restarts=2 (the refinement's subset, stacks)
    assert res.seconds < 30.0
    assert res.chosen_candidate.median < 0.1 * res.raw_median


# -- 4. blocks="auto" where no block structure can be looked for ---------------------------
def test_blocks_auto_on_one_channel_returns_the_search():
    """Before the fix the whole search ran and then ``suggest_blocks`` raised ("needs at
    least 2 channels"), losing the result."""
    f = np.linspace(1.0, 10.0, 8)
    res = _search(FRF(f, (1 / (1 + 1j * f))[None, None, :]), blocks="auto")
    assert res.chosen == "identity" and res.blocks is None and res.block_decoupling is None
    assert res.block_reason == ("blocks='auto' kept the diagonal result: a 1 x 1 plant has "
                                "one channel, so no blocks")
    assert res.block_reason in res.summary()


def test_blocks_auto_on_a_band_too_short_for_block_fits_returns_the_search():
    frf, _, _ = _exact(4, 4, r=2)
    f = frf.freq
    res = _search(frf, band=(float(f[3]), float(f[4])), decouple_options={"rank": 2},
                  blocks="auto")
    assert res.chosen_candidate.admissible and res.blocks is None
    assert res.block_reason.startswith("blocks='auto' kept the diagonal result: "
                                       "suggest_blocks could not run here: band")
    assert "contains 2 frequencies" in res.block_reason


# -- 5. the classical decouplers and compare -------------------------------------------------
@pytest.mark.parametrize("shape", [(3, 5), (5, 3), (3, 3), (1, 4), (1, 1)])
def test_svd_decoupler_diagonalises_a_plant_real_at_its_frequency(shape):
    rng = np.random.default_rng(sum(shape))
    f = np.linspace(1.0, 100.0, 30)
    H = rng.standard_normal(shape + (30,)) + 1j * rng.standard_normal(shape + (30,))
    k = 11
    H[:, :, k] = H[:, :, k].real
    d = svd_decouple(FRF(f, H), float(f[k]) + 0.4)  # the nearest grid frequency is used
    assert d.options["at_used"] == f[k]
    G = d.decoupled.H[:, :, k]
    assert G.shape == (min(shape),) * 2
    if min(shape) > 1:
        assert _offdiagonal(G) < 1e-14
        # and the singular values of H(f0) are the diagonal's magnitudes
        s = np.linalg.svd(H[:, :, k].real, compute_uv=False)
        np.testing.assert_allclose(np.sort(np.abs(np.diag(G)) * _scales(d)), np.sort(s),
                                   rtol=1e-12)


def _scales(d) -> np.ndarray:  # type: ignore[no-untyped-def]
    """The factor of each decoupled channel's magnitude from the normalisation of Ty, Tu (the
    SVD's U, V^T have unit columns and rows; normalise rescales them)."""
    return np.linalg.norm(d.Ty, axis=0) * np.linalg.norm(d.Tu, axis=1)


@pytest.mark.parametrize("n", [2, 3, 5])
def test_static_decoupler_diagonalises_a_plant_real_at_its_frequency(n):
    rng = np.random.default_rng(n)
    f = np.linspace(1.0, 100.0, 30)
    H = rng.standard_normal((n, n, 30)) + 1j * rng.standard_normal((n, n, 30))
    k = 20
    H[:, :, k] = H[:, :, k].real
    d = static_decouple(FRF(f, H), float(f[k]))
    assert _offdiagonal(d.decoupled.H[:, :, k]) < 1e-13
    np.testing.assert_array_equal(real_approximation(H[:, :, k]), H[:, :, k].real)


def test_classical_decouplers_refuse_a_rank_deficient_gain_and_frequencies_off_the_grid():
    f = np.linspace(1.0, 100.0, 30)
    rng = np.random.default_rng(0)
    U, V = rng.standard_normal((3, 1)), rng.standard_normal((1, 3))
    frf = FRF(f, np.einsum("ir,f,rj->ijf", U, 1 / (1 + 1j * f / 10), V, optimize=True))
    with pytest.raises(ValueError, match=r"svd_decouple: the real approximation of H at "
                                         r"[\d.]+ Hz is rank deficient"):
        svd_decouple(frf, 20.0)
    with pytest.raises(ValueError, match=r"static_decouple: .* is singular"):
        static_decouple(frf, 20.0)
    for fn in (svd_decouple, static_decouple):
        with pytest.raises(ValueError, match=r"at = 0.5 Hz lies outside the data, which spans "
                                             r"1-100 Hz"):
            fn(frf, 0.5)
        fn(_noisy(2, 2), 100.0 + 1e-8)  # within the edge tolerance


@pytest.mark.parametrize("at", [0.5, 101.0, 1e300])
def test_compare_refuses_at_outside_the_data(at):
    """Before the fix ``at`` outside the data only failed the SVD and static rows ("not run:
    at = 0.5 Hz lies outside the data") and compare returned the others."""
    with pytest.raises(ValueError, match=re.escape(f"at = {at:g} Hz lies outside the data, "
                                                   "which spans 1-100 Hz")):
        compare(_noisy(2, 2), at=at)


def test_compare_on_non_square_and_rank_deficient_plants():
    frf = _noisy(3, 5)
    c = compare(frf, methods=("tensor", "svd", "static", "none"))
    assert c.row("static").error is not None and "square plant" in c.row("static").error
    assert c.best != "static" and c.raw is None
    for name in ("tensor", "svd", "none"):
        assert c.results[name].decoupled.H.shape[:2] == (3, 3)
    exact, _, _ = _exact(4, 4, r=2)
    c = compare(exact, methods=("svd", "tensor", "robust"), decouple_options={"rank": 2})
    assert c.row("svd").error is not None and "rank deficient" in c.row("svd").error
    assert c.row("tensor").value("interaction_bound") < 1e-12
    assert c.row("robust").value("interaction_bound") < 1e-12
    assert c.best in ("tensor", "robust")


def test_compare_ties_go_to_the_earlier_method():
    f = np.linspace(1.0, 100.0, 40)
    H = np.zeros((2, 2, 40), complex)
    H[0, 0], H[1, 1] = 1 / (1 + 1j * f / 10), 2 / (1 + 1j * f / 50)
    for order in (("svd", "none", "static"), ("static", "svd", "none"), ("none", "static")):
        c = compare(FRF(f, H), methods=order)
        assert all(r.value("interaction_bound") == 0.0 for r in c.rows)
        assert c.best == order[0]


# -- 6. criterion="loops" at its edges, and compare with an undefined criterion -------------
def _integrating(zero_output: bool = False) -> FRF:
    frf, _, _ = _exact(3, 3, cond=3.0, n_freq=40)
    H = np.array(frf.H) * (10.0 / (1j * frf.freq))
    if zero_output:
        H[1] = 0.0
    return FRF(frf.freq, H)


def test_loops_result_displays_in_a_notebook():
    """Before the fix ``_repr_html_`` of a criterion="loops" result raised ("criterion must be
    one of [...], got 'loops'") from the figure."""
    res = _search(_integrating(), criterion="loops", bandwidth=10.0, restarts=0)
    html = res._repr_html_()
    assert "loops at 10 Hz: median rho(E T~) over the whole grid" in html
    assert "rho(|E|) against frequency: raw, chosen: " in html


def test_loops_refinement_from_an_infinite_start_says_why_it_failed():
    """A zero output makes the start's rho(|E|) infinite at every frequency: before the fix
    the refinement failed with numpy's "zero-size array to reduction operation minimum which
    has no identity"."""
    rng = np.random.default_rng(0)
    f = np.linspace(1.0, 100.0, 40)
    M = rng.standard_normal((3, 3))
    S = np.stack([1 / (1 + 1j * f / p) for p in (3.0, 20.0, 60.0)])
    H = np.einsum("ir,rf,rj->ijf", M, S, M.T, optimize=True) / (1j * f)
    H[1] = 0.0
    res = _search(FRF(f, H), criterion="loops", bandwidth=10.0, restarts=0)
    assert res.chosen == "identity"
    ref = res.candidates[-1]
    assert ref.strategy == "refine"
    assert ref.rejected == ("refinement failed: rho(|E|) of the start is infinite at every "
                            "frequency of the band (a zero diagonal element of its decoupled "
                            "plant): nothing to refine")
    assert "zero-size" not in res.summary()


def test_compare_says_when_the_criterion_is_undefined_rather_than_that_every_method_failed():
    f = np.linspace(1.0, 100.0, 30)
    rng = np.random.default_rng(0)
    U, V = rng.standard_normal((3, 1)), rng.standard_normal((1, 3))
    frf = FRF(f, np.einsum("ir,f,rj->ijf", U, 1 / (1 + 1j * f / 10), V, optimize=True))
    c = compare(frf, methods=("none", "static"), criterion="rga_number")  # a singular plant
    assert c.best is None and c.row("none").summary is not None
    text = str(c)
    assert "best: no method (the median rga_number is undefined for every method that ran)" \
        in text
    assert "every method failed" not in text
    assert "undefined for every method that ran" in c._repr_html_()


def test_a_square_plant_whose_every_candidate_is_rejected_is_told_to_change_the_criterion():
    """The docstring said every candidate can be rejected only without the identity (a
    non-square plant); the identity is rejected too where the criterion is undefined for it
    (here rho(E T~) of loops with a zero output), and the advice left the criterion out."""
    with pytest.raises(ValueError, match=r"every candidate was rejected \(identity: the "
                                         r"criterion is undefined over the band; .*\); raise "
                                         r"max_cond \(now 100\) or change the band / rank / "
                                         r"criterion$"):
        robust_decouple(_integrating(zero_output=True), criterion="loops", bandwidth=10.0,
                        restarts=0)


def test_a_std_of_zero_everywhere_leaves_a_row_not_an_error():
    """Noise-free data exported with ``std = 0``: the default strategies include "std" (the
    FRF has a std), and before the fix its weights raised after the other strategies were
    fitted, losing the whole search."""
    frf = _noisy(2, 2)
    frf = frf.replace(std=np.zeros(frf.H.shape))
    res = _search(frf, restarts=0)
    row = res.candidate("tensor/std")
    assert row.rejected is not None and row.rejected.startswith(
        "not fitted: weighting strategy 'std' needs a positive std somewhere")
    assert any(n.startswith("tensor/std was not fitted: weighting strategy 'std'")
               for n in res.best.diagnostics.notes)
    assert res.chosen_candidate.admissible and res.chosen_candidate.median < res.raw_median


_THREADS_SCRIPT = """
import hashlib, warnings
import numpy as np
from frfdecouple import FRF, robust_decouple
warnings.simplefilter("ignore")
n, N = 8, 8500  # 2 n^2 N above SINGLE_THREAD_BELOW: the search's BLAS keeps its threads
f = np.geomspace(1, 100, N)
rng = np.random.default_rng(5)
S = np.stack([1 / (1 + 1j * f / p) for p in np.geomspace(2, 80, n)])
H = np.einsum("ir,rf,rj->ijf", rng.standard_normal((n, n)), S, rng.standard_normal((n, n)),
              optimize=True)
H += 1e-3 * (rng.standard_normal(H.shape) + 1j * rng.standard_normal(H.shape))
r = robust_decouple(FRF(f, H), restarts=1)
rows = np.array([[c.median, c.p90, c.cond_Ty, c.cond_Tu] for c in r.candidates])
print(r.chosen, hashlib.sha1(r.best.Ty.tobytes() + r.best.Tu.tobytes()
                             + rows.tobytes()).hexdigest())
"""


@pytest.mark.slow
def test_the_search_is_bit_identical_with_one_and_two_blas_threads():
    import os
    import subprocess
    import sys
    from pathlib import Path

    import frfdecouple

    src = str(Path(frfdecouple.__file__).resolve().parents[1])
    out = []
    for threads in ("1", "2"):
        env = {**os.environ, "OPENBLAS_NUM_THREADS": threads, "OMP_NUM_THREADS": threads,
               "MKL_NUM_THREADS": threads,
               "PYTHONPATH": os.pathsep.join([src, os.environ.get("PYTHONPATH", "")])}
        run = subprocess.run([sys.executable, "-c", _THREADS_SCRIPT], env=env, check=True,
                             capture_output=True, text=True, timeout=300)
        out.append(run.stdout.strip())
    assert out[0] == out[1] and out[0]


@pytest.mark.parametrize("seed, exc", [(1.5, TypeError), ("3", TypeError)])
def test_compare_passes_the_robust_seed_as_given(seed, exc):
    """Before the fix compare's "robust" method took ``int(seed)``: 1.5 ran seed 1, "3" seed
    3, where every other entry point refuses them."""
    with pytest.raises(exc, match=r"seed must be an integer, got "):
        compare(_noisy(2, 2), methods=("robust",), decouple_options={"seed": seed})
    c = compare(_noisy(2, 2), methods=("robust",), decouple_options={"seed": np.int64(2)})
    assert c.results["robust"].options["seed"] == 2


def test_a_condition_just_above_max_cond_is_shown_above_it():
    """Before the fix the reason read "cond(Ty) = 3.1, cond(Tu) = 3.1 > max_cond = 3.10319"
    for a condition number just above the bound (3 digits)."""
    frf = _noisy(2, 2)
    kw = {"strategies": ("none",), "restarts": 0, "refine": False, "classical": False}
    c = _search(frf, **kw).candidate("tensor/none")
    edge = max(c.cond_Ty, c.cond_Tu)
    for bound in (edge * (1 - 1e-11), edge * (1 - 1e-7), edge * (1 - 1e-3)):
        why = _search(frf, max_cond=bound, **kw).candidate("tensor/none").rejected or ""
        shown = [float(x) for x in re.findall(r"cond\(T[yu]\) = ([^,> ]+)", why)]
        assert max(shown) > float(re.search(r"max_cond = (\S+)$", why).group(1)), why
    why = _search(frf, max_cond=1.0, **kw).candidate("tensor/none").rejected
    assert why == f"cond(Ty) = {c.cond_Ty:.3g}, cond(Tu) = {c.cond_Tu:.3g} > max_cond = 1"


def test_a_better_candidate_rejected_by_max_cond_is_named_and_the_identity_not_called_best():
    """An exact decoupling with transforms of condition 1000 (rejected at max_cond=100):
    before the fix the notes did not say that a rejected candidate decoupled the plant, and
    with max_cond=1 the identity won with IDENTITY_NOTE, "already as decoupled as a static
    transform can make it", beside a rejected exact decoupler."""
    frf, _, _ = _exact(3, 3, cond=1000.0)
    for kw in ({"max_cond": 1.0}, {}):
        res = _search(frf, **kw)
        notes = res.best.diagnostics.notes
        lower = [n for n in notes if " reached a lower median interaction_bound (" in n]
        assert len(lower) == 1 and lower[0].startswith("tensor/")
        name = lower[0].split(" reached")[0]
        assert res.candidate(name).median < 1e-8
        assert f"but was rejected: {res.candidate(name).rejected}; raise max_cond" in lower[0]
        assert not any(IDENTITY_NOTE in n for n in notes)
    assert res.chosen != "identity"
    res = _search(frf, max_cond=1.0, classical=False)  # no orthogonal SVD decoupler either
    assert res.chosen == "identity"
    assert ("the identity won: no admissible candidate lowers the criterion over this band "
            "(a transform max_cond rejected does)") in res.best.diagnostics.notes
    ok = _search(_exact(3, 3, cond=3.0)[0])  # the rejected candidates (if any) are worse
    assert not any("reached a lower median" in n for n in ok.best.diagnostics.notes)


@pytest.mark.parametrize("kwargs, exc, match", [
    ({"restarts": 21}, ValueError, r"^restarts must be <= 20, got 21$"),
    ({"restarts": 2.5}, TypeError, r"^restarts must be an integer, got 2.5 \(float\)$"),
    ({"restarts": True}, TypeError, r"^restarts must be an integer, got True \(bool\)$"),
    ({"seed": -1}, ValueError, r"^seed must be >= 0, got -1$"),
    ({"seed": 1.5}, TypeError, r"^seed must be an integer, got 1.5 \(float\)$"),
    ({"max_cond": 0.99}, ValueError, r"^max_cond must be >= 1 \(a condition number\), got "
                                     r"0.99$"),
    ({"max_cond": math.nan}, ValueError, r"^max_cond must be finite, got nan$"),
    ({"max_cond": math.inf}, ValueError, r"^max_cond must be finite, got inf$"),
    ({"max_cond": "5"}, TypeError, r"^max_cond must be a real number, got '5' \(str\)$"),
    ({"criterion": None}, TypeError, r"^criterion must be a string, got NoneType$"),
    ({"blocks": "x"}, ValueError, r"^blocks must be None or 'auto' .*got 'x'$"),
    ({"progress": 3}, TypeError, r"^progress must be a callable .*got int$"),
    ({"strategies": 3}, TypeError, r"^strategies must be a sequence of names, got 3$"),
    ({"strategies": [1]}, ValueError, r"^unknown weighting strategy 1 in strategies"),
    ({"bandwidth": 10.0}, ValueError, r"^bandwidth is used only with criterion='loops'.*"
                                      r"got bandwidth=10.0 with criterion='interaction_bound'$"),
    ({"criterion": "loops"}, ValueError, r"^criterion='loops' needs bandwidth="),
    ({"criterion": "loops", "bandwidth": -1.0}, ValueError, r"bandwidth must be > 0, got -1"),
    ({"criterion": "loops", "bandwidth": 1e6}, ValueError, r"bandwidth = 1e\+06 Hz lies "
                                                           r"outside the grid"),
    ({"decouple_options": {"rank": 0}}, ValueError, r"^rank must be >= 1, got 0$"),
    ({"decouple_options": {"solver": "x"}}, ValueError, r"^decouple_options\['solver'\] must "
                                                        r"be 'gn' or 'als', got 'x'$"),
    ({"decouple_options": {"integrator": 5}}, ValueError, r"^integrator must be <= 4, got 5$"),
    ({"decouple_options": {"weighting": 3}}, TypeError, r"^decouple_options\['weighting'\] "
                                                        r"must be a Butterworth"),
])
def test_every_keyword_beyond_its_range_is_refused_by_name_and_value(kwargs, exc, match):
    with pytest.raises(exc, match=match):
        robust_decouple(_noisy(2, 2), **kwargs)


def test_rows_of_a_large_plant_scored_from_magnitudes_match_the_public_measure():
    """8 x 8 x 16500 frequencies: above ``_ROW_PASS_MIN`` the search scores rho(|E|) from the
    magnitudes alone (``_rho_stats_magnitudes``), another path than the small plants'."""
    n, N = 8, 16500
    f = np.geomspace(1.0, 100.0, N)
    rng = np.random.default_rng(5)
    S = np.stack([1 / (1 + 1j * f / p) for p in np.geomspace(2.0, 80.0, n)])
    H = np.einsum("ir,rf,rj->ijf", rng.standard_normal((n, n)), S, rng.standard_normal((n, n)),
                  optimize=True)
    H += 0.05 * (rng.standard_normal(H.shape) + 1j * rng.standard_normal(H.shape))
    frf = FRF(f, H)
    band = (2.0, 80.0)
    res = _search(frf, restarts=0, band=band, strategies=("none",))
    mask = frf.band_mask(*band)
    for c in res.candidates:
        if c.Ty is None:
            continue
        G = apply(frf, c.Ty, c.Tu).decoupled.H[:, :, mask]
        v = criterion_values(FRF(f[mask], G), "interaction_bound")
        assert c.median == pytest.approx(float(np.median(v)), rel=1e-12), c.name
        assert c.p90 == pytest.approx(float(np.percentile(v, 90)), rel=1e-12), c.name


@pytest.mark.parametrize("weighting, match", [
    (lambda f: -np.ones_like(f), r"^weighting must return non-negative weights$"),
    (lambda f: np.full_like(f, np.nan), r"^weighting\(freq\) contains 50 non-finite value"),
    (lambda f: np.ones(3), r"^weighting must return one real weight per frequency \(shape "
                           r"\(50,\)\), got shape \(3,\)$"),
    (lambda f: np.zeros_like(f), r"^weighting gives zero weight to every frequency in 1-100 Hz"),
])
def test_a_bad_weighting_is_refused_at_the_boundary(weighting, match):
    """Before the fix every tensor fit failed with it ("fit failed: weighting must ...") and
    the search returned a classical decoupler as if nothing were wrong."""
    with pytest.raises(ValueError, match=match):
        robust_decouple(_noisy(2, 2), decouple_options={"weighting": weighting})


def test_when_no_tensor_fit_can_be_computed_the_notes_say_so_once():
    """integrator=1 zeroes the 0 Hz bin and the weighting every other frequency of the band:
    no tensor fit has a frequency to fit (decouple raises for it). Before the fix only the
    rows said so, and the notes read as an ordinary search won by a classical decoupler."""
    f = np.linspace(0.0, 10.0, 11)
    rng = np.random.default_rng(0)
    H = rng.standard_normal((2, 2, 11)) + 1j * rng.standard_normal((2, 2, 11))
    res = _search(FRF(f, H), band=(0.0, 1.0),
                  decouple_options={"integrator": 1,
                                    "weighting": lambda x: (x < 0.5).astype(float)})
    assert res.chosen_candidate.strategy in ("svd", "static", "identity", "refine")
    assert ("no tensor fit could be computed (fit failed: the integrator removal and frequency "
            "weighting give zero weight to every frequency of the fit band): the candidates are "
            "the identity and the classical decouplers") in res.best.diagnostics.notes
    ok = _search(_noisy(2, 2), restarts=0)
    assert not any(n.startswith("no tensor fit") for n in ok.best.diagnostics.notes)


@pytest.mark.parametrize("criterion", ["gershgorin_row", "gershgorin_column", "rga_number"])
def test_compare_robust_chooses_by_compare_criterion_and_is_never_worse_than_none(criterion):
    """compare's "robust" ran the search by rho(|E|) whatever compare's criterion: on these
    random plants it was worse than "none" by the criterion compare ranks (e.g. RGA number
    108.9 against 6.34, seed 0), though METHODS calls it never worse than the raw plant."""
    f = np.linspace(1.0, 100.0, 40)
    rng = np.random.default_rng(0)
    H = rng.standard_normal((3, 3, 40)) + 1j * rng.standard_normal((3, 3, 40))
    c = compare(FRF(f, H), methods=("none", "robust"), criterion=criterion)
    assert c.row("robust").value(criterion) <= c.row("none").value(criterion) * (1 + 1e-9)
    assert c.results["robust"].options["criterion"] == criterion


def test_compare_robust_by_the_default_criterion_is_the_search_itself():
    frf = _noisy(3, 3)
    c = compare(frf, methods=("robust",))
    res = _search(frf, band=(float(frf.freq[0]), float(frf.freq[-1])))
    np.testing.assert_array_equal(c.results["robust"].Ty, res.best.Ty)
    np.testing.assert_array_equal(c.results["robust"].Tu, res.best.Tu)


def test_compare_on_a_non_square_plant_does_not_call_none_the_raw_plant():
    """"none" of a 2 x 3 plant is its first 2 inputs (the raw plant is 2 x 3, with no
    interaction measure): the text said "no decoupler beats the raw plant"."""
    f = np.linspace(1.0, 100.0, 30)
    H = np.zeros((2, 3, 30), complex)
    H[0, 0], H[1, 1], H[:, 2] = 1 / (1 + 1j * f), 2 / (1 + 1j * f / 30), 0.01
    c = compare(FRF(f, H), methods=("none", "svd"))
    assert c.best == "none" and c.raw is None
    text = str(c)
    assert "raw plant" not in text
    assert ("no decoupler beats the plant's first 2 outputs and inputs as they are (\"none\") "
            "over this band") in text


@pytest.mark.parametrize("kwargs, match", [
    ({"methods": 5}, r"^methods must be a sequence of method names, got 5$"),
    ({"decouple_options": [1]}, r"^decouple_options must be a mapping \(dict\), got list$"),
    ({"decouple_options": "rank=2"}, r"^decouple_options must be a mapping \(dict\), got str$"),
])
def test_compare_arguments_of_the_wrong_type_are_refused_by_name(kwargs, match):
    """Before the fix: "'int' object is not iterable" and "cannot convert dictionary update
    sequence element #0 to a sequence"."""
    with pytest.raises(TypeError, match=match):
        compare(_noisy(2, 2), **kwargs)


def test_the_note_on_no_tensor_fit_names_only_the_candidates_left():
    f = np.linspace(0.0, 10.0, 11)
    rng = np.random.default_rng(0)
    H = rng.standard_normal((2, 2, 11)) + 1j * rng.standard_normal((2, 2, 11))
    opts = {"integrator": 1, "weighting": lambda x: (x < 0.5).astype(float)}
    res = _search(FRF(f, H), band=(0.0, 1.0), decouple_options=opts, classical=False)
    assert res.chosen_candidate.strategy in ("identity", "refine")
    assert any(n.startswith("no tensor fit could be computed") and
               n.endswith("the candidates are the identity") for n in res.best.diagnostics.notes)


def test_max_cond_of_one_admits_an_orthogonal_decoupler() -> None:
    """An orthogonal transform's condition comes out of the SVD as 1 + 2e-16, which
    max_cond=1 rejected: the SVD decoupler (orthogonal by construction) was "cond(Ty) = 1,
    cond(Tu) = 1 > max_cond = 1". A margin of 1e-12 relative admits it; a condition beyond
    the margin is still rejected."""
    from frfdecouple.decoupling._candidates import COND_RTOL, cond_above
    from frfdecouple.examples import planted_system

    assert not cond_above(1.0 + 2.2e-16, 1.0) and cond_above(1.0 + 10 * COND_RTOL, 1.0)
    assert cond_above(float("nan"), 10.0)
    frf = planted_system(3, 3, 200, noise=1e-3, seed=0).frf
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = robust_decouple(frf, max_cond=1.0)
    svd = next(c for c in r.candidates if c.strategy == "svd")
    assert svd.rejected is None and svd.cond_Ty > 1.0  # the rounding, admitted
    assert r.chosen == svd.name  # the best admissible: it beats the identity


def test_a_coherence_of_zero_everywhere_is_one_row_not_three_failed_fits() -> None:
    """An FRF whose coherence is zero everywhere: the 'coherence' strategy gave three rows
    "fit failed: the entry weights are zero wherever the data are non-zero" (the fit and two
    restarts) and no note; it is now one row and a note naming the coherence, and the search
    is otherwise the same."""
    from frfdecouple.examples import planted_system

    frf = planted_system(3, 3, 200, noise=1e-3, seed=0).frf
    zero = frf.replace(coherence=np.zeros((3, 200)))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = robust_decouple(zero)
        ref = robust_decouple(frf.replace(coherence=None), strategies=("none", "slice",
                                                                         "relative"))
    rows = [c for c in r.candidates if c.strategy == "coherence"]
    assert len(rows) == 1 and rows[0].rejected == (
        "not fitted: the coherence weights are zero wherever the band's data are non-zero "
        "(the FRF's coherence is zero there)")
    assert any(n.startswith("tensor/coherence was not fitted") for n in r.best.diagnostics.notes)
    assert r.chosen == ref.chosen and r.chosen_candidate.median == ref.chosen_candidate.median


def test_unknown_option_keys_of_mixed_types_are_named():
    # sorted() of {1, "x"} raised "'<' not supported between instances of 'str' and 'int'"
    with pytest.raises(ValueError, match=r"^unknown decouple_options \['x', 1\]; allowed:"):
        robust_decouple(_noisy(2, 2), decouple_options={1: 2, "x": 3})


def test_an_integrator_beyond_the_float_range_is_refused_at_the_boundary():
    # (j 2 pi f)^4 overflows at 1e70-1e80 Hz: every tensor fit failed with it, and a classical
    # decoupler won quietly
    frf = _noisy(2, 2)
    far = FRF(np.geomspace(1e70, 1e80, frf.n_freq), np.asarray(frf.H))
    with pytest.raises(ValueError, match=r"^integrator=4: \(j 2 pi f\)\^4 leaves the float range"):
        robust_decouple(far, decouple_options={"integrator": 4})
    robust_decouple(frf, decouple_options={"integrator": 1})  # an ordinary grid: searched
