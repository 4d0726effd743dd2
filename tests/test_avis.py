"""The AVIS-like benchmark: physics sanity, noise statistics, determinism, the targets."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from scipy.linalg import eigh

import frfdecouple as fd
from frfdecouple.examples import AvisLike, avis_like
from frfdecouple.examples._avis import rigid_body_jacobian


@pytest.fixture(scope="module")
def clean() -> AvisLike:
    """Noise-free, rigid payload only."""
    return avis_like(seed=3, snr_db=np.inf, n_flex=0)


@pytest.fixture(scope="module")
def plant() -> AvisLike:
    return avis_like(seed=0, snr_db=40.0)


def _kin(a: AvisLike, H: np.ndarray) -> np.ndarray:
    return np.einsum("ai,ijf,jb->abf", np.linalg.pinv(a.Ty_kinematic), H,
                     np.linalg.pinv(a.Tu_kinematic))


# -- shapes and grid -------------------------------------------------------------
def test_shapes_names_and_grid(plant: AvisLike) -> None:
    frf = plant.frf
    assert (frf.n_out, frf.n_in, frf.n_freq) == (6, 8, 2000)
    assert plant.Ty_kinematic.shape == (6, 6) and plant.Tu_kinematic.shape == (6, 8)
    assert frf.std is not None and frf.std.shape == frf.H.shape
    assert frf.inputs == ("F1z", "F1x", "F2z", "F2y", "F3z", "F3x", "F4z", "F4y")
    assert frf.outputs == ("v1z", "v1x", "v2z", "v2y", "v3z", "v3x")
    # an FFT analyser's grid: 0.25 Hz resolution from 0.25 to 500 Hz, no 0 Hz bin
    np.testing.assert_allclose(np.diff(frf.freq), 0.25, rtol=1e-9)
    assert frf.freq[0] == pytest.approx(0.25) and frf.freq[-1] == pytest.approx(500.0)
    assert len(plant.params.flex_freq) == 4
    assert "suspension modes" in str(plant)


def test_custom_grid_and_mode_count() -> None:
    a = avis_like(seed=1, n_freq=50, f_min=1.0, f_max=50.0, n_flex=6)
    assert a.frf.n_freq == 50 and a.frf.freq[0] == 1.0 and a.frf.freq[-1] == 50.0
    assert a.params.flex_freq.shape == (6,) and a.params.M.shape == (12, 12)


# -- physics -------------------------------------------------------------------------
@pytest.mark.parametrize("seed", [0, 1, 2, 3, 4])
def test_suspension_and_flexible_frequencies(seed: int) -> None:
    p = avis_like(seed=seed, n_freq=10).params
    # independent eigen-analysis of the stored matrices
    w2 = eigh(p.K[:6, :6], p.M[:6, :6], eigvals_only=True)
    f_rigid = np.sqrt(w2) / (2 * np.pi)
    assert np.all((f_rigid > 1.0) & (f_rigid < 5.0)), f_rigid
    np.testing.assert_allclose(np.sort(p.rigid_freq), f_rigid, rtol=1e-10)
    w2_all = eigh(p.K, p.M, eigvals_only=True)
    f_all = np.sqrt(w2_all) / (2 * np.pi)
    assert np.all((f_all[:6] > 1.0) & (f_all[:6] < 5.0))
    assert np.all((f_all[6:] > 80.0) & (f_all[6:] < 400.0)), f_all[6:]
    assert np.all((p.flex_damping >= 0.01) & (p.flex_damping <= 0.02))


def test_matrices_are_physical(plant: AvisLike) -> None:
    p = plant.params
    for name in ("M", "K", "D"):
        A = getattr(p, name)
        np.testing.assert_allclose(A, A.T, atol=1e-9 * np.abs(A).max(), err_msg=name)
        assert np.linalg.eigvalsh(A).min() > 0, name
    # suspension modes are damped (airmounts): every rigid-body pole has damping ratio > 3 %
    from scipy.linalg import eig

    n = p.M.shape[0]
    Z, Id = np.zeros((n, n)), np.eye(n)
    A = np.block([[Z, Id], [-np.linalg.solve(p.M, p.K), -np.linalg.solve(p.M, p.D)]])
    poles = eig(A, right=False)
    poles = poles[poles.imag > 0]
    low = poles[np.abs(poles) < 2 * np.pi * 10]
    assert low.size == 6
    assert np.all(-low.real / np.abs(low) > 0.03)
    high = poles[np.abs(poles) > 2 * np.pi * 50]
    zeta = -high.real / np.abs(high)
    assert np.all((zeta > 0.005) & (zeta < 0.03))  # lightly damped flexible modes


def test_actuator_and_sensor_jacobians(plant: AvisLike) -> None:
    p = plant.params
    # rigid_body_jacobian by hand: an x force at (a, b, -h) gives torque (0, -h, -b)
    J = rigid_body_jacobian([[0.5, 0.35, -0.2]], [[1.0, 0.0, 0.0]])
    np.testing.assert_allclose(J, [[1, 0, 0, 0, -0.2, -0.35]])
    dirs_u = np.array([[0, 0, 1], [1, 0, 0], [0, 0, 1], [0, 1, 0]] * 2, dtype=float)
    mods_u = [0, 0, 1, 1, 2, 2, 3, 3]
    dirs_y = dirs_u[:6]
    mods_y = mods_u[:6]
    # the true model's rigid-body input / output maps use the true module points ...
    np.testing.assert_allclose(p.B[:6], rigid_body_jacobian(p.module_points[mods_u], dirs_u).T)
    np.testing.assert_allclose(p.C[:, :6], rigid_body_jacobian(p.module_points[mods_y], dirs_y))
    # ... the kinematic decoupling the nominal ones (nominal CoG)
    np.testing.assert_allclose(plant.Tu_kinematic,
                               rigid_body_jacobian(p.module_points_nominal[mods_u], dirs_u).T)
    np.testing.assert_allclose(plant.Ty_kinematic,
                               rigid_body_jacobian(p.module_points_nominal[mods_y], dirs_y))
    np.testing.assert_allclose(p.module_points + p.cog_offset, p.module_points_nominal)
    assert 0 < np.linalg.norm(p.cog_offset) < 0.1


def test_frf_equals_direct_solution(plant: AvisLike) -> None:
    p = plant.params
    k = 123
    s = 2j * np.pi * plant.frf.freq[k]
    H = s * p.C @ np.linalg.solve(s**2 * p.M + s * p.D + p.K, p.B)
    np.testing.assert_allclose(plant.H_true[:, :, k], H, rtol=1e-10, atol=1e-14)


def test_stiffness_line_below_suspension(clean: AvisLike) -> None:
    # well below the suspension modes H ~ s C K^-1 B (velocity of a spring-supported body)
    p = clean.params
    s = 2j * np.pi * clean.frf.freq[0]  # 0.25 Hz, lowest mode about 1.4 Hz
    H0 = s * p.C @ np.linalg.solve(p.K, p.B)
    rel = np.linalg.norm(clean.H_true[:, :, 0] - H0) / np.linalg.norm(H0)
    assert rel < 0.1


def test_mass_line_and_minus_one_slope(clean: AvisLike) -> None:
    # well above the suspension modes (below 3.7 Hz) the kinematically decoupled plant is the
    # mass line M^-1 / s: |g_xx| = 1 / (m w) with m the payload mass (products of inertia make the
    # rotational entries depend on inv(J), hence the comparison with inv(M) itself)
    G = _kin(clean, clean.H_true)
    f = clean.frf.freq
    k20, k60 = np.argmin(np.abs(f - 20.0)), np.argmin(np.abs(f - 60.0))
    w60 = 2 * np.pi * f[k60]
    Minv = np.linalg.inv(clean.params.M[:6, :6])
    np.testing.assert_allclose(np.abs(np.diag(G[:, :, k60])), np.diag(Minv) / w60, rtol=0.02)
    assert abs(G[0, 0, k60]) == pytest.approx(1 / (600.0 * w60), rel=0.02)
    slope = np.log(np.abs(np.diag(G[:, :, k60])) / np.abs(np.diag(G[:, :, k20]))) / np.log(
        f[k60] / f[k20])
    np.testing.assert_allclose(slope, -1.0, atol=0.05)


def test_minus_one_slope_with_flexible_modes(plant: AvisLike) -> None:
    # the collocated raw entries also follow -1 between 10 and 30 Hz
    f = plant.frf.freq
    k10, k30 = np.argmin(np.abs(f - 10.0)), np.argmin(np.abs(f - 30.0))
    d10 = np.abs(plant.H_true[np.arange(6), np.arange(6), k10])
    d30 = np.abs(plant.H_true[np.arange(6), np.arange(6), k30])
    slope = np.log(d30 / d10) / np.log(f[k30] / f[k10])
    np.testing.assert_allclose(slope, -1.0, atol=0.2)


def test_flexible_modes_are_resonances() -> None:
    a = avis_like(seed=2, snr_db=np.inf)
    f = a.frf.freq
    N = np.linalg.norm(a.H_true, axis=(0, 1))
    for fj in a.params.natural_freq[6:]:
        k = np.argmin(np.abs(f - fj))
        for side in (0.93, 1.07):
            assert N[k] > 1.3 * N[np.argmin(np.abs(f - side * fj))], fj


def test_flexible_modes_do_not_align_with_rigid_decoupling() -> None:
    # the kinematic decoupling that diagonalises the mass line leaves the flexible modes coupled
    a = avis_like(seed=0, snr_db=np.inf)
    G = _kin(a, a.H_true)
    f = a.frf.freq
    k = np.argmin(np.abs(f - a.params.flex_freq[0]))
    rho = fd.interaction_bound(fd.FRF(f[k:k + 1], G[:, :, k:k + 1]))[0]
    assert rho > 1.0


def test_kinematic_decoupling_good_but_imperfect(clean: AvisLike) -> None:
    band = clean.frf.band_mask(1.0, 60.0)
    raw = fd.interaction_bound(fd.FRF(clean.frf.freq[band], clean.H_true[:, :6, band]))
    kin = fd.interaction_bound(fd.FRF(clean.frf.freq[band], _kin(clean, clean.H_true)[..., band]))
    assert np.median(raw) > 1.0  # collocated raw pairing is not even dominant
    assert np.median(kin) < 0.3  # the kinematic decoupling is good ...
    assert np.median(kin) > 0.005  # ... but not exact (low mount plane, CoG offset, tilt)


# -- noise -------------------------------------------------------------------------
def test_noise_matches_std_definition() -> None:
    snr = 30.0
    a = avis_like(seed=5, snr_db=snr)
    frf, Ht = a.frf, a.H_true
    expected = 10 ** (-snr / 20) * np.sqrt(np.mean(np.abs(Ht) ** 2, axis=1, keepdims=True))
    np.testing.assert_allclose(frf.std, np.broadcast_to(expected, Ht.shape), rtol=1e-12)
    np.testing.assert_allclose(a.params.noise_std, frf.std)
    z = (frf.H - Ht) / frf.std  # should be circular complex unit-variance Gaussian
    n = z.size  # 96000
    assert np.mean(np.abs(z) ** 2) == pytest.approx(1.0, abs=5 / np.sqrt(n))
    assert np.var(z.real) == pytest.approx(0.5, abs=5 / np.sqrt(n))
    assert np.var(z.imag) == pytest.approx(0.5, abs=5 / np.sqrt(n))
    assert abs(np.mean(z)) < 5 / np.sqrt(n)
    assert abs(np.mean(z * z)) < 5 / np.sqrt(n)  # circular: E z^2 = 0
    # the per-output SNR per bin, as documented
    sig = np.mean(np.abs(Ht) ** 2, axis=1)
    noise_var = np.mean(frf.std**2, axis=1)
    np.testing.assert_allclose(10 * np.log10(sig / noise_var), snr)


def test_infinite_snr_is_noise_free() -> None:
    a = avis_like(seed=0, snr_db=np.inf, n_freq=20)
    np.testing.assert_array_equal(a.frf.H, a.H_true)
    assert a.frf.std is not None and not np.any(a.frf.std)


def test_deterministic_per_seed() -> None:
    a, b, c = avis_like(7, n_freq=30), avis_like(7, n_freq=30), avis_like(8, n_freq=30)
    assert a.frf == b.frf
    np.testing.assert_array_equal(a.params.K, b.params.K)
    assert a.frf != c.frf
    assert not np.array_equal(a.params.flex_freq, c.params.flex_freq)
    # the noise does not change the plant
    d = avis_like(7, snr_db=20.0, n_freq=30)
    np.testing.assert_array_equal(d.H_true, a.H_true)


def test_readonly(plant: AvisLike) -> None:
    with pytest.raises(ValueError, match="read-only"):
        plant.Ty_kinematic[0, 0] = 1.0
    with pytest.raises(ValueError, match="read-only"):
        plant.params.K[0, 0] = 1.0


# -- errors --------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("kwargs", "exc", "match"),
    [
        ({"seed": -1}, ValueError, "seed must be >= 0"),
        ({"seed": 1.5}, TypeError, "seed must be an integer"),
        ({"snr_db": "40"}, TypeError, "snr_db must be a real number"),
        ({"snr_db": float("nan")}, ValueError, "snr_db must be a real number or inf"),
        ({"n_freq": 1}, ValueError, "n_freq must be >= 2"),
        ({"f_min": 0.0}, ValueError, "f_min must be > 0"),
        ({"f_min": 10.0, "f_max": 5.0}, ValueError, "need 0 < f_min < f_max"),
        ({"n_flex": 7}, ValueError, "n_flex must be <= 6"),
    ],
)
def test_errors(kwargs: dict, exc: type, match: str) -> None:
    with pytest.raises(exc, match=match):
        avis_like(**kwargs)


def test_jacobian_shape_error() -> None:
    with pytest.raises(ValueError, match="points and directions must both be"):
        rigid_body_jacobian(np.zeros((2, 3)), np.zeros((3, 3)))


# -- the benchmark's targets: full 6x8, rank 6, integrator 1, Butterworth(5, 0.5, 60) ----
BAND = (1.0, 60.0)
_CACHE: dict[tuple[int, float], dict[str, float]] = {}


def _medians(seed: int, snr_db: float) -> dict[str, float]:
    """Median rho(|E|) over 1-60 Hz of the tensor, kinematic, svd (10 Hz) and static decouplings."""
    key = (seed, snr_db)
    if key not in _CACHE:
        a = avis_like(seed=seed, snr_db=snr_db)
        frf = a.frf
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", fd.DecouplingWarning)
            plants = {
                "tensor": fd.decouple(frf, 6, band=BAND, integrator=1,
                                      weighting=fd.Butterworth(order=5, low=0.5, high=60.0)),
                "kinematic": fd.apply(frf, a.Ty_kinematic, a.Tu_kinematic),
                "svd": fd.svd_decouple(frf, at=10.0),
                # static (DC) decoupling of the non-square plant: H pinv(H_r(lowest frequency))
                "static": fd.apply(frf, np.eye(6), fd.real_approximation(frf.H[:, :, 0])),
            }
            _CACHE[key] = {k: float(np.median(fd.interaction_bound(d.decoupled.band(*BAND))))
                           for k, d in plants.items()}
    return _CACHE[key]


CASES = [(0, 40.0), (1, 40.0), (2, 40.0), (0, 60.0), (0, 30.0)]


@pytest.mark.parametrize(("seed", "snr_db"), CASES)
def test_claim_tensor_no_worse_than_kinematic(seed: int, snr_db: float) -> None:
    m = _medians(seed, snr_db)
    assert m["tensor"] <= m["kinematic"], m


@pytest.mark.parametrize(("seed", "snr_db"), CASES)
def test_claim_tensor_below_half_of_static(seed: int, snr_db: float) -> None:
    m = _medians(seed, snr_db)
    assert m["tensor"] < 0.5 * m["static"], m


@pytest.mark.parametrize(("seed", "snr_db"), CASES)
def test_tensor_better_than_svd(seed: int, snr_db: float) -> None:
    m = _medians(seed, snr_db)
    assert m["tensor"] < m["svd"], m


_SVD_REASON = (
    "measured (docs/validation.md): the claim 'below half of svd_decouple at 10 Hz' does not hold "
    "on this benchmark; tensor/svd median ratio 0.54-0.84 here: above the suspension modes the "
    "rigid-body FRF is the mass line C M^-1 B / s, one gain shape that the SVD at 10 Hz "
    "decouples nearly exactly, and the flexible modes' quasi-static part sets a common floor "
    "(docs/validation.md, 'Where the gap to the SVD comes from': without flexible modes and "
    "noise the ratio is 0.08-0.14)"
)


@pytest.mark.parametrize(
    ("seed", "snr_db"),
    [pytest.param(*c, marks=pytest.mark.xfail(strict=True, reason=_SVD_REASON))
     if c != (2, 40.0) else c for c in CASES],
)
def test_claim_tensor_below_half_of_svd(seed: int, snr_db: float) -> None:
    m = _medians(seed, snr_db)
    assert m["tensor"] < 0.5 * m["svd"], m


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_claim_holds_without_flexible_modes_and_noise(seed: int) -> None:
    # the explanation of the xfail above: remove the flexible modes and the noise and the tensor
    # decoupling is far below half of every static alternative
    a = avis_like(seed=seed, snr_db=np.inf, n_flex=0)
    frf = a.frf
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", fd.DecouplingWarning)
        t = fd.decouple(frf, 6, band=BAND, integrator=1,
                        weighting=fd.Butterworth(order=5, low=0.5, high=60.0))
        others = [fd.apply(frf, a.Ty_kinematic, a.Tu_kinematic), fd.svd_decouple(frf, at=10.0),
                  fd.apply(frf, np.eye(6), fd.real_approximation(frf.H[:, :, 0]))]
    med = [float(np.median(fd.interaction_bound(d.decoupled.band(*BAND)))) for d in [t, *others]]
    assert all(med[0] < 0.5 * m for m in med[1:]), med
