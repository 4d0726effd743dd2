"""Tests of the FRF estimators (``estimate_frf``, ``estimate_frf_periodic``).

Ground truth: a known 2x2 discrete-time system of two lightly damped modes
(scipy.signal.lfilter / freqz), driven by random noise or multisines, with
coloured output noise. The reported ``std`` must cover the true error: for a
complex circular Gaussian error of variance ``std**2``,
``P(|e| < 2 std) = 1 - exp(-4) = 98.2 %`` and the median of ``|e| / std`` is
``sqrt(ln 2) = 0.833`` (Rayleigh); we require >= 90 % inside 2 std and a
median ratio in [0.7, 1.0] (so the std is neither too small nor inflated).
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import signal

from frfdecouple import FRF, estimate_frf, estimate_frf_periodic

FS = 1000.0
#: Modes (pole radius, frequency as a fraction of fs): decay times 1/(1-r) of
#: 50 and 67 samples, damping ratios about 0.08 and 0.018.
MODES = [(0.98, 0.04), (0.985, 0.13)]
PHI = np.array([[1.0, 0.6], [0.4, -1.0]])  # outputs x modes
PSI = np.array([[1.0, 0.5], [-0.3, 1.0]])  # modes x inputs
D0 = 0.02  # direct feedthrough on the diagonal


def _mode(r: float, nu: float) -> tuple[np.ndarray, np.ndarray]:
    a = np.array([1.0, -2 * r * np.cos(2 * np.pi * nu), r * r])
    return np.array([0.0, 4.0 * (1.0 - r), 0.0]), a


def simulate(u: np.ndarray) -> np.ndarray:
    """Response of the planted system to ``u`` (n, 2), starting at rest."""
    y = D0 * u.copy()
    for m, (r, nu) in enumerate(MODES):
        b, a = _mode(r, nu)
        y += np.outer(signal.lfilter(b, a, u @ PSI[m]), PHI[:, m])
    return y


def true_frf(f: np.ndarray) -> np.ndarray:
    H = D0 * np.eye(2)[:, :, None] * np.ones(f.size)
    for m, (r, nu) in enumerate(MODES):
        b, a = _mode(r, nu)
        _, g = signal.freqz(b, a, worN=f, fs=FS)
        H = H + np.einsum("i,j,k->ijk", PHI[:, m], PSI[m], g)
    return H


def noise(rng: np.random.Generator, n: int, level: float) -> np.ndarray:
    """Coloured (first-order low-pass) output noise, independent per channel."""
    return level * signal.lfilter([1.0], [1.0, -0.7], rng.standard_normal((n, 2)), axis=0)


def coverage(est: FRF, H: np.ndarray) -> tuple[float, float]:
    z = np.abs(est.H - H) / est.std
    return float(np.mean(z < 2.0)), float(np.median(z))


# -- H1 -----------------------------------------------------------------------------------------
NPERSEG = 4096  # about 60x the longest decay time (67 samples): leakage is small, see below


@pytest.fixture(scope="module")
def random_runs():
    """Two single-direction runs (u1 = u2 and u1 = -u2), noiseless and noisy."""
    rng = np.random.default_rng(20240501)
    clean, noisy = [], []
    for d in ([1.0, 1.0], [1.0, -1.0]):
        u = np.outer(rng.standard_normal(20 * NPERSEG), d)
        y = simulate(u)
        clean.append((u, y))
        noisy.append((u, y + noise(rng, u.shape[0], 0.05)))
    return clean, noisy


def test_h1_single_direction_runs_combine_into_full_frf(random_runs):
    _, noisy = random_runs
    est = estimate_frf(noisy, FS, nperseg=NPERSEG)
    assert est.H.shape == (2, 2, NPERSEG // 2)
    np.testing.assert_allclose(est.freq, np.arange(1, NPERSEG // 2 + 1) * FS / NPERSEG)
    H = true_frf(est.freq)
    inside, med = coverage(est, H)
    assert inside >= 0.90, inside
    assert 0.7 <= med <= 1.0, med
    # and it is an estimate of the right thing: small relative error where the FRF is large
    big = np.abs(H) > 0.3 * np.abs(H).max(axis=-1, keepdims=True)
    assert np.median(np.abs(est.H - H)[big] / np.abs(H)[big]) < 0.05
    assert est.coherence is not None and est.coherence.shape == (2, est.n_freq)


def test_h1_one_run_alone_is_not_persistently_exciting(random_runs):
    _, noisy = random_runs
    with pytest.raises(ValueError, match=r"not persistently exciting at 2048 of 2048 frequencies"):
        estimate_frf(noisy[0], FS, nperseg=NPERSEG)


def test_h1_leakage_is_small_compared_with_the_random_error(random_runs):
    # The premise of the coverage test: with the same inputs and no output noise
    # the remaining (leakage / transient) error is well below the noisy run's std.
    clean, noisy = random_runs
    e0 = estimate_frf(clean, FS, nperseg=NPERSEG)
    e1 = estimate_frf(noisy, FS, nperseg=NPERSEG)
    H = true_frf(e0.freq)
    r = np.abs(e0.H - H) / e1.std
    assert np.median(r) < 0.1
    assert np.mean(r > 1.0) < 0.01
    # and what leakage there is acts like noise: the residual spectra of the
    # noiseless run see it, so the noiseless estimate is covered by its own std
    inside, _ = coverage(e0, H)
    assert inside >= 0.90, inside


def test_h1_independent_inputs_with_overlap_and_without():
    rng = np.random.default_rng(7)
    u = rng.standard_normal((16 * 2048, 2))
    y = simulate(u) + noise(rng, u.shape[0], 0.1)
    for overlap in (0.0, 0.5, 0.75):
        est = estimate_frf((u, y), FS, nperseg=2048, overlap=overlap)
        inside, med = coverage(est, true_frf(est.freq))
        assert inside >= 0.90, (overlap, inside)
        assert 0.7 <= med <= 1.0, (overlap, med)


def test_h1_std_matches_monte_carlo_spread():
    # The reported std is the spread of the estimate over noise realisations:
    # same inputs, 40 independent noise draws (overlapping Hann segments).
    rng = np.random.default_rng(11)
    u = rng.standard_normal((8 * 512, 2))
    y = simulate(u)
    ests = [estimate_frf((u, y + noise(rng, u.shape[0], 0.2)), FS, nperseg=512) for _ in range(40)]
    H = np.stack([e.H for e in ests])
    spread = np.sqrt(np.mean(np.abs(H - H.mean(axis=0)) ** 2, axis=0) * 40 / 39)
    reported = np.sqrt(np.mean(np.stack([e.std for e in ests]) ** 2, axis=0))
    ratio = np.median(spread / reported)
    assert 0.9 < ratio < 1.1, ratio


def test_h1_coherence_is_one_without_noise_and_lower_with():
    rng = np.random.default_rng(3)
    u = rng.standard_normal((8192, 2))
    A = np.array([[1.0, 0.5], [0.2, -1.0]])
    clean = estimate_frf((u, u @ A.T), FS, nperseg=256)
    np.testing.assert_allclose(clean.H, np.broadcast_to(A[:, :, None], clean.H.shape), atol=1e-10)
    np.testing.assert_allclose(clean.coherence, 1.0, atol=1e-10)
    noisy = estimate_frf((u, u @ A.T + rng.standard_normal(u.shape)), FS, nperseg=256)
    # output power 1.25 (or 1.04) signal + 1 noise: coherence about 0.56 (0.51)
    np.testing.assert_allclose(np.median(noisy.coherence, axis=1), [1.25 / 2.25, 1.04 / 2.04],
                               atol=0.03)


def test_h1_single_channel_1d_and_mean_removal():
    rng = np.random.default_rng(4)
    u = rng.standard_normal(4096)
    y = 3.0 * u + 5.0  # a sensor offset does not leak into the low bins
    est = estimate_frf((u, y), 10.0, nperseg=128)
    assert est.H.shape == (1, 1, 64)
    np.testing.assert_allclose(est.H, 3.0, atol=1e-10)
    # default nperseg: largest power of two <= n/8
    assert estimate_frf((u, y), 10.0).n_freq == 256


def test_h1_window_array_equals_named_window():
    rng = np.random.default_rng(5)
    u = rng.standard_normal((2048, 2))
    y = simulate(u)
    a = estimate_frf((u, y), FS, nperseg=128, window="hamming")
    b = estimate_frf((u, y), FS, nperseg=128, window=signal.get_window("hamming", 128))
    np.testing.assert_allclose(a.H, b.H)
    np.testing.assert_allclose(a.std, b.std)


def test_h1_h_matches_scipy_csd_for_siso():
    # Reference: scipy.signal.csd / welch give the same H1 = P_yu / P_uu for one input.
    rng = np.random.default_rng(6)
    u = rng.standard_normal(8192)
    y = signal.lfilter([0.5, 0.2], [1.0, -0.6], u) + 0.1 * rng.standard_normal(8192)
    est = estimate_frf((u, y), FS, nperseg=256)
    u, y = u - u.mean(), y - y.mean()
    _, pyu = signal.csd(u, y, fs=FS, nperseg=256, detrend=False)  # conj(U) Y
    _, puu = signal.welch(u, fs=FS, nperseg=256, detrend=False)
    np.testing.assert_allclose(est.H[0, 0], (pyu / puu)[1:], rtol=1e-9)


@settings(max_examples=15, deadline=None)
@given(d=st.lists(st.floats(0.1, 10.0), min_size=2, max_size=2),
       c=st.lists(st.floats(0.1, 10.0), min_size=2, max_size=2),
       seed=st.integers(0, 2**16))
def test_h1_channel_scaling_equivariance(d, c, seed):
    # u -> u D, y -> y C gives H -> C H D^-1 and std likewise (linear estimator).
    rng = np.random.default_rng(seed)
    u = rng.standard_normal((1024, 2))
    y = simulate(u) + noise(rng, 1024, 0.1)
    D, C = np.diag(d), np.diag(c)
    a = estimate_frf((u, y), FS, nperseg=64)
    b = estimate_frf((u @ D, y @ C), FS, nperseg=64)
    scale = np.asarray(c)[:, None, None] / np.asarray(d)[None, :, None]
    np.testing.assert_allclose(b.H, a.H * scale, rtol=1e-8, atol=1e-12)
    np.testing.assert_allclose(b.std, a.std * scale, rtol=1e-6, atol=1e-12)
    np.testing.assert_allclose(b.coherence, a.coherence, atol=1e-9)


def test_h1_experiment_order_does_not_matter():
    rng = np.random.default_rng(8)
    runs = [(rng.standard_normal((1500, 2)), rng.standard_normal((1500, 3))) for _ in range(3)]
    a = estimate_frf(runs, FS, nperseg=128)
    b = estimate_frf(runs[::-1], FS, nperseg=128)
    np.testing.assert_allclose(a.H, b.H, rtol=1e-10, atol=1e-14)
    np.testing.assert_allclose(a.std, b.std, rtol=1e-10, atol=1e-14)


# -- H1 errors ----------------------------------------------------------------------------------
U = np.random.default_rng(0).standard_normal((1024, 2))
Y = U @ np.array([[1.0, 0.5], [0.2, -1.0]]).T


@pytest.mark.parametrize(
    ("args", "kwargs", "exc", "match"),
    [
        (((U, Y[:-1]), FS), {}, ValueError, "u has 1024 samples but y has 1023"),
        (((U, Y), 0.0), {}, ValueError, "fs must be > 0"),
        (((U, Y), -1.0), {}, ValueError, "fs must be > 0"),
        (((U, Y), "1k"), {}, TypeError, "fs must be a real number"),
        (((U, Y), FS), {"nperseg": 2048}, ValueError, r"nperseg=2048 is longer than experiment"),
        (((U, Y), FS), {"nperseg": 2}, ValueError, "nperseg must be >= 4"),
        (((U, Y), FS), {"nperseg": 64.0}, TypeError, "nperseg must be an integer"),
        (((U, Y), FS), {"overlap": 1.0}, ValueError, r"overlap must be in \[0, 1\)"),
        (((U, Y), FS), {"window": "nosuchwindow"}, ValueError, "window 'nosuchwindow' is not"),
        (((U, Y), FS), {"nperseg": 64, "window": np.ones(32)}, ValueError, r"shape \(nperseg,\)"),
        (((U, Y), FS), {"nperseg": 1024}, ValueError, "1 segment"),
        (((U.T, Y), FS), {}, ValueError, "fewer samples than channels"),
        (((U[:, :, None], Y), FS), {}, ValueError, r"must be 1-D .* or 2-D"),
        (((np.where(U > 3, np.nan, U), Y), FS), {}, ValueError,
         r"u of experiment 0 contains NaN or Inf: channel \d \(u\d\): \d+ sample\(s\), first at"),
        (((U, Y.astype(complex)), FS), {}, TypeError, "must be real"),
        (([(U, Y), (U[:, :1], Y)], FS), {}, ValueError, "experiment 1 has 1 inputs and 2 outputs"),
        (([], FS), {}, ValueError, "experiments is empty"),
        (([U, Y], FS), {}, TypeError, r"experiment 0 must be a \(u, y\) pair"),
        ((U, FS), {}, TypeError, "experiments must be a tuple"),
        (((np.column_stack([U[:, 0], U[:, 0]]), Y), FS), {"nperseg": 128}, ValueError,
         "not persistently exciting"),
    ],
)
def test_h1_errors(args, kwargs, exc, match):
    with pytest.raises(exc, match=match):
        estimate_frf(*args, **kwargs)


def test_h1_error_names_the_unexcited_frequencies():
    # input 2 a pure tone on bin 20 of nperseg = 256 (78.125 Hz at fs = 1 kHz): the Hann
    # window confines it to bins 19-21; at the other 125 frequencies it is absent
    rng = np.random.default_rng(9)
    n = np.arange(4096)
    u = np.column_stack([rng.standard_normal(4096), np.sin(2 * np.pi * 20 * n / 256)])
    with pytest.raises(ValueError, match=r"not persistently exciting at 125 of 128 frequencies "
                                         r"\(3.90625, 7.8125, .*input\(s\) u2 have no power"):
        estimate_frf((u, simulate(u)), FS, nperseg=256)


# -- periodic -----------------------------------------------------------------------------------
PERIOD = 1024


def multisine(rng: np.random.Generator, period: int) -> np.ndarray:
    """Random-phase multisine exciting every line from 1 to period/2 - 1."""
    k = np.arange(period // 2 + 1)
    spec = np.exp(2j * np.pi * rng.random(k.size)) * ((k > 0) & (k < period // 2))
    x = np.fft.irfft(spec, period)
    return x / x.std()


def periodic_runs(rng, directions, n_periods=8, level=0.05, transient=3):
    """Steady-state periodic runs (the first ``transient`` periods simulated and dropped)."""
    x = multisine(rng, PERIOD)
    runs = []
    for d in directions:
        u = np.outer(np.tile(x, n_periods + transient), d)
        y = simulate(u)[transient * PERIOD:] + noise(rng, n_periods * PERIOD, level)
        runs.append((u[transient * PERIOD:], y))
    return runs


def test_periodic_two_single_direction_runs_recover_frf_within_std():
    rng = np.random.default_rng(12)
    runs = periodic_runs(rng, ([1.0, 1.0], [1.0, -1.0]))
    est = estimate_frf_periodic(runs, FS, PERIOD)
    assert est.n_freq == PERIOD // 2 - 1  # the Nyquist line is not excited
    np.testing.assert_allclose(est.freq, np.arange(1, PERIOD // 2) * FS / PERIOD)
    inside, med = coverage(est, true_frf(est.freq))
    # with the std from 8 periods (14 real degrees of freedom), |e|^2/std^2 is F(2, 14):
    # P(< 4) = 1 - (1 + 8/14)^-7 = 95.8 %, median 0.86
    assert inside >= 0.90, inside
    assert 0.7 <= med <= 1.0, med
    assert est.coherence is None


def test_periodic_noiseless_is_exact():
    rng = np.random.default_rng(13)
    runs = periodic_runs(rng, ([1.0, 0.0], [0.0, 1.0], [1.0, 1.0]), n_periods=2, level=0.0,
                         transient=4)
    est = estimate_frf_periodic(runs, FS, PERIOD)  # 3 experiments: least squares
    H = true_frf(est.freq)
    np.testing.assert_allclose(est.H, H, rtol=0, atol=1e-7 * np.abs(H).max())


def test_periodic_siso_std_is_spread_of_per_period_frfs():
    rng = np.random.default_rng(14)
    x = np.tile(multisine(rng, 256), 6)
    y = signal.lfilter([0.3, 0.1], [1.0, -0.5], x) + 0.05 * rng.standard_normal(x.size)
    x, y = x[256:], y[256:]
    est = estimate_frf_periodic((x, y), 100.0, 256)
    Hp = np.fft.rfft(y.reshape(5, 256), axis=1) / np.fft.rfft(x.reshape(5, 256), axis=1)
    Hp = Hp[:, 1:128]
    np.testing.assert_allclose(est.H[0, 0], Hp.mean(axis=0), rtol=1e-10)
    np.testing.assert_allclose(est.std[0, 0], Hp.std(axis=0, ddof=1) / np.sqrt(5), rtol=1e-8)


def test_periodic_leaves_out_unexcited_lines_and_trailing_samples():
    rng = np.random.default_rng(15)
    k = np.arange(65)
    odd = np.fft.irfft(np.exp(2j * np.pi * rng.random(65)) * (k % 2 == 1), 128)
    odd /= odd.std()
    u = np.concatenate([np.tile(odd, 4), odd[:50]])
    y = 2.0 * u + 0.01 * rng.standard_normal(u.size)
    est = estimate_frf_periodic((u, y), 128.0, 128)
    np.testing.assert_allclose(est.freq, np.arange(1, 64, 2))
    np.testing.assert_allclose(est.H, 2.0, atol=0.01)


@pytest.mark.parametrize(
    ("args", "exc", "match"),
    [
        # one experiment: the local polynomial method (tests/test_estimate_local.py), which
        # refuses a single-direction run
        (((np.column_stack([U[:, 0], -U[:, 0]]), Y), FS, 256), ValueError,
         "locally rank deficient"),
        (([(U[:, 0], Y)], FS, 600), ValueError, "1 whole period"),
        (([(U[:, 0], Y)], FS, 1), ValueError, "period must be >= 2"),
        (([(U[:, 0], Y)], FS, 256.0), TypeError, "period must be an integer"),
        (([(U[:, 0], Y)], -FS, 256), ValueError, "fs must be > 0"),
        (([(np.ones(1024), Y)], FS, 256), ValueError,
         r"input\(s\) u1 \(column 0 of u\) are constant in every experiment"),
        (([(U, Y), (U, Y)], FS, 256), ValueError, "not independent at"),
        (([(U, Y), (U[:-1], Y)], FS, 256), ValueError, "u has 1023 samples but y has 1024"),
    ],
)
def test_periodic_errors(args, exc, match):
    with pytest.raises(exc, match=match):
        estimate_frf_periodic(*args)


# -- CLI: frfdecouple estimate --------------------------------------------------------------------
@pytest.fixture(scope="module")
def record_files(tmp_path_factory):
    """Two single-direction runs as MAT (with time stamps), NPZ and CSV files."""
    import scipy.io as sio

    folder = tmp_path_factory.mktemp("records")
    rng = np.random.default_rng(21)
    runs = []
    for i, d in enumerate(([1.0, 1.0], [1.0, -1.0])):
        u = np.outer(rng.standard_normal(4096), d)
        y = simulate(u) + noise(rng, 4096, 0.05)
        t = np.arange(4096) / FS
        runs.append((u, y))
        sio.savemat(folder / f"run{i}.mat", {"inputvalues": u, "outputvalues": y,
                                               "times": t[None, :-1]})  # one stamp fewer
        np.savez(folder / f"run{i}.npz", u=u, y1=y[:, 0], y2=y[:, 1])
        with open(folder / f"run{i}.csv", "w", encoding="utf-8") as fh:
            fh.write("# simulated run\nt,a,b,s1,s2\n")
            np.savetxt(fh, np.column_stack([t, u, y]), delimiter=",", fmt="%.17g")
    return folder, runs


def test_cli_estimate_mat_with_time_stamps(record_files, tmp_path, cli):
    folder, runs = record_files
    out = tmp_path / "frf.npz"
    res = cli("estimate", str(folder / "run0.mat"), str(folder / "run1.mat"), "--u",
               "inputvalues", "--y", "outputvalues", "--time", "times", "--nperseg", "256",
               "-o", str(out))
    assert res.returncode == 0, res.stderr
    assert "2x2 FRF from 2 record(s) at fs = 1000 Hz" in res.stdout  # the result: stdout
    assert "wrote" in res.stderr and "wrote" not in res.stdout  # messages: stderr
    got = fd_load(out)
    ref = estimate_frf(runs, FS, nperseg=256)
    np.testing.assert_array_equal(got.H, ref.H)
    np.testing.assert_array_equal(got.std, ref.std)
    assert got.inputs == ("inputvalues1", "inputvalues2")
    # the output exists now: refused without --force, and the file is left as it was
    before = out.read_bytes()
    res = cli("estimate", str(folder / "run0.mat"), str(folder / "run1.mat"), "--u",
               "inputvalues", "--y", "outputvalues", "--fs", "1000", "-o", str(out))
    assert res.returncode == 2 and res.stderr.startswith("error: ") and "--force" in res.stderr
    assert out.read_bytes() == before


def test_cli_estimate_csv_and_npz_agree(record_files, tmp_path, cli):
    folder, runs = record_files
    a, b = tmp_path / "a.npz", tmp_path / "b.npz"
    res = cli("estimate", str(folder / "run0.csv"), str(folder / "run1.csv"), "--u", "a,b",
               "--y", "s1,s2", "--time", "t", "--nperseg", "256", "-o", str(a))
    assert res.returncode == 0, res.stderr
    res = cli("estimate", str(folder / "run0.npz"), str(folder / "run1.npz"), "--u", "u",
               "--y", "y1,y2", "--fs", "1000", "--nperseg", "256", "-o", str(b))
    assert res.returncode == 0, res.stderr
    fa, fb = fd_load(a), fd_load(b)
    assert fa.inputs == ("a", "b") and fa.outputs == ("s1", "s2")
    assert fb.inputs == ("u1", "u2") and fb.outputs == ("y1", "y2")
    np.testing.assert_allclose(fa.H, fb.H, rtol=1e-12)
    np.testing.assert_allclose(fa.freq, fb.freq, rtol=1e-12)


def test_cli_estimate_bad_input_exit_2(record_files, tmp_path, cli):
    folder, _ = record_files
    res = cli("estimate", str(folder / "run0.mat"), "--u", "inputvalues", "--y",
               "outputvalues", "--fs", "1000", "-o", str(tmp_path / "x.npz"))
    assert res.returncode == 2
    assert res.stderr.startswith("error: the inputs are not persistently exciting")
    assert not (tmp_path / "x.npz").exists()
    res = cli("estimate", str(folder / "run0.mat"), "--u", "nope", "--y", "outputvalues",
               "--fs", "1000", "-o", str(tmp_path / "x.npz"))
    assert res.returncode == 2 and "has no variable 'nope'" in res.stderr
    assert "inputvalues (4096x2)" in res.stderr


@pytest.mark.parametrize(
    ("extra", "match"),
    [
        (["run0.mat", "run1.mat", "--u", "inputvalues", "--y", "outputvalues", "-o", "o.npz"],
         "one of the arguments --fs --time is required"),
        (["run0.mat", "run1.mat", "--u", "inputvalues", "--y", "outputvalues", "--fs", "1000",
          "--time", "times", "-o", "o.npz"], "not allowed with argument"),
        (["run0.mat", "run1.mat", "--u", "inputvalues", "--y", "outputvalues", "--fs", "-5",
          "-o", "o.npz"], "--fs must be > 0"),
        (["run0.mat", "run1.mat", "--u", "inputvalues", "--y", "outputvalues", "--fs", "1000",
          "-o", "o.xyz"], "the extension must be one of"),
        (["run0.mat", "run1.mat", "--u", "inputvalues", "--y", "outputvalues", "--fs", "1000",
          "-o", "run0.mat", "--force"], "same file as the input"),
        (["run0.mat", "run1.mat", "--u", "inputvalues", "--y", "outputvalues", "--fs", "1000",
          "-o", "nofolder/o.npz"], "does not exist"),
        (["run0.mat", "missing.mat", "--u", "inputvalues", "--y", "outputvalues", "--fs",
          "1000", "-o", "o.npz"], "'missing.mat' does not exist"),
        (["run0.mat", "run1.npz", "--u", "inputvalues", "--y", "outputvalues", "--fs",
          "1000", "-o", "o.npz"], "has no array 'inputvalues'"),
        (["run0.mat", "run1.mat", "--u", "inputvalues", "--y", "inputvalues", "--fs",
          "1000", "-o", "o.npz"], "both input"),
        (["run0.mat", "run1.mat", "--u", "inputvalues", "--y", "outputvalues", "--fs",
          "1000", "--nperseg", "8192", "-o", "o.npz"], "nperseg=8192 is longer"),
        (["run0.csv", "run1.csv", "--u", "a,b", "--y", "s1,s2", "--time", "s1",
          "-o", "o.npz"], "not uniformly spaced"),
        (["run0.csv", "run1.csv", "--u", "a,,b", "--y", "s1,s2", "--fs", "1000",
          "-o", "o.npz"], "comma-separated list of names"),
    ],
)
def test_cli_estimate_errors_in_process(record_files, extra, match, capsys, monkeypatch):
    # the same main() as the subprocess tests above, run in-process to keep the suite fast
    from frfdecouple.cli import main

    folder, _ = record_files
    monkeypatch.chdir(folder)
    assert main(["estimate", *extra]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and match in err, err
    assert not (folder / "o.npz").exists()


def test_read_csv_records_errors(tmp_path):
    from frfdecouple.io._records import read_time_record

    p = tmp_path / "r.csv"
    p.write_text("t,a,a\n0,1,2\n")
    with pytest.raises(ValueError, match="unique, non-empty name"):
        read_time_record(p, u="a", y="t")
    p.write_text("t;a;b\n0;1;2\n0.1;x;3\n")
    with pytest.raises(ValueError, match=r"line 3, column 'a': 'x' is not a number"):
        read_time_record(p, u="a", y="b")
    p.write_text("t,a,b\n0,1\n")
    with pytest.raises(ValueError, match="line 2 has 2 cells but the header has 3"):
        read_time_record(p, u="a", y="b")
    p.write_text("# only a comment\n")
    with pytest.raises(ValueError, match="no header line"):
        read_time_record(p, u="a", y="b")
    q = tmp_path / "r.dat"
    q.write_text("1")
    with pytest.raises(ValueError, match="extension must be one of"):
        read_time_record(q, u="a", y="b")


def fd_load(path):
    from frfdecouple import load

    return load(path)


# -- realistic records: offsets, drift, unequal lengths, bad channels, long records ----------
def test_h1_detrend_matches_scipy_csd_for_siso():
    # Reference: scipy.signal.csd / welch with the same per-segment detrending.
    rng = np.random.default_rng(16)
    u = rng.standard_normal(8192) + 2.0
    y = signal.lfilter([0.5, 0.2], [1.0, -0.6], u) + 0.1 * rng.standard_normal(8192)
    y += np.linspace(0.0, 3.0, 8192)  # drift
    for kind in ("constant", "linear"):
        est = estimate_frf((u, y), FS, nperseg=256, detrend=kind)
        _, pyu = signal.csd(u, y, fs=FS, nperseg=256, detrend=kind)
        _, puu = signal.welch(u, fs=FS, nperseg=256, detrend=kind)
        np.testing.assert_allclose(est.H[0, 0], (pyu / puu)[1:], rtol=1e-9)
    none = estimate_frf((u - u.mean(), y - y.mean()), FS, nperseg=256, detrend="none")
    assert none == estimate_frf((u, y), FS, nperseg=256)  # "mean" = record mean removed


def test_h1_drift_mean_reports_it_in_std_linear_removes_it():
    # Output drift of 20 units over the record (the response's std is about 1). The default
    # ("mean") never alters segments, so the drift is noise to H1: the lowest bins are badly
    # off but their std says so; detrend="linear" removes it. Bound: 5 std (for a complex
    # Gaussian error, P(|e| > 5 std) = exp(-25)).
    rng = np.random.default_rng(17)
    n = 32 * 1024
    u = rng.standard_normal((n, 2)) + 3.0
    y = simulate(u) + noise(rng, n, 0.05) + 5.0 + np.outer(np.linspace(0, 1, n), [20.0, -10.0])
    clean = estimate_frf((u, simulate(u) + noise(rng, n, 0.05)), FS, nperseg=1024)
    H = true_frf(clean.freq)
    scale = np.abs(H).max()
    mean = estimate_frf((u, y), FS, nperseg=1024)
    linear = estimate_frf((u, y), FS, nperseg=1024, detrend="linear")
    for est in (mean, linear):
        assert np.all(np.abs(est.H - H) < 5 * est.std + 0.02 * scale)  # + leakage allowance
    low = slice(0, 3)
    assert np.abs(mean.H - H)[:, :, low].max() > 10 * np.abs(linear.H - H)[:, :, low].max()
    assert np.abs(linear.H - H)[:, :, low].max() < 3 * np.abs(clean.H - H)[:, :, low].max()


def test_h1_records_of_unequal_length():
    # Noiseless static mixing: H1 is exact at every bin whatever the lengths.
    rng = np.random.default_rng(18)
    A = np.array([[1.0, 0.5, -0.2], [0.3, -1.0, 0.7]])
    runs = [(u, u @ A.T) for u in (rng.standard_normal((3000, 3)),
                                   rng.standard_normal((5321, 3)))]
    est = estimate_frf(runs, FS, nperseg=256)
    np.testing.assert_allclose(est.H, np.broadcast_to(A[:, :, None], est.H.shape), atol=1e-12)


def test_h1_int16_and_float32_records():
    rng = np.random.default_rng(19)
    u = rng.integers(-3000, 3000, (4096, 2)).astype(np.int16)
    y = (u.astype(np.float64) @ np.array([[1.0, 0.5], [0.25, -1.0]]).T).astype(np.float32)
    a = estimate_frf((u, y), FS, nperseg=256)
    b = estimate_frf((u.astype(np.float64), y.astype(np.float64)), FS, nperseg=256)
    assert a == b


def test_h1_nan_names_experiment_and_channel():
    rng = np.random.default_rng(20)
    u = rng.standard_normal((2048, 3))
    y = u @ rng.standard_normal((3, 2))
    bad = u.copy()
    bad[700:705, 2] = np.nan
    bad[900, 0] = np.inf
    with pytest.raises(ValueError, match=r"u of experiment 1 contains NaN or Inf: channel 0 "
                                         r"\(u1\): 1 sample\(s\), first at sample 900, channel 2 "
                                         r"\(u3\): 5 sample\(s\), first at sample 700"):
        estimate_frf([(u, y), (bad, y)], FS, nperseg=256)


def test_h1_constant_input_is_named_constant_output_warned():
    rng = np.random.default_rng(21)
    u = rng.standard_normal((4096, 3))
    y = u @ rng.standard_normal((3, 2))
    stuck = u.copy()
    stuck[:, 1] = 0.25  # an actuator channel that was never driven
    with pytest.raises(ValueError, match=r"input\(s\) u2 \(column 1 of u\) are constant in every "
                                         "experiment: not excited"):
        estimate_frf((stuck, y), FS, nperseg=256)
    # constant in one experiment only: the other excites it, which is fine
    ok = estimate_frf([(stuck, stuck @ np.ones((3, 2))), (u, u @ np.ones((3, 2)))], FS,
                      nperseg=256)
    np.testing.assert_allclose(ok.H, 1.0, atol=1e-12)
    dead = np.column_stack([y, np.full(4096, -7.0)])
    with pytest.warns(UserWarning, match=r"output\(s\) y3 \(column 2 of y\) are constant"):
        est = estimate_frf((u, dead), FS, nperseg=256)
    assert np.all(est.H[2] == 0)


def test_h1_chunked_segments_equal_one_pass(monkeypatch):
    # Segments are transformed a chunk at a time; the overlap correlation (lags across chunk
    # boundaries) must come out as from all segments at once: equal to round-off.
    import frfdecouple.data._estimate as est_mod

    rng = np.random.default_rng(22)
    u = rng.standard_normal((20_000, 2))
    y = simulate(u) + noise(rng, 20_000, 0.1)
    runs = [(u, y), (u[:9000] * -1.0, y[:9000] * -1.0 + 0.01)]
    ref = estimate_frf(runs, FS, nperseg=512, overlap=0.75)
    monkeypatch.setattr(est_mod, "CHUNK_BYTES", 1)  # the fewest segments a chunk may hold
    small = estimate_frf(runs, FS, nperseg=512, overlap=0.75)
    for a, b in ((small.H, ref.H), (small.std, ref.std), (small.coherence, ref.coherence)):
        np.testing.assert_allclose(a, b, rtol=1e-10, atol=1e-14 * np.abs(b).max())


@pytest.mark.parametrize("n_in", [3, 5])
def test_h1_sums_by_blas_equal_the_loops(n_in, monkeypatch):
    # From SUMS_BLAS_MIN_INPUTS inputs on, the sums of outer products over the segments (and
    # the lag products of the overlap, across chunk boundaries) are batched matrix products:
    # the einsum loops' estimate to round-off. Fewer inputs keep the loops, bit for bit.
    import frfdecouple.data._estimate as est_mod

    assert est_mod.SUMS_BLAS_MIN_INPUTS == 4
    rng = np.random.default_rng(31)
    u = rng.standard_normal((12_000, n_in))
    y = u @ rng.standard_normal((n_in, 3)) + noise(rng, 12_000, 0.1)[:, :1]
    monkeypatch.setattr(est_mod, "CHUNK_BYTES", 40_000)  # a few segments a chunk
    got = estimate_frf((u, y), FS, nperseg=256, overlap=0.75)
    monkeypatch.setattr(est_mod, "SUMS_BLAS_MIN_INPUTS", 10**6)
    loops = estimate_frf((u, y), FS, nperseg=256, overlap=0.75)
    monkeypatch.setattr(est_mod, "SUMS_BLAS_MIN_INPUTS", 1)
    blas = estimate_frf((u, y), FS, nperseg=256, overlap=0.75)
    for a, b in ((blas.H, loops.H), (blas.std, loops.std), (blas.coherence, loops.coherence)):
        np.testing.assert_allclose(a, b, rtol=1e-10, atol=1e-14 * np.abs(b).max())
    assert not np.array_equal(blas.H, loops.H)  # two computations, not one taken twice
    same = loops if n_in < 4 else blas
    assert np.array_equal(got.H, same.H) and np.array_equal(got.std, same.std)


def test_h1_working_memory_does_not_grow_with_the_record(monkeypatch):
    import tracemalloc

    import frfdecouple.data._estimate as est_mod

    monkeypatch.setattr(est_mod, "CHUNK_BYTES", 2**20)
    rng = np.random.default_rng(23)
    peaks = []
    for n in (2**16, 2**18):
        u = rng.standard_normal((n, 4))
        y = u @ rng.standard_normal((4, 3))
        tracemalloc.start()
        estimate_frf((u, y), FS, nperseg=512)
        peaks.append(tracemalloc.get_traced_memory()[1])
        tracemalloc.stop()
    # 4x the samples: the segments' spectra alone would be 4x (about 8 MB more); chunked,
    # the working set is the same up to the per-record validation masks (n x 7 booleans)
    assert peaks[1] - peaks[0] < 3 * 7 * (2**18 - 2**16)


def test_h1_detrend_option_is_checked():
    u = np.random.default_rng(24).standard_normal((1024, 1))
    with pytest.raises(ValueError, match=r"detrend must be one of \['mean', 'constant', "
                                         r"'linear', 'none'\], got 'quadratic'"):
        estimate_frf((u, u), FS, nperseg=128, detrend="quadratic")
