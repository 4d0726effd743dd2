"""Peak memory of the weighted Gauss-Newton fit and of the GEVD start, against the data.

Memory is counted, not timed: ``tracemalloc`` sees every numpy allocation, and the peak of
one call on given shapes is the same on every run. The bounds sit between the peaks before
and after session 15's change (the weighted fit of a 3 x 3 x 20000 tensor 11.8 -> 5.8
times the data; the GEVD start of a full-rank 4 x 4 x 20000 tensor 7.0 -> 3.3), so a
temporary of the data's size held again fails them. The results themselves are the same to
the bit: the change only frees arrays earlier or forms a value in one array instead of two
(tests/test_pinned.py and the validation pages hold the numbers).
"""

from __future__ import annotations

import tracemalloc
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

import frfdecouple.solver._gn as gn
from frfdecouple.solver import cpd
from frfdecouple.solver._init import gevd_init


def _planted(I: int, J: int, K: int, r: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(0)
    A, B, C = (rng.standard_normal((n, r)) for n in (I, J, K))
    X = np.einsum("ir,jr,kr->ijk", A, B, C, optimize=True)
    X += 1e-3 * rng.standard_normal(X.shape)
    return X, rng.uniform(0.1, 2.0, X.shape)


def _peak(call: Callable[[], Any]) -> float:
    tracemalloc.start()
    try:
        base = tracemalloc.get_traced_memory()[0]
        call()
        return float(tracemalloc.get_traced_memory()[1] - base)
    finally:
        tracemalloc.stop()


def test_weighted_fit_holds_a_few_arrays_of_the_data_size(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """The weighted fit held the weighted data ``W^2 X`` for the whole fit, the last point's
    residual beside the next one's, the cached Gram matrices through the second start, and
    its wrapper a whole weighted problem through the final residual, formed with two more
    temporaries: 11.8 times the data. The Gramian's blocks (a fixed allowance of 64 MiB)
    are made small here so that they do not hide the rest."""
    monkeypatch.setattr(gn, "GRAMIAN_BLOCK_BYTES", 2**18)
    X, W = _planted(3, 3, 20000, 3)
    peak = _peak(lambda: cpd(X, 3, weights=W, max_iter=2))
    assert peak < 7.0 * X.nbytes


def test_gevd_start_of_a_full_rank_tensor_holds_three_arrays_of_the_data_size() -> None:
    """For ``r = I = J`` the projected tensor, the frequency-mode singular vectors and the
    slices' singular vectors are each as large as the data: the start held them all, and
    formed its residual with one more temporary (7.0 times the data)."""
    X, _ = _planted(4, 4, 20000, 4)
    got: list[Any] = []
    peak = _peak(lambda: got.append(gevd_init(X, 4, np.random.default_rng(0))))
    assert got[0] is not None
    assert peak < 4.0 * X.nbytes


def test_the_gevd_start_is_still_exact_on_exact_data() -> None:
    """The freed arrays were the ones the start no longer reads: on exact rank-3 data its
    factors reproduce the tensor to rounding."""
    rng = np.random.default_rng(1)
    A, B, C = (rng.standard_normal((n, 3)) for n in (3, 3, 40))
    X = np.einsum("ir,jr,kr->ijk", A, B, C, optimize=True)
    got = gevd_init(X, 3, np.random.default_rng(0))
    assert got is not None
    A0, B0 = got
    M = (A0[:, None, :] * B0[None, :, :]).reshape(9, 3)  # the Khatri-Rao product
    C0 = np.linalg.lstsq(M, X.reshape(9, 40), rcond=None)[0]
    assert np.linalg.norm(M @ C0 - X.reshape(9, 40)) < 1e-12 * np.linalg.norm(X)
