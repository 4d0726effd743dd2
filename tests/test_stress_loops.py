"""Stress tests of the loops / control API on odd but legal inputs (session stress-loops).

Each test pins a defect found by adversarial inputs: a crash or a misleading error from an
internal, a numpy RuntimeWarning leaking to the user, a result that depends on the units, or
a file that is not strict JSON. See [method, section 8](../docs/method.md#8-loops-and-stability).
"""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest

import frfdecouple as fd
from frfdecouple.cli import main
from frfdecouple.control import design_channels, mu_upper_bound, spectral_radius

F = np.geomspace(0.1, 100.0, 400)


def _g(f: np.ndarray) -> np.ndarray:
    s = 2j * np.pi * f
    return 1.0 / (1 + s / (2 * np.pi * 5.0)) ** 2


def _plant(f: np.ndarray = F, scale: float = 1.0) -> np.ndarray:
    return (np.eye(2) + 0.1 * (1 - np.eye(2)))[:, :, None] * _g(f) * scale


@pytest.fixture(autouse=True)
def _runtime_warnings_are_errors():
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        warnings.simplefilter("ignore", fd.DecouplingWarning)  # modulus-margin notes
        yield


# -- design_loops ------------------------------------------------------------------------
def test_a_zero_decoupled_channel_is_refused_not_an_internal_error() -> None:
    # a disconnected sensor: the channel's gain for |g k| = 1 is infinite. It raised
    # "H contains 4 non-finite value(s)" from the controller FRF, with overflow warnings
    H = _plant()
    H[1] = 0.0
    frf = fd.FRF(F, H)
    des = fd.design_loops(fd.apply(frf, np.eye(2), np.eye(2)), 2.0)
    assert des.feasible.tolist() == [True, False]
    c2 = des.controllers[1]
    assert c2.gain == 0.0 and c2.reason is not None
    assert "|g_22| at fc = 2 Hz is 0" in c2.reason and "overflow" in c2.reason
    assert np.all(np.isfinite(des.K.H)) and np.all(des.diagonal[1] == 0)
    chk = fd.check_loops(frf, des)
    assert not chk.certified and chk.siso_stable[1] is None


@pytest.mark.parametrize("scale", [1e-310, 5e-324])
def test_units_below_the_normal_range_refuse_the_crossover(scale: float) -> None:
    frf = fd.FRF(F, _plant(scale=scale))
    des = fd.design_loops(fd.apply(frf, np.eye(2), np.eye(2)), 2.0)
    assert not des.feasible.any()
    assert all("overflow on the grid" in (c.reason or "") for c in des.controllers)


def test_units_down_to_1e_300_still_design_the_same_loops() -> None:
    ref = fd.design_loops(fd.apply(fd.FRF(F, _plant()), np.eye(2), np.eye(2)), 2.0)
    tiny = fd.design_loops(fd.apply(fd.FRF(F, _plant(scale=1e-300)), np.eye(2), np.eye(2)), 2.0)
    assert tiny.feasible.all()
    np.testing.assert_allclose(tiny.loop(), ref.loop(), rtol=1e-10)


def test_a_controller_that_overflows_for_the_raw_plant_is_a_value_error() -> None:
    # ill-conditioned transforms (entries 1e10) times loops of gain 1e290: K is beyond 1e308
    Ty = np.array([[1.0, 1.0], [1.0, 1.0 + 1e-10]])
    Tu = Ty.T
    H = np.einsum("ik,kf,kj->ijf", Ty, np.stack([_g(F), 2 * _g(F)]) * 1e-295, Tu)
    d = fd.apply(fd.FRF(F, H), Ty, Tu)
    with pytest.raises(ValueError, match=r"pinv\(Tu\) diag\(k_i\) pinv\(Ty\), overflows.*"
                                         r"rescale the data"):
        fd.design_loops(d, 2.0)


# -- digital designs ------------------------------------------------------------------------
@pytest.fixture(scope="module")
def dec() -> fd.Decoupling:
    return fd.apply(fd.FRF(F, _plant()), np.eye(2), np.eye(2))


def test_fast_sampling_notes_that_num_z_den_z_lose_the_response(dec) -> None:
    # fc Ts = 2e-5: the expanded z polynomials miss k(fc) by 5 % (to rounding); it was silent
    des = fd.design_loops(dec, 2.0, sample_time=1e-5)
    c = des.controllers[0]
    z = np.exp(2j * np.pi * 2.0 * 1e-5)
    err = abs(np.polyval(c.num_z, z) / np.polyval(c.den_z, z) - c.response([2.0])[0]) / abs(
        c.response([2.0])[0])
    assert err > 1e-4
    assert any(n.startswith("num_z/den_z reproduce k at fc = 2 Hz only to a relative error")
               for n in c.notes)
    # the design itself (on the Tustin response) is the same as a moderate sampling's
    assert des.feasible.all() and fd.check_loops(dec.frf, des).certified


def test_ordinary_sampling_has_no_such_note(dec) -> None:
    des = fd.design_loops(dec, 2.0, sample_time=1e-3)
    assert not any("num_z/den_z" in n for c in des.controllers for n in c.notes)


@pytest.mark.parametrize("ts", [1e-200, 5e-324])
def test_sample_times_decades_below_1_over_fc_warn_nothing_and_keep_the_design(dec, ts) -> None:
    # bilinear_zpk overflowed ("overflow encountered in reduce") and, for a subnormal
    # sample_time, the Tustin map itself gave NaN (inf * 0)
    des = fd.design_loops(dec, 2.0, sample_time=ts)
    assert des.feasible.all()
    assert np.all(np.isfinite(des.diagonal))
    assert any(n.startswith("num_z/den_z over- or underflow") for n in
               des.controllers[0].notes)
    ref = fd.design_loops(dec, 2.0)
    np.testing.assert_allclose(des.diagonal, ref.diagonal, rtol=1e-9)


def test_cli_controllers_json_is_strict_json_for_a_tiny_sample_time(tmp_path, capsys) -> None:
    ex = fd.examples.paper_example(n_freq=300)
    fd.save(ex.frf, tmp_path / "plant.npz")
    fd.apply(ex.frf, ex.Ty, ex.Tu).save(tmp_path / "result.json")
    argv = ["loops", str(tmp_path / "plant.npz"), "--result", str(tmp_path / "result.json"),
            "--bandwidth", "20", "--sample-time", "1e-200", "--controllers",
            str(tmp_path / "ctrl"), "--json", str(tmp_path / "rep.json")]
    assert main(argv) == 0
    capsys.readouterr()

    def refuse(name: str) -> None:
        raise ValueError(f"not strict JSON: {name}")

    ctrl = json.loads((tmp_path / "ctrl.json").read_text(), parse_constant=refuse)
    # NaN coefficients are written as null (the lead-free structures' are finite zeros)
    assert any(c["num_z"] is None for c in ctrl["channels"])
    json.loads((tmp_path / "rep.json").read_text(), parse_constant=refuse)


# -- check_loops -----------------------------------------------------------------------------
def test_a_loop_through_minus_one_at_a_bin_is_not_a_linalg_error() -> None:
    # k = -1/g on each output: 1 + l_jj = 0 on the grid, E T~ infinite there. It raised
    # numpy's LinAlgError "Array must not contain infs or NaNs"
    frf = fd.FRF(F, _plant())
    K = fd.FRF(F, -np.eye(2)[:, :, None] / _g(F))
    chk = fd.check_loops(frf, K)
    assert not chk.certified and np.isinf(chk.rho_ET).sum() > 10
    assert chk.worst_margin == -np.inf and np.all(np.isinf(chk.rho_abs) == np.isinf(chk.rho_ET))


def test_a_loop_whose_determinant_overflows_is_undetermined_without_warnings() -> None:
    frf = fd.FRF(F, _plant())
    chk = fd.check_loops(frf, fd.FRF(F, 1e300 * np.ones((2, 2, F.size))))
    assert chk.stable is None and chk.reason is not None


def test_a_loop_that_overflows_is_a_value_error() -> None:
    frf = fd.FRF(F, _plant(scale=1e200))
    with pytest.raises(ValueError, match=r"the loop H K overflows .*rescale"):
        fd.check_loops(frf, fd.FRF(F, 1e200 * np.ones((2, 2, F.size))))


def test_a_singular_block_loop_is_not_a_linalg_error() -> None:
    # I + Lam_22 exactly singular at one bin: np.linalg.inv raised "Singular matrix"
    from frfdecouple.decoupling._blocks import apply_blocks

    H = np.zeros((3, 3, F.size), complex)
    H[:2, :2] = _plant()
    H[2, 2] = 0.5
    frf = fd.FRF(F, H)
    bd = apply_blocks(frf, np.eye(3), np.eye(3), (2, 1))
    Kd = np.zeros((3, 3, F.size), complex)
    Kd[:2, :2] = 0.1 * np.eye(2)[:, :, None]
    Kd[2, 2] = 0.1
    Kd[2, 2, 200] = -2.0  # 1 + 0.5 * (-2) = 0
    chk = fd.check_loops(frf, fd.FRF(F, Kd), decoupling=bd)
    assert not chk.certified and chk.siso_stable[1] is None
    assert chk.rho_block is not None and chk.rho_block[200] == np.inf


# -- the mu bound ------------------------------------------------------------------------------
@pytest.mark.parametrize("E", [
    np.array([[0, 0], [-1.1e-16 - 5.1e-17j, 0]]),
    np.array([[0, 1.6e-12 + 1.9e-11j], [1.4e-17 + 2.9e-17j, 0]]),
    np.array([[0, 0.5, 0.3], [0, 0, 0.2], [1e-18, 0, 0]]),
])
def test_mu_bound_of_a_nearly_triangular_E_warns_nothing(E: np.ndarray) -> None:
    # the descent on log d heads for an infinite scaling: exp overflowed, inf * 0 gave NaN
    E = E[None].astype(complex)
    mu = mu_upper_bound(E)
    assert np.all(np.isfinite(mu))
    assert spectral_radius(E)[0] * (1 - 1e-9) <= mu[0] <= spectral_radius(np.abs(E))[0] * (
        1 + 1e-12)


# -- the scan --------------------------------------------------------------------------------
def test_the_default_scan_on_a_narrow_grid_is_refused() -> None:
    # 10 f_min > f_max / 5: the default scan ran downward (10 -> 2 Hz), against its
    # "increasing" contract and the meaning of highest_certified
    f = np.geomspace(1.0, 10.0, 300)
    frf = fd.FRF(f, _plant(f))
    d = fd.apply(frf, np.eye(2), np.eye(2))
    with pytest.raises(ValueError, match=r"bandwidths=None .* empty range on this grid "
                                         r"\(1-10 Hz: it needs a ratio above 50\)"):
        fd.max_certified_bandwidth(frf, d)
    scan = fd.max_certified_bandwidth(frf, d, [2.0, 1.5])
    assert scan.bandwidths.tolist() == [1.5, 2.0]


# -- plot --------------------------------------------------------------------------------------
def test_plot_loops_of_an_open_design_with_an_unbounded_bin_warns_nothing() -> None:
    pytest.importorskip("matplotlib")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    H = _plant()
    H[:, :, 100] = 0.0  # E unbounded there, t~ = 0: t_max * mu_E was inf * 0
    frf = fd.FRF(F, H)
    des = fd.design_loops(fd.apply(frf, np.eye(2), np.eye(2)), 2.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        p = fd.plot_loops(fd.check_loops(frf, des), des)
        plt.close(p.figure)
        zero = fd.FRF(F, np.zeros((2, 2, F.size)))  # every loop open: nothing on log axes
        dz = fd.design_loops(fd.apply(zero, np.eye(2), np.eye(2)), 2.0, _quiet=True)
        p = fd.plot_loops(fd.check_loops(zero, dz), dz)
        plt.close(p.figure)


# -- coupling_experiment -------------------------------------------------------------------
@pytest.mark.parametrize("unit", [1e-200, 1e-150, 1e150, 1e200])
def test_coupling_experiment_in_any_units(unit: float) -> None:
    # |S|^2 underflowed in the alignment: scale 0 and rel_diff 1 in units of 1e-200; it
    # overflowed (with warnings) in units of 1e200
    f = np.linspace(1.0, 100.0, 200)
    s = 2j * np.pi * f
    g = np.stack([1 / (s**2 + 5 * s + 4e3), 1 / (s**2 + 40 * s + 2e5)])
    H = np.einsum("kf,kl->klf", g, np.eye(2))
    H[0, 1] = 0.1 / (s**2 + 10 * s + 1e5)  # other dynamics: the recovery is not exact
    H[1, 0] = 0.1 / (s**2 + 3 * s + 5e4)
    ref = fd.coupling_experiment(fd.FRF(f, H))
    assert np.all(ref.rel_diff > 1e-5)
    e = fd.coupling_experiment(fd.FRF(f, H * unit))
    assert e.permutation == ref.permutation == (0, 1)
    # (decouple itself moves in the 5th digit between units)
    np.testing.assert_allclose(e.rel_diff, ref.rel_diff, rtol=1e-3)
    np.testing.assert_allclose(e.scale, ref.scale, rtol=1e-4)  # G and H in the same units
    eL = fd.coupling_experiment(fd.FRF(f, H), L=unit * np.eye(2))
    assert eL.permutation == (0, 1)
    np.testing.assert_allclose(eL.scale * unit, ref.scale, rtol=1e-2)  # (it was 0)


def test_design_channels_on_a_zero_channel() -> None:
    g = np.stack([_g(F), np.zeros(F.size)])
    d = design_channels(F, g, np.array([2.0, 2.0]))
    assert d.controllers[0].feasible and not d.controllers[1].feasible
    assert np.all(np.isfinite(d.k)) and np.all(d.k[1] == 0)


# -- wrong verdicts ------------------------------------------------------------------------
def test_a_negative_integral_gain_is_not_closed_as_a_small_loop_below_the_grid() -> None:
    """A stable plant with two light resonances between the integrator corner and fc: the
    phase at fc (+73 deg) gives a negative gain, so the loop is -K/s toward DC and the
    closed loop has a real pole at +0.33 rad/s, below the grid (0.154 Hz). |l| at the
    lowest bin was below 0.9 and not rising, so the count closed it as a small loop and
    check_loops said 'certified'; the integrator makes |l| grow without bound there."""
    from _loops_models import Model, channel_ss, closed_loop_eigs, controller_ss, eig_stable

    num = [212.5531087]
    den = [1.0, 3.10183187, 31.87773379, 59.45261406, 212.5531087]
    A, B, C, _ = channel_ss(np.array(num), np.array(den))
    model = Model(A=A, B=B, C=C)
    f = np.geomspace(0.1536231925953016, 215.42461618047855, 3000)
    frf = model.frf(f)
    des = fd.design_loops(fd.apply(frf, np.eye(1), np.eye(1)), 0.7782127801031189,
                          phase_margin=63.93454423738268)
    c = des.controllers[0]
    assert c.gain < 0 and c.has_integrator
    assert not eig_stable(closed_loop_eigs(model, *controller_ss(des)))
    chk = fd.check_loops(frf, des)
    assert not chk.certified and chk.stable is not True
    assert chk.siso_stable == (None,)
    assert "integrator rules out closing it as a small loop" in (chk.reason or "")


def test_a_count_above_the_stated_rhp_poles_is_undetermined_not_unstable() -> None:
    # 1/(s - 2 pi) under k = 20: stable, and det(I + L) encircles the origin once. With the
    # plant stated stable that count is impossible; it was 'unstable' with "-1 closed-loop
    # pole(s) in the right half plane"
    f = np.geomspace(0.01, 1000.0, 2000)
    s = 2j * np.pi * f
    H = fd.FRF(f, (1 / (s - 2 * np.pi))[None, None, :])
    K = fd.FRF(f, 20.0 * np.ones((1, 1, f.size)))
    chk = fd.check_loops(H, K)
    assert chk.winding == 1 and chk.stable is None and chk.verdict == "undetermined"
    assert chk.reason is not None and "more than the 0 open-loop RHP pole(s) stated" in chk.reason
    assert chk.siso_stable == (None,) and not chk.certified
    assert fd.check_loops(H, K, open_loop_rhp_poles=1).stable is True
    two = fd.check_loops(H, K, open_loop_rhp_poles=2)
    assert two.stable is False and "1 closed-loop pole(s) in the right half plane" in two.reason


def test_an_open_channel_on_an_integrating_plant_is_not_called_stable() -> None:
    # c2's crossover is refused (outside the grid): its loop is open and its plant's pole
    # at s = 0 stays in the closed loop (K = 0 there: a cancellation the count cannot
    # see). check_loops said stable = True
    s = 2j * np.pi * F
    H = np.zeros((2, 2, F.size), complex)
    H[0, 0] = _g(F)
    H[1, 1] = 1 / s
    frf = fd.FRF(F, H)
    des = fd.design_loops(fd.apply(frf, np.eye(2), np.eye(2)), [2.0, 1e4])
    assert des.feasible.tolist() == [True, False]
    chk = fd.check_loops(frf, des)
    assert chk.winding == 0 and chk.stable is None and chk.verdict == "undetermined"
    assert "the loops of c2 (slope -1.00) are open" in (chk.reason or "")
    # with both loops closed the same plant is judged (and is) stable
    both = fd.check_loops(frf, fd.design_loops(fd.apply(frf, np.eye(2), np.eye(2)), 2.0))
    assert both.stable is True


def test_a_digital_design_on_a_grid_in_units_of_1e200_hz_warns_nothing() -> None:
    # the corners' products underflow the leading coefficient of den: 'divide by zero
    # encountered in scalar divide' in the Tustin gain
    u = 1e200
    frf = fd.FRF(F * u, _plant())
    des = fd.design_loops(fd.apply(frf, np.eye(2), np.eye(2)), 2.0 * u, sample_time=1e-3 / u)
    assert des.feasible.all() and fd.check_loops(frf, des).stable is True
    assert any(n.startswith("num_z/den_z over- or underflow") for n in des.controllers[0].notes)


def test_plot_loops_with_a_design_of_another_size_is_a_value_error() -> None:
    # it raised IndexError (index 2 is out of bounds) from the crossover annotations
    pytest.importorskip("matplotlib")
    import matplotlib

    matplotlib.use("Agg")
    H3 = (np.eye(3) + 0.1 * (1 - np.eye(3)))[:, :, None] * _g(F)
    frf3 = fd.FRF(F, H3)
    chk3 = fd.check_loops(frf3, fd.design_loops(fd.apply(frf3, np.eye(3), np.eye(3)), 2.0))
    des2 = fd.design_loops(fd.apply(fd.FRF(F, _plant()), np.eye(2), np.eye(2)), 2.0)
    with pytest.raises(ValueError, match="design has 2 channels but the check's loop has 3"):
        fd.plot_loops(chk3, des2)


def test_a_small_loop_still_rising_toward_dc_is_not_in_its_asymptote() -> None:
    """An integrating plant 25/(s (s + 3.4)) under a small negative static gain: L is
    -K/s toward DC (a closed-loop pole at +0.037 rad/s) but only 0.2 at the lowest bin
    (0.029 Hz), so |det(I + L)| is flat there and passed as the s^0 asymptote; the count
    missed the encirclement below the grid and check_loops said 'certified'."""
    from _loops_models import Model, channel_ss, closed_loop_eigs, eig_stable

    A, B, C, _ = channel_ss(np.array([25.0514253]), np.array([1.0, 3.40753321, 0.0]))
    model = Model(A=A, B=B, C=C)
    f = np.geomspace(0.028959834821187625, 207.37393281333414, 1000)
    k = -0.00508754
    assert not eig_stable(closed_loop_eigs(model, np.zeros((0, 0)), np.zeros((0, 1)),
                                           np.zeros((1, 0)), np.array([[k]])))
    chk = fd.check_loops(model.frf(f), fd.FRF(f, np.full((1, 1, f.size), k)))
    assert chk.stable is None and not chk.certified
    assert "the loop grows toward DC" in (chk.reason or "")
    # the same plant under a positive gain: stable, and judged so
    ok = fd.check_loops(model.frf(f), fd.FRF(f, np.full((1, 1, f.size), 0.5)))
    assert ok.stable is True


def test_a_channel_that_reads_no_sensor_with_coherence_is_refused_not_a_reduction_error() -> None:
    # Ty with a zero column: pinv(Ty) has a zero row, and the channel's coherence was the
    # minimum over no sensor ("zero-size array to reduction operation minimum")
    frf = fd.FRF(F, _plant(), coherence=np.full((2, F.size), 0.95))
    d = fd.apply(frf, np.array([[1.0, 0.0], [0.0, 0.0]]), np.eye(2))
    des = fd.design_loops(d, 2.0)
    assert des.feasible.tolist() == [True, False]
    assert "overflow on the grid" in (des.controllers[1].reason or "")
