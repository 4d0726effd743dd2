"""Residual-weighting strategies: definitions, guards, errors, use through decouple."""

from __future__ import annotations

import numpy as np
import pytest

import frfdecouple as fd
from frfdecouple import FRF
from frfdecouple.preprocessing._strategies import (
    COHERENCE_MAX,
    RELATIVE_FLOOR,
    STD_FLOOR,
    strategy_weights,
)


def _frf(n_freq: int = 64, seed: int = 0, **kw):  # type: ignore[no-untyped-def]
    rng = np.random.default_rng(seed)
    f = np.geomspace(1.0, 100.0, n_freq)
    H = rng.standard_normal((2, 3, n_freq)) + 1j * rng.standard_normal((2, 3, n_freq))
    return FRF(f, H, **kw)


def test_names_are_the_documented_ones() -> None:
    assert fd.weighting_strategies() == ("none", "slice", "relative", "std", "coherence")


def test_none_is_all_ones() -> None:
    W = strategy_weights(_frf(), "none")
    assert W.shape == (2, 3, 64)
    assert np.all(W == 1.0)


def test_slice_equalises_every_frequency() -> None:
    frf = _frf()
    W = strategy_weights(frf, "slice")
    # constant within a slice, and every weighted slice has the same Frobenius norm
    assert np.allclose(W, W[:1, :1, :])
    norms = np.linalg.norm((W * frf.H).reshape(-1, frf.n_freq), axis=0)
    assert np.allclose(norms, norms[0], rtol=1e-12)
    assert np.median(W) == pytest.approx(1.0)


def test_slice_gives_zero_weight_to_an_all_zero_slice() -> None:
    frf = _frf()
    H = np.array(frf.H)
    H[:, :, 5] = 0
    W = strategy_weights(FRF(frf.freq, H), "slice")
    assert np.all(W[:, :, 5] == 0) and np.all(np.isfinite(W))


def test_relative_is_the_inverse_magnitude_without_smoothing() -> None:
    # entries of constant, well separated magnitudes: the weighted entries all have magnitude c
    f = np.geomspace(1.0, 10.0, 30)
    mags = np.array([[1.0, 0.5, 2.0], [0.8, 1.5, 1.2]])
    H = mags[:, :, None] * np.exp(1j * f)[None, None, :]
    W = strategy_weights(FRF(f, H), "relative")
    prod = W * np.abs(H)
    assert np.allclose(prod, prod[0, 0, 0], rtol=1e-12)


def test_relative_floor_bounds_the_weight_of_a_vanishing_entry() -> None:
    frf = _frf()
    H = np.array(frf.H)
    H[0, 1] = 0.0  # an entry that vanishes everywhere
    W = strategy_weights(FRF(frf.freq, H), "relative")
    assert np.all(np.isfinite(W))
    m = np.sqrt(np.mean(np.abs(H) ** 2, axis=(0, 1)))  # no smoothing needed for the bound
    ratio = W[0, 1] / np.median(W)
    # the zero entry is weighted 1 / (floor * rms): a bounded multiple of a typical weight
    assert np.max(ratio) < 10 / RELATIVE_FLOOR
    assert np.all(W[0, 1] > 0) and m.min() > 0


def test_relative_smoothing_window_is_in_octaves() -> None:
    frf = _frf(n_freq=200)
    sharp = strategy_weights(frf, "relative", window=0.0)
    smooth = strategy_weights(frf, "relative", window=0.5)
    # smoothing the magnitudes of random entries makes the weights vary much less
    assert np.std(np.log(smooth)) < 0.7 * np.std(np.log(sharp))


def test_std_is_maximum_likelihood_inverse_std() -> None:
    frf = _frf()
    rng = np.random.default_rng(3)
    std = rng.uniform(0.1, 2.0, frf.H.shape)
    W = strategy_weights(frf.replace(std=std), "std")
    prod = W * std
    assert np.allclose(prod, prod.flat[0], rtol=1e-12)


def test_std_guards_zeros() -> None:
    frf = _frf()
    std = np.ones(frf.H.shape)
    std[0, 0, :10] = 0.0
    W = strategy_weights(frf.replace(std=std), "std")
    assert np.all(np.isfinite(W))
    assert W[0, 0, 0] == pytest.approx(W[1, 1, 1] / STD_FLOOR)


def test_std_errors() -> None:
    with pytest.raises(ValueError, match=r"'std' needs the FRF's standard deviations"):
        strategy_weights(_frf(), "std")
    frf = _frf()
    with pytest.raises(ValueError, match="zero everywhere"):
        strategy_weights(frf.replace(std=np.zeros(frf.H.shape)), "std")


def test_coherence_weight_is_snr_over_row_norm() -> None:
    frf = _frf()
    g = np.full((2, frf.n_freq), 0.5)
    g[1] = 0.9
    W = strategy_weights(frf.replace(coherence=g), "coherence")
    row = np.sqrt(np.sum(np.abs(frf.H) ** 2, axis=1))  # (n_out, n_freq)
    snr = np.sqrt(g / (1 - g))
    expected = snr[:, None, :] / row[:, None, :]
    ratio = W / expected
    assert np.allclose(ratio, ratio.flat[0], rtol=1e-12)
    # a perfectly coherent output is capped, not infinite
    W1 = strategy_weights(frf.replace(coherence=np.ones((2, frf.n_freq))), "coherence")
    assert np.all(np.isfinite(W1))
    assert COHERENCE_MAX < 1


def test_coherence_error_without_coherence() -> None:
    with pytest.raises(ValueError, match=r"'coherence' needs the FRF's multiple coherence"):
        strategy_weights(_frf(), "coherence")


def test_unknown_name_lists_the_names() -> None:
    with pytest.raises(ValueError, match="unknown weighting strategy 'bogus'; allowed: none, "
                                         "slice, relative, std, coherence"):
        strategy_weights(_frf(), "bogus")
    with pytest.raises(TypeError, match="must be a string"):
        strategy_weights(_frf(), 3)  # type: ignore[arg-type]


def test_bad_window_and_floor() -> None:
    with pytest.raises(ValueError, match="window must be >= 0"):
        strategy_weights(_frf(), "relative", window=-1.0)
    with pytest.raises(ValueError, match="floor must be > 0"):
        strategy_weights(_frf(), "relative", floor=0.0)


def test_decouple_accepts_names_and_they_match_the_arrays() -> None:
    p = fd.examples.realistic_plant("nearly_decoupled", n_freq=200)
    frf = p.frf
    for name in ("slice", "std"):
        by_name = fd.decouple(frf, band=p.band, weights=name)
        by_array = fd.decouple(frf, band=p.band, weights=strategy_weights(frf, name))
        assert np.allclose(by_name.Ty, by_array.Ty, atol=1e-10)
        assert by_name.options["weights"] == name
    with pytest.raises(ValueError, match="unknown weighting strategy"):
        fd.decouple(frf, band=p.band, weights="nope")


def test_strategies_combine_with_the_frequency_weighting_by_multiplication() -> None:
    # the lead's fit_tensor multiplies per-frequency and entry weights: check via fit_w
    from frfdecouple.decoupling._tensor import fit_tensor

    p = fd.examples.realistic_plant("nearly_decoupled", n_freq=120)
    W = strategy_weights(p.frf, "std")
    bw = fd.Butterworth(order=2, low=2.0, high=40.0)
    *_, fit_w = fit_tensor(p.frf, 3, band=None, integrator=0, weighting=bw, entry_weights=W,
                           seed=0)
    from frfdecouple.preprocessing._weighting import frequency_weight

    assert np.allclose(fit_w, W * np.abs(frequency_weight(p.frf.freq, bw)), rtol=1e-12)
