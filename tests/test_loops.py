"""Independent SISO loops and the MIMO stability certificate (issue 14).

The verdicts on the data are compared with the eigenvalues of the models'
closed loops (tests/_loops_models.py); see
[method, section 8](../docs/method.md#8-loops-and-stability).
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from _loops_models import (
    avis_model,
    closed_loop_eigs,
    controller_ss,
    eig_stable,
    paper_model,
    planted_3x3,
)
from hypothesis import given, settings
from hypothesis import strategies as st

import frfdecouple as fd
from frfdecouple.analysis._loops_scan import _highest
from frfdecouple.control import mu_upper_bound, spectral_radius

LOG_GRID = np.geomspace(0.01, 3000.0, 3000)


@pytest.fixture(scope="module")
def paper() -> tuple[fd.FRF, fd.Decoupling]:
    ex = fd.examples.paper_example(n_freq=2000)
    return ex.frf, fd.apply(ex.frf, ex.Ty, ex.Tu)


def _model_stable(model, design) -> bool:
    return eig_stable(closed_loop_eigs(model, *controller_ss(design)))


# -- loop design on the published example -------------------------------------------
@pytest.mark.parametrize("bw", [5.0, 20.0])
def test_paper_design_meets_the_requirements(paper, bw: float) -> None:
    frf, d = paper
    des = fd.design_loops(d, bw, phase_margin=45.0)
    assert des.feasible.all()
    np.testing.assert_allclose(des.crossover, bw, rtol=0.05)
    for c, pm in zip(des.controllers, des.phase_margin, strict=True):
        assert pm >= 45.0 - 3.0
        if c.lead_phase > 0:  # the lead is active: the margin is the one asked for
            assert abs(pm - 45.0) <= 3.0
    assert all(v is True for v in des.siso_stable)
    assert _model_stable(paper_model(), des)
    chk = fd.check_loops(frf, des)
    assert chk.stable is True and chk.winding == 0
    # the published example decouples exactly: E = 0, so the certificate holds
    assert chk.certified and chk.verdict == "certified"
    assert chk.summary().splitlines()[0] == "Verdict: certified"


def test_lead_is_used_where_the_plant_lags(paper) -> None:
    _, d = paper
    des = fd.design_loops(d, 20.0)
    c1 = des.controllers[0]  # 20 Hz is above channel 1's 10 Hz resonance: a lead is needed
    assert c1.lead_phase > 30 and c1.lead_zero_freq < 20.0 < c1.lead_pole_freq
    assert c1.integrator_freq == pytest.approx(0.2 * 20.0)
    assert c1.rolloff_freq is not None and c1.rolloff_freq > 20.0
    # |g k| = 1 at fc on the data
    g = d.decoupled.H[0, 0]
    k = c1.response(d.frf.freq)
    lm = np.interp(np.log(20.0), np.log(d.frf.freq), np.log(np.abs(g * k)))
    assert abs(lm) < 1e-3


def test_pid_is_the_same_controller(paper) -> None:
    _, d = paper
    a = fd.design_loops(d, 20.0)
    b = fd.design_loops(d, 20.0, kind="pid")
    f = np.geomspace(0.5, 500, 50)
    for ca, cb in zip(a.controllers, b.controllers, strict=True):
        np.testing.assert_allclose(ca.response(f), cb.response(f), rtol=1e-12)
        s = 2j * np.pi * f
        pid = cb.ki / s + cb.kp + (cb.kd * s / (1 + s * cb.tf) if cb.kd else 0.0)
        roll = 1.0 / (1.0 + s / (2 * np.pi * cb.rolloff_freq))
        np.testing.assert_allclose(pid * roll, cb.response(f), rtol=1e-9)
        np.testing.assert_allclose(np.polyval(cb.num, s) / np.polyval(cb.den, s),
                                   cb.response(f), rtol=1e-9)


def test_digital_design(paper) -> None:
    _, d = paper
    ts = 2e-4
    des = fd.design_loops(d, 20.0, sample_time=ts)
    assert des.sample_time == ts and des.loop_delay is not None
    f = d.frf.freq
    for i, c in enumerate(des.controllers):
        assert c.feasible and c.num_z is not None and c.den_z is not None
        z = np.exp(2j * np.pi * f[f < 2000] * ts)
        np.testing.assert_allclose(np.polyval(c.num_z, z) / np.polyval(c.den_z, z),
                                   c.response(f[f < 2000]), rtol=1e-7)
        # the loop includes the hold and the computation delay, |L(fc)| = 1 on it
        loop = des.loop()[i]
        assert abs(np.interp(np.log(20.0), np.log(f), np.log(np.abs(loop)))) < 1e-3
    np.testing.assert_allclose(des.crossover, 20.0, rtol=0.05)
    # the delay costs phase, which the lead makes up
    cont = fd.design_loops(d, 20.0)
    assert des.controllers[0].lead_phase > cont.controllers[0].lead_phase
    assert np.all(des.loop_delay[f < 100].imag <= 0)
    assert fd.check_loops(d.frf, des).stable is True
    assert cont.controllers[0].num_z is None


def test_refusals_with_reason_and_nearest_bandwidth(paper) -> None:
    _, d = paper
    des = fd.design_loops(d, 5000.0)
    assert not des.feasible.any()
    assert "outside the grid" in des.controllers[0].reason
    assert des.controllers[0].nearest_bandwidth is not None
    assert "refused" in des.summary()
    des = fd.design_loops(d, 20.0, max_lead=10.0)
    c1 = des.controllers[0]
    assert not c1.feasible and "needs" in c1.reason and "max_lead = 10" in c1.reason
    assert c1.nearest_bandwidth is not None and c1.nearest_bandwidth < 20.0
    near = fd.design_loops(d, c1.nearest_bandwidth, max_lead=10.0)
    assert near.controllers[0].feasible
    assert des.controllers[1].feasible  # channel 2 (100 Hz) is flat at 20 Hz: no lead needed
    des = fd.design_loops(d, 600.0, sample_time=1e-3)
    assert not des.controllers[0].feasible and "Nyquist frequency" in des.controllers[0].reason


def test_poor_coherence_refuses_the_crossover() -> None:
    ex = fd.examples.paper_example(n_freq=500)
    coh = np.ones((2, 500))
    coh[:, (ex.frf.freq > 15) & (ex.frf.freq < 25)] = 0.3
    frf = fd.FRF(ex.frf.freq, ex.frf.H, coherence=coh)
    des = fd.design_loops(fd.apply(frf, ex.Ty, ex.Tu), 20.0)
    assert not des.feasible.any()
    assert "coherence" in des.controllers[0].reason
    assert not (15 < des.controllers[0].nearest_bandwidth < 25)


def test_to_control_matches_the_frf(paper) -> None:
    control = pytest.importorskip("control")
    _, d = paper
    des = fd.design_loops(d, 20.0)
    K = des.to_control()
    assert isinstance(K, control.TransferFunction)
    k = 700
    w = 2 * np.pi * d.frf.freq[k]
    np.testing.assert_allclose(K(1j * w), des.K.H[:, :, k], rtol=1e-6, atol=1e-12)
    assert des.controllers[0].to_control().dt == 0


# -- soundness: verdicts on the data against the models' eigenvalues ---------------
def _cases() -> list[tuple[str, bool | None, bool, bool]]:
    """(label, stable on the data, certified, stable by the model's eigenvalues)."""
    out = []
    pm = paper_model()
    frf = pm.frf(LOG_GRID)
    d = fd.apply(frf, pm.Ty, pm.Tu)
    for bw in np.geomspace(1.0, 60.0, 10):
        des = fd.design_loops(d, bw)
        if des.feasible.all():
            chk = fd.check_loops(frf, des)
            out.append((f"paper {bw:.3g} Hz", chk.stable, chk.certified, _model_stable(pm, des)))
    for coupling in (0.05, 0.4):
        m = planted_3x3(coupling)
        frf = m.frf(LOG_GRID)
        d = fd.apply(frf, m.Ty, m.Tu) if coupling < 0.1 else fd.apply(frf, np.eye(3), np.eye(3))
        for bw in np.geomspace(1.0, 40.0, 8):
            des = fd.design_loops(d, bw, phase_margin=30.0)
            if des.feasible.all():
                chk = fd.check_loops(frf, des)
                out.append((f"planted {coupling} {bw:.3g} Hz", chk.stable, chk.certified,
                            _model_stable(m, des)))
        # a static gain sweep across the stability boundary, each output its own loop
        for g in np.geomspace(0.05, 50.0, 9):
            K = fd.FRF(LOG_GRID, np.repeat((g * np.eye(3))[:, :, None], LOG_GRID.size, axis=2))
            chk = fd.check_loops(frf, K)
            eigs = closed_loop_eigs(m, np.zeros((0, 0)), np.zeros((0, 3)), np.zeros((3, 0)),
                                    g * np.eye(3))
            out.append((f"planted {coupling} static {g:.3g}", chk.stable, chk.certified,
                        eig_stable(eigs)))
    am = avis_model()
    frf = am.frf(np.geomspace(0.02, 2000.0, 3000))
    d = fd.apply(frf, am.Ty, am.Tu)
    for bw in (10.0, 20.0, 40.0, 80.0):
        des = fd.design_loops(d, bw)
        if des.feasible.all():
            chk = fd.check_loops(frf, des)
            out.append((f"avis {bw:g} Hz", chk.stable, chk.certified, _model_stable(am, des)))
    return out


@pytest.fixture(scope="module")
def cases() -> list[tuple[str, bool | None, bool, bool]]:
    return _cases()


@pytest.mark.slow
def test_stable_agrees_with_the_eigenvalues(cases) -> None:
    assert len(cases) >= 40
    wrong = [c for c in cases if c[1] is not None and c[1] != c[3]]
    assert not wrong, wrong
    undetermined = [c for c in cases if c[1] is None]
    assert len(undetermined) <= 0.1 * len(cases), undetermined
    # the sweeps do cross the boundary
    assert any(c[3] for c in cases) and any(not c[3] for c in cases)


@pytest.mark.slow
def test_certified_is_never_true_for_an_unstable_loop(cases) -> None:
    assert not [c for c in cases if c[2] and not c[3]]
    assert any(c[2] for c in cases)


def test_exactly_diagonal_plant_is_certified() -> None:
    m = planted_3x3(0.0)
    frf = m.frf(LOG_GRID)
    d = fd.apply(frf, np.eye(3), np.eye(3))
    des = fd.design_loops(d, 3.0)
    chk = fd.check_loops(frf, des)
    assert np.max(chk.rho_ET) == 0.0
    assert chk.certified and chk.certified_abs and chk.certified_mu and chk.stable
    assert _model_stable(m, des)


def test_weak_coupling_is_certified_at_a_moderate_bandwidth() -> None:
    m = planted_3x3(0.01, seed=1)
    frf = m.frf(LOG_GRID)
    d = fd.apply(frf, np.eye(3), np.eye(3))
    assert np.max(fd.interaction_bound(d.decoupled)) <= 0.1  # weak coupling over the grid
    des = fd.design_loops(d, 2.0)
    chk = fd.check_loops(frf, des)
    assert chk.certified, chk.summary()
    assert chk.worst_margin > 0
    # the conservative forms are no less conservative than the direct one
    assert np.all(chk.rho_ET <= chk.rho_abs + 1e-12)


def test_strong_coupling_is_not_certified_and_says_why() -> None:
    m = planted_3x3(1.0, seed=3)
    frf = m.frf(LOG_GRID)
    d = fd.apply(frf, np.eye(3), np.eye(3))
    des = fd.design_loops(d, 10.0)
    chk = fd.check_loops(frf, des)
    assert not chk.certified and chk.worst_margin < 0
    assert "rho(E T~) reaches" in chk.certificate_reason
    assert chk.verdict == "unstable" and not _model_stable(m, des)
    # at a lower bandwidth the same coupling is tolerated: |t~| is small where E is large
    chk = fd.check_loops(frf, fd.design_loops(d, 1.0))
    assert chk.certified and np.max(fd.interaction_bound(d.decoupled)) > 1


def test_rhp_poles_stated_forbid_the_certificate(paper) -> None:
    frf, d = paper
    chk = fd.check_loops(frf, fd.design_loops(d, 20.0), open_loop_rhp_poles=1)
    assert not chk.certified and "not stated stable" in chk.certificate_reason
    assert chk.stable is False  # 0 encirclements, 1 stated: the count disagrees


# -- AVIS-like plants: geophones (a zero at DC) ---------------------------------------
def test_avis_integral_action_refused_and_no_pole_at_zero() -> None:
    am = avis_model()
    frf = am.frf(np.geomspace(0.02, 2000.0, 3000))
    d = fd.apply(frf, am.Ty, am.Tu)
    des = fd.design_loops(d, 20.0)
    assert not any(c.has_integrator for c in des.controllers)
    assert all(any("integral action refused" in n for n in c.notes) for c in des.controllers)
    eigs = closed_loop_eigs(am, *controller_ss(des))
    assert np.min(np.abs(eigs)) > 1e-6 * np.max(np.abs(eigs))
    assert eig_stable(eigs)
    np.testing.assert_allclose(des.crossover, 20.0, rtol=0.05)


def test_integrators_on_geophones_are_caught() -> None:
    am = avis_model()
    grid = np.geomspace(0.02, 2000.0, 3000)
    frf = am.frf(grid)
    d = fd.apply(frf, am.Ty, am.Tu)
    k = 5e3 * (1 + 2 * np.pi * 4.0 / (2j * np.pi * grid)) / (1 + 2j * np.pi * grid / 100.0)
    K = np.einsum("imf,mj->ijf", d.input_transform[:, :, None] * k[None, None, :],
                  d.output_transform)
    chk = fd.check_loops(frf, fd.FRF(grid, K))
    assert chk.stable is False and "pole at s = 0" in chk.reason


def test_avis_state_space_reproduces_its_frf() -> None:
    a = fd.examples.avis_like(seed=3, n_freq=40, snr_db=np.inf)
    A, B, C, D = a.state_space()
    m = avis_model(3)
    np.testing.assert_allclose(m.frf(a.frf.freq).H, a.H_true, rtol=1e-9, atol=1e-15)
    assert D.shape == (6, 8) and not D.any()


# -- the bandwidth scan -------------------------------------------------------------
def test_scan_figures(paper) -> None:
    frf, d = paper
    bws = [2.0, 5.0, 10.0, 20.0, 30.0, 45.0]
    scan = fd.max_certified_bandwidth(frf, d, bws)
    assert scan.bandwidths.tolist() == bws
    for b, c in zip(bws, scan.certified, strict=True):
        des = fd.design_loops(d, b)
        if des.feasible.all():
            assert c == fd.check_loops(frf, des).certified
        else:
            assert not c
    assert scan.highest_certified == 30.0  # 45 Hz needs more than 60 deg of lead on channel 1
    assert not scan.designed[-1]
    assert "highest certified 30 Hz" in scan.summary()


def test_highest_and_isolated_points() -> None:
    bw = np.array([1.0, 2.0, 3.0, 4.0, 5.0])
    assert _highest(bw, np.array([True, True, False, True, False])) == (2.0, (4.0,))
    assert _highest(bw, np.array([False, True, True, True, True])) == (None, (2.0, 3.0, 4.0,
                                                                              5.0))
    assert _highest(bw, np.ones(5, bool)) == (5.0, ())


# -- the bounds ---------------------------------------------------------------------
@settings(max_examples=40, deadline=None)
@given(st.integers(0, 10_000), st.integers(2, 5))
def test_bounds_are_ordered(seed: int, n: int) -> None:
    rng = np.random.default_rng(seed)
    E = rng.standard_normal((4, n, n)) + 1j * rng.standard_normal((4, n, n))
    E[:, np.arange(n), np.arange(n)] = 0
    t = rng.standard_normal((4, n)) + 1j * rng.standard_normal((4, n))
    ET = E * t[:, None, :]
    assert np.all(spectral_radius(ET) <= spectral_radius(np.abs(ET)) * (1 + 1e-9) + 1e-12)
    mu = mu_upper_bound(E)
    # rho(E) <= mu(E) <= the bound <= rho(|E|)
    assert np.all(mu <= spectral_radius(np.abs(E)) * (1 + 1e-9))
    assert np.all(mu >= spectral_radius(E) * (1 - 1e-9))


def test_mu_bound_is_exact_for_2x2() -> None:
    E = np.array([[[0, 4.0 + 1j], [0.25, 0]]])
    np.testing.assert_allclose(mu_upper_bound(E), np.sqrt(abs(4.0 + 1j) * 0.25), rtol=1e-9)


# -- errors ---------------------------------------------------------------------------
def test_design_errors(paper) -> None:
    frf, d = paper
    with pytest.raises(TypeError, match="decoupling must be a Decoupling"):
        fd.design_loops(frf, 10.0)
    with pytest.raises(ValueError, match="bandwidth must be > 0"):
        fd.design_loops(d, -1.0)
    with pytest.raises(ValueError, match="one per decoupled channel"):
        fd.design_loops(d, [1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match=r"phase_margin must lie in \(0, 90\)"):
        fd.design_loops(d, 10.0, phase_margin=95.0)
    with pytest.raises(ValueError, match=r"max_lead must lie in \[0, 90\)"):
        fd.design_loops(d, 10.0, max_lead=90.0)
    with pytest.raises(ValueError, match="kind must be 'lead_lag' or 'pid'"):
        fd.design_loops(d, 10.0, kind="lqg")  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="integral_action must be True or False"):
        fd.design_loops(d, 10.0, integral_action="yes")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="sample_time must be > 0"):
        fd.design_loops(d, 10.0, sample_time=0.0)
    per = fd.design_loops(d, [5.0, 20.0])
    np.testing.assert_allclose(per.crossover, [5.0, 20.0], rtol=0.05)


def test_check_errors(paper) -> None:
    frf, d = paper
    des = fd.design_loops(d, 10.0)
    with pytest.raises(TypeError, match="controller must be a LoopDesign or an FRF"):
        fd.check_loops(frf, np.eye(2))  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="open_loop_rhp_poles must be >= 0"):
        fd.check_loops(frf, des, open_loop_rhp_poles=-1)
    with pytest.raises(TypeError, match="open_loop_rhp_poles must be an integer"):
        fd.check_loops(frf, des, open_loop_rhp_poles=1.5)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="must be on the plant's grid"):
        fd.check_loops(frf.band(1.0, 100.0), des)
    K = fd.FRF(frf.freq, np.zeros((3, 2, frf.n_freq)))
    with pytest.raises(ValueError, match=r"controller must have shape \(n_in, n_out\)"):
        fd.check_loops(frf, K)
    other = fd.FRF(frf.freq, np.ones((3, 3, frf.n_freq)))
    with pytest.raises(ValueError, match="loops were designed for a 2 x 2 plant"):
        fd.check_loops(other, des)
    with pytest.raises(TypeError, match="frf must be an FRF"):
        fd.check_loops("plant.npz", des)  # type: ignore[arg-type]


def test_scan_errors(paper) -> None:
    frf, d = paper
    with pytest.raises(ValueError, match="bandwidths is empty"):
        fd.max_certified_bandwidth(frf, d, [])
    with pytest.raises(ValueError, match="bandwidths must be positive"):
        fd.max_certified_bandwidth(frf, d, [1.0, -2.0])
    with pytest.raises(TypeError, match="decoupling must be a Decoupling"):
        fd.max_certified_bandwidth(frf, frf)  # type: ignore[arg-type]


def test_undetermined_when_the_grid_is_too_short(paper) -> None:
    frf, d = paper
    des = fd.design_loops(d, 20.0)
    # cut the grid at 25 Hz: |L| is not small at the top
    short = frf.band(0.1, 25.0)
    ds = fd.apply(short, d.Ty, d.Tu)
    chk = fd.check_loops(short, fd.design_loops(ds, 20.0))
    assert chk.stable is None and "high enough" in chk.reason
    assert chk.verdict in ("undetermined", "certified")
    assert des.K.n_out == 2


@settings(max_examples=12, deadline=None)
@given(st.floats(0.1, 10.0), st.floats(0.1, 10.0), st.booleans())
def test_certificate_is_invariant_to_channel_scaling(a: float, b: float, flip: bool) -> None:
    # scaling (or flipping) a decoupled channel changes its gain, not the loops: the design
    # compensates, and the loop matrix G diag(k), hence rho(E T~), stays the same
    ex = fd.examples.paper_example(n_freq=400)
    d0 = fd.apply(ex.frf, ex.Ty, ex.Tu)
    D = np.diag([a * (-1.0 if flip else 1.0), b])
    d1 = fd.apply(ex.frf, ex.Ty, D @ ex.Tu)
    c0 = fd.check_loops(ex.frf, fd.design_loops(d0, 20.0))
    c1 = fd.check_loops(ex.frf, fd.design_loops(d1, 20.0))
    assert c0.verdict == c1.verdict
    np.testing.assert_allclose(c1.rho_ET, c0.rho_ET, atol=1e-9)
    # the exactly decoupled off-diagonal entries are rounding (1e-14 of the loop's largest
    # entry), which the scaling moves: compare them to eps of the largest entry
    np.testing.assert_allclose(c1.loop.H, c0.loop.H, rtol=1e-8,
                               atol=1e-12 * float(np.abs(c0.loop.H).max()))


def test_low_modulus_margin_warns_with_the_peak_frequency() -> None:
    """A lightly damped mode above the crossover pushes the loop near -1: the modulus
    margin recomputed here from the design's own loop is below 0.5, and the warning names
    the channel, that margin and the frequency of the peak sensitivity; the same plant
    without the mode, at the same crossover, does not warn."""
    f = np.geomspace(0.1, 200.0, 4000)
    s = 2j * np.pi * f

    def plant(zeta: float | None) -> fd.FRF:
        wn = 2 * np.pi * 8.0
        g = 1.0 / (s * (1 + s / 100.0))
        if zeta is not None:
            g = g * wn**2 / (s**2 + 2 * zeta * wn * s + wn**2)
        H = np.zeros((1, 1, f.size), complex)
        H[0, 0] = g
        return fd.FRF(f, H)

    light = fd.apply(plant(0.02), np.eye(1), np.eye(1))
    with pytest.warns(fd.DecouplingWarning, match=r"channel c1: modulus margin 0\.\d+ < 0\.5"):
        des = fd.design_loops(light, 2.0)
    loop = des.loop()[0]
    mm = float(np.min(np.abs(1 + loop)))
    assert mm < 0.5
    assert des.modulus_margin[0] == pytest.approx(mm, rel=1e-12)
    f_peak = f[np.argmin(np.abs(1 + loop))]
    assert f"at {f_peak:.4g} Hz" in des.notes[-1]
    assert abs(np.log(f_peak / 8.0)) < 0.2  # the peak sits at the lightly damped mode
    plain = fd.apply(plant(None), np.eye(1), np.eye(1))
    with warnings.catch_warnings():
        warnings.simplefilter("error", fd.DecouplingWarning)
        calm = fd.design_loops(plain, 2.0)
    assert calm.modulus_margin[0] >= 0.5
    assert not any("modulus margin" in n for n in calm.notes)
