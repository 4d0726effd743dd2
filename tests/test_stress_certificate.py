"""Adversarial checks of the stability certificate against models whose closed loop is known.

Each plant is a state-space model (its closed-loop poles computed exactly, see
tests/_loops_models.py); the claims of ``check_loops`` / ``loops_score`` on its sampled FRF
must never say "certified" for an unstable loop. See
[method, section 8](../docs/method.md#8-loops-and-stability).
"""

from __future__ import annotations

import numpy as np
import pytest
from _loops_models import Model, closed_loop_eigs, controller_ss, eig_stable
from scipy.linalg import block_diag
from scipy.signal import tf2ss

import frfdecouple as fd
from frfdecouple.control import loops_score


def _entries_model(entries: list[list[tuple[list[float], np.ndarray] | None]]) -> Model:
    """A (non-minimal) realisation with one state-space block per entry ``(num, den)``
    (``None``: a zero entry)."""
    no, ni = len(entries), len(entries[0])
    blocks = []
    for i in range(no):
        for j in range(ni):
            e = entries[i][j]
            if e is None:
                continue
            A, B, C, _ = tf2ss(*e)
            blocks.append((i, j, A, B, C))
    A = block_diag(*[b[2] for b in blocks])
    B = np.zeros((A.shape[0], ni))
    C = np.zeros((no, A.shape[0]))
    k = 0
    for i, j, a, b, c in blocks:
        m = a.shape[0]
        B[k:k + m, j] = b[:, 0]
        C[i, k:k + m] = c[0]
        k += m
    return Model(A=A, B=B, C=C)


def _coupling_integrating_below_the_grid(c: float, f0: float) -> Model:
    """``g = 1/(1 + s/wd)^2`` on the diagonal, ``c w0 / (s + w0) / (1 + s/wd)`` off it.

    Below ``f0`` the coupling reaches ``c``: ``det G(0) = 1 - c^2`` is negative for
    ``c > 1`` (Niederlinski), and integral action on both loops is unstable. On a grid that
    starts far above ``f0`` the coupling still integrates (slope -1) at the lowest bin and
    looks small there.
    """
    w0, wd = 2 * np.pi * f0, 2 * np.pi * 50.0
    g = ([1.0], np.polymul([1 / wd, 1.0], [1 / wd, 1.0]))
    h = ([c * w0], np.polymul([1.0, w0], [1 / wd, 1.0]))
    return _entries_model([[g, h], [h, g]])


GRID = np.geomspace(0.1, 1000.0, 2000)


@pytest.mark.parametrize("f0", [0.001, 0.01])
def test_coupling_that_grows_below_the_grid_is_not_certified(f0: float) -> None:
    m = _coupling_integrating_below_the_grid(2.0, f0)
    frf = m.frf(GRID)
    d = fd.apply(frf, np.eye(2), np.eye(2))
    des = fd.design_loops(d, 5.0)
    assert not eig_stable(closed_loop_eigs(m, *controller_ss(des)))  # truly unstable
    chk = fd.check_loops(frf, des)
    assert chk.worst_margin > 0.5  # rho(E T~) < 1 on the grid ...
    assert all(v is True for v in chk.siso_stable)  # ... and each SISO loop is stable
    assert not chk.certified and not chk.certified_abs and not chk.certified_mu
    assert chk.verdict != "certified" and chk.stable is not True
    assert "does not reach low enough for the certificate" in chk.certificate_reason
    assert "rho(E)" in chk.certificate_reason
    s = loops_score(GRID, d.decoupled.H, 5.0)
    assert not s.certified and "low enough" in s.reason


def test_coupling_flat_at_the_lowest_bin_still_certifies() -> None:
    # the same structure with the coupling's corner inside the grid: E is flat at the lowest
    # bin, rho(E(0)) = 0.5 < 1, and the loops are truly stable
    m = _coupling_integrating_below_the_grid(0.5, 1.0)
    frf = m.frf(GRID)
    d = fd.apply(frf, np.eye(2), np.eye(2))
    des = fd.design_loops(d, 5.0)
    assert eig_stable(closed_loop_eigs(m, *controller_ss(des)))
    chk = fd.check_loops(frf, des)
    assert chk.certified and chk.stable is True, chk.summary()
    assert loops_score(GRID, d.decoupled.H, 5.0).certified


def _resonant_diagonal(f_top: float) -> tuple[Model, fd.FRF]:
    """Two identical channels ``1/(1 + s/w1)`` times a mode at 100 Hz (damping 0.001)."""
    w1, wr = 2 * np.pi * 2.0, 2 * np.pi * 100.0
    A, B, C, _ = tf2ss([1.0], np.polymul([1 / w1, 1.0], [1 / wr**2, 2 * 0.001 / wr, 1.0]))
    m = Model(A=block_diag(A, A), B=block_diag(B, B), C=block_diag(C, C))
    return m, m.frf(np.geomspace(0.01, f_top, 1500))


def test_a_grid_that_stops_on_the_flank_of_a_mode_is_not_called_stable() -> None:
    # PI with roll-off on both channels; the mode at 100 Hz (just above the grid's 95 Hz)
    # makes the closed loop unstable, and |L| rises toward the top bin (0.15 there)
    m, frf = _resonant_diagonal(95.0)
    f = frf.freq
    kp, wi, wroll = 2.0, 2 * np.pi * 1.0, 2 * np.pi * 25.0
    s = 2j * np.pi * f
    k = kp * (1 + wi / s) / (1 + s / wroll)
    A, B, C, D = tf2ss(np.polymul([kp], [1.0, wi]), np.polymul([1.0, 0.0], [1 / wroll, 1.0]))
    eigs = closed_loop_eigs(m, block_diag(A, A), block_diag(B, B), block_diag(C, C),
                            block_diag(D, D))
    assert not eig_stable(eigs)
    chk = fd.check_loops(frf, fd.FRF(f, np.eye(2)[:, :, None] * k))
    assert chk.stable is None and not chk.certified, chk.summary()
    assert "rises toward 95 Hz" in chk.reason and "flank of a resonance" in chk.reason
    assert chk.siso_stable == (None, None)


def test_design_on_such_a_grid_claims_nothing_the_model_denies() -> None:
    m, frf = _resonant_diagonal(95.0)
    des = fd.design_loops(fd.apply(frf, np.eye(2), np.eye(2)), 5.0, _quiet=True)
    chk = fd.check_loops(frf, des)
    truth = eig_stable(closed_loop_eigs(m, *controller_ss(des)))
    assert truth or (chk.stable is not True and not chk.certified)


def test_coupling_rising_at_the_top_of_the_grid_withholds_the_certificate() -> None:
    # static decentralised gain 0.5 on 1/(1 + s/w1), coupling with a mode just above the grid:
    # rho(E T~) is 0.26 at the top bin but rises there; the data cannot bound it above
    w1, wr = 2 * np.pi * 2.0, 2 * np.pi * 100.0
    g = ([1.0], np.array([1 / w1, 1.0]))
    h = ([0.05], np.array([1 / wr**2, 2 * 0.001 / wr, 1.0]))
    m = _entries_model([[g, h], [h, g]])
    f = np.geomspace(0.01, 95.0, 2000)
    chk = fd.check_loops(m.frf(f), fd.FRF(f, np.repeat((0.5 * np.eye(2))[:, :, None], f.size,
                                                        axis=2)))
    assert chk.worst_margin > 0.7 and all(v is True for v in chk.siso_stable)
    assert not chk.certified and chk.stable is None
    assert "does not reach high enough for the certificate" in chk.certificate_reason


def test_block_certificate_with_coupling_that_grows_below_the_grid() -> None:
    # channels 1 and 3 (blocks (2, 1): across the blocks) coupled by 2 w0/(s + w0), w0 two
    # decades below the grid; pure integrators on every channel: truly unstable
    w0, wd = 2 * np.pi * 0.001, 2 * np.pi * 50.0
    g = ([1.0], np.polymul([1 / wd, 1.0], [1 / wd, 1.0]))
    h = ([2.0 * w0], np.polymul([1.0, w0], [1 / wd, 1.0]))
    m = _entries_model([[g, None, h], [None, g, None], [h, None, g]])
    frf = m.frf(GRID)
    bd = fd.apply_blocks(frf, np.eye(3), np.eye(3), (2, 1))
    ki = 2 * np.pi * 2.0
    Kd = fd.FRF(GRID, np.eye(3)[:, :, None] * (ki / (2j * np.pi * GRID)))
    A, B, C, D = tf2ss([ki], [1.0, 0.0])
    three = [block_diag(X, X, X) for X in (A, B, C, D)]
    assert not eig_stable(closed_loop_eigs(m, *three))
    chk = fd.check_loops(frf, Kd, decoupling=bd)
    assert chk.rho_block is not None and np.max(chk.rho_block) < 0.1
    assert not chk.certified
    assert "does not reach low enough for the certificate" in chk.certificate_reason
    # the direct count read stable here (its closure at 0 saw det(I + L) in an s^-3
    # asymptote); the block interaction still grows below the grid: undetermined
    assert chk.stable is None
    assert "the block interaction rho([||E_ij||])" in (chk.reason or "")


def test_the_direct_count_is_undetermined_where_the_interaction_grows_below_the_grid() -> None:
    """The plant of the first test under pure integral action: det G(0) < 0, unstable by
    Niederlinski's test, while det(I + L) sits in an s^-2 asymptote over the lowest octave;
    the count closed there read 0 encirclements, stable."""
    m = _coupling_integrating_below_the_grid(2.0, 0.001)
    frf = m.frf(GRID)
    ki = 2 * np.pi * 2.0
    K = fd.FRF(GRID, np.eye(2)[:, :, None] * (ki / (2j * np.pi * GRID)))
    A, B, C, D = tf2ss([ki], [1.0, 0.0])
    assert not eig_stable(closed_loop_eigs(m, *[block_diag(X, X) for X in (A, B, C, D)]))
    chk = fd.check_loops(frf, K)
    assert chk.stable is None and not chk.certified, chk.summary()
    assert "does not reach low enough for the closure at 0" in (chk.reason or "")
    # with the coupling's corner inside the grid, E is flat at the lowest bin: a verdict
    flat = _coupling_integrating_below_the_grid(0.5, 1.0)
    ok = fd.check_loops(flat.frf(GRID), K)
    truth = eig_stable(closed_loop_eigs(flat, *[block_diag(X, X) for X in (A, B, C, D)]))
    assert ok.stable is truth, ok.summary()


# -- the array core's boundary ------------------------------------------------------------
_F = np.geomspace(0.1, 100.0, 50)
_G = np.array([[1.0, 0.1], [0.1, 1.0]])[:, :, None] / (1 + 1j * _F / 5.0)[None, None, :]


@pytest.mark.parametrize(("call", "exc", "match"), [
    (lambda: loops_score(_F, _G, 0.0), ValueError, "bandwidth must be > 0"),
    (lambda: loops_score(_F, _G, float("nan")), ValueError, "bandwidth must be finite"),
    (lambda: loops_score(_F, _G, 1 + 1j), TypeError, "bandwidth must be a real number"),
    (lambda: loops_score(_F[:10], _G, 1.0), ValueError, "G must have one matrix per frequency"),
    (lambda: loops_score(_F[::-1], _G, 1.0), ValueError, "freq must be finite, positive"),
    (lambda: loops_score(_F[:2], _G[:, :, :2], 1.0), ValueError, "at least 3 frequencies"),
    (lambda: loops_score(_F, _G[:1], 1.0), ValueError, r"G must be a square plant"),
    (lambda: loops_score(_F, _G, 1.0, trusted=np.ones(3, bool)), ValueError,
     "trusted must be a boolean mask"),
    (lambda: loops_score(_F, _G, 1.0, trusted=np.arange(50) < 2), ValueError,
     "at least 3 frequencies, got 2"),
    (lambda: loops_score(_F, _G * np.nan, 1.0), ValueError, "G contains 200 non-finite"),
    (lambda: fd.control.certificate_radius(_G[:, :, 0], np.ones(2)), ValueError,
     r"G must be a square plant of shape \(r, r, n_freq\)"),
    (lambda: fd.control.certificate_radius(_G, np.ones((3, 50))), ValueError,
     r"k must have shape \(r, n_freq\) = \(2, 50\)"),
    (lambda: fd.control.mu_upper_bound(np.ones((2, 2))), ValueError, "E must be a stack"),
    (lambda: fd.control.mu_upper_bound(np.full((3, 2, 2), np.nan)), ValueError,
     "E contains 12 non-finite"),
])
def test_the_array_core_names_its_bad_input(call, exc, match) -> None:
    with pytest.raises(exc, match=match):
        call()


def test_scan_bandwidths_of_booleans_or_a_matrix_are_refused() -> None:
    ex = fd.examples.paper_example(n_freq=200)
    d = fd.apply(ex.frf, ex.Ty, ex.Tu)
    with pytest.raises(TypeError, match="bandwidths must be frequencies"):
        fd.max_certified_bandwidth(ex.frf, d, [True])
    with pytest.raises(ValueError, match=r"one sequence of frequencies \(Hz\), got shape \(2, 2\)"):
        fd.max_certified_bandwidth(ex.frf, d, [[1.0, 2.0], [3.0, 4.0]])


def test_an_overflowing_loop_scores_inf_without_a_runtime_warning() -> None:
    import warnings

    k = np.full((2, 50), 1e308 + 0j)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        rho = fd.control.certificate_radius(_G * 1e10, k)
    assert np.all(np.isinf(rho))


# -- grids too coarse for a lightly damped mode -------------------------------------------
def _mode_plant(fr: float, zeta: float, f1: float, Ty: np.ndarray, Tu: np.ndarray) -> Model:
    """``Ty diag(g, g) Tu``, ``g = 1/(1 + s/w1)`` times a mode at ``fr`` (the same in both)."""
    w1, wr = 2 * np.pi * f1, 2 * np.pi * fr
    A, B, C, _ = tf2ss([1.0], np.polymul([1 / w1, 1.0], [1 / wr**2, 2 * zeta / wr, 1.0]))
    return Model(A=block_diag(A, A), B=block_diag(B, B) @ Tu, C=Ty @ block_diag(C, C))


_TY = np.array([[1.0, 0.12], [-0.08, 1.0]])
_TU = np.array([[1.0, -0.1], [0.15, 1.0]])


@pytest.mark.parametrize(("fr", "zeta", "bw", "f_lo", "f_hi"), [
    # a mode shared by both channels below the crossover, between two of 60 bins: each
    # 1 + l_i turns by -180 deg there, det(I + L) by -360 deg, a wrapped step of 14 deg
    (3.1688, 0.0045, 7.95, 0.0288, 250.0),
    # a mode above the crossover between two bins where |l| is 0.37 and 0.10: the phase of l
    # flips by 180 deg, 1 + l at the bins moves by 15 deg, the loop goes round -1 unseen
    (37.97, 0.00078, 4.63, 0.068, 1972.0),
])
def test_a_mode_between_two_bins_is_not_called_stable(fr, zeta, bw, f_lo, f_hi) -> None:
    m = _mode_plant(fr, zeta, 1.0, _TY, _TU)
    f = np.geomspace(f_lo, f_hi, 60)
    frf = m.frf(f)
    d = fd.apply(frf, np.eye(2), np.eye(2))
    des = fd.design_loops(d, bw, _quiet=True)
    truth = eig_stable(closed_loop_eigs(m, *controller_ss(des)))
    chk = fd.check_loops(frf, des)
    assert truth or (chk.stable is not True and not chk.certified), chk.summary()
    # the same controllers on a grid fine enough to see the mode: the model's verdict
    ff = np.geomspace(f_lo, f_hi, 100_000)
    Kd = np.zeros((2, 2, ff.size), complex)
    for i, c in enumerate(des.controllers):
        Kd[i, i] = c.response(ff) if c.feasible else 0.0
    dense = fd.check_loops(m.frf(ff), fd.FRF(ff, Kd))
    assert dense.stable is truth


def test_the_grid_too_coarse_for_a_shared_mode_is_named() -> None:
    # static gain on both channels: below the mode |L| > 1; the count of det(I + L) alone
    # sees a small step across the shared mode (two half-turns make a whole one)
    m = _mode_plant(3.1688, 0.0045, 1.0, np.eye(2), np.eye(2))
    f = np.geomspace(0.0288, 250.0, 60)
    K = fd.FRF(f, np.repeat((20.0 * np.eye(2))[:, :, None], f.size, axis=2))
    chk = fd.check_loops(m.frf(f), K)
    eigs = closed_loop_eigs(m, np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((2, 0)),
                            20.0 * np.eye(2))
    assert chk.stable is not True or eig_stable(eigs), chk.summary()
    assert chk.stable is None and "too coarse" in chk.reason


def test_the_scan_reports_progress_once_per_bandwidth_and_changes_nothing() -> None:
    ex = fd.examples.paper_example(n_freq=300)
    d = fd.apply(ex.frf, ex.Ty, ex.Tu)
    seen: list[tuple[int, int, str]] = []
    bws = [30.0, 10.0, 20.0]  # sorted by the scan
    scan = fd.max_certified_bandwidth(ex.frf, d, bws,
                                      progress=lambda k, n, name: seen.append((k, n, name)))
    assert seen == [(1, 3, "10 Hz"), (2, 3, "20 Hz"), (3, 3, "30 Hz")]
    plain = fd.max_certified_bandwidth(ex.frf, d, bws)
    assert scan.certified.tolist() == plain.certified.tolist()
    np.testing.assert_array_equal(scan.worst_margin, plain.worst_margin)
    with pytest.raises(TypeError, match=r"^progress must be a callable progress\(done, total, "
                                        r"name\) or None, got int$"):
        fd.max_certified_bandwidth(ex.frf, d, bws, progress=3)  # type: ignore[arg-type]
