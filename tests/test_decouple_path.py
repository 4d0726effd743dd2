"""The internals of ``decouple`` made cheap: each against the plain computation it replaces.

Reference values: the boolean-mask band, the stacked tensor built by ``stack_real_imag``,
``np.linalg.norm`` of the explicit residual, the four-operand ``np.einsum`` core, the
eigenvalues of ``|E|`` and the full per-frequency Perron roots (``interaction_bound``).
"""

from __future__ import annotations

import sys
import time
import warnings
from pathlib import Path

import numpy as np
import pytest

import frfdecouple as fd
from frfdecouple.data import FRF
from frfdecouple.decoupling._result import (
    _residual_norm,
    offdiagonal_ratio,
    reconstruct_stack,
)
from frfdecouple.decoupling._tensor import _band_slice, fit_tensor
from frfdecouple.examples import factor_congruence, planted_system
from frfdecouple.interaction._measures import (
    MeasureStats,
    _rho_stats,
)
from frfdecouple.preprocessing import stack_real_imag
from frfdecouple.solver import core_consistency


@pytest.fixture(scope="module")
def plant() -> fd.examples.PlantedSystem:
    return planted_system(5, 5, 300, noise=1e-3, cond=3.0, seed=7)


# -- the fit's tensor ------------------------------------------------------------------------
def test_band_slice_selects_the_band_mask(plant):
    frf = plant.frf
    f = frf.freq
    for band in [None, (f[0], f[-1]), (f[3], f[40]), (0.5 * (f[3] + f[4]), f[200]),
                 (f[10], f[10]), (0.0, 1e9)]:
        sel = _band_slice(frf, band)
        mask = np.ones(f.size, bool) if band is None else frf.band_mask(*band)
        np.testing.assert_array_equal(f[sel], f[mask])


@pytest.mark.parametrize("band", [None, "inner"])
def test_unit_weight_tensor_is_contiguous_and_the_stacked_band(plant, band):
    frf = plant.frf
    b = None if band is None else (frf.freq[20], frf.freq[250])
    mask = np.ones(frf.n_freq, bool) if b is None else frf.band_mask(*b)
    Ty, Tu, res, X, fit_w = fit_tensor(frf, 5, band=b, integrator=0, weighting=None,
                                       entry_weights=None, seed=0)
    assert X.flags.c_contiguous
    np.testing.assert_array_equal(X, stack_real_imag(frf.H[:, :, mask]))
    assert fit_w.shape == (5, 5, int(mask.sum())) and np.all(fit_w == 1.0)
    # the same fit as the weighted path with unit per-entry weights
    Ty1, Tu1, *_ = fit_tensor(frf, 5, band=b, integrator=0, weighting=None,
                              entry_weights=np.ones(frf.H.shape), seed=0)
    assert factor_congruence((Ty, Tu.T), (Ty1, Tu1.T)) > 1 - 1e-9


def test_weighted_tensor_keeps_its_weights(plant):
    frf = plant.frf
    w = fd.Butterworth(order=2, low=2.0, high=100.0)
    Ty, Tu, res, X, fit_w = fit_tensor(frf, 5, band=None, integrator=1, weighting=w,
                                       entry_weights=None, seed=0)
    scalar = (2j * np.pi * frf.freq) * np.abs(w(frf.freq))
    np.testing.assert_array_equal(X, stack_real_imag(frf.H * scalar))
    np.testing.assert_array_equal(fit_w, np.broadcast_to(np.abs(scalar), frf.H.shape))
    assert fit_w.flags.writeable  # a copy, not a broadcast view


def test_decouple_on_a_band_reports_its_diagnostics(plant):
    # the band path (a slice of the grid): the fit and its diagnostics
    d = fd.decouple(plant.frf, band=(plant.frf.freq[5], plant.frf.freq[280]))
    assert d.diagnostics.core_consistency is not None and d.rel_error < 1e-2


# -- products and norms ----------------------------------------------------------------------
@pytest.mark.parametrize("scale", [1.0, 2.0**-700, 2.0**700])
def test_residual_norm_is_the_norm_of_the_residual(plant, scale):
    H = np.asarray(plant.frf.H) * scale
    siso = plant.siso * scale
    want = float(np.linalg.norm(H / scale - reconstruct_stack(plant.Ty, plant.siso,
                                                                plant.Tu))) * scale
    assert _residual_norm(H, plant.Ty, siso, plant.Tu) == pytest.approx(want, rel=1e-13)
    mask = plant.frf.freq > 30.0  # a band taken by a mask: not C-contiguous
    sub = np.linalg.norm(H[:, :, mask] / scale - reconstruct_stack(
        plant.Ty, plant.siso[:, mask], plant.Tu)) * scale
    assert _residual_norm(H[:, :, mask], plant.Ty, siso[:, mask], plant.Tu) == \
        pytest.approx(float(sub), rel=1e-13)


@pytest.mark.parametrize(("shape", "rank"), [((3, 4, 20), 2), ((5, 3, 60), 3), ((4, 4, 40), 4),
                                             ((2, 2, 10), 1)])
def test_core_consistency_is_the_tucker_core_formula(shape, rank):
    rng = np.random.default_rng(sum(shape) + rank)
    X = rng.standard_normal(shape)
    res = fd.cpd(X, rank)
    A, B, C = res.factors
    G = np.einsum("ijk,ai,bj,ck->abc", X, np.linalg.pinv(A), np.linalg.pinv(B),
                  np.linalg.pinv(C), optimize=True)
    T = np.zeros((rank,) * 3)
    T[np.arange(rank), np.arange(rank), np.arange(rank)] = 1.0
    want = 100.0 * (1.0 - np.sum((G - T) ** 2) / rank)
    assert core_consistency(X, res.factors) == pytest.approx(want, rel=1e-12, abs=1e-10)


# -- rho(|E|) and the off-diagonal ratio -------------------------------------------------------
def _cyclic_plant(n: int, n_freq: int, seed: int) -> FRF:
    """A plant whose |E| is a weighted n-cycle (periodic) at every frequency, plus noise."""
    rng = np.random.default_rng(seed)
    H = 1e-6 * (rng.standard_normal((n, n, n_freq)) + 1j * rng.standard_normal((n, n, n_freq)))
    idx = np.arange(n)
    H[idx, idx] = 1.0 + rng.random((n, n_freq))
    H[idx, (idx + 1) % n] = rng.random((n, n_freq)) * np.exp(1j * rng.random((n, n_freq)))
    return FRF(np.linspace(1.0, 50.0, n_freq), H)


@pytest.mark.parametrize("which", ["raw", "decoupled", "cyclic", "zero", "masked"])
def test_rho_statistics_equal_the_full_computation(which):
    if which == "cyclic":
        frf = _cyclic_plant(6, 400, 2)
    else:
        p = planted_system(6, 6, 700, noise=1e-3, cond=4.0, seed=3)
        frf = p.frf if which != "decoupled" else fd.decouple(p.frf).decoupled
        if which == "masked":  # a band taken by a mask: H not C-contiguous
            frf = frf.select(frf.freq > 30.0)
            assert not frf.H.flags.c_contiguous
        if which == "zero":
            H = np.array(frf.H)
            H[2, 2, [10, 400]] = 0.0
            frf = FRF(frf.freq, H)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rho = fd.interaction_bound(frf)
    stats, frac = _rho_stats(frf)
    assert stats == MeasureStats.of(rho)  # exactly: the same roots
    assert frac == float(np.mean(rho < 1.0))
    head, nan = _rho_stats(frf, tail=False)
    assert (head.median, head.p90) == (stats.median, stats.p90) and np.isnan(nan)


def test_summary_reports_the_off_diagonal_ratio_of_the_decoupled_plant(plant):
    d = fd.decouple(plant.frf)
    want = offdiagonal_ratio(d.decoupled.H)
    assert d.__dict__["_offdiagonal_ratio"] == want  # computed with the result
    assert f"decoupled plant: {want:.3e}" in d.summary()
    # a result rebuilt from its fields recomputes it
    from dataclasses import replace

    e = replace(d, band=None)
    assert "_offdiagonal_ratio" not in e.__dict__ and f"{want:.3e}" in e.summary()
    # with a band the ratio (over the whole grid) is left to summary()
    b = fd.decouple(plant.frf, band=(plant.frf.freq[10], plant.frf.freq[200]))
    assert "_offdiagonal_ratio" not in b.__dict__
    assert f"decoupled plant: {offdiagonal_ratio(b.decoupled.H):.3e}" in b.summary()


@pytest.mark.parametrize("n", [1, 2, 3])
def test_off_diagonal_ratio_of_small_and_zero_diagonal_plants(n):
    rng = np.random.default_rng(n)
    G = rng.standard_normal((n, n, 30)) + 1j * rng.standard_normal((n, n, 30))
    mag = np.abs(G)
    d = mag[np.arange(n), np.arange(n)]
    ref = np.maximum(d[:, None], d[None, :])
    want = mag / ref
    want[np.arange(n), np.arange(n)] = 0.0
    assert offdiagonal_ratio(G) == float(want.max())
    if n > 1:
        G[0, 0, 3] = G[1, 1, 3] = 0.0
        assert offdiagonal_ratio(G) == np.inf  # an off-diagonal entry over two zeros


# -- the benchmark's repeats -------------------------------------------------------------------
@pytest.fixture(scope="module")
def userpath():
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    import userpath as mod

    return mod


def test_timed_repeats_and_reports_the_median(userpath):
    calls = iter(range(100))

    def step() -> dict[str, int]:
        k = next(calls)  # the worker's own copy of the iterator: 0, 1, 2, ...
        time.sleep(0.002 * (k + 1))
        return {"k": k}

    t = userpath.timed("c", "s", step, cap=30.0, repeats=5, budget=60.0)
    assert t.repeats == 5 and len(t.times) == 5 and t.error == ""
    assert t.seconds == pytest.approx(float(np.median(t.times)))
    assert all(dt >= 0.002 * (k + 1) for k, dt in enumerate(t.times))  # in order, each timed
    assert t.info == {"k": 0}  # the first run's
    # the budget stops the series (at least one run)
    t = userpath.timed("c", "s", lambda: time.sleep(0.05) or {}, cap=30.0, repeats=7,
                       budget=0.01)
    assert t.repeats == 1 and t.seconds is not None


def test_timed_reports_errors_and_the_cap(userpath):
    def boom() -> dict[str, int]:
        raise RuntimeError("no plant")

    t = userpath.timed("c", "s", boom, cap=30.0)
    assert t.seconds is None and "RuntimeError: no plant" in t.error and t.repeats == 0
    t = userpath.timed("c", "s", lambda: time.sleep(5) or {}, cap=0.5)
    assert t.seconds is None and t.error.startswith("killed at the time cap (0.5 s")


def test_peer_settings_are_compared_by_their_medians(userpath):
    runs = [{"best_seconds": 0.0, "linesearch": False,
             "setting_seconds": {"False": a, "True": b}}
            for a, b in [(1.0, 3.0), (5.0, 2.0), (6.0, 2.5)]]
    info = userpath._merge(runs)
    assert info["setting_seconds"] == {"False": 5.0, "True": 2.5}
    assert info["best_seconds"] == 2.5 and info["linesearch"] is True
