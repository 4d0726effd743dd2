"""Tests of the local polynomial method of ``estimate_frf_periodic`` (one periodic experiment).

Ground truth: static matrices (the estimate must be exact to round-off) and a
2x2 system of two lightly damped modes (scipy.signal.lfilter / freqz) driven
in steady state by independent random-phase multisines on both inputs at
once, with coloured output noise. Criterion for the dynamic case, where the
resonances' half-power bandwidths ``2 zeta f_n`` span 33 and 64 lines against
the 9-line window (so ``H`` is smooth over every window): >= 90 % of the
entries within 2 reported ``std`` of the truth (the complex circular
expectation is 98 %; with the std from 6 periods ``|e|^2 / std^2`` is
F(2, 10) and P(< 4) = 1 - (1 + 4/5)^-5 = 94.7 %), the median of
``|e| / std`` in [0.7, 1.0], and the bias (the estimate from the noiseless
outputs, the estimator being linear in ``y``) below 0.25 std on >= 99 % of
the entries and below 1 std everywhere.
"""

from __future__ import annotations

import logging
import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import signal

from frfdecouple import DecouplingWarning, estimate_frf_periodic

FS = 1000.0
A = np.array([[1.0, 0.5], [0.2, 1.0]])


# -- static systems: exact ---------------------------------------------------------------------
def test_contract_call_single_experiment_is_exact():
    rng = np.random.default_rng(0)
    u = np.tile(rng.standard_normal((256, 2)), (8, 1))
    y = u @ A.T
    est = estimate_frf_periodic([(u, y)], 1000.0, 256)
    assert est.H.shape == (2, 2, 128)
    np.testing.assert_allclose(est.freq, np.arange(1, 129) * 1000.0 / 256)
    np.testing.assert_allclose(est.H, np.broadcast_to(A[:, :, None], est.H.shape), rtol=0,
                               atol=1e-10)
    assert est.std is not None and est.std.shape == est.H.shape
    assert np.all(est.std < 1e-12)  # noiseless, exactly periodic: no spread across periods
    assert est.coherence is None  # as for the per-line method


def _multisine(rng: np.random.Generator, period: int, lines: np.ndarray) -> np.ndarray:
    k = np.arange(period // 2 + 1)
    x = np.fft.irfft(np.exp(2j * np.pi * rng.random(k.size)) * np.isin(k, lines), period)
    return x / x.std()


@pytest.mark.parametrize("order", [0, 1, 2, 3])
@pytest.mark.parametrize("kind", ["random", "multisine", "zippered"])
def test_static_single_experiment_exact_for_any_order_and_input_kind(kind, order):
    rng = np.random.default_rng(1)
    period = 128
    if kind == "random":  # random periodic signal on each input
        x = rng.standard_normal((period, 2))
    elif kind == "multisine":  # independent random-phase multisines on lines 1..63
        x = np.stack([_multisine(rng, period, np.arange(1, 64)) for _ in range(2)], axis=1)
    else:  # u1 on the odd lines, u2 on the even lines: one input per line
        x = np.stack([_multisine(rng, period, np.arange(1, 64, 2)),
                      _multisine(rng, period, np.arange(2, 64, 2))], axis=1)
    u = np.tile(x, (3, 1))
    est = estimate_frf_periodic((u, u @ A.T), FS, period, local_order=order)
    assert est.n_freq == (64 if kind == "random" else 63)  # random: the Nyquist line too
    np.testing.assert_allclose(est.H, np.broadcast_to(A[:, :, None], est.H.shape), rtol=0,
                               atol=1e-10)


def test_two_experiments_three_inputs_use_the_local_method_exactly():
    rng = np.random.default_rng(2)
    B3 = np.array([[1.0, -0.5, 0.3], [0.2, 1.0, -0.7]])
    runs = []
    for _ in range(2):
        u = np.tile(rng.standard_normal((128, 3)), (2, 1))
        runs.append((u, u @ B3.T))
    est = estimate_frf_periodic(runs, FS, 128)
    np.testing.assert_allclose(est.H, np.broadcast_to(B3[:, :, None], est.H.shape), rtol=0,
                               atol=1e-10)


# -- the algorithm, against a direct implementation ---------------------------------------------
def test_matches_a_direct_least_squares_fit_including_the_band_edges():
    rng = np.random.default_rng(3)
    period, P, order, n_lines = 256, 3, 2, 9
    u = np.tile(rng.standard_normal((period, 2)), (P, 1))
    y = signal.lfilter([0.5, 0.2], [1.0, -0.6], u, axis=0) @ A.T
    y = y + 0.01 * rng.standard_normal(y.shape)
    est = estimate_frf_periodic((u, y), FS, period, local_order=order, local_lines=n_lines)
    U = np.fft.rfft(u.reshape(P, period, 2), axis=1).mean(axis=0)
    Y = np.fft.rfft(y.reshape(P, period, 2), axis=1).mean(axis=0)
    lines = np.arange(1, period // 2 + 1)
    for i in [0, 1, 3, 4, 60, 123, 126, 127]:  # edges use the first / last 9 lines
        lo = min(max(i - n_lines // 2, 0), lines.size - n_lines)
        win = lines[lo:lo + n_lines]
        r = (win - lines[i]).astype(float)
        K = np.concatenate([r[:, None] ** s * U[win] for s in range(order + 1)], axis=1)
        theta = np.linalg.lstsq(K, Y[win], rcond=None)[0]  # (n_par, n_out)
        np.testing.assert_allclose(est.H[:, :, i], theta[:2].T, rtol=1e-9, atol=1e-12)


def test_std_is_the_spread_of_the_per_period_local_estimates():
    rng = np.random.default_rng(4)
    period, P = 128, 5
    u = np.tile(rng.standard_normal((period, 2)), (P, 1))
    y = signal.lfilter([0.3, 0.1], [1.0, -0.5], u, axis=0) @ A.T
    y = y + 0.05 * rng.standard_normal(y.shape)
    est = estimate_frf_periodic((u, y), FS, period)
    per = []  # local estimate from each period alone (the period repeated twice)
    for p in range(P):
        sl = slice(p * period, (p + 1) * period)
        per.append(estimate_frf_periodic((np.tile(u[sl], (2, 1)), np.tile(y[sl], (2, 1))),
                                         FS, period).H)
    Hp = np.array(per)
    np.testing.assert_allclose(est.H, Hp.mean(axis=0), rtol=1e-10, atol=1e-13)
    np.testing.assert_allclose(est.std, Hp.std(axis=0, ddof=1) / np.sqrt(P), rtol=1e-8)


@settings(max_examples=15, deadline=None)
@given(c=st.floats(0.01, 100.0), d=st.floats(-100.0, -0.01), seed=st.integers(0, 2**16))
def test_scaling_an_input_or_output_scales_the_estimate(c, d, seed):
    rng = np.random.default_rng(seed)
    u = np.tile(rng.standard_normal((256, 2)), (3, 1))
    y = signal.lfilter([0.5, 0.2], [1.0, -0.6], u, axis=0) @ A.T
    y = y + 0.01 * rng.standard_normal(y.shape)
    ref = estimate_frf_periodic((u, y), FS, 256)
    us, ys = u * [c, 1.0], y * [1.0, d]
    est = estimate_frf_periodic((us, ys), FS, 256)
    scale = np.array([[1.0, 1.0], [d, d]]) / np.array([c, 1.0])
    np.testing.assert_allclose(est.H, ref.H * scale[:, :, None], rtol=1e-7,
                               atol=1e-9 * np.abs(est.H).max())
    np.testing.assert_allclose(est.std, ref.std * np.abs(scale)[:, :, None], rtol=1e-6,
                               atol=1e-9 * est.std.max())


# -- a dynamic 2x2 system -----------------------------------------------------------------------
#: Modes (damping ratio, frequency as a fraction of fs): 40 Hz and 130 Hz.
MODES = [(0.05, 0.04), (0.03, 0.13)]
PHI = np.array([[1.0, 0.6], [0.4, -1.0]])  # outputs x modes
PSI = np.array([[1.0, 0.5], [-0.3, 1.0]])  # modes x inputs
D0 = 0.02


def _mode(zeta: float, nu: float) -> tuple[np.ndarray, np.ndarray]:
    r = np.exp(-2 * np.pi * nu * zeta)
    a = np.array([1.0, -2 * r * np.cos(2 * np.pi * nu * np.sqrt(1 - zeta**2)), r * r])
    return np.array([0.0, 4.0 * (1.0 - r), 0.0]), a


def _simulate(u: np.ndarray, modes) -> np.ndarray:
    y = D0 * u.copy()
    for m, (zeta, nu) in enumerate(modes):
        b, a = _mode(zeta, nu)
        y += np.outer(signal.lfilter(b, a, u @ PSI[m]), PHI[:, m])
    return y


def _true_frf(f: np.ndarray, modes) -> np.ndarray:
    H = D0 * np.eye(2)[:, :, None] * np.ones(f.size)
    for m, (zeta, nu) in enumerate(modes):
        b, a = _mode(zeta, nu)
        _, g = signal.freqz(b, a, worN=f, fs=FS)
        H = H + np.einsum("i,j,k->ijk", PHI[:, m], PSI[m], g)
    return H


def _one_experiment(seed: int, period: int, n_periods: int, modes, level: float):
    """Steady state (one period simulated and dropped); outputs clean and noisy."""
    rng = np.random.default_rng(seed)
    x = np.stack([_multisine(rng, period, np.arange(1, period // 2)) for _ in range(2)], axis=1)
    u = np.tile(x, (n_periods + 1, 1))
    y = _simulate(u, modes)[period:]
    v = level * signal.lfilter([1.0], [1.0, -0.7], rng.standard_normal(y.shape), axis=0)
    return u[period:], y, y + v


def _noiseless(u: np.ndarray, y0: np.ndarray, period: int):
    """The estimate from the noise-free outputs: its error is the bias of the method.

    Without noise the lack-of-fit test compares the bias with round-off and the
    ~1e-9 remainder of the transient, so its warning is expected and ignored here.
    """
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DecouplingWarning)
        return estimate_frf_periodic((u, y0), FS, period)


def test_dynamic_single_experiment_recovers_true_frf_within_std(caplog):
    period = 8192  # line spacing 0.122 Hz: half-power bandwidths of 33 and 64 lines
    for zeta, nu in MODES:
        assert 2 * zeta * nu * period > 30
    u, y0, y = _one_experiment(5, period, 6, MODES, 0.05)
    with warnings.catch_warnings():
        warnings.simplefilter("error", DecouplingWarning)  # no lack-of-fit flag here
        with caplog.at_level(logging.INFO, logger="frfdecouple.data._estimate"):
            est = estimate_frf_periodic((u, y), FS, period)
    assert "local polynomial method (order 2, windows of 9 excited lines" in caplog.text
    clean = _noiseless(u, y0, period)
    H = _true_frf(est.freq, MODES)
    z = np.abs(est.H - H) / est.std
    assert np.mean(z < 2.0) >= 0.90, np.mean(z < 2.0)
    assert 0.7 <= np.median(z) <= 1.0, np.median(z)
    bias = np.abs(clean.H - H) / est.std
    assert np.mean(bias < 0.25) >= 0.99, np.mean(bias < 0.25)
    assert bias.max() < 1.0, bias.max()


def test_sharp_resonance_is_flagged_by_the_lack_of_fit_test():
    period = 4096
    modes = [(0.02, 0.04), (0.03, 0.13)]  # 40 Hz mode: half-power bandwidth of 6.6 lines < 9
    u, y0, y = _one_experiment(6, period, 8, modes, 0.05)
    with pytest.warns(DecouplingWarning, match=r"does not fit the data at .*\((3[89]|4[01])\."):
        est = estimate_frf_periodic((u, y), FS, period)
    # ... and rightly: near the resonance the bias exceeds the reported std
    clean = _noiseless(u, y0, period)
    near = np.abs(est.freq - 40.0) < 1.0
    bias = np.abs(clean.H - _true_frf(est.freq, modes)) / est.std
    assert bias[:, :, near].max() > 2.0


# -- existing behaviour with enough experiments ---------------------------------------------------
def test_auto_with_enough_experiments_is_the_per_line_method():
    rng = np.random.default_rng(7)
    runs = []
    for _ in range(2):
        u = np.tile(rng.standard_normal((256, 2)), (3, 1))
        y = signal.lfilter([0.5, 0.2], [1.0, -0.6], u, axis=0) @ A.T
        runs.append((u, y + 0.01 * rng.standard_normal(y.shape)))
    auto = estimate_frf_periodic(runs, FS, 256)
    per_line = estimate_frf_periodic(runs, FS, 256, method="per_line")
    np.testing.assert_array_equal(auto.H, per_line.H)
    np.testing.assert_array_equal(auto.std, per_line.std)
    local = estimate_frf_periodic(runs, FS, 256, method="local")  # forced: also fine here
    assert not np.array_equal(local.H, auto.H)
    np.testing.assert_allclose(local.H, auto.H, atol=10 * float(auto.std.max()))


# -- errors ---------------------------------------------------------------------------------------
_rng = np.random.default_rng(8)
U = np.tile(_rng.standard_normal((256, 2)), (4, 1))
Y = U @ A.T


@pytest.mark.parametrize(
    ("args", "kwargs", "exc", "match"),
    [
        (((U, Y), FS, 256), {"method": "per_line"}, ValueError,
         "2 inputs need at least 2 experiments .* use method='local'"),
        (((U, Y), FS, 256), {"method": "lpm"}, ValueError,
         "method must be one of 'auto', 'per_line', 'local', got 'lpm'"),
        (((U, Y), FS, 256), {"local_order": -1}, ValueError, "local_order must be >= 0"),
        (((U, Y), FS, 256), {"local_order": 1.5}, TypeError, "local_order must be an integer"),
        (((U, Y), FS, 256), {"local_lines": 0}, ValueError, "local_lines must be >= 1"),
        (((U, Y), FS, 256), {"local_lines": 5}, ValueError,
         r"local_lines=5 gives 5 equation\(s\) per output for 6 unknowns .* local_lines >= 6"),
        (((U[:64], Y[:64]), FS, 16), {}, ValueError,
         r"only 8 excited line\(s\), but .* needs a window of 9 excited lines"),
        (((np.column_stack([U[:, 0], -U[:, 0]]), Y), FS, 256), {}, ValueError,
         r"locally rank deficient at 128 of 128 frequencies .* scaled, sign-flipped"),
        (((np.column_stack([U[:, 0], 0 * U[:, 0]]), Y), FS, 256), {}, ValueError,
         r"input\(s\) u2 \(column 1 of u\) are constant in every experiment"),
        (([(U, Y), (U, Y)], FS, 256), {}, ValueError, "not independent at .* method='local'"),
    ],
)
def test_errors(args, kwargs, exc, match):
    with pytest.raises(exc, match=match):
        estimate_frf_periodic(*args, **kwargs)


def test_rank_deficiency_is_located():
    """Inputs that are copies of each other only in part of the band: the message says where."""
    rng = np.random.default_rng(9)
    period = 256
    k = np.arange(period // 2 + 1)
    spec = np.exp(2j * np.pi * rng.random((k.size, 2))) * (k > 0)[:, None]
    spec[k >= 64, 1] = spec[k >= 64, 0]  # above line 64 both inputs carry the same signal
    x = np.fft.irfft(spec, period, axis=0)
    u = np.tile(x, (2, 1))
    with pytest.raises(ValueError, match=r"locally rank deficient at \d+ of 128 frequencies "
                                         r"\((2[3-5]\d|26\d)\.\d+, .*range [^)]*-500 Hz"):
        estimate_frf_periodic((u, u @ A.T), FS, period)
