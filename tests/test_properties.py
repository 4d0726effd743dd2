"""Hypothesis property tests: invariances of the decoupling and of the interaction measures.

Each property runs a modest, derandomised number of examples (deterministic
runs, a few seconds each). Data are exact planted systems
``H = Ty diag(s) Tu`` (see tests/test_generality.py), so every invariance
holds up to rounding; the tolerances state that rounding floor.
"""

from __future__ import annotations

import warnings

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from frfdecouple import FRF, DecouplingWarning, decouple, interaction_bound, rga
from frfdecouple.solver._diagnostics import congruence

PROPS = settings(max_examples=15, deadline=None, derandomize=True,
                 suppress_health_check=[HealthCheck.too_slow])


def _planted(n_out: int, n_in: int, r: int, seed: int, n_freq: int = 120):
    rng = np.random.default_rng(seed)
    Ty = rng.standard_normal((n_out, r))
    Tu = rng.standard_normal((r, n_in))
    f = np.geomspace(1.0, 1e3, n_freq)
    s = 2j * np.pi * f
    fns = np.geomspace(3.0, 300.0, r) if r > 1 else np.array([30.0])
    S = np.stack([(2 * np.pi * fn) ** 2
                  / (s**2 + 2 * (0.05 + 0.1 * m) * 2 * np.pi * fn * s + (2 * np.pi * fn) ** 2)
                  for m, fn in enumerate(fns)])
    return f, np.einsum("im,mf,mj->ijf", Ty, S, Tu), Ty, Tu


def _decouple(frf, *args, **kwargs):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DecouplingWarning)
        return decouple(frf, *args, **kwargs)


def _channel_match(a: np.ndarray, b: np.ndarray) -> float:
    """Smallest over channels of ``a`` of the best complex |cosine| with a channel of ``b``."""
    an = a / np.linalg.norm(a, axis=1, keepdims=True)
    bn = b / np.linalg.norm(b, axis=1, keepdims=True)
    return float(np.min(np.max(np.abs(an.conj() @ bn.T), axis=1)))


@st.composite
def plants(draw, max_dim: int = 4):
    n_out = draw(st.integers(1, max_dim))
    n_in = draw(st.integers(1, max_dim))
    r = draw(st.integers(1, min(n_out, n_in)))
    seed = draw(st.integers(0, 10_000))
    return (n_out, n_in, r, seed)


# -- decoupling ----------------------------------------------------------------------
@PROPS
@given(plants(), st.randoms(use_true_random=False))
def test_permuting_signals_permutes_factors_and_keeps_channels(case, rnd):
    n_out, n_in, r, seed = case
    f, H, *_ = _planted(n_out, n_in, r, seed)
    po = list(range(n_out))
    pi = list(range(n_in))
    rnd.shuffle(po)
    rnd.shuffle(pi)
    d1 = _decouple(FRF(f, H), r)
    d2 = _decouple(FRF(f, H[po][:, pi]), r)
    # rows of Ty / columns of Tu follow the signals, up to channel order, sign, scale
    assert 1 - congruence(d1.Ty[po], d2.Ty) <= 1e-10
    assert 1 - congruence(d1.Tu[:, pi].T, d2.Tu.T) <= 1e-10
    # the decoupled channels are the same up to order and (complex) scale
    assert 1 - _channel_match(d1.siso, d2.siso) <= 1e-10


@PROPS
@given(plants(), st.lists(st.floats(-3.0, 3.0), min_size=8, max_size=8))
def test_channel_scaling_leaves_the_decoupled_interaction_unchanged(case, logs):
    # sensor / actuator units: H' = Dy H Du with Dy, Du spanning up to 1e6; the decoupled
    # plant of exact data stays decoupled: rho(|E|) at the rounding floor both times
    n_out, n_in, r, seed = case
    f, H, Ty, Tu = _planted(n_out, n_in, r, seed)
    dy = 10.0 ** np.array(logs[:n_out])
    du = 10.0 ** np.array(logs[4:4 + n_in])
    d1 = _decouple(FRF(f, H), r)
    d2 = _decouple(FRF(f, dy[:, None, None] * H * du[None, :, None]), r)
    for d in (d1, d2):
        if r > 1:
            assert float(np.median(interaction_bound(d.decoupled))) <= 1e-6
    # mapped back to the original units, the transforms are the same
    assert 1 - congruence(d1.Ty, d2.Ty / dy[:, None]) <= 1e-9
    assert 1 - congruence(d1.Tu.T, (d2.Tu / du[None, :]).T) <= 1e-9


@PROPS
@given(plants(), st.integers(0, 10_000))
def test_scalar_frequency_weighting_leaves_exact_factors_unchanged(case, wseed):
    # a scalar weight per frequency is absorbed by the SISO channels
    # (../docs/method.md#why-a-weight-per-frequency-is-harmless)
    n_out, n_in, r, seed = case
    f, H, *_ = _planted(n_out, n_in, r, seed)
    w = 10.0 ** np.random.default_rng(wseed).uniform(-2, 2, f.size)
    d0 = _decouple(FRF(f, H), r)
    d1 = _decouple(FRF(f, H), r, weighting=lambda fr: np.interp(fr, f, w))
    np.testing.assert_allclose(d1.Ty, d0.Ty, rtol=0, atol=1e-9)
    np.testing.assert_allclose(d1.Tu, d0.Tu, rtol=0, atol=1e-9)


# -- interaction measures ---------------------------------------------------------------
def _random_square(n: int, seed: int, n_freq: int = 6) -> np.ndarray:
    rng = np.random.default_rng(seed)
    G = rng.standard_normal((n, n, n_freq)) + 1j * rng.standard_normal((n, n, n_freq))
    return G + 2.0 * np.eye(n)[:, :, None]  # keep it away from singular


@PROPS
@given(st.integers(1, 6), st.integers(0, 10_000))
def test_rga_rows_and_columns_sum_to_one(n, seed):
    G = _random_square(n, seed)
    L = rga(FRF(np.arange(1.0, 7.0), G))
    cond = max(np.linalg.cond(G[:, :, k]) for k in range(G.shape[2]))
    tol = 1e-13 * n * cond  # rounding of the inverse
    np.testing.assert_allclose(L.sum(axis=0), 1.0, rtol=0, atol=tol)
    np.testing.assert_allclose(L.sum(axis=1), 1.0, rtol=0, atol=tol)


@PROPS
@given(st.integers(1, 6), st.integers(0, 10_000),
       st.lists(st.floats(-6.0, 6.0), min_size=12, max_size=12),
       st.lists(st.floats(-np.pi, np.pi), min_size=12, max_size=12))
def test_interaction_bound_is_invariant_to_diagonal_scalings(n, seed, logs, phases):
    G = _random_square(n, seed)
    d1 = 10.0 ** np.array(logs[:n]) * np.exp(1j * np.array(phases[:n]))
    d2 = 10.0 ** np.array(logs[6:6 + n]) * np.exp(1j * np.array(phases[6:6 + n]))
    f = np.arange(1.0, 7.0)
    a = interaction_bound(FRF(f, G))
    b = interaction_bound(FRF(f, d1[:, None, None] * G * d2[None, :, None]))
    np.testing.assert_allclose(b, a, rtol=1e-9, atol=0)
