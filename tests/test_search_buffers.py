"""Scores written into reused stacks (SearchState.reusing_buffers) and magnitudes handed to
criterion_band_stats: the same numbers to the bit as the plain path."""

from __future__ import annotations

import numpy as np
import pytest

import frfdecouple.decoupling._candidates as cand
from frfdecouple import FRF
from frfdecouple.examples import planted_system
from frfdecouple.interaction import criterion_band_stats


@pytest.fixture(scope="module")
def plant():
    return planted_system(5, 5, 400, noise=1e-3, cond=3.0, seed=3)


def test_handed_magnitudes_give_the_same_statistics(plant) -> None:
    frf = plant.frf
    want = criterion_band_stats(frf, "interaction_bound")
    mag = np.abs(np.asarray(frf.H))
    assert criterion_band_stats(frf, "interaction_bound", magnitudes=mag) == want


@pytest.mark.parametrize("bad", [
    np.zeros((5, 5, 399)), np.zeros((5, 5, 400), dtype=np.float32),
    np.asfortranarray(np.zeros((5, 5, 400))), [[0.0]],
])
def test_wrong_magnitudes_are_refused(plant, bad) -> None:
    with pytest.raises(ValueError, match="magnitudes must be a writeable C-contiguous float64"):
        criterion_band_stats(plant.frf, "interaction_bound", magnitudes=bad)


def test_reused_stacks_give_the_scores_of_fresh_ones(plant, monkeypatch: pytest.MonkeyPatch
                                                     ) -> None:
    """SCRATCH_MIN lowered so that this small plant takes the large plants' path: two
    different transforms scored in a row into the same stacks, then again without them."""
    monkeypatch.setattr(cand, "SCRATCH_MIN", 0)
    state = cand.SearchState(plant.frf, None, "interaction_bound", 100.0)
    rng = np.random.default_rng(0)
    transforms = [(plant.Ty, plant.Tu),
                  (plant.Ty + 0.05 * rng.standard_normal(plant.Ty.shape),
                   plant.Tu + 0.05 * rng.standard_normal(plant.Tu.shape))]
    with state.reusing_buffers():
        reused = [state.score(Ty, Tu) for Ty, Tu in transforms]
        kept = state._buffers
        assert kept is not None and kept[0].size == 5 * 5 * 2 * 400
    assert state._buffers is None  # freed on leaving
    fresh = [state.score(Ty, Tu) for Ty, Tu in transforms]
    assert reused == fresh
    assert reused[0] != reused[1]
    # and the score is the criterion of the decoupled plant itself
    G = np.einsum("mi,ijf,jn->mnf", np.linalg.pinv(plant.Ty), np.asarray(plant.frf.H),
                  np.linalg.pinv(plant.Tu), optimize=True)
    med, p90 = criterion_band_stats(FRF(plant.frf.freq, G), "interaction_bound")
    assert fresh[0] == pytest.approx((med, p90), rel=1e-9)
