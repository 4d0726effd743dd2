"""The robust search's scoring of large plants from the magnitudes alone.

``transform_magnitudes`` forms ``|pinv(Ty) H pinv(Tu)|`` without the decoupled plant, and
``_rho_stats_magnitudes`` takes the Perron statistics from those magnitudes: the oracles
are the decoupled plant formed by ``transform_stack`` and the FRF path of
``criterion_band_stats``, which must give the same bits.
"""

from __future__ import annotations

import numpy as np
import pytest

from frfdecouple import FRF, decouple, robust_decouple
from frfdecouple.decoupling import _candidates
from frfdecouple.decoupling._candidates import SearchState
from frfdecouple.decoupling._result import transform_magnitudes, transform_stack
from frfdecouple.examples import planted_system
from frfdecouple.interaction import _measures, criterion_band_stats
from frfdecouple.interaction._measures import _magnitude_rows_usable, _rho_stats_magnitudes


def _names(n: int) -> tuple[str, ...]:
    return tuple(f"c{m + 1}" for m in range(n))


@pytest.mark.parametrize(("a", "n_out", "n_in", "b", "n_freq"),
                         [(4, 4, 4, 4, 1), (3, 5, 6, 3, 77), (6, 6, 6, 6, 513), (2, 7, 3, 3, 40)])
def test_transform_magnitudes_are_the_moduli_of_the_transformed_plant(a, n_out, n_in, b,
                                                                      n_freq):
    rng = np.random.default_rng(a + 10 * n_out + 100 * n_freq)
    H = rng.standard_normal((n_out, n_in, n_freq)) + 1j * rng.standard_normal((n_out, n_in,
                                                                                n_freq))
    H[0, 0, 0] = 0.0  # an exact zero and a huge value among them
    H[-1, -1, -1] *= 1e300
    L = rng.standard_normal((a, n_out))
    R = rng.standard_normal((n_in, b))
    got = transform_magnitudes(L, H, R)
    assert got.shape == (a, b, n_freq) and got.dtype == np.float64
    assert got.flags.c_contiguous
    np.testing.assert_array_equal(got, np.abs(transform_stack(L, H, R)))


@pytest.mark.parametrize(("n", "n_freq", "seed"), [(12, 8000, 0), (32, 1100, 1)])
def test_statistics_from_the_magnitudes_are_those_of_the_plant(n, n_freq, seed):
    """The raw plant, its decoupled plant and one with zero diagonal entries: the median and
    p90 from the magnitudes alone equal those of the FRF path, bit for bit."""
    frf = planted_system(n, n, n_freq, noise=1e-3, cond=5.0, seed=seed).frf
    d = decouple(frf)
    H0 = np.array(frf.H)
    H0[1, 1, ::97] = 0.0  # frequencies with a zero diagonal: rho is inf there
    for H in (np.asarray(frf.H), np.asarray(d.decoupled.H), H0):
        assert _magnitude_rows_usable(H.shape)
        want = criterion_band_stats(FRF._trusted(frf.freq, H, inputs=_names(n),
                                                 outputs=_names(n)), "interaction_bound")
        got = _rho_stats_magnitudes(np.abs(H))
        assert (got.median, got.p90) == want
        assert np.isnan(got.max)


def test_statistics_from_the_magnitudes_refuse_the_small_cases():
    for shape in [(2, 2, 10**6), (3, 3, 64), (12, 12, 100), (4, 5, 10**5)]:
        assert not _magnitude_rows_usable(shape)
    with pytest.raises(ValueError, match=r"magnitudes of shape \(12, 12, 100\) need the FRF"):
        _rho_stats_magnitudes(np.ones((12, 12, 100)))


def test_search_scores_a_large_plant_as_from_its_decoupled_plant(monkeypatch):
    """SearchState.score on the magnitudes (a large plant) against the decoupled plant's
    statistics; below the size, and for other criteria, the decoupled plant is formed."""
    frf = planted_system(12, 12, 8000, noise=1e-3, cond=5.0, seed=3).frf
    d = decouple(frf)
    state = SearchState(frf, None, "interaction_bound", 100.0)
    G = transform_stack(np.linalg.pinv(d.Ty), state._Hb_c, np.linalg.pinv(d.Tu))
    want = criterion_band_stats(FRF._trusted(frf.freq, G, inputs=_names(12),
                                             outputs=_names(12)), "interaction_bound")
    calls = []
    original = _candidates.transform_magnitudes

    def counted(*args):
        calls.append(1)
        return original(*args)

    monkeypatch.setattr(_candidates, "transform_magnitudes", counted)
    assert state.score(d.Ty, d.Tu) == want
    assert calls == [1]
    # another criterion: the decoupled plant itself, as before
    other = SearchState(frf, None, "gershgorin_row", 100.0)
    want_g = criterion_band_stats(FRF._trusted(frf.freq, G, inputs=_names(12),
                                               outputs=_names(12)), "gershgorin_row")
    assert other.score(d.Ty, d.Tu) == want_g
    assert calls == [1]
    monkeypatch.setattr(_measures, "_ROW_PASS_MIN", 2**40)  # every plant "small" now
    assert state.score(d.Ty, d.Tu) == want
    assert calls == [1]


def test_release_plants_gives_up_the_search_copies():
    frf = planted_system(3, 3, 200, noise=1e-3, seed=2).frf
    state = SearchState(frf, (2.0, 50.0), "interaction_bound", 100.0)
    assert state.frf_eq.H.shape == frf.H.shape
    state.release_plants()
    for name in ("frf_eq", "Hb", "_Hb_c", "_Hb_ro"):
        assert not hasattr(state, name)
    assert state._H_pos_c is None
    # the search itself ends with them released and still builds its result
    res = robust_decouple(frf, band=(2.0, 50.0))
    assert res.best.decoupled.H.shape == (3, 3, 200)


def test_perron_bounds_need_an_frf_or_its_magnitudes():
    with pytest.raises(ValueError, match="need an FRF or its magnitudes"):
        _measures._RhoBounds(None, tail=False, ratio=False)


def test_magnitudes_without_their_frf_must_be_filled_in():
    with pytest.raises(ValueError, match="magnitudes without their FRF must be filled in"):
        _measures._magnitude_stack(None, out=np.ones((3, 3, 100)))
    with pytest.raises(ValueError, match="magnitudes without their FRF must be filled in"):
        _measures._magnitude_stack(None, filled=True)
    # below the row pass, the whole-stack path takes them alone too (the same numbers)
    frf = planted_system(4, 4, 300, noise=1e-3, seed=6).frf
    mag = np.abs(frf.H)
    alone = _measures._magnitude_stack(None, out=mag.copy(), filled=True)
    full = _measures._magnitude_stack(frf)
    for a, b in zip(alone[:3], full[:3], strict=True):
        np.testing.assert_array_equal(a, b)
    assert alone[3] == full[3] and alone[4] is full[4] is None
