"""What ``decouple`` reuses from the fit instead of recomputing, each against the plain formula.

Reference values: ``siso_least_squares`` (the pseudo-inverse solve per frequency), the
explicit relative residual, the fit of ``fit_tensor`` on the stacked tensor, products with
``np.linalg.pinv``, the concatenated real vectors of the channel cosines, the per-frequency
Perron roots of ``interaction_bound`` and ``offdiagonal_ratio`` of the whole stack.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import frfdecouple as fd
from frfdecouple.data import FRF
from frfdecouple.decoupling import _tensor
from frfdecouple.decoupling._result import (
    _norm,
    _residual_norm,
    channel_cosines,
    offdiagonal_ratio,
    siso_least_squares,
)
from frfdecouple.examples import factor_congruence, planted_system
from frfdecouple.interaction import _measures
from frfdecouple.interaction._measures import MeasureStats, _rho_stats_many
from frfdecouple.solver import core_consistency
from frfdecouple.solver._diagnostics import _times_pinv_t


def _plain_rel(frf: FRF, d: fd.Decoupling) -> float:
    mask = np.ones(frf.n_freq, bool) if d.band is None else frf.band_mask(*d.band)
    Hb = frf.H[:, :, mask]
    siso = siso_least_squares(frf.H, d.Ty, d.Tu)[:, mask]
    return _residual_norm(Hb, d.Ty, siso, d.Tu) / _norm(Hb)


@pytest.mark.filterwarnings("ignore:decoupled channels")
@pytest.mark.parametrize(("n_out", "n_in", "rank", "band"), [
    (6, 6, None, None), (6, 6, None, (5.0, 40.0)), (6, 4, 3, None), (5, 7, 4, (2.0, 30.0))])
def test_siso_and_error_from_the_fit_are_the_least_squares_ones(n_out, n_in, rank, band):
    p = planted_system(n_out, n_in, 400, noise=1e-3, cond=3.0, seed=n_out + n_in)
    d = fd.decouple(p.frf, rank, band=band)
    want = siso_least_squares(p.frf.H, d.Ty, d.Tu)
    np.testing.assert_allclose(d.siso, want, rtol=0, atol=1e-12 * np.abs(want).max())
    assert d.rel_error == pytest.approx(_plain_rel(p.frf, d), rel=1e-10)
    if rank is None:  # the planted channels are found (a fit that can fail)
        assert factor_congruence((p.Ty, p.Tu.T), (d.Ty, d.Tu.T)) > 0.99


def test_decouple_fits_the_stacked_tensor():
    """The transforms are exactly those of the stacked fit (no reordered tensor: fits close to
    non-unique would land elsewhere), and so is the core consistency."""
    p = planted_system(6, 6, 500, noise=1e-3, cond=4.0, seed=11)
    Ty, Tu, res, X, _ = _tensor.fit_tensor(p.frf, 6, band=None, integrator=0, weighting=None,
                                           entry_weights=None, seed=0)
    d = fd.decouple(p.frf)
    np.testing.assert_array_equal(d.Ty, Ty)
    np.testing.assert_array_equal(d.Tu, Tu)
    assert d.rel_error == res.rel_error
    assert d.diagnostics.core_consistency == core_consistency(X, res.factors)


def test_weighted_and_als_fits_keep_the_least_squares_solve():
    p = planted_system(4, 4, 300, noise=1e-3, cond=3.0, seed=2)
    for kw in ({"solver": "als"}, {"integrator": 1}, {"weights": "relative"}):
        d = fd.decouple(p.frf, **kw)
        np.testing.assert_array_equal(d.siso, siso_least_squares(p.frf.H, d.Ty, d.Tu))


def test_times_pinv_t_is_the_product_with_the_pseudo_inverse():
    rng = np.random.default_rng(5)
    C = rng.standard_normal((500, 6)) * np.array([1e-3, 1.0, 1e4, 2.0, 3.0, 1e-8])
    M = rng.standard_normal((7, 500))
    want = M @ np.linalg.pinv(C).T
    np.testing.assert_allclose(_times_pinv_t(M, C), want, rtol=0,
                               atol=1e-12 * np.abs(want).max())
    bad = C.copy()
    bad[:, 1] = bad[:, 2] * 3.0  # rank deficient: the SVD's minimum-norm inverse
    short = C[:20]  # K <= 4 r: the SVD
    zero = C.copy()
    zero[:, 0] = 0.0
    for c in (bad, short, zero):
        m = M[:, :c.shape[0]]
        np.testing.assert_array_equal(_times_pinv_t(m, c), m @ np.linalg.pinv(c).T)
    with np.errstate(over="raise", under="ignore"):  # units whose squares overflow
        for scale in (1e300, 1e-300):
            got = _times_pinv_t(M * scale, C * scale)
            np.testing.assert_allclose(got, want, rtol=0, atol=1e-12 * np.abs(want).max())


def test_channel_cosines_are_those_of_the_stacked_vectors():
    rng = np.random.default_rng(8)
    s = rng.standard_normal((4, 300)) + 1j * rng.standard_normal((4, 300))
    s[1] = 0.999 * s[0] + 0.01 * s[1]
    V = np.concatenate([s.real, s.imag], axis=1)
    V /= np.linalg.norm(V, axis=1)[:, None]
    G = np.abs(V @ V.T)
    np.fill_diagonal(G, 0.0)
    assert channel_cosines(s) == pytest.approx(float(G.max()), rel=1e-14)
    assert channel_cosines(s * 1e-300) == pytest.approx(float(G.max()), rel=1e-14)


# -- rho(|E|) statistics of several plants, small and large paths -------------------------------
def _plants() -> list[FRF]:
    p = planted_system(6, 6, 700, noise=1e-3, cond=4.0, seed=3)
    dec = fd.decouple(p.frf).decoupled
    H = np.array(p.frf.H)
    H[2, 2, [10, 400]] = 0.0  # zero diagonal entries: inf there
    return [dec, p.frf, FRF(p.frf.freq, H)]


@pytest.mark.parametrize("path", ["shared", "alone", "rows"])
def test_rho_statistics_of_several_plants_are_each_plants_own(path, monkeypatch):
    if path == "alone":
        monkeypatch.setattr(_measures, "_RHO_SHARED_MAX", 0)
    if path == "rows":  # every plant one output row at a time, one at a time
        monkeypatch.setattr(_measures, "_RHO_SHARED_MAX", 0)
        monkeypatch.setattr(_measures, "_ROW_PASS_MIN", 0)
    frfs = _plants()
    got = _rho_stats_many(frfs, ratio=[True, True, True])
    for frf, (stats, frac, top) in zip(frfs, got, strict=True):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            rho = fd.interaction_bound(frf)
        assert stats == MeasureStats.of(rho)  # exactly: the same roots
        assert frac == float(np.mean(rho < 1.0))
        if path == "rows" and np.all(np.abs(frf.H[np.arange(6), np.arange(6)]) > 0):
            assert top == offdiagonal_ratio(np.asarray(frf.H))  # exactly
        elif path == "rows":
            assert top is None


def test_largest_ratio_of_the_row_pass_is_the_whole_stacks():
    rng = np.random.default_rng(9)
    for n, spread in ((5, 1.0), (9, 1e3)):
        H = rng.standard_normal((n, n, 300)) + 1j * rng.standard_normal((n, n, 300))
        H[np.arange(n), np.arange(n)] *= spread * rng.random((n, 300))
        frf = FRF(np.linspace(1.0, 30.0, 300), H)
        top = _measures._magnitude_rows(frf, np.empty(H.shape), ratio=True)[3]
        assert top == offdiagonal_ratio(H)


def test_decouple_summary_numbers_come_from_the_fit_and_the_plants():
    p = planted_system(8, 8, 600, noise=1e-3, cond=3.0, seed=4)
    d = fd.decouple(p.frf)
    text = d.summary()
    assert f"{d.rel_error:.3e}" in text
    assert f"{offdiagonal_ratio(np.asarray(d.decoupled.H)):.3e}" in text
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        raw = MeasureStats.of(fd.interaction_bound(p.frf))
        after = MeasureStats.of(fd.interaction_bound(d.decoupled))
    assert d.diagnostics.interaction_before.stats["interaction_bound"] == raw
    assert d.diagnostics.interaction_after.stats["interaction_bound"] == after
    assert after.median < raw.median  # planted: the decoupling decouples
