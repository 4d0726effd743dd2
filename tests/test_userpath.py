"""The user path's fast internals: batched products, the trusted FRF, progress callbacks, bars.

Reference values: the three-operand ``np.einsum`` contractions and ``np.linalg.lstsq`` the
batched products replace (to rounding), and the FRF constructor's checks.
"""

from __future__ import annotations

import numpy as np
import pytest

import frfdecouple as fd
from frfdecouple.cli import main
from frfdecouple.data import FRF
from frfdecouple.decoupling._result import (
    reconstruct_stack,
    siso_least_squares,
    transform_stack,
)
from frfdecouple.examples import planted_system


@pytest.fixture(scope="module")
def plant() -> fd.examples.PlantedSystem:
    return planted_system(4, 3, 150, rank=3, noise=1e-3, cond=5.0, seed=4)


# -- batched products ----------------------------------------------------------------------
@pytest.mark.parametrize("b", [5, 3])  # b == n_in: each row written over in place
def test_transform_stack_is_the_three_operand_contraction(plant, b):
    rng = np.random.default_rng(0)
    L, R = rng.standard_normal((2, 4)), rng.standard_normal((3, b))
    H = np.asarray(plant.frf.H)
    want = np.einsum("mi,ijf,jn->mnf", L, H, R, optimize=True)
    got = transform_stack(L, H, R)
    assert got.shape == (2, b, 150) and got.dtype == np.complex128 and got.flags.c_contiguous
    np.testing.assert_allclose(got, want, rtol=1e-13, atol=1e-14 * np.abs(want).max())
    # non-contiguous input (a band taken by a mask) gives the same
    mask = plant.frf.freq > 10.0
    np.testing.assert_allclose(transform_stack(L, H[:, :, mask], R), want[:, :, mask],
                               rtol=1e-13, atol=1e-14 * np.abs(want).max())


def test_reconstruction_and_siso_least_squares(plant):
    H = np.asarray(plant.frf.H)
    s = siso_least_squares(H, plant.Ty, plant.Tu)
    M = np.einsum("im,mj->ijm", plant.Ty, plant.Tu).reshape(-1, 3)
    ref, *_ = np.linalg.lstsq(M, H.reshape(12, -1), rcond=None)
    np.testing.assert_allclose(s, ref, rtol=1e-10, atol=1e-12 * np.abs(ref).max())
    # noise 1e-3: the planted channels are recovered to the noise level
    assert np.max(np.abs(s - plant.siso)) < 1e-2 * np.max(np.abs(plant.siso))
    rec = reconstruct_stack(plant.Ty, plant.siso, plant.Tu)
    np.testing.assert_allclose(rec, np.einsum("im,mf,mj->ijf", plant.Ty, plant.siso, plant.Tu),
                               rtol=1e-13, atol=1e-15)


def test_decoupled_plant_is_pinv_ty_h_pinv_tu(plant):
    d = fd.decouple(plant.frf)
    want = np.einsum("mi,ijf,jn->mnf", np.linalg.pinv(d.Ty), plant.frf.H, np.linalg.pinv(d.Tu),
                     optimize=True)
    np.testing.assert_allclose(d.decoupled.H, want, rtol=1e-12, atol=1e-13 * np.abs(want).max())
    assert not d.decoupled.H.flags.writeable
    np.testing.assert_allclose(d.reconstruct(), np.einsum("im,mf,mj->ijf", d.Ty, d.siso, d.Tu),
                               rtol=1e-13, atol=1e-15)


# -- the trusted FRF -----------------------------------------------------------------------
def test_select_of_checked_data_equals_the_checked_constructor(plant):
    frf = plant.frf
    mask = (frf.freq > 5.0) & (frf.freq < 200.0)
    for index in (mask, np.flatnonzero(mask)):
        sub = frf.select(index)
        ref = FRF(frf.freq[mask], frf.H[:, :, mask], inputs=frf.inputs, outputs=frf.outputs)
        assert sub == ref
        assert not sub.H.flags.writeable and not sub.freq.flags.writeable
        with pytest.raises(AttributeError, match="FRF is immutable"):
            sub.extra = 1  # type: ignore[attr-defined]


@pytest.mark.parametrize("index,exc,match", [
    (np.array([3, 1]), ValueError, "freq must be strictly increasing"),
    (np.array([2, 2]), ValueError, "duplicate frequencies"),
    (np.zeros(150, dtype=bool), ValueError, "freq is empty"),
])
def test_select_still_checks_what_is_not_a_sorted_subset(plant, index, exc, match):
    with pytest.raises(exc, match=match):
        plant.frf.select(index)


# -- progress callbacks --------------------------------------------------------------------
def test_robust_decouple_without_band_is_the_whole_grid_and_reports_progress(plant):
    frf = planted_system(3, 3, 80, noise=1e-3, seed=2).frf
    seen: list[tuple[int, int, str]] = []
    res = fd.robust_decouple(frf, restarts=1, progress=lambda d, t, n: seen.append((d, t, n)))
    full = fd.robust_decouple(frf, band=None, restarts=1)
    assert res.band is None and res.chosen == full.chosen
    assert res.chosen_candidate.median == full.chosen_candidate.median
    assert [s[0] for s in seen] == list(range(1, len(res.candidates) + 1))
    assert [s[2] for s in seen] == [c.name for c in res.candidates]
    assert all(t >= d for d, t, _ in seen) and seen[-1][0] == seen[-1][1]


def test_robust_decouple_refuses_a_progress_that_is_not_callable(plant):
    with pytest.raises(TypeError, match=r"progress must be a callable progress\(done, total, "
                                        r"name\) or None, got int"):
        fd.robust_decouple(plant.frf, progress=3)  # type: ignore[arg-type]


def test_estimate_frf_reports_segments_done():
    rng = np.random.default_rng(1)
    u = rng.standard_normal((20_000, 2))
    y = u @ np.array([[1.0, 0.2], [0.1, 1.0]]) + 1e-3 * rng.standard_normal((20_000, 2))
    seen: list[tuple[int, int]] = []
    est = fd.estimate_frf((u, y), 1000.0, nperseg=256, progress=lambda d, t: seen.append((d, t)))
    ref = fd.estimate_frf((u, y), 1000.0, nperseg=256)
    assert est == ref  # progress changes nothing
    total = 1 + (20_000 - 256) // 128
    assert seen and seen[-1] == (total, total)
    assert all(b[0] > a[0] for a, b in zip(seen, seen[1:], strict=False))
    with pytest.raises(TypeError, match=r"progress must be a callable progress\(done, total\)"):
        fd.estimate_frf((u, y), 1000.0, nperseg=256, progress="yes")  # type: ignore[arg-type]


# -- the command line's bar ----------------------------------------------------------------
@pytest.fixture(scope="module")
def npz(tmp_path_factory: pytest.TempPathFactory):
    path = tmp_path_factory.mktemp("bar") / "plant.npz"
    fd.save(planted_system(3, 3, 60, noise=1e-3, seed=3).frf, path)
    return path


def test_cli_bar_silent_when_piped_drawn_with_v(npz, capsys):
    assert main(["decouple", str(npz)]) == 0
    quiet = capsys.readouterr()
    assert "robust search:" not in quiet.err and "candidate/s" not in quiet.err
    assert main(["-v", "decouple", str(npz)]) == 0
    loud = capsys.readouterr()
    assert "robust search:" in loud.err  # tqdm's description, with counts and times
    # the result on stdout either way (the bar never goes there)
    assert "Decoupling (robust)" in quiet.out and "Decoupling (robust)" in loud.out
    assert "robust search:" not in loud.out


def test_equilibration_of_a_large_plant_stays_finite():
    # 64 x 64: the log-model's null direction has a rounding singular value of about
    # 2e-15 of the largest, which numpy's default pinv cut-off kept (exp overflow, NaN)
    from frfdecouple.preprocessing import equilibrate

    H = np.asarray(planted_system(64, 64, 4, noise=1e-3, cond=3.0, seed=0).frf.H)
    d_out, d_in = equilibrate(H)
    assert np.all(np.isfinite(d_out)) and np.all(d_out > 0) and np.all(d_in > 0)
    M = np.sqrt(np.mean(np.abs(H * (d_out[:, None] * d_in[None, :])[:, :, None]) ** 2, axis=2))
    # balanced: the log-RMS magnitudes have zero row and column means
    np.testing.assert_allclose(np.log(M).mean(axis=1), 0.0, atol=1e-10)
    np.testing.assert_allclose(np.log(M).mean(axis=0), 0.0, atol=1e-10)


@pytest.mark.parametrize("scale", [1.0, 2.0**-600, 3.0e250, 0.7])
def test_result_norm_is_exact_whatever_the_scale(scale):
    from frfdecouple.decoupling._result import _norm

    rng = np.random.default_rng(3)
    a = rng.standard_normal((3, 4, 50)) + 1j * rng.standard_normal((3, 4, 50))
    want = float(np.linalg.norm(a))
    assert _norm(a * scale) == pytest.approx(want * scale, rel=1e-15)
    assert _norm(a.real * scale) == pytest.approx(float(np.linalg.norm(a.real)) * scale,
                                                  rel=1e-15)
    assert _norm(np.zeros((2, 2), complex)) == 0.0


def test_unit_weights_give_the_unweighted_error(plant):
    from frfdecouple import decouple

    d = decouple(plant.frf)
    w = decouple(plant.frf, weights=np.ones(plant.frf.H.shape))
    assert w.rel_error == pytest.approx(d.rel_error, rel=1e-10)
