"""Stress tests of FRF estimation from time records and of the time-record readers.

Known answers: records simulated through discrete-time LTI systems (``scipy.signal.lfilter``
per path, true FRF by ``scipy.signal.freqz``) or static matrices. Each defect fixed here has
a test that failed before the fix: the frequency grid of a sampling frequency near the
float64 limits, ``(u, y)`` given as nested lists, a window given as a tuple of weights, the
time-stamp checks of :func:`frfdecouple.io.sampling_frequency` and
:func:`frfdecouple.io.read_time_record`, and the warning of :func:`estimate_frf_periodic`
about kept lines whose input is only noise.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from scipy import io as sio
from scipy import signal

from frfdecouple import (
    FRF,
    Butterworth,
    DecouplingWarning,
    coupling_experiment,
    estimate_frf,
    estimate_frf_periodic,
)
from frfdecouple.data import _estimate
from frfdecouple.io import read_time_record, sampling_frequency

A = np.array([[1.0, 0.5], [0.2, -1.0]])


def _static(n: int = 4096, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    u = rng.standard_normal((n, 2))
    return u, u @ A.T + 0.01 * rng.standard_normal((n, 2))


# the same second-order section on every path, scaled and with its own resonance
_PATHS = {(i, j): (0.1 * (1 + i + j), 0.9, 0.3 + 0.2 * i + 0.1 * j)
          for i in range(3) for j in range(2)}


def _lti_records(n: int, rng: np.random.Generator, noise: float
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Two white inputs through a 3x2 discrete LTI system, white output noise."""
    u = rng.standard_normal((n, 2))
    y = noise * rng.standard_normal((n, 3))
    for (i, j), (k, r, w) in _PATHS.items():
        y[:, i] += signal.lfilter([k], [1.0, -2 * r * np.cos(w), r * r], u[:, j])
    return u, y


def _lti_frf(freq: np.ndarray, fs: float) -> np.ndarray:
    H = np.zeros((3, 2, freq.size), dtype=complex)
    for (i, j), (k, r, w) in _PATHS.items():
        H[i, j] = signal.freqz([k], [1.0, -2 * r * np.cos(w), r * r], worN=freq, fs=fs)[1]
    return H


# -- known answers --------------------------------------------------------------------------------
def test_h1_recovers_a_discrete_3x2_system_within_its_std_on_the_documented_grid():
    """3 outputs, 2 inputs, lightly damped paths: the error is the reported std in size, the
    grid is ``k fs / nperseg`` for ``k = 1 .. nperseg // 2`` (odd ``nperseg`` too), the
    coherence stays in [0, 1]; without noise it is 1 up to the leakage of the resonances."""
    rng = np.random.default_rng(11)
    fs = 1000.0
    u, y = _lti_records(2**15, rng, noise=0.1)
    for nperseg in (512, 385):
        frf = estimate_frf((u, y), fs, nperseg=nperseg)
        np.testing.assert_array_equal(frf.freq, np.arange(1, nperseg // 2 + 1) * fs / nperseg)
        z = np.abs(frf.H - _lti_frf(frf.freq, fs)) / frf.std
        assert 0.85 < np.sqrt(np.mean(z**2)) < 1.15
        assert np.all((frf.coherence >= 0) & (frf.coherence <= 1))
    clean = estimate_frf(_lti_records(2**14, np.random.default_rng(12), noise=0.0), fs,
                         nperseg=2048)
    assert np.all(clean.coherence > 1 - 1e-3) and np.all(clean.coherence <= 1)


def test_h1_invariances_scaling_permutation_and_determinism():
    """u * c gives H / c, y * c gives c H, permuted channels permute H, reruns are bit-equal;
    the record's memory layout and dtype (int16 counts, float32) do not matter."""
    u, y = _lti_records(8192, np.random.default_rng(13), noise=0.05)
    ref = estimate_frf((u, y), 100.0, nperseg=256)
    again = estimate_frf((u.copy(), y.copy()), 100.0, nperseg=256)
    assert np.array_equal(ref.H, again.H) and np.array_equal(ref.std, again.std)
    assert np.array_equal(ref.coherence, again.coherence)
    fortran = estimate_frf((np.asfortranarray(u), np.asfortranarray(y)), 100.0, nperseg=256)
    assert np.array_equal(fortran.H, ref.H)
    top = np.abs(ref.H).max()
    np.testing.assert_allclose(estimate_frf((3.0 * u, y), 100.0, nperseg=256).H * 3.0, ref.H,
                               rtol=0, atol=1e-13 * top)
    np.testing.assert_allclose(estimate_frf((u, 7.0 * y), 100.0, nperseg=256).H / 7.0, ref.H,
                               rtol=0, atol=1e-13 * top)
    perm = estimate_frf((u[:, ::-1], y[:, [2, 0, 1]]), 100.0, nperseg=256)
    np.testing.assert_allclose(perm.H, ref.H[[2, 0, 1]][:, ::-1], rtol=0, atol=1e-13 * top)
    np.testing.assert_allclose(perm.std, ref.std[[2, 0, 1]][:, ::-1], rtol=1e-10)
    counts = np.round(u * 1000).astype(np.int16)
    assert np.array_equal(estimate_frf((counts, y.astype(np.float32)), 100.0, nperseg=256).H,
                          estimate_frf((counts.astype(float), y.astype(np.float32).astype(float)),
                                       100.0, nperseg=256).H)


def test_h1_progress_counts_every_segment_once_and_changes_nothing(monkeypatch):
    """progress(done, total): increasing, ending at (total, total) with total the segments of
    every experiment; the estimate is bit-identical with and without it."""
    monkeypatch.setattr(_estimate, "CHUNK_BYTES", 4 * 2**10)  # several chunks per record
    exps = [_static(3000, 1), _static(1234, 2)]
    seen: list[tuple[int, int]] = []
    with_cb = estimate_frf(exps, 50.0, nperseg=128, overlap=0.25,
                           progress=lambda d, t: seen.append((d, t)))
    plain = estimate_frf(exps, 50.0, nperseg=128, overlap=0.25)
    step = 128 - 32
    total = sum(1 + (u.shape[0] - 128) // step for u, _ in exps)
    assert len(seen) > 2 and {t for _, t in seen} == {total}
    done = [d for d, _ in seen]
    assert done == sorted(done) and done[-1] == total and len(set(done)) == len(done)
    assert np.array_equal(with_cb.H, plain.H) and np.array_equal(with_cb.std, plain.std)


# -- the frequency grid at the ends of the float64 range ------------------------------------------
def test_h1_fs_near_the_float64_maximum_gives_the_grid_and_the_same_h():
    """fs = 1.7e308: k fs overflowed, and the FRF refused a 'freq' with Inf the caller never
    gave (after a RuntimeWarning); now the lines are k (fs / nperseg) and H, std and the
    coherence are those of any other fs, bit for bit."""
    u, y = _static()
    ref = estimate_frf((u, y), 100.0, nperseg=256)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        big = estimate_frf((u, y), 1.7e308, nperseg=256)
    np.testing.assert_array_equal(big.freq, np.arange(1, 129) * (1.7e308 / 256))
    assert np.array_equal(big.H, ref.H) and np.array_equal(big.std, ref.std)
    assert np.array_equal(big.coherence, ref.coherence)


def test_ordinary_fs_keeps_the_bits_of_its_grid():
    u, y = _static()
    for fs in (2000.0, 1e-3, 1e9, 48000.0, 1.0 / 3.0):
        np.testing.assert_array_equal(estimate_frf((u, y), fs, nperseg=2048).freq,
                                      (np.arange(1025) * fs / 2048)[1:])


@pytest.mark.parametrize("fs", [1e-320, 5e-324])
def test_h1_fs_whose_lines_underflow_is_refused_naming_fs(fs):
    u, y = _static()
    with pytest.raises(ValueError, match=r"fs=\S+ Hz with nperseg=4096 gives lines fs / nperseg "
                                         r"= 0 Hz apart: they underflow"):
        estimate_frf((u, y), fs, nperseg=4096)


def _hadamard_runs(period: int = 128, n_per: int = 4, seed: int = 1
                   ) -> list[tuple[np.ndarray, np.ndarray]]:
    rng = np.random.default_rng(seed)
    k = np.arange(period // 2 + 1)
    one = np.fft.irfft(np.exp(2j * np.pi * rng.random(k.size)) * (k > 0), period)
    runs = []
    for sign in (1.0, -1.0):
        u = np.tile(np.column_stack([one, sign * one]), (n_per, 1))
        runs.append((u, u @ A.T))
    return runs


def test_periodic_fs_near_the_float64_maximum_and_underflowing_lines():
    runs = _hadamard_runs()
    ref = estimate_frf_periodic(runs, 128.0, 128)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        big = estimate_frf_periodic(runs, 1.7e308, 128)
    np.testing.assert_array_equal(big.freq, np.arange(1, 65) * (1.7e308 / 128))
    assert np.array_equal(big.H, ref.H) and np.array_equal(big.std, ref.std)
    with pytest.raises(ValueError, match=r"with period=128 gives lines fs / period = 0 Hz apart"):
        estimate_frf_periodic(runs, 1e-322, 128)


# -- how the records are passed -------------------------------------------------------------------
def test_h1_u_and_y_as_nested_lists_are_one_experiment():
    """(u.tolist(), y.tolist()) was read as a list of experiments and refused with 'experiment
    0 must be a (u, y) pair ... pass the tuple (u, y)', which is what had been passed."""
    u, y = _static(2048)
    ref = estimate_frf((u, y), 100.0, nperseg=256)
    got = estimate_frf((u.tolist(), y.tolist()), 100.0, nperseg=256)
    assert np.array_equal(got.H, ref.H) and np.array_equal(got.std, ref.std)
    one = estimate_frf((u[:, 0].tolist(), y[:, 0].tolist()), 100.0, nperseg=256)
    assert np.array_equal(one.H, estimate_frf((u[:, 0], y[:, 0]), 100.0, nperseg=256).H)
    # a tuple of (u, y) pairs is still a list of experiments, lists of pairs too
    two = estimate_frf(((u, y), [u[:1500], y[:1500]]), 100.0, nperseg=256)
    assert np.array_equal(two.H, estimate_frf([(u, y), (u[:1500], y[:1500])], 100.0,
                                              nperseg=256).H)
    with pytest.raises(TypeError, match="experiment 0 must be a \\(u, y\\) pair, got a ndarray"):
        estimate_frf([u, y], 100.0, nperseg=256)


def test_h1_window_as_a_tuple_of_weights_is_an_array_of_weights():
    """A tuple of nperseg numbers went to scipy's get_window and was refused as 'not a window
    scipy.signal.get_window knows'; ('tukey', 0.25) still names a window."""
    u, y = _static()
    w = signal.get_window("hann", 256, fftbins=True)
    ref = estimate_frf((u, y), 100.0, nperseg=256, window=w)
    got = estimate_frf((u, y), 100.0, nperseg=256, window=tuple(float(v) for v in w))
    assert np.array_equal(got.H, ref.H) and np.array_equal(got.std, ref.std)
    assert np.array_equal(estimate_frf((u, y), 100.0, nperseg=256, window=("tukey", 0.25)).H,
                          estimate_frf((u, y), 100.0, nperseg=256,
                                       window=signal.get_window(("tukey", 0.25), 256)).H)
    with pytest.raises(ValueError, match=r"must have shape \(nperseg,\) = \(256,\), got \(3,\)"):
        estimate_frf((u, y), 100.0, nperseg=256, window=(1.0, 2.0, 3.0))
    with pytest.raises(ValueError, match="not a window scipy.signal.get_window knows"):
        estimate_frf((u, y), 100.0, nperseg=256, window=("kaiser",))


# -- periodic records whose unexcited lines carry input noise ----------------------------------
def _odd_multisine_record(input_noise: float, lines: str = "odd", period: int = 512,
                          n_per: int = 10, seed: int = 3
                          ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """SISO low-pass in steady state, excited at the odd lines (or all lines); the measured
    input carries white noise of ``input_noise`` times the excitation's rms."""
    rng = np.random.default_rng(seed)
    k = np.arange(period // 2 + 1)
    on = (k > 0) & ((k % 2 == 1) if lines == "odd" else True)
    ms = np.fft.irfft(np.exp(2j * np.pi * rng.random(k.size)) * on, period)
    ms /= ms.std()
    b, a = signal.butter(2, 0.2)
    u = np.tile(ms, n_per + 1)
    y = signal.lfilter(b, a, u)[period:] + 1e-3 * rng.standard_normal(n_per * period)
    u = u[period:] + input_noise * rng.standard_normal(n_per * period)
    return u, y, k[on]


def test_periodic_warns_about_kept_lines_whose_input_is_only_noise():
    """An odd multisine measured with input noise of 1e-3 of its rms (60 dB): the noise lifts
    most unexcited (even) lines above the 1e-8 power threshold, so they were kept, H there
    off by up to 4 (|H| <= 1), without a word. Now a DecouplingWarning names them; no excited
    line is among them, and the estimate is unchanged."""
    u, y, _ = _odd_multisine_record(1e-3)
    even_lines = r"\((\d*[02468], ){7}\d*[02468] and"  # the first eight listed
    with pytest.warns(DecouplingWarning, match=r"at \d+ of \d+ frequencies " + even_lines +
                      r" .* not stand above the period-to-period noise") as rec:
        frf = estimate_frf_periodic((u, y), 512.0, 512)
    lines = np.round(frf.freq).astype(int)
    even = lines % 2 == 0
    assert even.sum() > 100  # the noisy lines are kept as documented ...
    msg = str(next(w.message for w in rec if issubclass(w.category, DecouplingWarning)))
    n_flagged = int(msg.split(" at ")[1].split(" of ")[0])
    assert 0.9 * even.sum() <= n_flagged <= even.sum()  # ... and named: no odd line
    assert f"of {lines.size} frequencies" in msg
    b, a = signal.butter(2, 0.2)
    h = signal.freqz(b, a, worN=frf.freq, fs=512.0)[1]
    assert np.abs(frf.H[0, 0, even] - h[even]).max() > 0.5  # what the warning is about
    assert np.abs(frf.H[0, 0, ~even] - h[~even]).max() < 0.01
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        again = estimate_frf_periodic((u, y), 512.0, 512)
    assert np.array_equal(again.H, frf.H) and np.array_equal(again.std, frf.std)


@pytest.mark.parametrize(("input_noise", "lines"), [(0.0, "odd"), (1e-4, "odd"), (0.05, "all")])
def test_periodic_no_input_noise_warning_on_excited_lines(input_noise, lines):
    """Exact inputs, an odd multisine whose input noise stays below the threshold on the
    unexcited lines, and a full multisine with 26 dB of input noise: no warning."""
    u, y, excited = _odd_multisine_record(input_noise, lines)
    with warnings.catch_warnings():
        warnings.simplefilter("error", DecouplingWarning)
        frf = estimate_frf_periodic((u, y), 512.0, 512)
    np.testing.assert_array_equal(np.round(frf.freq).astype(int), excited)


def test_periodic_input_noise_warning_with_two_inputs_and_hadamard_runs():
    """Two inputs, two orthogonal runs, the odd lines excited, input noise on both inputs."""
    rng = np.random.default_rng(21)
    period, n_per = 256, 8
    k = np.arange(period // 2 + 1)
    one = np.fft.irfft(np.exp(2j * np.pi * rng.random(k.size)) * (k % 2 == 1), period)
    one /= one.std()
    runs = []
    for sign in (1.0, -1.0):
        u = np.tile(np.column_stack([one, sign * one]), (n_per, 1))
        y = u @ A.T + 1e-3 * rng.standard_normal(u.shape)
        runs.append((u + 3e-3 * rng.standard_normal(u.shape), y))
    with pytest.warns(DecouplingWarning, match=r"frequencies \(2, 4, 6, .* period-to-period"):
        frf = estimate_frf_periodic(runs, float(period), period)
    odd = np.round(frf.freq).astype(int) % 2 == 1
    np.testing.assert_allclose(frf.H[:, :, odd], np.repeat(A[:, :, None], odd.sum(), 2),
                               atol=0.01)


# -- time stamps ----------------------------------------------------------------------------------
def test_sampling_frequency_ordinary_stamps_keep_their_value():
    assert sampling_frequency(np.arange(1000) * 1e-3, "x") == 1000.0
    assert sampling_frequency(np.arange(10), "x") == 1.0
    assert sampling_frequency(np.arange(10) * 1e-12, "x") == 1e12


@pytest.mark.parametrize(
    ("t", "exc", "match"),
    [
        # numpy's "truth value of an array ... is ambiguous"
        (np.arange(10.0).reshape(5, 2), ValueError,
         r"rec: the time stamps must be one vector \(seconds\), got shape \(5, 2\)"),
        # numpy's "could not convert string to float"
        (np.array(["0.0", "0.1"]), TypeError, "rec: the time stamps must be real numbers"),
        (np.array([0.0, 1e-3 + 1j]), TypeError, "must be real numbers .* complex128"),
        # returned inf Hz after a RuntimeWarning
        (np.arange(10) * 1e-310, ValueError,
         "rec: the sampling interval 1e-310 s is too small: its reciprocal overflows"),
        # t[-1] - t[0] overflowed: returned 0 Hz
        (np.array([-1e308, 0.0, 1e308]), ValueError, "span more than the float64 range"),
        (np.array([0.0, 0.0, 0.0]), ValueError, "not uniformly spaced and increasing"),
    ],
)
def test_sampling_frequency_refuses_what_gives_no_sampling_interval(t, exc, match):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(exc, match=match):
            sampling_frequency(t, "rec")


def test_read_time_record_refuses_stamps_that_are_not_the_samples(tmp_path):
    """50 stamps for 100 samples (every other sample's stamp) gave fs = 500 Hz for a
    1 kHz record without a word; one stamp fewer or more is accepted as documented."""
    t = np.arange(100) / 1000.0
    path = tmp_path / "rec.mat"
    sio.savemat(path, {"t": t, "t50": t[::2], "t99": t[:99], "t101": np.arange(101) / 1e3,
                       "u": np.ones((2, 100)), "y": np.ones((100, 3)), "u1": np.ones(100)})
    with pytest.raises(ValueError, match=r"rec\.mat': --time 't50' has 50 time stamps but the "
                                         r"record has 100 samples"):
        read_time_record(path, u="u1", y="y", time="t50")
    with pytest.raises(ValueError, match="has 50 time stamps"):
        read_time_record(path, u="u", y="y", time="t50")
    for name, n in (("t", 100), ("t99", 99), ("t101", 101)):
        rec = read_time_record(path, u="u", y="y", time=name)
        assert rec.u.shape == (100, 2) and rec.time is not None and rec.time.size == n
        assert sampling_frequency(rec.time, "x") == 1000.0
    csv = tmp_path / "rec.csv"
    csv.write_text("t,u1,y1\n" + "".join(f"{i / 1e3},{np.sin(i)},{np.cos(i)}\n"
                                         for i in range(20)))
    rec = read_time_record(csv, u="u1", y="y1", time="t")
    assert rec.time is not None and rec.time.size == 20


# -- the coupling experiment ----------------------------------------------------------------------
def test_coupling_experiment_refuses_a_diagonal_channel_that_is_zero_over_the_band():
    """G = diag(g1, 0): the second channel's relative difference was 0 / 0, reported as 0
    (a perfect recovery, with scale 0). Now refused naming the entry; a channel that is zero
    only outside the band is fine."""
    f = np.linspace(1.0, 100.0, 120)
    s = 2j * np.pi * f
    g1, g2 = 1 / (s**2 + 5 * s + 4e3), 1 / (s**2 + 40 * s + 2e5)
    with pytest.raises(ValueError, match=r"the diagonal entry \(y2, u2\) of G is zero over all "
                                         r"frequencies: nothing to recover"):
        coupling_experiment(FRF(f, np.einsum("kf,kl->klf", np.stack([g1, 0 * g2]), np.eye(2))))
    part = np.where(f > 50.0, g2, 0.0)
    with pytest.raises(ValueError, match=r"entry \(y2, u2\) of G is zero over the band 2-40 Hz"):
        coupling_experiment(FRF(f, np.einsum("kf,kl->klf", np.stack([g1, part]), np.eye(2))),
                            band=(2.0, 40.0))
    ok = coupling_experiment(FRF(f, np.einsum("kf,kl->klf", np.stack([g1, part]), np.eye(2))),
                             band=(55.0, 100.0))
    assert np.all(ok.rel_diff < 1e-8) and np.all(ok.scale != 0)


# -- the Butterworth weighting --------------------------------------------------------------------
def _scipy_butterworth(order: int, low: float, high: float, f: np.ndarray) -> np.ndarray:
    z, p, k = signal.butter(order, [2 * np.pi * low, 2 * np.pi * high], btype="bandpass",
                            analog=True, output="zpk")
    return np.abs(signal.freqs_zpk(z, p, k, worN=2 * np.pi * f)[1])


def test_butterworth_over_many_decades_stays_finite_in_its_pass_band():
    """Order 20 from 1e-6 to 1e8 Hz: the products over the 40 poles overflowed and the
    weight was NaN at 1 MHz, in the pass band (decouple then refused 'weighting(freq)
    contains NaN'); edges near 1e200 Hz raised OverflowError. Those entries now come from
    the closed form of the same magnitude; every finite weight keeps scipy's bits."""
    f = np.array([1e-4, 1.0, 1e3, 1e6, 3e7])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        w = Butterworth(20, 1e-6, 1e8)(f)
        huge = Butterworth(5, 1e200, 1e201)(np.array([1e199, 3e200, 5e201]))
    np.testing.assert_allclose(w, 1.0, rtol=1e-5)
    # the magnitude depends on f / low and high / low only
    np.testing.assert_allclose(huge, Butterworth(5, 1.0, 10.0)(np.array([0.1, 3.0, 50.0])),
                               rtol=1e-12)
    ordinary = np.r_[0.0, np.logspace(-3, 4, 400)]
    for order, low, high in ((5, 0.5, 60.0), (20, 1e-3, 1e4), (1, 100.0, 101.0)):
        assert np.array_equal(Butterworth(order, low, high)(ordinary),
                              _scipy_butterworth(order, low, high, ordinary))
    band = np.logspace(-2, 3, 300)  # where both are accurate: the closed form agrees
    for order in (1, 5, 20):
        np.testing.assert_allclose(Butterworth(order, 0.5, 60.0)._closed_form(band),
                                   _scipy_butterworth(order, 0.5, 60.0, band), rtol=1e-12,
                                   atol=1e-300)


@pytest.mark.parametrize(("data", "fault"), [
    ("t,u [V],y [µm]\n0,1,2\n1,2,3\n".encode("latin-1"), "0xb5 in position 11"),
    ("t\tu [V]\ty [µm]\n0\t1\t2\n".encode("utf-16"), "0xff in position 0"),
])
def test_read_time_record_names_a_csv_that_is_not_utf8(tmp_path, data, fault):
    """A Latin-1 export with a 'µm' header (or a UTF-16 one) was 'not a readable CSV file
    (corrupt or truncated? ...)'; it is neither: the message says UTF-8, as the FRF CSV
    reader's does. The same header in UTF-8 reads."""
    path = tmp_path / "rec.csv"
    path.write_bytes(data)
    with pytest.raises(ValueError, match=r"rec\.csv' is not a UTF-8 text \(CSV\) file \(.*"
                                         + fault + r".*\); save it as UTF-8"):
        read_time_record(path, u="u [V]", y="y [µm]")
    path.write_text("t,u [V],y [µm]\n0,1,2\n1,2,3\n", encoding="utf-8")
    rec = read_time_record(path, u="u [V]", y="y [µm]")
    assert rec.outputs == ("y [µm]",) and rec.y[:, 0].tolist() == [2.0, 3.0]


# -- band-limited excitation ---------------------------------------------------------------------
def _band_limited(n: int = 32768, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Noise through an 8th-order low-pass at half the Nyquist frequency (no input power in
    the top lines) into a static 2 x 2 system G, with output noise."""
    from scipy.signal import butter, lfilter

    rng = np.random.default_rng(seed)
    G = np.array([[1.0, 0.2], [0.3, 1.0]])
    u = lfilter(*butter(8, 0.5), rng.standard_normal((n, 2)), axis=0)
    y = u @ G.T + 1e-3 * rng.standard_normal((n, 2))
    return u, y, G


def test_band_limited_excitation_is_estimated_over_its_band():
    """Band-limited noise: the whole-spectrum H1 is refused (the top lines carry no input
    power), and the message names the band to pass; with it, the estimate recovers G
    there."""
    u, y, G = _band_limited()
    with pytest.raises(ValueError, match=r"not persistently exciting at 28 of 512 .* pass "
                                         r"band=\(0\.9765625, 472\.65625\) to estimate the "
                                         r"longest run of excited lines \(484 of 512\)"):
        estimate_frf((u, y), 1000.0, nperseg=1024)
    frf = estimate_frf((u, y), 1000.0, nperseg=1024, band=(0.9765625, 472.65625))
    assert frf.n_freq == 484 and frf.freq[0] == 0.9765625 and frf.freq[-1] == 472.65625
    # within its own error bars: the input power falls past the cut-off, the error rises
    z = np.abs(frf.H - G[:, :, None]) / frf.std
    assert z.max() < 6.0 and 0.5 < np.sqrt(np.mean(z**2)) < 1.5
    np.testing.assert_allclose(frf.H[:, :, :200], G[:, :, None] * np.ones(200), atol=2e-3)


def test_band_keeps_the_bits_of_the_whole_spectrum_estimate():
    """Each line is estimated on its own: the lines of a band are those of the whole
    spectrum to the bit (H, std and coherence), whatever the band's edges."""
    rng = np.random.default_rng(3)
    u = rng.standard_normal((8192, 3))
    y = u @ rng.standard_normal((3, 2)) + 1e-2 * rng.standard_normal((8192, 2))
    whole = estimate_frf((u, y), 100.0, nperseg=256)
    for lo, hi, a, b in ((0.0, 50.0, 0, 128), (10.0, 20.0, 25, 51), (10.1, 10.2, 25, 26),
                         (0.390625, 0.390625, 0, 1), (49.0, 1e9, 125, 128)):
        part = estimate_frf((u, y), 100.0, nperseg=256, band=(lo, hi) if lo < hi else
                            (lo, np.nextafter(hi, np.inf)))
        np.testing.assert_array_equal(part.freq, whole.freq[a:b])
        np.testing.assert_array_equal(part.H, whole.H[:, :, a:b])
        np.testing.assert_array_equal(part.std, whole.std[:, :, a:b])
        np.testing.assert_array_equal(part.coherence, whole.coherence[:, a:b])


@pytest.mark.parametrize(("band", "exc", "match"), [
    ((20.0, 10.0), ValueError, r"band must satisfy low < high, got \(20, 10\) Hz"),
    ((10.0,), TypeError, r"band must be a pair \(low, high\) in Hz, got \(10.0,\)"),
    ((-1.0, 10.0), ValueError, "band low edge must be >= 0"),
    ((0.0, 0.2), ValueError, r"band \(0, 0.2\) Hz holds none of the estimate's lines k fs / "
                             r"nperseg \(nperseg=256: 0.390625 Hz apart, from 0.390625 to 50 Hz\)"),
    ((60.0, 70.0), ValueError, r"band \(60, 70\) Hz holds none of the estimate's lines"),
    ((10.2, 10.5), ValueError, r"band \(10.2, 10.5\) Hz holds none"),
])
def test_band_errors(band, exc, match):
    rng = np.random.default_rng(0)
    u = rng.standard_normal((2048, 2))
    with pytest.raises(exc, match=match):
        estimate_frf((u, u @ np.eye(2)), 100.0, nperseg=256, band=band)


def test_cli_estimate_band_is_the_api_band(tmp_path, capsys):
    """``frfdecouple estimate --band LO HI`` estimates the lines of the band, the API's
    numbers; without it the band-limited records are refused, naming the band to pass."""
    from frfdecouple import load
    from frfdecouple.cli import main

    u, y, _ = _band_limited()
    rec = tmp_path / "run.npz"
    np.savez(rec, u=u, y=y)
    out = tmp_path / "frf.npz"
    args = ["-q", "estimate", str(rec), "--u", "u", "--y", "y", "--fs", "1000", "--nperseg",
            "1024", "-o", str(out)]
    assert main(args) == 2
    assert "pass band=(0.9765625, 472.65625)" in capsys.readouterr().err
    assert main([*args, "--band", "0.9765625", "472.65625"]) == 0
    got = load(out)
    want = estimate_frf((u, y), 1000.0, nperseg=1024, band=(0.9765625, 472.65625))
    np.testing.assert_array_equal(got.freq, want.freq)
    np.testing.assert_array_equal(got.H, want.H)
