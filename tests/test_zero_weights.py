"""Entry weights that are zero on whole frequencies (a legal input: ``weights`` only has to
be non-zero somewhere the data are).

A frequency row whose weights are all zero has a zero Gram matrix in the Gauss-Newton
fit's projection of ``C``. Its ridge was ``1e-13 * max(trace, 1e-300)`` = 1e-313, whose
inverse overflowed: every step became NaN and ``decouple(..., weights=W)`` raised
"the Gauss-Newton system has NaN or Inf entries" as soon as one frequency had zero weight,
and the robust search's ``coherence`` candidates failed on an FRF whose coherence is zero
somewhere. Such a row now gets a zero row of ``C`` and no say in the fit, which is the
fit of the other frequencies alone.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from frfdecouple import FRF, DecouplingWarning, cpd, decouple, robust_decouple
from frfdecouple.examples import planted_system
from frfdecouple.solver._diagnostics import congruence


def _plant(seed: int = 0, n: int = 3, n_freq: int = 60) -> FRF:
    return planted_system(n, n, n_freq, noise=1e-3, seed=seed).frf


@pytest.mark.parametrize("n_zero", [1, 5, 30, 55])
@pytest.mark.parametrize("seed", [0, 1])
def test_zero_weights_on_frequencies_fit_the_other_frequencies(n_zero, seed):
    frf = _plant(seed)
    keep = np.arange(frf.n_freq) >= n_zero
    W = np.broadcast_to(keep.astype(float), frf.H.shape)
    sub = FRF(frf.freq[keep], frf.H[:, :, keep])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DecouplingWarning)
        weighted = decouple(frf, weights=W, solver="gn")
        alone = decouple(sub, solver="gn")
    assert np.all(np.isfinite(weighted.Ty)) and np.all(np.isfinite(weighted.Tu))
    # the same minimiser: the zero-weight frequencies have no say in the objective
    assert congruence(alone.Ty, weighted.Ty) > 0.9999
    assert congruence(alone.Tu.T, weighted.Tu.T) > 0.9999
    assert weighted.rel_error == pytest.approx(alone.rel_error, rel=1e-4)


def test_cpd_with_a_zero_weight_slice_matches_als():
    frf = _plant(2, n=4, n_freq=40)
    H = frf.H
    X = np.concatenate([H.real, H.imag], axis=2)
    W = np.ones(X.shape)
    W[:, :, [0, 7, 40, 47]] = 0.0  # two frequencies, real and imaginary rows
    gn = cpd(X, 4, weights=W, method="gn", max_iter=500)
    als = cpd(X, 4, weights=W, method="als", max_iter=3000, tol=1e-14)
    assert gn.converged
    assert np.all(np.isfinite(gn.factors[2]))
    # a zero-weight row of C is zero (nothing determines it)
    assert np.all(gn.factors[2][[0, 7, 40, 47]] == 0.0)
    assert gn.rel_error == pytest.approx(als.rel_error, rel=1e-6)


def test_the_coherence_candidate_runs_where_the_coherence_is_zero():
    frf = _plant(0)
    coh = np.ones((frf.n_out, frf.n_freq))
    coh[:, :5] = 0.0
    data = FRF(frf.freq, frf.H, coherence=coh)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DecouplingWarning)
        res = robust_decouple(data, strategies=["none", "coherence"], refine=False)
    rows = [c for c in res.candidates if c.strategy == "coherence"]
    assert rows, "no coherence candidate in the search"
    assert all(c.rejected is None for c in rows), [c.rejected for c in rows]
    assert all(np.isfinite(c.median) for c in rows)


def _weighted_case(seed: int, kind: str) -> tuple[np.ndarray, np.ndarray, int, object]:
    """The planted plants of the measurement behind the weighted fit's start (random sizes,
    noise and conditioning; weights: 30 % of the entries zero, or 1 / |H|)."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(3, 7))
    n_freq = int(rng.choice([60, 200]))
    ps = planted_system(n, n, n_freq, noise=float(rng.choice([1e-3, 1e-2])),
                        cond=float(rng.choice([3, 10])), seed=seed)
    H = ps.frf.H
    zero30 = (rng.random(H.shape) > 0.3).astype(float)
    Wf = zero30 if kind == "zero30" else 1.0 / np.maximum(np.abs(H), 1e-3 * np.abs(H).max())
    X = np.concatenate([H.real, H.imag], axis=2)
    return X, np.concatenate([Wf, Wf], axis=2), n, ps


@pytest.mark.parametrize(("seed", "kind"), [(1, "zero30"), (12, "zero30"), (4, "relative"),
                                            (12, "relative"), (0, "zero30"), (7, "relative")])
def test_weighted_gauss_newton_reaches_the_weighted_optimum(seed, kind):
    # the first four: the GEVD start of W * X alone led Gauss-Newton to a worse stationary
    # point (4 to 20 times the error ALS reaches from the GEVD of X); the fit from the
    # start of X runs too, and the lower of the two is kept
    X, W, n, _ = _weighted_case(seed, kind)
    gn = cpd(X, n, weights=W, method="gn")
    als = cpd(X, n, weights=W, method="als", max_iter=3000)
    assert gn.converged
    assert gn.rel_error <= als.rel_error * (1 + 1e-6)


def test_a_wild_value_under_a_zero_weight_does_not_reach_the_result():
    ps = planted_system(4, 4, 100, noise=1e-3, seed=0)
    H = ps.frf.H.copy()
    W = np.ones(H.shape)
    H[1, 2, 37], W[1, 2, 37] = 1e6, 0.0  # a corrupted sample, weighted out
    H[3, 0, 5:9], W[3, 0, 5:9] = -3e5j, 0.0
    data = FRF(ps.frf.freq, H)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DecouplingWarning)
        d = decouple(data, weights=W)
    assert ps.congruence(d.Ty, d.Tu) > 0.99999
    # the reported error is the fit's weighted one (it weighed the residual of the
    # unweighted diagonal, which the 1e6 sample distorts at its frequency: 1e4 before)
    X = np.concatenate([H.real, H.imag], axis=2)
    ref = cpd(X, 4, weights=np.concatenate([W, W], axis=2))
    assert d.rel_error == pytest.approx(ref.rel_error, rel=1e-9)
    assert d.rel_error < 1e-3
