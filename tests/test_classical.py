"""Classical decouplers: real approximation (ALIGN), static inverse and SVD decoupling."""

from __future__ import annotations

import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from frfdecouple import (
    FRF,
    Decoupling,
    DecouplingWarning,
    interaction_bound,
    real_approximation,
    static_decouple,
    svd_decouple,
)

seeds = st.integers(min_value=0, max_value=2**32 - 1)


def _offdiag_ratio(frf: FRF) -> float:
    """max over frequencies and i != j of |G_ij| / max_k |G_kk|."""
    mag = np.abs(frf.H)
    n = min(mag.shape[:2])
    diag = np.stack([mag[i, i] for i in range(n)])
    off = mag.copy()
    for i in range(n):
        off[i, i] = 0
    return float(np.max(off.max(axis=(0, 1)) / diag.max(axis=0)))


def _second_order(f: np.ndarray, fn: float, zeta: float = 0.1) -> np.ndarray:
    s = 2j * np.pi * f
    w = 2 * np.pi * fn
    return w**2 / (s**2 + 2 * zeta * w * s + w**2)


# -- real approximation --------------------------------------------------------------------
@settings(max_examples=40, deadline=None)
@given(seeds, st.integers(1, 5), st.integers(1, 5))
def test_real_approximation_returns_real_matrix_unchanged(seed, n, m):
    R = np.random.default_rng(seed).standard_normal((n, m))
    out = real_approximation(R)
    assert out.dtype == np.float64
    np.testing.assert_array_equal(out, R)
    np.testing.assert_array_equal(real_approximation(R.astype(complex)), R)


@settings(max_examples=40, deadline=None)
@given(seeds, st.integers(1, 5), st.integers(1, 5))
def test_real_approximation_recovers_R_up_to_row_signs(seed, n, m):
    rng = np.random.default_rng(seed)
    R = rng.standard_normal((n, m))
    theta = rng.uniform(-np.pi, np.pi, n)
    out = real_approximation(np.exp(1j * theta)[:, None] * R)
    signs = np.sign(np.sum(out * R, axis=1))
    assert np.all(signs != 0)
    np.testing.assert_allclose(out, signs[:, None] * R, atol=1e-12)


@settings(max_examples=30, deadline=None)
@given(seeds)
def test_real_approximation_is_optimal_per_row(seed):
    # Brute force: for each row, min over theta of ||m - e^{j theta} Re(e^{-j theta} m)||.
    rng = np.random.default_rng(seed)
    M = rng.standard_normal((3, 4)) + 1j * rng.standard_normal((3, 4))
    R = real_approximation(M)
    # a residual of the form ||Im(e^{-j theta} m)|| for the phase ALIGN chose
    phase = np.angle(np.sum(M * R, axis=1))  # e^{j theta} R ~ M
    achieved = np.linalg.norm(M - np.exp(1j * phase)[:, None] * R, axis=1)
    grid = np.linspace(-np.pi, np.pi, 3601)
    best = np.min(np.linalg.norm(np.imag(np.exp(-1j * grid)[:, None, None] * M[None]), axis=2),
                  axis=0)
    assert np.all(achieved <= best + 1e-9)


def test_real_approximation_errors():
    with pytest.raises(ValueError, match=r"M must be a 2-D matrix, got an array of shape \(3,\)"):
        real_approximation(np.ones(3))
    with pytest.raises(ValueError, match="M contains 1 non-finite"):
        real_approximation(np.array([[1.0, np.nan]]))
    with pytest.raises(TypeError, match="M must be numeric"):
        real_approximation([["a", "b"]])


# -- SVD decoupling ---------------------------------------------------------------------
def _orthogonal(rng: np.random.Generator, n: int) -> np.ndarray:
    Q, R = np.linalg.qr(rng.standard_normal((n, n)))
    return Q * np.sign(np.diag(R))


@settings(max_examples=15, deadline=None)
@given(seeds, st.integers(2, 4))
def test_svd_decouple_exact_for_orthogonal_coupling(seed, n):
    rng = np.random.default_rng(seed)
    f = np.geomspace(1.0, 200.0, 120)
    f0 = float(f[40])
    U0, V0 = _orthogonal(rng, n), _orthogonal(rng, n)
    # channels real at f0 (a pure first-order phase shifted to vanish at f0), distinct gains
    gains = np.sort(rng.uniform(0.5, 5.0, n))[::-1] * (1 + np.arange(n)[::-1])
    poles = rng.uniform(2.0, 100.0, n)
    S = np.stack([k / (1 + 1j * (f - f0) / p) for k, p in zip(gains, poles, strict=True)])
    H = np.einsum("im,mf,jm->ijf", U0, S, V0)
    d = svd_decouple(FRF(f, H), at=f0 * 1.001)
    assert isinstance(d, Decoupling) and d.method == "svd"
    assert d.options["at_used"] == f0
    assert _offdiag_ratio(d.decoupled) < 1e-10
    np.testing.assert_allclose(np.abs(d.Ty.T @ U0).max(axis=1), 1.0, atol=1e-10)
    np.testing.assert_allclose(d.Ty.T @ d.Ty, np.eye(n), atol=1e-12)
    assert d.rel_error < 1e-10


def test_svd_decouple_cannot_undo_non_orthogonal_coupling():
    f = np.geomspace(1.0, 200.0, 120)
    S = np.stack([_second_order(f, 5.0), 0.5 * _second_order(f, 50.0)])
    Ty0 = np.array([[1.0, 0.6], [0.1, 1.0]])
    Tu0 = np.array([[1.0, -0.5], [0.4, 1.0]])
    d = svd_decouple(FRF(f, np.einsum("im,mf,mj->ijf", Ty0, S, Tu0)), at=20.0)
    assert _offdiag_ratio(d.decoupled) > 1e-2


def test_svd_decouple_non_square_gives_min_channels():
    rng = np.random.default_rng(2)
    f = np.linspace(0.0, 10.0, 11)
    H = rng.standard_normal((3, 2, 1)) * (1 / (1 + 1j * f))[None, None, :]
    d = svd_decouple(FRF(f, H), at=0.0)
    assert d.Ty.shape == (3, 2) and d.Tu.shape == (2, 2)
    assert d.decoupled.H.shape == (2, 2, 11)


# -- static decoupling ------------------------------------------------------------------
@settings(max_examples=15, deadline=None)
@given(seeds, st.integers(2, 4))
def test_static_decouple_exact_when_channels_share_one_gain_shape(seed, n):
    rng = np.random.default_rng(seed)
    f = np.geomspace(0.5, 300.0, 150)
    g = _second_order(f, rng.uniform(5.0, 100.0), zeta=0.05)
    Ty0 = np.eye(n) + 0.5 * rng.standard_normal((n, n))
    Tu0 = np.eye(n) + 0.5 * rng.standard_normal((n, n))
    c = rng.uniform(0.5, 2.0, n)
    H = np.einsum("im,mj->ij", Ty0 * c, Tu0)[:, :, None] * g  # Ty0 diag(c g(f)) Tu0
    at = float(rng.uniform(0.5, 300.0))
    d = static_decouple(FRF(f, H), at=at)
    assert d.method == "static"
    np.testing.assert_array_equal(np.abs(d.Ty), np.eye(n))
    assert d.options["at_used"] == f[np.argmin(np.abs(f - at))]
    assert _offdiag_ratio(d.decoupled) < 1e-9


def test_static_decouple_defaults_to_lowest_frequency_and_is_inexact_otherwise():
    f = np.geomspace(1.0, 200.0, 100)
    S = np.stack([_second_order(f, 5.0), 0.5 * _second_order(f, 50.0)])
    Ty0 = np.array([[1.0, 0.6], [0.1, 1.0]])
    Tu0 = np.array([[1.0, -0.5], [0.4, 1.0]])
    frf = FRF(f, np.einsum("im,mf,mj->ijf", Ty0, S, Tu0))
    d = static_decouple(frf)
    assert d.options["at"] is None and d.options["at_used"] == 1.0
    # low-frequency decoupling: near-exact at the lowest frequency, not at 50 Hz
    rho = interaction_bound(d.decoupled)
    assert rho[0] < 1e-2
    assert rho[np.argmin(np.abs(f - 50.0))] > 0.1


def test_static_decouple_band_is_recorded():
    f = np.linspace(1.0, 100.0, 100)
    g = _second_order(f, 30.0)
    frf = FRF(f, np.array([[1.0, 0.5], [0.2, 1.0]])[:, :, None] * g)
    d = static_decouple(frf, at=10.0, band=(5.0, 50.0))
    assert d.band == (5.0, 50.0) and d.options["band"] == (5.0, 50.0)
    assert d.diagnostics.interaction_after is not None
    assert d.diagnostics.interaction_after.n_freq == 46


# -- honesty: warnings from the shared build ------------------------------------------------
def test_static_decouple_warns_when_result_is_less_dominant_than_raw():
    # Nearly diagonal plant whose coupling is a sharp resonance at 20 Hz: inverting the gain
    # at 20 Hz adds coupling everywhere else.
    f = np.geomspace(1.0, 200.0, 200)
    H = np.zeros((2, 2, f.size), complex)
    H[0, 0] = _second_order(f, 8.0, 0.3)
    H[1, 1] = _second_order(f, 80.0, 0.3)
    H[0, 1] = 0.05 * _second_order(f, 20.0, 0.005)
    H[1, 0] = 0.05 * _second_order(f, 20.0, 0.005)
    with pytest.warns(DecouplingWarning, match="less diagonally dominant than the raw plant"):
        d = static_decouple(FRF(f, H), at=20.0)
    assert any("less diagonally dominant" in w for w in d.diagnostics.warnings)


def test_static_decouple_warns_on_ill_conditioned_transform():
    f = np.linspace(1.0, 50.0, 30)
    M = np.array([[1.0, 0.999], [0.999, 1.0]])
    expected = f"cond(Tu) = {np.linalg.cond(M):.3g}"  # rows of equal norm: scaling keeps cond
    pattern = "ill-conditioned transforms: .*" + re.escape(expected)
    with pytest.warns(DecouplingWarning, match=pattern):
        d = static_decouple(FRF(f, M[:, :, None] / (1 + 1j * f / 10)))
    assert d.diagnostics.cond_Tu > 100


# -- errors -------------------------------------------------------------------------------
def test_classical_errors():
    f = np.linspace(1.0, 10.0, 10)
    frf = FRF(f, np.ones((2, 2, 10)) + np.eye(2)[:, :, None])
    with pytest.raises(ValueError, match=r"at = 20 Hz lies outside the data, which spans 1-10 Hz"):
        static_decouple(frf, at=20.0)
    with pytest.raises(ValueError, match=r"at = 0.5 Hz lies outside the data"):
        svd_decouple(frf, at=0.5)
    with pytest.raises(TypeError, match="at must be a real number"):
        svd_decouple(frf, at="5")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="at must be >= 0"):
        static_decouple(frf, at=-1.0)
    with pytest.raises(TypeError, match="svd_decouple needs the frequency 'at'"):
        svd_decouple(frf, at=None)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"static_decouple needs a square plant .*n_out=2, n_in=3"):
        static_decouple(FRF(f, np.ones((2, 3, 10))))
    with pytest.raises(ValueError, match="real approximation of H at 1 Hz is singular"):
        static_decouple(FRF(f, np.ones((2, 2, 10))))
    with pytest.raises(ValueError, match="rank deficient"):
        svd_decouple(FRF(f, np.ones((2, 2, 10))), at=5.0)
    with pytest.raises(ValueError, match="lies outside the data"):
        static_decouple(frf, band=(20.0, 30.0))
    with pytest.raises(TypeError, match="frf must be an FRF"):
        static_decouple(np.ones((2, 2, 3)))
