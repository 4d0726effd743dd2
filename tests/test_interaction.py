"""Interaction measures: hand-checked references, invariances, error paths."""

from __future__ import annotations

import dataclasses
import json
import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from frfdecouple import (
    FRF,
    DecouplingWarning,
    InteractionSummary,
    MeasureStats,
    gershgorin_ratio,
    interaction_bound,
    interaction_summary,
    offdiagonal_energy,
    rga,
    rga_number,
)

seeds = st.integers(min_value=0, max_value=2**32 - 1)


def _random_frf(rng: np.random.Generator, n_out: int, n_in: int, n_freq: int = 7) -> FRF:
    H = rng.standard_normal((n_out, n_in, n_freq)) + 1j * rng.standard_normal((n_out, n_in, n_freq))
    return FRF(np.linspace(1.0, 10.0, n_freq), H)


def _const(G: np.ndarray, n_freq: int = 3) -> FRF:
    G = np.asarray(G, dtype=complex)
    return FRF(np.arange(1.0, n_freq + 1.0), np.repeat(G[:, :, None], n_freq, axis=2))


# -- RGA -------------------------------------------------------------------------------
@settings(max_examples=40, deadline=None)
@given(seeds)
def test_rga_2x2_matches_bristol_formula(seed):
    # Reference: lambda_11 = 1 / (1 - g12 g21 / (g11 g22)), Lambda = [[l, 1-l], [1-l, l]]
    # (Skogestad & Postlethwaite 2005, eq. 3.69).
    frf = _random_frf(np.random.default_rng(seed), 2, 2)
    H = frf.H
    lam = 1.0 / (1.0 - H[0, 1] * H[1, 0] / (H[0, 0] * H[1, 1]))
    L = rga(frf)
    assert L.shape == (2, 2, frf.n_freq)
    np.testing.assert_allclose(L[0, 0], lam, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(L[1, 1], lam, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(L[0, 1], 1 - lam, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(L[1, 0], 1 - lam, rtol=1e-9, atol=1e-9)


def test_rga_hand_value():
    # G = [[1, 0.5], [0.5, 1]]: lambda_11 = 1 / (1 - 0.25) = 4/3.
    L = rga(_const([[1.0, 0.5], [0.5, 1.0]]))
    np.testing.assert_allclose(L[:, :, 0], [[4 / 3, -1 / 3], [-1 / 3, 4 / 3]], atol=1e-14)


@pytest.mark.parametrize("kind", ["diagonal", "lower", "upper"])
def test_rga_of_diagonal_or_triangular_plant_is_identity(kind):
    rng = np.random.default_rng(3)
    frf = _random_frf(rng, 4, 4)
    H = np.array(frf.H)
    mask = {"diagonal": np.eye(4, dtype=bool), "lower": np.tril(np.ones((4, 4), bool)),
            "upper": np.triu(np.ones((4, 4), bool))}[kind]
    H[~mask] = 0
    plant = FRF(frf.freq, H)
    np.testing.assert_allclose(rga(plant), np.repeat(np.eye(4)[:, :, None], 7, axis=2),
                               atol=1e-12)
    np.testing.assert_allclose(rga_number(plant), 0.0, atol=1e-12)


def test_rga_number_of_diagonal_plant_is_zero():
    f = np.linspace(1, 10, 5)
    H = np.zeros((3, 3, 5), complex)
    for i in range(3):
        H[i, i] = (i + 1) / (1 + 1j * f)
    np.testing.assert_allclose(rga_number(FRF(f, H)), 0.0, atol=1e-14)  # g * (1/g) rounding


@settings(max_examples=30, deadline=None)
@given(seeds, st.integers(min_value=2, max_value=5))
def test_rga_rows_and_columns_sum_to_one(seed, n):
    L = rga(_random_frf(np.random.default_rng(seed), n, n))
    np.testing.assert_allclose(L.sum(axis=0), 1.0, atol=1e-8)
    np.testing.assert_allclose(L.sum(axis=1), 1.0, atol=1e-8)


def test_rga_non_square_uses_pseudo_inverse():
    rng = np.random.default_rng(5)
    frf = _random_frf(rng, 2, 4)
    L = rga(frf)
    assert L.shape == (2, 4, 7)
    # only the sums along the smaller dimension (here: over inputs, per output) are 1
    np.testing.assert_allclose(L.sum(axis=1), 1.0, atol=1e-10)
    G = frf.H[:, :, 0]
    np.testing.assert_allclose(L[:, :, 0], G * np.linalg.pinv(G).T, atol=1e-14)
    assert not np.allclose(L.sum(axis=0), 1.0)


def test_rga_singular_frequency_is_nan_with_warning():
    H = np.repeat(np.array([[1.0, 2.0], [3.0, 4.0]], complex)[:, :, None], 3, axis=2)
    H[:, :, 1] = [[1.0, 2.0], [2.0, 4.0]]  # singular
    with pytest.warns(DecouplingWarning, match=r"singular at 1 frequency/ies \(first 2 Hz\)"):
        L = rga(FRF([1.0, 2.0, 3.0], H))
    assert np.all(np.isnan(L[:, :, 1]))
    assert np.all(np.isfinite(L[:, :, [0, 2]]))


# -- Gershgorin ratios -------------------------------------------------------------------
def test_gershgorin_hand_values():
    G = np.array([[2.0, 1.0, -1.0], [0.5, 1.0, 0.0], [0.0, 3.0, 4.0j]])
    frf = _const(G)
    row = gershgorin_ratio(frf, axis="row")
    col = gershgorin_ratio(frf, axis="column")
    assert row.shape == col.shape == (3, 3)
    np.testing.assert_allclose(row[:, 0], [2 / 2, 0.5 / 1, 3 / 4])
    np.testing.assert_allclose(col[:, 0], [0.5 / 2, 4 / 1, 1 / 4])
    np.testing.assert_allclose(gershgorin_ratio(frf)[:, 0], row[:, 0])  # default: row


def test_gershgorin_zero_diagonal_gives_inf_with_warning():
    H = np.repeat(np.array([[1.0, 0.5], [0.5, 1.0]], complex)[:, :, None], 3, axis=2)
    H[1, 1, 2] = 0
    with pytest.warns(DecouplingWarning, match=r"diagonal element \(y2, u2\) is zero at 3 Hz"):
        r = gershgorin_ratio(FRF([1.0, 2.0, 3.0], H), axis="column")
    assert r[1, 2] == np.inf
    assert np.all(np.isfinite(r[:, :2])) and np.isfinite(r[0, 2])


# -- rho(|E|) --------------------------------------------------------------------------
@settings(max_examples=40, deadline=None)
@given(seeds)
def test_interaction_bound_2x2_formula(seed):
    frf = _random_frf(np.random.default_rng(seed), 2, 2)
    H = frf.H
    ref = np.sqrt(np.abs(H[0, 1] * H[1, 0]) / np.abs(H[0, 0] * H[1, 1]))
    np.testing.assert_allclose(interaction_bound(frf), ref, rtol=1e-12)


def test_interaction_bound_3x3_uniform_coupling():
    # |E| = c (J - I) for G_ij = c G_jj (i != j): Perron root (n - 1) c = 2 c.
    c = 0.3
    d = np.array([2.0, -1.0 + 1j, 0.5j])
    G = (np.eye(3) + c * (np.ones((3, 3)) - np.eye(3))) * d[None, :]
    np.testing.assert_allclose(interaction_bound(_const(G)), 2 * c, rtol=1e-12)


def test_interaction_bound_of_diagonal_plant_is_zero():
    assert np.all(interaction_bound(_const(np.diag([1.0, 2.0, 3.0]))) == 0.0)


@settings(max_examples=30, deadline=None)
@given(seeds, st.integers(min_value=2, max_value=4))
def test_interaction_bound_invariant_to_diagonal_scaling(seed, n):
    rng = np.random.default_rng(seed)
    frf = _random_frf(rng, n, n)
    d1 = rng.uniform(0.01, 100, n) * np.exp(1j * rng.uniform(-np.pi, np.pi, n))
    # input scalings of distinct magnitudes (a factor of at least 10^(2 / (n - 1)) apart, in
    # random order): row Gershgorin ratios are invariant to scalings of equal magnitude, and
    # independent uniform draws came within 0.1 % of that by chance (seed 16113085)
    d2 = rng.permutation(np.logspace(-1, 1, n)) * np.exp(1j * rng.uniform(-np.pi, np.pi, n))
    scaled = FRF(frf.freq, d1[:, None, None] * frf.H * d2[None, :, None])
    np.testing.assert_allclose(interaction_bound(scaled), interaction_bound(frf), rtol=1e-9)
    # the Gershgorin ratios, by contrast, are not invariant
    assert not np.allclose(gershgorin_ratio(scaled), gershgorin_ratio(frf), rtol=1e-3)


def _interaction_matrix(G: np.ndarray) -> np.ndarray:
    E = G / np.diag(G)[None, :]
    np.fill_diagonal(E, 0)
    return E


@settings(max_examples=30, deadline=None)
@given(seeds)
def test_interaction_bound_equals_mu_for_2x2(seed):
    # For 2x2, E = [[0, e12], [e21, 0]]: rho(E Delta) = sqrt(|e12 e21|) for every
    # unitary diagonal Delta, so mu(E) = sqrt(|e12 e21|) exactly.
    rng = np.random.default_rng(seed)
    G = rng.standard_normal((2, 2)) + 1j * rng.standard_normal((2, 2))
    E = _interaction_matrix(G)
    mu = np.sqrt(abs(E[0, 1] * E[1, 0]))
    np.testing.assert_allclose(interaction_bound(_const(G, 1))[0], mu, rtol=1e-12)
    for _ in range(5):
        delta = np.diag(np.exp(1j * rng.uniform(-np.pi, np.pi, 2)))
        np.testing.assert_allclose(np.max(np.abs(np.linalg.eigvals(E @ delta))), mu, rtol=1e-9)


@settings(max_examples=20, deadline=None)
@given(seeds)
def test_interaction_bound_bounds_mu_from_above_3x3(seed):
    # mu(E) = max over unitary diagonal Delta of rho(E Delta) (complex diagonal structure,
    # Doyle 1982): every sampled Delta is a lower bound on mu, so rho(|E|) must exceed it.
    rng = np.random.default_rng(seed)
    G = rng.standard_normal((3, 3)) + 1j * rng.standard_normal((3, 3))
    E = _interaction_matrix(G)
    bound = interaction_bound(_const(G, 1))[0]
    lower = 0.0
    for _ in range(200):
        delta = np.exp(1j * rng.uniform(-np.pi, np.pi, 3))
        lower = max(lower, float(np.max(np.abs(np.linalg.eigvals(E * delta[None, :])))))
    assert lower <= bound * (1 + 1e-12)


def test_interaction_bound_equals_mu_for_nonnegative_interaction():
    # For E >= 0 element-wise, Delta = I attains rho(|E|), so mu(E) = rho(|E|) = rho(E).
    G = np.array([[1.0, 0.2, 0.7], [0.4, 2.0, 0.1], [0.3, 0.9, 0.5]])
    E = _interaction_matrix(G)
    np.testing.assert_allclose(interaction_bound(_const(G))[0],
                               np.max(np.abs(np.linalg.eigvals(E))), rtol=1e-12)


def test_interaction_bound_zero_diagonal_gives_inf_with_warning():
    with pytest.warns(DecouplingWarning, match="interaction_bound: diagonal element"):
        r = interaction_bound(_const([[0.0, 1.0], [1.0, 1.0]]))
    assert np.all(r == np.inf)


# -- off-diagonal energy -----------------------------------------------------------------
def test_offdiagonal_energy_hand_value_and_non_square():
    np.testing.assert_allclose(offdiagonal_energy(_const([[3.0, 1.0], [1.0, 4.0]])),
                               np.sqrt(2) / 5)
    # non-square: leading diagonal G_00, G_11; off-diagonal everything else
    G = np.array([[1.0, 2.0, 2.0], [0.0, 1.0, 1.0]])
    np.testing.assert_allclose(offdiagonal_energy(_const(G)), 3 / np.sqrt(2))


def test_offdiagonal_energy_zero_diagonal():
    with pytest.warns(DecouplingWarning, match="every diagonal element is zero at 1 Hz"):
        r = offdiagonal_energy(_const([[0.0, 1.0], [1.0, 0.0]]))
    assert np.all(r == np.inf)


# -- errors ------------------------------------------------------------------------------
@pytest.mark.parametrize("func", [rga_number, gershgorin_ratio, interaction_bound,
                                  interaction_summary])
def test_square_only_measures_reject_non_square(func):
    frf = _random_frf(np.random.default_rng(0), 2, 3)
    with pytest.raises(ValueError, match=r"needs a square plant .*n_out=2, n_in=3"):
        func(frf)


def test_gershgorin_bad_axis():
    with pytest.raises(ValueError, match=r"axis must be 'row' or 'column', got 'diag'"):
        gershgorin_ratio(_const(np.eye(2)), axis="diag")  # type: ignore[arg-type]


def test_measures_reject_non_frf():
    with pytest.raises(TypeError, match="frf must be an FRF"):
        interaction_bound(np.ones((2, 2, 3)))


def test_measures_accept_python_control_frd():
    control = pytest.importorskip("control")
    frf = _random_frf(np.random.default_rng(1), 2, 2)
    frd = control.frd(np.array(frf.H), frf.omega)
    np.testing.assert_allclose(interaction_bound(frd), interaction_bound(frf), rtol=1e-12)
    np.testing.assert_allclose(rga(frd), rga(frf), rtol=1e-12)
    s = interaction_summary(frd)
    assert s.n_freq == frf.n_freq


# -- summary ---------------------------------------------------------------------------
def _coupled_plant() -> FRF:
    f = np.linspace(1.0, 100.0, 100)  # 1, 2, ..., 100 Hz
    s = 2j * np.pi * f
    S = np.stack([1 / (s**2 + 2 * 0.05 * w * s + w**2) for w in 2 * np.pi * np.array([5.0, 30.0])])
    H = np.einsum("ik,kf,kj->ijf", [[1.0, 0.3], [0.2, 1.0]], S, [[1.0, -0.4], [0.1, 1.0]])
    return FRF(f, H)


def test_summary_statistics_match_numpy_and_band_edges_are_inclusive():
    frf = _coupled_plant()
    s = interaction_summary(frf, band=(10.0, 50.0))
    assert isinstance(s, InteractionSummary)
    assert s.n_freq == 41  # 10, 11, ..., 50: both edges inside
    assert s.band == (10.0, 50.0) and s.freq_range == (10.0, 50.0)
    sub = frf.band(10.0, 50.0)
    rho = interaction_bound(sub)
    ref = {
        "interaction_bound": rho,
        "gershgorin_row": gershgorin_ratio(sub, "row").max(axis=0),
        "gershgorin_column": gershgorin_ratio(sub, "column").max(axis=0),
        "rga_number": rga_number(sub),
        "offdiagonal_energy": offdiagonal_energy(sub),
    }
    assert list(s.stats) == list(ref)
    for key, values in ref.items():
        st_ = s.stats[key]
        assert isinstance(st_, MeasureStats)
        np.testing.assert_allclose(st_.median, np.median(values), rtol=1e-12)
        np.testing.assert_allclose(st_.p90, np.percentile(values, 90), rtol=1e-12)
        np.testing.assert_allclose(st_.max, np.max(values), rtol=1e-12)
    assert s.dominant_fraction == pytest.approx(np.mean(rho < 1))
    assert s.dominant_fraction == 1.0
    full = interaction_summary(frf)  # loses dominance near the 5 Hz resonance
    assert full.dominant_fraction == pytest.approx(np.mean(interaction_bound(frf) < 1))
    assert 0 < full.dominant_fraction < 1


def test_summary_dominant_fraction_hand_checked():
    # rho(|E|) = c for G = [[1, c], [c, 1]]: c = 0.5, 0.5, 2, 2, 2 -> 2/5 dominant.
    c = np.array([0.5, 0.5, 2.0, 2.0, 2.0])
    H = np.stack([np.stack([np.ones(5), c]), np.stack([c, np.ones(5)])]).astype(complex)
    s = interaction_summary(FRF(np.arange(1.0, 6.0), H))
    assert s.dominant_fraction == pytest.approx(0.4)
    assert s.stats["interaction_bound"].median == pytest.approx(2.0)
    assert s.stats["interaction_bound"].max == pytest.approx(2.0)


def test_summary_with_zero_diagonal_warns_once_and_is_serialisable():
    frf = _coupled_plant()
    H = np.array(frf.H)
    H[0, 0, 85:] = 0
    plant = FRF(frf.freq, H)
    with pytest.warns(DecouplingWarning, match="interaction_summary: diagonal element") as rec:
        s = interaction_summary(plant)
    assert len([w for w in rec if issubclass(w.category, DecouplingWarning)]) == 1
    assert s.stats["interaction_bound"].max == np.inf
    assert s.stats["interaction_bound"].p90 == np.inf  # top 15 of 100 values are inf
    assert np.isfinite(s.stats["interaction_bound"].median)
    d = s.to_dict()
    text = json.dumps(d, allow_nan=False)
    assert json.loads(text)["stats"]["interaction_bound"]["max"] == "inf"
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        interaction_summary(plant, _quiet=True)


def test_summary_is_frozen_and_readable():
    s = interaction_summary(_coupled_plant(), band=(10.0, 50.0))
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.n_freq = 3  # type: ignore[misc]
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.stats["interaction_bound"].median = 0.0  # type: ignore[misc]
    text = str(s)
    assert "band 10-50 Hz" in text and "41 frequencies" in text
    for key in s.stats:
        assert key in s.table()
    assert f"{s.stats['rga_number'].median:.4g}" in s.table()
    assert "all frequencies" in str(interaction_summary(_coupled_plant()))


def test_summary_band_errors():
    frf = _coupled_plant()
    with pytest.raises(ValueError, match="lies outside the data"):
        interaction_summary(frf, band=(200.0, 300.0))
    with pytest.raises(ValueError, match="low < high"):
        interaction_summary(frf, band=(50.0, 10.0))
    with pytest.raises(TypeError, match="band must be a pair"):
        interaction_summary(frf, band=5.0)  # type: ignore[arg-type]


# -- the summary's rho(|E|) from bounds, the other measures on first read ---------------
def _coupled(n: int, n_freq: int, seed: int, zero_diag_at: int | None = None):
    from frfdecouple import FRF

    rng = np.random.default_rng(seed)
    f = np.linspace(1.0, 100.0, n_freq)
    H = rng.standard_normal((n, n, n_freq)) + 1j * rng.standard_normal((n, n, n_freq))
    H *= np.exp(rng.standard_normal((n, n, 1)))  # spread the entries' scales
    H[np.arange(n), np.arange(n)] *= 1.0 + 3.0 * rng.random((n, 1))
    if zero_diag_at is not None:
        H[1, 1, zero_diag_at] = 0.0
    return FRF(f, H)


@pytest.mark.parametrize(("n", "n_freq", "seed", "zero"), [
    (3, 500, 0, None), (5, 301, 1, None), (8, 1000, 2, 7), (12, 257, 3, None), (4, 80, 4, 3),
])
def test_summary_rho_statistics_equal_the_full_computation(n, n_freq, seed, zero):
    from frfdecouple import interaction_bound, interaction_summary
    from frfdecouple.interaction._measures import MeasureStats

    frf = _coupled(n, n_freq, seed, zero)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rho = interaction_bound(frf)
        s = interaction_summary(frf)
    # exact (not approximately): the selected roots are the ones the full stack gives
    assert s.stats["interaction_bound"] == MeasureStats.of(rho)
    assert s.dominant_fraction == float(np.mean(rho < 1.0))


def test_summary_other_measures_on_first_read_and_as_a_dict():
    import pickle

    from frfdecouple import gershgorin_ratio, interaction_summary, rga_number
    from frfdecouple.interaction import MEASURES
    from frfdecouple.interaction._measures import MeasureStats

    frf = _coupled(4, 200, 5)
    s = interaction_summary(frf)
    assert s.stats._done is None  # nothing but rho(|E|) computed yet
    assert list(s.stats) == list(MEASURES) and len(s.stats) == len(MEASURES)
    assert s.stats["rga_number"] == MeasureStats.of(rga_number(frf))
    assert s.stats["gershgorin_row"] == MeasureStats.of(np.max(gershgorin_ratio(frf), axis=0))
    assert s.stats._done is not None
    plain = dict(s.stats)
    assert s.stats == plain and plain == s.stats
    back = pickle.loads(pickle.dumps(s))
    assert back == s and isinstance(back.stats, dict)
    with pytest.raises(KeyError, match="nope"):
        s.stats["nope"]
    with pytest.raises(TypeError, match="does not support item assignment"):
        s.stats["rga_number"] = plain["rga_number"]  # type: ignore[index]
