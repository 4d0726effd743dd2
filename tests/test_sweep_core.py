"""Exactness, invariance and generality sweep of the decouplers and interaction measures.

Edge cases the other suites do not reach: channels in units far apart (the measures are
invariant to any positive diagonal scaling, see
[method, section 6](../docs/method.md#6-interaction-measures)), singular-looking but
merely badly scaled plants, and option combinations of the robust search. Every plant
has a known answer: either a closed form or the same plant in balanced units.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from frfdecouple import (
    FRF,
    DecouplingWarning,
    MeasureStats,
    decouple,
    interaction_bound,
    interaction_summary,
)
from frfdecouple.interaction import _measures


def _plant(n: int, N: int, seed: int) -> FRF:
    """A square coupled plant of random complex entries with a dominant-ish diagonal."""
    rng = np.random.default_rng(seed)
    G = rng.standard_normal((n, n, N)) + 1j * rng.standard_normal((n, n, N))
    G[np.arange(n), np.arange(n)] *= rng.uniform(0.5, 4.0, (n, N))
    return FRF(np.arange(1.0, N + 1.0), G)


def _in_units(frf: FRF, out_exp: np.ndarray, in_exp: np.ndarray) -> FRF:
    """``diag(10^out_exp) H diag(10^in_exp)``: the same plant, its channels in other units."""
    d1, d2 = 10.0 ** np.asarray(out_exp), 10.0 ** np.asarray(in_exp)
    return FRF(frf.freq, d1[:, None, None] * frf.H * d2[None, :, None])


# -- 1. rho(|E|) of channels in units far apart ----------------------------------------
# |E_ij| = |G_ij| / |G_jj| scales by d1_i / d1_j: outputs 1e145 apart make |E| span 1e290
# both ways. Before the fix the Perron iteration, which scales each matrix by its largest
# entry, lost the small entries below the float64 range and with them the cycles that set
# the root: a fully coupled 3x3 plant got rho 2.2 for 3.8, a 4x4 plant in units 1e150
# apart a root of 0, and an 8x8 one roots off by 1e114.
@pytest.mark.parametrize("n, N", [(3, 5), (4, 5), (6, 40), (4, 100), (8, 200)])
@pytest.mark.parametrize("spread", [170.0, 250.0, 290.0])
def test_interaction_bound_is_invariant_to_units_far_apart(n, N, spread):
    frf = _plant(n, N, seed=n * N)
    rng = np.random.default_rng(int(spread))
    exps = np.linspace(-spread / 2, spread / 2, n)
    scaled = _in_units(frf, rng.permutation(exps), rng.permutation(exps) / 2)
    ref = interaction_bound(frf)
    got = interaction_bound(scaled)
    # the roots are computed to PERRON_RTOL = 1e-12 relative (two of them: 2e-12)
    np.testing.assert_allclose(got, ref, rtol=2e-12, atol=0)
    want = MeasureStats.of(ref)
    s = interaction_summary(scaled)
    st = s.stats["interaction_bound"]
    for key in ("median", "p90", "max"):
        assert getattr(st, key) == pytest.approx(getattr(want, key), rel=2e-12), key
    assert s.dominant_fraction == float(np.mean(ref < 1.0))


def test_decoupling_reports_the_raw_interaction_of_a_plant_in_units_far_apart():
    """``interaction_before`` of a decoupling is the raw plant's, whatever its units."""
    frf = _plant(3, 30, seed=7)
    scaled = _in_units(frf, np.array([0.0, -150.0, 140.0]), np.zeros(3))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DecouplingWarning)
        d = decouple(scaled)
    before = d.diagnostics.interaction_before.stats["interaction_bound"]
    want = MeasureStats.of(interaction_bound(frf))
    assert before.median == pytest.approx(want.median, rel=2e-12)
    assert before.p90 == pytest.approx(want.p90, rel=2e-12)


@pytest.mark.parametrize("seed", range(4))
def test_perron_roots_of_wide_interaction_matrices_are_similarity_invariant(seed):
    """The exact roots of ``D E D^-1 2^s`` (powers of two: an exact similarity) are
    ``2^s rho(E)``, for matrices with zeros (reducible ones) and spreads up to 2^1000."""
    rng = np.random.default_rng(seed)
    k, n = 12, int(rng.integers(3, 9))
    E0 = rng.random((k, n, n)) * (rng.random((k, n, n)) < rng.uniform(0.3, 1.0))
    E0[:, np.arange(n), np.arange(n)] = 0.0
    ref = np.max(np.abs(np.linalg.eigvals(E0)), axis=1)
    t = np.rint(rng.uniform(-1.0, 1.0, (k, n)) * 220.0)
    s = int(rng.integers(-200, 200))
    E = np.ldexp(E0, (t[:, :, None] - t[:, None, :] + s).astype(np.int64))
    assert np.isfinite(E).all()
    got = _measures._perron_of(E.copy())
    regular = ref > 1e-8  # nilpotent ones: eigvals gives rounding, the root is 0
    np.testing.assert_allclose(got[regular], np.ldexp(ref, s)[regular], rtol=1e-11)
    assert np.all(got[~regular] <= np.ldexp(1e-8, s))


def test_balancing_is_an_exact_similarity():
    """A 3-cycle of entries 2^900, 2^-950, 2^-940 (root 2^-330) with a smaller 2-cycle: the
    balanced copy multiplies every entry by a power of two that cancels around each cycle,
    and the root is the 3-cycle's."""
    E = np.zeros((1, 3, 3))
    E[0, 0, 1], E[0, 1, 2], E[0, 2, 0] = 2.0**900, 2.0**-950, 2.0**-940
    E[0, 0, 2] = 2.0**-100  # the cycle 0 -> 2 -> 0: product 2^-1040, root 2^-520
    B, s = _measures._balanced(E.copy())
    assert B.max() < 2.0**1000 and int(s[0]) == 0
    ratio = np.log2(B[E > 0]) - np.log2(E[E > 0])
    assert np.all(ratio == np.rint(ratio))  # powers of two
    logs = np.zeros((3, 3))
    logs[E[0] > 0] = ratio
    assert logs[0, 1] + logs[1, 2] + logs[2, 0] == 0.0
    assert logs[0, 2] + logs[2, 0] == 0.0
    root = _measures._perron_of(E.copy())[0]
    assert root == pytest.approx(2.0 ** ((900 - 950 - 940) / 3), rel=1e-12)


# -- 2. the RGA of a badly scaled plant ------------------------------------------------
# Lambda(D1 G D2) = Lambda(G) for nonsingular diagonal D1, D2. The singularity test
# (smallest singular value against the largest) is not invariant, and before the fix a
# plant with channels 1e8 apart, or the diagonal diag(1, 1e-20), got a NaN RGA and a
# warning that it was singular.
def test_rga_of_a_diagonal_plant_with_channels_far_apart_is_the_identity():
    from frfdecouple import rga, rga_number

    G = np.zeros((2, 2, 3), complex)
    G[0, 0] = 1.0 + 0.5j
    G[1, 1] = 1e-20
    frf = FRF([1.0, 2.0, 3.0], G)
    with warnings.catch_warnings():
        warnings.simplefilter("error", DecouplingWarning)
        L = rga(frf)
        num = rga_number(frf)
    np.testing.assert_array_equal(L, np.eye(2)[:, :, None] * np.ones(3))
    np.testing.assert_array_equal(num, np.zeros(3))


@pytest.mark.parametrize("spread", [8.0, 20.0, 100.0, 150.0])
def test_rga_is_invariant_to_the_units_of_the_channels(spread):
    from frfdecouple import rga

    frf = _plant(3, 6, seed=11)
    scaled = _in_units(frf, np.array([0.0, -spread, spread / 2]),
                       np.array([spread / 3, 0.0, -spread]))
    with warnings.catch_warnings():
        warnings.simplefilter("error", DecouplingWarning)
        got = rga(scaled)
    ref = rga(frf)
    # a backward-stable inverse of the equilibrated copy: rounding times cond(G) (about 1e2)
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-12 * np.abs(ref).max())


def test_rga_of_a_singular_plant_in_other_units_stays_undefined():
    from frfdecouple import rga

    u = np.array([1.0, 2.0, -1.0])
    G = np.outer(u, [0.5, 1.0, 3.0])[:, :, None] * np.ones(2)  # rank 1 at both frequencies
    frf = _in_units(FRF([1.0, 2.0], G + 0j), np.array([0.0, 100.0, -100.0]), np.zeros(3))
    with pytest.warns(DecouplingWarning, match=r"rga: the plant is singular at 2 frequency"):
        L = rga(frf)
    assert np.isnan(L).all()


# -- 3. the robust search with every option ----------------------------------------------
def _noisy(n_out: int, n_in: int, seed: int = 5) -> FRF:
    rng = np.random.default_rng(seed)
    f = np.geomspace(1.0, 100.0, 40)
    r = min(n_out, n_in)
    Ty, Tu = rng.standard_normal((n_out, r)), rng.standard_normal((r, n_in))
    w = f[None, :] / np.geomspace(2.0, 50.0, r)[:, None]
    S = 1.0 / (1.0 - w**2 + 0.2j * w)
    H = np.einsum("im,mf,mj->ijf", Ty, S, Tu, optimize=True)
    H = H + 1e-3 * (rng.standard_normal(H.shape) + 1j * rng.standard_normal(H.shape))
    return FRF(f, H)


@pytest.mark.parametrize("criterion", ["interaction_bound", "loops"])
def test_robust_search_without_any_candidate_says_so(criterion):
    """A non-square plant (no identity candidate) with ``strategies=()`` and
    ``classical=False`` has nothing to choose from. Before the fix the search ran and
    said "every candidate was rejected (); raise max_cond", which cannot help."""
    from frfdecouple import robust_decouple

    kw = {"bandwidth": 10.0} if criterion == "loops" else {}
    with pytest.raises(ValueError, match=r"no candidate to choose from: the identity is not "
                       r"one for a 3 x 2 plant decoupled to 2 channels, strategies=\(\)"):
        robust_decouple(_noisy(3, 2), strategies=(), classical=False, criterion=criterion, **kw)


_CRITERIA = ["interaction_bound", "gershgorin_row", "gershgorin_column", "rga_number",
             "offdiagonal_energy"]


@pytest.mark.parametrize("shape", [(3, 3), (3, 2)])
@pytest.mark.parametrize("criterion", _CRITERIA)
@pytest.mark.parametrize("refine, classical, strategies, band", [
    (True, True, None, None),
    (False, True, ("none",), (2.0, 50.0)),
    (True, False, ("slice", "relative"), (2.0, 50.0)),
    (False, False, ("none",), None),
    (True, True, (), (2.0, 50.0)),
])
def test_robust_search_options_choose_the_best_admissible_candidate(
        shape, criterion, refine, classical, strategies, band):
    """Every option combination either runs or raises a clear error; the chosen candidate
    is never worse by its own criterion than any admissible candidate it reports (the
    identity included), its median is the best decoupling's, and the table lists every
    candidate with the chosen one marked."""
    from frfdecouple import robust_decouple
    from frfdecouple.interaction import criterion_values

    frf = _noisy(*shape)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DecouplingWarning)
        res = robust_decouple(frf, criterion=criterion, refine=refine, classical=classical,
                              strategies=strategies, band=band, restarts=1)
    chosen = res.chosen_candidate
    assert chosen.admissible
    for c in res.candidates:
        if c.admissible:
            assert chosen.median <= c.median * (1 + 1e-12) + 1e-15, c.name
    if shape[0] == shape[1]:
        assert res.candidates[0].name == "identity"
        assert chosen.median <= res.raw_median * (1 + 1e-12) + 1e-15
    sub = res.best.decoupled if band is None else \
        res.best.decoupled.select(res.best.decoupled.band_mask(*band))
    # scored in the search's equilibrated units: the same to rounding (an ulp seen)
    assert MeasureStats.of(criterion_values(sub, criterion)).median == pytest.approx(
        chosen.median, rel=1e-12, abs=1e-15)
    table = res.table().splitlines()
    assert len(table) == 2 + len(res.candidates) + int(shape[0] == shape[1])
    marked = [row for row in table[2:] if row.startswith("*")]
    assert len(marked) == 1 and marked[0][1:].split("  ")[1] == res.chosen
    assert f"chosen: {res.chosen} (median {chosen.median:.4g}" in res.summary()


# -- 4. transforms in units far apart --------------------------------------------------
# The decoupled plant is pinv(Ty) H pinv(Tu). For a square transform whose channels are in
# units 1e8 or more apart, numpy's SVD-based pinv blurs (cond above 1e8) or drops (above
# 1e15) the small singular values: before the fix the exact kinematic transforms of a
# plant with inputs 1e12 apart gave a decoupled plant with rho(|E|) = 1 instead of 0, and
# static_decouple of such a plant refused it as singular.
def _exact(n: int = 3, N: int = 20, seed: int = 2):
    rng = np.random.default_rng(seed)
    f = np.geomspace(1.0, 100.0, N)
    Ty, Tu = rng.standard_normal((n, n)), rng.standard_normal((n, n))
    w = f[None, :] / np.geomspace(2.0, 50.0, n)[:, None]
    S = 1.0 / (1.0 - w**2 + 0.2j * w)
    return f, Ty, S, Tu


@pytest.mark.parametrize("side", ["out", "in", "both"])
@pytest.mark.parametrize("e", [3.5, 4.0, 8.0, 12.0, 20.0, 100.0])
def test_exact_transforms_in_units_far_apart_decouple_exactly(side, e):
    from frfdecouple import apply

    f, Ty, S, Tu = _exact()
    d = 10.0 ** np.array([0.0, -e, e / 2])
    d1 = d if side in ("out", "both") else np.ones(3)
    d2 = d[::-1] if side in ("in", "both") else np.ones(3)
    Ty, Tu = d1[:, None] * Ty, Tu * d2[None, :]
    H = np.einsum("im,mf,mj->ijf", Ty, S, Tu, optimize=True)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DecouplingWarning)  # cond(Ty), cond(Tu) in these units
        dec = apply(FRF(f, H), Ty, Tu)
    # exact data: rounding of H times the conditioning of the balanced transforms (~1e2)
    assert interaction_bound(dec.decoupled).max() < 1e-12
    eye = np.eye(3)
    np.testing.assert_allclose(Tu @ dec.input_transform, eye, atol=1e-12)
    np.testing.assert_allclose(dec.output_transform @ Ty, eye, atol=1e-12)


@pytest.mark.parametrize("d1, d2", [([1.0, 1e-20, 1e10], [1.0, 1.0, 1.0]),
                                    ([1.0, 1.0, 1.0], [1.0, 1e-20, 1e10]),
                                    ([1e5, 1e-20, 1.0], [1.0, 1e12, 1e-9])])
def test_static_decouple_of_one_gain_shape_in_units_far_apart_is_exact(d1, d2):
    """``H(f) = g(f) M``: the static inverse is exact at every frequency (method,
    section 7), whatever the units of the channels."""
    from frfdecouple import static_decouple

    f = np.arange(1.0, 6.0)
    M = np.array([[1.0, 0.3, 0.1], [0.2, 1.0, 0.4], [0.1, 0.2, 1.0]])
    M = np.asarray(d1)[:, None] * M * np.asarray(d2)[None, :]
    H = M[:, :, None] / (1.0 + 1j * f / 10.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DecouplingWarning)
        dec = static_decouple(FRF(f, H))
    assert interaction_bound(dec.decoupled).max() < 1e-12


def test_static_decouple_still_refuses_a_singular_gain_in_other_units():
    from frfdecouple import static_decouple

    M = np.outer([1.0, 2.0, 3.0], [1.0, -1.0, 0.5]) * np.array([1.0, 1e-20, 1e10])[:, None]
    H = M[:, :, None] * np.ones(4)
    with pytest.raises(ValueError, match="static_decouple: the real approximation of H at 1 Hz "
                                         "is singular"):
        static_decouple(FRF(np.arange(1.0, 5.0), H + 0j))


# -- 5. a rank above the plant's --------------------------------------------------------
# An exact rank-2 4x4 plant decoupled to 4 channels fits exactly (rel_error 5e-16) with two
# channels near 1e-15 of the others: the CPD is then not unique and the decoupled plant was
# far from diagonal (rho(|E|) median 0.7), with no warning (the channels are not
# proportional, |cos| 0.98). It now says so.
@pytest.mark.parametrize("n, r", [(4, 2), (3, 1), (5, 3)])
def test_a_rank_above_the_plants_is_reported(n, r):
    rng = np.random.default_rng(4)
    f = np.geomspace(1.0, 100.0, 30)
    Ty, Tu = rng.standard_normal((n, r)), rng.standard_normal((r, n))
    w = f[None, :] / np.geomspace(2.0, 50.0, r)[:, None]
    H = np.einsum("im,mf,mj->ijf", Ty, 1.0 / (1.0 - w**2 + 0.2j * w), Tu, optimize=True)
    frf = FRF(f, H)
    with pytest.warns(DecouplingWarning, match=rf"are negligible over the fit band .* the data "
                      rf"hold fewer than {n} channels.* lower the rank to {r}"):
        d = decouple(frf)
    assert any("negligible" in w for w in d.diagnostics.warnings)
    assert "negligible" in d.summary()
    with warnings.catch_warnings():
        warnings.simplefilter("error", DecouplingWarning)
        exact = decouple(frf, rank=r)  # the plant's own rank: exact and silent
    assert exact.rel_error < 1e-13


# -- 6. the summaries against an independent computation -------------------------------
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

_SWEEP = settings(max_examples=25, deadline=None, derandomize=True,
                  suppress_health_check=[HealthCheck.too_slow])


def _eig_rho(H: np.ndarray) -> np.ndarray:
    """``max |eigvals(|E|)|`` per frequency, ``inf`` at a zero diagonal (the definition)."""
    A = np.moveaxis(np.abs(H), 2, 0)
    n = A.shape[1]
    d = A[:, np.arange(n), np.arange(n)]
    out = np.full(A.shape[0], np.inf)
    ok = np.all(d > 0, axis=1)
    E = A[ok] / d[ok][:, None, :]
    E[:, np.arange(n), np.arange(n)] = 0.0
    out[ok] = np.max(np.abs(np.linalg.eigvals(E)), axis=1) if n > 1 else 0.0
    return out


@_SWEEP
@given(n=st.integers(1, 6), N=st.sampled_from([1, 2, 7, 64, 65, 150]),
       pattern=st.sampled_from(["full", "triangular", "cyclic", "sparse", "zero-diag"]),
       seed=st.integers(0, 2**16))
def test_summary_statistics_are_numpy_statistics_of_the_per_frequency_values(n, N, pattern,
                                                                             seed):
    """``interaction_summary``'s median / p90 / max are ``np.median`` / ``np.quantile``
    (linear) / ``max`` of ``interaction_bound``, which is ``max |eigvals(|E|)|`` per
    frequency to 1e-12; ``dominant_fraction`` is the share below 1. Reducible (triangular,
    zero-patterned) and periodic (cyclic) ``|E|`` included, and zero diagonals (inf)."""
    rng = np.random.default_rng(seed)
    H = rng.standard_normal((n, n, N)) + 1j * rng.standard_normal((n, n, N))
    if pattern == "triangular":
        H *= np.triu(np.ones((n, n)))[:, :, None]
    elif pattern == "cyclic" and n > 1:
        P = np.roll(np.eye(n), 1, axis=1) + np.eye(n)
        H *= P[:, :, None]
    elif pattern == "sparse":
        H *= (rng.random((n, n, 1)) < 0.5) | np.eye(n, dtype=bool)[:, :, None]
    elif pattern == "zero-diag":
        H[0, 0, :: 3] = 0.0
    frf = FRF(np.arange(1.0, N + 1.0), H)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DecouplingWarning)
        rho = interaction_bound(frf)
        s = interaction_summary(frf)
    ref = _eig_rho(H)
    fin = np.isfinite(ref)
    assert np.array_equal(np.isfinite(rho), fin)
    # eigvals of a nonnegative matrix: the root to 1e-12, or rounding (~1e-15) when it is 0
    np.testing.assert_allclose(rho[fin], ref[fin], rtol=1e-11, atol=1e-13)
    st_ = s.stats["interaction_bound"]
    assert st_.max == rho.max()
    if fin.all():
        assert st_.median == pytest.approx(float(np.median(rho)), rel=1e-15, abs=1e-300)
        assert st_.p90 == pytest.approx(float(np.quantile(rho, 0.9)), rel=1e-15, abs=1e-300)
    assert s.dominant_fraction == float(np.mean(rho < 1.0))
    assert s.n_freq == N
    text = s.summary()
    assert f"({N} frequencies" in text and f"{100 * s.dominant_fraction:.1f}%" in text


@pytest.mark.parametrize("side", ["out", "in"])
@pytest.mark.parametrize("e", [12.0, 40.0])
def test_robust_search_of_an_exact_plant_in_units_far_apart_decouples_it(side, e):
    """The search equilibrates the plant, so its fits do not depend on the units; before
    the fix it scored each candidate through numpy's pinv of the transforms in the data's
    units, which blurred them: every tensor candidate of an exact plant with channels 1e12
    apart scored rho(|E|) = 1, and at 1e40 the identity (2.0) won."""
    from frfdecouple import robust_decouple

    f, Ty, S, Tu = _exact()
    d = 10.0 ** np.array([0.0, -e, e / 2])
    H = np.einsum("im,mf,mj->ijf", Ty, S, Tu, optimize=True)
    H = H * (d[:, None, None] if side == "out" else d[None, :, None])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DecouplingWarning)
        res = robust_decouple(FRF(f, H), restarts=0, refine=False)
    assert res.chosen.startswith("tensor/")
    assert res.chosen_candidate.median < 1e-12
    assert interaction_bound(res.best.decoupled).max() < 1e-12


# -- 7. seeds and the summary text --------------------------------------------------------
@pytest.mark.parametrize("shape", [(3, 3, 3), (4, 3, 3), (3, 5, 2)])
def test_other_seeds_give_the_same_decoupling_of_a_well_posed_exact_plant(shape):
    n_out, n_in, r = shape
    rng = np.random.default_rng(sum(shape))
    f = np.geomspace(1.0, 100.0, 30)
    Ty, Tu = rng.standard_normal((n_out, r)), rng.standard_normal((r, n_in))
    w = f[None, :] / np.geomspace(2.0, 50.0, r)[:, None]
    H = np.einsum("im,mf,mj->ijf", Ty, 1.0 / (1.0 - w**2 + 0.2j * w), Tu, optimize=True)
    frf = FRF(f, H)
    ref = decouple(frf, rank=r, seed=0)
    again = decouple(frf, rank=r, seed=0)
    assert np.array_equal(ref.Ty, again.Ty) and np.array_equal(ref.Tu, again.Tu)
    for seed in (1, 7, 123):
        d = decouple(frf, rank=r, seed=seed)
        # the normalisation fixes scale, sign and order: the same factors to rounding
        # times the conditioning of the planted transforms (about 10)
        np.testing.assert_allclose(d.Ty, ref.Ty, atol=1e-12)
        np.testing.assert_allclose(d.Tu, ref.Tu, atol=1e-12)
        assert d.rel_error < 1e-13


def test_summary_text_is_the_fields():
    f, Ty, S, Tu = _exact()
    H = np.einsum("im,mf,mj->ijf", Ty, S, Tu, optimize=True)
    d = decouple(FRF(f, H), band=(2.0, 50.0))
    text = d.summary()
    diag = d.diagnostics
    a = diag.interaction_after.stats["interaction_bound"]
    b = diag.interaction_before.stats["interaction_bound"]
    assert f"relative reconstruction error: {d.rel_error:.3e}" in text
    assert f"cond(Ty) = {diag.cond_Ty:.3g}, cond(Tu) = {diag.cond_Tu:.3g}" in text
    assert (f"raw {b.median:.3g} / {b.p90:.3g}, decoupled {a.median:.3g} / {a.p90:.3g}"
            in text)
    assert "band 2-50 Hz" in text
    # the reported interaction is the decoupled plant's over the band, recomputed
    sub = d.decoupled.select(d.decoupled.band_mask(2.0, 50.0))
    assert a == MeasureStats.of(interaction_bound(sub))


# -- decouple of a plant whose channels are in units far apart -----------------------------------
def _exact_modal(n: int = 3, seed: int = 0) -> tuple[FRF, np.ndarray, np.ndarray]:
    """An exact ``Ty diag(s) Tu`` plant of lightly damped channels, with its ``Ty``, ``Tu``."""
    rng = np.random.default_rng(seed)
    f = np.linspace(1.0, 100.0, 200)
    s = 2j * np.pi * f
    wn = 2 * np.pi * np.linspace(2.0, 80.0, n)
    S = 1.0 / (s[None, :] ** 2 + 0.1 * wn[:, None] * s[None, :] + wn[:, None] ** 2)
    Ty, Tu = rng.standard_normal((n, n)), rng.standard_normal((n, n))
    return FRF(f, np.einsum("im,mf,mj->ijf", Ty, S, Tu, optimize=True)), Ty, Tu


@pytest.mark.parametrize("out_exp, in_exp", [
    ([0, -2, 1], [0, 0, 0]),      # a spread of 10^3 (2^10), above the threshold (2^8)
    ([0, 0, 0], [0, 1.5, -1.5]),  # inputs 10^3 apart
    ([0, -5, 2.5], [0, 0, 0]),    # 10^7.5, above the threshold until session 14 (2^20)
    ([0, -8, 4], [0, 0, 0]),      # 1e12: fitted in the data's units, rho(|E|) was 2.4
    ([0, 0, 0], [30, 0, -12]),    # inputs 1e42 apart
    ([0, -40, 20], [-60, 0, 30]),
])
def test_decouple_is_exact_for_channels_in_units_far_apart(out_exp, in_exp):
    """An exact plant is decoupled to rounding whatever the units of its channels: a fit in
    the data's units all but ignored the small channels (median rho(|E|) 1e-8 at a spread of
    1e9, 2.4 at 1e15); the plant is now fitted balanced by exact powers of two, and the
    transforms are the planted ones in the data's units."""
    base, Ty0, Tu0 = _exact_modal()
    frf = _in_units(base, out_exp, in_exp)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no warning: nothing is wrong with this plant
        dec = decouple(frf)
    assert dec.rel_error < 1e-13
    assert dec.diagnostics.interaction_after.stats["interaction_bound"].max < 1e-12
    assert any("units far apart" in n for n in dec.diagnostics.notes)
    # the planted columns of Ty and rows of Tu, in the data's units, up to scale and order
    d1, d2 = 10.0 ** np.asarray(out_exp, float), 10.0 ** np.asarray(in_exp, float)
    for got, want in ((dec.Ty / d1[:, None], Ty0), ((dec.Tu / d2[None, :]).T, Tu0.T)):
        g = got / np.linalg.norm(got, axis=0)
        w = want / np.linalg.norm(want, axis=0)
        assert np.abs(g.T @ w).max(axis=1).min() > 1 - 1e-12
    # the transforms' inverses are those that formed the decoupled plant
    G = np.einsum("ij,jkf,kl->ilf", dec.output_transform, frf.H, dec.input_transform,
                  optimize=True)
    np.testing.assert_allclose(G, dec.decoupled.H, rtol=0, atol=1e-12 * np.abs(G).max())


@pytest.mark.parametrize("e", [4.5, 5.0, 5.3])
def test_a_fit_in_units_far_apart_keeps_its_accuracy_through_save_load_and_apply(e, tmp_path):
    """A fit of a plant whose outputs are 10^6 to 10^7 apart (fitted balanced) has transforms
    of condition 4e6 to 5e7, below the condition at which an inverse is taken rescaled:
    saved and loaded, or given to apply, its decoupled plant was formed by pinv and kept
    rho(|E|) of 1.4e-11 to 4.8e-11 instead of the fit's 1e-13. The transforms' rows spread
    over 2^20 and more: they are now inverted rescaled from the transforms alone."""
    from frfdecouple import apply, load_decoupling

    base, _, _ = _exact_modal()
    frf = _in_units(base, [0.0, -e, e / 3], [0.0, 0.0, 0.0])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DecouplingWarning)
        dec = decouple(frf)
        assert any("units far apart" in n for n in dec.diagnostics.notes)
        dec.save(tmp_path / "dec.json")
        again = (load_decoupling(tmp_path / "dec.json").apply(frf), apply(frf, dec.Ty, dec.Tu))
    own = interaction_bound(dec.decoupled)
    for other in again:
        rho = interaction_bound(other.decoupled)
        assert np.median(rho) < 1e-12  # the fit's own: 3e-14 to 3e-13
        assert rho.max() < 2 * own.max() + 1e-13
        # the same inverses, bit for bit: the rule reads the transforms alone
        np.testing.assert_array_equal(other.input_transform, dec.input_transform)
        np.testing.assert_array_equal(other.output_transform, dec.output_transform)


@pytest.mark.parametrize("e", [3.0, 12.0])
def test_apply_and_the_search_judge_a_plant_in_units_far_apart_as_decouple_does(e):
    """apply of a fit's transforms and robust_decouple's chosen result treat a plant whose
    channels are in units far apart as decouple does: the diagonal solved and the
    conditioning judged in the balanced units. They warned 'ill-conditioned transforms:
    cond(Ty) = 1.4e5' (4e18 at a spread of 1e18) for transforms that units alone set apart,
    and apply's diagonal was solved in the data's units."""
    from frfdecouple import apply, robust_decouple

    base, _, _ = _exact_modal()
    frf = _in_units(base, [0.0, -e, e / 2], [0.0, 0.0, 0.0])
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # nothing is wrong with this plant: no warning
        dec = decouple(frf)
        again = apply(frf, dec.Ty, dec.Tu)
        best = robust_decouple(frf).best
    np.testing.assert_array_equal(again.siso, dec.siso)
    assert again.rel_error == dec.rel_error
    assert best.rel_error < 1e-13
    assert np.median(interaction_bound(best.decoupled)) < 1e-13


def test_ordinary_square_transforms_keep_the_pseudo_inverse():
    """Transforms of rows and columns within three decades keep numpy's pinv, bit for bit."""
    from frfdecouple.decoupling._result import transform_inverse

    rng = np.random.default_rng(3)
    for n in (2, 3, 5, 8):
        T = rng.standard_normal((n, n)) * np.exp2(rng.uniform(0, 9, n))[:, None]
        np.testing.assert_array_equal(transform_inverse(T), np.linalg.pinv(T))


def test_the_units_shortcut_answers_as_the_solve_of_the_scalings():
    """``unit_scalings_of`` skips the scalings' solve when the entries' RMS magnitudes spread
    over at most half a binade below UNIT_SPREAD_MAX (the solve cannot then find a spread
    above it): on plants whose channels spread from 2^0 to 2^40, with and without zero
    entries, its answer is the solve's, and the shortcut is taken only where the bound says
    so."""
    from frfdecouple.decoupling._units import (
        UNIT_SPREAD_MAX,
        _units_near,
        _units_solved,
        unit_scalings_of,
    )

    rng = np.random.default_rng(7)
    taken = solved = 0
    for k in range(400):
        n_out, n_in = rng.integers(1, 7, size=2)
        spread = rng.uniform(0.0, 40.0)
        e_out = rng.uniform(0.0, spread, n_out)
        e_in = rng.uniform(0.0, spread, n_in) * rng.integers(0, 2)
        H = (rng.standard_normal((n_out, n_in, 16)) + 1j * rng.standard_normal((n_out, n_in, 16)))
        H *= np.exp2(e_out)[:, None, None] * np.exp2(e_in)[None, :, None]
        if k % 5 == 0:
            H[rng.integers(n_out), rng.integers(n_in)] = 0.0  # an all-zero entry: the solve
        got, want = unit_scalings_of([H]), _units_solved(H)
        if want is None:
            assert got is None
        else:
            assert got is not None
            np.testing.assert_array_equal(got[0], want[0])
            np.testing.assert_array_equal(got[1], want[1])
        near = _units_near(H)
        if near:
            M = np.sqrt(np.mean(np.abs(H) ** 2, axis=2))
            assert M.min() > 0 and np.log2(M.max() / M.min()) <= np.log2(UNIT_SPREAD_MAX) - 0.5
        taken += near
        solved += want is not None
    assert taken > 50 and solved > 50  # both paths were exercised


@pytest.mark.filterwarnings("ignore:ill-conditioned transforms")
def test_decouple_in_ordinary_units_is_fitted_as_it_is():
    """Below the threshold the plant is fitted in its units, as before (no note)."""
    base, _, _ = _exact_modal()
    for frf in (base, _in_units(base, [0, -0.5, 0.5], [0.25, 0, 0])):  # 10 apart at most
        dec = decouple(frf)
        assert not any("units far apart" in n for n in dec.diagnostics.notes)
        assert dec.rel_error < 1e-13


def test_negligible_channels_are_told_in_balanced_units():
    """A rank above the plant's is reported also when its channels are in units far apart,
    and channels in units far apart are not called negligible for their units alone."""
    base, _, _ = _exact_modal(4, seed=2)
    rng = np.random.default_rng(3)
    f = base.freq
    s = 2j * np.pi * f
    S = np.stack([1.0 / (s**2 + 2.0 * s + 400.0), 1.0 / (s**2 + 5.0 * s + 9e4)])
    H = np.einsum("im,mf,mj->ijf", rng.standard_normal((4, 2)), S, rng.standard_normal((2, 4)),
                  optimize=True)
    low_rank = _in_units(FRF(f, H), [0, -12, 6, 0], [0, 0, 0, 0])
    with pytest.warns(DecouplingWarning, match=r"negligible over the fit band .* lower the rank "
                                               r"to 2"):
        decouple(low_rank)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        decouple(_in_units(base, [0, -12, 6, 0], [0, 0, 0, 0]))


@pytest.mark.parametrize("k", [8, 14, 30])
def test_decouple_blocks_is_exact_for_channels_in_units_far_apart(k):
    """A planted block plant with inputs 10^k apart: fitted in the data's units its
    rel_error was 1.8e-11 (k = 8) to 7e-9 (k = 14); fitted balanced, with the blocks solved
    and the block convention's orthonormal factors formed row by row, it is exact, and the
    transforms are not called ill-conditioned for their units."""
    from frfdecouple import decouple_blocks
    from frfdecouple.examples import planted_block_system

    p = planted_block_system(5, blocks=(2, 2, 1), n_freq=300, seed=0)
    frf = _in_units(p.frf, np.zeros(5), np.linspace(-k / 2, k / 2, 5))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        b = decouple_blocks(frf, (2, 2, 1))
    assert b.rel_error < 1e-13
    assert b.diagnostics.block_interaction[1] < 1e-11  # p90 of the block interaction bound
    assert any("units far apart" in n for n in b.diagnostics.notes)
    G = np.einsum("ij,jkf,kl->ilf", b.output_transform, frf.H, b.input_transform,
                  optimize=True)
    np.testing.assert_allclose(G, b.decoupled.H, rtol=0, atol=1e-12 * np.abs(G).max())


@pytest.mark.parametrize("out_exp", [[0, -4, 2], [0, -8, 4], [0, -20, 10]])
def test_decouple_sets_is_exact_for_channels_in_units_far_apart(out_exp):
    """Two exact sets of one plant (other grids, other gains) in units far apart: the pooled
    fit in the data's units gave rel_error 6e-13 at 1e12 and 3.6e-4 at 1e30 (and a set 'less
    diagonally dominant than the raw plant'); fitted balanced, it is exact."""
    from frfdecouple import decouple_sets

    base, _, _ = _exact_modal()
    other = FRF(base.freq[::2], 1.5 * base.H[:, :, ::2])
    sets = [_in_units(base, out_exp, [0, 0, 0]), _in_units(other, out_exp, [0, 0, 0])]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        r = decouple_sets(sets)
    assert r.rel_error < 1e-13 and r.worst_median < 1e-12
    assert any("units far apart" in n for n in r.notes)


def test_band_messages_keep_the_edges_digits():
    """A band between two close edges was printed '(1000, 1000)': the edges keep 12 digits."""
    frf = FRF(np.linspace(1.0, 1000.0, 50), np.ones((2, 2, 50)))
    with pytest.raises(ValueError, match=r"band \(999\.9999, 999\.99999\) Hz contains 0 "
                                         r"frequencies; the fit needs at least 2"):
        decouple(frf, band=(999.9999, 999.99999))
    with pytest.raises(ValueError, match=r"got \(1000\.5, 1000\.25\) Hz"):
        decouple(frf, band=(1000.5, 1000.25))


def test_robust_decouple_sets_in_units_far_apart_is_exact_and_quiet():
    """The robust sets search chose exact transforms of sets 1e30 apart but warned that they
    were ill-conditioned (cond(Ty) = inf in the data's units); the sets are now evaluated
    as decouple_sets evaluates them, in balanced units."""
    from frfdecouple import robust_decouple_sets

    base, _, _ = _exact_modal()
    other = FRF(base.freq[::2], 1.5 * base.H[:, :, ::2])
    sets = [_in_units(base, [0, -20, 10], [0, 0, 0]), _in_units(other, [0, -20, 10], [0, 0, 0])]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        r = robust_decouple_sets(sets)
    assert r.best.worst_median < 1e-12 and r.best.rel_error < 1e-13
