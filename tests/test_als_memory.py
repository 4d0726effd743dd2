"""The weighted ALS sweep's temporaries against ``weighted_sweep_bytes``, the estimate the
robust search's budget plan relies on (``decoupling/_candidates.py``, ``weighted_plan``).

Memory is counted, not timed: ``tracemalloc`` sees every numpy allocation, and the peak of
one sweep on given shapes is the same on every run.
"""

from __future__ import annotations

import tracemalloc

import numpy as np
import pytest

from frfdecouple.solver import _als, weighted_sweep_bytes
from frfdecouple.solver._als import als


def _sweep_peak(I: int, J: int, K: int, r: int) -> float:
    rng = np.random.default_rng(0)
    X = rng.standard_normal((I, J, K))
    W = rng.random((I, J, K)) + 0.5
    A, B = rng.standard_normal((I, r)), rng.standard_normal((J, r))
    tracemalloc.start()
    try:
        base = tracemalloc.get_traced_memory()[0]
        als(X, A, B, W, max_iter=1, tol=0.0)
        return float(tracemalloc.get_traced_memory()[1] - base)
    finally:
        tracemalloc.stop()


@pytest.mark.parametrize("shape", [
    (6, 8, 800, 6),      # every mode by the Khatri-Rao products (small)
    (16, 16, 8000, 16),  # the long mode contracted first (structured Gramians)
    (32, 32, 400, 32),   # the frequency mode by einsum (optimize=True)
    (5, 40, 300, 4),     # a non-square plant
])
def test_one_sweep_stays_within_its_estimate(shape: tuple[int, int, int, int]) -> None:
    assert _sweep_peak(*shape) <= weighted_sweep_bytes(*shape)


def test_the_estimate_is_not_loose_on_large_tensors() -> None:
    """On a tensor large against the fixed allowance the estimate is within 2x of the peak:
    it does not keep plants from the sweeps that they could afford (the old estimate, the
    long mode's Khatri-Rao products, was 3.2x the peak here)."""
    shape = (16, 16, 8000, 16)
    peak = _sweep_peak(*shape)
    assert peak >= 0.5 * weighted_sweep_bytes(*shape)
    assert 8.0 * 16 * 8000 * 16**2 > 3 * peak


def test_every_path_of_the_row_solves_is_covered(monkeypatch: pytest.MonkeyPatch) -> None:
    """With the small-product path switched off, the einsum path of every mode is within the
    estimate as well."""
    monkeypatch.setattr(_als, "ROWWISE_KR_MAX_BYTES", 0.0)
    shape = (6, 8, 800, 6)
    assert _sweep_peak(*shape) <= weighted_sweep_bytes(*shape)
