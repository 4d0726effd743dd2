"""Planted systems (examples._planted): ground truth, noise level, congruence metric."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from frfdecouple.examples import factor_congruence, modal_system, planted_system, swamp_system


def test_exact_system_is_ty_s_tu():
    p = planted_system(4, 3, n_freq=64, rank=2, cond=20.0, seed=3)
    H = np.einsum("im,mf,mj->ijf", p.Ty, p.siso, p.Tu)
    np.testing.assert_allclose(p.frf.H, H, rtol=0, atol=1e-15)
    assert p.noise_std == 0.0
    assert p.Ty.shape == (4, 2) and p.Tu.shape == (2, 3) and p.rank == 2
    # documented channels: w^2 / (s^2 + 2 zeta w s + w^2), natural frequency in Hz
    s = 2j * np.pi * p.frf.freq
    w = 2 * np.pi * p.natural_freq[:, None]
    np.testing.assert_allclose(p.siso, w**2 / (s**2 + 2 * p.damping[:, None] * w * s + w**2),
                               rtol=1e-13)
    assert p.frf.freq[0] == pytest.approx(1.0) and p.frf.freq[-1] == pytest.approx(1000.0)


def test_condition_numbers_are_as_planted():
    p = planted_system(6, 6, n_freq=8, cond=100.0, seed=1)
    assert np.linalg.cond(p.Ty) == pytest.approx(100.0, rel=1e-10)
    assert np.linalg.cond(p.Tu) == pytest.approx(100.0, rel=1e-10)


def test_noise_level_relative_to_mean_magnitude():
    clean = planted_system(5, n_freq=4000, seed=2)
    noisy = planted_system(5, n_freq=4000, noise=1e-2, seed=2)
    E = noisy.frf.H - clean.frf.H
    assert noisy.noise_std == pytest.approx(1e-2 * np.mean(np.abs(clean.frf.H)), rel=1e-12)
    # E|e|^2 = noise_std^2, real and imaginary parts each half of it (100 000 samples)
    assert np.sqrt(np.mean(np.abs(E) ** 2)) == pytest.approx(noisy.noise_std, rel=0.01)
    assert np.std(E.real) == pytest.approx(noisy.noise_std / np.sqrt(2), rel=0.01)


def test_distinct_modes_and_swamp_cluster():
    p = planted_system(8, n_freq=10, seed=4)
    f = np.sort(p.natural_freq)
    assert np.all(np.diff(np.log10(f)) > 0.05)  # well separated
    assert np.all((p.damping >= 0.01) & (p.damping <= 0.05))
    s = swamp_system()
    f = np.sort(s.natural_freq)
    np.testing.assert_allclose(f[1:] / f[:-1], 1.01, rtol=1e-12)
    assert s.frf.H.shape == (6, 6, 400) and s.noise_std > 0


def test_deterministic_for_a_seed():
    a = planted_system(3, n_freq=20, noise=1e-3, seed=7)
    b = planted_system(3, n_freq=20, noise=1e-3, seed=7)
    c = planted_system(3, n_freq=20, noise=1e-3, seed=8)
    np.testing.assert_array_equal(a.frf.H, b.frf.H)
    assert not np.array_equal(a.frf.H, c.frf.H)


@settings(max_examples=25, deadline=None)
@given(st.integers(2, 6), st.integers(0, 10_000), st.floats(0.1, 10.0))
def test_congruence_invariant_to_permutation_and_scaling(n, seed, scale):
    p = planted_system(n, n_freq=4, seed=seed)
    rng = np.random.default_rng(seed)
    perm = rng.permutation(n)
    signs = rng.choice([-1.0, 1.0], n)
    assert p.congruence(scale * p.Ty[:, perm] * signs, (p.Tu[perm] / scale)) == pytest.approx(1.0)


def test_congruence_detects_a_wrong_column():
    A = np.eye(3)
    wrong = A.copy()
    wrong[:, 2] = [0.0, 0.6, 0.8]  # cos with e3 is 0.8, with e2 0.6
    assert factor_congruence([A], [wrong]) == pytest.approx(0.8)
    assert factor_congruence([A, A], [A, wrong]) == pytest.approx(0.8)
    assert factor_congruence([A], [np.zeros((3, 3))]) == 0.0
    # the matching is optimal over permutations
    assert factor_congruence([A], [A[:, [2, 0, 1]]]) == pytest.approx(1.0)


@pytest.mark.parametrize("kwargs, match", [
    (dict(n_out=0), "n_out must be >= 1"),
    (dict(n_out=2.5), "n_out must be an integer"),
    (dict(n_out=3, rank=4), "rank must be <= 3"),
    (dict(n_out=3, cond=0.5), "cond must be >= 1"),
    (dict(n_out=3, noise=-1.0), "noise must be >= 0"),
    (dict(n_out=3, separation=0.0), "separation must be > 0"),
    (dict(n_out=3, damping=(0.1, 0.01)), "damping must be"),
    (dict(n_out=3, f_range=(10.0, 1.0)), "f_range must be"),
    (dict(n_out=3, n_freq=1), "n_freq must be >= 2"),
])
def test_errors(kwargs, match):
    with pytest.raises((ValueError, TypeError), match=match):
        planted_system(**kwargs)


def test_congruence_errors():
    with pytest.raises(ValueError, match="same non-zero number of factors"):
        factor_congruence([np.eye(2)], [])
    with pytest.raises(ValueError, match=r"factor 0: need true \(n, r\)"):
        factor_congruence([np.eye(3)], [np.eye(2)])


# -- modal_system: velocity-sensed modal channels (the harder benchmark plants) ------------
def test_modal_system_is_ty_s_tu_with_velocity_channels():
    p = modal_system(4, 300, noise=0.0, seed=3)
    H = np.einsum("im,mf,mj->ijf", p.Ty, p.siso, p.Tu)
    np.testing.assert_allclose(p.frf.H, H, rtol=0, atol=1e-15)
    s = 2j * np.pi * p.frf.freq
    w = 2 * np.pi * p.natural_freq[:, None]
    expected = s * w**2 / (2 * np.pi * 200.0 * (s**2 + 2 * p.damping[:, None] * w * s + w**2))
    np.testing.assert_allclose(p.siso, expected, rtol=1e-13)
    # the modes span the documented two decades, the peaks grow with the natural frequency
    assert 2.0 <= p.natural_freq.min() and p.natural_freq.max() <= 200.0
    assert p.natural_freq.max() / p.natural_freq.min() > 30
    assert np.linalg.cond(p.Ty) == pytest.approx(10.0, rel=1e-10)


def test_modal_system_grids_and_weak_channel():
    log = modal_system(3, 100, grid="log", seed=1)
    lin = modal_system(3, 100, grid="linear", seed=1)
    rnd = modal_system(3, 100, grid="random", seed=1)
    np.testing.assert_allclose(np.diff(np.log(log.frf.freq)), np.log(2000.0) / 99, rtol=1e-9)
    np.testing.assert_allclose(np.diff(lin.frf.freq), 999.5 / 99, rtol=1e-9)
    gaps = np.diff(rnd.frf.freq)
    assert np.all(gaps > 0) and gaps.max() / gaps.min() > 10  # irregular
    assert (rnd.frf.freq[0], rnd.frf.freq[-1]) == (0.5, 1000.0)
    strong = modal_system(3, 100, noise=0.0, seed=1)
    weak = modal_system(3, 100, noise=0.0, weak=0.01, seed=1)
    ratio = np.max(np.abs(weak.siso), axis=1) / np.max(np.abs(strong.siso), axis=1)
    np.testing.assert_allclose(np.sort(ratio), [0.01, 1.0, 1.0], rtol=1e-12)


@pytest.mark.parametrize("kwargs,match", [
    ({"grid": "mel"}, r"grid must be one of \('log', 'linear', 'random'\), got 'mel'"),
    ({"weak": 0.0}, r"weak must be > 0, got 0.0"),
    ({"modes": (0.1, 10.0)}, r"modes must be \(low, high\) Hz inside f_range"),
    ({"f_range": (5.0, 1.0)}, r"f_range must be \(low, high\) Hz with 0 < low < high"),
    ({"cond": 0.5}, r"cond must be >= 1, got 0.5"),
    ({"damping": (0.0, 0.1)}, r"damping must be \(low, high\) with 0 < low <= high"),
])
def test_modal_system_refuses_bad_options(kwargs, match):
    with pytest.raises(ValueError, match=match):
        modal_system(3, 50, **kwargs)
